"""The prototype over CAN (``build_station(prototype=True)``, ``vdscsm lab``): the bus, the
drivers' addresses, and the host-side safety limits.

Note: no ``from __future__ import annotations`` here (Drake's YAML loader reads the field
types).
"""

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from vdscsm_drake.errors import InputError
from vdscsm_drake.params.domains import OneOf, Range, Rule, domain, non_negative

if TYPE_CHECKING:
    from vdscsm_drake.params.root import Params

# An RMDS driver's address: group 0-7, number 1-15 (0 is the group's broadcast address).
DRIVER_GROUPS = 8
DRIVERS_PER_GROUP = 15


@dataclass
class CanDriver:
    """A CAN bus opened with python-can, the prototype's RMDS drivers on it."""

    # python-can interface name (socketcan, pcan, kvaser, slcan, virtual, ...).
    interface: str = "socketcan"
    # Channel of that interface (can0, PCAN_USBBUS1, ...).
    channel: str = "can0"
    # Bit rate [bit/s]. The drivers' factory default: 1 Mbit/s.
    bitrate: int = field(
        default=1_000_000, metadata=domain(Range(low=10_000, high=1_000_000, unit="bit/s"))
    )


def _overrides_load(name: str, overrides: object, params: "Params") -> None:
    """YAML overrides that load (on the defaults): keys, types and domains checked."""
    from vdscsm_drake.params.loader import load_params

    try:
        load_params(overrides=list(overrides))  # type: ignore[call-overload]
    except (InputError, TypeError) as error:
        raise InputError(f"{name}: {error}") from None


def _slack_of_twin_cables(name: str, values: object, params: "Params") -> None:
    """3m values or none, and only for the twin's cables (physics "plant")."""
    count, expected = len(values), 3 * params.chain.num_segments  # type: ignore[arg-type]
    if count and count != expected:
        raise InputError(f"{name} has {count} values: expected one per cable, 3m = {expected}")
    bus = params.hardware.bus
    if count and isinstance(bus, SimulatedDrivers) and bus.physics != "plant":
        raise InputError(
            f"{name} needs physics: plant (the quasi-static drivers hold the statics'"
            " tensions, slack or not)"
        )


@dataclass
class SimulatedDrivers:
    """Simulated RMDS drivers on a python-can ``virtual`` bus in this process (the dry-run
    back end and the tests' peer; ``systems.rmds_simulator``), with the digital twin's arm
    behind them (``systems.digital_twin``)."""

    # Name of the virtual channel; empty: a fresh one for every run.
    channel: str = ""
    # Time a simulated driver takes to reset before it accepts a mode [s].
    # 0.5 s, what the manual's start-up waits allow for.
    reset_time_s: float = field(default=0.5, metadata=domain(Range(low=0.0, high=10.0, unit="s")))
    # What turns the drivers' shafts: "plant", the station's arm (plant, cables, springs,
    # drives, screw: the digital twin); "quasi-static", each drive's model holding the
    # tension of the arm's equilibrium at each lab step.
    physics: str = field(default="plant", metadata=domain(OneOf(("plant", "quasi-static"))))
    # The host's clock: "lockstep", simulated time that the host, the drivers and the arm
    # advance together (deterministic, immune to the host's load); "paced", the wall
    # clock, with the real-time deadline check.
    timing: str = field(default="lockstep", metadata=domain(OneOf(("lockstep", "paced"))))
    # Seed of the sensor noise (currents, motion capture) [-].
    seed: int = field(default=0, metadata=domain(Range(low=0, high=2**32 - 1)))
    # Standard deviation of the noise on every reported coil current [A]. Assumed: 2 mA
    # (the frames carry whole mA).
    current_noise_A: float = field(default=0.002, metadata=domain(non_negative("A")))
    # Standard deviation of the motion-capture noise on each coordinate of the end point
    # [m] (``mocap.csv`` beside the logs, physics "plant"). Assumed: 0.5 mm.
    mocap_noise_m: float = field(default=0.0005, metadata=domain(non_negative("m")))
    # The twin's "true" arm: YAML overrides of the host's parameters (``--set`` syntax,
    # e.g. "springs: {axial_stiffness_N_per_m: 4500}"); empty: the host's model is the truth.
    true_arm: list[str] = field(default_factory=list, metadata=domain(Rule(_overrides_load)))
    # Slack of every cable at power-up (physics "plant"), in model order [m]: how much
    # longer it is than where it holds the pre-tension in the straight pose (a lab's
    # cables before homing, lab step ``home``); empty: none.
    initial_slack_m: list[float] = field(
        default_factory=list,
        metadata=domain(Range(low=0.0, high=0.05, unit="m"), Rule(_slack_of_twin_cables)),
    )


