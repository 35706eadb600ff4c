"""The screw mechanism that opens and closes every unit (Section II.B, conventions note).

One front motor turns the threaded rods of all 2m units through its gearhead (the universal
joints also act as shaft couplings), so all units change together. In each unit the central
disk rides the rod, a screw of lead p (m per rod turn).

Kinematics: the rod angle is zero at the closed end of the operating range (h = h_max,
r = r_min); turning it forward moves the central disk towards the base disk,

    dh = -p * d(rod angle) / (2 pi),

so h falls and the radius grows.

Statics, by virtual work with screw efficiency eta:

    F_axial = 2 pi eta tau_rod / p,        F_radial * |dr| = F_axial * |dh|,

where F_radial is the sum of the radial forces at the three corner blocks of one unit. As
h -> 0 the unit becomes a toggle: dr/dh -> 0, so the radial force per unit of rod torque
grows without bound while the radius hardly moves per turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from vdscsm_drake.errors import check_in_range
from vdscsm_drake.params import Params
from vdscsm_drake.variable_diameter_unit import VariableDiameterUnit

CORNER_BLOCKS_PER_UNIT = 3
# |dr/dh| below which a unit is reported as near its toggle (mechanical advantage
# |dh/dr| above 10): a rod turn then changes the radius by less than a tenth of the lead.
TOGGLE_DR_DH = 0.1


@dataclass(frozen=True)
class ScrewMechanism:
    """Rod angle <-> h <-> r for the configured unit and screw, range-checked."""

    unit: VariableDiameterUnit
    lead_m: float
    efficiency: float
    motor_gear_ratio: float
    gearhead_efficiency: float
    num_units: int

    @classmethod
    def from_params(cls, params: Params) -> ScrewMechanism:
        return cls(
            unit=VariableDiameterUnit.from_params(params.unit),
            lead_m=params.screw.lead_m,
            efficiency=params.screw.efficiency,
            motor_gear_ratio=params.screw.motor.gear_ratio,
            gearhead_efficiency=params.screw.motor.gearhead_efficiency,
            num_units=2 * params.chain.num_segments,
        )

    @cached_property
    def rod_angle_max_rad(self) -> float:
        """Rod angle at the open end of the range [rad]."""
        return self.rod_angle_rad(h_m=self.unit.h_min_m)

    def h_m(self, *, rod_angle_rad: np.ndarray | float):
        """h from the rod angle (zero at the closed end of the range) [m]."""
        h = self.unit.h_max_m - self.lead_m * np.asarray(rod_angle_rad, dtype=float) / (2 * math.pi)
        self.unit.check_h(h, name="h_m (from rod_angle_rad)")
        return h

    def rod_angle_rad(self, *, h_m: np.ndarray | float):
        """Rod angle that gives h, counted from the closed end of the range [rad]."""
        self.unit.check_h(h_m)
        return (self.unit.h_max_m - np.asarray(h_m, dtype=float)) * 2 * math.pi / self.lead_m

    def rod_angle_for_radius_rad(self, *, radius_m: np.ndarray | float):
        """Rod angle that gives the radius r (eq. 1 inverted, then the lead) [rad]."""
        return self.rod_angle_rad(h_m=self.unit.h_m(radius_m=radius_m))

    def radius_at_rod_angle_m(self, *, rod_angle_rad: np.ndarray | float):
        """Corner-block radius at a rod angle (the lead, then eq. 1) [m]."""
        return self.unit.radius_m(h_m=self.h_m(rod_angle_rad=rod_angle_rad))

    def turns_from_closed(self, *, radius_m: np.ndarray | float):
        """Rod turns from the closed end of the range to this radius [turn]."""
        return self.rod_angle_for_radius_rad(radius_m=radius_m) / (2 * math.pi)

    def travel_time_s(
        self, *, from_radius_m: float, to_radius_m: float, motor_speed_rad_per_s: float
    ) -> float:
        """How long the screw takes from one radius to another with its motor at this
        speed [s]: the rod turns between them times the gear ratio, over the speed."""
        check_in_range(
            "motor_speed_rad_per_s", motor_speed_rad_per_s, low=0.0, unit="rad/s", low_open=True
        )
        turns = abs(
            self.turns_from_closed(radius_m=to_radius_m)
            - self.turns_from_closed(radius_m=from_radius_m)
        )
        return float(2 * math.pi * turns * self.motor_gear_ratio / motor_speed_rad_per_s)

    def radius_rate_m_per_s(
        self, *, h_m: np.ndarray | float, rod_speed_rad_per_s: np.ndarray | float
    ):
        """dr/dt = dr/dh * dh/dt with dh/dt = -p * rod speed / (2 pi) [m/s]."""
        dh_dt = -self.lead_m * np.asarray(rod_speed_rad_per_s, dtype=float) / (2 * math.pi)
        return self.unit.dradius_dh(h_m=h_m) * dh_dt

    def statics(
        self, *, motor_torque_N_m: np.ndarray | float, h_m: np.ndarray | float
    ) -> ScrewStatics:
        """Forces in one unit when the screw motor applies ``motor_torque_N_m``.

        The gearhead multiplies the motor torque by its ratio and efficiency; the rod then
        drives all ``num_units`` units in series, and each is assumed to take an equal share
        (units of one arm are identical and move together).
        """
        rod_torque = (
            np.asarray(motor_torque_N_m, dtype=float)
            * self.motor_gear_ratio
            * self.gearhead_efficiency
            / self.num_units
        )
        axial = 2 * math.pi * self.efficiency * rod_torque / self.lead_m
        slope = np.abs(self.unit.dradius_dh(h_m=h_m))
        with np.errstate(divide="ignore"):
            advantage = 1.0 / slope  # |dh/dr|, inf at the toggle h = 0
        with np.errstate(invalid="ignore"):
            radial = np.where(axial == 0.0, 0.0, axial * advantage)
        return ScrewStatics(
            rod_torque_per_unit_N_m=rod_torque,
            axial_force_N=axial,
            radial_force_per_unit_N=radial,
            radial_force_per_block_N=radial / CORNER_BLOCKS_PER_UNIT,
            mechanical_advantage=advantage,
            near_toggle=slope < TOGGLE_DR_DH,
        )


@dataclass(frozen=True)
class ScrewStatics:
    """Forces in one unit for a given screw-motor torque (arrays broadcast like the inputs)."""

    rod_torque_per_unit_N_m: np.ndarray
    axial_force_N: np.ndarray  # on the central disk, along the rod
    radial_force_per_unit_N: np.ndarray  # sum over the three corner blocks; inf at h = 0
    radial_force_per_block_N: np.ndarray
    mechanical_advantage: np.ndarray  # |dh/dr|, radial over axial force
    near_toggle: np.ndarray  # |dr/dh| < TOGGLE_DR_DH
