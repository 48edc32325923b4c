"""Backends the simulated UR controller drives: the arm (6 joints) and the gripper fingers.

The controller (:mod:`.controller`) owns one simulation clock thread. Each tick it calls
``arm.step(dt)`` and reads the arm state back; the URScript interpreter hands planned
trajectories to the arm. A backend is therefore a passive object: it never starts threads and it
is only ever called with the controller's lock held, so it need not be thread-safe.

Protocol (implement every member; the MuJoCo backend must match the kinematic one):

``joint_positions() -> (6,) float``
    Measured joint angles (rad), what RTDE reports as ``actual_q``.
``joint_velocities() -> (6,) float``
    Measured joint speeds (rad/s), ``actual_qd``.
``target_joint_positions() -> (6,) float`` / ``target_joint_velocities() -> (6,) float``
    The reference being tracked now (rad, rad/s), ``target_q`` / ``target_qd``; equal to the
    measured state when holding still.
``follow_trajectory(trajectory)``
    Start tracking a :class:`~.trajectory.JointTrajectory` whose time 0 is *now* (the next
    ``step`` advances it by ``dt``). Replaces any trajectory being followed. Its first sample is
    the current reference position.
``set_joint_target(q, velocity, acceleration, duration=0.0)``
    Convenience: plan a ``movej``-like synchronised trapezoid from the current reference to ``q``
    and follow it.
``hold()``
    Abandon the trajectory and hold the current measured position (velocity zero at once: the
    controller's stop category 2 is idealised as instantaneous).
``is_moving() -> bool``
    True while a trajectory is being followed and its end time has not been reached.
``step(dt) -> str | None``
    Advance the simulation by ``dt`` seconds (> 0). Returns ``None`` when all is well, or the
    reason for a protective stop (a human-readable sentence, e.g. ``"Collision with the table:
    wrist 3 at z = -0.004 m"``). When it returns a reason the backend has already halted: it
    holds the last safe state and dropped the trajectory.
``set_joint_positions(q)``
    Teleport the joints to ``q`` (rad), zero velocity (test and scenario set-up only).
``tool_pose() -> (4, 4) float``
    Transform ``base -> TCP`` (m) of the measured state; :attr:`tcp` is ``tool0 -> TCP``.
``tcp : (4, 4) float``
    The active TCP offset (``set_tcp``); identity means the flange (``tool0``).

The gripper protocol (:class:`GripperBackend`) is used by :mod:`voa_sim_bridge.twofg7_server`;
widths are distances between the finger pads (m), forces in N, speeds in m/s.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core import ur5e_kinematics as kin
from voa_core.ur5e_constants import UR5E_HOME_Q

from .trajectory import JointTrajectory, plan_movej

__all__ = [
    "ArmBackend",
    "KinematicArmBackend",
    "GripperBackend",
    "KinematicGripperBackend",
    "JOINT_NAMES",
]

#: Joint names in controller order, used in protective-stop reasons.
JOINT_NAMES = ("base", "shoulder", "elbow", "wrist 1", "wrist 2", "wrist 3")


@runtime_checkable
class ArmBackend(Protocol):
    """What the simulated controller needs from an arm (see the module docstring)."""

    tcp: NDArray[np.float64]

    def joint_positions(self) -> NDArray[np.float64]: ...

    def joint_velocities(self) -> NDArray[np.float64]: ...

    def target_joint_positions(self) -> NDArray[np.float64]: ...

    def target_joint_velocities(self) -> NDArray[np.float64]: ...

    def follow_trajectory(self, trajectory: JointTrajectory) -> None: ...

    def set_joint_target(
        self, q: ArrayLike, velocity: float, acceleration: float, duration: float = 0.0
    ) -> None: ...

    def hold(self) -> None: ...

    def is_moving(self) -> bool: ...

    def step(self, dt: float) -> str | None: ...

    def set_joint_positions(self, q: ArrayLike) -> None: ...

    def tool_pose(self) -> NDArray[np.float64]: ...


class KinematicArmBackend:
    """A perfect position-controlled UR5e: follows trajectories exactly, checks safety each step.

    Safety checks, run on the state a step would reach (the step is refused if it fails, so the
    arm stops at the last safe state):

    * table collision: the origin of every DH frame (shoulder, elbow, wrists, flange), the
      midpoints of consecutive frame origins (a coarse stand-in for the links) and the TCP must
      stay at or above ``table_z + clearance`` in the world frame;
    * joint limits: every joint within ``joint_limits``.

    Parameters
    ----------
    q0 : (6,) float, optional
        Initial joint angles (rad); default a safe "home" with the tool pointing down.
    base_in_world : (4, 4) float, optional
        Transform ``world -> base`` (m); identity puts the base on the table surface.
    table_z : float
        Height (m, world) of the table surface.
    clearance : float
        Margin (m) every checked point keeps above the table.
    joint_limits : (6, 2) float, optional
        Lower and upper joint limits (rad); default :data:`voa_core.ur5e_kinematics.JOINT_LIMITS`.
    tcp : (4, 4) float, optional
        ``tool0 -> TCP`` transform; identity by default.
    """

    def __init__(
        self,
        q0: ArrayLike | None = None,
        *,
        base_in_world: ArrayLike | None = None,
        table_z: float = 0.0,
        clearance: float = 0.0,
        joint_limits: ArrayLike | None = None,
        tcp: ArrayLike | None = None,
    ) -> None:
        q = np.array(UR5E_HOME_Q) if q0 is None else q0
        self._q = self._as_q(q)
        self._qd = np.zeros(6)
        self._q_ref = self._q.copy()
        self._qd_ref = np.zeros(6)
        self._traj: JointTrajectory | None = None
        self._t_traj = 0.0
        self.base_in_world = (
            np.eye(4) if base_in_world is None else np.asarray(base_in_world, dtype=np.float64)
        )
        if self.base_in_world.shape != (4, 4):
            raise ValueError("base_in_world must be a (4, 4) transform")
        self.table_z = float(table_z)
        self.clearance = float(clearance)
        lim = kin.JOINT_LIMITS if joint_limits is None else joint_limits
        self.joint_limits = np.asarray(lim, dtype=np.float64)
        if self.joint_limits.shape != (6, 2):
            raise ValueError("joint_limits must have shape (6, 2)")
        self.tcp = np.eye(4) if tcp is None else np.asarray(tcp, dtype=np.float64)
        reason = self.safety_violation(self._q)
        if reason is not None:
            raise ValueError(f"initial configuration is unsafe: {reason}")

    @staticmethod
    def _as_q(q: ArrayLike) -> NDArray[np.float64]:
        arr = np.asarray(q, dtype=np.float64).reshape(-1).copy()
        if arr.shape != (6,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"joint vector must be 6 finite values, got {arr}")
        return arr

    # --- state -------------------------------------------------------------------------
    def joint_positions(self) -> NDArray[np.float64]:
        """Measured joint angles (rad), (6,)."""
        return self._q.copy()

    def joint_velocities(self) -> NDArray[np.float64]:
        """Measured joint speeds (rad/s), (6,)."""
        return self._qd.copy()

    def target_joint_positions(self) -> NDArray[np.float64]:
        """Reference joint angles (rad), (6,)."""
        return self._q_ref.copy()

    def target_joint_velocities(self) -> NDArray[np.float64]:
        """Reference joint speeds (rad/s), (6,)."""
        return self._qd_ref.copy()

    def tool_pose(self) -> NDArray[np.float64]:
        """``base -> TCP`` (4, 4) of the measured joints."""
        return kin.forward_kinematics(self._q) @ self.tcp

    def is_moving(self) -> bool:
        """True while a trajectory is being followed."""
        return self._traj is not None

    # --- commands ----------------------------------------------------------------------
    def follow_trajectory(self, trajectory: JointTrajectory) -> None:
        """Track ``trajectory`` from now on (its time 0 is the current instant)."""
        if not isinstance(trajectory, JointTrajectory):
            raise TypeError("trajectory must be a JointTrajectory")
        self._traj = trajectory
        self._t_traj = 0.0

    def set_joint_target(
        self, q: ArrayLike, velocity: float, acceleration: float, duration: float = 0.0
    ) -> None:
        """Follow a synchronised trapezoid (``movej``) from the reference to ``q`` (rad)."""
        self.follow_trajectory(
            plan_movej(self._q_ref, self._as_q(q), acceleration, velocity, duration)
        )

    def hold(self) -> None:
        """Drop the trajectory and hold the measured position."""
        self._traj = None
        self._qd[:] = 0.0
        self._q_ref = self._q.copy()
        self._qd_ref[:] = 0.0

    def set_joint_positions(self, q: ArrayLike) -> None:
        """Teleport to ``q`` (rad), zero speed, no trajectory."""
        self._q = self._as_q(q)
        self.hold()

    # --- simulation ----------------------------------------------------------------------
    def checked_points(self, q: ArrayLike) -> tuple[NDArray[np.float64], list[str]]:
        """World positions (n, 3) of the points the table check uses, with their names."""
        frames = kin.forward_kinematics_all(q)
        origins = np.concatenate([np.zeros((1, 3)), frames[:, :3, 3]], axis=0)  # base + 6
        mids = 0.5 * (origins[1:-1] + origins[2:])  # links between frames 1..6
        tcp_point = (frames[5] @ self.tcp)[:3, 3]
        pts_base = np.concatenate([origins[2:], mids, tcp_point[None, :]], axis=0)
        pts = pts_base @ self.base_in_world[:3, :3].T + self.base_in_world[:3, 3]
        names = [f"{JOINT_NAMES[i]} joint" for i in range(2, 6)] + ["flange"]
        names += [f"link {JOINT_NAMES[i]}-{JOINT_NAMES[i + 1]}" for i in range(1, 5)]
        names += ["link wrist 3-flange", "TCP"]
        return pts, names

    def safety_violation(self, q: ArrayLike) -> str | None:
        """Reason the configuration ``q`` (rad) is unsafe, or ``None``."""
        qa = np.asarray(q, dtype=np.float64)
        low = qa < self.joint_limits[:, 0]
        high = qa > self.joint_limits[:, 1]
        if np.any(low | high):
            j = int(np.argmax(low | high))
            return (
                f"Joint limit violation: {JOINT_NAMES[j]} at {qa[j]:.4f} rad outside "
                f"[{self.joint_limits[j, 0]:.4f}, {self.joint_limits[j, 1]:.4f}]"
            )
        pts, names = self.checked_points(qa)
        z_min = self.table_z + self.clearance
        below = pts[:, 2] < z_min
        if np.any(below):
            k = int(np.argmin(pts[:, 2]))
            return (
                f"Collision with the table: {names[k]} at z = {pts[k, 2]:.4f} m (< {z_min:.4f} m)"
            )
        return None

    def step(self, dt: float) -> str | None:
        """Advance by ``dt`` (s); return a protective-stop reason or ``None``."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if self._traj is None:
            self._qd[:] = 0.0
            return None
        self._t_traj += dt
        q_new, qd_new = self._traj.evaluate(self._t_traj)
        reason = self.safety_violation(q_new)
        if reason is not None:
            self.hold()
            return reason
        self._q = q_new
        self._qd = qd_new
        self._q_ref = q_new.copy()
        self._qd_ref = qd_new.copy()
        if self._t_traj >= self._traj.duration:
            self._traj = None
            self._qd[:] = 0.0
            self._qd_ref[:] = 0.0
        return None


