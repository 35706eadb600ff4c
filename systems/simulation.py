"""Running the station: commands, loads, holding, settling, logs, progress and replays.

``StationSimulation`` wraps ``build_station`` in a diagram that logs every exported output
(``systems.station.OUTPUT_PORTS``) every ``log_period_s``, and drives it through a Drake
``Simulator``. Experiments change its inputs between calls to ``advance``: the commands
(``command``), the payload (``set_payload_mass``) and the controller's holding
(``hold``). ``run_scenario`` is the ``vdscsm simulate`` job.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from systems.controller import EndTargetStatus
from systems.hardware import HardwareInterface
from systems.station import INPUT_PORTS, OUTPUT_PORTS, build_station
from systems.visualization import localhost_meshcat
from vdscsm_drake.arm import Arm
from vdscsm_drake.atomic import atomic_path, write_text_atomic
from vdscsm_drake.end_hold import hold_end, horizontal_end_target_m
from vdscsm_drake.errors import InputError, check_in_range
from vdscsm_drake.params import Params, check_end_mode, check_end_target, check_segment_bends
from vdscsm_drake.progress import Progress
from vdscsm_drake.statics import Loads

# Simulated time per call of the simulator between progress reports and settling checks [s].
_CHUNK_S = 0.1


@dataclass(frozen=True)
class Log:
    """The station's outputs at every log sample (SI, model order; rows are samples)."""

    time_s: np.ndarray  # (K,)
    joint_state: np.ndarray  # (K, 8m) [q; v]
    radius_m: np.ndarray  # (K,)
    cable_tensions_N: np.ndarray  # (K, 3m)
    spool_payouts_m: np.ndarray  # (K, 3m)
    motor_currents_A: np.ndarray  # (K, 3m + 1), the screw motor's last
    end_position_m: np.ndarray  # (K, 3)

    def write_csv(self, path: Path, *, run_id: str = "") -> Path:
        """Every sample as one CSV row (SI, unit-suffixed columns), written atomically;
        with ``run_id``, a first column names the lab run."""
        n = self.joint_state.shape[1] // 2
        header = (
            ["time_s", "radius_m"]
            + [f"q{i + 1}_rad" for i in range(n)]
            + [f"v{i + 1}_rad_per_s" for i in range(n)]
            + [f"tension_{i + 1}_N" for i in range(self.cable_tensions_N.shape[1])]
            + [f"payout_{i + 1}_m" for i in range(self.spool_payouts_m.shape[1])]
            + [f"current_{i + 1}_A" for i in range(self.motor_currents_A.shape[1])]
            + ["end_x_m", "end_y_m", "end_z_m"]
        )
        table = np.column_stack(
            [
                self.time_s,
                self.radius_m,
                self.joint_state,
                self.cable_tensions_N,
                self.spool_payouts_m,
                self.motor_currents_A,
                self.end_position_m,
            ]
        )
        if run_id:
            header = ["run_id", *header]
            table = np.column_stack([np.full(len(table), run_id, dtype=object), table])
        with atomic_path(path) as temporary:
            np.savetxt(
                temporary,
                table,
                delimiter=",",
                header=",".join(header),
                comments="",
                fmt=(["%s"] if run_id else []) + ["%.18e"] * (len(header) - bool(run_id)),
            )
        return path


@dataclass(frozen=True)
class Snapshot:
    """The station's outputs now."""

    time_s: float
    q_rad: np.ndarray  # (4m,)
    v_rad_per_s: np.ndarray  # (4m,)
    radius_m: float
    cable_tensions_N: np.ndarray  # (3m,)
    spool_payouts_m: np.ndarray  # (3m,)
    motor_currents_A: np.ndarray  # (3m + 1,)
    end_position_m: np.ndarray  # (3,)


