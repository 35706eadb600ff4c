"""The benchmark code keeps running: --quick mode, tiny sizes. Timings are not asserted."""

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# The suites of ``python -m benchmarks run`` (benchmarks/__main__.py, SUITES).
SUITES = {
    "calibration",
    "can",
    "control",
    "kinematics",
    "optimisation",
    "peers",
    "statics",
    "station",
    "twin",
}


def test_quick_benchmarks_write_json_with_every_suite_and_figure(tmp_path) -> None:
    out = tmp_path / "quick.json"
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks", "run", "--quick", "--out", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    assert report["quick"] is True
    assert report["machine"]["versions"]["drake"]
    # Without --only, every suite runs and reports at least one figure, each named once.
    assert set(report["suites"]) == SUITES
    # The VM's speed is sampled again after every suite.
    assert set(report["calibration_us_after_suite"]) == SUITES
    assert all(value > 0 for value in report["calibration_us_after_suite"].values())
    for suite, figures in report["suites"].items():
        assert figures, f"suite {suite} reported no figure"
    names = [f["name"] for figures in report["suites"].values() for f in figures]
    assert len(names) == len(set(names)), "two figures share a name"
    for figure in (f for figures in report["suites"].values() for f in figures):
        assert {"name", "median", "unit", "target", "target_met"} <= set(figure), figure
        assert figure["name"] and figure["unit"]
        assert figure["name"] in done.stdout  # every figure is in the printed table
        assert figure["target_met"] is None  # quick runs judge nothing
    own = [f for name, figures in report["suites"].items() if name != "peers" for f in figures]
    for figure in own:
        assert figure["median"] > 0
    assert all(f["success_rate"] == 1.0 for f in own if "success_rate" in f)
    assert all(f["profile"] for f in report["suites"]["station"])
    for figure in report["suites"]["peers"]:
        if figure["median"] is None:  # a peer the bench extra would install
            assert figure["unit"].startswith("not installed")
        else:
            assert figure["median"] > 0
        if "agreement" in figure:  # every peer that ran computes what the project does
            assert max(figure["agreement"].values()) < 1e-9
        if figure["name"].startswith("project") and "success_rate" in figure:
            assert figure["success_rate"] == 1.0
