"""eq. (1), its inverse and derivative, and the screw's kinematics and statics."""

import math

import numpy as np
import pytest

from analysis.unit_geometry import unit_stages
from tests.numerics import central_difference
from vdscsm_drake.errors import InputError
from vdscsm_drake.params import Params
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.variable_diameter_unit import (
    VariableDiameterUnit,
    dradius_dh,
    h_from_radius,
    radius_from_h,
)

L, B = 0.050, 0.010  # the paper's rod length and disk radius


def test_eq1_gives_the_papers_radii() -> None:
    assert radius_from_h(h_m=0.0, rod_length_m=L, disk_radius_m=B) == pytest.approx(0.060)
    # The closed end of the prototype's range, r = 29.6 mm, is h = 92 mm.
    assert h_from_radius(radius_m=0.0296, rod_length_m=L, disk_radius_m=B) == pytest.approx(
        0.092, abs=1e-5
    )
    assert radius_from_h(h_m=2 * L, rod_length_m=L, disk_radius_m=B) == pytest.approx(B)


def test_longer_rods_give_larger_radii_at_the_same_h() -> None:
    radii = [
        radius_from_h(h_m=0.04, rod_length_m=rod, disk_radius_m=B) for rod in (0.04, 0.05, 0.06)
    ]
    assert np.all(np.diff(radii) > 0)


@pytest.mark.parametrize("h", [-1e-3, 2 * L + 1e-6])
def test_h_outside_zero_to_two_l_is_rejected(h: float) -> None:
    with pytest.raises(InputError, match=r"h_m = .* must be in \[0, 0.1\] m"):
        radius_from_h(h_m=h, rod_length_m=L, disk_radius_m=B)


def test_the_operating_range_is_enforced_not_clamped(params: Params) -> None:
    unit = VariableDiameterUnit.from_params(params.unit)
    for radius in (0.0295, 0.0601):
        with pytest.raises(InputError, match=r"must be in \[0.0296, 0.06\] m"):
            unit.h_m(radius_m=radius)
    with pytest.raises(InputError, match=r"h_m = 0\.095 m"):
        unit.radius_m(h_m=0.095)


def test_radius_and_h_round_trip(params: Params) -> None:
    unit = VariableDiameterUnit.from_params(params.unit)
    radii = np.linspace(unit.radius_min_m, unit.radius_max_m, 200)
    np.testing.assert_allclose(
        unit.radius_m(h_m=unit.h_m(radius_m=radii)), radii, rtol=0, atol=1e-12
    )
    h = np.linspace(unit.h_min_m, unit.h_max_m, 200)
    np.testing.assert_allclose(unit.h_m(radius_m=unit.radius_m(h_m=h)), h, rtol=0, atol=1e-9)


def test_dradius_dh_matches_finite_differences() -> None:
    h = np.linspace(0.005, 0.095, 50)
    numeric = central_difference(
        lambda x: radius_from_h(h_m=x, rod_length_m=L, disk_radius_m=B),
        h,
        step=1e-7,
        elementwise=True,
    )
    np.testing.assert_allclose(dradius_dh(h_m=h, rod_length_m=L), numeric, rtol=1e-6)
    assert dradius_dh(h_m=0.0, rod_length_m=L) == 0.0  # the toggle
    assert dradius_dh(h_m=2 * L - 1e-9, rod_length_m=L) < -100  # the closed unit


def test_fig5_stages_span_the_range(params: Params) -> None:
    stages = unit_stages(params=params)
    assert [s.radius_m for s in stages] == pytest.approx([0.0296, 0.0448, 0.060])
    assert stages[0].h_m == pytest.approx(0.092, abs=1e-5)
    assert stages[-1].h_m == pytest.approx(0.0, abs=1e-12)
    assert stages[0].rod_turns_from_closed == pytest.approx(0.0)


def test_screw_kinematics(params: Params) -> None:
    screw = ScrewMechanism.from_params(params)
    angles = np.linspace(0.0, screw.rod_angle_max_rad, 100)
    np.testing.assert_allclose(
        screw.rod_angle_rad(h_m=screw.h_m(rod_angle_rad=angles)), angles, atol=1e-9
    )
    # A forward rod turn moves the central disk by one lead towards the base disk.
    assert screw.h_m(rod_angle_rad=0.0) - screw.h_m(rod_angle_rad=2 * math.pi) == pytest.approx(
        params.screw.lead_m
    )
    # From fully closed (r = 29.6 mm, h = 92 mm) to fully open is h_max / lead turns.
    assert screw.turns_from_closed(radius_m=0.060) == pytest.approx(
        screw.unit.h_max_m / params.screw.lead_m
    )
    with pytest.raises(InputError):
        screw.h_m(rod_angle_rad=screw.rod_angle_max_rad + 1.0)


def test_radius_rate_is_the_derivative_of_r_along_the_rod_angle(params: Params) -> None:
    screw = ScrewMechanism.from_params(params)
    angle, speed, dt = 200.0, 3.0, 1e-6

    def radius(a: float) -> float:
        return float(screw.unit.radius_m(h_m=screw.h_m(rod_angle_rad=a)))

    numeric = central_difference(lambda t: radius(angle + speed * t), 0.0, step=dt)  # dr/dt
    analytic = screw.radius_rate_m_per_s(
        h_m=screw.h_m(rod_angle_rad=angle), rod_speed_rad_per_s=speed
    )
    assert analytic == pytest.approx(numeric, rel=1e-6)
    assert analytic > 0  # turning forward opens the unit


def test_screw_statics_follow_virtual_work(params: Params) -> None:
    screw = ScrewMechanism.from_params(params)
    torque, h = 0.01, 0.05
    statics = screw.statics(motor_torque_N_m=torque, h_m=h)
    # Energy: the motor's work through the gearhead, shared by the 4 units, per radian of
    # rod turn equals the axial force times the disk travel per radian (screw efficiency
    # included). A forward turn closes the disks: h falls.
    motor = params.screw.motor
    dh_dangle = central_difference(
        lambda angle: screw.h_m(rod_angle_rad=angle), screw.rod_angle_rad(h_m=h), step=1e-3
    )
    work_in_per_rad = torque * motor.gear_ratio * motor.gearhead_efficiency / 4
    assert statics.axial_force_N * -dh_dangle == pytest.approx(
        params.screw.efficiency * work_in_per_rad, rel=1e-9
    )
    # Virtual work between the axial and the radial force over a small change of h.
    dr_dh = central_difference(lambda x: screw.unit.radius_m(h_m=x), h, step=1e-7)
    assert statics.radial_force_per_unit_N * -dr_dh == pytest.approx(
        statics.axial_force_N, rel=1e-6
    )
    assert statics.radial_force_per_block_N == pytest.approx(statics.radial_force_per_unit_N / 3)
    assert not statics.near_toggle


def test_the_open_unit_is_a_toggle(params: Params) -> None:
    screw = ScrewMechanism.from_params(params)
    h = np.array([0.0, 0.002, 0.02, 0.08])
    statics = screw.statics(motor_torque_N_m=0.01, h_m=h)
    assert np.isinf(statics.radial_force_per_unit_N[0])
    assert np.all(np.diff(statics.radial_force_per_unit_N) < 0)  # the advantage falls as h grows
    np.testing.assert_array_equal(statics.near_toggle, [True, True, False, False])
