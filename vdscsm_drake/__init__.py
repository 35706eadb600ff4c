"""The VDS-CSM model: parameters, eq. (1)-(12) of Meng et al., and the command line.

Start from ``Params`` / ``load_params``, build an ``Arm`` from them, then use the
kinematics (``forward_kinematics``, ``geometric_jacobian``), cable (``cable_kinematics``)
and inverse-kinematics (``whitney_ik``) functions. Everything is SI.
"""

from importlib import metadata

from vdscsm_drake.arm import Arm
from vdscsm_drake.errors import InputError
from vdscsm_drake.params import Params, load_params

try:
    __version__ = metadata.version("vdscsm-drake")
except metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "unknown"

__all__ = ["Arm", "InputError", "Params", "__version__", "load_params"]
