"""The VDS-CSM model: parameters, eq. (1)-(23) of Meng et al., and the command line.

Start from ``Params`` / ``load_params``, build an ``Arm`` from them, then use the
kinematics (``forward_kinematics``, ``geometric_jacobian``), cable (``cable_kinematics``),
statics, stiffness and inverse-kinematics (``whitney_ik``) functions. Everything is SI.

Layers: the model (every module here but ``cli``) imports nothing of ``systems`` (the Drake
systems) or ``analysis`` (the studies), which build on it. ``vdscsm_drake.cli``, the
application, is the one exception: it imports both to run them, and nothing in the model
imports ``cli``.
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
