"""The vdscsm command line: JSON contracts, exit codes, and one-line errors."""

import json
import math
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from tests.claims_table import check_claims_table
from vdscsm_drake.cli import main


def _reject_non_standard(token: str) -> None:
    raise ValueError(f"not standard JSON: {token}")


def run(capsys, *argv: str) -> tuple[int, dict | str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    if "--json" in argv and code in (0, 1):
        # Strict: Infinity or NaN in the output would fail here.
        return code, json.loads(captured.out, parse_constant=_reject_non_standard), captured.err
    return code, captured.out, captured.err


def test_params_prints_resolved_yaml_and_json(capsys) -> None:
    code, out, _ = run(capsys, "params", "--set", "chain.num_segments=3")
    assert code == 0
    assert "num_segments: 3" in out
    code, data, _ = run(capsys, "params", "--json")
    assert data["unit"]["rod_length_m"] == 0.05


def test_geometry_from_radius_and_from_h(capsys) -> None:
    code, data, _ = run(capsys, "geometry", "--radius-mm", "45", "--json")
    assert code == 0
    assert data["radius_m"] == pytest.approx(0.045)
    assert data["h_m"] == pytest.approx(2 * math.sqrt(0.05**2 - 0.035**2))
    assert data["dradius_dh"] < 0
    code, data, _ = run(capsys, "geometry", "--h-mm", "0", "--json")
    assert data["radius_m"] == pytest.approx(0.060)
    assert data["rod_turns_from_closed"] == pytest.approx(92.0, abs=0.01)
    assert data["near_toggle"] is True
    assert data["radial_force_per_unit_at_rated_torque_N"] is None  # unbounded at the toggle


def test_fk_straight_and_with_negative_angles(capsys) -> None:
    code, data, _ = run(capsys, "fk", "--q-deg", "0,0,0,0,0,0,0,0", "--json")
    assert code == 0
    assert data["end_position_m"] == pytest.approx([0.65, 0.0, 0.0])
    code, data, _ = run(capsys, "fk", "--q-deg", "-5,0,-5,0,-5,0,-5,0", "--json")
    assert data["end_position_m"][2] > 0  # negative pitch lifts the end


def test_cables_there_and_back(capsys) -> None:
    code, data, _ = run(
        capsys, "cables", "--q-deg", "10,-4,10,-4,-6,8,-6,8", "--radius-mm", "35", "--json"
    )
    assert code == 0
    lengths_mm = ",".join(f"{length * 1e3:.12f}" for length in data["cable_lengths_m"])
    code, back, _ = run(
        capsys,
        "cables",
        "--lengths-mm",
        lengths_mm,
        "--radius-mm",
        "35",
        "--tolerance-mm",
        "1e-9",
        "--json",
    )
    assert code == 0 and back["converged"]
    np.testing.assert_allclose(np.degrees(back["q_rad"]), [10, -4, 10, -4, -6, 8, -6, 8], atol=1e-6)
    # Lengths that no pose produces: the least-squares pose, flagged, exit 1.
    code, text, _ = run(capsys, "cables", "--lengths-mm", "740,740,740,1060,1065,1065")
    assert code == 1 and "NOT consistent" in text


def test_ik_solves_and_reports_unreachable(capsys) -> None:
    code, data, _ = run(capsys, "ik", "--target-mm", "500,100,-200", "--json")
    assert code == 0
    assert data["success"] is True and data["residual_m"] < 1e-6 and len(data["q_rad"]) == 8
    assert data["iterations"] > 0
    code, data, _ = run(capsys, "ik", "--target-mm", "900,0,0", "--json")
    assert code == 1
    assert data["success"] is False and data["status"] == "beyond_reach"
    code, text, _ = run(capsys, "ik", "--target-mm", "0,0,0")
    assert code == 1 and "not reached" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["geometry", "--h-mm", "120"],
            "--h-mm = 120 mm is out of range: must be in [0, 91.9965] mm",
        ),
        (
            ["geometry", "--radius-mm", "70"],
            "--radius-mm = 70 mm is out of range: must be in [29.6, 60] mm",
        ),
        (["geometry"], "one of the arguments --h-mm --radius-mm is required"),
        (["fk", "--q-deg", "1,2,3"], "--q-deg has 3 values: expected 8"),
        (["fk", "--q-deg", "40,0,0,0,0,0,0,0"], "(first: 40 deg): must be in [-30, 30] deg"),
        (["cables", "--lengths-mm", "100,740,740,1065,1065,1065"], "--lengths-mm has 1 of 6"),
        (["fk", "--q-deg", "a,b"], "expected comma-separated numbers"),
        (["ik", "--target-mm", "1,2"], "--target-mm has 2 values: expected 3"),
        (["cables", "--q-deg", "0,0,0,0,0,0,0,0", "--radius-mm", "20"], "out of range"),
        (["params", "--set", "unit.nope=1"], "unknown key 'unit.nope'"),
        (["params", "--set", "springs.axial_stiffness_N_per_m=-5"], "must be in [0, inf) N/m"),
        (["params", "--scenario", "/no/such/file.yaml"], "No such file"),
        (
            [
                "params",
                "--set",
                "unit.radius_m=0.04",
                "--set",
                "chain={num_segments: 2, num_segments: 3}",
            ],
            "given twice",
        ),
        (["reproduce", "--out", "/dev/null/inside"], "/dev/null"),
        (["nonsense"], "invalid choice"),
    ],
)
def test_bad_input_prints_one_line_and_exits_2(capsys, argv: list[str], message: str) -> None:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_version_and_scientific_notation(capsys) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["--version"])
    assert exited.value.code == 0
    assert capsys.readouterr().out.startswith("vdscsm ")
    code, data, _ = run(capsys, "params", "--set", "cables.axial_rigidity_N=3e4", "--json")
    assert code == 0 and data["cables"]["axial_rigidity_N"] == 30000.0


