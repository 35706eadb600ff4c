"""The benchmark code keeps running: --quick mode, tiny sizes. Timings are not asserted."""

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_quick_benchmarks_write_json_with_every_figure(tmp_path) -> None:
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
    assert len(report["suites"]["kinematics"]) == 10
    assert len(report["suites"]["statics"]) == 6
    assert len(report["suites"]["station"]) == 3
    assert all(f["profile"] for f in report["suites"]["station"])
    assert len(report["suites"]["optimisation"]) == 2
    assert len(report["suites"]["can"]) == 7
    figures = (
        report["suites"]["can"]
        + report["suites"]["kinematics"]
        + report["suites"]["statics"]
        + report["suites"]["station"]
        + report["suites"]["optimisation"]
    )
    peers = report["suites"]["peers"]
    assert len(peers) == 25
    for figure in peers:
        assert figure["target_met"] is None  # quick runs judge nothing
        if figure["median"] is None:  # a peer the bench extra would install
            assert figure["unit"].startswith("not installed")
            assert figure["name"] in done.stdout
        else:
            assert figure["median"] > 0
        if "agreement" in figure:  # every peer that ran computes what the project does
            assert max(figure["agreement"].values()) < 1e-9
        if figure["name"].startswith("project") and "success_rate" in figure:
            assert figure["success_rate"] == 1.0
    for figure in figures:
        assert figure["median"] > 0 and figure["unit"]
        assert figure["target_met"] is None
    assert all(f["success_rate"] == 1.0 for f in figures if "success_rate" in f)
    assert "fk+jacobian+J_Lc batched" in done.stdout  # the printed table
