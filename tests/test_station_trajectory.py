"""The station's trajectories match recorded ones to 1e-9 relative (issue 12: faster, same
physics).

``tests/data/station_trajectories.npz`` holds, for each case of ``CASES``, every output the
station logs (``StationSimulation.log``, one sample per 10 ms control period) over
``DURATION_S`` of the payload-holding load test. It was first recorded from commit
15668259b71df067218b38d81053b268eddeba62 (before the fused cable-and-spring kernel) by
running this file as a script against that checkout:
``cd /tmp/before && PYTHONPATH=/tmp/before python /work/main/tests/test_station_trajectory.py``.
Issue 14 changed the physics and the controller on purpose (the units' inertia follows
the radius, ``vdscsm_drake.unit_inertia``; the segment gains follow it too,
``station.segment_gain_schedule``), so it was recorded again (``PYTHONPATH=. python
tests/test_station_trajectory.py``) after checking, at each of its changes, that with the
old behaviour put back (the fixed inertia patched in; ``segment_gain_schedule: fixed``;
``unit.disk_mass_kg: 0``, the disks in the fixed part again) every case still matched the
recording before it to 1e-9.
"""

from pathlib import Path

import numpy as np
import pytest

from systems.simulation import StationSimulation
from vdscsm_drake.params import load_params

FIXTURE = Path(__file__).parent / "data" / "station_trajectories.npz"
DURATION_S = 2.0
# name: the overrides of the default parameters.
CASES = {
    # The load test: the default arm (m = 2) holds its 200 g payload horizontal.
    "default": [],
    # Six segments at the largest radius (benchmarks.station's m = 6 case).
    "six_segments": ["chain: {num_segments: 6}", "unit: {radius_m: 0.06}"],
    # Cable damping and spring preload, bending both segments while the screw opens.
    "damped_bending_opening": [
        "station: {cable_damping_N_s_per_m: 2.0}",
        "springs: {preload_N: 1.0}",
        "simulation: {segment_targets_rad: [0.1, -0.05, -0.08, 0.12], radius_target_m: [0.05]}",
    ],
}
# The logged quantities (``Log`` fields) compared.
FIELDS = (
    "time_s",
    "joint_state",
    "radius_m",
    "cable_tensions_N",
    "spool_payouts_m",
    "motor_currents_A",
    "end_position_m",
)
RTOL = 1e-9


def simulate(overrides: list[str]) -> dict[str, np.ndarray]:
    """Every logged field of the load test with these overrides (``FIELDS``)."""
    simulation = StationSimulation(load_params(overrides=overrides))
    simulation.advance(duration_s=DURATION_S)
    log = simulation.log()
    return {name: getattr(log, name) for name in FIELDS}


@pytest.fixture(scope="module")
def recorded() -> dict[str, np.ndarray]:
    with np.load(FIXTURE) as data:
        return dict(data)


@pytest.mark.parametrize("case", CASES)
def test_trajectory_matches_the_recording(case, recorded) -> None:
    """Every logged signal (each column of each quantity) within 1e-9 of its recorded
    value, relative to that value plus the signal's largest magnitude (for values that pass
    through zero)."""
    for name, value in simulate(CASES[case]).items():
        expected = recorded[f"{case}/{name}"]
        assert value.shape == expected.shape, name
        allowed = RTOL * (np.abs(expected) + np.abs(expected).max(axis=0))
        difference = np.abs(value - expected)
        assert np.all(difference <= allowed), f"{case}: {name} off by up to {difference.max():.3g}"


def record() -> None:
    """Writes ``FIXTURE`` from the code on the path (see the module docstring)."""
    FIXTURE.parent.mkdir(exist_ok=True)
    arrays = {
        f"{case}/{name}": value
        for case, overrides in CASES.items()
        for name, value in simulate(overrides).items()
    }
    np.savez_compressed(FIXTURE, **arrays)


if __name__ == "__main__":
    record()
