"""Capstan friction in the cable holes (``vdscsm_drake.hole_friction``): the capstan law
over the holes, its stiffness, the plant against statics, the load-unload band against the
simulation, and mu = 0 exactly as before."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from analysis.friction_hysteresis import friction_cycle, simulated_gap_m, with_friction
from systems.cable_actuation import CableActuation, _forces_into
from tests.arms import arm_with_segments
from tests.numerics import central_difference, random_angles
from vdscsm_drake import cables
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import (
    cable_kinematics,
    joint_spans,
    straight_cable_lengths_m,
    unstretched_lengths_from_payout_m,
)
from vdscsm_drake.errors import InputError
from vdscsm_drake.forward_statics import forward_statics
from vdscsm_drake.hole_friction import span_tension_shares
from vdscsm_drake.kinematics import hole_frames_by_eq2
from vdscsm_drake.params import Params, load_params
from vdscsm_drake.plant import add_arm_plant
from vdscsm_drake.statics import Loads, statics_terms

FIXTURE = Path(__file__).parent / "data" / "frictionless_main.npz"


def frictionless_results() -> dict[str, np.ndarray]:
    """Statics terms, equilibria and plant forces of arms of 2 and 3 segments at seeded
    random configurations (what ``FIXTURE`` holds, recorded on main at 70617aa)."""
    results = {}
    rng = np.random.default_rng(20261217)
    for m in (2, 3):
        arm = arm_with_segments(m)
        q = rng.uniform(-0.3, 0.3, (5, arm.num_angles))
        radius = rng.uniform(0.03, 0.06, 5)
        payouts = rng.uniform(-2e-3, 1e-3, (5, arm.num_cables))
        u = cables.unstretched_lengths_from_payout_m(payout_m=payouts, arm=arm)
        loads = Loads.with_hanging_mass(mass_kg=0.5)
        elastic = statics_terms(
            q_rad=q, radius_m=radius, arm=arm, loads=loads, unstretched_lengths_m=u
        )
        given = statics_terms(
            q_rad=q,
            radius_m=radius,
            arm=arm,
            loads=loads,
            cable_tensions=rng.uniform(0, 20, (5, arm.num_cables)),
        )
        for name, terms in (("elastic", elastic), ("given", given)):
            results[f"m{m}_{name}_Q"] = terms.generalized_force_N_m
            results[f"m{m}_{name}_K"] = terms.stiffness_N_m_per_rad
            results[f"m{m}_{name}_T"] = terms.cable_tensions_N
        bends = rng.uniform(-0.2, 0.2, 2 * m)
        pay = cables.spool_payouts_m(
            segment_bends_rad=bends, radius_m=0.045, pretension_N=5.0, arm=arm
        )
        eq = forward_statics(
            arm=arm,
            radius_m=0.045,
            unstretched_lengths_m=cables.unstretched_lengths_from_payout_m(payout_m=pay, arm=arm),
            loads=loads,
        )
        results[f"m{m}_equilibrium_q"] = eq.q_rad
        results[f"m{m}_equilibrium_T"] = eq.cable_tensions_N
        results[f"m{m}_equilibrium_iterations"] = eq.iterations
        state = np.concatenate(
            [rng.uniform(-0.2, 0.2, arm.num_angles), rng.uniform(-1, 1, arm.num_angles)]
        )
        outputs = [
            np.zeros(arm.num_cables),
            np.zeros(arm.num_cables),
            np.zeros((arm.num_joints, 2)),
            np.zeros(arm.num_springs),
            np.zeros(arm.num_springs),
            np.zeros((arm.num_joints, 2)),
            np.zeros(arm.num_angles),
        ]
        _forces_into(
            state,
            0.05,
            pay,
            np.ones(arm.num_cables),
            cables.straight_cable_lengths_m(arm=arm),
            0.3,
            1e-3,
            arm.constants,
            *outputs,
        )
        results[f"m{m}_plant_tensions"] = outputs[1]
        results[f"m{m}_plant_force"] = outputs[6]
    return results


def test_frictionless_results_are_mains() -> None:
    """mu = 0 (the default): statics, forward statics and the plant's forces as recorded
    before friction existed (bit for bit on the machine that recorded them; to round-off
    elsewhere), and sliding changes nothing."""
    with np.load(FIXTURE) as recorded:
        expected = dict(recorded)
    results = frictionless_results()
    assert sorted(expected) == sorted(results)
    for name, value in results.items():
        # An equilibrium's tensions are the cables' stretch times E A / L: a round-off of
        # 1e-16 rad in its q moves them by about 1e-11 N (kernels interpreted under
        # NUMBA_DISABLE_JIT=1 round differently from compiled ones).
        rtol = 1e-11 if name.endswith("_equilibrium_T") else 1e-13
        np.testing.assert_allclose(value, expected[name], rtol=rtol, atol=1e-13, err_msg=name)
    arm = arm_with_segments(2)
    q = np.full(arm.num_angles, 0.1)
    u = cable_kinematics(q_rad=q, radius_m=0.04, arm=arm).cable_lengths_m[0] * (1 - 2e-4)
    kw = dict(q_rad=q, radius_m=0.04, arm=arm, loads=Loads(), unstretched_lengths_m=u)
    sliding = statics_terms(cable_sliding=1.0, **kw)
    resting = statics_terms(**kw)
    np.testing.assert_array_equal(sliding.generalized_force_N_m, resting.generalized_force_N_m)
    np.testing.assert_array_equal(sliding.stiffness_N_m_per_rad, resting.stiffness_N_m_per_rad)


def frictional_params(num_segments: int, *, mu: float) -> Params:
    return load_params(
        overrides=[
            f"chain: {{num_segments: {num_segments}}}",
            f"cables: {{hole_friction_coefficient: {mu}}}",
        ]
    )


def frictional_arm(num_segments: int, *, mu: float) -> Arm:
    return Arm.from_params(frictional_params(num_segments, mu=mu))


def arm_plant_order(arm: Arm) -> np.ndarray:
    """P: plant positions = P q (``ArmPlant.model_to_plant``)."""
    params = frictional_params(arm.num_segments, mu=arm.hole_friction_coefficient)
    return add_arm_plant(DiagramBuilder(), params=params, time_step_s=5e-3).model_to_plant


def hole_angles_by_eq2(arm: Arm, q: np.ndarray, radius_m: float) -> list[np.ndarray]:
    """Independently of ``hole_friction``: for every cable, xi at its holes in order (box
    exit, then both ends of every span), from the hole frames of the eq. (2) product."""
    frames = hole_frames_by_eq2(q_rad=q, arm=arm)
    angles = []
    for segment, betas in enumerate(arm.cable_hole_angles_rad, start=1):
        for beta in betas:
            offset = arm.hole_radius_m(radius_m=radius_m) * np.array(
                [np.cos(beta), np.sin(beta), 0]
            )
            used = frames[: 2 * segment + 1]
            points = np.array([X[:3, :3] @ offset + X[:3, 3] for X in used])
            spans = np.diff(points, axis=0)
            spans /= np.linalg.norm(spans, axis=1, keepdims=True)
            xi = []
            for k, span in enumerate(spans):
                xi.append(np.arccos(np.clip(span @ used[k][:3, 2], -1, 1)))
                xi.append(np.arccos(np.clip(span @ used[k + 1][:3, 2], -1, 1)))
            angles.append(np.array(xi))
    return angles


def test_span_shares_are_the_capstan_law_over_the_holes_before_each_span(rng) -> None:
    """r_j = exp(-s mu (sum of xi over the holes from the spool to span j)), with xi from
    the eq. (2) hole frames (Fig. 6's angle between cable and hole axis)."""
    for m in (2, 3):
        arm = frictional_arm(m, mu=0.2)
        for q in random_angles(arm, rng, 3) * 0.4:
            for s in (1.0, -1.0, 0.4):
                shares = span_tension_shares(arm=arm, q_rad=q, radius_m=0.05, cable_sliding=s)
                for c, xi in enumerate(hole_angles_by_eq2(arm, q, 0.05)):
                    before = np.cumsum(xi)[0::2]  # up to the proximal hole of each span
                    crossed = len(before)
                    expected = np.exp(-s * 0.2 * before)
                    np.testing.assert_allclose(shares[:crossed, c], expected, rtol=1e-12)
                    np.testing.assert_array_equal(shares[crossed:, c], 0.0)


def test_friction_stiffness_is_minus_dQ_dq(rng) -> None:
    """K = -dQ/dq with friction, elastic cables, every sliding pattern (the shares'
    derivatives through the wrap angles included)."""
    arm = frictional_arm(2, mu=0.2)
    loads = Loads.with_hanging_mass(mass_kg=0.3)
    for q in random_angles(arm, rng, 3) * 0.3:
        lengths = cable_kinematics(q_rad=q, radius_m=0.045, arm=arm).cable_lengths_m[0]
        u = lengths * (1 - rng.uniform(1e-4, 5e-4, arm.num_cables))  # every cable taut
        for s in (np.ones(arm.num_cables), -np.ones(arm.num_cables), rng.uniform(-1, 1, 6)):

            def Q(x, s=s, u=u):
                return statics_terms(
                    q_rad=x, radius_m=0.045, arm=arm, loads=loads,
                    unstretched_lengths_m=u, cable_sliding=s,
                ).generalized_force_N_m[0]  # fmt: skip

            terms = statics_terms(
                q_rad=q, radius_m=0.045, arm=arm, loads=loads, unstretched_lengths_m=u,
                cable_sliding=s,
            )  # fmt: skip
            K = terms.stiffness_N_m_per_rad[0]
            np.testing.assert_allclose(
                K, -central_difference(Q, q, step=1e-6), atol=1e-6 * np.abs(K).max()
            )


def test_an_elastic_cable_stretches_by_its_parts_at_their_tensions(rng) -> None:
    """The spool tension T of a taut cable makes its stretch the sum over its parts (box and
    spans) of T r_j l_j / E A, the model's (E A / u)(L - u) with u in place of L."""
    arm = frictional_arm(2, mu=0.3)
    q = random_angles(arm, rng, 1)[0] * 0.3
    kin = cable_kinematics(q_rad=q, radius_m=0.04, arm=arm)
    u = kin.cable_lengths_m[0] * (1 - 3e-4)
    for s in (1.0, -1.0):
        terms = statics_terms(
            q_rad=q, radius_m=0.04, arm=arm, loads=Loads(), unstretched_lengths_m=u, cable_sliding=s
        )
        shares = span_tension_shares(arm=arm, q_rad=q, radius_m=0.04, cable_sliding=s)
        spans, _, _ = joint_spans(q_rad=q.reshape(1, -1), radius_m=0.04, arm=arm)
        parts = arm.box_length_m + (shares * spans[:, :, 0]).sum(axis=0)
        stretch = terms.cable_tensions_N[0] * parts / arm.cable_axial_rigidity_N
        np.testing.assert_allclose(
            stretch * u / kin.cable_lengths_m[0], kin.cable_lengths_m[0] - u, rtol=1e-12
        )


def test_the_plant_pulls_as_statics_does(rng) -> None:
    """``CableActuation`` with hole friction: its spool tensions and cable force are those
    of statics with s = tanh(v / v_s) of the spools' speeds."""
    arm = frictional_arm(2, mu=0.25)
    system = CableActuation(arm=arm, friction_speed_m_per_s=1e-4)
    context = system.CreateDefaultContext()
    P = arm_plant_order(arm)
    for q in random_angles(arm, rng, 2) * 0.3:
        lengths = cable_kinematics(q_rad=q, radius_m=0.05, arm=arm).cable_lengths_m[0]
        payouts = lengths - straight_cable_lengths_m(arm=arm) - 4e-4
        speeds = rng.uniform(-3e-4, 3e-4, arm.num_cables)
        system.plant_state.FixValue(context, np.concatenate([P @ q, np.zeros(arm.num_angles)]))
        system.radius.FixValue(context, [0.05])
        system.spool_payouts.FixValue(context, payouts)
        system.reel_in_speeds.FixValue(context, speeds)
        u = unstretched_lengths_from_payout_m(payout_m=payouts, arm=arm)
        s = np.tanh(speeds / 1e-4)
        kw = dict(q_rad=q, radius_m=0.05, arm=arm, loads=Loads())
        elastic = statics_terms(unstretched_lengths_m=u, cable_sliding=s, **kw)
        no_cables = statics_terms(cable_tensions=np.zeros(arm.num_cables), **kw)
        cable_Q = elastic.generalized_force_N_m[0] - no_cables.generalized_force_N_m[0]
        np.testing.assert_allclose(
            system.tensions.Eval(context), elastic.cable_tensions_N[0], rtol=1e-12
        )
        np.testing.assert_allclose(
            system.cable_generalized_force.Eval(context), P @ cable_Q, rtol=1e-9, atol=1e-12
        )


def test_friction_coefficient_domain() -> None:
    with pytest.raises(InputError, match=r"cables.hole_friction_coefficient = 1.5"):
        load_params(overrides=["cables: {hole_friction_coefficient: 1.5}"])


def test_loading_and_unloading_equilibria_bound_a_band_that_widens_with_mu() -> None:
    """The statics of the load-unload cycle: equilibria on both branches (or
    ``friction_cycle`` raises); no band at mu = 0; at small mu the band grows as mu."""
    params = load_params()
    gaps = {}
    for mu in (0.0, 0.05, 0.1):
        gaps[mu] = friction_cycle(params=with_friction(params, mu), samples=5).gap_m.max()
    assert gaps[0.0] == 0.0
    assert gaps[0.05] > 1e-4  # 0.1 mm and more
    assert gaps[0.1] / gaps[0.05] == pytest.approx(2.0, rel=0.05)


def test_the_simulated_band_is_the_statics_band_at_mu_0_1() -> None:
    """The Drake plant's cycle (friction regularised on the spools' speed): friction's part
    of the gap between the passes at the cycle's middle, the simulated gap at mu = 0.1 less
    the same run's at mu = 0 (the joint damping's viscous part), within 5 % of the gap
    between the statics branches there."""
    params = load_params()
    simulated = simulated_gap_m(params=with_friction(params, 0.1)) - simulated_gap_m(
        params=with_friction(params, 0.0)
    )
    middle = friction_cycle(params=with_friction(params, 0.1), samples=3)
    statics = middle.loading_end_m[1] - middle.unloading_end_m[1]
    assert np.linalg.norm(statics) > 5e-4  # a band worth comparing: 0.8 mm
    assert np.linalg.norm(simulated - statics) < 0.05 * np.linalg.norm(statics)


def test_regularised_friction_is_stable_at_the_default_step() -> None:
    """At mu = 0.3 the plant at its default step (5 ms) runs the cycle as at 1 ms:
    friction's part of the gap between the passes (``simulated_gap_m`` at mu = 0.3 less
    at mu = 0) within 1 %."""
    parts = []
    for step in (load_params().station.plant_time_step_s, 1e-3):
        params = load_params(overrides=[f"station: {{plant_time_step_s: {step}}}"])
        gaps = [
            simulated_gap_m(params=with_friction(params, mu), half_cycle_s=10.0)
            for mu in (0.3, 0.0)
        ]
        assert np.all(np.isfinite(gaps))
        parts.append(gaps[0] - gaps[1])
    default, fine = parts
    assert np.linalg.norm(fine) > 1e-3  # 2.4 mm
    assert np.linalg.norm(default - fine) < 0.01 * np.linalg.norm(fine)
