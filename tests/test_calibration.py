"""``vdscsm calibrate`` against a hidden truth: dry runs of the shipped identification
experiment (examples/identification.yaml) on the digital twin, whose "true" arm
(``hardware.bus.true_arm``) differs from the host's defaults by up to +-30 %, with sensor
noise (5 mA on the currents, 0.2 mm on the motion capture, the encoders' quantisation);
and its answers to logs it cannot use."""

from __future__ import annotations

import contextlib
import io
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from analysis.calibration import DEFAULT_FIT, with_parameter
from analysis.load_tests import PAPER_PEAK_CURRENTS_A
from analysis.paper_calibration import (
    SCENARIO_NAME,
    fit_paper,
    paper_currents_A,
    scenario_text,
)
from vdscsm_drake.cli import main
from vdscsm_drake.params import load_params

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "identification.yaml"


def hidden_truth(seed: int) -> dict[str, float]:
    """The default fit's parameters, each the host's default times a factor in
    [0.7, 1.3] drawn with ``seed``."""
    defaults = load_params()
    rng = np.random.default_rng(seed)
    truth = {}
    for name in DEFAULT_FIT:
        section, field = name.split(".")
        truth[name] = getattr(getattr(defaults, section), field) * rng.uniform(0.7, 1.3)
    return truth


def run_cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def dry_run(folder: Path, *, truth: dict[str, float], seed: int) -> Path:
    overrides = [
        f"{name.split('.')[0]}: {{{name.split('.')[1]}: {value!r}}}"
        for name, value in truth.items()
    ]
    bus = (
        "hardware.bus=!SimulatedDrivers {current_noise_A: 0.005, mocap_noise_m: 0.0002,"
        f" true_arm: {json.dumps(overrides)}}}"
    )
    code, _, err = run_cli(
        "lab", "--dry-run", "--scenario", SCENARIO, "--seed", seed, "--log", folder, "--set", bus
    )
    assert code == 0, err
    return folder


@pytest.fixture(scope="module")
def development_log(tmp_path_factory) -> tuple[Path, dict[str, float]]:
    truth = hidden_truth(1)
    return dry_run(tmp_path_factory.mktemp("run1"), truth=truth, seed=11), truth


def calibrated(folder: Path, out: Path, *extra: str) -> dict:
    code, stdout, err = run_cli("calibrate", folder, "--out", out, "--json", *extra)
    assert code == 0, err
    return json.loads(stdout)


def check_recovered(report: dict, truth: dict[str, float]) -> None:
    """Every parameter the fit calls identified within 3 % of the truth; the others given
    no value."""
    identified = [e for e in report["estimates"] if e["identified"]]
    assert len(identified) >= 4  # radius, springs, mass and torque constant at least
    for estimate in report["estimates"]:
        if estimate["identified"]:
            error = estimate["value"] / truth[estimate["name"]] - 1.0
            assert abs(error) < 0.03, (estimate, truth[estimate["name"]])
        else:
            assert estimate["value"] is None and estimate["standard_error"] is None


def test_calibrate_recovers_the_hidden_arm(development_log, tmp_path) -> None:
    folder, truth = development_log
    out = tmp_path / "calibrated.yaml"
    report = calibrated(folder, out)
    check_recovered(report, truth)
    assert (
        report["residual_rms_after"]["currents_A"]
        < 0.2 * report["residual_rms_before"]["currents_A"]
    )
    # Six columns that the data tell apart: full rank, and no direction lost in round-off.
    assert report["jacobian_rank"] == 6 and report["condition_number"] < 1e4
    assert [w["step"] for w in report["windows"]] == list(range(1, 17))
    names = report["correlations"]["names"]
    matrix = np.array(report["correlations"]["matrix"])
    assert matrix.shape == (len(names), len(names))
    np.testing.assert_allclose(np.diag(matrix), 1.0)
    # The scenario loads, with the identified values, and the plot exists.
    params = load_params(scenario_file=out)
    for estimate in report["estimates"]:
        section, field = estimate["name"].split(".")
        value = getattr(getattr(params, section), field)
        assert value == pytest.approx(
            estimate["value"] if estimate["identified"] else estimate["prior"]
        )
    assert params.lab.steps == []
    assert out.with_suffix(".png").stat().st_size > 0


def test_calibrate_recovers_a_second_hidden_arm(tmp_path) -> None:
    """A truth and a noise seed that were not used while the calibration was developed."""
    truth = hidden_truth(3)
    folder = dry_run(tmp_path / "run3", truth=truth, seed=33)
    check_recovered(calibrated(folder, tmp_path / "calibrated.yaml"), truth)


