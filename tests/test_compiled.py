"""The compiled kernels (``vdscsm_drake.compiled``): one implementation that runs compiled
and as plain Python with the same results, cached on disk, and never imported by a
command that runs no kernel.

The physics of every kernel is checked by the tests of its module (against the Drake
plant, finite differences and the paper) with the kernels compiled; here the same model
tests run again with ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from tests.numerics import random_angles
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.statics import Loads, forward_statics, statics_terms

# The model's tests that run again with every kernel interpreted (about a minute).
PURE_PYTHON_TESTS = (
    "tests/test_joint.py",
    "tests/test_kinematics.py",
    "tests/test_cables.py",
    "tests/test_statics.py",
    "tests/test_ik.py",
    "tests/test_rmds_protocol.py",
)


def _python(code: str, **environment: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env={**os.environ, **environment},
        timeout=600,
    )


@pytest.mark.slow
def test_the_model_tests_pass_with_every_kernel_interpreted() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-m", "not slow", *PURE_PYTHON_TESTS],
        capture_output=True,
        text=True,
        env={**os.environ, "NUMBA_DISABLE_JIT": "1"},
        timeout=900,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    assert " passed" in result.stdout and " failed" not in result.stdout


def test_compiled_and_interpreted_statics_agree(arm: Arm, rng: np.random.Generator) -> None:
    """The same kernel, compiled and run as Python, gives the same Q, K and equilibrium."""
    from vdscsm_drake import statics

    q = random_angles(arm, rng, 5)
    u = unstretched_lengths_from_payout_m(payout_m=np.full(arm.num_cables, -1e-3), arm=arm)
    loads = Loads.with_hanging_mass(mass_kg=0.2)
    compiled = statics_terms(q_rad=q, radius_m=0.045, arm=arm, loads=loads, unstretched_lengths_m=u)
    interpreted = statics.statics_terms_kernel.py_func(
        q,
        np.full(5, 0.045 - arm.hole_inset_m),
        np.tile(u, (5, 1)),
        True,
        True,
        arm.constants,
        loads.gravity_m_per_s2,
        loads.end_force_N,
        loads.end_torque_N_m,
    )
    for value, name in (
        (compiled.generalized_force_N_m, 7),
        (compiled.stiffness_N_m_per_rad, 8),
        (compiled.potential_energy_J, 10),
    ):
        np.testing.assert_allclose(value, interpreted[name], rtol=1e-12, atol=1e-12)
    equilibrium = forward_statics(arm=arm, radius_m=0.045, unstretched_lengths_m=u, loads=loads)
    q_start = np.zeros((1, arm.num_angles))
    q_interpreted = statics.forward_statics_kernel.py_func(
        q_start + equilibrium.q_rad * 0.9,
        u[None],
        0.045 - arm.hole_inset_m,
        arm.constants,
        loads.gravity_m_per_s2,
        loads.end_force_N,
        loads.end_torque_N_m,
        1e-10,
        100,
        True,
    )[0]
    np.testing.assert_allclose(q_interpreted, equilibrium.q_rad, atol=1e-9)


def test_a_command_of_few_evaluations_runs_without_numba() -> None:
    result = _python(
        """
        import contextlib, io, sys
        from vdscsm_drake.cli import main
        with contextlib.redirect_stdout(io.StringIO()) as out:
            code = main(["fk", "--q-deg", "10,0,0,0,0,0,0,-5"])
        print(code, "numba" in sys.modules, "matplotlib" in sys.modules, "scipy" in sys.modules)
        print(out.getvalue())
        """
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0] == "0 False False False"
    assert "p_AE" in result.stdout or "mm" in result.stdout


def test_a_second_process_loads_the_kernels_from_the_cache() -> None:
    code = """
        import numpy as np
        from vdscsm_drake.arm import Arm
        from vdscsm_drake.params import load_params
        from vdscsm_drake.kinematics import forward_kinematics
        import vdscsm_drake.kinematics as kinematics
        forward_kinematics(q_rad=np.zeros(8), arm=Arm.from_params(load_params()))
        stats = kinematics.chain_poses_into.stats
        print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
        """
    _python(code)  # compiles, or finds the cache already written
    hits, misses = _python(code).stdout.split()
    assert int(misses) == 0 and int(hits) >= 1
