"""Shared fixtures: the prototype's parameters and arm, a seeded generator, the CAN rig.

Fixtures only; helper functions live in modules named for their job (``tests/numerics.py``,
``tests/arms.py``, ``tests/can_rig.py``)."""

import numpy as np
import pytest

from tests.can_rig import rig  # noqa: F401 (the CAN rig fixture)
from vdscsm_drake.arm import Arm
from vdscsm_drake.params import Params, load_params


@pytest.fixture
def params() -> Params:
    return load_params()


@pytest.fixture
def arm(params: Params) -> Arm:
    return Arm.from_params(params)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)
