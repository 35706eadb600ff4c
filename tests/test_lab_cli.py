"""``vdscsm lab`` and ``vdscsm replay``: dry runs, arming, logs that survive Ctrl-C and
SIGTERM, and one-line errors."""

import csv
import signal
import subprocess
import sys
import time
import uuid

import pytest

from systems.hardware import rmds_addresses, simulated_drivers
from systems.lab_logs import replay
from tests.test_cli import run
from vdscsm_drake.params import SimulatedDrivers, load_params

# Short steps with the simulated drivers' quick reset (the start-up then takes ~0.2 s).
FAST = [
    "--set",
    "hardware={bus: !SimulatedDrivers {reset_time_s: 0.05}, startup_wait_s: 0.06,"
    " feedback_timeout_s: 0.3, deadline_s: 0.5}",
]
# The same with the drives' models holding the statics' tensions (no plant).
QUASI_STATIC = [FAST[0], FAST[1].replace("0.05}", "0.05, physics: quasi-static}")]
STEPS = [
    "--set",
    "lab={steps: [{duration_s: 0.6, radius_m: [0.0395], payload_kg: [0.2]},"
    " {duration_s: 0.4, payload_kg: [1.0]}]}",
]


def long_dry_run(folder) -> list[str]:
    """The command line of a 30 s dry run into ``folder``, to be interrupted."""
    return [
        sys.executable,
        "-m",
        "vdscsm_drake",
        "lab",
        "--dry-run",
        "--log",
        str(folder),
        *FAST,
        "--set",
        "lab={steps: [{duration_s: 30}]}",
    ]


