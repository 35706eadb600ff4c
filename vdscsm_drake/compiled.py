"""``kernel``: the one way a hot path is compiled (numba's ``njit``, cached on disk).

A kernel is a plain function written in the subset of Python and numpy that numba
compiles: loops over small arrays, no Python objects, positional arguments only (numba has
no keyword-only ones; the typed keyword-only function that calls a kernel is the public
API). It is written once and serves both a single configuration and a batch (a loop over
the batch inside the kernel).

- numba is imported, and the kernel compiled or loaded from numba's on-disk cache, at the
  kernel's first call, so that a command that runs no kernel does not pay numba's import
  (about half a second) and a second process start pays no compile (``cache=True``).
- The cache lives in ``numba-<hash>`` under ``~/.cache/vdscsm-drake`` (``$XDG_CACHE_HOME``
  if set, ``$NUMBA_CACHE_DIR`` if that is set), the hash taken over every source file of
  ``vdscsm_drake`` and ``systems`` and the versions of Python, numpy and numba: numba
  checks only a kernel's own file, so a kernel compiled against an edited constant or
  kernel of another file would otherwise be loaded stale.
- Kernels call each other as ordinary functions; inside compiled code the call is a
  compiled call.
- ``NUMBA_DISABLE_JIT=1`` runs every kernel as the plain Python it is written in, to step
  through it in a debugger; the results are the same, only slower.
- ``interpreted_kernels()`` does the same inside a ``with`` block without importing numba
  at all: for a command that evaluates a handful of configurations, where numba's start
  (its import and its compiler's, about a second) costs more than interpreting them.
- ``writable(x)``: kernels take C-contiguous, writable float arrays; a read-only view (of
  ``np.broadcast_to``, say) would compile a second copy of the kernel.

The floating-point semantics are numpy's (``error_model="numpy"``: 1/0 is inf, not an
exception) and ``fastmath`` is off, so compiled and pure-Python kernels agree to the
rounding of the same IEEE operations.
"""

import contextlib
import functools
import hashlib
import os
import platform
import sys
import threading
from collections.abc import Callable, Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

_interpreting = False
_compile_lock = threading.Lock()


class Kernel:
    """A function compiled by numba at its first call (see the module docstring)."""

    def __init__(self, function: Callable) -> None:
        functools.update_wrapper(self, function)
        self.py_func = function
        self._compiled: Callable | None = None

    def compiled(self) -> Callable:
        """The numba dispatcher (the plain function under ``NUMBA_DISABLE_JIT=1``)."""
        if self._compiled is None:
            with _compile_lock:
                if self._compiled is None:
                    numba = _numba()
                    self._compiled = numba.njit(cache=True, nogil=True, error_model="numpy")(
                        self.py_func
                    )
                    # Later calls through the defining module go straight to the dispatcher.
                    module = sys.modules[self.py_func.__module__]
                    if getattr(module, self.py_func.__name__, None) is self:
                        setattr(module, self.py_func.__name__, self._compiled)
        return self._compiled

    def __call__(self, *args: Any) -> Any:
        if _interpreting:
            return self.py_func(*args)
        return self.compiled()(*args)


def kernel(function: Callable) -> Kernel:
    """``function`` as a ``Kernel``: compiled with numba at its first call, cached on disk."""
    return Kernel(function)


@contextlib.contextmanager
def interpreted_kernels() -> Iterator[None]:
    """Inside the block, kernels not yet compiled in this process run as plain Python."""
    global _interpreting
    before, _interpreting = _interpreting, True
    try:
        yield
    finally:
        _interpreting = before


_FLOAT64 = np.dtype(np.float64)


def writable(array: object) -> np.ndarray:
    """``array`` as a C-contiguous, writable float array (a copy only where needed; a
    few times faster than ``np.require`` on the arrays that need none)."""
    # ``carray``: C-contiguous, aligned and writable; float64 is one dtype object.
    if type(array) is np.ndarray and array.dtype is _FLOAT64 and array.flags.carray:
        return array
    return np.array(array, dtype=float, order="C")


@functools.cache
def _numba():
    """numba, imported once, with its cache in this source version's folder and taught
    that a ``Kernel`` inside compiled code is its dispatcher (so kernels compile their
    calls to each other)."""
    import numba
    from numba.extending import typeof_impl

    base = os.environ.get("NUMBA_CACHE_DIR") or Path(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache", "vdscsm-drake"
    )
    numba.config.CACHE_DIR = str(Path(base) / f"numba-{_source_hash()}")

    @typeof_impl.register(Kernel)
    def _typeof_kernel(value: Kernel, context: object) -> object:
        return numba.typeof(value.compiled())

    return numba


def _source_hash() -> str:
    """A digest of the sources of ``vdscsm_drake`` and ``systems`` (its sibling package)
    and of the versions of Python, numpy and numba."""
    digest = hashlib.sha256()
    for package in ("numpy", "numba"):
        digest.update(f"{package} {metadata.version(package)}\n".encode())
    digest.update(platform.python_version().encode())
    here = Path(__file__).resolve().parent
    for folder in (here, here.parent / "systems"):
        for path in sorted(folder.glob("*.py")):
            digest.update(path.name.encode() + path.read_bytes())
    return digest.hexdigest()[:16]
