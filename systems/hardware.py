"""The prototype over CAN, in place of the simulated plant, drives and screw.

``HardwareInterface`` turns the station's SI commands into RMDS frames and the drivers'
feedback back into SI, and keeps the arm safe, on the host, because the drivers have no
command watchdog. In short:

- start-up (``connect``): the manual's sequence, the online check of every driver, and
  the first feedback of every driver, taken as the start-up pose (the encoders are
  incremental: start the arm straight at ``unit.radius_m``, as the simulation starts, or
  home it, ``systems.homing``, which moves the zeros, ``offset_readings``);
- nothing moves until ``enable_motion`` is called (explicit arming); then every control cycle sends
  each driver a current-velocity-position frame: the current cap
  ``station.drive_current_limit_A``, the motor's rated speed as the speed cap, and the
  target. A cable's target is its pay-out reference, which follows the commanded pay-out
  at most at ``hardware.cable_speed_limit_m_per_s`` (a step is ramped); the screw's
  target follows the commanded screw speed, capped at the screw motor's rated speed,
  never away from the rod angles of the operating radius range (inside them it stays
  inside; a target outside them, as the homing's reading offset leaves it, moves only
  towards them);
- every cycle checks, in this order: a stop signal (deferred from ``enable_motion`` to the end of
  the stop, ``vdscsm_drake.interrupts``), faults the host saw (CAN error frames, 0xD
  error frames, corrupt frames from a driver, command frames to a driver or its group
  that this host did not send), the age of every driver's latest feedback
  (``hardware.feedback_timeout_s``), the plausibility of every driver's motion since its
  previous feedback (no farther than commanded, no faster than its speed cap: an encoder
  that jumped, a driver that rebooted), a position frozen while the driver is commanded
  to move (``hardware.stale_feedback_frames``), the measured currents
  (``hardware.current_fault_A``), pay-outs (the window ``hardware.payout_limit_m`` plus
  2 mm) and rod angle (the range plus one rod turn), the following errors of the cables
  and the screw (``hardware.following_error_m``, ``hardware.screw_following_error_rad``),
  the cycle's lateness behind real time (``hardware.deadline_s``), the supervisor
  process, and the commands themselves (a pay-out target outside the window or not
  finite, a screw speed that is not finite). Any exception of the bus, of whatever type,
  is a fault too. The first one latches the fault: the interface disarms, holds every
  driver where it is and resets them all, and sends no motion command again;
- ``close`` (every exit path: the ``with`` block, the CLI's ``finally``, interpreter
  exit for an interface left open) holds and resets the drivers with stop signals
  deferred, and closes the bus and the logs. For SIGKILL, crashes and a frozen host,
  ``systems.supervisor`` does the stop from a second process. The fault table is in
  ``docs/safety.md``.

A fault is latched at the first control cycle that sees it: within one control period of
an error frame, and within ``feedback_timeout_s`` plus a feedback period plus a control
period of a driver's last feedback (70 ms with the defaults).

``ArmHardware`` is the Drake system: the controller's ``payout_targets`` and
``screw_motor_speed`` in, the measured ``spool_payouts``, ``motor_currents`` and
``radius`` out, one ``cycle`` per control period. ``open_hardware`` opens what
``hardware.bus`` names: a CAN bus, or simulated drivers on a virtual bus.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import uuid
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from systems.clock import LockstepClock, PacedClock, first_cycle_time_s
from systems.digital_twin import TwinArm
from systems.lab_logs import FrameLog, LogFolder, StateLog
from systems.rmds_host import POSITION_NOISE_QC, Fault, Feedback, RmdsHost
from systems.rmds_protocol import Address
from systems.rmds_simulator import SimulatedRmds
from systems.supervisor import Supervisor
from vdscsm_drake import interrupts
from vdscsm_drake.arm import Arm
from vdscsm_drake.cable_drive_model import CableDriveModel, quadrature_counts_per_rad
from vdscsm_drake.cables import spool_payouts_m
from vdscsm_drake.errors import HardwareError, check_in_range
from vdscsm_drake.params import (
    CanDriver,
    Params,
    SimulatedDrivers,
    driver_addresses,
    dump_params,
    load_params,
)
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.unit_conversions import A_TO_MA, M_TO_MM, RAD_PER_S_TO_RPM

_logger = logging.getLogger(__name__)
# A measured pay-out this far beyond the window is a fault [m]; the rod, one turn [rad].
_PAYOUT_FAULT_MARGIN_M = 0.002
_ROD_FAULT_MARGIN_RAD = 2.0 * np.pi
# How long the start-up waits for the online-check echoes and the first feedback [s].
_ONLINE_TIMEOUT_S = 0.2
_FIRST_FEEDBACK_TIMEOUT_S = 0.5
INT16_MAX = 32767
# Motion plausibility: a driver moves at most this factor times its speed cap, over the
# time between its feedback frames plus two feedback periods (frames arrive bunched),
# plus this many counts (encoder noise).
_SPEED_MARGIN = 1.5
_PLAUSIBLE_MARGIN_QC = 64
# A driver counts as commanded to move when its target is this far from where it reports,
# and a driver moves at most this much farther than it was commanded between two
# feedback frames (its loop's overshoot) [m of cable; for the screw, the same counts].
_MOVE_THRESHOLD_M = 0.0002
_PLAUSIBLE_MARGIN_M = 0.0005
_ROD_TARGET_SPEED_FRACTION = 0.8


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
        run_id: str = "",
        supervisor: Supervisor | None = None,
    ) -> None:
        self.params, self.host, self.simulator = params, host, simulator
        self._frame_log = frame_log
        self._supervisor = supervisor
        self.clock = host.clock  # the one clock of the host (``systems.clock``)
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
        self._reference_m = self.initial_payouts_m.copy()
        self._rod0 = float(self._screw.rod_angle_for_radius_rad(radius_m=radius0))
        self._rod_target = self._rod0
        # (rod angle inside the range, the radius there) of the last measurement.
        self._radius_at = (math.nan, math.nan)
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
        self._current_limits_mA = hold_current_limits_mA(params)
        self._speed_limits_rpm = [
            round(params.cable_motor.rated_speed_rad_per_s * RAD_PER_S_TO_RPM)
        ] * cables + [round(params.screw.motor.rated_speed_rad_per_s * RAD_PER_S_TO_RPM)]
        gears = np.array(driver_gear_ratios(params))
        # Each driver's speed cap at its output [qc/s], and the screw's rod speed cap.
        self._speed_caps_qc_per_s: list[float] = (
            np.array(self._speed_limits_rpm) / RAD_PER_S_TO_RPM / gears * self._qc_per_rad
        ).tolist()
        # The rod target moves at most at this fraction of the speed cap sent to the
        # driver, so that the motor can keep up with it (at the cap it would fall behind
        # without bound and trip the following error on a long radius change).
        self._rod_speed_cap_rad_per_s = (
            _ROD_TARGET_SPEED_FRACTION * params.screw.motor.rated_speed_rad_per_s / gears[-1]
        )
        self._move_threshold_qc: list[float] = (
            _MOVE_THRESHOLD_M / self._spool_m * self._qc_per_rad
        ).tolist()
        self._checked: list[Feedback | None] = [None] * (cables + 1)
        # The target sent to each driver when its checked feedback was taken [qc].
        self._checked_targets: list[float | None] = [None] * (cables + 1)
        self._plausible_margin_qc: list[float] = (
            _PLAUSIBLE_MARGIN_M / self._spool_m * self._qc_per_rad
        ).tolist()
        self._targets_qc: np.ndarray | None = None
        # When (the host's clock) each driver's target last moved away from where it reports.
        self._away_since_s: list[float | None] = [None] * (cables + 1)
        self.home_qc: np.ndarray | None = None
        self.motion_enabled = False
        self.fault: Fault | None = None
        self._faults_seen = 0
        self._started = self._closed = self._stopped = False
        self._state_log = (
            None
            if state_log_path is None
            else StateLog(state_log_path, columns=self._state_columns(), run_id=run_id)
        )

    # -- life cycle -----------------------------------------------------------------------

    def connect(self) -> None:
        """Start-up, online check and the start-up pose; HardwareError if a driver does
        not answer."""
        self._started, self._stopped = True, False
        _OPEN.add(self)
        interrupts.install()  # SIGTERM in a script then runs its finally and with exits
        try:
            offline = self._start_up()
        except Exception as error:  # a bus that fails during the start-up: stop, say why
            self._stop()
            raise HardwareError(
                f"the start-up failed on the bus: {type(error).__name__}: {error}"
            ) from error
        if offline:
            self._stop()
            raise HardwareError(
                f"no online-check echo from {self._names(offline)} within"
                f" {_ONLINE_TIMEOUT_S * 1000:.0f} ms: check their power, the wiring and"
                " termination, and hardware.drivers"
            )
        silent = [k for k, f in enumerate(self.host.feedback) if f is None]
        if silent:
            self._stop()
            raise HardwareError(
                f"no feedback from {self._names(silent)} within"
                f" {_FIRST_FEEDBACK_TIMEOUT_S * 1000:.0f} ms of the start-up"
            )
        self.home_qc = np.array([f.position_qc for f in self.host.feedback], dtype=float)
        self._checked = list(self.host.feedback)
        _logger.info("connected: %d drivers online, motion disabled", len(self.host.feedback))

    def _start_up(self) -> list[int]:
        """The manual's sequence, the online check and the wait for every driver's first
        feedback; returns the drivers that did not echo the online check."""
        hardware = self.params.hardware
        self.host.start(
            feedback_period_ms=hardware.feedback_period_ms, wait_s=hardware.startup_wait_s
        )
        offline = self.host.check_online(timeout_s=_ONLINE_TIMEOUT_S)
        end = self.clock.now() + _FIRST_FEEDBACK_TIMEOUT_S
        while not offline and any(f is None for f in self.host.feedback) and self.clock.now() < end:
            self.host.poll(timeout_s=0.005)
        return offline

    def enable_motion(self) -> None:
        """Allows motion from the next control cycle on."""
        if self.fault is not None:
            raise HardwareError(f"cannot enable motion: a fault is latched ({self.fault.reason})")
        if self.home_qc is None:
            raise HardwareError("cannot enable motion before connect()")
        if self._closed or self._stopped:
            raise HardwareError(
                "cannot enable motion: the drivers were stopped; open the hardware again"
            )
        if self.motion_enabled:
            return
        measured = self.measure()
        self._rod_target = measured.rod_angle_rad
        self._reference_m = measured.payouts_m.copy()
        self.motion_enabled = True
        _logger.info("motion enabled")
        if self._supervisor is not None:
            self._supervisor.armed()

    def disable_motion(self) -> None:
        """Holds and resets the drivers at the end of a run; the interface stays open (its
        measurements and logs), and arming again needs a new start-up. Nothing happens
        when it is not armed."""
        if not self.motion_enabled:
            return
        self.motion_enabled = False
        self._stop_and_tell_supervisor()
        _logger.info("motion disabled: the drivers are held and reset")

    def close(self) -> None:
        """Holds and resets the drivers (when started and not yet stopped), then closes the
        logs, the bus and the supervisor, all with stop signals deferred
        (``vdscsm_drake.interrupts``: one that arrives is raised afterwards). A failure to
        close something after the stop is logged (an error of this module's logger) and
        the rest is still closed. An interface left open is closed at interpreter exit."""
        with interrupts.deferred():
            if self._closed:
                return
            self._closed = True
            self.motion_enabled = False
            try:
                if self._started and not self._stopped:
                    self._stop()
            except Exception as error:  # the logs, the bus and the rest are still closed
                _logger.error("stopping the drivers: %s: %s", type(error).__name__, error)
            released = self._stopped or not self._started
            closers = [
                self._frame_log and self._frame_log.close,
                self._state_log and self._state_log.close,
                self.host.bus.shutdown,
                self.simulator and self.simulator.close,
                self._supervisor and (self._supervisor.release if released else None),
            ]
            for closer in filter(None, closers):
                try:
                    closer()
                except Exception as error:  # everything else is still closed
                    _logger.error("closing the hardware: %s: %s", type(error).__name__, error)
            _OPEN.discard(self)

    def __enter__(self) -> HardwareInterface:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def rod_target_rad(self) -> float:
        """The rod angle the screw's driver is sent towards [rad]."""
        return self._rod_target

    def offset_readings(
        self, *, payout_offsets_m: np.ndarray | None = None, rod_angle_offset_rad: float = 0.0
    ) -> None:
        """Moves the encoders' zeros (homing, ``systems.homing``): from now on each pay-out
        reads ``payout_offsets_m`` [m] more and the rod ``rod_angle_offset_rad`` [rad]
        more. The references and targets move with the readings, so nothing is commanded
        to move (a rod target that the offset puts outside the range moves only towards
        it)."""
        offsets = np.zeros(self._cables) if payout_offsets_m is None else payout_offsets_m
        offsets = np.asarray(offsets, dtype=float)
        if (
            offsets.shape != (self._cables,)
            or not np.isfinite([*offsets, rod_angle_offset_rad]).all()
        ):
            raise ValueError(
                f"offset_readings: {self._cables} finite pay-out offsets and a finite rod"
                f" offset expected, got {offsets.tolist()} and {rod_angle_offset_rad}"
            )
        shift = np.concatenate([offsets / self._spool_m, [-rod_angle_offset_rad]])
        self.home_qc = self.home_qc + shift * self._qc_per_rad
        self._reference_m = self._reference_m + offsets
        self._rod_target += rod_angle_offset_rad

    # -- the control cycle ----------------------------------------------------------------

    def measure(self) -> Measurement:
        """The state from the latest feedback (the start-up pose before any)."""
        home, feedback = self.home_qc, self.host.feedback
        # Per driver in Python floats: seven values, where numpy's per-call cost would
        # dominate; the same operations in the same order as the arrays would do them.
        turned = (
            [0.0] * len(feedback)
            if home is None
            else [
                0.0 if f is None else (f.position_qc - h) / k
                for h, k, f in zip(home.tolist(), self._qc_per_rad.tolist(), feedback, strict=True)
            ]
        )
        currents = [0.0 if f is None else f.current_mA / A_TO_MA for f in feedback]
        spool, c = self._spool_m, self._cables
        initial = self.initial_payouts_m.tolist()
        payouts = [p - spool * t for p, t in zip(initial, turned[:c], strict=True)]
        rod = self._rod0 + turned[c]
        inside = min(max(rod, 0.0), self._screw.rod_angle_max_rad)
        if inside != self._radius_at[0]:  # the screw moved (it rests most of the time)
            self._radius_at = (
                inside,
                float(self._screw.radius_at_rod_angle_m(rod_angle_rad=inside)),
            )
        return Measurement(
            payouts_m=np.array(payouts),
            currents_A=np.array(currents),
            rod_angle_rad=rod,
            radius_m=self._radius_at[1],
        )

    def cycle(
        self,
        *,
        time_s: float,
        payout_targets_m: np.ndarray,
        screw_motor_speed_rad_per_s: float,
        period_s: float,
        lateness_s: float,
        host_fault: str | None = None,
    ) -> Measurement:
        """One control cycle: read, check, command (when armed and not faulted), log.

        ``time_s`` is only logged; ``period_s`` advances the pay-out references and the
        screw's target; ``lateness_s`` is how far the cycle runs behind real time. A bus
        that fails to send or receive, with any exception, a command outside what the
        module docstring allows, and ``host_fault`` (a fault of the host's own: its estimates
        of the pose did not converge, the homing failed) are faults like any other.
        """
        bus_error = None
        try:
            self.host.poll()
        except Exception as error:
            bus_error = f"bus: receiving failed: {type(error).__name__}: {error}"
        measured = self.measure()
        if self.fault is None:
            found = self._check(measured, lateness_s=lateness_s)
            if found is None and bus_error is not None:
                found = (None, bus_error)
            if found is None:
                found = self._check_commands(payout_targets_m, screw_motor_speed_rad_per_s)
            if found is None and host_fault is not None:
                found = (None, host_fault)
            if found is not None:
                self._latch(*found)
        if self.motion_enabled:
            # The ramp and the screw's cap scale with the period: never more than two.
            period = min(max(period_s, 0.0), 2.0 * self.params.station.control_period_s)
            self._advance_targets(payout_targets_m, screw_motor_speed_rad_per_s, period)
            try:
                self.host.command(
                    positions_qc=self._targets_qc.astype(int).tolist(),
                    current_limits_mA=self._current_limits_mA,
                    velocity_limits_rpm=self._speed_limits_rpm,
                )
            except Exception as error:
                self._latch(None, f"bus: sending failed: {type(error).__name__}: {error}")
        if self.motion_enabled and self._supervisor is not None:
            self._supervisor.heartbeat()
        self._log(time_s, measured, self._reference_m)
        return measured

    def _advance_targets(
        self, payout_targets_m: np.ndarray, screw_speed_rad_per_s: float, period_s: float
    ) -> None:
        """Moves the pay-out references towards the targets at the cable speed limit and
        the rod target at the commanded speed, capped at the rated speed, in the range."""
        self._reference_m = ramp_payout_references(
            references_m=self._reference_m,
            targets_m=payout_targets_m,
            step_m=self.params.hardware.cable_speed_limit_m_per_s * period_s,
        )
        cap = self._rod_speed_cap_rad_per_s
        rod_speed = min(max(screw_speed_rad_per_s / self.params.screw.motor.gear_ratio, -cap), cap)
        rod_target = self._rod_target + period_s * rod_speed
        # Inside the range; a target outside it (readings offset by ``offset_readings``)
        # moves only towards it.
        low = min(0.0, self._rod_target)
        high = max(self._screw.rod_angle_max_rad, self._rod_target)
        self._rod_target = float(min(max(rod_target, low), high))
        turns = np.concatenate(
            [
                (self.initial_payouts_m - self._reference_m) / self._spool_m,
                [self._rod_target - self._rod0],
            ]
        )
        self._targets_qc = np.rint(self.home_qc + turns * self._qc_per_rad)

    def _check_commands(
        self, payout_targets_m: np.ndarray, screw_speed_rad_per_s: float
    ) -> tuple[int | None, str] | None:
        """A command the interface refuses: not finite, or a pay-out outside the window."""
        targets = np.asarray(payout_targets_m, dtype=float)
        limit = self.params.hardware.payout_limit_m
        # The usual case in one test: every pay-out inside the window (NaN is not), and a
        # finite screw speed.
        inside = np.abs(targets - self.initial_payouts_m) <= limit
        if inside.all() and math.isfinite(screw_speed_rad_per_s):
            return None
        if not (np.isfinite(targets).all() and np.isfinite(screw_speed_rad_per_s)):
            return None, "a commanded pay-out or screw speed is not a finite number"
        beyond = np.flatnonzero(np.abs(targets - self.initial_payouts_m) > limit)
        if beyond.size:
            k = int(beyond[0])
            with np.errstate(over="ignore"):  # 1e308 m shows as inf mm
                offset = (targets[k] - self.initial_payouts_m[k]) * M_TO_MM
            return k, (
                f"commanded pay-out {offset:+.6g} mm from the start-up pose, beyond"
                f" hardware.payout_limit_m = {limit * M_TO_MM:g} mm: refused"
            )
        return None

    def _check(self, measured: Measurement, *, lateness_s: float) -> tuple[int | None, str] | None:
        """The first fault this cycle sees, as (driver index or None for the bus, reason)."""
        hardware = self.params.hardware
        new = self.host.faults[self._faults_seen :]
        self._faults_seen = len(self.host.faults)
        if new:
            return new[0].driver, new[0].reason
        now = self.clock.now()
        timeout = hardware.feedback_timeout_s
        for index, feedback in enumerate(self.host.feedback):
            age = np.inf if feedback is None else now - feedback.received_s
            if age > timeout:
                return index, (
                    f"no feedback for {age * 1000:.0f} ms"
                    f" (hardware.feedback_timeout_s = {timeout * 1000:g} ms)"
                )
        found = self._check_motion()
        if found is not None:
            return found
        for index, current in enumerate(measured.currents_A.tolist()):
            if abs(current) > hardware.current_fault_A:
                return index, (
                    f"current {current:.3f} A beyond hardware.current_fault_A ="
                    f" {hardware.current_fault_A:g} A"
                )
        limit = hardware.payout_limit_m
        for index, payout in enumerate((measured.payouts_m - self.initial_payouts_m).tolist()):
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
        if self.motion_enabled:
            errors = np.abs(self._reference_m - measured.payouts_m)
            worst = int(np.argmax(errors))
            if errors[worst] > hardware.following_error_m:
                return worst, (
                    f"following error {errors[worst] * M_TO_MM:.1f} mm between the pay-out"
                    f" reference and the measured pay-out, beyond hardware.following_error_m ="
                    f" {hardware.following_error_m * M_TO_MM:g} mm"
                )
            rod_error = abs(self._rod_target - measured.rod_angle_rad)
            if rod_error > hardware.screw_following_error_rad:
                return self._cables, (
                    f"following error {rod_error:.2f} rad between the rod target and the"
                    " measured rod angle, beyond hardware.screw_following_error_rad ="
                    f" {hardware.screw_following_error_rad:g} rad"
                )
        if lateness_s > hardware.deadline_s:
            return None, (
                f"the control cycle ran {lateness_s * 1000:.1f} ms late"
                f" (hardware.deadline_s = {hardware.deadline_s * 1000:g} ms)"
            )
        if self._supervisor is not None and not self._supervisor.alive():
            return None, "the supervisor process has exited: nothing would stop a crashed host"
        return None

    def _check_motion(self) -> tuple[int, str] | None:
        """Each driver's motion since its previous feedback: no faster than its speed cap
        allows, and, while armed, no farther than its commanded motion (towards its
        target) plus ``_PLAUSIBLE_MARGIN_M``; and a position frozen while the driver is
        commanded to move (stale or replayed feedback)."""
        period = self.params.hardware.feedback_period_ms / 1000.0
        found = None
        targets = None if self._targets_qc is None else self._targets_qc.tolist()
        for index, feedback in enumerate(self.host.feedback):
            before = self._checked[index]
            if feedback is None or before is None or feedback is before:
                continue
            moved = abs(feedback.position_qc - before.position_qc)
            span = feedback.received_s - before.received_s + 2.0 * period
            allowed = _SPEED_MARGIN * self._speed_caps_qc_per_s[index] * span
            why = "more than its speed cap allows"
            sent_before = self._checked_targets[index]
            if targets is not None and sent_before is not None:
                commanded = abs(targets[index] - sent_before) + abs(
                    sent_before - before.position_qc
                )
                if commanded + self._plausible_margin_qc[index] < allowed:
                    allowed = commanded + self._plausible_margin_qc[index]
                    why = "farther than it was commanded"
            if found is None and moved > allowed + _PLAUSIBLE_MARGIN_QC:
                found = (
                    index,
                    (
                        f"position jumped {moved} qc between feedback frames, {why}"
                        f" ({allowed + _PLAUSIBLE_MARGIN_QC:.0f} qc): an encoder jump or a driver"
                        " that restarted"
                    ),
                )
            self._checked[index] = feedback
            self._checked_targets[index] = None if targets is None else targets[index]
        if found is not None or targets is None:
            return found
        frames = self.params.hardware.stale_feedback_frames
        window_s = frames * period
        now = self.clock.now()
        for index, feedback in enumerate(self.host.feedback):
            if feedback is None:
                continue
            away = abs(targets[index] - feedback.position_qc)
            if away <= self._move_threshold_qc[index]:
                self._away_since_s[index] = None
                continue
            if self._away_since_s[index] is None:
                self._away_since_s[index] = now
            # Frozen for the whole window, and commanded away for all of it.
            since = max(self.host.unchanged_since_s[index], self._away_since_s[index])
            if self.host.repeats[index] >= frames and now - since >= window_s:
                return index, (
                    f"position frozen within {POSITION_NOISE_QC} qc for"
                    f" {self.host.repeats[index] + 1} feedback frames while commanded"
                    f" {away:.0f} qc away: stale or replayed feedback, or a blocked motor"
                )
        return None

    def _latch(self, driver: int | None, reason: str) -> None:
        where = "" if driver is None else f"{self._names([driver])}: "
        self.fault = Fault(time_s=self.clock.now(), driver=driver, reason=f"{where}{reason}")
        _logger.warning("fault latched: %s", self.fault.reason)
        self.motion_enabled = False
        self._stop_and_tell_supervisor()

    def _stop_and_tell_supervisor(self) -> None:
        with interrupts.deferred():
            self._stop()
            if self._supervisor is not None and self._stopped:
                self._supervisor.disarmed()

    def _stop(self) -> None:
        """Holds and resets the drivers; a stop that sent every frame is not repeated."""
        failures = len(self.host.faults)
        self._stopped = self.host.stop(current_limits_mA=self._current_limits_mA)
        _logger.info(
            "drivers stopped" if self._stopped else "drivers stopped, not every frame sent"
        )
        for fault in self.host.faults[failures:]:
            _logger.error("while stopping the drivers: %s", fault.reason)
        if self._frame_log is not None:
            with contextlib.suppress(OSError):  # a full disk must not skip the rest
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
        now = self.clock.now()
        row: list[object] = [
            f"{time_s:.4f}",
            int(self.motion_enabled),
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


# Every interface that started and is not closed yet: closed at interpreter exit.
_OPEN: set[HardwareInterface] = set()


@atexit.register
def _close_open_interfaces() -> None:
    for interface in list(_OPEN):
        try:
            interface.close()
        except BaseException as error:  # the others are closed all the same
            _logger.error("closing the hardware at exit: %s", error)


def ramp_payout_references(
    *, references_m: np.ndarray, targets_m: np.ndarray, step_m: float
) -> np.ndarray:
    """The pay-out references one cycle on: each moved towards its target by at most
    ``step_m`` (the cable speed limit times the period) [m]."""
    return references_m + np.minimum(np.maximum(targets_m - references_m, -step_m), step_m)


def hold_current_limits_mA(params: Params) -> list[int]:
    """The current cap of every driver's frames, holds included [mA]."""
    return [round(params.station.drive_current_limit_A * A_TO_MA)] * (
        3 * params.chain.num_segments + 1
    )


def driver_gear_ratios(params: Params) -> list[float]:
    """The gearhead ratio behind each driver: the 3m cable motors', then the screw motor's."""
    cables = 3 * params.chain.num_segments
    return [params.cable_motor.gear_ratio] * cables + [params.screw.motor.gear_ratio]


def rmds_addresses(params: Params) -> list[Address]:
    """The drivers' addresses (``vdscsm_drake.params.driver_addresses``) as protocol
    addresses: the 3m cable drivers in model order, then the screw driver."""
    return [Address(group=a.group, number=a.number) for a in driver_addresses(params)]


def open_hardware(params: Params, *, log: LogFolder | None = None) -> HardwareInterface:
    """The hardware ``params.hardware.bus`` names, connected (start-up done), disarmed.

    ``!CanDriver``: the bus python-can opens with that interface, channel and bit rate,
    with the supervisor process watching this one (``hardware.supervisor``; not on the
    in-process ``virtual`` interface, which no other process can share).
    ``!SimulatedDrivers``: simulated drivers on a virtual bus (``simulated_drivers``),
    on the host's clock of its ``timing``: ``LockstepClock`` or ``PacedClock``, whose
    waits run the drivers (no thread of their own).
    With ``log`` (opened first, so that a bad folder fails before any frame), every frame
    goes to ``frames.asc`` and the state of every control cycle to ``state.csv`` in it.
    Whatever this opened is closed again when it fails.
    """
    addresses = rmds_addresses(params)
    bus_config = params.hardware.bus
    with contextlib.ExitStack() as opened:
        simulator = supervisor = clock = None
        if isinstance(bus_config, CanDriver):
            bus = _open_bus(bus_config)
            opened.callback(bus.shutdown)
            if params.hardware.supervisor and bus_config.interface != "virtual":
                supervisor = _start_supervisor(params, addresses)
                opened.callback(supervisor.kill)
        else:
            channel = bus_config.channel or f"vdscsm-{uuid.uuid4().hex}"
            simulator = simulated_drivers(params, addresses=addresses, channel=channel)
            opened.callback(simulator.close)
            clock = simulator.clock
            bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
            opened.callback(bus.shutdown)
        frame_log = state_log = None
        if log is not None:
            frame_log = FrameLog(log.path / "frames.asc", run_id=log.run_id, clock=clock)
            opened.callback(frame_log.close)
            state_log = log.path / "state.csv"
        interface = HardwareInterface(
            params=params,
            host=RmdsHost(bus=bus, addresses=addresses, on_frame=frame_log, clock=clock),
            simulator=simulator,
            frame_log=frame_log,
            state_log_path=state_log,
            run_id="" if log is None else log.run_id,
            supervisor=supervisor,
        )
        opened.pop_all()  # from here on, the interface closes them
    try:
        interface.connect()
    except BaseException:
        interface.close()
        raise
    return interface


def _open_bus(config: CanDriver) -> can.BusABC:
    try:
        return can.Bus(interface=config.interface, channel=config.channel, bitrate=config.bitrate)
    except Exception as error:
        raise HardwareError(
            f"cannot open the CAN bus hardware.bus = !CanDriver {{interface:"
            f" {config.interface}, channel: {config.channel}, bitrate:"
            f" {config.bitrate}}}: {error} (use --dry-run for the simulated drivers)"
        ) from error


def _start_supervisor(params: Params, addresses: list[Address]) -> Supervisor:
    config = params.hardware.bus
    try:
        return Supervisor.start(
            interface=config.interface,
            channel=config.channel,
            bitrate=config.bitrate,
            addresses=addresses,
            current_limits_mA=hold_current_limits_mA(params),
            feedback_period_s=params.hardware.feedback_period_ms / 1000.0,
        )
    except (OSError, RuntimeError) as error:
        raise HardwareError(
            f"{error} (hardware.supervisor: false runs without it, and then kill -9 leaves"
            " the motors powered)"
        ) from error


def simulated_drivers(
    params: Params,
    *,
    addresses: list[Address],
    channel: str,
    interface: str = "virtual",
    config: SimulatedDrivers | None = None,
    threaded: bool = False,
) -> SimulatedRmds:
    """Simulated RMDS drivers for ``params``'s arm as ``config`` (None: ``hardware.bus``,
    or the defaults where that is a ``!CanDriver``) describes them, on ``channel`` of the
    python-can ``interface``, their cables holding the pre-tension: on the host's simulated
    clock of its ``timing`` (``simulator.clock``, whose waits run them), or, ``threaded``,
    on the machine's clock in a thread of their own (started). Physics "plant": the
    twin's arm (``TwinArm``) of the parameters with ``true_arm`` applied, its cables with
    ``initial_slack_m`` paid out; "quasi-static": the drives' models."""
    if config is None:
        bus = params.hardware.bus
        config = bus if isinstance(bus, SimulatedDrivers) else SimulatedDrivers()
    cables = 3 * params.chain.num_segments
    arm = None
    if config.physics == "plant":
        truth = params
        if config.true_arm:
            truth = load_params(overrides=[dump_params(params), *config.true_arm])
        slack = np.array(config.initial_slack_m) if config.initial_slack_m else None
        arm = TwinArm(params=truth, initial_slack_m=slack)
    clock = None
    if not threaded:
        step = params.station.plant_time_step_s
        clock = (LockstepClock if config.timing == "lockstep" else PacedClock)(step_s=step)
    simulator = SimulatedRmds(
        bus=can.Bus(interface=interface, channel=channel, preserve_timestamps=not threaded),
        addresses=addresses,
        drives=[CableDriveModel.from_params(params)] * cables
        + [CableDriveModel.screw_from_params(params)],
        gear_ratios=driver_gear_ratios(params),
        counts_per_turn=params.hardware.encoder_counts_per_turn,
        reset_time_s=config.reset_time_s,
        clock=clock,
        arm=arm,
        current_noise_A=config.current_noise_A,
        seed=config.seed,
    )
    simulator.set_load_tensions([params.station.pretension_N] * cables + [0.0])
    if threaded:
        simulator.start()
    else:
        clock.world = simulator.process
    return simulator


class ArmHardware(LeafSystem):
    """The prototype as a Drake system: one ``HardwareInterface.cycle`` every ``period_s``.

    Ports:
    - input ``payout_targets`` (3m) [m]; input ``screw_motor_speed`` (1) [rad/s];
    - optional input ``estimate_converged`` (1): 0 is a fault (the host's estimates that
      the commands answer did not converge, ``StaticsEstimates``);
    - output ``spool_payouts`` (3m) [m]; ``motor_currents`` (3m + 1) [A]; ``radius`` (1) [m],
      from the latest cycle's measurement.

    Where the I/O happens, as in Drake's ``LcmInterfaceSystem``: the CAN bus, the drivers'
    state, the safety latch and the logs live in the driver object, ``HardwareInterface``,
    which the caller opens, owns and closes, outside any Context (like the
    ``DrakeLcmInterface`` an ``LcmInterfaceSystem`` pumps). This system only declares a
    periodic discrete update whose side effect is one ``cycle`` of that object (send the
    commands of its inputs, read the feedback), and keeps the measurement in its discrete
    state, so the outputs are what the latest cycle read. Consequences:

    - use one Context, under one Simulator: a second Context, a cloned one or a Context
      set back in time drives the same motors again (the real world does not rewind);
    - the pacing (``restart_pacing``) is the host clock's state (``interface.clock``,
      ``systems.clock``), kept here and not in the Context for the same reason: it belongs
      to the session with the prototype, not to the simulated state. Each cycle first
      lets the clock reach its time (a simulated clock runs the twin up to it). The
      cycle's lateness is how far the clock has run past the simulated time since the
      first cycle (or ``restart_pacing``); on a real-time clock run it under a Simulator
      at real-time rate 1, and restart both the Simulator's pacing (``ResetStatistics``)
      and this one's after a pause between ``AdvanceTo`` calls, or the Simulator runs the
      missed cycles back to back. A lockstep clock is never late, and its first cycle
      waits for the next whole control period of the clock (the twin's drives run on that
      grid, as the simulated station's systems share theirs).
    """

    def __init__(self, *, interface: HardwareInterface, period_s: float) -> None:
        super().__init__()
        self.interface = interface
        self._period = period_s
        cables = len(interface.initial_payouts_m)
        self._clock_offset_s: float | None = None
        # The latest measurement, one state group per output (state output ports: no
        # Python call when they are evaluated).
        self._groups = [
            self.DeclareDiscreteState(value) for value in self._values(interface.measure())
        ]
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._Update)
        self.payout_targets = self.DeclareVectorInputPort("payout_targets", cables)
        self.screw_motor_speed = self.DeclareVectorInputPort("screw_motor_speed", 1)
        self.estimate_converged = self.DeclareVectorInputPort("estimate_converged", 1)
        self.spool_payouts, self.motor_currents, self.radius = (
            self.DeclareStateOutputPort(name, group)
            for name, group in zip(
                ("spool_payouts", "motor_currents", "radius"), self._groups, strict=True
            )
        )

    def restart_pacing(self) -> None:
        """The next cycle counts as on time (a new start of real-time pacing; a lockstep
        clock has nothing to catch up: its time moves with the cycles alone)."""
        if self.interface.clock.real_time:
            self._clock_offset_s = None

    def take_measurement(self, context: Context) -> None:
        """Sets the outputs in ``context`` to the interface's measurement now (after the
        host moved the arm outside the diagram, as ``systems.homing`` does)."""
        self._store(context.get_mutable_discrete_state(), self.interface.measure())

    @staticmethod
    def _values(measured: Measurement) -> tuple[np.ndarray, np.ndarray, list[float]]:
        """The state groups' values of a measurement: pay-outs, currents, radius."""
        return measured.payouts_m, measured.currents_A, [measured.radius_m]

    def _store(self, discrete: DiscreteValues, measured: Measurement) -> None:
        for group, value in zip(self._groups, self._values(measured), strict=True):
            discrete.get_mutable_vector(group).SetFromVector(value)

    def _Update(self, context: Context, discrete: DiscreteValues) -> None:
        time_s = context.get_time()
        clock = self.interface.clock
        if self._clock_offset_s is None:
            start = first_cycle_time_s(clock, period_s=self._period)
            self._clock_offset_s = start - time_s
        due = self._clock_offset_s + time_s
        if not clock.real_time and due < clock.now():
            # The host's simulated clock moved on between two runs of the Simulator (a
            # script that waited): the cycles go on from its next period, never late.
            periods = math.ceil((clock.now() - due) / self._period - 1e-9)
            self._clock_offset_s += periods * self._period
            due = self._clock_offset_s + time_s
        clock.advance_to(due)  # a simulated clock: the drivers and the twin run up to now
        converged = self.estimate_converged
        host_fault = None
        if converged.HasValue(context) and converged.Eval(context)[0] < 0.5:
            host_fault = "estimates: the pose of the measured pay-outs did not converge"
        measured = self.interface.cycle(
            time_s=time_s,
            payout_targets_m=self.payout_targets.Eval(context),
            screw_motor_speed_rad_per_s=float(self.screw_motor_speed.Eval(context)[0]),
            period_s=self._period,
            lateness_s=clock.now() - due,
            host_fault=host_fault,
        )
        self._store(discrete, measured)
