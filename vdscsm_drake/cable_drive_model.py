"""The cable drives: motor, gearhead and spool (Section V.A, conventions note).

A cable tension T needs the motor torque T r_s / (N eta) through the gearhead (ratio N,
efficiency eta) and the spool (radius r_s). The continuous tension limit is set by the
smaller of the motor's rated torque through the gearhead and the gearhead's own limit.
``CableDriveModel`` is the drive's dynamics under its driver's position loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vdscsm_drake.compiled import kernel
from vdscsm_drake.params import MotorParams, Params


def cable_tension_limit_N(params: Params) -> float:
    """The largest continuous cable tension the prototype's drives can hold [N]."""
    motor = params.cable_motor
    gearhead_output = min(
        motor.rated_torque_N_m * motor.gear_ratio * motor.gearhead_efficiency,
        motor.gearhead_max_torque_N_m,
    )
    return gearhead_output / params.cables.spool_radius_m


@dataclass(frozen=True)
class DriveStep:
    """The drives after one period: spool angles [rad], speeds [rad/s], coil currents [A]."""

    angle_rad: np.ndarray
    speed_rad_per_s: np.ndarray
    current_A: np.ndarray


# The fields of ``CableDriveModel`` that ``drive_step`` takes, in its order.
DRIVE_LAWS = (
    "inertia_kg_m2",
    "stiffness_N_m_per_rad",
    "damping_N_m_s_per_rad",
    "spool_radius_m",
    "torque_per_amp_N_m_per_A",
    "current_limit_A",
    "speed_limit_rad_per_s",
)


@dataclass(frozen=True)
class CableDriveModel:
    """A cable drive (DCX22S + GPX22 A + spool) under its RMDS driver's position loop, in
    current-velocity-position mode (a current cap, a speed cap and an absolute target),
    reflected to the spool.

    The spool angle theta is positive when it reels cable in (pay-out = -r_s theta). Over a
    period h the loop's torque is tau = K (theta_target - theta) - D omega, the coil
    current i = tau / (N eta k_t), and the spool obeys J omega' = tau - T r_s (the cable
    tension T pulls cable out), with J = J_rotor N^2. ``step`` integrates this by backward
    Euler, stable at any period, then applies the caps: the speed to the motor's rated
    speed (the current becomes what holds that speed), the current to the driver's limit
    (the speed becomes what that current gives: a tension above N eta k_t i_max / r_s
    pulls cable off the spool). Holding still, i = T r_s / (N eta k_t).
    """

    spool_radius_m: float
    torque_per_amp_N_m_per_A: float  # N eta k_t, spool torque per coil ampere
    inertia_kg_m2: float  # J_rotor N^2, at the spool
    stiffness_N_m_per_rad: float
    damping_N_m_s_per_rad: float
    current_limit_A: float
    speed_limit_rad_per_s: float  # the motor's rated speed over N, at the spool

    @classmethod
    def from_params(cls, params: Params) -> CableDriveModel:
        return cls._for_motor(params, motor=params.cable_motor)

    @classmethod
    def screw_from_params(cls, params: Params) -> CableDriveModel:
        """The screw motor under the same kind of driver loop, reflected to its gearhead's
        output, with no cable on it (its spool radius only scales a zero tension)."""
        return cls._for_motor(params, motor=params.screw.motor)

    @classmethod
    def _for_motor(cls, params: Params, *, motor: MotorParams) -> CableDriveModel:
        station = params.station
        return cls(
            spool_radius_m=params.cables.spool_radius_m,
            torque_per_amp_N_m_per_A=(
                motor.gear_ratio * motor.gearhead_efficiency * motor.torque_constant_N_m_per_A
            ),
            inertia_kg_m2=motor.rotor_inertia_kg_m2 * motor.gear_ratio**2,
            stiffness_N_m_per_rad=station.drive_stiffness_N_m_per_rad,
            damping_N_m_s_per_rad=station.drive_damping_N_m_s_per_rad,
            current_limit_A=station.drive_current_limit_A,
            speed_limit_rad_per_s=motor.rated_speed_rad_per_s / motor.gear_ratio,
        )

    def holding_current_A(self, tension_N: np.ndarray | float) -> np.ndarray:
        """The coil current that holds a cable tension still, T r_s / (N eta k_t) [A]."""
        return (
            np.asarray(tension_N, dtype=float)
            * self.spool_radius_m
            / (self.torque_per_amp_N_m_per_A)
        )

    def tension_from_current_N(self, current_A: np.ndarray) -> np.ndarray:
        """The cable tension a holding drive's coil current balances, i N eta k_t / r_s
        (none for a pushing current) [N]: the inverse of ``holding_current_A``."""
        return np.maximum(np.asarray(current_A) * self.torque_per_amp_N_m_per_A, 0.0) / (
            self.spool_radius_m
        )

    def law_table(self, *, count: int) -> np.ndarray:
        """The laws of ``count`` drives as ``drive_step`` takes them: the rows of
        ``DRIVE_LAWS``, each broadcast to (count,)."""
        return np.array(
            [np.broadcast_to(getattr(self, name), (count,)) for name in DRIVE_LAWS], dtype=float
        )

    def step(
        self,
        *,
        angle_rad: np.ndarray,
        speed_rad_per_s: np.ndarray,
        target_angle_rad: np.ndarray,
        tension_N: np.ndarray,
        period_s: float,
    ) -> DriveStep:
        """One period h of the loop for every drive (arrays of one shape; ``drive_step``)."""
        inputs = np.broadcast_arrays(angle_rad, speed_rad_per_s, target_angle_rad, tension_N)
        shape = inputs[0].shape
        flat = [np.array(x, dtype=float).ravel() for x in inputs]
        out = np.empty((3, flat[0].size))
        _drive_steps_into(*flat, float(period_s), self.law_table(count=flat[0].size), out)
        angle, speed, current = (row.reshape(shape) for row in out)
        return DriveStep(angle_rad=angle, speed_rad_per_s=speed, current_A=current)


