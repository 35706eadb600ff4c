"""The compiled kernels (``vdscsm_drake.compiled``): one implementation that runs compiled
and as plain Python with the same results, cached on disk, and never imported by a
command that runs no kernel.

The physics of every kernel is checked by the tests of its module (against the Drake
plant, finite differences and the paper) with the kernels compiled; here the same model
tests run again with ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tests.numerics import random_angles
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import unstretched_lengths_from_payout_m
from vdscsm_drake.compiled import _source_hash
from vdscsm_drake.forward_statics import forward_statics
from vdscsm_drake.statics import Loads, statics_terms

# The tests that run again with every kernel interpreted: the model's kernels and the
# station's (about a minute and a half).
PURE_PYTHON_TESTS = (
    "tests/test_joint.py",
    "tests/test_kinematics.py",
    "tests/test_cables.py",
    "tests/test_statics.py",
    "tests/test_ik.py",
    "tests/test_station_trajectory.py",
)
JIT_DISABLED = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")


def _python(
    code: str, *, cwd: Path | None = None, **environment: str
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env={**os.environ, **environment},
        cwd=cwd,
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


INTERPRETED_STATICS = """
    import sys
    import numpy as np
    from vdscsm_drake.arm import Arm
    from vdscsm_drake.cables import unstretched_lengths_from_payout_m
    from vdscsm_drake.forward_statics import forward_statics
    from vdscsm_drake.params import load_params
    from vdscsm_drake.statics import Loads, statics_terms
    arm = Arm.from_params(load_params())
    q = np.load(sys.argv[1])
    u = unstretched_lengths_from_payout_m(payout_m=np.full(arm.num_cables, -1e-3), arm=arm)
    loads = Loads(end_force_N=[0.0, 1.0, -2.0], end_torque_N_m=[0.01, 0.0, 0.02])
    terms = statics_terms(q_rad=q, radius_m=0.045, arm=arm, loads=loads, unstretched_lengths_m=u)
    equilibrium = forward_statics(arm=arm, radius_m=0.045, unstretched_lengths_m=u, loads=loads)
    np.savez(
        sys.argv[2],
        Q=terms.generalized_force_N_m,
        K=terms.stiffness_N_m_per_rad,
        U=terms.potential_energy_J,
        q=equilibrium.q_rad,
        iterations=equilibrium.iterations,
    )
    print("numba" in sys.modules)
"""


def _paths(folder: Path) -> list[str]:
    return [str(folder / "q.npy"), str(folder / "interpreted.npz")]


@pytest.mark.skipif(JIT_DISABLED, reason="compares against the compiled kernels")
def test_compiled_and_interpreted_statics_agree(tmp_path, arm: Arm, rng) -> None:
    """The same kernels, compiled here and run as Python in a process with
    ``NUMBA_DISABLE_JIT=1``, give the same Q, K, energy and equilibrium (with an end
    torque, so the non-symmetric part of K is in it)."""
    q = random_angles(arm, rng, 5)
    np.save(tmp_path / "q.npy", q)
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(INTERPRETED_STATICS), *_paths(tmp_path)],
        capture_output=True,
        text=True,
        env={**os.environ, "NUMBA_DISABLE_JIT": "1"},
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    interpreted = np.load(tmp_path / "interpreted.npz")
    u = unstretched_lengths_from_payout_m(payout_m=np.full(arm.num_cables, -1e-3), arm=arm)
    loads = Loads(end_force_N=[0.0, 1.0, -2.0], end_torque_N_m=[0.01, 0.0, 0.02])
    terms = statics_terms(q_rad=q, radius_m=0.045, arm=arm, loads=loads, unstretched_lengths_m=u)
    equilibrium = forward_statics(arm=arm, radius_m=0.045, unstretched_lengths_m=u, loads=loads)
    for compiled, name in (
        (terms.generalized_force_N_m, "Q"),
        (terms.stiffness_N_m_per_rad, "K"),
        (terms.potential_energy_J, "U"),
        (equilibrium.q_rad, "q"),
    ):
        scale = np.abs(compiled).max()
        np.testing.assert_allclose(compiled, interpreted[name], rtol=0, atol=1e-12 * scale)
    assert np.array_equal(equilibrium.iterations, interpreted["iterations"])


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


@pytest.mark.skipif(JIT_DISABLED, reason="no cache without compiling")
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
        print(stats.cache_path)
        """
    _python(code)  # compiles, or finds the cache already written
    counts, folder = _python(code).stdout.splitlines()
    hits, misses = counts.split()
    assert int(misses) == 0 and int(hits) >= 1
    assert f"numba-{_source_hash()}" in folder  # the cache of this source version


def test_an_edit_of_any_source_file_moves_the_cache(tmp_path) -> None:
    """A kernel compiled against a constant of another file must not be loaded after that
    file changed: the cache folder is named for a hash of every source file."""
    here = Path(__file__).resolve().parents[1]
    for package in ("vdscsm_drake", "systems"):
        shutil.copytree(here / package, tmp_path / package, ignore=shutil.ignore_patterns("*.pyc"))

    def digest() -> str:
        result = _python(
            "from vdscsm_drake import compiled; print(compiled._source_hash(), compiled.__file__)",
            cwd=tmp_path,
            PYTHONPATH=str(tmp_path),
        )
        assert result.returncode == 0, result.stderr
        digest, origin = result.stdout.split()
        assert origin.startswith(str(tmp_path))  # the copy, not this tree
        return digest

    first = digest()
    assert first == _source_hash()
    with (tmp_path / "vdscsm_drake" / "unit_conversions.py").open("a") as source:
        source.write("# an edit\n")
    assert digest() != first


def test_interpretation_ends_with_its_block() -> None:
    from vdscsm_drake import compiled

    with compiled.interpreted_kernels():
        assert compiled._interpreting
    assert not compiled._interpreting
