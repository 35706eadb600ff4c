"""The cable drives: motor, gearhead and spool (Section V.A, conventions note).

A cable tension T needs the motor torque T r_s / (N eta) through the gearhead (ratio N,
efficiency eta) and the spool (radius r_s). The continuous tension limit is set by the
smaller of the motor's rated torque through the gearhead and the gearhead's own limit.
"""

from __future__ import annotations

from vdscsm_drake.params import Params


def cable_tension_limit_N(params: Params) -> float:
    """The largest continuous cable tension the prototype's drives can hold [N]."""
    motor = params.cable_motor
    gearhead_output = min(
        motor.rated_torque_N_m * motor.gear_ratio * motor.gearhead_efficiency,
        motor.gearhead_max_torque_N_m,
    )
    return gearhead_output / params.cables.spool_radius_m
