"""Parameters: the paper's defaults, layered loading, and validation messages."""

import math

import pytest

from vdscsm_drake.arm import Arm
from vdscsm_drake.errors import InputError
from vdscsm_drake.params import Params, dump_params, load_params


def test_defaults_are_the_papers_prototype(params: Params) -> None:
    assert params.chain.num_segments == 2
    assert params.unit.rod_length_m == pytest.approx(0.050)
    assert params.unit.disk_radius_m == pytest.approx(0.010)
    assert (params.unit.radius_min_m, params.unit.radius_max_m) == pytest.approx((0.0296, 0.060))
    assert params.cables.box_length_m == pytest.approx(0.415)
    assert params.cable_motor.gear_ratio == 62.0
    assert params.cable_motor.rated_torque_N_m == pytest.approx(0.0153)
    assert params.cable_motor.rated_speed_rad_per_s == pytest.approx(10800 * 2 * math.pi / 60)
    assert params.cable_motor.torque_constant_N_m_per_A == pytest.approx(0.0184)
    assert Arm.from_params(params).arm_length_m == pytest.approx(0.650)


def test_layers_apply_in_order_and_leave_defaults_alone(tmp_path) -> None:
    scenario = tmp_path / "arm.yaml"
    scenario.write_text("chain: {num_segments: 3}\nunit: {radius_m: 0.05}\n")
    params = load_params(scenario_file=scenario, overrides=["unit: {radius_m: 0.045}"])
    assert params.chain.num_segments == 3
    assert params.unit.radius_m == pytest.approx(0.045)
    assert params.unit.rod_length_m == pytest.approx(0.050)  # untouched by either layer
    assert Params().chain.num_segments == 2


def test_dump_names_the_class_of_every_union_field() -> None:
    assert "bus: !CanDriver\n" in dump_params(Params())  # Drake's dumper leaves it out
    simulated = load_params(assignments=["hardware.bus=!SimulatedDrivers"])
    assert "bus: !SimulatedDrivers\n" in dump_params(simulated)


def test_dump_loads_back_to_the_same_parameters(tmp_path) -> None:
    original = load_params(overrides=["chain: {num_segments: 5}", "springs: {preload_N: 2.5}"])
    path = tmp_path / "resolved.yaml"
    path.write_text(dump_params(original))
    assert load_params(scenario_file=path) == original


@pytest.mark.parametrize("segments", [1, 2, 3, 4, 5, 6])
def test_any_number_of_segments_from_one_to_six(segments: int) -> None:
    arm = Arm.from_params(load_params(overrides=[f"chain: {{num_segments: {segments}}}"]))
    assert (arm.num_angles, arm.num_cables, arm.num_springs) == (
        4 * segments,
        3 * segments,
        6 * segments,
    )


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("unit: {bogus: 1}", "unknown key 'unit.bogus'"),
        ("bogus: 1", "unknown key 'bogus'"),
        (
            "chain: {num_segments: 2.5}",
            "chain.num_segments = 2.5 has the wrong type: expected an integer",
        ),
        ("unit: {rod_length_m: fifty}", "unit.rod_length_m = 'fifty' has the wrong type"),
        ("unit: 3", "unit must be a mapping"),
        (
            "springs: {axial_stiffness_N_per_m: -1}",
            "springs.axial_stiffness_N_per_m = -1 N/m is out of range: must be in [0, inf) N/m",
        ),
        (
            "cables: {axial_rigidity_N: 0}",
            "cables.axial_rigidity_N = 0 N is out of range: must be in (0, inf) N",
        ),
        (
            "unit: {radius_max_m: 0.07}",
            "unit.radius_max_m = 0.07 m is out of range: must be in [0.01, 0.06] m",
        ),
        (
            "unit: {radius_min_m: 0.005}",
            "unit.radius_min_m = 0.005 m is out of range: must be in [0.01, 0.06] m",
        ),
        (
            "unit: {radius_m: 0.02}",
            "unit.radius_m = 0.02 m is out of range: must be in [0.0296, 0.06] m",
        ),
        ("unit: {hole_inset_m: 0.03}", "unit.hole_inset_m = 0.03 m is out of range"),
        (
            "unit: {rod_length_m: 0.03}",
            "unit.radius_max_m = 0.06 m is out of range: must be in [0.01, 0.04] m",
        ),
        ("chain: {num_segments: 0}", "chain.num_segments = 0 is out of range: must be in [1, 12]"),
        (
            "chain: {num_segments: 13}",
            "chain.num_segments = 13 is out of range: must be in [1, 12]",
        ),
        ("chain: {joint_limit_rad: 1.6}", "chain.joint_limit_rad = 1.6 rad is out of range"),
        (
            "chain: {num_segments: 6}\ncables: {group_offset_rad: 0.5}",
            "cables.group_offset_rad = 0.5 rad",
        ),
        ("chain: {num_segments: 9}", "use at most 8 segments or a smaller group offset"),
        ("screw: {efficiency: 1.5}", "screw.efficiency = 1.5 is out of range: must be in (0, 1]"),
        ("screw: {motor: {gear_ratio: 0.5}}", "screw.motor.gear_ratio = 0.5 is out of range"),
        ("unit: [1", "not valid YAML: line 1, column 9"),
        ("unit: {radius_m: 0.04, radius_m: 0.05}", "line 1: the key 'radius_m' is given twice"),
        ("chain.num_segments=3", "overrides are YAML mappings"),
        # Drake's loader would turn these into values (issue 11's review): the kinds are
        # checked before it.
        ("hardware: {bus: 3}", "hardware.bus must be a mapping, got 3"),
        ("hardware: {bus: ~}", "hardware.bus must be a mapping, got nothing"),
        ("hardware: {bus: {interface: 3}}", "hardware.bus.interface = 3 has the wrong type"),
        ("chain: {num_segments: '2'}", "chain.num_segments = '2' has the wrong type"),
        ("chain: {num_segments: 2.0}", "chain.num_segments = 2.0 has the wrong type"),
        ("unit: {radius_m: '0.05'}", "unit.radius_m = '0.05' has the wrong type"),
        (
            "simulation: {segment_targets_rad: '0000'}",
            "segment_targets_rad = '0000' must be a list",
        ),
        ("lab: {steps: {}}", "lab.steps = {} must be a list"),
        ("lab: {steps: ~}", "lab.steps = nothing must be a list"),
        ("unit: {radius_m: 0.05, <<: {radius_m: 0.03}}", "merge keys (<<) are not accepted"),
    ],
)
def test_bad_values_name_the_field_value_and_range(override: str, expected: str) -> None:
    with pytest.raises(InputError) as raised:
        load_params(overrides=[override])
    assert expected in str(raised.value)


