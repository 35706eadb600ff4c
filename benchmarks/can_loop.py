"""The CAN loop on the host: 7 RMDS drivers (the default arm: 6 cables and the screw) on a
python-can ``virtual`` bus with the simulated drivers (the CAN issue).

- host time per control cycle: one ``HardwareInterface.cycle`` (receive and decode the
  drivers' feedback, update the cache, run the safety checks, encode and send seven
  current-velocity-position frames), armed, holding the start-up pose; the simulated
  drivers are stepped between cycles by hand, outside the timing, so only the host's work
  is measured; once without logs and once logging every frame and cycle as a lab run
  does. Targets: p99 under 0.3 ms without logs (issue 12), under 1 ms with them;
- sustained loop: the same cycle scheduled every 2 ms (500 Hz, feedback every 2 ms) on the
  wall clock for a few seconds with the simulated drivers in their own thread, as in a dry
  run. A deadline is missed when a cycle starts more than one period late. Target: 500 Hz
  with no missed deadline and p99 of the cycle time under 1 ms. A control run steps the
  drivers by hand between cycles instead: deadlines it misses are the machine's
  scheduling, not the drivers' thread. The bus itself is not
  modelled: at 1 Mbit/s the 14 frames of a 7-driver cycle take about 1.7 ms, which leaves
  the real loop about 500 Hz;
- fault latch latency: from injecting a fault (a driver's feedback stopped; a 0xD error
  frame) to the latched fault, with the control loop at 100 Hz and the default
  ``hardware.feedback_timeout_s`` (bounds in ``systems.hardware``: 70 ms, and one control
  period after the error frame: 12 ms with the simulated driver's 1 ms tick).
"""

from __future__ import annotations

import logging
import tempfile
import time
import uuid
from pathlib import Path

import can
import numpy as np

from benchmarks.timing import figure
from systems.hardware import HardwareInterface, rmds_addresses, simulated_drivers
from systems.lab_logs import FrameLog
from systems.rmds_host import RmdsHost
from vdscsm_drake.params import Params, SimulatedDrivers, load_params

FAST_START = (
    "hardware: {bus: !SimulatedDrivers {reset_time_s: 0.02}, startup_wait_s: 0.03,"
    " feedback_period_ms: 2}"
)
LOOP_PERIOD_S = 0.002
# p99 bounds of the host cycle [us]: without logs (issue 12); busy: logging every frame
# and cycle, or in the sustained loop (the drivers' thread shares the core).
CYCLE_P99_US = 300.0
BUSY_CYCLE_P99_US = 1000.0


def _connected(params: Params, *, log_dir: Path | None = None) -> HardwareInterface:
    """A connected, armed interface on a fresh virtual channel with simulated drivers;
    with ``log_dir``, logging every frame and cycle as a lab run does."""
    channel = uuid.uuid4().hex
    addresses = rmds_addresses(params)
    simulator = simulated_drivers(
        params,
        addresses=addresses,
        channel=channel,
        config=SimulatedDrivers(
            reset_time_s=params.hardware.bus.reset_time_s, physics="quasi-static"
        ),
        threaded=True,
    )
    frame_log = None if log_dir is None else FrameLog(log_dir / "frames.asc")
    host = RmdsHost(
        bus=can.Bus(interface="virtual", channel=channel), addresses=addresses, on_frame=frame_log
    )
    interface = HardwareInterface(
        params=params,
        host=host,
        simulator=simulator,
        frame_log=frame_log,
        state_log_path=None if log_dir is None else log_dir / "state.csv",
    )
    interface.connect()
    interface.enable_motion()
    return interface


def _cycle(interface: HardwareInterface, *, lateness_s: float = 0.0) -> None:
    interface.cycle(
        time_s=0.0,
        payout_targets_m=interface.initial_payouts_m,
        screw_motor_speed_rad_per_s=0.0,
        period_s=LOOP_PERIOD_S,
        lateness_s=lateness_s,
    )


def _percentiles_us(samples: list[float]) -> dict[str, float]:
    values = np.asarray(samples) * 1e6
    return {
        "median": float(np.median(values)),
        "p10": float(np.percentile(values, 10)),
        "p90": float(np.percentile(values, 90)),
        "p99": float(np.percentile(values, 99)),
        "runs": len(values),
    }


def host_cycle_time(*, cycles: int, log_dir: Path | None) -> dict:
    interface = _connected(load_params(overrides=[FAST_START]), log_dir=log_dir)
    try:
        interface.simulator.stop()
        samples = []
        for _ in range(cycles):
            started = time.perf_counter()
            _cycle(interface)
            samples.append(time.perf_counter() - started)
            interface.simulator.process()  # the drivers answer, outside the timing
            # Frames to one driver stay 1 ms apart: the host would wait otherwise.
            time.sleep(max(started + LOOP_PERIOD_S - time.perf_counter(), 0.0))
        assert interface.fault is None, interface.fault
        return _percentiles_us(samples)
    finally:
        interface.close()


