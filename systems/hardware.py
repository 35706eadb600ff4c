"""The prototype over CAN, in place of the simulated plant, drives and screw.

``HardwareInterface`` turns the station's SI commands into RMDS frames and the drivers'
feedback back into SI, and keeps the arm safe, on the host, because the drivers have no
command watchdog:

- start-up (``connect``): the manual's sequence, the online check of every driver, and
  the first feedback of every driver, taken as the start-up pose (the encoders are
  incremental: start the arm straight at ``unit.radius_m``, as the simulation starts);
- nothing moves until ``arm`` is called (explicit arming); then every control cycle sends
  each driver a current-velocity-position frame: the current cap
  ``station.drive_current_limit_A``, the motor's rated speed as the speed cap, and the
  target, clipped to the pay-out window ``hardware.payout_limit_m`` around the start-up
  pose and, for the screw, to the rod angles of the operating radius range;
- every cycle checks, in this order: faults the host saw (CAN error frames, 0xD error
  frames, corrupt frames from a driver), the age of every driver's latest feedback
  (``hardware.feedback_timeout_s``), the measured currents (``hardware.current_fault_A``),
  pay-outs (the window plus 2 mm) and rod angle (the range plus one rod turn), and the
  cycle's lateness behind real time (``hardware.deadline_s``). The first one latches the
  fault: the interface disarms, holds every driver where it is and resets them all, and
  sends no motion command again;
- ``close`` (every exit path: the ``with`` block, the CLI's ``finally`` and its SIGTERM
  and Ctrl-C handling) holds and resets the drivers and closes the bus and the logs.

A fault is latched at the first control cycle that sees it: within one control period of
an error frame, and within ``feedback_timeout_s`` plus a feedback period plus a control
period of a driver's last feedback (70 ms with the defaults).

``ArmHardware`` is the Drake system: the controller's ``payout_targets`` and
``screw_motor_speed`` in, the measured ``spool_payouts``, ``motor_currents`` and
``radius`` out, one ``cycle`` per control period. ``open_hardware`` opens what
``hardware.bus`` names: a CAN bus, or simulated drivers on a virtual bus.
"""

from __future__ import annotations

import contextlib
import signal
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from systems.lab_logs import FrameLog, StateLog
from systems.rmds_host import Fault, RmdsHost
from systems.rmds_protocol import Address
from systems.rmds_simulator import SimulatedRmds
from vdscsm_drake.arm import Arm
from vdscsm_drake.cables import spool_payouts_m
from vdscsm_drake.drive import CableDriveModel, quadrature_counts_per_rad
from vdscsm_drake.errors import HardwareError, check_in_range
from vdscsm_drake.params import CanDriver, Params, driver_addresses
from vdscsm_drake.screw import ScrewMechanism
from vdscsm_drake.units import A_TO_MA, M_TO_MM, RAD_PER_S_TO_RPM

# A measured pay-out this far beyond the window is a fault [m]; the rod, one turn [rad].
_PAYOUT_FAULT_MARGIN_M = 0.002
_ROD_FAULT_MARGIN_RAD = 2.0 * np.pi
# How long the start-up waits for the online-check echoes and the first feedback [s].
_ONLINE_TIMEOUT_S = 0.2
_FIRST_FEEDBACK_TIMEOUT_S = 0.5
INT16_MAX = 32767


@dataclass(frozen=True)
class Measurement:
    """The prototype's state from the drivers' latest feedback (SI)."""

    payouts_m: np.ndarray  # (3m,) cable released from each spool since start-up
    currents_A: np.ndarray  # (3m + 1,) coil currents, the screw motor's last
    rod_angle_rad: float
    radius_m: float


