"""Numerical helpers for the tests: central differences and random joint angles.

The model's analytic derivatives (Jacobians, Hessians, stiffness matrices) are checked
against ``central_difference``; random poses come from ``random_angles``. Import them as
``from tests.numerics import central_difference, random_angles``; ``conftest.py`` keeps
only fixtures.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vdscsm_drake.arm import Arm

Array = NDArray[np.float64]


@overload
def central_difference(
    f: Callable[[Array], tuple[ArrayLike, ...]],
    x: ArrayLike,
    *,
    step: ArrayLike,
    elementwise: bool = False,
) -> tuple[Array, ...]: ...


@overload
def central_difference(
    f: Callable[[Array], ArrayLike],
    x: ArrayLike,
    *,
    step: ArrayLike,
    elementwise: bool = False,
) -> Array: ...


def central_difference(
    f: Callable[[Array], ArrayLike | tuple[ArrayLike, ...]],
    x: ArrayLike,
    *,
    step: ArrayLike,
    elementwise: bool = False,
) -> Array | tuple[Array, ...]:
    """The derivative of ``f`` at ``x`` by central differences, (f(x + h) - f(x - h)) / 2h.

    Two kinds of argument:

    - a vector (the default): the last axis of ``x`` holds the n coordinates, and any
      leading axes are a batch of points that ``f`` maps one by one (as the model's batched
      functions map poses q of shape (N, 4m)). Each coordinate k is stepped by +-h_k
      alone, and the result has f's shape plus a last axis of n columns: column k is
      df/dx_k, so ``result[..., k]`` is comparable to an analytic ``J[..., k]``.
    - scalars: a 0-d ``x``, or any ``x`` with ``elementwise=True``, where each entry is its
      own scalar argument (``f`` acts entry by entry). All entries are stepped at once and
      the result has f's shape: the derivative at each entry. No column axis is added.

    ``step`` has no default: like a tolerance, it belongs to the check. It is one h for
    every coordinate, or for a vector argument one h_k per coordinate, shape (n,).

    ``f`` may return an array (a float for a scalar function) or a tuple of arrays, which
    are differenced from the same two evaluations; then a tuple of derivatives comes back,
    in the same order.
    """
    x = np.asarray(x, dtype=float)
    if elementwise or x.ndim == 0:
        h = float(step)
        return _quotient(f(x + h), f(x - h), 2.0 * h)
    n = x.shape[-1]
    steps = np.broadcast_to(np.asarray(step, dtype=float), (n,))
    columns = []
    for k in range(n):
        dx = np.zeros(n)
        dx[k] = steps[k]
        columns.append(_quotient(f(x + dx), f(x - dx), 2.0 * steps[k]))
    if isinstance(columns[0], tuple):
        return tuple(np.stack(parts, axis=-1) for parts in zip(*columns, strict=True))
    return np.stack(columns, axis=-1)


def _quotient(
    plus: ArrayLike | tuple[ArrayLike, ...], minus: ArrayLike | tuple[ArrayLike, ...], span: float
) -> Array | tuple[Array, ...]:
    if isinstance(plus, tuple):
        assert isinstance(minus, tuple) and len(plus) == len(minus)
        return tuple(_quotient(p, m, span) for p, m in zip(plus, minus, strict=True))
    return (np.asarray(plus, dtype=float) - np.asarray(minus, dtype=float)) / span


def random_angles(arm: Arm, rng: np.random.Generator, count: int) -> Array:
    """Joint angles drawn uniformly inside the joint limits [rad], shape (count, 4m)."""
    limit = arm.joint_limit_rad
    return rng.uniform(-limit, limit, (count, arm.num_angles))
