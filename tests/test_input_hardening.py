"""Scenario files and the command line never crash or hang on hostile input: one line,
exit 2, within bounded time and memory (issue 16's adversarial findings, and a fuzz)."""

import contextlib
import os
import string
import tracemalloc

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vdscsm_drake.cli import main
from vdscsm_drake.errors import InputError
from vdscsm_drake.params import MAX_SCENARIO_BYTES, Params, load_params

FUZZ = settings(
    max_examples=150, deadline=10_000, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("{[1, 2]: 3}", "a key must be a plain name"),
        ("? !UnitParams", "a key must be a plain name"),
        ("a: &x [1, 2]\nb: [*x, *x]", "anchors and aliases are not accepted"),
        ("chain: " + "[" * 500 + "]" * 500, "nested deeper than"),
        ("chain: {num_segments: " + "1" * 400 + "}", "an integer of 400 digits"),
        ("chain: {num_segments: " + "9" * 5000 + "}", "an integer of 5000 digits"),
        ("chain: {num_segments: 0x" + "f" * 4000 + "}", "an integer of 4002 digits"),
        ("unit: {mass_kg: 1" + "0" * 400 + ".0}", "unit.mass_kg = inf kg is out of range"),
        ("station: {plant_time_step_s: 5e-324}", "is not a whole multiple"),  # found by the fuzz
        ("unit: !ChainParams {}", "a tag only chooses the class of a field that takes several"),
        ("hardware: {bus: !ChainParams {}}", "expected one of !CanDriver, !SimulatedDrivers"),
    ],
)
def test_hostile_yaml_is_one_input_error(text, words) -> None:
    with pytest.raises(InputError, match=words) as raised:
        load_params(overrides=[text])
    assert len(str(raised.value)) < 300  # the input is not echoed whole


def test_a_tag_on_a_nested_struct_is_one_clear_error() -> None:
    """Drake's loader takes a tag only where a field takes several classes; elsewhere the
    message says so, at the key that has it."""
    for text, where in [
        ("unit: !UnitParams {radius_m: 0.05}", "unit"),
        ("lab: {steps: [!LabStep {duration_s: 1}]}", "lab.steps[0]"),
    ]:
        with pytest.raises(InputError, match="a tag only chooses") as raised:
            load_params(overrides=[text])
        assert f": {where} has the tag !" in str(raised.value)


def test_a_billion_laughs_is_refused_at_once() -> None:
    bomb = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{chr(98 + k)}: &{chr(98 + k)} [" + ", ".join([f"*{chr(97 + k)}"] * 9) + "]\n"
        for k in range(8)
    )
    with pytest.raises(InputError, match="anchors and aliases"):
        load_params(overrides=[bomb])


