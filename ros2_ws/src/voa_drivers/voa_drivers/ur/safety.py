"""Safety limits checked before any motion command is sent.

Frames: ``base`` is the controller's base frame (z up); the TCP offset is given in the flange
(``tool0``) frame. The workspace box and the table plane bound the arm's **body**, in base
coordinates (m): every moving UR5e link as a capsule (a segment with a radius,
:data:`LINK_CAPSULES`: the shoulder housing, the upper arm 0.138 m out along the shoulder axis,
the elbow housing, the forearm 0.007 m out, the three wrists), the gripper body as a capsule
of radius ``gripper_radius`` from the flange to the fingers' base, and the fingers as a box
(``finger_box_min`` / ``finger_box_max`` in the TCP frame: at the gripper's full opening).
Every capsule's surface must keep ``clearance`` from the box's faces and from the table plane
``z = table_z``; the fingers must stay inside the box and above the table (no clearance: they
reach down to the object; the grasp generator keeps them above the table). The base and the
shoulder column stand on the table and never move, so they are not checked.
:meth:`arm_points` (joint-frame origins, tool points, TCP) are all inside that body.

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
    "BODY_PART_NAMES",
    "LINK_CAPSULES",
    "LINEAR_PATH_STEP_M",
    "PARAMETER_DESCRIPTIONS",
    "PARAMETER_NAMES",
    "PARAMETER_UNITS",
    "PATH_SAMPLE_RAD",
    "SafetyLimits",
    "finger_box",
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

#: UR5e link capsules, approximate (docs/hardware.md "Arm body"): ``(name, frame_a, offset_a,
#: frame_b, offset_b, radius)``: the segment runs from the origin of DH frame ``frame_a``
#: (0 = after the base joint, ..., 5 = flange) moved ``offset_a`` m along that frame's z axis
#: (its joint axis) to the same for ``frame_b``; radius in m. The upper arm lies
#: :data:`SHOULDER_OFFSET_M` out along the shoulder axis from the base axis, the forearm
#: ``SHOULDER_OFFSET_M - ELBOW_OFFSET_M`` (0.007 m); the wrist-1 housing runs from there to
#: wrist 1's frame (d4 = 0.1333 m). Radii are rounded up from UR's drawings.
SHOULDER_OFFSET_M = 0.138
ELBOW_OFFSET_M = 0.131
_FOREARM_OFFSET_M = SHOULDER_OFFSET_M - ELBOW_OFFSET_M
LINK_CAPSULES: tuple[tuple[str, int, float, int, float, float], ...] = (
    ("shoulder", 0, 0.0, 0, SHOULDER_OFFSET_M, 0.075),
    ("upper arm", 0, SHOULDER_OFFSET_M, 1, SHOULDER_OFFSET_M, 0.060),
    ("elbow", 1, SHOULDER_OFFSET_M, 1, _FOREARM_OFFSET_M, 0.060),
    ("forearm", 1, _FOREARM_OFFSET_M, 2, _FOREARM_OFFSET_M, 0.050),
    ("wrist 1", 2, _FOREARM_OFFSET_M, 3, 0.0, 0.045),
    ("wrist 2", 3, 0.0, 4, 0.0, 0.045),
    ("wrist 3", 4, 0.0, 5, 0.0, 0.045),
)
#: Names of the checked body parts, in order: the link capsules, the gripper body, the fingers.
BODY_PART_NAMES = (*(c[0] for c in LINK_CAPSULES), "gripper body", "fingers")
_CAP_FRAMES = np.array([[c[1], c[3]] for c in LINK_CAPSULES])
_CAP_OFFSETS = np.array([[c[2], c[4]] for c in LINK_CAPSULES])
_CAP_RADII = np.array([c[5] for c in LINK_CAPSULES])
#: The 2FG7 fingers at full opening (fingers outward, 73 mm between the pads), in the TCP frame
#: (m): pads 16 mm wide (x), 10 mm thick (y), 20 mm long centred on the TCP, 50 mm from the pad
#: centre back to the palm (z); the same numbers as ``voa_core.grasps`` "onrobot_2fg7".
_FINGER_BOX_MIN = (-0.008, -0.0465, -0.050)
_FINGER_BOX_MAX = (0.008, 0.0465, 0.010)


def finger_box(
    max_width: float, finger_width: float, finger_thickness: float, finger_length: float,
    pad_length: float,
) -> dict[str, list[float]]:  # fmt: skip
    """``finger_box_min`` / ``finger_box_max`` (TCP frame, m) of a parallel gripper's fingers
    at full opening, from the fields of a ``voa_core.grasps.GripperModel``: x across the pads
    (``finger_width``), y the closing axis (``max_width`` between the pads plus a finger
    thickness on each side), z from the palm (``finger_length`` behind the pad centre) to the
    tips (half a ``pad_length`` beyond the TCP)."""
    half = [finger_width / 2, max_width / 2 + finger_thickness]
    return {
        "finger_box_min": [-half[0], -half[1], -finger_length],
        "finger_box_max": [half[0], half[1], pad_length / 2],
    }


#: Half of the 2FG7's 130 mm body across the fingers' travel (m).
_GRIPPER_RADIUS = 0.065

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
    "clearance",
    "table_z",
    "gripper_radius",
    "finger_box_min",
    "finger_box_max",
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
    "clearance": "gap every link's and the gripper body's surface keeps from the box faces and "
    "the table plane (m)",
    "table_z": "height of the table surface in the arm's base frame (m); nothing goes below it",
    "gripper_radius": "radius of the gripper body capsule, flange to the fingers' base (m)",
    "finger_box_min": "fingers' box at full opening, minimum x, y, z in the TCP frame (m)",
    "finger_box_max": "fingers' box at full opening, maximum x, y, z in the TCP frame (m)",
}

#: SI unit of each parameter (the nodes' parameter tables and docs).
PARAMETER_UNITS = {
    "joint_lower": "rad",
    "joint_upper": "rad",
    "workspace_min": "m",
    "workspace_max": "m",
    "max_joint_speed": "rad/s",
    "max_joint_acc": "rad/s^2",
    "max_tool_speed": "m/s",
    "max_tool_acc": "m/s^2",
    "tcp_offset": "m, rad",
    "max_tcp_offset_m": "m",
    "clearance": "m",
    "table_z": "m",
    "gripper_radius": "m",
    "finger_box_min": "m",
    "finger_box_max": "m",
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
    clearance : float
        Gap (m, >= 0) every link capsule and the gripper body keep from the box faces and from
        the table plane; the lab sets 0.03.
    table_z : float
        Table surface height in the base frame (m): no body part below it (the link capsules
        and the gripper body not below ``table_z + clearance``).
    gripper_radius : float
        Radius (m) of the gripper body capsule; its segment ends ``gripper_radius`` short of
        the fingers' base (``finger_box_min`` z), so the rounded end reaches the base.
    finger_box_min, finger_box_max : (3,) float
        The fingers' box in the TCP frame (m), at full opening (the driver does not know the
        opening of the moment). Checked inside the box and above the table, without clearance.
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
    clearance: float = 0.0
    table_z: float = 0.0
    gripper_radius: float = _GRIPPER_RADIUS
    finger_box_min: NDArray[np.float64] = field(default_factory=lambda: np.array(_FINGER_BOX_MIN))
    finger_box_max: NDArray[np.float64] = field(default_factory=lambda: np.array(_FINGER_BOX_MAX))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "joint_lower", _vec(self.joint_lower, 6, "joint_lower"))
        set_(self, "joint_upper", _vec(self.joint_upper, 6, "joint_upper"))
        set_(self, "workspace_min", _vec(self.workspace_min, 3, "workspace_min"))
        set_(self, "workspace_max", _vec(self.workspace_max, 3, "workspace_max"))
        set_(self, "tcp_offset", _vec(self.tcp_offset, 6, "tcp_offset"))
        set_(self, "finger_box_min", _vec(self.finger_box_min, 3, "finger_box_min"))
        set_(self, "finger_box_max", _vec(self.finger_box_max, 3, "finger_box_max"))
        for name in ("clearance", "gripper_radius"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
            set_(self, name, v)
        set_(self, "table_z", float(_vec([self.table_z], 1, "table_z")[0]))
        if np.any(self.finger_box_min >= self.finger_box_max):
            raise ValueError("finger_box_min must be below finger_box_max on every axis")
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
                    self.tcp_offset, self.finger_box_min, self.finger_box_max):  # fmt: skip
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

    def body_capsules(
        self, q: ArrayLike, frames: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The arm's capsules for joints ``q`` (..., 6) rad: end points ``(..., 8, 2, 3)`` in
        the base frame (m) and radii ``(8,)`` (m): the links of :data:`LINK_CAPSULES`, then
        the gripper body (names in :data:`BODY_PART_NAMES`)."""
        if frames is None:
            frames = forward_kinematics_all(q)
        org = frames[..., :3, 3]  # (..., 6, 3)
        axis = frames[..., :3, 2]
        ends = org[..., _CAP_FRAMES, :] + _CAP_OFFSETS[..., None] * axis[..., _CAP_FRAMES, :]
        # Gripper body: along the flange's z from the flange to the fingers' base, ending a
        # radius short of it so that the rounded end reaches the base and no further.
        t_tcp = pose_vector_to_matrix(self.tcp_offset)
        base_in_flange = (t_tcp @ np.r_[0.0, 0.0, self.finger_box_min[2], 1.0])[:3]
        reach = max(0.0, float(base_in_flange[2]) - self.gripper_radius)
        flange, fz = org[..., 5, :], axis[..., 5, :]
        body = np.stack([flange, flange + reach * fz], axis=-2)
        ends = np.concatenate([ends, body[..., None, :, :]], axis=-3)
        return ends, np.r_[_CAP_RADII, self.gripper_radius]

    def finger_corners(
        self, q: ArrayLike, frames: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """The 8 corners ``(..., 8, 3)`` of the fingers' box in the base frame (m)."""
        if frames is None:
            frames = forward_kinematics_all(q)
        t_tcp = frames[..., 5, :, :] @ pose_vector_to_matrix(self.tcp_offset)
        lo, hi = self.finger_box_min, self.finger_box_max
        corners = np.array(
            [[(hi if i & 1 else lo)[0], (hi if i & 2 else lo)[1], (hi if i & 4 else lo)[2]]
             for i in range(8)]
        )  # fmt: skip
        return np.einsum("...ij,kj->...ki", t_tcp[..., :3, :3], corners) + t_tcp[..., None, :3, 3]

    def check_arm_path(self, q_path: ArrayLike, what: str = "path") -> None:
        """Check the arm's body (link capsules, gripper body, fingers) at every configuration
        of ``q_path`` (n, 6) rad against the box and the table plane (one batch)."""
        q = np.asarray(q_path, dtype=np.float64).reshape(-1, 6)
        frames = forward_kinematics_all(q)
        ends, radii = self.body_capsules(q, frames)  # (n, 8, 2, 3), (8,)
        fingers = self.finger_corners(q, frames)  # (n, 8, 3)
        # Surface bounds of every part, (n, 9, 3): a capsule lies in a box exactly when its
        # segment lies in the box shrunk by the radius; the finger box by its corners.
        lo = np.concatenate([ends.min(axis=-2) - radii[:, None], fingers.min(axis=-2)[:, None]], 1)
        hi = np.concatenate([ends.max(axis=-2) + radii[:, None], fingers.max(axis=-2)[:, None]], 1)
        gap = np.r_[np.full(len(radii), self.clearance), 0.0][:, None]  # (9, 1)
        floor = self.workspace_min.copy()
        floor[2] = max(floor[2], self.table_z)
        need_lo = floor + gap  # (9, 3)
        need_hi = self.workspace_max - gap
        bad_lo, bad_hi = lo < need_lo, hi > need_hi  # (n, 9, 3)
        bad = np.any(bad_lo | bad_hi, axis=-1)
        if not np.any(bad):
            return
        k, j = (int(v[0]) for v in np.nonzero(bad))
        n = q.shape[0]
        where = "" if n == 1 else f" at sample {k + 1} of {n}"
        c = float(gap[j, 0])
        if j < len(radii):
            shape = f"capsule r {radii[j]:.3f} m, clearance {c:.3f} m"
        else:
            shape = "box at full opening, no clearance"
        i = int(np.argmax(bad_lo[k, j] | bad_hi[k, j]))
        axis = "xyz"[i]
        if bad_lo[k, j, i]:
            by_table = i == 2 and self.table_z >= self.workspace_min[2]
            limit = "the table plane" if by_table else "the box's minimum"
            side = f"{axis} {lo[k, j, i]:.3f} m < {limit} {floor[i]:.3f} m + {c:.3f} m"
        else:
            side = f"{axis} {hi[k, j, i]:.3f} m > the box's maximum {self.workspace_max[i]:.3f} m"
            side += f" - {c:.3f} m"
        raise LimitViolation(
            f"{what}: {BODY_PART_NAMES[j]}{where}: its surface leaves the workspace box "
            f"[{np.array2string(self.workspace_min, precision=3)}, "
            f"{np.array2string(self.workspace_max, precision=3)}] above the table "
            f"z = {self.table_z:.3f} m ({shape}): {side}"
        )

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
