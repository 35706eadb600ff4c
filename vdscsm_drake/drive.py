"""The cable drives: motor, gearhead and spool (Section V.A, conventions note).

Cable tension and motor torque and current are linked through the gearhead ratio N, its
efficiency eta and the spool radius r_s:

    tension = tau_motor N eta / r_s,    current = tau_motor / k_t + I_0 (no-load current).

The continuous tension limit is set by the smaller of the motor's rated torque through the
gearhead and the gearhead's own continuous limit.
"""

from __future__ import annotations

import numpy as np

from vdscsm_drake.params import MotorParams, Params


def cable_tension_limit_N(params: Params) -> float:
    """The largest continuous cable tension the prototype's drives can hold [N]."""
    motor = params.cable_motor
    gearhead_output = min(
        motor.rated_torque_N_m * motor.gear_ratio * motor.gearhead_efficiency,
        motor.gearhead_max_torque_N_m,
    )
    return gearhead_output / params.cables.spool_radius_m


def motor_torque_N_m(
    *, tension_N: np.ndarray | float, motor: MotorParams, spool_radius_m: float
) -> np.ndarray:
    """Motor torque that holds a cable tension through the gearhead and spool [N m]."""
    return (
        np.asarray(tension_N, dtype=float)
        * spool_radius_m
        / (motor.gear_ratio * motor.gearhead_efficiency)
    )
