"""The digital twin in lockstep (the twin issue): a dry run's speed and the host's cycle.

Each run opens the twin (``!SimulatedDrivers``, physics "plant", lockstep: 3m + 1
drivers, the 100 Hz host loop, the plant at its default step), arms it and runs the
station on it for ``SIMULATED_S`` while it holds 200 g; the real-time factor is the
simulated time over the wall time of that run (the start-up is not timed). The host's
own cycle (``HardwareInterface.cycle``: poll, checks, commands, log; the twin's physics
runs inside the clock's wait before it, not in it) is timed cycle by cycle, for its p50
and p99 beside the CAN suite's figures. m = 2 has the target RTF >= 10; m = 6 is
reported at its largest radius (as in the station suite).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from benchmarks.timing import figure
from systems.hardware import HardwareInterface, Measurement, open_hardware
from systems.simulation import StationSimulation
from vdscsm_drake.params import Params, load_params

SIMULATED_S = 2.0
TWIN = "hardware: {bus: !SimulatedDrivers {reset_time_s: 0.05}, startup_wait_s: 0.06}"


def run(*, quick: bool) -> list[dict]:
    repeats, duration = (1, 0.2) if quick else (5, SIMULATED_S)
    results = []
    for overrides, target in (
        ([], 10.0),
        (["chain: {num_segments: 6}", "unit: {radius_m: 0.06}"], None),
    ):
        params = load_params(overrides=[TWIN, *overrides])
        factors, cycles_us = [], []
        for _ in range(repeats):
            factor, cycles = _one_run(params, duration)
            factors.append(factor)
            cycles_us += cycles
        m = params.chain.num_segments
        stats = {
            "median": float(np.median(factors)),
            "min": float(np.min(factors)),
            "max": float(np.max(factors)),
            "runs": repeats,
        }
        results.append(
            figure(
                f"lockstep twin real-time factor, m={m}, {3 * m + 1} drivers, {duration:g} s",
                "x real time",
                stats,
                target=None if target is None else f">= {target:g} (m = 2)",
                met=None if target is None or quick else stats["median"] >= target,
            )
        )
        samples = np.array(cycles_us)
        results.append(
            figure(
                f"host cycle time in the lockstep twin, m={m}, {3 * m + 1} drivers",
                "us",
                {
                    "median": float(np.median(samples)),
                    "p10": float(np.percentile(samples, 10)),
                    "p90": float(np.percentile(samples, 90)),
                    "p99": float(np.percentile(samples, 99)),
                    "runs": len(samples),
                },
            )
        )
    return results


def _one_run(params: Params, duration_s: float) -> tuple[float, list[float]]:
    """The real-time factor of one armed run and the host's cycle times in it [us]."""
    interface = open_hardware(params)
    cycles: list[float] = []
    timed = _timed_cycles(interface, cycles)
    try:
        simulation = StationSimulation(params, interface=interface)
        interface.enable_motion()
        started = time.perf_counter()
        simulation.advance(duration_s=duration_s)
        factor = duration_s / (time.perf_counter() - started)
    finally:
        timed()
        interface.close()
    return factor, cycles


def _timed_cycles(interface: HardwareInterface, cycles: list[float]) -> Callable[[], None]:
    """Times every ``interface.cycle`` into ``cycles``; returns the undo."""
    original = interface.cycle

    def cycle(**kwargs: object) -> Measurement:
        started = time.perf_counter_ns()
        measured = original(**kwargs)
        cycles.append((time.perf_counter_ns() - started) / 1e3)
        return measured

    interface.cycle = cycle

    def undo() -> None:
        del interface.cycle

    return undo
