"""MuJoCo backends for the simulated UR controller and the simulated 2FG7.

:class:`MuJoCoArmBackend` implements :class:`~voa_sim_bridge.ur_controller.arm_backend.ArmBackend`
on the Menagerie UR5e of a :class:`~voa_sim_bridge.sim_world.SimWorld`;
:class:`MuJoCoGripperBackend` implements
:class:`~voa_sim_bridge.ur_controller.arm_backend.GripperBackend` on its gripper.

Kinematics. The world builder puts the Menagerie UR5e's link offsets on UR's DH values
(``WorldConfig.exact_dh``); its ``base`` body frame is then the controller's ``base`` frame and
its ``attachment_site`` is ``tool0`` exactly (same joint zeros and directions; tested against
``voa_core.ur5e_kinematics.forward_kinematics``), so no compensation is needed here.
``tool_pose`` is computed from MuJoCo's site pose in the base frame.

Control. The six Menagerie position servos track the reference of the followed trajectory,
updated every physics step, with velocity feedforward (``ctrl = q_ref + kv / kp * qd_ref``, which
makes the affine servo a PD tracker); the arm bodies are gravity-compensated (``gravcomp``), so
holding still has no steady-state sag. Tracking lags by a few milliradians during fast moves.

Safety (protective stop), checked after every physics step:

* any contact between a robot geom (arm or gripper) and the table;
* a measured joint outside ``joint_limits``.

On a violation the backend holds (servos on the measured position, joint speeds zeroed) and
``step`` returns the reason.

Physics stepping. ``MuJoCoArmBackend.step`` advances the whole world. The gripper backend's
``step`` advances its finger command ramp and, only when ``step_physics`` is True (no arm
backend drives the world), the physics too. All MuJoCo access goes through ``world.lock``.
"""

from __future__ import annotations

import math
import threading

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core import ur5e_kinematics as kin
from voa_sim_bridge.mujoco_base import mujoco, pos_quat_to_matrix
from voa_sim_bridge.sim_world import SimWorld
from voa_sim_bridge.ur_controller.arm_backend import JOINT_NAMES
from voa_sim_bridge.ur_controller.trajectory import JointTrajectory, plan_movej

__all__ = ["MuJoCoArmBackend", "MuJoCoGripperBackend", "world_lock"]

#: A move ends when every joint is within this of its target (rad) ...
SETTLE_TOL_RAD = 2e-4
#: ... and slower than this (rad/s), or after SETTLE_MAX_S seconds (then the arm is blocked).
SETTLE_SPEED_RAD_S = 5e-3
SETTLE_MAX_S = 0.5


def world_lock(world: SimWorld) -> threading.RLock:
    """The lock guarding the world's MuJoCo data."""
    return world.lock