class HardwareInterface:
    """Safety and units around an ``RmdsHost`` (see the module docstring)."""

    def __init__(
        self,
        *,
        params: Params,
        host: RmdsHost,
        simulator: SimulatedRmds | None = None,
        frame_log: FrameLog | None = None,
        state_log_path: Path | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.params, self.host, self.simulator = params, host, simulator
        self._frame_log = frame_log
        self._clock = clock
        arm = Arm.from_params(params)
        self._screw = ScrewMechanism.from_params(params)
        cables = self._cables = arm.num_cables
        if len(host.addresses) != cables + 1:
            raise HardwareError(f"{len(host.addresses)} drivers for {cables} cables and the screw")
        hardware, station = params.hardware, params.station
        counts = hardware.encoder_counts_per_turn
        self._qc_per_rad = np.array(
            [
                quadrature_counts_per_rad(counts_per_turn=counts, gear_ratio=n)
                for n in driver_gear_ratios(params)
            ]
        )
        self._spool_m = params.cables.spool_radius_m
        radius0 = params.unit.radius_m
        self.initial_payouts_m = spool_payouts_m(
            segment_bends_rad=np.zeros(2 * arm.num_segments),
            radius_m=radius0,
            pretension_N=station.pretension_N,
            arm=arm,
        )
        self._rod0 = float(self._screw.rod_angle_for_radius_rad(radius_m=radius0))
        self._rod_target = self._rod0
        for name, motor in (
            ("cable_motor", params.cable_motor),
            ("screw.motor", params.screw.motor),
        ):
            check_in_range(
                f"{name}.rated_speed_rad_per_s",
                motor.rated_speed_rad_per_s,
                high=INT16_MAX / RAD_PER_S_TO_RPM,
                unit="rad/s",
                hint="the speed cap of an RMDS frame is at most 32767 rpm",
            )
        self._current_limits_mA = [round(station.drive_current_limit_A * A_TO_MA)] * (cables + 1)
        self._speed_limits_rpm = [
            round(params.cable_motor.rated_speed_rad_per_s * RAD_PER_S_TO_RPM)
        ] * cables + [round(params.screw.motor.rated_speed_rad_per_s * RAD_PER_S_TO_RPM)]
        self.home_qc: np.ndarray | None = None
        self.armed = False
        self.fault: Fault | None = None
        self._faults_seen = 0
        self._started = self._closed = self._stopped = False
        self._state_log = (
            None
            if state_log_path is None
            else StateLog(state_log_path, columns=self._state_columns())
        )

    # -- life cycle -----------------------------------------------------------------------

    def connect(self) -> None:
        """Start-up, online check and the start-up pose; HardwareError if a driver does
        not answer."""
        hardware = self.params.hardware
        self._started, self._stopped = True, False
        self.host.start(
            feedback_period_ms=hardware.feedback_period_ms, wait_s=hardware.startup_wait_s
        )
        offline = self.host.check_online(timeout_s=_ONLINE_TIMEOUT_S)
        if offline:
            self._stop()
            raise HardwareError(
                f"no online-check echo from {self._names(offline)} within"
                f" {_ONLINE_TIMEOUT_S * 1000:.0f} ms: check their power, the wiring and"
                " termination, and hardware.drivers"
            )
        end = self._clock() + _FIRST_FEEDBACK_TIMEOUT_S
        while any(f is None for f in self.host.feedback) and self._clock() < end:
            self.host.poll(timeout_s=0.005)
        silent = [k for k, f in enumerate(self.host.feedback) if f is None]
        if silent:
            self._stop()
            raise HardwareError(
                f"no feedback from {self._names(silent)} within"
                f" {_FIRST_FEEDBACK_TIMEOUT_S * 1000:.0f} ms of the start-up"
            )
        self.home_qc = np.array([f.position_qc for f in self.host.feedback], dtype=float)

    def arm(self) -> None:
        """Allows motion from the next control cycle on."""
        if self.fault is not None:
            raise HardwareError(f"cannot arm: a fault is latched ({self.fault.reason})")
        if self.home_qc is None:
            raise HardwareError("cannot arm before connect()")
        self._rod_target = self.measure().rod_angle_rad
        self.armed = True

    def close(self) -> None:
        """Holds and resets the drivers (when started), closes the logs and the bus."""
        if self._closed:
            return
        self._closed = True
        self.armed = False
        try:
            if self._started and not self._stopped:
                with _signals_blocked():  # a second Ctrl-C must not cut the stop short
                    self._stop()
        finally:
            if self._frame_log is not None:
                self._frame_log.close()
            if self._state_log is not None:
                self._state_log.close()
            self.host.bus.shutdown()
            if self.simulator is not None:
                self.simulator.close()

    def __enter__(self) -> HardwareInterface:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the control cycle ----------------------------------------------------------------

    def measure(self) -> Measurement:
        """The state from the latest feedback (the start-up pose before any)."""
        home, feedback = self.home_qc, self.host.feedback
        if home is None:
            turned = np.zeros(len(feedback))
        else:
            qc = np.array(
                [h if f is None else f.position_qc for h, f in zip(home, feedback, strict=True)]
            )
            turned = (qc - home) / self._qc_per_rad
        currents = np.array([0.0 if f is None else f.current_mA / A_TO_MA for f in feedback])
        c = self._cables
        rod = self._rod0 + float(turned[c])
        inside = float(np.clip(rod, 0.0, self._screw.rod_angle_max_rad))
        return Measurement(
            payouts_m=self.initial_payouts_m - self._spool_m * turned[:c],
            currents_A=currents,
            rod_angle_rad=rod,
            radius_m=float(self._screw.radius_at_rod_angle_m(rod_angle_rad=inside)),
        )

    def cycle(
        self,
        *,
        time_s: float,
        payout_targets_m: np.ndarray,
        screw_motor_speed_rad_per_s: float,
        period_s: float,
        lateness_s: float,
    ) -> Measurement:
        """One control cycle: read, check, command (when armed and not faulted), log.

        ``time_s`` is only logged; ``period_s`` advances the screw's target by the commanded
        speed; ``lateness_s`` is how far the cycle runs behind real time. A bus that fails to
        send or receive, and a target that is not a finite number, are faults like any other.
        """
        try:
            self.host.poll()
            bus_error = None
        except can.CanError as error:
            bus_error = f"bus: receiving failed: {error}"
        measured = self.measure()
        found = None if self.fault is not None else self._check(measured, lateness_s=lateness_s)
        if self.fault is None and bus_error is not None:
            found = (None, bus_error)
        finite = np.isfinite(payout_targets_m).all() and np.isfinite(screw_motor_speed_rad_per_s)
        if self.fault is None and found is None and not finite:
            found = (None, "a commanded pay-out or screw speed is not a finite number")
        if found is not None:
            self._latch(*found)
        targets = np.clip(
            payout_targets_m,
            self.initial_payouts_m - self.params.hardware.payout_limit_m,
            self.initial_payouts_m + self.params.hardware.payout_limit_m,
        )
        if self.armed:
            rod_speed = screw_motor_speed_rad_per_s / self.params.screw.motor.gear_ratio
            self._rod_target = float(
                np.clip(self._rod_target + period_s * rod_speed, 0.0, self._screw.rod_angle_max_rad)
            )
            turns = np.concatenate(
                [
                    (self.initial_payouts_m - targets) / self._spool_m,
                    [self._rod_target - self._rod0],
                ]
            )
            try:
                self.host.command(
                    positions_qc=np.round(self.home_qc + turns * self._qc_per_rad).astype(int),
                    current_limits_mA=self._current_limits_mA,
                    velocity_limits_rpm=self._speed_limits_rpm,
                )
            except can.CanError as error:
                self._latch(None, f"bus: sending failed: {error}")
        self._log(time_s, measured, targets)
        return measured

    def _check(self, measured: Measurement, *, lateness_s: float) -> tuple[int | None, str] | None:
        """The first fault this cycle sees, as (driver index or None for the bus, reason)."""
        hardware = self.params.hardware
        new = self.host.faults[self._faults_seen :]
        self._faults_seen = len(self.host.faults)
        if new:
            return new[0].driver, new[0].reason
        now = self._clock()
        timeout = hardware.feedback_timeout_s
        for index, feedback in enumerate(self.host.feedback):
            age = np.inf if feedback is None else now - feedback.received_s
            if age > timeout:
                return index, (
                    f"no feedback for {age * 1000:.0f} ms"
                    f" (hardware.feedback_timeout_s = {timeout * 1000:g} ms)"
                )
        for index, current in enumerate(measured.currents_A):
            if abs(current) > hardware.current_fault_A:
                return index, (
                    f"current {current:.3f} A beyond hardware.current_fault_A ="
                    f" {hardware.current_fault_A:g} A"
                )
        limit = hardware.payout_limit_m
        for index, payout in enumerate(measured.payouts_m - self.initial_payouts_m):
            if abs(payout) > limit + _PAYOUT_FAULT_MARGIN_M:
                return index, (
                    f"pay-out {payout * M_TO_MM:+.1f} mm from the start-up pose, beyond"
                    f" hardware.payout_limit_m = {limit * M_TO_MM:g} mm"
                )
        rod, rod_max = measured.rod_angle_rad, self._screw.rod_angle_max_rad
        if not -_ROD_FAULT_MARGIN_RAD <= rod <= rod_max + _ROD_FAULT_MARGIN_RAD:
            return (
                self._cables,
                f"rod angle {rod:.1f} rad outside the screw's range [0, {rod_max:.1f}] rad",
            )
        if lateness_s > hardware.deadline_s:
            return None, (
                f"the control cycle ran {lateness_s * 1000:.1f} ms late"
                f" (hardware.deadline_s = {hardware.deadline_s * 1000:g} ms)"
            )
        return None

    def _latch(self, driver: int | None, reason: str) -> None:
        where = "" if driver is None else f"{self._names([driver])}: "
        self.fault = Fault(time_s=self._clock(), driver=driver, reason=f"{where}{reason}")
        self.armed = False
        self._stop()

    def _stop(self) -> None:
        """Holds and resets the drivers; a stop that sent every frame is not repeated."""
        failures = len(self.host.faults)
        self.host.stop(current_limits_mA=self._current_limits_mA)
        self._stopped = len(self.host.faults) == failures
        if self._frame_log is not None:
            self._frame_log.flush()

    # -- names and logs -------------------------------------------------------------------

    def _names(self, indices: list[int]) -> str:
        def name(k: int) -> str:
            address = self.host.addresses[k]
            what = "screw driver" if k == self._cables else f"cable {k + 1} driver"
            return f"{what} (group {address.group}, number {address.number})"

        return ", ".join(name(k) for k in indices)

    def _state_columns(self) -> list[str]:
        drivers = [f"cable{k + 1}" for k in range(self._cables)] + ["screw"]
        columns = ["time_s", "armed", "fault"]
        for name in drivers:
            columns += [f"{name}_position_qc", f"{name}_current_mA", f"{name}_feedback_age_ms"]
        columns += [f"cable{k + 1}_payout_m" for k in range(self._cables)]
        columns += [f"cable{k + 1}_payout_target_m" for k in range(self._cables)]
        return [*columns, "rod_angle_rad", "rod_target_rad", "radius_m"]

    def _log(self, time_s: float, measured: Measurement, targets: np.ndarray) -> None:
        if self._frame_log is not None:
            self._frame_log.flush()
        if self._state_log is None:
            return
        now = self._clock()
        row: list[object] = [
            f"{time_s:.4f}",
            int(self.armed),
            "" if self.fault is None else self.fault.reason,
        ]
        for feedback in self.host.feedback:
            if feedback is None:
                row += ["", "", ""]
            else:
                age = (now - feedback.received_s) * 1000.0
                row += [feedback.position_qc, feedback.current_mA, f"{age:.1f}"]
        row += [f"{p:.7f}" for p in measured.payouts_m]
        row += [f"{p:.7f}" for p in targets]
        row += [
            f"{measured.rod_angle_rad:.5f}",
            f"{self._rod_target:.5f}",
            f"{measured.radius_m:.6f}",
        ]
        self._state_log.write(row)


@contextlib.contextmanager
def _signals_blocked() -> Iterator[None]:
    """SIGINT and SIGTERM held back (delivered afterwards) inside the block, where the
    platform allows it."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def driver_gear_ratios(params: Params) -> list[float]:
    """The gearhead ratio behind each driver: the 3m cable motors', then the screw motor's."""
    cables = 3 * params.chain.num_segments
    return [params.cable_motor.gear_ratio] * cables + [params.screw.motor.gear_ratio]


def rmds_addresses(params: Params) -> list[Address]:
    """The drivers' addresses (``vdscsm_drake.params.driver_addresses``) as protocol
    addresses: the 3m cable drivers in model order, then the screw driver."""
    return [Address(group=a.group, number=a.number) for a in driver_addresses(params)]


def open_hardware(params: Params, *, log_dir: Path | None = None) -> HardwareInterface:
    """The hardware ``params.hardware.bus`` names, connected (start-up done), disarmed.

    ``!CanDriver``: the bus python-can opens with that interface, channel and bit rate.
    ``!SimulatedDrivers``: simulated drivers (``SimulatedRmds``, the cable drives' and
    the screw's models at the station's gains, holding the pre-tension) on a virtual bus.
    With ``log_dir``, every frame goes to ``log_dir/frames.asc`` and the state of every
    control cycle to ``log_dir/state.csv``.
    """
    addresses = rmds_addresses(params)
    bus_config = params.hardware.bus
    simulator = None
    if isinstance(bus_config, CanDriver):
        try:
            bus = can.Bus(
                interface=bus_config.interface,
                channel=bus_config.channel,
                bitrate=bus_config.bitrate,
            )
        except (can.CanError, OSError, ValueError, ImportError) as error:
            raise HardwareError(
                f"cannot open the CAN bus hardware.bus = !CanDriver {{interface:"
                f" {bus_config.interface}, channel: {bus_config.channel}, bitrate:"
                f" {bus_config.bitrate}}}: {error} (use --dry-run for the simulated drivers)"
            ) from error
    else:
        channel = bus_config.channel or f"vdscsm-{uuid.uuid4().hex}"
        simulator = simulated_drivers(
            params, addresses=addresses, channel=channel, reset_time_s=bus_config.reset_time_s
        ).start()
        bus = can.Bus(interface="virtual", channel=channel)
    frame_log = state_log = None
    if log_dir is not None:
        log_dir.mkdir(parents=True, exist_ok=True)
        frame_log, state_log = FrameLog(log_dir / "frames.asc"), log_dir / "state.csv"
    interface = HardwareInterface(
        params=params,
        host=RmdsHost(bus=bus, addresses=addresses, on_frame=frame_log),
        simulator=simulator,
        frame_log=frame_log,
        state_log_path=state_log,
    )
    try:
        interface.connect()
    except BaseException:
        interface.close()
        raise
    return interface


def simulated_drivers(
    params: Params, *, addresses: list[Address], channel: str, reset_time_s: float
) -> SimulatedRmds:
    """Simulated RMDS drivers for ``params``'s arm on the virtual ``channel`` (not started),
    the cables holding the pre-tension."""
    cables = 3 * params.chain.num_segments
    simulator = SimulatedRmds(
        bus=can.Bus(interface="virtual", channel=channel),
        addresses=addresses,
        drives=[CableDriveModel.from_params(params)] * cables
        + [CableDriveModel.screw_from_params(params)],
        gear_ratios=driver_gear_ratios(params),
        counts_per_turn=params.hardware.encoder_counts_per_turn,
        reset_time_s=reset_time_s,
    )
    simulator.set_load_tensions([params.station.pretension_N] * cables + [0.0])
    return simulator


class ArmHardware(LeafSystem):
    """The prototype as a Drake system: one ``HardwareInterface.cycle`` every ``period_s``.

    Ports:
    - input ``payout_targets`` (3m) [m]; input ``screw_motor_speed`` (1) [rad/s];
    - output ``spool_payouts`` (3m) [m]; ``motor_currents`` (3m + 1) [A]; ``radius`` (1) [m],
      from the latest cycle's measurement.

    The cycle's lateness is how far the wall clock has run past the simulated time since
    the first cycle (or ``restart_pacing``); run it under a Simulator at real-time rate 1,
    and restart both the Simulator's pacing (``ResetStatistics``) and this one's after a
    pause between ``AdvanceTo`` calls, or the Simulator runs the missed cycles back to back.
    """

    def __init__(self, *, interface: HardwareInterface, period_s: float) -> None:
        super().__init__()
        self.interface = interface
        self._period = period_s
        self._cables = cables = len(interface.initial_payouts_m)
        self._wall_offset_s: float | None = None
        first = interface.measure()
        self._state = self.DeclareDiscreteState(self._pack(first))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self.payout_targets = self.DeclareVectorInputPort("payout_targets", cables)
        self.screw_motor_speed = self.DeclareVectorInputPort("screw_motor_speed", 1)
        ticket = {self.xd_ticket()}
        self.spool_payouts = self.DeclareVectorOutputPort(
            "spool_payouts", cables, self._CalcPayouts, prerequisites_of_calc=ticket
        )
        self.motor_currents = self.DeclareVectorOutputPort(
            "motor_currents", cables + 1, self._CalcCurrents, prerequisites_of_calc=ticket
        )
        self.radius = self.DeclareVectorOutputPort(
            "radius", 1, self._CalcRadius, prerequisites_of_calc=ticket
        )

    def restart_pacing(self) -> None:
        """The next cycle counts as on time (a new start of real-time pacing)."""
        self._wall_offset_s = None

    @staticmethod
    def _pack(measured: Measurement) -> np.ndarray:
        return np.concatenate([measured.payouts_m, measured.currents_A, [measured.radius_m]])

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        time_s = context.get_time()
        wall = time.perf_counter()
        if self._wall_offset_s is None:
            self._wall_offset_s = wall - time_s
        measured = self.interface.cycle(
            time_s=time_s,
            payout_targets_m=self.payout_targets.Eval(context),
            screw_motor_speed_rad_per_s=float(self.screw_motor_speed.Eval(context)[0]),
            period_s=self._period,
            lateness_s=wall - self._wall_offset_s - time_s,
        )
        discrete.get_mutable_vector(self._state).SetFromVector(self._pack(measured))

    def _CalcPayouts(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[: self._cables])

    def _CalcCurrents(self, context: Context, output: BasicVector) -> None:
        c = self._cables
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[c : 2 * c + 1])

    def _CalcRadius(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._state).get_value()[-1])
