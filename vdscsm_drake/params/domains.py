"""Parameter domains, declared once in each field's metadata, and the one validator.

A field's domain is ``field(default=..., metadata=domain(Range(...), ...))``. A bound of a
``Range`` is a number or a function of the whole ``Params`` (another field's value): the
fields of every parameter class are declared in an order where such a field comes after
the fields its bounds read, and ``validate_params`` checks them in declaration order, so
every bound has been checked itself before it is used.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from vdscsm_drake.errors import InputError, check_in_range

if TYPE_CHECKING:
    from vdscsm_drake.params.root import Params

# Physical domains of loads and runs, here once for the parameters and the CLI: what the
# arm could ever carry (10x the paper's heaviest load), and runs of at most an hour.
MAX_END_MASS_KG = 10.0
MAX_END_FORCE_N = 100.0
MAX_END_TORQUE_N_M = 10.0
MAX_GRAVITY_M_PER_S2 = 100.0
MAX_DURATION_S = 3600.0

_DOMAIN = "vdscsm_domain"

Bound = float | Callable[["Params"], float]


class Domain(Protocol):
    """What a field's value must satisfy; raises InputError naming ``name``."""

    def check(self, *, name: str, value: object, params: Params) -> None: ...


@dataclass(frozen=True)
class Range:
    """A number, or every element of a list, in [low, high] (``low_open``/``high_open``
    exclude an end; an infinite end is always excluded). ``at_most_one``: a list of one
    value or none (an optional value)."""

    low: Bound = -math.inf
    high: Bound = math.inf
    unit: str = ""
    low_open: bool = False
    high_open: bool = False
    hint: str = ""
    at_most_one: bool = False

    def check(self, *, name: str, value: object, params: Params) -> None:
        if self.at_most_one and len(value) > 1:  # type: ignore[arg-type]
            raise InputError(f"{name} takes one value or none")
        low = self.low(params) if callable(self.low) else self.low
        high = self.high(params) if callable(self.high) else self.high
        check_in_range(
            name,
            value,  # type: ignore[arg-type]
            low=low,
            high=high,
            unit=self.unit,
            low_open=self.low_open or math.isinf(low),
            high_open=self.high_open or math.isinf(high),
            hint=self.hint,
        )


def positive(unit: str = "") -> Range:
    """(0, inf)."""
    return Range(low=0.0, unit=unit, low_open=True)


def non_negative(unit: str = "") -> Range:
    """[0, inf)."""
    return Range(low=0.0, unit=unit)


@dataclass(frozen=True)
class OneOf:
    """One of a few names."""

    choices: tuple[str, ...]

    def check(self, *, name: str, value: object, params: Params) -> None:
        if value not in self.choices:
            raise InputError(
                f"{name} = {value!r} is not one of {', '.join(map(repr, self.choices))}"
            )


@dataclass(frozen=True)
class SegmentBends:
    """2m segment bends [phi_1, psi_1, ..., phi_m, psi_m] within the joint limit, or none."""

    def check(self, *, name: str, value: object, params: Params) -> None:
        check_segment_bends(
            name,
            value,  # type: ignore[arg-type]
            num_segments=params.chain.num_segments,
            joint_limit_rad=params.chain.joint_limit_rad,
        )


@dataclass(frozen=True)
class EndTarget:
    """An end point [x, y, z] [m] within the arm's reach, or none; only with
    ``station.control_target`` "end_position"."""

    def check(self, *, name: str, value: object, params: Params) -> None:
        chain = params.chain
        check_end_target(
            name,
            value,  # type: ignore[arg-type]
            reach_m=2 * chain.num_segments * (chain.d_a_m + chain.d_b_m),
        )
        if len(value):  # type: ignore[arg-type]
            check_end_mode(name, control_target=params.station.control_target)


@dataclass(frozen=True)
class Rule:
    """A check that is not a range (e.g. a relation between fields): ``function(name,
    value, params)`` raises InputError."""

    function: Callable[[str, object, Params], None]

    def check(self, *, name: str, value: object, params: Params) -> None:
        self.function(name, value, params)


def domain(*checks: Domain) -> dict[str, tuple[Domain, ...]]:
    """A field's metadata: the checks its value must pass, in order."""
    return {_DOMAIN: checks}


def validate_params(params: Params) -> None:
    """Raises InputError at the first field outside its domain, naming field, value, range:
    every field of every parameter class, nested ones and list items included, in
    declaration order."""
    _validate(params, prefix="", params=params)


def _validate(node: object, *, prefix: str, params: Params) -> None:
    for item in dataclasses.fields(node):  # type: ignore[arg-type]
        name, value = f"{prefix}{item.name}", getattr(node, item.name)
        for check in item.metadata.get(_DOMAIN, ()):
            check.check(name=name, value=value, params=params)
        if dataclasses.is_dataclass(value):
            _validate(value, prefix=f"{name}.", params=params)
        elif isinstance(value, list):
            for index, entry in enumerate(value):
                if dataclasses.is_dataclass(entry):
                    _validate(entry, prefix=f"{name}[{index}].", params=params)


def check_end_mode(name: str, *, control_target: str) -> None:
    """InputError unless ``control_target`` is "end_position": ``name`` is an end target."""
    if control_target != "end_position":
        raise InputError(
            f"{name} is an end target: it needs station.control_target: end_position"
            f" (it is {control_target!r})"
        )


def check_end_target(
    name: str, values: Sequence[float], *, reach_m: float, allow_empty: bool = True
) -> None:
    """InputError unless ``values`` are an end point [x, y, z] in the arm frame no farther
    than ``reach_m`` from the first joint (or none, when ``allow_empty``) [m]."""
    shape = np.shape(values)
    if shape != (3,) and (not allow_empty or shape not in ((0,), ())):
        raise InputError(
            f"{name} has shape {shape}: expected 3 values [x, y, z] [m]"
            f"{' or none' if allow_empty else ''}"
        )
    check_in_range(name, values, unit="m")
    if len(values) and np.linalg.norm(values) > reach_m:
        raise InputError(
            f"{name} = {list(values)} m is {np.linalg.norm(values) * 1e3:.1f} mm from the first"
            f" joint: beyond the arm's reach of {reach_m * 1e3:.1f} mm"
        )


def check_segment_bends(
    name: str,
    values: Sequence[float],
    *,
    num_segments: int,
    joint_limit_rad: float,
    allow_empty: bool = True,
) -> None:
    """InputError unless ``values`` are 2m segment bends [phi_1, psi_1, ..., phi_m, psi_m]
    within +-``joint_limit_rad`` (or none, when ``allow_empty``) [rad]."""
    count = 2 * num_segments
    shape = np.shape(values)
    if shape != (count,) and (not allow_empty or shape not in ((0,), ())):
        raise InputError(
            f"{name} has shape {shape}: expected {count} values (2m,"
            f" [phi_1, psi_1, ..., phi_m, psi_m]){' or none' if allow_empty else ''}"
        )
    check_in_range(
        name,
        values,
        low=-joint_limit_rad,
        high=joint_limit_rad,
        unit="rad",
        hint="chain.joint_limit_rad",
    )