def test_missing_or_binary_scenario_file_is_an_input_error(tmp_path) -> None:
    with pytest.raises(InputError, match="No such file"):
        load_params(scenario_file=tmp_path / "missing.yaml")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00unit")
    with pytest.raises(InputError, match="not UTF-8 text"):
        load_params(scenario_file=binary)


def test_numbers_in_any_yaml_notation(tmp_path) -> None:
    scenario = tmp_path / "arm.yaml"
    scenario.write_text("cables: {axial_rigidity_N: 3e4}\nunit: {radius_m: 4.5E-2}\n")
    params = load_params(scenario_file=scenario)
    assert params.cables.axial_rigidity_N == 3e4
    assert params.unit.radius_m == 0.045


def test_assignments_set_nested_fields_and_quote_what_was_typed() -> None:
    params = load_params(assignments=["chain.num_segments=3", "hardware.bus=!SimulatedDrivers"])
    assert params.chain.num_segments == 3
    assert params.hardware.bus.reset_time_s == 0.5  # the tagged class with its defaults
    with pytest.raises(InputError, match="expected KEY=VALUE"):
        load_params(assignments=["chain.num_segments"])
    with pytest.raises(InputError) as raised:
        load_params(assignments=["unit.radius_m=abc"])
    assert str(raised.value) == (
        "--set unit.radius_m=abc: unit.radius_m = 'abc' has the wrong type: expected a number"
    )


def test_unknown_keys_name_the_valid_ones_and_the_line(tmp_path) -> None:
    scenario = tmp_path / "arm.yaml"
    scenario.write_text(
        "unit:\n  radius_m: 0.05\nlab:\n  steps:\n    - {duration_s: 1}\n    - {mass: 2}\n"
    )
    with pytest.raises(InputError) as raised:
        load_params(scenario_file=scenario)
    assert str(raised.value) == (
        f"{scenario}: line 6: unknown key 'lab.steps[1].mass' (valid keys here: home, duration_s,"
        " radius_m, segment_targets_rad, end_target_m, payload_kg)"
    )


def test_lines_are_those_of_the_keys_in_block_style(tmp_path) -> None:
    scenario = tmp_path / "arm.yaml"
    for text, expected in [
        ("# my arm\nunits:\n  radius_m: 0.05\n", "line 2: unknown key 'units'"),
        ("hardware:\n  drivers:\n    - {group: 0}\n  bus:\n    bitrate: fast\n", "line 5:"),
        ("lab:\n  steps:\n    - {duration_s: 1}\n    - duration_s: 1\n      mass: 2\n", "line 5:"),
    ]:
        scenario.write_text(text)
        with pytest.raises(InputError, match=expected):
            load_params(scenario_file=scenario)


def test_an_empty_layer_changes_nothing(tmp_path) -> None:
    scenario = tmp_path / "empty.yaml"
    scenario.write_text("---\n# nothing yet\n")
    assert load_params(scenario_file=scenario, overrides=["~", ""]) == Params()


def test_an_untagged_mapping_keeps_the_class_a_field_has() -> None:
    """Setting the channel of the simulated drivers must not turn them into a CAN bus."""
    params = load_params(
        overrides=["hardware: {bus: !SimulatedDrivers {reset_time_s: 0.1}}"],
        assignments=["hardware.bus.channel=vcan0"],
    )
    assert type(params.hardware.bus).__name__ == "SimulatedDrivers"
    assert (params.hardware.bus.channel, params.hardware.bus.reset_time_s) == ("vcan0", 0.1)


def test_every_field_declares_its_domain_once() -> None:
    """Every number of every parameter class has a domain in its metadata (strings and
    flags have none), and the validator reads nothing else."""
    import dataclasses
    import typing

    from vdscsm_drake.params import domains
    from vdscsm_drake.params.root import Params as Root

    def walk(schema):
        for item in dataclasses.fields(schema):
            hint = typing.get_type_hints(schema)[item.name]
            options = [o for o in typing.get_args(hint) if dataclasses.is_dataclass(o)]
            nested = [hint] if dataclasses.is_dataclass(hint) else options
            if not nested and typing.get_origin(hint) is list:
                nested = [o for o in typing.get_args(hint) if dataclasses.is_dataclass(o)]
            if nested:
                for option in nested:
                    yield from walk(option)
            elif hint not in (str, bool):
                yield schema.__name__, item.name, item.metadata.get(domains._DOMAIN)

    undeclared = [(owner, name) for owner, name, checks in walk(Root) if not checks]
    assert undeclared == []