class StationSimulation:
    """A simulated station with loggers and a simulator, commanded between ``advance`` calls.

    It starts straight and at rest at ``unit.radius_m``, commanded to the scenario's
    targets (``simulation.segment_targets_rad``, ``simulation.radius_target_m``; straight
    and the starting radius when they are empty) with ``station.payload_kg`` hung at the
    end.

    With ``interface`` (a connected ``systems.hardware.HardwareInterface``) it runs the
    same diagram on the prototype instead, at real-time rate (on a lockstep twin, as fast
    as it goes: ``systems.clock``); the payload is then hung by hand
    (``set_payload_mass`` refuses), and arming and closing stay the caller's.
    """

    def __init__(
        self,
        params: Params,
        *,
        meshcat: Meshcat | None = None,
        log_period_s: float = 0.01,
        interface: HardwareInterface | None = None,
    ) -> None:
        check_in_range("log_period_s", log_period_s, low=0.0, unit="s", low_open=True)
        self.params = params
        self._arm = Arm.from_params(params)
        self._payload_kg = params.station.payload_kg  # hung now, as far as the host knows
        self._radius_target_m = params.unit.radius_m
        self.station = build_station(
            params, meshcat=meshcat, prototype=interface is not None, interface=interface
        )
        builder = DiagramBuilder()
        diagram = builder.AddSystem(self.station.diagram)
        for name in INPUT_PORTS:
            builder.ExportInput(diagram.GetInputPort(name), name)
        # One logger of every output side by side (one publish per sample, not one each).
        sizes = [diagram.GetOutputPort(name).size() for name in OUTPUT_PORTS]
        outputs = builder.AddNamedSystem("logged_outputs", Multiplexer(sizes))
        for index, name in enumerate(OUTPUT_PORTS):
            builder.Connect(diagram.GetOutputPort(name), outputs.get_input_port(index))
        self._logger = LogVectorOutput(outputs.get_output_port(), builder, log_period_s)
        ends = np.cumsum(sizes)
        self._log_rows = {
            name: slice(end - size, end)
            for name, size, end in zip(OUTPUT_PORTS, sizes, ends, strict=True)
        }
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        if interface is None:
            self.set_payload_mass(mass_kg=params.station.payload_kg)
        elif interface.clock.real_time:
            self.simulator.set_target_realtime_rate(1.0)
        simulation = params.simulation
        radius = (simulation.radius_target_m or [params.unit.radius_m])[0]
        self.diagram.GetInputPort("end_target").FixValue(
            self.context, horizontal_end_target_m(arm=self._arm)
        )
        self.command(
            segment_targets_rad=simulation.segment_targets_rad or None,
            end_target_m=simulation.end_target_m or None,
            radius_m=radius,
        )
        self.simulator.Initialize()

    @property
    def end_target_status(self) -> EndTargetStatus:
        """What the end-position mode holds, and what it refused (``ArmController``)."""
        root = self.station.diagram.GetMyContextFromRoot(self.context)
        return self.station.diagram.GetOutputPort("end_target_status").Eval(root)

    def command(
        self,
        *,
        segment_targets_rad: np.ndarray | None = None,
        end_target_m: np.ndarray | None = None,
        radius_m: float | None = None,
    ) -> None:
        """Sets the commands; ``segment_targets_rad`` None is the straight arm.

        ``end_target_m`` (3,) [m], for ``station.control_target`` "end_position", is
        checked first (``_check_end_target``): a target that the controller cannot hold at
        the commanded radius under the expected payload (``set_expected_payload``) raises
        InputError with the reason, and nothing is commanded. (The controller refuses on
        its own too, at the measured radius and payload estimate, and goes on holding what
        it held.)
        """
        arm = self._arm
        if end_target_m is not None:
            self._check_end_target(np.asarray(end_target_m, dtype=float), radius_m=radius_m)
        targets = (
            np.zeros(2 * arm.num_segments) if segment_targets_rad is None else segment_targets_rad
        )
        targets = np.asarray(targets, dtype=float)
        check_segment_bends(
            "segment_targets_rad",
            targets,
            num_segments=arm.num_segments,
            joint_limit_rad=arm.joint_limit_rad,
            allow_empty=False,
        )
        self.diagram.GetInputPort("segment_targets").FixValue(self.context, targets)
        if radius_m is not None:
            arm.unit.check_radius(radius_m, name="radius_m")
            self.diagram.GetInputPort("radius_target").FixValue(self.context, [radius_m])
            self._radius_target_m = radius_m
        if end_target_m is not None:
            self.diagram.GetInputPort("end_target").FixValue(self.context, end_target_m)

    def _check_end_target(self, target: np.ndarray, *, radius_m: float | None) -> None:
        """InputError with the reason unless the controller can hold ``target`` at the
        radius commanded (``radius_m``, else the last one) under the expected payload: the
        controller's Newton solve; when that finds nothing, SNOPT's ``hold_end`` names the
        bound (or says that a held pose exists which Newton's method does not reach)."""
        arm = self._arm
        check_end_mode("end_target_m", control_target=self.params.station.control_target)
        check_end_target("end_target_m", target, reach_m=arm.arm_length_m, allow_empty=False)
        radius = self._radius_target_m if radius_m is None else radius_m
        arm.unit.check_radius(radius, name="radius_m")
        problem = {
            "arm": arm,
            "p_AE_target_m": target,
            "radius_m": radius,
            "loads": Loads.with_hanging_mass(mass_kg=self._payload_kg),
            "tension_min_N": self.params.station.pretension_N,
        }
        if hold_end(**problem, solver="newton").held:
            return
        detailed = hold_end(**problem)
        reason = detailed.reason
        if detailed.held:
            reason = (
                "the controller's Newton solve finds no held pose from the straight pose"
                f" (SNOPT finds one: {reason}); approach it in smaller steps"
            )
        raise InputError(
            f"end_target_m = {np.round(target, 6).tolist()} m at radius {radius:g} m: {reason}"
        )

    def set_expected_payload(self, *, mass_kg: float) -> None:
        """The payload that ``command`` checks an end target with [kg] (on the prototype,
        the mass the operator hangs; ``set_payload_mass`` sets it on the simulated arm)."""
        check_in_range("mass_kg", mass_kg, low=0.0, unit="kg")
        self._payload_kg = mass_kg

    def set_payload_mass(self, *, mass_kg: float) -> None:
        """Hangs ``mass_kg`` at the end (from now on)."""
        check_in_range("mass_kg", mass_kg, low=0.0, unit="kg")
        if self.station.arm_plant is None:
            raise ValueError("set_payload_mass: the prototype's payload is hung by hand")
        self.station.arm_plant.set_payload_mass(
            self.station.plant_context(self.context), mass_kg=mass_kg
        )
        self.set_expected_payload(mass_kg=mass_kg)

    def hold(self, *, holding: bool) -> None:
        """Holds the spools and the screw where they are (True), or resumes control."""
        self.station.controller.set_holding(
            self.station.controller_context(self.context), holding=holding
        )

    @property
    def time_s(self) -> float:
        return self.context.get_time()

    def resume_at(self, *, time_s: float) -> None:
        """The prototype build: goes on with the interface's measurement now, its next
        control cycle at ``time_s`` (a whole number of control periods), after the host
        moved the arm outside the diagram (``systems.homing``); what was logged before is
        dropped."""
        if self.station.arm_hardware is None:
            raise ValueError("resume_at: only the prototype build's arm moves outside it")
        # From half a period before, on to time_s: the next periodic events are then
        # the ones at time_s, whatever the rounding of time_s / period.
        self.context.SetTime(time_s - 0.5 * self.params.station.control_period_s)
        hardware = self.station.arm_hardware
        hardware.take_measurement(hardware.GetMyMutableContextFromRoot(self.context))
        self.simulator.Initialize()
        self._logger.FindMutableLog(self.context).Clear()
        self.simulator.AdvanceTo(time_s)  # (its log sample at time_s is the first one)

    def advance(self, *, duration_s: float, progress: Progress | None = None) -> None:
        """Simulates ``duration_s`` more, reporting progress after every chunk."""
        check_in_range("duration_s", duration_s, low=0.0, unit="s")
        if self.station.interface is not None:
            # Real time resumes now: no back-to-back catch-up of the time since the last call.
            self.simulator.ResetStatistics()
            self.station.arm_hardware.restart_pacing()
        end = self.time_s + duration_s
        while self.time_s < end - 1e-12:
            self._advance_to(min(self.time_s + _CHUNK_S, end))
            if progress is not None:
                progress(self.time_s, end)

    def _advance_to(self, time_s: float) -> None:
        """``AdvanceTo``; on the simulated build one control period at a time, the units'
        inertia following the screw's radius after each (``ArmPhysics.follow_radius``)."""
        physics = self.station.physics
        if physics is None:
            self.simulator.AdvanceTo(time_s)
            return
        period = self.params.station.control_period_s
        while self.time_s < time_s - 1e-12:
            periods = math.floor(self.time_s / period + 1e-9) + 1
            self.simulator.AdvanceTo(min(periods * period, time_s))
            physics.follow_radius(root_context=self.context)

    def settle(
        self,
        *,
        timeout_s: float,
        speed_tolerance_rad_per_s: float = 1e-6,
        motion_tolerance_rad: float = 1e-7,
        progress: Progress | None = None,
    ) -> bool:
        """Advances until a whole chunk moved no angle by more than ``motion_tolerance_rad``
        and ends with every joint speed below ``speed_tolerance_rad_per_s``, or until
        ``timeout_s`` has passed; returns whether it settled. ``progress`` gets the time
        against the timeout after every chunk."""
        end = self.time_s + timeout_s
        previous = self.snapshot().q_rad
        while self.time_s < end - 1e-12:
            self._advance_to(min(self.time_s + _CHUNK_S, end))
            if progress is not None:
                progress(self.time_s, end)
            now = self.snapshot()
            if (
                np.abs(now.q_rad - previous).max() < motion_tolerance_rad
                and np.abs(now.v_rad_per_s).max() < speed_tolerance_rad_per_s
            ):
                return True
            previous = now.q_rad
        return False

    def snapshot(self) -> Snapshot:
        """The exported outputs at the current time."""
        root = self.station.diagram.GetMyContextFromRoot(self.context)
        value = {name: self.station.diagram.GetOutputPort(name).Eval(root) for name in OUTPUT_PORTS}
        n = self._arm.num_angles
        return Snapshot(
            time_s=self.time_s,
            q_rad=value["joint_state"][:n].copy(),
            v_rad_per_s=value["joint_state"][n:].copy(),
            radius_m=float(value["radius_measured"][0]),
            cable_tensions_N=value["cable_tensions"].copy(),
            spool_payouts_m=value["spool_payouts_measured"].copy(),
            motor_currents_A=value["motor_currents"].copy(),
            end_position_m=value["end_position"].copy(),
        )

    def log(self) -> Log:
        """Every sample logged so far."""
        log = self._logger.FindLog(self.context)
        samples = log.data()  # (sum of the outputs' sizes, K)
        data = {name: samples[rows].T.copy() for name, rows in self._log_rows.items()}
        return Log(
            time_s=log.sample_times().copy(),
            joint_state=data["joint_state"],
            radius_m=data["radius_measured"][:, 0],
            cable_tensions_N=data["cable_tensions"],
            spool_payouts_m=data["spool_payouts_measured"],
            motor_currents_A=data["motor_currents"],
            end_position_m=data["end_position"],
        )


