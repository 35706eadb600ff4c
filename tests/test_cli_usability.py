"""What a new user of ``vdscsm`` meets (issue 11, the newcomer's defects): output paths
checked before the work, cables named as everywhere else, options named for what they
take, honest stiffness text, warnings at the drive limit, progress on slow commands, a
quiet end on a closed pipe, a fast start and a Meshcat viewer that can stay open."""

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from tests.test_cli import run
from vdscsm_drake.atomic import atomic_path
from vdscsm_drake.cli import main
from vdscsm_drake.cli.common import ProgressLine

CLI = [sys.executable, "-m", "vdscsm_drake"]


def _one_line_error(capsys, *argv: str) -> str:
    """The error of a command line that must fail with exit 2 and one line."""
    code = main(list(argv))
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


# 1. Output paths: checked before any work, named as the user typed them.


def test_an_output_that_is_a_folder_fails_before_the_run(capsys, tmp_path) -> None:
    err = _one_line_error(capsys, "simulate", "--duration", "0.3", "--csv", str(tmp_path))
    assert f"--csv: {tmp_path}: is a folder" in err
    assert "simulating" not in err and ".tmp" not in err  # nothing ran, no temporary named


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["simulate", "--html", "{file}/replay.html"], "{file} is not a folder"),
        (["reproduce", "--out", "{file}"], "--out: {file}: is a file"),
        (["replay", "{file}", "--csv", "{folder}"], "--csv: {folder}: is a folder"),
        (["lab", "--dry-run", "--log", "{file}/x"], "--log: {file}/x: {file} is not a folder"),
    ],
)
def test_every_output_option_is_checked_first(capsys, tmp_path, argv, words) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    names = {"file": str(blocker), "folder": str(tmp_path)}
    err = _one_line_error(capsys, *(item.format(**names) for item in argv))
    assert words.format(**names) in err


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_a_folder_that_cannot_be_written_is_refused(capsys) -> None:
    err = _one_line_error(capsys, "simulate", "--csv", "/proc/run.csv")
    assert "--csv: /proc/run.csv: cannot write in /proc" in err


def test_a_failed_atomic_write_names_the_file_asked_for(tmp_path) -> None:
    target = tmp_path / "run.csv"
    with pytest.raises(OSError) as raised, atomic_path(target) as temporary:
        raise OSError(28, "No space left on device", str(temporary))
    assert raised.value.filename == str(target) and not list(tmp_path.iterdir())


# 2. Cables are named from 1, as everywhere else.


def test_statics_names_the_slack_cables(capsys) -> None:
    code, out, _ = run(capsys, "statics", "--payout-mm", "5,0,0,0,0,0")
    assert code == 0
    (line,) = [line for line in out.splitlines() if "slack:" in line]
    assert "slack: [" not in line
    assert line.endswith("slack: cable 1.1, cable 1.2, cable 1.3, cable 2.2")


# 3. The grasp option takes a radius and says so.


def test_grasp_takes_the_cups_inner_radius(capsys) -> None:
    code, data, _ = run(
        capsys, "grasp", "--cup-inner-radius-mm", "35", "--cup-mass-g", "100", "--json"
    )
    assert code == 0 and data["cup_radius_m"] == pytest.approx(0.035)
    err = _one_line_error(capsys, "grasp", "--cup-inner-diameter-mm", "35", "--cup-mass-g", "1")
    assert "unrecognized arguments" in err


# 4. Stiffness text: what is rigid, what K_r's zeros mean, and the designed stiffness.


def test_stiffness_text_explains_the_rigid_directions_and_the_units(capsys) -> None:
    code, out, _ = run(capsys, "stiffness", "--radius-mm", "45")
    assert code == 0
    assert "rigid (no compliance)" not in out
    assert "X rigid (the end cannot move along it at this pose)" in out
    assert "N m/rad, N m/m; N/rad, N/m" in out and "w_x, w_y, w_z, v_x, v_y, v_z" in out
    assert "the end cannot move in w_x, v_x at this pose" in out
    assert "not zero stiffness" in out
    code, out, _ = run(capsys, "stiffness", "--radius-mm", "45", "--theta-deg", "10")
    assert "cannot move in" not in out  # bent, the end moves every way


def test_ik_stiffest_along_prints_the_stiffness(capsys) -> None:
    argv = ["ik", "--method", "statics", "--stiffest-along", "0,0,1", "--radius-mm", "35"]
    argv += ["--target-mm", "640,0,-60", "--load-g", "200"]
    code, data, _ = run(capsys, *argv, "--json")
    assert code == 0
    code, out, _ = run(capsys, *argv)
    assert (
        f"eq. (20) stiffness of this pose along 0,0,1 (normalised):"
        f" {data['stiffness_N_per_m']:.4g} N/m at r = {data['radius_m'] * 1e3:.2f} mm" in out
    )


# 5. ik --help says where --method drake starts, as drake_ik does.


