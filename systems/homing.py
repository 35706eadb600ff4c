"""Homing at start-up (lab step ``home``): the screw's radius zero and every cable's
pay-out zero, found on the arm.

The encoders are incremental: without homing the host takes the start-up pose as the
straight arm at ``unit.radius_m`` with every cable at the pre-tension
(``systems.hardware``). ``Homing.run`` finds where the arm is instead. It commands the
drivers through ``HardwareInterface.cycle`` (armed, every latched check in force), one
control period at a time on the host's clock:

1. the screw: the rod reading is set half a turn beyond the open end of the range
   (farther from the closed stop than the rod can be: the rod's range check guards
   nothing until the stop is found), and the screw closes at the interface's rod-speed
   cap until its motor's current reaches ``lab.homing.screw_stop_current_A`` with the rod
   no longer turning for two control periods: the closed stop, rod angle 0, the radius
   zero (on the twin, whose current jumps to the driver's cap there, found 20 ms after it
   is reached, long before the simulated drivers' 0.5 s stall protection). The rod then
   reads 0 there and turns to ``unit.radius_m``;
2. the cables: each cable's pay-out reference moves at 0.2 mm/s per newton of its tension
   error, at most at ``lab.homing.cable_speed_m_per_s``. The tension is the one its mean
   current over the last 0.1 s holds (``CableDriveModel.tension_from_current_N``), the
   error its difference from ``station.pretension_N``. A slack cable (below half the
   pre-tension) is reeled in at that speed until its current rises (its taut point,
   reported). Once every tension is within ``lab.homing.tension_tolerance_N`` of the
   pre-tension, the pay-outs are held for ``lab.homing.settle_s``: the cables have settled
   when their mean tensions there are still within the tolerance and no pay-out moved
   more than 0.05 mm (else the servo goes on);
3. the zeros: the model's pose with those mean tensions held under ``station.payload_kg``
   (``forward_statics.pose_at_held_tensions``) gives the pay-outs there, and the readings
   are offset to them (``HardwareInterface.offset_readings``). With equal tensions gravity
   sags the arm, and where one cable goes taut depends on the others, so the zeros come
   from the settled tensions through the model, not from the taut points.

It ends when its next cycle would be due: the run's cycles go on from there
(``HomingResult.duration_s`` on the host's clock, its cycles logged from 0). A failure
(no stop found, the tensions not settled within ``lab.homing.timeout_s``, the model's pose
not converged) latches a fault like any other: the drivers are held and reset. Every other
check of ``HardwareInterface`` stays in force throughout. Hole friction
(``cables.hole_friction_coefficient``) is not in the conversion: with friction the settled
tensions hold the arm anywhere inside the hysteresis band.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from systems.clock import first_cycle_time_s
from systems.hardware import HardwareInterface, Measurement
from vdscsm_drake.arm import Arm
from vdscsm_drake.cable_drive_model import CableDriveModel
from vdscsm_drake.errors import HardwareError
from vdscsm_drake.forward_statics import pose_at_held_tensions
from vdscsm_drake.params import Params
from vdscsm_drake.screw_mechanism import ScrewMechanism
from vdscsm_drake.statics import Loads
from vdscsm_drake.unit_conversions import M_TO_MM

Report = Callable[[str], None]
# A cable's reference moves at this speed per newton of its tension error [m/s/N], the
# tension from its mean current over the last _FILTER_PERIODS (a move of the target jolts
# the drive's current for a period): stable with that delay where the arm is stiffest
# against a cable (50 N/mm: the three cables of the first segment pulled together).
_SERVO_RATE_M_PER_S_PER_N = 2e-4
_FILTER_PERIODS = 10
# A cable counts as taut (its current rose) from this fraction of the pre-tension on.
_TAUT_FRACTION = 0.5
# Settled: no cable's pay-out moved more than this over the window [m].
_SETTLED_MOTION_M = 5e-5
# The rod has stopped when it turned less than this fraction of its speed cap's angle
# in a control period, for this many periods in a row (with the current at the stop's).
_STOPPED_FRACTION = 0.05
_STOPPED_PERIODS = 2
# Before the screw closes, the rod reads this much more than the open end of the range
# [rad] (half a turn, inside the interface's range check of one turn beyond).
_ROD_MARGIN_RAD = np.pi
# The rod has reached its radius within this angle [rad] (a thousandth of a turn).
_ROD_REACHED_RAD = 2 * np.pi / 1000


@dataclass(frozen=True)
class HomingResult:
    """What the homing found (readings after it, SI)."""

    homed: bool
    reason: str  # why it stopped when not homed, else ""
    duration_s: float  # from its first cycle to where the run's cycles go on
    start_radius_m: float  # where the screw was at start-up (NaN unless its stop was found)
    payout_offsets_m: np.ndarray  # (3m,) what the zeros moved each pay-out reading by
    taut_payouts_m: np.ndarray  # (3m,) where each cable's current rose (NaN: it never did)
    tensions_N: np.ndarray  # (3m,) the settled mean tensions (NaN unless settled)

    def summary(self) -> dict:
        """JSON-ready, unit-suffixed keys."""
        return {
            "homed": self.homed,
            "reason": self.reason,
            "duration_s": self.duration_s,
            "start_radius_m": _number(self.start_radius_m),
            "payout_offsets_m": [_number(x) for x in self.payout_offsets_m],
            "taut_payouts_m": [_number(x) for x in self.taut_payouts_m],
            "tensions_N": [_number(x) for x in self.tensions_N],
        }


class _HomingStoppedError(Exception):
    """A fault latched: the homing ends."""


class _Cycles:
    """The interface's control cycles, one control period apart on its clock, with the
    commands they send; a latched fault raises ``_HomingStoppedError``."""

    def __init__(self, interface: HardwareInterface, *, period_s: float, timeout_s: float):
        self.interface, self.period_s, self._timeout = interface, period_s, timeout_s
        self._start = first_cycle_time_s(interface.clock, period_s=period_s)
        self._count = 0
        self.payout_targets_m = interface.measure().payouts_m.copy()
        self.screw_motor_speed_rad_per_s = 0.0

    @property
    def time_s(self) -> float:
        """The next cycle's time from the homing's start [s]."""
        return self._count * self.period_s

    def run(self, *, waiting_for: str, fault: str | None = None) -> Measurement:
        """The next cycle; ``waiting_for`` names what a timeout was waiting for, and
        ``fault`` latches (a failure of the homing's own)."""
        clock = self.interface.clock
        time_s = self.time_s
        due = self._start + time_s
        clock.sleep(due - clock.now())
        if fault is None and time_s > self._timeout:
            fault = (
                f"homing: not done within lab.homing.timeout_s = {self._timeout:g} s"
                f" (waiting for {waiting_for})"
            )
        measured = self.interface.cycle(
            time_s=time_s,
            payout_targets_m=self.payout_targets_m,
            screw_motor_speed_rad_per_s=self.screw_motor_speed_rad_per_s,
            period_s=self.period_s,
            lateness_s=clock.now() - due,
            host_fault=fault,
        )
        self._count += 1
        if self.interface.fault is not None:
            raise _HomingStoppedError(self.interface.fault.reason)
        return measured

    def wait_for_next(self) -> None:
        """Waits until the next cycle is due (where the run's cycles go on)."""
        clock = self.interface.clock
        clock.sleep(self._start + self.time_s - clock.now())


class Homing:
    """The homing of ``params``'s arm (see the module docstring). Building it runs the
    model once, so that nothing compiles while the drivers are armed."""

    def __init__(self, *, params: Params) -> None:
        self._params = params
        self._arm = arm = Arm.from_params(params)
        self._drive = CableDriveModel.from_params(params)
        self._screw = ScrewMechanism.from_params(params)
        self._loads = Loads.with_hanging_mass(mass_kg=params.station.payload_kg)
        self._pretension = params.station.pretension_N
        # Pay-out per newton of tension error, each period [m/N].
        self._gain_m_per_N = _SERVO_RATE_M_PER_S_PER_N * params.station.control_period_s
        self._model_payouts_m(np.full(arm.num_cables, self._pretension), params.unit.radius_m)

    def run(self, *, interface: HardwareInterface, report: Report) -> HomingResult:
        """Homes the arm through ``interface`` (connected and armed); the readings count
        from the zeros found from then on. A fault ends it (not homed)."""
        if not interface.motion_enabled:
            raise HardwareError("homing needs an armed interface: call enable_motion() first")
        homing = self._params.lab.homing
        cycles = _Cycles(
            interface, period_s=self._params.station.control_period_s, timeout_s=homing.timeout_s
        )
        cables = self._arm.num_cables
        taut = np.full(cables, np.nan)
        start_radius, tensions = np.nan, np.full(cables, np.nan)
        try:
            start_radius = self._home_screw(cycles, report)
            tensions, payouts = self._tension_cables(cycles, taut)
            model = self._model_payouts_m(tensions, interface.measure().radius_m)
            if model is None:
                reason = "homing: the model's pose at the settled tensions did not converge"
                cycles.run(waiting_for="the model", fault=reason)
            offsets = model - payouts
            interface.offset_readings(payout_offsets_m=offsets)
        except _HomingStoppedError as stopped:
            return HomingResult(
                homed=False,
                reason=str(stopped),
                duration_s=cycles.time_s,
                start_radius_m=start_radius,
                payout_offsets_m=np.full(cables, np.nan),
                taut_payouts_m=taut,
                tensions_N=tensions,
            )
        cycles.wait_for_next()
        report(
            f"homing: every cable at {self._pretension:g} N after {cycles.time_s:.1f} s; its"
            f" pay-out reading moved by {np.round(offsets * M_TO_MM, 2).tolist()} mm"
        )
        return HomingResult(
            homed=True,
            reason="",
            duration_s=cycles.time_s,
            start_radius_m=start_radius,
            payout_offsets_m=offsets,
            taut_payouts_m=taut + offsets,
            tensions_N=tensions,
        )

    def _model_payouts_m(self, tensions_N: np.ndarray, radius_m: float) -> np.ndarray | None:
        """The model's pay-outs with ``tensions_N`` held at ``radius_m`` (None: its pose
        did not converge)."""
        held = pose_at_held_tensions(
            arm=self._arm, radius_m=radius_m, cable_tensions_N=tensions_N, loads=self._loads
        )
        return held.payouts_m if held.converged else None

    def _home_screw(self, cycles: _Cycles, report: Report) -> float:
        """The screw to its closed stop (the rod's zero) and on to ``unit.radius_m``;
        returns the radius it was at when homing began [m]."""
        interface, screw = cycles.interface, self._screw
        start = interface.measure().rod_angle_rad
        # Farther from the stop than the rod can be, so that the target (which the
        # interface keeps inside the range, or moving towards it) reaches past the stop.
        beyond = screw.rod_angle_max_rad + _ROD_MARGIN_RAD
        interface.offset_readings(rod_angle_offset_rad=beyond - start)
        report("homing: closing the screw to its stop")
        # The interface caps the speed (``HardwareInterface`` module docstring).
        cycles.screw_motor_speed_rad_per_s = -self._params.screw.motor.rated_speed_rad_per_s
        cap = self._params.screw.motor.rated_speed_rad_per_s / screw.motor_gear_ratio
        still = _STOPPED_FRACTION * cap * cycles.period_s
        stop_current = self._params.lab.homing.screw_stop_current_A
        previous, stopped = interface.measure().rod_angle_rad, 0
        while stopped < _STOPPED_PERIODS:
            measured = cycles.run(waiting_for="the screw's closed stop")
            at_stop = abs(measured.currents_A[-1]) >= stop_current
            turned = abs(measured.rod_angle_rad - previous)
            stopped = stopped + 1 if at_stop and turned < still else 0
            previous = measured.rod_angle_rad
        # The reading at the stop is what the start read less how far the rod was from
        # the stop then.
        stop = interface.measure().rod_angle_rad
        interface.offset_readings(rod_angle_offset_rad=-stop)
        from_stop = min(max(beyond - stop, 0.0), screw.rod_angle_max_rad)
        start_radius = float(screw.radius_at_rod_angle_m(rod_angle_rad=from_stop))
        radius = self._params.unit.radius_m
        report(
            f"homing: the screw's stop found after {cycles.time_s:.1f} s: it was at"
            f" {start_radius * M_TO_MM:.1f} mm, not {radius * M_TO_MM:.1f} mm; turning to"
            f" {radius * M_TO_MM:.1f} mm"
        )
        goal = float(screw.rod_angle_for_radius_rad(radius_m=radius))
        gear = screw.motor_gear_ratio
        while True:
            rod_speed = (goal - interface.rod_target_rad) / cycles.period_s
            cycles.screw_motor_speed_rad_per_s = rod_speed * gear
            measured = cycles.run(waiting_for=f"the screw at {radius * M_TO_MM:.1f} mm")
            if abs(measured.rod_angle_rad - goal) < _ROD_REACHED_RAD:
                break
        cycles.screw_motor_speed_rad_per_s = 0.0
        return start_radius

    def _tension_cables(self, cycles: _Cycles, taut: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every cable to the pre-tension (their taut points into ``taut``); returns the
        settled mean tensions [N] and pay-out readings [m] with the pay-outs held."""
        homing = self._params.lab.homing
        window = max(1, round(homing.settle_s / cycles.period_s))
        step_m = homing.cable_speed_m_per_s * cycles.period_s
        targets, tolerance = cycles.payout_targets_m, homing.tension_tolerance_N
        waiting = "the cables' tensions"
        currents: deque[np.ndarray] = deque(maxlen=_FILTER_PERIODS)
        while True:
            while True:  # the servo, on the mean current of the last periods
                measured = cycles.run(waiting_for=waiting)
                currents.append(measured.currents_A[:-1])
                tensions = self._drive.tension_from_current_N(np.mean(currents, axis=0))
                rose = np.isnan(taut) & (tensions >= _TAUT_FRACTION * self._pretension)
                taut[rose] = measured.payouts_m[rose]
                error = tensions - self._pretension
                if len(currents) == _FILTER_PERIODS and (np.abs(error) < tolerance).all():
                    break
                slack = tensions < _TAUT_FRACTION * self._pretension
                servo = np.clip(self._gain_m_per_N * error, -step_m, step_m)
                targets += np.where(slack, -step_m, servo)
            held = [cycles.run(waiting_for=waiting) for _ in range(window)]
            tensions = self._drive.tension_from_current_N(
                np.mean([m.currents_A[:-1] for m in held], axis=0)
            )
            payouts = np.array([m.payouts_m for m in held])
            error = np.abs(tensions - self._pretension)
            if (error < tolerance).all() and (np.ptp(payouts, axis=0) < _SETTLED_MOTION_M).all():
                return tensions, payouts.mean(axis=0)
            worst = int(np.argmax(error))
            waiting = (
                f"the cables' tensions: cable {worst + 1} at {tensions[worst]:.2f} N with its"
                f" pay-out held, not {self._pretension:g} N +- {tolerance:g} N"
            )


def _number(value: float) -> float | None:
    """JSON has no NaN: None for one."""
    return None if np.isnan(value) else float(value)
