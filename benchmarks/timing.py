"""Timing helpers shared by the benchmarks: repeated runs, percentiles, machine facts."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from importlib import metadata

import numpy as np


def latency_us(call: Callable[[], object], *, calls: int, warmup: int = 20) -> dict[str, float]:
    """Times ``calls`` single calls one by one; percentiles in microseconds."""
    for _ in range(warmup):
        call()
    samples = np.empty(calls)
    for index in range(calls):
        started = time.perf_counter_ns()
        call()
        samples[index] = (time.perf_counter_ns() - started) / 1e3
    return {
        "median": float(np.median(samples)),
        "p10": float(np.percentile(samples, 10)),
        "p90": float(np.percentile(samples, 90)),
        "p99": float(np.percentile(samples, 99)),
        "runs": calls,
    }


def throughput_per_s(call: Callable[[], object], *, items: int, repeats: int) -> dict[str, float]:
    """Runs a batched ``call`` of ``items`` items ``repeats`` times; items per second."""
    call()  # warm-up
    rates = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        rates.append(items / (time.perf_counter() - started))
    return {
        "median": float(np.median(rates)),
        "min": float(np.min(rates)),
        "max": float(np.max(rates)),
        "runs": repeats,
    }


def figure(
    name: str,
    unit: str,
    stats: dict[str, float],
    *,
    target: str | None = None,
    met: bool | None = None,
    **extra,
) -> dict:
    """One benchmark figure as saved in the JSON and printed in the table."""
    return {"name": name, "unit": unit, **stats, "target": target, "target_met": met, **extra}


def calibration_us() -> float:
    """The median time of a fixed workload of 100 numpy operations on small arrays [us]:
    this VM's speed drifts, so figures from two runs compare after dividing by it."""
    a, b = np.linspace(0.0, 1.0, 24).reshape(4, 6), np.linspace(1.0, 2.0, 4)[:, None]

    def workload() -> None:
        for _ in range(25):
            c = a * b
            c = c + a
            c = np.sqrt(c)
            c.sum(axis=0)

    return latency_us(workload, calls=2000)["median"]


def machine() -> dict[str, object]:
    """The facts a reader needs to compare two benchmark files."""
    versions = {}
    for package in ("drake", "numpy", "scipy", "python-can", "roboticstoolbox-python", "pin"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    affinity = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "cpus_used": affinity,
        "versions": versions,
        "calibration_us": calibration_us(),
    }