def test_ik_help_tells_where_each_method_starts(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["ik", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "InverseKinematics on the plant, from Whitney's solution;" not in text
    assert (
        "drake: InverseKinematics (SNOPT) on the plant, from --q0-deg if given, else from the"
        " planar arc towards the target and, if SNOPT misses from there, from Whitney's"
        " solution" in text
    )


# 6. replay of a folder, a log folder that cannot be made, a closed pipe.


def test_replay_of_a_folder_says_so(capsys, tmp_path) -> None:
    err = _one_line_error(capsys, "replay", str(tmp_path))
    assert f"CAN log {tmp_path}: is a folder" in err and "No such file" not in err


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_a_log_folder_in_proc_is_one_line_without_a_bus() -> None:
    done = subprocess.run(
        [*CLI, "lab", "--dry-run", "--log", "/proc/x"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "--log: /proc/x" in done.stderr
    assert "not properly shut down" not in done.stderr


@pytest.mark.parametrize("argv", [["params", "--json"], ["geometry", "--radius-mm", "45"]])
def test_a_closed_pipe_ends_quietly_with_141(argv) -> None:
    process = subprocess.Popen(
        [*CLI, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    process.stdout.close()  # the reader is gone before the command prints (`| head -0`)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 128 + signal.SIGPIPE
    assert err == ""


def test_a_broken_pipe_to_a_child_process_is_an_error_not_quiet(capsys, monkeypatch) -> None:
    """Only a closed standard output ends quietly; a pipe to a child (the supervisor)
    that breaks is a failure that is said."""
    from vdscsm_drake.cli import model

    def broken(args, params):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(model, "run_geometry", broken)
    code, _, err = run(capsys, "geometry", "--radius-mm", "45")
    assert code == 1 and err == "vdscsm: error: Broken pipe\n"


# 7. grasp warns above the configured drive current limit.


def test_grasp_warns_above_the_drive_current_limit(capsys) -> None:
    argv = ["grasp", "--cup-mass-g", "10000", "--friction", "0.05", "--json"]
    code, data, err = run(capsys, *argv)
    assert code == 0 and data["screw_motor_current_A"] > 1.5
    assert err.count("\n") == 1 and "warning" in err and "1500 mA" in err
    assert "station.drive_current_limit_A" in err
    code, _, err = run(capsys, *argv, "--set", "station.drive_current_limit_A=2.0")
    assert code == 0 and err == ""  # the configured limit, not a fixed 1.5 A


# 8. Progress on standard error for the slow commands.


def test_slow_commands_report_progress(capsys, tmp_path) -> None:
    code, _, err = run(
        capsys, "ik", "--method", "statics", "--target-mm", "640,0,-60", "--load-g", "200", "--json"
    )
    assert code == 0 and "statics IK, starts tried:    1 / 4" in err
    code, _, err = run(capsys, "apertures", "--rings-mm", "70", "--json")
    assert code == 0 and "planning, path samples:   10 / 10 (100 %)" in err
    code, _, err = run(capsys, "loadtest", "--radius-mm", "40", "--mass-g", "200", "--json")
    assert code == 0 and "settling (simulated time, at most):  20.0 / 20.0 s (100 %)" in err
    frames = tmp_path / "frames.asc"
    with can.ASCWriter(str(frames)) as writer:
        writer.on_message_received(can.Message(arbitration_id=0x101, data=bytes(8)))
    code, _, err = run(capsys, "replay", str(frames), "--json")
    assert code == 0 and err.startswith("reading frames.asc:") and "(100 %)" in err


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_lines_on_a_terminal_and_in_a_log(monkeypatch) -> None:
    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    with ProgressLine("work", unit="s") as progress:
        for step in range(1, 21):
            progress(step, 20)
    assert log.getvalue().count("\n") == 10  # each tenth once, the end included
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    with ProgressLine("work") as progress:
        progress(3, 10)  # stopped early: the line is ended on the way out
    assert terminal.getvalue() == "\rwork:    3 / 10 ( 30 %)\n"


# 9. Start-up: --help and a model command import neither Drake nor matplotlib.


@pytest.mark.parametrize("argv", [["--help"], ["geometry", "--radius-mm", "45"]])
def test_light_commands_do_not_import_the_heavy_libraries(argv) -> None:
    script = (
        "import contextlib, io, json, sys\n"
        "from vdscsm_drake.cli import main\n"
        "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
        f"    main({argv!r})\n"
        "heavy = ('pydrake', 'matplotlib', 'scipy', 'can', 'analysis', 'systems')\n"
        "print(json.dumps([name for name in heavy if name in sys.modules]))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.splitlines()[-1]) == []


def test_a_commands_options_arrive_when_it_runs(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["grasp", "--help"])
    assert "--cup-inner-radius-mm" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["reproduce", "--help"])
    assert "fig04b" in capsys.readouterr().out  # the studies' names, imported late


# 10. Meshcat: quiet for a recorded replay; open until Ctrl-C with --keep-open.


def test_a_replay_only_run_prints_no_meshcat_line(tmp_path) -> None:
    html = tmp_path / "replay.html"
    done = subprocess.run(
        [*CLI, "simulate", "--duration", "0.1", "--html", str(html)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "Meshcat" not in done.stderr and html.stat().st_size > 100_000


def test_keep_open_waits_for_ctrl_c(capsys) -> None:
    err = _one_line_error(capsys, "simulate", "--duration", "0.1", "--keep-open")
    assert "--keep-open needs --meshcat" in err
    process = subprocess.Popen(
        [*CLI, "simulate", "--duration", "0.1", "--meshcat", "--keep-open"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        lines = []
        while not any("press Ctrl-C to quit" in line for line in lines):
            line = process.stderr.readline()
            assert line, f"ended early: {lines}"
            lines.append(line)
        time.sleep(0.5)
        assert process.poll() is None  # still open after the run
        process.send_signal(signal.SIGINT)
        out, rest = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
    assert process.returncode == 130
    assert rest == "vdscsm: interrupted (SIGINT)\n"
    assert out.startswith("simulated 0.10 s")