class MuJoCoArmBackend:
    """The UR5e of a MuJoCo world as an :class:`ArmBackend`.

    Parameters
    ----------
    world : SimWorld
        Built with ``arm=True``.
    q0 : (6,) float, optional
        Initial joints (rad); default the Menagerie ``home`` (tool pointing down).
    joint_limits : (6, 2) float, optional
        rad; default :data:`voa_core.ur5e_kinematics.JOINT_LIMITS`.
    tcp : (4, 4) float, optional
        ``tool0 -> TCP``; identity by default.
    """

    def __init__(
        self,
        world: SimWorld,
        q0: ArrayLike | None = None,
        *,
        joint_limits: ArrayLike | None = None,
        tcp: ArrayLike | None = None,
    ) -> None:
        if not world.config.arm:
            raise ValueError("the world has no arm (WorldConfig.arm=False)")
        self.world = world
        self.lock = world_lock(world)
        x, y, z, yaw = world.config.arm_base
        self.base_in_world = pos_quat_to_matrix(
            [x, y, z], [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        )
        lim = kin.JOINT_LIMITS if joint_limits is None else joint_limits
        self.joint_limits = np.asarray(lim, dtype=np.float64)
        if self.joint_limits.shape != (6, 2):
            raise ValueError("joint_limits must have shape (6, 2)")
        self.tcp = np.eye(4) if tcp is None else np.asarray(tcp, dtype=np.float64)
        if self.tcp.shape != (4, 4):
            raise ValueError("tcp must be a (4, 4) transform")
        m = world.model
        self._qadr = np.asarray(world.arm_qpos, dtype=np.int64)
        self._dadr = np.asarray(world.arm_dof, dtype=np.int64)
        self._act = np.asarray(world.arm_actuators, dtype=np.int64)
        robot = np.zeros(m.nbody, dtype=bool)
        robot[world.robot_bodies] = True
        self._robot_geom = robot[m.geom_bodyid]
        # Menagerie servos: force = kp * ctrl - kp * q - kv * qd. Feeding
        # ctrl = q_ref + (kv / kp) * qd_ref turns them into PD tracking with velocity feedforward.
        kp = -m.actuator_biasprm[self._act, 1]
        kv = -m.actuator_biasprm[self._act, 2]
        self._ff = np.where(kp > 0, kv / np.where(kp > 0, kp, 1.0), 0.0)
        self._traj: JointTrajectory | None = None
        self._t_traj = 0.0
        self._settling = False
        self._settle_t = 0.0
        q = world.data.qpos[self._qadr].copy() if q0 is None else q0
        self.set_joint_positions(q)

    # --- state -------------------------------------------------------------------------
    @staticmethod
    def _as_q(q: ArrayLike) -> NDArray[np.float64]:
        arr = np.asarray(q, dtype=np.float64).reshape(-1).copy()
        if arr.shape != (6,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"joint vector must be 6 finite values, got {arr}")
        return arr

    def joint_positions(self) -> NDArray[np.float64]:
        """Measured joint angles (rad), (6,)."""
        with self.lock:
            return self.world.data.qpos[self._qadr].copy()

    def joint_velocities(self) -> NDArray[np.float64]:
        """Measured joint speeds (rad/s), (6,)."""
        with self.lock:
            return self.world.data.qvel[self._dadr].copy()

    def target_joint_positions(self) -> NDArray[np.float64]:
        """Reference joint angles (rad), (6,)."""
        return self._q_ref.copy()

    def target_joint_velocities(self) -> NDArray[np.float64]:
        """Reference joint speeds (rad/s), (6,)."""
        return self._qd_ref.copy()

    def flange_in_world(self) -> NDArray[np.float64]:
        """(4, 4) ``world -> tool0`` of the measured state."""
        with self.lock:
            d = self.world.data
            t = np.eye(4)
            t[:3, :3] = d.site_xmat[self.world.flange_site].reshape(3, 3)
            t[:3, 3] = d.site_xpos[self.world.flange_site]
        return t

    def tool_pose(self) -> NDArray[np.float64]:
        """``base -> TCP`` (4, 4) of the measured joints."""
        return np.linalg.inv(self.base_in_world) @ self.flange_in_world() @ self.tcp

    def is_moving(self) -> bool:
        """True while a trajectory is followed, and after it until the arm has settled on the
        target (within :data:`SETTLE_TOL_RAD`, speeds below :data:`SETTLE_SPEED_RAD_S`) or
        :data:`SETTLE_MAX_S` has passed: a real controller ends a move at its target, so a
        program must not run on while the servos still lag."""
        return self._traj is not None or self._settling

    # --- commands ----------------------------------------------------------------------
    def follow_trajectory(self, trajectory: JointTrajectory) -> None:
        """Track ``trajectory`` from now on (its time 0 is the current instant)."""
        if not isinstance(trajectory, JointTrajectory):
            raise TypeError("trajectory must be a JointTrajectory")
        self._traj = trajectory
        self._t_traj = 0.0
        self._settling = False

    def set_joint_target(
        self, q: ArrayLike, velocity: float, acceleration: float, duration: float = 0.0
    ) -> None:
        """Follow a synchronised trapezoid (``movej``) from the reference to ``q`` (rad)."""
        self.follow_trajectory(
            plan_movej(self._q_ref, self._as_q(q), acceleration, velocity, duration)
        )

    def hold(self) -> None:
        """Drop the trajectory, hold the measured position, zero the joint speeds."""
        with self.lock:
            d = self.world.data
            self._traj = None
            self._settling = False
            q = d.qpos[self._qadr].copy()
            d.qvel[self._dadr] = 0.0
            d.ctrl[self._act] = q
            self._q_ref = q
            self._qd_ref = np.zeros(6)

    def set_joint_positions(self, q: ArrayLike) -> None:
        """Teleport to ``q`` (rad), zero speed, no trajectory."""
        qa = self._as_q(q)
        with self.lock:
            d = self.world.data
            d.qpos[self._qadr] = qa
            d.qvel[self._dadr] = 0.0
            mujoco.mj_forward(self.world.model, d)
            self.hold()

    # --- safety --------------------------------------------------------------------------
    def safety_violation(self) -> str | None:
        """Reason the current MuJoCo state is unsafe (table contact, joint limit), or None."""
        d, m = self.world.data, self.world.model
        q = d.qpos[self._qadr]
        low = q < self.joint_limits[:, 0]
        high = q > self.joint_limits[:, 1]
        if np.any(low | high):
            j = int(np.argmax(low | high))
            return (
                f"Joint limit violation: {JOINT_NAMES[j]} at {q[j]:.4f} rad outside "
                f"[{self.joint_limits[j, 0]:.4f}, {self.joint_limits[j, 1]:.4f}]"
            )
        n = d.ncon
        if n:
            g1 = d.contact.geom1[:n]
            g2 = d.contact.geom2[:n]
            table = self.world.table_geom
            hit = ((g1 == table) & self._robot_geom[g2]) | ((g2 == table) & self._robot_geom[g1])
            if np.any(hit):
                k = int(np.flatnonzero(hit)[0])
                other = g2[k] if g1[k] == table else g1[k]
                body = m.body(m.geom_bodyid[other]).name
                z = float(d.contact.pos[k][2])
                return f"Collision with the table: {body} at z = {z:.4f} m"
        return None

    # --- simulation ----------------------------------------------------------------------
    def step(self, dt: float) -> str | None:
        """Advance the world by ``dt`` (s); return a protective-stop reason or ``None``."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt}")
        with self.lock:
            m, d = self.world.model, self.world.data
            h = m.opt.timestep
            n = max(1, int(round(dt / h)))
            for _ in range(n):
                if self._traj is not None:
                    self._t_traj += h
                    q_ref, qd_ref = self._traj.evaluate(self._t_traj)
                    if self._t_traj >= self._traj.duration:
                        self._traj = None
                        qd_ref = np.zeros(6)
                        self._settling, self._settle_t = True, 0.0
                    self._q_ref, self._qd_ref = q_ref, qd_ref
                    d.ctrl[self._act] = q_ref + self._ff * qd_ref
                elif self._settling:
                    self._settle_t += h
                    err = np.abs(d.qpos[self._qadr] - self._q_ref).max()
                    speed = np.abs(d.qvel[self._dadr]).max()
                    if (err < SETTLE_TOL_RAD and speed < SETTLE_SPEED_RAD_S) or (
                        self._settle_t >= SETTLE_MAX_S
                    ):
                        self._settling = False
                mujoco.mj_step(m, d)
                reason = self.safety_violation()
                if reason is not None:
                    self.hold()
                    mujoco.mj_kinematics(m, d)
                    return reason
            mujoco.mj_kinematics(m, d)  # poses consistent with the integrated joints
        return None


class MuJoCoGripperBackend:
    """The world's gripper as a :class:`GripperBackend` (widths m, force N, speed m/s).

    ``width`` is the measured distance between the pads' gripping faces (external width); the
    internal width is ``external + internal_offset`` (the two finger thicknesses). A command
    moves the width reference towards its target at ``speed``; ``force`` limits each finger's
    actuator (2FG7-like gripper; the 2F-85 model keeps its own force limit). ``grip_detected``
    is True when the fingers have stopped short of the target on the object.

    Parameters
    ----------
    world : SimWorld
        Built with a gripper.
    step_physics : bool
        Whether :meth:`step` also advances the physics (True when no arm backend does).
    """

    def __init__(self, world: SimWorld, *, step_physics: bool = False) -> None:
        if world.gripper is None:
            raise ValueError("the world has no gripper")
        self.world = world
        self.gripper = world.gripper
        self.lock = world_lock(world)
        self.step_physics = bool(step_physics)
        self.min_width = float(self.gripper.min_width)
        self.max_width = float(self.gripper.max_width)
        thickness = world.config.twofg7.finger_thickness if self.gripper.kind == "2fg7" else 0.008
        self.internal_offset = 2.0 * thickness
        with self.lock:
            self._ref = self.gripper.width()
            self._last_width = self._ref
        self._target = self._ref
        self._speed = 0.05
        self._force_cmd = 0.0
        self._external = True
        self._ramping = False
        self._moving = False
        self._stalled_for = 0.0

    def width(self) -> float:
        """Measured external width (m)."""
        with self.lock:
            return self.gripper.width()

    def command(self, width: float, force: float, speed: float, external: bool) -> None:
        """Move towards ``width`` (m; external or internal per ``external``) at ``speed`` m/s."""
        if not (speed > 0 and force >= 0 and math.isfinite(width)):
            raise ValueError("speed must be > 0, force >= 0, width finite")
        target = float(width) if external else float(width) - self.internal_offset
        self._target = float(np.clip(target, self.min_width, self.max_width))
        self._speed = float(speed)
        self._force_cmd = float(force)
        self._external = bool(external)
        self._ramping = True
        self._moving = True
        self._stalled_for = 0.0
        if self.gripper.kind == "2fg7" and force > 0:
            with self.lock:
                self.world.model.actuator_forcerange[self.gripper.actuators] = [-force, force]

    def stop(self) -> None:
        """Halt where the fingers are."""
        with self.lock:
            w = self.gripper.width()
            self._ref = self._target = w
            self.gripper.command_width(w)
        self._ramping = False
        self._moving = False

    def step(self, dt: float) -> None:
        """Advance the width reference (and the physics if ``step_physics``) by ``dt`` s."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt}")
        with self.lock:
            if self._ramping:
                delta = self._target - self._ref
                move = float(np.clip(delta, -self._speed * dt, self._speed * dt))
                self._ref += move
                if abs(self._target - self._ref) < 1e-12:
                    self._ref = self._target
                    self._ramping = False
                self.gripper.command_width(self._ref)
            if self.step_physics:
                h = self.world.model.opt.timestep
                self.world.step(max(1, int(round(dt / h))))
            w = self.gripper.width()
            speed = abs(w - self._last_width) / dt
            self._last_width = w
        if not self._ramping and self._moving:
            # finished when the fingers stop (reached the target or blocked by the object)
            self._stalled_for = self._stalled_for + dt if speed < 2e-3 else 0.0
            if self._stalled_for >= 0.05:
                self._moving = False

    def is_busy(self) -> bool:
        """True while the reference ramps or the fingers still move."""
        return self._ramping or self._moving

    def grip_detected(self) -> bool:
        """True when the fingers stopped more than 1 mm short of the target (on an object)."""
        if self.is_busy():
            return False
        w = self.width()
        return (w > self._target + 1e-3) if self._external else (w < self._target - 1e-3)

    def force(self) -> float:
        """Grip force (N) on the object, 0 without a detected grip."""
        return self._force_cmd if self.grip_detected() else 0.0