def test_scenario_files_are_bounded_regular_files(tmp_path) -> None:
    big = tmp_path / "big.yaml"
    big.write_text("# padding\n" * (MAX_SCENARIO_BYTES // 10 + 1))
    with pytest.raises(InputError, match="larger than 256 KiB"):
        load_params(scenario_file=big)
    with pytest.raises(InputError, match="not a regular file"):
        load_params(scenario_file="/dev/zero")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a regular file"):  # and it does not block
        load_params(scenario_file=fifo)
    with pytest.raises(InputError, match="not a regular file"):
        load_params(scenario_file=tmp_path)


@pytest.mark.parametrize(
    "argv",
    [
        ["stiffness", "--torque-N-m", "0,0,1e308"],
        ["simulate", "--set", "unit.mass_kg=1e308"],
        ["simulate", "--set", "cables.spool_radius_m=5e-324"],
        ["loadtest", "--mass-g", "inf", "--radius-mm", "32"],
        ["simulate", "--duration", "inf"],
        ["simulate", "--duration", "1e9"],
        ["simulate", "--duration", "-inf"],
        ["statics", "--payout-mm", "0,0,0,0,0,0", "--force-N", "0,0,1e300"],
    ],
)
def test_extreme_numbers_are_out_of_range_not_crashes(capsys, argv) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "out of range" in err, err


def _fields(schema: type, prefix: str = "") -> list[str]:
    import dataclasses

    names = []
    for field in dataclasses.fields(schema):
        value = field.default_factory() if callable(field.default_factory) else field.default
        if dataclasses.is_dataclass(value):
            names.append(f"{prefix}{field.name}")  # a scalar or a list for a class too
            names += _fields(type(value), f"{prefix}{field.name}.")
        else:
            names.append(f"{prefix}{field.name}")
    return names


FIELDS = _fields(Params)
VALUES = st.one_of(
    st.sampled_from(
        [
            "inf",
            "-inf",
            ".nan",
            "1e308",
            "-1e308",
            "5e-324",
            "0",
            "-0.0",
            "1" * 30,
            "[]",
            "[1, 2]",
            "{}",
            "true",
            "''",
            "!CanDriver {}",
            "!Nope {}",
            "[[[[1]]]]",
            "~",
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(10**25), max_value=10**25).map(str),
    st.text(alphabet=string.printable, max_size=30),
)


@FUZZ
@given(field=st.sampled_from(FIELDS), value=VALUES)
def test_fuzz_every_field_through_set(field, value) -> None:
    """Any value for any field: parameters, or one InputError; nothing else."""
    with _memory_bounded(), contextlib.suppress(InputError):
        load_params(assignments=[f"{field}={value}"])


@FUZZ
@given(text=st.text(alphabet=string.printable, max_size=200))
def test_fuzz_scenario_text(text) -> None:
    with _memory_bounded(), contextlib.suppress(InputError):
        load_params(overrides=[text])


@contextlib.contextmanager
def _memory_bounded(limit_bytes: int = 20 * 1024 * 1024):
    """Python allocations inside the block peak below ``limit_bytes``."""
    tracemalloc.start()
    try:
        yield
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < limit_bytes, f"peak {peak / 1e6:.1f} MB"


YAML_PIECES = st.sampled_from(
    [
        "chain:",
        "unit:",
        " ",
        "\n",
        "  ",
        "- ",
        "[",
        "]",
        "{",
        "}",
        ",",
        ":",
        "&a",
        "*a",
        "!UnitParams",
        "!CanDriver",
        "1e308",
        "-1",
        "0x1F",
        ".inf",
        "'x'",
        '"y"',
        "? ",
        "|",
        ">",
        "#",
        "num_segments: 3",
        "radius_m: 0.05",
        "<<: *a",
        "%YAML 1.2\n---\n",
        "\t",
    ]
)


@FUZZ
@given(pieces=st.lists(YAML_PIECES, max_size=40), tail=st.binary(max_size=40))
def test_fuzz_scenario_files_through_the_cli(capsys, tmp_path_factory, pieces, tail) -> None:
    """A scenario file of YAML-looking pieces and raw bytes: the params command prints
    the parameters or one error line (exit 2), within the memory bound."""
    path = tmp_path_factory.mktemp("fuzz") / "scenario.yaml"
    path.write_bytes("".join(pieces).encode() + tail)
    with _memory_bounded():
        code = main(["params", "--scenario", str(path)])
    err = capsys.readouterr().err
    assert code in (0, 2)
    if code == 2:
        assert err.count("\n") == 1, err


NUMBERS = st.one_of(
    st.sampled_from(["inf", "-inf", "nan", "1e308", "-1e308", "5e-324", "0", "-0", "x"]),
    st.floats(min_value=-1e6, max_value=1e6).map(repr),
)


@pytest.mark.filterwarnings("error::RuntimeWarning")  # an overflow warning is output too
@FUZZ
@given(
    command=st.sampled_from(
        [
            ["geometry", "--radius-mm"],
            ["fk", "--q-deg"],
            ["stiffness", "--torque-N-m"],
            ["statics", "--payout-mm", "0,0,0,0,0,0", "--force-N"],
            ["statics", "--payout-mm", "0,0,0,0,0,0", "--load-g"],
            ["statics", "--payout-mm"],
            ["ik", "--target-mm"],
        ]
    ),
    values=st.lists(NUMBERS, min_size=1, max_size=8),
)
def test_fuzz_cli_numbers(capsys, command, values) -> None:
    """Cheap commands with hostile numbers: exit 0, 1 or 2, never an exception, and an
    error is one line."""
    code = main([*command, ",".join(values)])
    err = capsys.readouterr().err
    assert code in (0, 1, 2)
    if code == 2:
        assert err.count("\n") == 1, err
