"""Real-time factor of the simulated station holding a load (the Drake-plant issue).

Each run builds the default station (not timed), hangs ``station.payload_kg`` at the end
of the straight arm and simulates 2 s while the controller holds it horizontal: the drop,
the swing and the settling. m = 2 at the default radius has the target RTF >= 60; the
same with a 10 ms plant step shows the trade of accuracy for speed; m = 6, target
RTF >= 30, is measured at the largest radius, where the prototype's springs still hold a
six-segment arm horizontal (at 40 mm its S-shaped bends fold). Besides the wall-clock
RTF, the RTF in the process's CPU time is saved: on a shared VM it leaves out the time the
machine ran other work. One more run under cProfile gives the profile: the functions that
take the most time, as shares of the run.
"""

from __future__ import annotations

import cProfile
import pstats
import time

import numpy as np

from benchmarks.timing import figure
from systems.simulation import StationSimulation
from vdscsm_drake.params import load_params

SIMULATED_S = 2.0


def run(*, quick: bool) -> list[dict]:
    repeats = 1 if quick else 7
    duration = 0.2 if quick else SIMULATED_S
    results = []
    # (overrides, the target real-time factor or None)
    cases = (
        ([], 60.0),
        (["station: {plant_time_step_s: 0.01}"], None),
        (["chain: {num_segments: 6}", "unit: {radius_m: 0.06}"], 30.0),
    )
    for overrides, target in cases:
        params = load_params(overrides=overrides)
        factors, cpu_factors = [], []
        for _ in range(repeats):
            simulation = StationSimulation(params)
            started, started_cpu = time.perf_counter(), time.process_time()
            simulation.advance(duration_s=duration)
            factors.append(duration / (time.perf_counter() - started))
            cpu_factors.append(duration / (time.process_time() - started_cpu))
        stats = {
            "median": float(np.median(factors)),
            "min": float(np.min(factors)),
            "max": float(np.max(factors)),
            "runs": repeats,
        }
        name = (
            f"station real-time factor, m={params.chain.num_segments},"
            f" r={params.unit.radius_m * 1e3:.0f} mm, {params.station.payload_kg * 1e3:.0f} g,"
            f" plant step {params.station.plant_time_step_s * 1e3:g} ms, {duration:g} s"
        )
        results.append(
            figure(
                name,
                "x real time",
                stats,
                target=None
                if target is None
                else f">= {target:g} (m = {params.chain.num_segments})",
                met=None if target is None or quick else stats["median"] >= target,
                plant_time_step_s=params.station.plant_time_step_s,
                control_period_s=params.station.control_period_s,
                cpu_time_real_time_factor_median=float(np.median(cpu_factors)),
                profile=_profile(params, duration),
            )
        )
    return results


def _profile(params, duration: float, top: int = 8) -> list[dict]:
    """The ``top`` functions by own time in one run, with their share and call counts."""
    simulation = StationSimulation(params)
    profiler = cProfile.Profile()
    profiler.enable()
    simulation.advance(duration_s=duration)
    profiler.disable()
    stats = pstats.Stats(profiler)
    total = sum(entry[2] for entry in stats.stats.values())  # own time of every function
    rows = sorted(stats.stats.items(), key=lambda item: item[1][2], reverse=True)[:top]
    return [
        {
            "function": f"{func[0].split('/')[-1]}:{func[1]}({func[2]})",
            "calls": int(entry[1]),
            "own_time_share": entry[2] / total,
        }
        for func, entry in rows
    ]
