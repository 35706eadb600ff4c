"""The umbrella-skeleton variable-diameter unit (Section II.B, eq. 1, Figs. 3-5).

Each of the twelve rods of length l joins the rim of a disk (radius b, at +-h/2 along the
axis) to a corner block in the mid-plane, so (r - b)^2 + (h/2)^2 = l^2. The paper calls r
the "outer diameter" but quotes radii; r here is the radius of the corner blocks and the
outer diameter is 2 r (conventions note). Functions accept scalars or arrays.

The module functions check the geometric domain 0 <= h <= 2 l (b <= r <= b + l);
``VariableDiameterUnit`` checks the configured operating range instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from vdscsm_drake.compiled import kernel
from vdscsm_drake.errors import check_in_range
from vdscsm_drake.params import UnitParams

# Round-off allowance at the ends of a range, so that r -> h -> r at an end is accepted [m].
_RANGE_TOLERANCE_M = 1e-12


@kernel
def hole_radius(radius, hole_inset):
    """r_c = r - inset: the radius of the cable holes where the corner blocks (or the box
    exit) are at radius r [m], a scalar or an array."""
    return radius - hole_inset


def _radius(h: np.ndarray, l: float, b: float) -> np.ndarray:  # noqa: E741 (the paper's l)
    """eq. (1) without checks: r = sqrt(l^2 - (h/2)^2) + b."""
    return np.sqrt(np.maximum(l * l - 0.25 * h * h, 0.0)) + b


def _h(radius: np.ndarray, l: float, b: float) -> np.ndarray:  # noqa: E741
    """Inverse of eq. (1) without checks: h = 2 sqrt(l^2 - (r - b)^2)."""
    reach = radius - b
    # At the open end (r = b + l) round-off in r - b would leave a spurious h ~ 1e-9 m.
    gap = np.where(l - reach <= 1e-12 * l, 0.0, l * l - reach * reach)
    return 2.0 * np.sqrt(np.maximum(gap, 0.0))


def _slope(h: np.ndarray, l: float) -> np.ndarray:  # noqa: E741
    """dr/dh of eq. (1) without checks: -(h/4) / sqrt(l^2 - (h/2)^2)."""
    with np.errstate(divide="ignore"):
        return -(0.25 * h) / np.sqrt(np.maximum(l * l - 0.25 * h * h, 0.0))


def radius_from_h(*, h_m: np.ndarray | float, rod_length_m: float, disk_radius_m: float):
    """eq. (1): corner-block radius r = sqrt(l^2 - (h/2)^2) + b [m], for 0 <= h <= 2 l.

    The paper's typesetting puts b under the root; with l = 50 mm, b = 10 mm the fully
    open unit (h = 0) must give r = 60 mm, so b is outside it.
    """
    check_in_range("h_m", h_m, low=0.0, high=2.0 * rod_length_m, unit="m", hint="0 <= h <= 2 l")
    return _radius(np.asarray(h_m, dtype=float), rod_length_m, disk_radius_m)


def h_from_radius(*, radius_m: np.ndarray | float, rod_length_m: float, disk_radius_m: float):
    """Inverse of eq. (1): disk distance h = 2 sqrt(l^2 - (r - b)^2) [m], for b <= r <= b + l."""
    check_in_range(
        "radius_m",
        radius_m,
        low=disk_radius_m,
        high=disk_radius_m + rod_length_m,
        unit="m",
        hint="b <= r <= b + l",
        tolerance=_RANGE_TOLERANCE_M,
    )
    return _h(np.asarray(radius_m, dtype=float), rod_length_m, disk_radius_m)


def dradius_dh(*, h_m: np.ndarray | float, rod_length_m: float):
    """Derivative of eq. (1): dr/dh = -(h/4) / sqrt(l^2 - (h/2)^2) [m/m].

    It is 0 at h = 0 (the fully open unit is a toggle: the radius no longer moves with h)
    and tends to -inf as h -> 2 l (the closed unit).
    """
    check_in_range("h_m", h_m, low=0.0, high=2.0 * rod_length_m, unit="m", hint="0 <= h <= 2 l")
    return _slope(np.asarray(h_m, dtype=float), rod_length_m)


@dataclass(frozen=True)
class VariableDiameterUnit:
    """eq. (1) for one configured unit, with its operating range checked on every call.

    A radius or h outside [radius_min_m, radius_max_m] (equivalently [h_min_m, h_max_m])
    is an error that names the range, never a silent clamp.
    """

    rod_length_m: float
    disk_radius_m: float
    radius_min_m: float
    radius_max_m: float

    @classmethod
    def from_params(cls, unit: UnitParams) -> VariableDiameterUnit:
        return cls(
            rod_length_m=unit.rod_length_m,
            disk_radius_m=unit.disk_radius_m,
            radius_min_m=unit.radius_min_m,
            radius_max_m=unit.radius_max_m,
        )

    @cached_property
    def h_min_m(self) -> float:
        """h at the open end of the range (largest radius) [m]."""
        return float(_h(np.asarray(self.radius_max_m), self.rod_length_m, self.disk_radius_m))

    @cached_property
    def h_max_m(self) -> float:
        """h at the closed end of the range (smallest radius) [m]."""
        return float(_h(np.asarray(self.radius_min_m), self.rod_length_m, self.disk_radius_m))

    def check_radius(self, radius_m: np.ndarray | float, *, name: str = "radius_m") -> None:
        """Raises InputError unless every radius lies in the operating range."""
        check_in_range(
            name,
            radius_m,
            low=self.radius_min_m,
            high=self.radius_max_m,
            unit="m",
            hint="the operating range unit.radius_min_m to unit.radius_max_m",
            tolerance=_RANGE_TOLERANCE_M,
        )

    def check_h(self, h_m: np.ndarray | float, *, name: str = "h_m") -> None:
        """Raises InputError unless every h lies in the operating range."""
        check_in_range(
            name,
            h_m,
            low=self.h_min_m,
            high=self.h_max_m,
            unit="m",
            hint="h at unit.radius_max_m to h at unit.radius_min_m",
            tolerance=_RANGE_TOLERANCE_M,
        )

    def radius_m(self, *, h_m: np.ndarray | float):
        """eq. (1) inside the operating range [m]."""
        self.check_h(h_m)
        return _radius(np.asarray(h_m, dtype=float), self.rod_length_m, self.disk_radius_m)

    def h_m(self, *, radius_m: np.ndarray | float):
        """Inverse of eq. (1) inside the operating range [m]."""
        self.check_radius(radius_m)
        return _h(np.asarray(radius_m, dtype=float), self.rod_length_m, self.disk_radius_m)

    def dradius_dh(self, *, h_m: np.ndarray | float):
        """dr/dh of eq. (1) inside the operating range [m/m] (see ``dradius_dh``)."""
        self.check_h(h_m)
        return _slope(np.asarray(h_m, dtype=float), self.rod_length_m)
