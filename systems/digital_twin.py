"""``TwinArm``: the simulated station's arm behind simulated RMDS drivers, the digital twin.

The arm is the station's own physics (``systems.arm_physics.add_arm_physics``: the
MultibodyPlant with its cables, springs, cable drives and screw) under a Simulator of its
own, stepped by the drivers (``systems.rmds_simulator.SimulatedRmds``) one tick at a time.
Each driver's output shaft is a shaft of the arm:

- a cable driver's is its spool: the target angle it was sent is the pay-out target
  payout_0 - r_s theta of its drive, and it reports the spool's angle, speed and coil
  current;
- the screw driver's is the threaded rod: its target angle becomes the screw motor's speed
  command, the rod angle's error over one control period within the speed cap of its
  frames, and it reports the rod angle and the screw motor's current.

A driver that is not powered (no command yet, reset, faulted) holds its shaft where it
was when it lost power (its gearhead's friction, as in the quasi-static model). Angles
are counted from the twin's start, the straight arm at rest at
``unit.radius_m`` with the drives holding the pre-tension (the pose the host's start-up
expects), or, with ``initial_slack_m``, with that much more cable paid out (a lab's
cables before homing, ``systems.homing``). The twin's ``params`` may differ from the
host's: the "true" arm behind the drivers against the host's model of it. Payload steps
and forces on the end act on the plant (``set_payload_mass``, ``set_end_force``).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from systems.arm_physics import add_arm_physics
from vdscsm_drake.compiled import kernel
from vdscsm_drake.params import Params


class TwinArm:
    """The arm of ``params`` as the 3m + 1 shafts of the simulated drivers (cables first,
    then the screw), at ``tick_s``: the plant's time step; ``initial_slack_m`` (3m) is
    paid out at the start [m]."""

    def __init__(self, *, params: Params, initial_slack_m: np.ndarray | None = None) -> None:
        builder = DiagramBuilder()
        physics = self._physics = add_arm_physics(builder, params=params)
        physics.connect_commands(
            builder, payout_targets="payout_targets", screw_motor_speed="screw_motor_speed"
        )
        plant = physics.arm_plant.plant
        builder.ExportInput(plant.get_applied_spatial_force_input_port(), "end_force")
        for name in ("joint_state", "end_position"):
            builder.ExportOutput(getattr(physics, name), name)
        self._diagram = builder.Build()
        self._simulator = Simulator(self._diagram)
        root = self._context = self._simulator.get_mutable_context()
        self._plant_context = plant.GetMyMutableContextFromRoot(root)
        self._drives_context = physics.drives.GetMyContextFromRoot(root)
        self._screw_context = physics.screw.GetMyContextFromRoot(root)
        self._screw_current = physics.screw_current.get_output_port()
        self._screw_current_context = physics.screw_current.GetMyContextFromRoot(root)
        # The commands' values, fixed once and then written in place every tick (cheaper
        # than fixing new ones: the ports' dependents are notified all the same).
        self._payout_targets, self._screw_speed = (
            self._diagram.GetInputPort(name).FixValue(root, np.zeros(size))
            for name, size in (
                ("payout_targets", 3 * params.chain.num_segments),
                ("screw_motor_speed", 1),
            )
        )
        self._end_force = self._diagram.GetInputPort("end_force")
        self._joint_state, self._end_position = (
            self._diagram.GetOutputPort(name) for name in ("joint_state", "end_position")
        )
        self.tick_s = params.station.plant_time_step_s
        self._control_period = params.station.control_period_s
        self._spool_radius = params.cables.spool_radius_m
        self._gear = params.screw.motor.gear_ratio
        self._cables = 3 * params.chain.num_segments
        if initial_slack_m is not None:
            physics.drives.set_payouts(
                physics.drives.GetMyMutableContextFromRoot(root),
                payouts_m=physics.drives.payouts(self._drives_context) + initial_slack_m,
            )
        self._payout0 = physics.drives.payouts(self._drives_context).copy()
        self._rod0 = float(physics.screw.rod_angle_rad(self._screw_context))
        self.set_payload_mass(mass_kg=params.station.payload_kg)
        self.set_end_force(force_W_N=np.zeros(3))
        self._hold(powered=np.zeros(self._cables + 1, dtype=bool), target_rad=None, speed=None)
        self._mocap: MotionCapture | None = None
        # Whether the last step raised inside the Simulator (a stop signal in one of its
        # Python systems): the host's stop then still steps the arm.
        self._cut_short = False
        self._simulator.Initialize()
        self._shafts(np.zeros(self._cables + 1, dtype=bool))  # compiled now, not in a tick

    @property
    def time_s(self) -> float:
        return self._context.get_time()

    def set_payload_mass(self, *, mass_kg: float) -> None:
        """The mass hung at the end from now on [kg]."""
        self._physics.arm_plant.set_payload_mass(self._plant_context, mass_kg=mass_kg)

    def set_end_force(self, *, force_W_N: np.ndarray) -> None:
        """A force on the end point in the world frame from now on [N] (besides the
        payload's weight)."""
        arm_plant = self._physics.arm_plant
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = arm_plant.payload.index()
        applied.p_BoBq_B = np.zeros(3)
        applied.F_Bq_W = SpatialForce(np.zeros(3), np.asarray(force_W_N, dtype=float))
        self._end_force.FixValue(self._context, [applied])

    def cable_payouts_m(self) -> np.ndarray:
        """The drives' pay-outs now (3m) [m]: the truth that the host's encoder readings
        estimate."""
        return self._physics.drives.payouts(self._drives_context).copy()

    def radius_m(self) -> float:
        """The units' radius now [m]."""
        return float(self._physics.screw.radius.Eval(self._screw_context)[0])

    def end_position_m(self) -> np.ndarray:
        """The end point p_WE now [m] (what a motion-capture system sees)."""
        return self._end_position.Eval(self._context).copy()

    def joint_state(self) -> np.ndarray:
        """[q; v] in model order now [rad, rad/s]."""
        return self._joint_state.Eval(self._context).copy()

    def record_motion_capture(self, mocap: MotionCapture) -> None:
        """From now on, ``mocap`` samples the end point (its times count from now)."""
        mocap.start(origin_s=self.time_s)
        mocap.sample(time_s=self.time_s, p_WE_m=self._end_position.Eval(self._context))
        self._mocap = mocap

    def step_to(
        self,
        *,
        time_s: float,
        target_rad: np.ndarray,
        speed_limit_rad_per_s: np.ndarray,
        powered: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Runs the arm to ``time_s`` towards the drivers' target angles (from the start);
        the screw's speed cap [rad/s] (at its shaft) bounds its rod (the cable drives'
        loops have the caps of the station's drive model); returns each shaft's angle from
        the start [rad], its speed [rad/s] and its motor's current [A] (0 unpowered)."""
        self._hold(powered=powered, target_rad=target_rad, speed=speed_limit_rad_per_s)
        if time_s > self.time_s:
            if self._cut_short:  # a step that an exception (Ctrl-C) left: go on from here
                self._simulator.Initialize()
            self._cut_short = True
            self._simulator.AdvanceTo(time_s)
            self._cut_short = False
            self._physics.follow_radius(root_context=self._context)
        if self._mocap is not None:
            self._mocap.sample(time_s=self.time_s, p_WE_m=self._end_position.Eval(self._context))
        return self._shafts(powered)

    def _shafts(self, powered: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each shaft's angle from the start, speed and motor current now (``_shafts``)."""
        drives, screw = self._physics.drives, self._physics.screw
        return _shafts(
            self._payout0,
            drives.payouts(self._drives_context),
            drives.speeds(self._drives_context),
            drives.currents(self._drives_context),
            self._spool_radius,
            screw.rod_angle_rad(self._screw_context) - self._rod0,
            screw.rod_speed_rad_per_s(self._screw_context),
            self._screw_current.Eval(self._screw_current_context)[0],
            powered,
        )

    def _hold(
        self, *, powered: np.ndarray, target_rad: np.ndarray | None, speed: np.ndarray | None
    ) -> None:
        """The commands of the drives and the screw: the drivers' targets (an unpowered
        driver's is where its shaft was when it lost power: it holds still); the screw
        turns only while powered."""
        c = self._cables
        payouts = self._payout0
        if target_rad is not None:
            payouts = self._payout0 - self._spool_radius * np.asarray(target_rad[:c])
        self._payout_targets.GetMutableData().get_mutable_value().SetFromVector(payouts)
        rod_speed = 0.0
        if target_rad is not None and powered[c]:
            rod = self._physics.screw.rod_angle_rad(self._screw_context) - self._rod0
            cap = float(speed[c])
            rod_speed = min(max((target_rad[c] - rod) / self._control_period, -cap), cap)
        self._screw_speed.GetMutableData().get_mutable_value().SetAtIndex(0, rod_speed * self._gear)


@kernel
def _shafts(
    payout0, payouts, speeds, currents, spool_radius, rod_angle, rod_speed, screw_current, powered
):
    """Each shaft's angle from the start [rad], speed [rad/s] and motor current [A] (0
    unpowered): the spools' (turned by (payout0 - payout) / r_s), then the rod's."""
    c = payouts.shape[0]
    angle, speed, current = np.empty(c + 1), np.empty(c + 1), np.empty(c + 1)
    for k in range(c):
        angle[k] = (payout0[k] - payouts[k]) / spool_radius
        speed[k], current[k] = speeds[k], currents[k]
    angle[c], speed[c], current[c] = rod_angle, rod_speed, screw_current
    for k in range(c + 1):
        if not powered[k]:
            current[k] = 0.0
    return angle, speed, current


class MotionCapture:
    """A motion-capture system on the twin: the end point every ``period_s`` with Gaussian
    noise of ``noise_m`` on each coordinate (``seed``), one CSV row each
    (``time_s,end_x_m,end_y_m,end_z_m``; with ``run_id``, a first column names the run),
    flushed as it goes. Times count from ``start``."""

    def __init__(
        self, *, path: Path, period_s: float, noise_m: float, seed: int, run_id: str = ""
    ) -> None:
        self.path = path
        self._period, self._noise = period_s, noise_m
        self._rng = np.random.default_rng(seed)
        self._prefix = [run_id] if run_id else []
        self._file = path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        header = ["time_s", "end_x_m", "end_y_m", "end_z_m"]
        self._writer.writerow((["run_id"] if run_id else []) + header)
        self._file.flush()
        self._origin = self._next = 0.0

    def start(self, *, origin_s: float) -> None:
        self._origin = self._next = origin_s

    def sample(self, *, time_s: float, p_WE_m: np.ndarray) -> None:
        """A row when a sample is due at ``time_s`` (the twin's time) [s]."""
        if time_s < self._next - 1e-9:
            return
        self._next += self._period
        seen = np.asarray(p_WE_m) + self._rng.normal(0.0, self._noise, 3)
        row = [f"{time_s - self._origin:.4f}", *(f"{x:.7f}" for x in seen)]
        self._writer.writerow(self._prefix + row)
        self._file.flush()

    def close(self) -> None:
        self._file.close()