@dataclass
class DriverAddress:
    """An RMDS driver's CAN address."""

    # Group [-].
    group: int = field(default=0, metadata=domain(Range(low=0, high=DRIVER_GROUPS - 1)))
    # Number in the group [-].
    number: int = field(
        default=1,
        metadata=domain(
            Range(low=1, high=DRIVERS_PER_GROUP, hint="0 is the group's broadcast address")
        ),
    )


def _one_address_per_driver(name: str, drivers: object, params: "Params") -> None:
    """3m + 1 distinct addresses, or none."""
    count, expected = len(drivers), 3 * params.chain.num_segments + 1  # type: ignore[arg-type]
    if count and count != expected:
        raise InputError(
            f"{name} has {count} addresses: expected 3m + 1 = {expected} (the cable motors in"
            " model order, then the screw motor) or none"
        )
    pairs = [(a.group, a.number) for a in drivers]  # type: ignore[attr-defined]
    if len(set(pairs)) != len(pairs):
        raise InputError(f"{name} gives an address twice: {pairs}")


def _existing_file(name: str, value: object, params: "Params") -> None:
    """Empty, or a file that exists."""
    if value and not Path(str(value)).is_file():
        raise InputError(f"{name} = {value!r}: no such file")


@dataclass
class HardwareParams:
    """The prototype over CAN (``build_station(prototype=True)``, ``vdscsm lab``)."""

    # The bus: !CanDriver {interface, channel, bitrate} or !SimulatedDrivers {channel}.
    bus: CanDriver | SimulatedDrivers = field(default_factory=CanDriver)
    # The drivers' addresses: the 3m cable motors in model order, then the screw motor;
    # empty: group 0, numbers 1, 2, ... (then group 1, numbers 1, ...).
    drivers: list[DriverAddress] = field(
        default_factory=list, metadata=domain(Rule(_one_address_per_driver))
    )
    # Encoder counts per motor turn [-]; the driver counts 4 x this per turn.
    # Assumed: 1024 (the paper names no encoder; Maxon's ENX 16 EASY for the DCX22S).
    encoder_counts_per_turn: int = field(default=1024, metadata=domain(Range(low=1, high=65536)))
    # Period of the drivers' feedback frames [ms]. 10 ms, the control period.
    feedback_period_ms: int = field(default=10, metadata=domain(Range(low=1, high=255, unit="ms")))
    # Waits of the start-up sequence, after the reset and after the mode select [s].
    # The manual: 0.5 s.
    startup_wait_s: float = field(default=0.5, metadata=domain(Range(low=0.0, high=10.0, unit="s")))
    # Age of a driver's latest feedback that is a fault [s]. Assumed: 50 ms, five
    # feedback periods.
    feedback_timeout_s: float = field(
        default=0.05,
        metadata=domain(
            Range(
                low=lambda p: p.hardware.feedback_period_ms / 1000.0,
                high=1.0,
                unit="s",
                low_open=True,
                hint="longer than hardware.feedback_period_ms",
            )
        ),
    )
    # Lateness of a control cycle behind real time that is a fault [s].
    # Assumed: 50 ms, five control periods.
    deadline_s: float = field(
        default=0.05, metadata=domain(Range(low=0.0, high=1.0, unit="s", low_open=True))
    )
    # Largest pay-out of any cable either way from the start-up pose [m]: targets are
    # clipped to it, a measured pay-out beyond it by 2 mm is a fault. Assumed: 100 mm
    # (every pose within the joint limits at 40 mm needs less).
    payout_limit_m: float = field(
        default=0.1, metadata=domain(Range(low=0.0, high=1.0, unit="m", low_open=True))
    )
    # Coil current that is a fault [A]; the drivers cap the current at
    # station.drive_current_limit_A. Assumed: 2 A.
    current_fault_A: float = field(
        default=2.0,
        metadata=domain(
            Range(
                low=lambda p: p.station.drive_current_limit_A,
                high=32.767,
                unit="A",
                hint="from station.drive_current_limit_A up to the frames' 32767 mA",
            )
        ),
    )
    # Fastest the host moves a cable's pay-out reference towards its target [m/s]: a step
    # of the target is ramped at this speed, never sent at once.
    # Assumed: 50 mm/s, about half the spool's speed at the motor's rated speed.
    cable_speed_limit_m_per_s: float = field(
        default=0.05, metadata=domain(Range(low=0.0, high=0.1, unit="m/s", low_open=True))
    )
    # Largest difference between a cable's pay-out reference and its measured pay-out
    # [m]; beyond it is a fault (a motor that cannot follow, a slipped encoder).
    # Assumed: 5 mm.
    following_error_m: float = field(
        default=0.005, metadata=domain(Range(low=0.0, high=0.05, unit="m", low_open=True))
    )
    # Largest difference between the screw's rod target and its measured rod angle [rad];
    # beyond it is a fault. Assumed: 4 pi, two rod turns (2 mm of h).
    screw_following_error_rad: float = field(
        default=4.0 * math.pi,
        metadata=domain(Range(low=0.0, high=100.0, unit="rad", low_open=True)),
    )
    # Feedback frames in a row with the position frozen (within 2 qc) from a driver
    # commanded away from where it reports, that are a fault (stale or replayed feedback,
    # a blocked motor) [-]. Assumed: 10, 100 ms at the default feedback period.
    stale_feedback_frames: int = field(default=10, metadata=domain(Range(low=3, high=100)))
    # Start the supervisor process (``systems.supervisor``) that stops the drivers if the
    # host dies without stopping them (SIGKILL, a crash). Only on a !CanDriver bus other
    # than python-can's in-process ``virtual``; turn it off only for an interface that one
    # process alone can open (a serial adapter), and then kill -9 leaves the motors powered.
    supervisor: bool = True
    # A motion-capture CSV to replay into the estimates of the prototype build
    # (``systems.motion_capture_replay``: time_s, end_x_m, end_y_m, end_z_m, the end point
    # in the arm frame [m], times from the run's start [s]); empty: none. While a sample is
    # fresh the estimated end position is the measured one.
    motion_capture_csv: str = field(default="", metadata=domain(Rule(_existing_file)))
    # How long a motion-capture sample stays fresh [s]. Assumed: 50 ms, five frames of a
    # 100 Hz motion-capture system.
    motion_capture_max_age_s: float = field(
        default=0.05, metadata=domain(Range(low=0.0, high=1.0, unit="s", low_open=True))
    )


def driver_addresses(params: "Params") -> list[DriverAddress]:
    """The RMDS addresses of the 3m cable drivers (model order) and the screw driver, last:
    ``hardware.drivers``, or group 0 numbers 1, 2, ... then group 1, ... when it is empty."""
    if params.hardware.drivers:
        return list(params.hardware.drivers)
    count = 3 * params.chain.num_segments + 1
    return [
        DriverAddress(group=k // DRIVERS_PER_GROUP, number=k % DRIVERS_PER_GROUP + 1)
        for k in range(count)
    ]