@dataclass(frozen=True)
class ScenarioRun:
    """What ``run_scenario`` simulated and how fast."""

    log: Log
    final: Snapshot
    wall_time_s: float
    real_time_factor: float
    html_path: Path | None


def run_scenario(
    params: Params,
    *,
    duration_s: float | None = None,
    meshcat: Meshcat | None = None,
    html_path: Path | None = None,
    realtime: bool = False,
    progress: Progress | None = None,
) -> ScenarioRun:
    """The scenario of ``params`` for ``duration_s`` (default ``simulation.duration_s``).

    With ``meshcat`` the run is drawn and recorded; ``html_path`` saves the recording as a
    self-contained replay, written atomically (recorded into a Meshcat of its own on
    localhost if none is given). ``realtime`` paces the simulation at real time, for
    watching it live.
    """
    duration = params.simulation.duration_s if duration_s is None else duration_s
    check_in_range("duration_s", duration, low=0.0, unit="s", low_open=True)
    if html_path is not None and meshcat is None:
        meshcat = localhost_meshcat()
    simulation = StationSimulation(params, meshcat=meshcat)
    if realtime:
        simulation.simulator.set_target_realtime_rate(1.0)
    if meshcat is not None:
        meshcat.StartRecording(set_visualizations_while_recording=True)
    started = time.perf_counter()
    simulation.advance(duration_s=duration, progress=progress)
    wall = time.perf_counter() - started
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        if html_path is not None:
            write_text_atomic(html_path, meshcat.StaticHtml())
    return ScenarioRun(
        log=simulation.log(),
        final=simulation.snapshot(),
        wall_time_s=wall,
        real_time_factor=duration / wall,
        html_path=html_path,
    )