def _command(how: str) -> list[str]:
    """The vdscsm command line as a user runs it: the ``vdscsm`` console script, or
    ``python -m vdscsm_drake``, which needs no script on PATH."""
    if how == "python -m vdscsm_drake":
        return [sys.executable, "-m", "vdscsm_drake"]
    # The script pip installed beside this interpreter: an unactivated virtual
    # environment's bin is not on PATH, so PATH is only the fallback.
    beside = Path(sysconfig.get_path("scripts")) / "vdscsm"
    script = str(beside) if beside.is_file() else shutil.which("vdscsm")
    if script is None:
        pytest.skip(f"the vdscsm console script is not installed (not at {beside}, not on PATH)")
    return [script]


@pytest.mark.parametrize("how", ["vdscsm", "python -m vdscsm_drake"])
def test_the_command_line_exits_2_without_a_traceback(how: str) -> None:
    done = subprocess.run(
        [*_command(how), "geometry", "--h-mm", "-1"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2
    assert done.stderr.startswith("vdscsm: error: --h-mm = -1 mm is out of range")
    assert "Traceback" not in done.stderr


@pytest.mark.slow  # about 36 s: every figure and the Drake load tests
def test_reproduce_writes_the_figures_asked_for_and_the_report(capsys, tmp_path) -> None:
    """``--only`` a part; the README's full ``vdscsm reproduce`` runs in test_readme.py,
    which checks every figure and claim there."""
    code, data, err = run(
        capsys, "reproduce", "--out", str(tmp_path), "--only", "fig04b", "fig05", "--json"
    )
    assert code == 0
    assert [f["key"] for f in data["figures"]] == ["fig04b", "fig05"]
    for figure in data["figures"]:
        for key in ("csv", "png"):
            assert (tmp_path / figure[key].split("/")[-1]).stat().st_size > 0
    report = (tmp_path / "report.md").read_text()
    assert "fig04b_radius_vs_h_and_l.png" in report and "fig05_unit_stages.csv" in report
    # The claims table opens the report; the studies left out are "not run".
    verdicts = {c["verdict"] for c in check_claims_table(tmp_path)}
    assert "not run" in verdicts and "reproduced" in verdicts
    assert (tmp_path / "params.yaml").exists()
    assert "[1/2]" in err  # progress
    assert not list(tmp_path.glob(".*.tmp"))  # no half-written files left behind


def test_stiffness_command_reports_both_equations(capsys) -> None:
    code, data, _ = run(
        capsys, "stiffness", "--radius-mm", "45", "--theta-deg", "10", "--segments", "3", "--json"
    )
    assert code == 0 and data["equation"] == "20" and data["segments"] == 3
    k = data["directional_stiffness_N_per_m"]
    assert set(k) == {"x", "y", "z"} and all(value > 0 for value in k.values())
    assert len(data["end_stiffness_6x6"]) == 6 and len(data["end_stiffness_6x6"][0]) == 6
    assert data["dropped_term_ratio"] > 0
    code, full, _ = run(
        capsys,
        "stiffness",
        "--radius-mm",
        "45",
        "--theta-deg",
        "10",
        "--segments",
        "3",
        "--full",
        "--json",
    )
    assert full["equation"] == "19"
    assert full["directional_stiffness_N_per_m"] == full["directional_stiffness_eq19_N_per_m"]
    # Straight: the axial direction is rigid, reported as very large in JSON and named.
    code, straight, _ = run(capsys, "stiffness", "--radius-mm", "45", "--json")
    assert straight["directional_stiffness_N_per_m"]["x"] > 1e300  # "very large"
    assert straight["rigid_directions"] == ["x"]


def test_statics_command_forward_and_holding(capsys) -> None:
    code, data, _ = run(
        capsys,
        "statics",
        "--payout-mm",
        "-0.2,-0.2,-0.2,-0.2,-0.2,-0.2",
        "--load-g",
        "200",
        "--json",
    )
    assert code == 0 and data["converged"] and data["stable"]
    assert data["residual_N_m"] < 1e-9
    assert min(data["cable_tensions_N"]) >= 0.0 and data["end_position_m"][2] < 0.0
    q_deg = ",".join(f"{value:.12f}" for value in np.degrees(data["q_rad"]))
    code, held, _ = run(capsys, "statics", "--hold-q-deg", q_deg, "--load-g", "200", "--json")
    assert code == 0 and held["feasible"]
    np.testing.assert_allclose(held["cable_tensions_N"], data["cable_tensions_N"], atol=1e-5)
    code, text, _ = run(capsys, "statics", "--hold-q-deg", "0,0,0,0,0,0,0,0", "--load-g", "200")
    assert code == 1 and "cannot be held: phi_1" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["stiffness", "--theta-deg", "45"],
            "--theta-deg = 45 deg is out of range: must be in [-30, 30] deg",
        ),
        (["stiffness", "--segments", "13"], "--segments = 13 is out of range"),
        (
            ["statics", "--payout-mm", "-400,0,0,0,0,0"],
            "(first: -400 mm): must be in (-325, inf) mm",
        ),
        (["statics", "--payout-mm", "0,0,0"], "--payout-mm has 3 values: expected 6"),
        (
            ["statics", "--payout-mm", "0,0,0,0,0,0", "--load-g", "-5"],
            "--load-g = -5 g is out of range",
        ),
        (["reproduce", "--only", "fig99"], "unknown studies"),
    ],
)
def test_bad_statics_and_stiffness_input(capsys, argv: list[str], message: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_loadtest_reports_simulated_and_model_stiffness(capsys) -> None:
    code, data, _ = run(capsys, "loadtest", "--radius-mm", "40", "--mass-g", "200", "--json")
    assert code == 0 and data["settled"]
    simulated, model = data["simulated_stiffness_z_N_per_m"], data["model_stiffness_z_N_per_m"]
    assert abs(simulated / model - 1.0) < 0.05
    # Held horizontal: the end within 1 mm of its target, at z = 0.
    assert data["end_error_m"] < 1e-3 and abs(data["end_position_m"][2]) < 1e-3
    assert data["end_target_m"][1:] == [0.0, 0.0]
    assert len(data["cable_tensions_N"]) == 6 and len(data["motor_currents_A"]) == 7
    assert data["peak_cable_motor_current_A"] >= data["settled_cable_motor_current_A"] > 0
    assert data["paper_peak_cable_motor_current_A"] is None  # 40 mm is none of the paper's


def test_loadtest_rejects_a_radius_outside_the_range(capsys) -> None:
    code = main(["loadtest", "--radius-mm", "80", "--mass-g", "200"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "--radius-mm = 80 mm" in err and "[29.6, 60] mm" in err


def test_simulate_writes_the_log_and_the_replay(capsys, tmp_path) -> None:
    csv, html = tmp_path / "run.csv", tmp_path / "run.html"
    code, data, err = run(
        capsys, "simulate", "--duration", "0.3", "--csv", str(csv), "--html", str(html), "--json"
    )
    assert code == 0
    assert data["duration_s"] == pytest.approx(0.3)
    assert "simulating:" in err  # progress
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert table.shape[0] == 31  # every 10 ms, both ends
    assert html.stat().st_size > 100_000


def test_simulate_serves_meshcat_on_localhost_only(capsys) -> None:
    code, _, err = run(capsys, "simulate", "--duration", "0.1", "--meshcat", "--json")
    assert code == 0
    (line,) = [line for line in err.splitlines() if line.startswith("Meshcat: ")]
    assert line.startswith("Meshcat: http://localhost:")


def test_ik_with_drake_reports_the_solver_and_is_verified(capsys) -> None:
    code, data, _ = run(
        capsys, "ik", "--method", "drake", "--equal-bend", "--target-mm", "500,100,-200", "--json"
    )
    assert code == 0 and data["success"] and data["method"] == "drake"
    assert data["solver"] in ("SNOPT", "IPOPT") and data["solver_status"]
    q = np.array(data["q_rad"])
    np.testing.assert_allclose(q[2::4], q[0::4], atol=1e-9)  # equal bends
    assert data["residual_m"] < 1e-6


def test_ik_drake_out_of_reach_exits_1(capsys) -> None:
    code, data, _ = run(capsys, "ik", "--method", "drake", "--target-mm", "2000,0,0", "--json")
    assert code == 1 and not data["success"] and data["status"] == "beyond_reach"


def test_equal_bend_needs_the_drake_method(capsys) -> None:
    code = main(["ik", "--equal-bend", "--target-mm", "500,100,-200"])
    assert code == 2 and "--equal-bend needs --method drake" in capsys.readouterr().err


def test_ik_statics_holds_the_pose_or_says_why_not(capsys) -> None:
    code, data, _ = run(
        capsys, "ik", "--method", "statics", "--target-mm", "640,0,-60", "--load-g", "200", "--json"
    )
    assert code == 0 and data["success"] and data["status"] == "solved"
    assert data["equilibrium_residual_N_m"] < 1e-6 and len(data["cable_tensions_N"]) == 6
    code, data, _ = run(
        capsys,
        "ik",
        "--method",
        "statics",
        "--target-mm",
        "640,0,-60",
        "--load-g",
        "5000",
        "--json",
    )
    assert code == 1 and data["status"] == "infeasible"
    assert "cannot hold the target under the load" in data["reason"]


def test_apertures_lists_a_radius_per_ring_and_flags_an_impassable_one(capsys) -> None:
    code, data, _ = run(capsys, "apertures", "--rings-mm", "70,40", "--json")
    assert code == 0 and data["complete"]
    assert [r["radius_m"] <= r["ring_radius_m"] - 0.005 + 1e-9 for r in data["rings"]] == [
        True,
        True,
    ]
    code, data, _ = run(capsys, "apertures", "--rings-mm", "70,30", "--json")
    assert code == 1 and [r["passable"] for r in data["rings"]] == [True, False]
    assert data["rings"][1]["radius_m"] is None


def test_grasp_reports_force_torque_and_current(capsys) -> None:
    code, data, _ = run(capsys, "grasp", "--cup-mass-g", "100", "--json")
    assert code == 0
    assert data["radial_force_N"] == pytest.approx(0.1 * 9.80665 / 0.3)
    assert data["screw_motor_current_A"] > 0.0359  # above the no-load current


def test_ik_statics_can_maximise_stiffness_under_a_radius_cap(capsys) -> None:
    code, data, _ = run(
        capsys,
        "ik",
        "--method",
        "statics",
        "--stiffest-along",
        "0,0,1",
        "--radius-mm",
        "35",
        "--target-mm",
        "640,0,-60",
        "--load-g",
        "200",
        "--json",
    )
    assert code == 0 and data["success"]
    assert data["radius_m"] <= 0.035 + 1e-9 and data["stiffness_N_per_m"] > 0.0
    assert data["residual_m"] < 1e-4
