"""The cable drive model: a drive under its driver's position loop (``CableDriveModel``)."""

import numpy as np
import pytest

from vdscsm_drake.cable_drive_model import CableDriveModel


def test_drive_holds_a_tension_with_the_holding_current(params) -> None:
    drive = CableDriveModel.from_params(params)
    tension = np.array([0.0, 20.0, 60.0])
    angle, speed = np.zeros(3), np.zeros(3)
    for _ in range(2000):  # backward Euler at 10 ms: stable and settled
        step = drive.step(
            angle_rad=angle,
            speed_rad_per_s=speed,
            target_angle_rad=np.zeros(3),
            tension_N=tension,
            period_s=0.01,
        )
        angle, speed = step.angle_rad, step.speed_rad_per_s
    np.testing.assert_allclose(
        step.current_A, tension * drive.spool_radius_m / drive.torque_per_amp_N_m_per_A, rtol=1e-9
    )
    np.testing.assert_allclose(
        angle, -tension * drive.spool_radius_m / drive.stiffness_N_m_per_rad, rtol=1e-9
    )


def test_drive_current_limit_lets_a_large_tension_pull_cable_out(params) -> None:
    drive = CableDriveModel.from_params(params)
    limit_tension = drive.torque_per_amp_N_m_per_A * drive.current_limit_A / drive.spool_radius_m
    step = drive.step(
        angle_rad=np.zeros(1),
        speed_rad_per_s=np.zeros(1),
        target_angle_rad=np.zeros(1),
        tension_N=np.array([2.0 * limit_tension]),
        period_s=0.01,
    )
    assert step.current_A[0] == pytest.approx(drive.current_limit_A)
    assert step.speed_rad_per_s[0] < 0.0  # reeling out
