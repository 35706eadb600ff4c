"""The typed description of the arm: defaults, YAML loading in layers, validation.

Defaults are the paper's prototype (Section V.A: 2 segments x 2 units, l = 50 mm,
b = 10 mm, arm 650 mm, driving box 415 mm, radius 29.6-60 mm, Maxon DCX22S with a GPX22 A
62:1 gearhead). Every value the paper does not give is marked "Assumed" with the reason.
Every field is SI and its name ends in its unit; its domain is declared once, in its
metadata (``domains``), and ``validate_params`` checks them all.

Modules, each small:

- ``model_params``: the chain, the units, the cables, the springs, the motors, the screw;
- ``station_params``: the simulated station and one simulated run;
- ``hardware_params``: the prototype over CAN, the drivers' addresses, the safety limits;
- ``lab_params``: a scripted lab run;
- ``root``: ``Params``, the tree of all of them;
- ``domains``: ``Range`` and the other domains, and the one validator;
- ``loader``: the layers (defaults, a YAML file, overrides, the CLI's ``KEY=VALUE``)
  through Drake's ``yaml_load_typed``, and ``dump_params``.

The dataclasses are mutable because ``yaml_load_typed`` needs that.
"""

from vdscsm_drake.params.domains import (
    MAX_DURATION_S,
    MAX_END_FORCE_N,
    MAX_END_MASS_KG,
    MAX_END_TORQUE_N_M,
    MAX_GRAVITY_M_PER_S2,
    Range,
    check_end_mode,
    check_end_target,
    check_segment_bends,
    validate_params,
)
from vdscsm_drake.params.hardware_params import (
    CanDriver,
    DriverAddress,
    HardwareParams,
    SimulatedDrivers,
    driver_addresses,
)
from vdscsm_drake.params.lab_params import HomingParams, LabParams, LabStep, lab_steps
from vdscsm_drake.params.loader import MAX_SCENARIO_BYTES, dump_params, load_params
from vdscsm_drake.params.model_params import (
    MAX_SEGMENTS,
    MAX_UNIT_MASS_KG,
    SPOOL_RADIUS_RANGE_M,
    CableParams,
    ChainParams,
    MotorParams,
    ScrewParams,
    SpringParams,
    UnitParams,
)
from vdscsm_drake.params.root import Params
from vdscsm_drake.params.station_params import SimulationParams, StationParams

__all__ = [
    "MAX_DURATION_S",
    "MAX_END_FORCE_N",
    "MAX_END_MASS_KG",
    "MAX_END_TORQUE_N_M",
    "MAX_GRAVITY_M_PER_S2",
    "MAX_SCENARIO_BYTES",
    "MAX_SEGMENTS",
    "MAX_UNIT_MASS_KG",
    "SPOOL_RADIUS_RANGE_M",
    "CableParams",
    "CanDriver",
    "ChainParams",
    "DriverAddress",
    "HardwareParams",
    "HomingParams",
    "LabParams",
    "LabStep",
    "MotorParams",
    "Params",
    "Range",
    "ScrewParams",
    "SimulatedDrivers",
    "SimulationParams",
    "SpringParams",
    "StationParams",
    "UnitParams",
    "check_end_mode",
    "check_end_target",
    "check_segment_bends",
    "driver_addresses",
    "dump_params",
    "lab_steps",
    "load_params",
    "validate_params",
]
