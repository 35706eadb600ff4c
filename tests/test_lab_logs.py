"""Lab logs that survive anything: a folder locked for one run with a run id in every
file, an earlier run moved aside, outputs that never replace devices or links, and files
that parse after kill -9 at any point, the start-up included."""

import csv
import json
import os
import random
import signal
import stat
import subprocess
import sys
import time

import pytest

from systems.lab_logs import LogFolder, replay
from tests.test_cli import run
from tests.test_lab_cli import FAST, long_dry_run
from vdscsm_drake.atomic import write_text_atomic
from vdscsm_drake.errors import InputError

SHORT = ["--set", "lab={steps: [{duration_s: 0.3, payload_kg: [0.2]}]}"]


def _run_id_of(folder) -> str:
    return json.loads((folder / "run.json").read_text())["run_id"]


def _names_its_run(folder, run_id: str) -> None:
    """Every file of the run that exists parses and carries ``run_id``."""
    assert _run_id_of(folder) == run_id
    frames = folder / "frames.asc"
    if frames.exists():
        assert f"// vdscsm run_id {run_id}" in frames.read_text()
        text = frames.read_text()
        if "Rx" in text or "Tx" in text:
            decoded = replay(frames)
            assert decoded.undecodable_frames == 0
    state = folder / "state.csv"
    if state.exists():
        with state.open() as file:
            rows = list(csv.DictReader(file))
        assert all(row["run_id"] == run_id for row in rows)
        assert all(None not in row.values() for row in rows)  # no torn row
    if (folder / "summary.json").exists():
        assert json.loads((folder / "summary.json").read_text())["run_id"] == run_id
    if (folder / "params.yaml").exists():
        assert (
            (folder / "params.yaml")
            .read_text()
            .startswith(f"# the host's parameters of vdscsm lab run {run_id}\n")
        )
    for name in ("station.csv", "mocap.csv"):
        if (folder / name).exists():
            with (folder / name).open() as file:
                assert all(row["run_id"] == run_id for row in csv.DictReader(file))


def test_every_file_names_the_run_and_a_rerun_moves_the_old_one_aside(capsys, tmp_path) -> None:
    assert run(capsys, "lab", "--dry-run", "--log", str(tmp_path), *FAST, *SHORT)[0] == 0
    first = _run_id_of(tmp_path)
    _names_its_run(tmp_path, first)
    # Another seed, another run (a lockstep run's id is a digest of its parameters).
    code, _, err = run(
        capsys, "lab", "--dry-run", "--log", str(tmp_path), "--seed", "1", *FAST, *SHORT
    )
    assert code == 0 and f"superseded-{first}" in err
    second = _run_id_of(tmp_path)
    assert second != first
    _names_its_run(tmp_path, second)
    _names_its_run(tmp_path / f"superseded-{first}", first)
    assert {p.name for p in (tmp_path / f"superseded-{first}").iterdir()} == {
        "run.json",
        "params.yaml",
        "frames.asc",
        "state.csv",
        "mocap.csv",
        "station.csv",
        "summary.json",
    }


def test_a_folder_in_use_by_another_run_is_refused(capsys, tmp_path) -> None:
    with LogFolder(tmp_path):
        with pytest.raises(InputError, match=f"another run \\(pid {os.getpid()}\\)"):
            LogFolder(tmp_path)
        code, _, err = run(capsys, "lab", "--dry-run", "--log", str(tmp_path), *FAST, *SHORT)
        assert code == 2 and "is writing into it" in err
    LogFolder(tmp_path).close()  # free again once the first run ends


def test_a_bad_log_folder_fails_before_any_driver_starts(tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    process = subprocess.run(
        [sys.executable, "-m", "vdscsm_drake", "lab", "--dry-run", "--log", str(blocker / "x")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert process.returncode == 2
    assert process.stderr.count("\n") == 1 and f"--log: {blocker / 'x'}" in process.stderr
    assert "not properly shut down" not in process.stderr


def test_outputs_never_replace_devices_or_links(tmp_path) -> None:
    device = tmp_path / "fakenull"
    try:
        os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # what /dev/null is
    except PermissionError:
        device = None
    if device is not None:
        write_text_atomic(device, "discarded\n")
        assert stat.S_ISCHR(device.stat().st_mode)
    target = tmp_path / "real.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    write_text_atomic(link, "new\n")
    assert link.is_symlink() and target.read_text() == "new\n"
    with pytest.raises(IsADirectoryError, match=str(tmp_path)):
        write_text_atomic(tmp_path, "x")


def _frame_lines(folder) -> int:
    try:
        return sum(" Rx " in line or " Tx " in line for line in (folder / "frames.asc").open())
    except OSError:
        return 0


# When to kill: a delay from the start [s], or the first moment a condition holds.
KILL_POINTS = {
    "during the imports": lambda folder, elapsed: elapsed >= 0.3,
    "as the folder is made": lambda folder, elapsed: (folder / "run.json").exists(),
    "at the first frame of the start-up": lambda folder, elapsed: _frame_lines(folder) >= 1,
    "inside the start-up": lambda folder, elapsed: _frame_lines(folder) >= 15,
    "early in the run": lambda folder, elapsed: _frame_lines(folder) >= 300,
}


@pytest.mark.parametrize("point", list(KILL_POINTS))
def test_kill_9_at_any_point_leaves_parseable_logs_that_name_their_run(point, tmp_path) -> None:
    """kill -9 during the imports, as the folder is made, at the start-up's first frame,
    inside the start-up and in the run, plus a seeded random time in the run."""
    folder = tmp_path / "run"
    process = subprocess.Popen(
        long_dry_run(folder),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    started = time.monotonic()
    extra = random.Random(point).uniform(0.0, 0.5) if point == "early in the run" else 0.0
    while not KILL_POINTS[point](folder, time.monotonic() - started):
        assert process.poll() is None and time.monotonic() - started < 60.0
        time.sleep(0.002)
    time.sleep(extra)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    if (folder / "run.json").exists():
        _names_its_run(folder, _run_id_of(folder))
    else:  # killed before the folder was made: nothing half-written
        assert not (folder / "frames.asc").exists()
    if point in ("at the first frame of the start-up", "inside the start-up"):
        # Frames are on disk before the first control cycle wrote its state row.
        with (folder / "state.csv").open() as file:
            assert list(csv.DictReader(file)) == []
        assert _frame_lines(folder) >= 1


def test_an_earlier_run_with_a_strange_run_id_or_a_torn_write_is_moved_safely(tmp_path) -> None:
    (tmp_path / "run.json").write_text('{"run_id": "../../elsewhere"}')
    (tmp_path / "state.csv").write_text("run_id\n")
    (tmp_path / ".station.csv.abc.tmp").write_text("half")  # a write kill -9 cut short
    with LogFolder(tmp_path) as folder:
        assert folder.superseded == tmp_path / "superseded-unnamed"
    assert sorted(p.name for p in folder.superseded.iterdir()) == ["run.json", "state.csv"]
    assert not list(tmp_path.glob(".*.tmp"))
    assert not (tmp_path.parent / "elsewhere").exists()


def test_replay_errors_are_one_line_naming_the_file(capsys, tmp_path) -> None:
    garbage = tmp_path / "k.trc"
    garbage.write_text("garbage line\n1) 0.1 Rx 0x12 8 00 00\n" * 20)
    for path, words in ((garbage, "cannot read it as a .trc log"), ("/dev/zero", "not a regular")):
        code, _, err = run(capsys, "replay", str(path))
        assert code == 2 and err.count("\n") == 1 and words in err and str(path) in err, err