@kernel
def drive_step(angle, speed, target_angle, tension, period, laws, k):
    """One period h of drive k's loop (``CableDriveModel``), its laws column k of
    ``laws`` (``CableDriveModel.law_table``): backward Euler of J omega' = tau - T r_s with
    tau = K (theta_target - theta) - D omega, then the speed cap (the current becomes what
    holds the capped speed) and the current cap (the speed becomes what that current
    gives). Returns the angle [rad], speed [rad/s] and coil current [A] after the period.
    """
    h, J, K, D = period, laws[0, k], laws[1, k], laws[2, k]
    per_amp, i_max, limit = laws[4, k], laws[5, k], laws[6, k]
    load = tension * laws[3, k]
    error = target_angle - angle
    free = (speed + h / J * (K * error - load)) / (1.0 + h * D / J + h * h * K / J)
    capped = min(max(free, -limit), limit)
    if capped == free:
        torque = K * (error - h * free) - D * free
    else:
        torque = J / h * (capped - speed) + load
    current = min(max(torque / per_amp, -i_max), i_max)
    speed = speed + h / J * (per_amp * current - load)
    return angle + h * speed, speed, current


@kernel
def _drive_steps_into(angle, speed, target_angle, tension, period, laws, out):
    """``drive_step`` of every drive k into out[:, k] (angle, speed, current)."""
    for k in range(angle.shape[0]):
        out[0, k], out[1, k], out[2, k] = drive_step(
            angle[k], speed[k], target_angle[k], tension[k], period, laws, k
        )


def quadrature_counts_per_rad(*, counts_per_turn: int, gear_ratio: float) -> float:
    """Driver position counts per radian of the gearhead's output: 4 CPT N / (2 pi)
    (the driver counts the four edges of the encoder's two channels)."""
    return 4.0 * counts_per_turn * gear_ratio / (2.0 * np.pi)