def test_a_log_that_identifies_nothing_exits_1(development_log, tmp_path) -> None:
    folder, _ = development_log
    out = tmp_path / "calibrated.yaml"
    code, stdout, err = run_cli("calibrate", folder, "--fit", "station.pretension_N", "--out", out)
    assert code == 1, err
    assert "identifies none of these parameters" in stdout
    assert not out.exists()


def _set_cell(path: Path, *, line: int, column: str, text: str) -> None:
    """Line ``line`` (1: the header) of a CSV log with ``column`` set to ``text``."""
    lines = path.read_text().splitlines()
    fields = lines[line - 1].split(",")
    fields[lines[0].split(",").index(column)] = text
    lines[line - 1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


def copy_of(folder: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(folder, tmp_path / "copy"))


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda f: (f / "state.csv").write_text(""), "state.csv: empty"),
        (
            lambda f: (f / "state.csv").write_text((f / "state.csv").read_text()[:-25]),
            "state.csv: line .* fields, the header .* truncated or corrupt",
        ),
        (
            lambda f: _set_cell(f / "state.csv", line=2, column="time_s", text="x"),
            "state.csv: line 2 is not numbers",
        ),
        (
            lambda f: _set_cell(f / "state.csv", line=9, column="cable2_current_mA", text="nan"),
            "state.csv: line 9 is not numbers",
        ),
        (
            lambda f: _set_cell(f / "state.csv", line=5, column="radius_m", text="0.09"),
            "state.csv: line 5: radius_m = 0.09 outside the operating range",
        ),
        (lambda f: (f / "run.json").write_text("[1"), "run.json: not a lab run's run.json"),
        (lambda f: (f / "summary.json").write_text("{"), "summary.json: not a lab run's summary"),
        (lambda f: (f / "summary.json").unlink(), "summary.json: missing"),
        (lambda f: (f / "mocap.csv").write_text("time_s\n"), "mocap.csv.*header"),
        (lambda f: (f / "params.yaml").unlink(), "params.yaml: missing"),
    ],
)
def test_a_corrupt_truncated_or_empty_log_is_one_line_and_exit_2(
    development_log, tmp_path, damage, message
) -> None:
    folder = copy_of(development_log[0], tmp_path)
    damage(folder)
    code, _, err = run_cli("calibrate", folder, "--out", tmp_path / "c.yaml")
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(message, err), err


def test_a_driver_that_had_not_reported_is_a_missing_value(development_log, tmp_path) -> None:
    """The lab log leaves a current empty before a driver's first feedback: such cells are
    left out of the windows' means, not taken for a corrupt log."""
    folder = copy_of(development_log[0], tmp_path)
    for line in (2, 3, 300):
        _set_cell(folder / "state.csv", line=line, column="cable1_current_mA", text="")
    code, _, err = run_cli("calibrate", folder, "--out", tmp_path / "c.yaml")
    assert code == 0, err


def test_an_unknown_parameter_is_named(development_log, tmp_path) -> None:
    code, _, err = run_cli(
        "calibrate", development_log[0], "--fit", "unit.colour", "--out", tmp_path / "c.yaml"
    )
    assert code == 2 and "--fit 'unit.colour': not a parameter calibrate fits" in err


def test_the_paper_calibrated_scenario_is_what_the_papers_currents_pin() -> None:
    """``examples/paper-calibrated.yaml`` is the fit as written (one edit of the model
    that moves it fails here), its held currents have the paper's level (their geometric
    mean is that of 109 and 175 mA), and the ratio 1.61 is met only where Fig. 18(a)'s case
    buckles."""
    params = load_params()
    fit = fit_paper(params)
    shipped = Path(__file__).resolve().parents[1] / "examples" / SCENARIO_NAME
    assert scenario_text(fit) == shipped.read_text(encoding="utf-8")
    calibrated = load_params(scenario_file=shipped)
    currents = paper_currents_A(calibrated)
    # (to the six digits the scenario writes)
    assert np.prod(currents) == pytest.approx(np.prod(PAPER_PEAK_CURRENTS_A), rel=1e-5)
    for match in fit.ratio_matches:
        light, heavy = paper_currents_A(with_parameter(params, match.name, match.value))
        assert heavy / light == pytest.approx(175 / 109, rel=1e-6)
        assert not match.holds_fig18a
