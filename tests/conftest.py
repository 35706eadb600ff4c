"""Shared fixtures: the prototype arm and arms with other numbers of segments."""

import numpy as np
import pytest

from tests.can_rig import rig  # noqa: F401 (the CAN rig fixture)
from vdscsm_drake.arm import Arm
from vdscsm_drake.params import Params, load_params


def arm_with_segments(num_segments: int) -> Arm:
    return Arm.from_params(load_params(overrides=[f"chain: {{num_segments: {num_segments}}}"]))


@pytest.fixture
def params() -> Params:
    return load_params()


@pytest.fixture
def arm(params: Params) -> Arm:
    return Arm.from_params(params)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


def random_angles(arm: Arm, rng: np.random.Generator, count: int) -> np.ndarray:
    """Joint angles uniformly inside the joint limits, (count, 4m)."""
    limit = arm.joint_limit_rad
    return rng.uniform(-limit, limit, (count, arm.num_angles))