def sustained_loop(*, duration_s: float, threaded: bool) -> tuple[dict, dict]:
    """The 500 Hz loop; ``threaded``: the drivers in their own thread, else stepped by hand
    after each cycle (the control run: what misses then is the machine's scheduling)."""
    interface = _connected(load_params(overrides=[FAST_START]))
    if not threaded:
        interface.simulator.stop()
    try:
        samples, missed = [], 0
        start = time.perf_counter()
        cycles = int(duration_s / LOOP_PERIOD_S)
        for k in range(cycles):
            due = start + k * LOOP_PERIOD_S
            wait = due - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            began = time.perf_counter()
            missed += began - due > LOOP_PERIOD_S
            _cycle(interface, lateness_s=began - due)
            samples.append(time.perf_counter() - began)
            if not threaded:
                interface.simulator.process()
        rate = cycles / (time.perf_counter() - start)
        faulted = interface.fault is not None
    finally:
        interface.close()
    stats = _percentiles_us(samples)
    loop = {"median": rate, "min": rate, "max": rate, "runs": 1}
    return stats, {**loop, "missed_deadlines": missed, "faulted": faulted}


def fault_latency(*, repeats: int) -> dict[str, dict]:
    """Latency from injection to latch for a stopped feedback and a driver error [ms]."""
    params = load_params(
        overrides=["hardware: {bus: !SimulatedDrivers {reset_time_s: 0.02}, startup_wait_s: 0.03}"]
    )
    kinds = {
        "feedback stopped": lambda sim: setattr(sim.faults[2], "stopped", True),
        "driver error frame": lambda sim: sim.raise_error(3),
    }
    latencies: dict[str, list[float]] = {kind: [] for kind in kinds}
    for kind, inject in kinds.items():
        for _ in range(repeats):
            interface = _connected(params)
            try:
                for _ in range(10):
                    _cycle(interface)
                    time.sleep(0.01)
                injected = time.monotonic()  # the interface's clock
                inject(interface.simulator)
                while interface.fault is None and time.monotonic() < injected + 1.0:
                    _cycle(interface)
                    time.sleep(0.01)
                latched = np.inf if interface.fault is None else interface.fault.time_s
                latencies[kind].append((latched - injected) * 1e3)
            finally:
                interface.close()
    return {
        kind: {
            "median": float(np.median(values)),
            "min": float(np.min(values)),
            "max": float(np.max(values)),
            "runs": len(values),
        }
        for kind, values in latencies.items()
    }


def run(*, quick: bool) -> list[dict]:
    judge = None if quick else True
    cycle = host_cycle_time(cycles=200 if quick else 5000, log_dir=None)
    with tempfile.TemporaryDirectory() as folder:
        logged = host_cycle_time(cycles=200 if quick else 5000, log_dir=Path(folder))
    loop_cycle, loop = sustained_loop(duration_s=0.2 if quick else 10.0, threaded=True)
    _, control = sustained_loop(duration_s=0.2 if quick else 10.0, threaded=False)
    # The injected faults are expected: keep their log lines out of the benchmark's output.
    logging.getLogger("systems.hardware").setLevel(logging.ERROR)
    latency = fault_latency(repeats=1 if quick else 10)
    met_loop = (
        None
        if quick
        else loop["median"] >= 0.99 * (1 / LOOP_PERIOD_S)
        and loop["missed_deadlines"] == 0
        and not loop["faulted"]
        and loop_cycle["p99"] < BUSY_CYCLE_P99_US
    )
    # systems.hardware's bounds: timeout + feedback period + control period; one control
    # period after the error frame, which the driver sends within its 1 ms tick.
    bounds_ms = {"feedback stopped": 50.0 + 10.0 + 10.0, "driver error frame": 10.0 + 1.0 + 1.0}

    def cycle_figure(name: str, stats: dict, *, bound_us: float) -> dict:
        return figure(
            name,
            "us",
            stats,
            target=f"p99 < {bound_us:g}",
            met=None if quick else stats["p99"] < bound_us,
        )

    return [
        cycle_figure(
            "CAN host time per 7-driver cycle (decode 7, check, encode+send 7)",
            cycle,
            bound_us=CYCLE_P99_US,
        ),
        cycle_figure(
            "CAN host time per 7-driver cycle, logging frames (ASC) and state (CSV)",
            logged,
            bound_us=BUSY_CYCLE_P99_US,
        ),
        cycle_figure(
            "CAN host cycle time in the sustained 500 Hz loop (drivers in a thread)",
            loop_cycle,
            bound_us=BUSY_CYCLE_P99_US,
        ),
        figure(
            f"CAN sustained loop rate, 7 drivers, missed deadlines {loop['missed_deadlines']}",
            "Hz",
            loop,
            target=">= 500, none missed",
            met=met_loop,
        ),
        figure(
            "CAN sustained loop rate, drivers stepped between cycles (control), missed"
            f" deadlines {control['missed_deadlines']}",
            "Hz",
            control,
        ),
        *(
            figure(
                f"fault latch latency, {kind} (100 Hz loop, bound {bounds_ms[kind]:g} ms)",
                "ms",
                stats,
                target=f"<= {bounds_ms[kind]:g}",
                met=None if judge is None else stats["max"] <= bounds_ms[kind],
            )
            for kind, stats in latency.items()
        ),
    ]
