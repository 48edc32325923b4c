"""Safety limits checked before any motion command is sent.

Frames: ``base`` is the controller's base frame (z up); the TCP offset is given in the flange
(``tool0``) frame. The workspace box bounds every point of the arm that :meth:`arm_points`
gives, in base coordinates (m): the origin of every UR5e joint frame (shoulder, elbow, wrists,
flange, from the DH forward kinematics), the TCP, and points along the tool from the flange to
the TCP (the gripper body).

Checks
------
* ``check_movej(q, speed, acc, q_start)``: joint limits of the target, speed/acceleration caps,
  and the workspace box for every arm point along the joint-space path (``movej`` interpolates
  linearly in joint space) sampled every :data:`PATH_SAMPLE_RAD` of the largest joint motion.
* ``check_movel(pose, speed, acc)``: the target TCP pose and the flange of the target inside the
  box, speed/acceleration caps; :meth:`check_arm_path` then checks every arm point of the joint
  configurations along the straight TCP path, which the controller's driver samples by IK at
  :data:`LINEAR_PATH_STEP_M` steps (the TCP path is straight, the elbow's is not).
* ``check_tcp_offset``: the configured gripper TCP offset is finite and no longer than
  ``max_tcp_offset_m``; :meth:`SafetyLimits.tcp_mismatch` compares the controller's reported TCP
  with the model's.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_core.ur5e_kinematics import (
    JOINT_LIMITS,
    JOINT_SPEED_LIMITS,
    forward_kinematics,
    forward_kinematics_all,
    pose_vector_to_matrix,
)

from ..errors import LimitViolation

__all__ = [
    "ARM_POINT_NAMES",
    "LINEAR_PATH_STEP_M",
    "PARAMETER_DESCRIPTIONS",
    "PARAMETER_NAMES",
    "PATH_SAMPLE_RAD",
    "SafetyLimits",
]

#: Joint-space path sampling step for the workspace check of a movej (rad).
PATH_SAMPLE_RAD = 0.02
#: Cartesian step of the movel path check (m): the IK samples of a movel are this close.
LINEAR_PATH_STEP_M = 0.01
#: Names of the points of :meth:`SafetyLimits.arm_points`, in order.
ARM_POINT_NAMES = (
    "shoulder",
    "elbow",
    "wrist 1",
    "wrist 2",
    "wrist 3",
    "flange",
    "tool 25 %",
    "tool 50 %",
    "tool 75 %",
    "TCP",
)
_TOOL_FRACTIONS = np.array([0.25, 0.5, 0.75])

#: Parameter names accepted by :meth:`SafetyLimits.from_parameters` (units in the docstring).
PARAMETER_NAMES = (
    "joint_lower",
    "joint_upper",
    "workspace_min",
    "workspace_max",
    "max_joint_speed",
    "max_joint_acc",
    "max_tool_speed",
    "max_tool_acc",
    "tcp_offset",
    "max_tcp_offset_m",
)


#: One-line description with units of each parameter (ROS parameter descriptors).
PARAMETER_DESCRIPTIONS = {
    "joint_lower": "lower joint limits, 6 values (rad)",
    "joint_upper": "upper joint limits, 6 values (rad)",
    "workspace_min": "workspace box minimum x, y, z in the arm's base frame (m)",
    "workspace_max": "workspace box maximum x, y, z in the arm's base frame (m)",
    "max_joint_speed": "movej speed cap (rad/s)",
    "max_joint_acc": "movej acceleration cap (rad/s^2)",
    "max_tool_speed": "movel TCP speed cap (m/s)",
    "max_tool_acc": "movel TCP acceleration cap (m/s^2)",
    "tcp_offset": "TCP in the flange frame x, y, z, rx, ry, rz (m, axis-angle rad)",
    "max_tcp_offset_m": "largest accepted TCP offset length (m)",
}


def _vec(value: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have {n} elements, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr


def _pos(value: float, name: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


@dataclass(frozen=True)
class SafetyLimits:
    """Limits for the actor arm; all checks raise :class:`LimitViolation`.

    Attributes
    ----------
    joint_lower, joint_upper : (6,) float
        Joint limits (rad); must lie within the UR5e limits ``JOINT_LIMITS`` (+-2 pi, the
        elbow +-pi).
    workspace_min, workspace_max : (3,) float
        Axis-aligned box in the base frame (m) for every arm point (:meth:`arm_points`).
    max_joint_speed : float
        rad/s cap for ``movej`` ``v``; at most the UR5e joint speed limit (``JOINT_SPEED_LIMITS``,
        pi rad/s).
    max_joint_acc : float
        rad/s^2 cap for ``movej`` ``a``.
    max_tool_speed : float
        m/s cap for ``movel`` ``v``.
    max_tool_acc : float
        m/s^2 cap for ``movel`` ``a``.
    tcp_offset : (6,) float
        Gripper TCP in the flange frame ``[x, y, z, rx, ry, rz]`` (m, axis-angle rad); measure it
        on the lab arm (2FG7 fingertip centre). Sent with ``set_tcp`` in every program.
    max_tcp_offset_m : float
        Largest accepted TCP offset length (m).
    """

    joint_lower: NDArray[np.float64] = field(default_factory=lambda: JOINT_LIMITS[:, 0].copy())
    joint_upper: NDArray[np.float64] = field(default_factory=lambda: JOINT_LIMITS[:, 1].copy())
    workspace_min: NDArray[np.float64] = field(default_factory=lambda: np.array([-0.9, -0.9, 0.0]))
    workspace_max: NDArray[np.float64] = field(default_factory=lambda: np.array([0.9, 0.9, 1.2]))
    max_joint_speed: float = 1.0
    max_joint_acc: float = 1.4
    max_tool_speed: float = 0.25
    max_tool_acc: float = 1.2
    tcp_offset: NDArray[np.float64] = field(
        default_factory=lambda: np.array([0.0, 0.0, 0.175, 0.0, 0.0, 0.0])
    )
    max_tcp_offset_m: float = 0.35

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "joint_lower", _vec(self.joint_lower, 6, "joint_lower"))
        set_(self, "joint_upper", _vec(self.joint_upper, 6, "joint_upper"))
        set_(self, "workspace_min", _vec(self.workspace_min, 3, "workspace_min"))
        set_(self, "workspace_max", _vec(self.workspace_max, 3, "workspace_max"))
        set_(self, "tcp_offset", _vec(self.tcp_offset, 6, "tcp_offset"))
        for name in ("max_joint_speed", "max_joint_acc", "max_tool_speed", "max_tool_acc",
                     "max_tcp_offset_m"):  # fmt: skip
            set_(self, name, _pos(getattr(self, name), name))
        if np.any(self.joint_lower >= self.joint_upper):
            raise ValueError("joint_lower must be below joint_upper for every joint")
        if np.any(self.joint_lower < JOINT_LIMITS[:, 0]) or np.any(
            self.joint_upper > JOINT_LIMITS[:, 1]
        ):
            raise ValueError(
                "joint limits exceed the UR5e hardware limits (+-2 pi, elbow +-pi; JOINT_LIMITS)"
            )
        if self.max_joint_speed > float(np.min(JOINT_SPEED_LIMITS)):
            raise ValueError(
                f"max_joint_speed {self.max_joint_speed:g} rad/s exceeds the UR5e joint speed "
                f"limit {float(np.min(JOINT_SPEED_LIMITS)):g} rad/s (JOINT_SPEED_LIMITS)"
            )
        if np.any(self.workspace_min >= self.workspace_max):
            raise ValueError("workspace_min must be below workspace_max on every axis")
        self.check_tcp_offset(self.tcp_offset)
        for arr in (self.joint_lower, self.joint_upper, self.workspace_min, self.workspace_max,
                    self.tcp_offset):  # fmt: skip
            arr.setflags(write=False)

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> SafetyLimits:
        """Build from a parameter mapping (names in :data:`PARAMETER_NAMES`; others rejected)."""
        unknown = sorted(set(params) - set(PARAMETER_NAMES))
        if unknown:
            raise ValueError(f"unknown safety parameters: {', '.join(unknown)}")
        return cls(**dict(params))

    def as_parameters(self) -> dict[str, float | list[float]]:
        """The limits as plain parameter values (floats and lists of floats), keyed by
        :data:`PARAMETER_NAMES`: ``from_parameters(limits.as_parameters())`` equals ``limits``.
        Nodes declare these as the defaults of their ROS parameters."""
        out: dict[str, float | list[float]] = {}
        for name in PARAMETER_NAMES:
            value = getattr(self, name)
            out[name] = [float(v) for v in value] if isinstance(value, np.ndarray) else float(value)
        return out

    # -- TCP ---------------------------------------------------------------------------------
    def check_tcp_offset(self, tcp: ArrayLike) -> NDArray[np.float64]:
        """Validate a TCP offset (6,) (m, rad): finite, length <= ``max_tcp_offset_m``."""
        try:
            t = _vec(tcp, 6, "tcp_offset")
        except ValueError as exc:
            raise LimitViolation(str(exc)) from exc
        length = float(np.linalg.norm(t[:3]))
        if length > self.max_tcp_offset_m:
            raise LimitViolation(
                f"TCP offset length {length:.3f} m exceeds {self.max_tcp_offset_m:.3f} m"
            )
        if float(np.linalg.norm(t[3:])) > np.pi + 1e-9:
            raise LimitViolation("TCP offset rotation vector longer than pi")
        return t

    def tcp_points(self, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Flange and TCP positions (..., 3) in the base frame (m) for joints ``q`` (..., 6)."""
        t_flange = forward_kinematics(q)
        t_tcp = t_flange @ pose_vector_to_matrix(self.tcp_offset)
        return t_flange[..., :3, 3], t_tcp[..., :3, 3]

    def arm_points(self, q: ArrayLike) -> NDArray[np.float64]:
        """Every checked point of the arm, ``(..., 10, 3)`` in the base frame (m), for joints
        ``q`` (..., 6) rad; names in :data:`ARM_POINT_NAMES`."""
        frames = forward_kinematics_all(q)
        joints = frames[..., :3, 3]  # (..., 6, 3): shoulder .. flange
        flange = joints[..., 5, :]
        tcp = (frames[..., 5, :, :] @ pose_vector_to_matrix(self.tcp_offset))[..., :3, 3]
        tool = flange[..., None, :] + _TOOL_FRACTIONS[:, None] * (tcp - flange)[..., None, :]
        return np.concatenate([joints, tool, tcp[..., None, :]], axis=-2)

    def check_arm_path(self, q_path: ArrayLike, what: str = "path") -> None:
        """Check every arm point of the configurations ``q_path`` (n, 6) rad against the box."""
        pts = self.arm_points(np.asarray(q_path, dtype=np.float64).reshape(-1, 6))
        bad = (pts < self.workspace_min) | (pts > self.workspace_max)
        if np.any(bad):
            k, j = (int(v[0]) for v in np.nonzero(np.any(bad, axis=-1)))
            n = pts.shape[0]
            where = "" if n == 1 else f" at sample {k + 1} of {n}"
            self._check_box(pts[k, j], f"{what}: {ARM_POINT_NAMES[j]}{where}")

    def tcp_mismatch(self, q: ArrayLike, reported_tcp_pose: ArrayLike) -> float:
        """Distance (m) between the model TCP at ``q`` and the controller-reported TCP position."""
        _, tcp = self.tcp_points(q)
        return float(np.linalg.norm(tcp - _vec(reported_tcp_pose, 6, "tcp pose")[:3]))

    # -- checks ------------------------------------------------------------------------------
    def _check_box(self, points: NDArray[np.float64], what: str) -> None:
        pts = points.reshape(-1, 3)
        bad = np.any((pts < self.workspace_min) | (pts > self.workspace_max), axis=1)
        if np.any(bad):
            p = pts[int(np.argmax(bad))]
            raise LimitViolation(
                f"{what} at {np.array2string(p, precision=3)} m leaves the workspace box "
                f"[{np.array2string(self.workspace_min, precision=3)}, "
                f"{np.array2string(self.workspace_max, precision=3)}]"
            )

    def _check_speed(self, speed: float, acc: float, vmax: float, amax: float, unit: str) -> None:
        for name, val, cap in (("speed", speed, vmax), ("acceleration", acc, amax)):
            v = float(val)
            if not np.isfinite(v) or v <= 0:
                raise LimitViolation(f"{name} must be positive and finite, got {val!r}")
            if v > cap:
                raise LimitViolation(f"{name} {v:g} exceeds the cap {cap:g} {unit}")

    def check_joints(self, q: ArrayLike) -> NDArray[np.float64]:
        """Validate a joint vector (6,) rad against the joint limits; returns it as float64."""
        try:
            qa = _vec(q, 6, "q")
        except ValueError as exc:
            raise LimitViolation(str(exc)) from exc
        bad = (qa < self.joint_lower) | (qa > self.joint_upper)
        if np.any(bad):
            j = int(np.argmax(bad))
            raise LimitViolation(
                f"joint {j} target {qa[j]:.4f} rad outside "
                f"[{self.joint_lower[j]:.4f}, {self.joint_upper[j]:.4f}]"
            )
        return qa

    def check_movej(
        self,
        q: ArrayLike,
        speed: float,
        acc: float,
        q_start: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Check a ``movej`` to ``q`` (6,) rad with ``speed`` rad/s and ``acc`` rad/s^2.

        Parameters
        ----------
        q_start : (6,) float, optional
            Current joints (rad); when given the whole joint-space path is checked.

        Returns
        -------
        (3,) float
            TCP position of the target in the base frame (m).
        """
        qa = self.check_joints(q)
        self._check_speed(speed, acc, self.max_joint_speed, self.max_joint_acc, "rad/s(^2)")
        if q_start is None:
            path = qa[None, :]
        else:
            q0 = _vec(q_start, 6, "q_start")
            n = max(2, int(np.ceil(np.max(np.abs(qa - q0)) / PATH_SAMPLE_RAD)) + 1)
            s = np.linspace(0.0, 1.0, n)[:, None]
            path = q0 + s * (qa - q0)
        self.check_arm_path(path, "movej")
        return self.tcp_points(qa)[1]

    def check_movel(self, pose: ArrayLike, speed: float, acc: float) -> NDArray[np.float64]:
        """Check a ``movel`` of the TCP to ``pose`` (6,) (m, axis-angle rad, base frame).

        Returns
        -------
        (4, 4) float
            The flange target transform ``base -> tool0`` implied by the TCP offset.
        """
        try:
            p = _vec(pose, 6, "pose")
        except ValueError as exc:
            raise LimitViolation(str(exc)) from exc
        self._check_speed(speed, acc, self.max_tool_speed, self.max_tool_acc, "m/s(^2)")
        t_tcp = pose_vector_to_matrix(p)
        t_flange = t_tcp @ np.linalg.inv(pose_vector_to_matrix(self.tcp_offset))
        self._check_box(p[:3], "TCP target")
        self._check_box(t_flange[:3, 3], "flange target")
        return t_flange
