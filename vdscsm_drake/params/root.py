"""``Params``: everything the model needs to know about one arm, one tree of the groups.

Note: no ``from __future__ import annotations`` here (Drake's YAML loader reads the field
types).
"""

from dataclasses import dataclass, field

from vdscsm_drake.params.hardware_params import HardwareParams
from vdscsm_drake.params.lab_params import LabParams
from vdscsm_drake.params.model_params import (
    CableParams,
    ChainParams,
    MotorParams,
    ScrewParams,
    SpringParams,
    UnitParams,
)
from vdscsm_drake.params.station_params import SimulationParams, StationParams


@dataclass
class Params:
    """Everything the model needs to know about one arm. The groups come in an order where
    every bound taken from another group's field is checked before it is used."""

    chain: ChainParams = field(default_factory=ChainParams)
    unit: UnitParams = field(default_factory=UnitParams)
    cables: CableParams = field(default_factory=CableParams)
    springs: SpringParams = field(default_factory=SpringParams)
    # The motors at the back of the driving box, one per cable.
    cable_motor: MotorParams = field(default_factory=MotorParams)
    screw: ScrewParams = field(default_factory=ScrewParams)
    station: StationParams = field(default_factory=StationParams)
    simulation: SimulationParams = field(default_factory=SimulationParams)
    hardware: HardwareParams = field(default_factory=HardwareParams)
    lab: LabParams = field(default_factory=LabParams)
