"""``kernel``: the one way a hot path is compiled (numba's ``njit``, cached on disk).

A kernel is a plain function written in the subset of Python and numpy that numba
compiles: loops over small arrays, no Python objects, positional arguments only (numba has
no keyword-only ones; the typed keyword-only function that calls a kernel is the public
API). It is written once and serves both a single configuration and a batch (a loop over
the batch inside the kernel).

- numba is imported, and the kernel compiled or loaded from numba's on-disk cache, at the
  kernel's first call, so that a command that runs no kernel does not pay numba's import
  (about half a second) and a second process start pays no compile (``cache=True``).
- The cache lives in ``~/.cache/vdscsm-drake/numba-<hash>`` (``$XDG_CACHE_HOME`` if set;
  ``NUMBA_CACHE_DIR`` overrides it), the hash taken over every source file that defines a
  kernel: numba checks only a kernel's own file, so a caller compiled against an edited
  kernel of another file would otherwise be loaded stale.
- Kernels call each other as ordinary functions; inside compiled code the call is a
  compiled call.
- ``NUMBA_DISABLE_JIT=1`` runs every kernel as the plain Python it is written in, to step
  through it in a debugger; the results are the same, only slower.
- ``interpret_kernels()`` does the same for the rest of a process without importing numba
  at all: for a command that evaluates a handful of configurations, where numba's start
  (its import and its compiler's, about a second) costs more than interpreting them.

The floating-point semantics are numpy's (``error_model="numpy"``: 1/0 is inf, not an
exception) and ``fastmath`` is off, so compiled and pure-Python kernels agree to the
rounding of the same IEEE operations.
"""

import functools
import hashlib
import importlib.util
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


class Kernel:
    """A function compiled by numba at its first call (see the module docstring)."""

    def __init__(self, function: Callable) -> None:
        functools.update_wrapper(self, function)
        self.py_func = function
        self._compiled: Callable | None = None

    def compiled(self) -> Callable:
        """The numba dispatcher (the plain function under ``NUMBA_DISABLE_JIT=1``)."""
        if self._compiled is None:
            numba = _numba()
            self._compiled = numba.njit(cache=True, nogil=True, error_model="numpy")(self.py_func)
            # Later calls through the defining module go straight to the dispatcher.
            module = sys.modules[self.py_func.__module__]
            if getattr(module, self.py_func.__name__, None) is self:
                setattr(module, self.py_func.__name__, self._compiled)
        return self._compiled

    def __call__(self, *args: Any) -> Any:
        if _interpreting:
            return self.py_func(*args)
        return self.compiled()(*args)


_interpreting = False


def interpret_kernels() -> None:
    """Run every kernel as plain Python from now on (see the module docstring); call it
    before the first kernel runs."""
    global _interpreting
    _interpreting = True


def kernel(function: Callable) -> Kernel:
    """``function`` as a ``Kernel``: compiled with numba at its first call, cached on disk."""
    return Kernel(function)


@functools.cache
def _numba():
    """numba, imported once, taught that a ``Kernel`` inside compiled code is its
    dispatcher (so kernels compile their calls to each other)."""
    os.environ.setdefault("NUMBA_CACHE_DIR", str(_cache_folder()))
    import numba
    from numba.extending import typeof_impl

    @typeof_impl.register(Kernel)
    def _typeof_kernel(value: Kernel, context: object) -> object:
        return numba.typeof(value.compiled())

    return numba


def _cache_folder() -> Path:
    """The numba cache folder of this version of the kernels' sources."""
    digest = hashlib.sha256()
    for package in ("vdscsm_drake", "systems"):
        spec = importlib.util.find_spec(package)
        for path in sorted(Path(spec.origin).parent.glob("*.py")) if spec else ():
            source = path.read_bytes()
            if b"@kernel" in source:
                digest.update(path.name.encode() + source)
    home = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(home) / "vdscsm-drake" / f"numba-{digest.hexdigest()[:16]}"
