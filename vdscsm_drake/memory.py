"""Keeping freed memory for reuse, so that batched numpy work does not page-fault.

Batched kinematics allocate and free temporaries of a few MB on every call. glibc's malloc
serves blocks above its mmap threshold (128 kB at first, adapting up to 32 MB) with fresh
``mmap`` pages and gives freed heap tops back to the kernel, so the next call touches
fresh pages again; on virtual machines every such page fault costs microseconds, and at
N = 10^4 configurations they were 40 % of the time of forward kinematics. Raising the mmap
and trim thresholds keeps that memory in the process for reuse.

This is a process-wide setting, so the library never applies it on its own: the ``vdscsm``
command and the benchmarks call ``keep_freed_memory()`` at start-up, and a program that
runs large batches can do the same. ``VDSCSM_KEEP_FREED_MEMORY=0`` turns it off for all
of them. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def keep_freed_memory(*, threshold_bytes: int = 256 * 1024 * 1024) -> bool:
    """Asks glibc to serve blocks below ``threshold_bytes`` from its heap and to keep up to
    twice that much freed memory; returns whether the setting took effect."""
    if os.environ.get("VDSCSM_KEEP_FREED_MEMORY", "1") == "0":
        return False
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False  # not glibc
    return bool(mallopt(_M_MMAP_THRESHOLD, threshold_bytes)) and bool(
        mallopt(_M_TRIM_THRESHOLD, 2 * threshold_bytes)
    )
