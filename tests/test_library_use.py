"""The hardware used from a script rather than the CLI: a stop signal still runs the
stop, an interface left open is stopped at exit, a long radius change does not trip the
screw's following error, and a closed interface cannot be armed again."""

import subprocess
import sys
import time
from pathlib import Path

import pytest

from systems.lab_logs import replay
from systems.simulation import StationSimulation
from tests.can_rig import rig_params
from vdscsm_drake.errors import HardwareError

SCRIPT = """
import sys, time
from pathlib import Path
from systems.hardware import open_hardware
from systems.lab_logs import LogFolder
from systems.simulation import StationSimulation
from vdscsm_drake.params import load_params

params = load_params(overrides=[
    "hardware: {bus: !SimulatedDrivers {reset_time_s: 0.05}, startup_wait_s: 0.06,"
    " feedback_timeout_s: 0.3, deadline_s: 0.5}"])
log = LogFolder(Path(sys.argv[1]))
interface = open_hardware(params, log=log)
simulation = StationSimulation(params, interface=interface)
interface.enable_motion()
if sys.argv[2] == "exit":
    simulation.advance(duration_s=0.3)
    sys.exit(0)  # no close(): the interpreter's exit stops the drivers
with interface:
    simulation.advance(duration_s=60.0)
"""


def _every_driver_held_then_reset(folder: Path) -> None:
    decoded = replay(folder / "frames.asc")
    assert len(decoded.drivers) == 7
    for driver in decoded.drivers.values():
        assert driver.motion_commands > 10  # it ran
        assert driver.holds == 1 and driver.resets >= 2  # start-up, then the stop


def test_sigterm_in_a_script_stops_the_drivers_and_raises(tmp_path) -> None:
    process = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(tmp_path), "run"],
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        state = tmp_path / "state.csv"
        if state.exists() and state.read_text().count("\n") > 30:
            break
        time.sleep(0.05)
    process.terminate()
    _, err = process.communicate(timeout=30)
    assert process.returncode == 1 and "Interrupted: SIGTERM" in err  # a KeyboardInterrupt
    _every_driver_held_then_reset(tmp_path)


def test_an_interface_left_open_is_stopped_at_exit(tmp_path) -> None:
    process = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path), "exit"], capture_output=True, timeout=120
    )
    assert process.returncode == 0, process.stderr
    _every_driver_held_then_reset(tmp_path)


def test_a_full_radius_change_does_not_trip_the_screw(rig) -> None:
    """40 to 59 mm with a 10 mm lead (3 s): the rod target moves at 0.8 of the speed cap,
    so the motor keeps up with it."""
    params = rig_params("screw: {lead_m: 0.01}")
    with rig.interface(params) as interface:
        simulation = StationSimulation(params, interface=interface)
        interface.enable_motion()
        simulation.command(radius_m=0.059)
        simulation.advance(duration_s=5.0)
        assert interface.fault is None, interface.fault
        assert simulation.snapshot().radius_m == pytest.approx(0.059, abs=3e-4)


def test_a_closed_or_stopped_interface_cannot_be_armed(rig) -> None:
    interface = rig.interface()
    interface.enable_motion()
    interface.enable_motion()  # already armed: nothing more
    interface.disable_motion()
    with pytest.raises(HardwareError, match="open the hardware again"):
        interface.enable_motion()
    interface.close()
    with pytest.raises(HardwareError, match="open the hardware again"):
        interface.enable_motion()
