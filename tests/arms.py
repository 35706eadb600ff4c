"""Arms for the tests beside the prototype (the ``arm`` fixture): other numbers of segments."""

from vdscsm_drake.arm import Arm
from vdscsm_drake.params import load_params


def arm_with_segments(num_segments: int) -> Arm:
    """The prototype's parameters with ``num_segments`` segments."""
    return Arm.from_params(load_params(overrides=[f"chain: {{num_segments: {num_segments}}}"]))