@runtime_checkable
class GripperBackend(Protocol):
    """Parallel-jaw fingers as the 2FG7 server drives them (widths in m, force N, speed m/s).

    ``min_width`` / ``max_width`` bound the external width (distance between the pads' outer
    grip faces); the internal width is ``external + internal_offset``.
    ``command(width, force, speed, external)`` starts a motion towards ``width`` (external
    width for external grips, internal width for internal ones); ``stop()`` halts;
    ``step(dt)`` advances; ``width()`` is the current external width; ``is_busy()`` is True
    while moving; ``grip_detected()`` is True when the fingers stopped on an object before the
    target; ``force()`` is the force now applied to an object (N, 0 without contact).
    """

    min_width: float
    max_width: float
    internal_offset: float

    def width(self) -> float: ...

    def command(self, width: float, force: float, speed: float, external: bool) -> None: ...

    def stop(self) -> None: ...

    def step(self, dt: float) -> None: ...

    def is_busy(self) -> bool: ...

    def grip_detected(self) -> bool: ...

    def force(self) -> float: ...


class KinematicGripperBackend:
    """Fingers moving at constant speed, blocked by an optional object between (or around) them.

    Parameters
    ----------
    min_width, max_width : float
        External width range (m).
    width : float, optional
        Initial external width (m); ``max_width`` by default.
    internal_offset : float
        Internal width minus external width (m), the two finger thicknesses.
    object_width : float or None
        Width (m) of an object held between the fingers: an external grip closing onto it stops
        at it (grip detected); an internal grip opening inside a hole of width
        ``object_width`` stops when the internal width reaches it. ``None``: nothing there.
    """

    def __init__(
        self,
        min_width: float = 0.001,
        max_width: float = 0.039,
        *,
        width: float | None = None,
        internal_offset: float = 0.010,
        object_width: float | None = None,
    ) -> None:
        if not 0.0 <= min_width < max_width:
            raise ValueError("need 0 <= min_width < max_width")
        self.min_width = float(min_width)
        self.max_width = float(max_width)
        self.internal_offset = float(internal_offset)
        self._w = self.max_width if width is None else float(width)
        if not self.min_width <= self._w <= self.max_width:
            raise ValueError("initial width outside [min_width, max_width]")
        self.object_width = object_width
        self._target = self._w
        self._speed = 0.0
        self._force_cmd = 0.0
        self._external = True
        self._busy = False
        self._gripped = False

    def width(self) -> float:
        """Current external width (m)."""
        return self._w

    def command(self, width: float, force: float, speed: float, external: bool) -> None:
        """Move towards ``width`` (m; external or internal per ``external``) at ``speed`` m/s."""
        if speed <= 0 or force < 0:
            raise ValueError("speed must be > 0 and force >= 0")
        target_ext = float(width) if external else float(width) - self.internal_offset
        self._target = float(np.clip(target_ext, self.min_width, self.max_width))
        self._speed = float(speed)
        self._force_cmd = float(force)
        self._external = bool(external)
        self._gripped = False
        self._busy = self._target != self._w
        if not self._busy:
            self._update_contact()

    def stop(self) -> None:
        """Halt where the fingers are."""
        self._busy = False
        self._target = self._w

    def _blocking_width(self) -> float | None:
        """External width at which the object blocks the current motion, if it does."""
        if self.object_width is None:
            return None
        if self._external:
            # closing onto an object of that width
            if self._target < self.object_width <= self._w + 1e-12:
                return float(self.object_width)
        else:
            block = self.object_width - self.internal_offset
            if self._w - 1e-12 <= block < self._target:
                return float(block)
        return None

    def _update_contact(self) -> None:
        block = self._blocking_width()
        self._gripped = block is not None and abs(self._w - block) < 1e-9

    def step(self, dt: float) -> None:
        """Advance the finger motion by ``dt`` seconds."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if not self._busy:
            return
        block = self._blocking_width()
        goal = self._target if block is None else block
        delta = goal - self._w
        move = np.clip(delta, -self._speed * dt, self._speed * dt)
        self._w = float(self._w + move)
        if abs(goal - self._w) < 1e-12:
            self._w = goal
            self._busy = False
            self._gripped = block is not None

    def is_busy(self) -> bool:
        """True while the fingers move."""
        return self._busy

    def grip_detected(self) -> bool:
        """True when the fingers stopped on the object."""
        return self._gripped

    def force(self) -> float:
        """Grip force (N) on the object, 0 without contact."""
        return self._force_cmd if self._gripped else 0.0