def test_dry_run_writes_logs_that_replay_into_the_same_positions(capsys, tmp_path) -> None:
    code, data, err = run(
        capsys, "lab", "--dry-run", "--log", str(tmp_path), "--json", *FAST, *STEPS
    )
    assert code == 0, err
    assert data["fault"] is None and [s["step"] for s in data["steps"]] == [1, 2]
    # The twin's plant holds the payloads (no quasi-static equilibrium).
    assert all(s["completed"] and "dry_run_equilibrium" not in s for s in data["steps"])
    heavier, lighter = data["steps"][1], data["steps"][0]
    assert heavier["largest_tension_N"] > 2 * lighter["largest_tension_N"]
    assert heavier["largest_cable_current_A"] > lighter["largest_cable_current_A"]
    assert data["steps"][0]["radius_m"] == pytest.approx(0.0395, abs=2e-4)
    assert "step 2/2: radius 39.5 mm, payload 1000 g" in err
    for name in ("frames.asc", "state.csv", "station.csv", "summary.json"):
        assert (tmp_path / name).is_file()
    decoded = replay(tmp_path / "frames.asc")
    assert decoded.error_frames == decoded.undecodable_frames == 0
    assert len(decoded.drivers) == 7
    with (tmp_path / "state.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert len(rows) == pytest.approx(100, abs=5)  # one per 10 ms cycle
    names = [f"cable{k + 1}" for k in range(6)] + ["screw"]
    for name, driver in zip(names, decoded.drivers.values(), strict=True):
        # The start-up's reset, the stop's, and at most two more for a driver whose frames
        # arrived late (the re-reset rule of docs/safety.md); one hold.
        assert 2 <= driver.resets <= 4 and driver.holds == 1
        assert driver.motion_commands == pytest.approx(100, abs=5)
        # The last feedback logged in the state is among the last in the frame log (the
        # stop drains the feedback that arrives until the resets take effect).
        last_state = int(rows[-1][f"{name}_position_qc"])
        positions = [r.position_qc for r in decoded.feedback if r.address == driver.address]
        assert last_state in positions[-8:]
    code, out, _ = run(capsys, "replay", str(tmp_path / "frames.asc"), "--json")
    assert code == 0 and 2 <= out["drivers"]["0:7"]["resets"] <= 4


def test_without_arming_the_prototype_is_started_checked_and_left_still(capsys, tmp_path) -> None:
    """A !CanDriver bus (here python-can's virtual interface, simulated drivers on the
    other end) is only started and checked unless --arm is given."""
    params = load_params()
    channel = uuid.uuid4().hex
    simulator = simulated_drivers(
        params,
        addresses=rmds_addresses(params),
        channel=channel,
        config=SimulatedDrivers(reset_time_s=0.05, physics="quasi-static"),
        threaded=True,
    )
    try:
        bus = f"hardware={{bus: !CanDriver {{interface: virtual, channel: {channel}}},"
        code, _, err = run(
            capsys, "lab", "--log", str(tmp_path), "--set", bus + " startup_wait_s: 0.06}", *STEPS
        )
    finally:
        simulator.close()
    assert code == 0
    assert "7 drivers online" in err and "disarmed: rerun with --arm" in err
    decoded = replay(tmp_path / "frames.asc")
    assert all(d.motion_commands == 0 for d in decoded.drivers.values())
    assert all(2 <= d.resets <= 4 for d in decoded.drivers.values())
    assert simulator.motion_commands == [0] * 7


def test_an_overload_latches_a_fault_and_exits_1(capsys, tmp_path) -> None:
    """8 kg pulls the cables off the spools at the current cap: the following error trips."""
    overload = ["--set", "lab={steps: [{duration_s: 3, payload_kg: [8.0]}, {duration_s: 1}]}"]
    code, data, _ = run(capsys, "lab", "--log", str(tmp_path), "--json", *QUASI_STATIC, *overload)
    assert code == 1
    assert "beyond hardware.following_error_m = 5 mm" in data["fault"]
    (step,) = data["steps"]
    assert not step["completed"] and step["time_s"] < 3.0
    assert step["dry_run_equilibrium"]["converged"]
    decoded = replay(tmp_path / "frames.asc")
    assert all(d.holds == 1 and 2 <= d.resets <= 4 for d in decoded.drivers.values())


def test_bus_that_does_not_open_is_one_line_and_exit_1(capsys) -> None:
    code, _, err = run(capsys, "lab", "--set", "hardware.bus=!CanDriver {interface: nonexistent}")
    assert code == 1
    assert err.count("\n") == 1 and "cannot open the CAN bus" in err and "--dry-run" in err


def test_bad_hardware_settings_and_missing_logs_are_exit_2(capsys, tmp_path) -> None:
    code, _, err = run(capsys, "lab", "--dry-run", "--set", "hardware.feedback_period_ms=0")
    assert code == 2 and "hardware.feedback_period_ms = 0 ms is out of range" in err
    code, _, err = run(capsys, "replay", "/nonexistent/frames.asc")
    assert code == 2 and err.count("\n") == 1
    csv_file = tmp_path / "state.csv"
    csv_file.write_text("time_s,armed\n0.0,1\n")
    code, _, err = run(capsys, "replay", str(csv_file))
    assert code == 2 and "python-can cannot read it as a .csv log" in err
    empty = tmp_path / "empty.asc"
    empty.write_text("garbage\n")
    code, _, err = run(capsys, "replay", str(empty))
    assert code == 2 and "no CAN frames in it" in err


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_holds_resets_and_leaves_readable_logs(stop, tmp_path) -> None:
    """Ctrl-C or SIGTERM in the middle of a run: exit 130, every driver held and reset, and
    both logs readable up to the end."""
    process = subprocess.Popen(
        long_dry_run(tmp_path),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    state = tmp_path / "state.csv"
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        if state.is_file() and state.read_text().count("\n") > 20:
            break
        time.sleep(0.05)
    rows_before = state.read_text().count("\n")
    assert rows_before > 20  # flushed as it goes
    process.send_signal(stop)
    # A wide bound: on a loaded machine the dry run may still be compiling the kernels of
    # its stop when the signal comes (the full suite once took more than 30 s here).
    _, err = process.communicate(timeout=120)
    assert process.returncode == (130 if stop == signal.SIGINT else 143), err
    assert "interrupted: holding and resetting the drivers" in err
    assert "Traceback" not in err
    decoded = replay(tmp_path / "frames.asc")
    assert all(d.holds == 1 and 2 <= d.resets <= 4 for d in decoded.drivers.values())
    with state.open() as file:
        rows = list(csv.DictReader(file))
    assert len(rows) >= rows_before - 1
    assert not (tmp_path / "summary.json").exists()


def test_replay_reads_a_log_a_crash_left_open(tmp_path) -> None:
    """An ASC log whose writer never closed (no footer) still decodes."""
    code = (
        "import can, sys\n"
        "from systems.lab_logs import FrameLog\n"
        "log = FrameLog(__import__('pathlib').Path(sys.argv[1]))\n"
        "for k in range(5):\n"
        "    log(can.Message(timestamp=1.0 + k, arbitration_id=0x01B, is_extended_id=False,"
        " data=bytes([0, 100, 0, 0, 0, 0, 1, k])))\n"
        "log.flush()\n"
        "import os; os._exit(0)\n"
    )
    path = tmp_path / "frames.asc"
    subprocess.run([sys.executable, "-c", code, str(path)], check=True)
    assert "End TriggerBlock" not in path.read_text()
    decoded = replay(path)
    (driver,) = decoded.drivers.values()
    assert driver.feedback_frames == 5 and driver.last_position_qc == 260
    assert driver.peak_current_mA == 100
    assert decoded.duration_s == pytest.approx(4.0)
