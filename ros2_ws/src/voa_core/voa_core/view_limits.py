"""Where the helper's sensor may go: the limit checks of a view search (issue #23).

Every pose the view search (:mod:`voa_core.view_search`) scores, and every pose a mover is
asked to reach, passes the same checks here first. Two sensors:

Lidar on a mobile base (:class:`LidarArea`)
    The laser's position in the ``world`` x-y plane must lie inside the mover's reachable
    area (a polygon, even-odd rule) and outside every keep-out zone (polygons and discs, e.g.
    the actor arm's base and the drop area), each with the base's ``footprint_radius`` to
    spare; the beam plane is at ``height`` (world z) and level (laser z axis up). The LDS-01
    sees 360 degrees, so the yaw is free; a sector the mount blocks (``blocked_sector``,
    laser-frame angles) makes the yaw matter, never infeasible.

Depth camera on the helper UR5e (:class:`ArmViewLimits`)
    A joint vector ``q`` is feasible when

    1. every joint is within ``joint_lower`` / ``joint_upper`` (rad; default the UR5e's
       :data:`~voa_core.ur5e_kinematics.JOINT_LIMITS`);
    2. every arm point the driver's ``SafetyLimits`` checks -- the six joint-frame origins,
       three points along the tool from the flange to the TCP and the TCP, the TCP being the
       camera's optical frame as ``voa_helper.sensor_movers.camera_arm_tcp_offset`` makes it --
       lies in the arm-safety box ``workspace_min`` / ``workspace_max`` (the arm's ``base``
       frame, m: the helper's ``camera_arm_safety.workspace_*`` parameters). Restated here
       because ``voa_core`` imports no driver; same points, same frame, limits included;
    3. every link, a capsule (segment + radius) between consecutive points of the chain
       ``base origin, the six joint-frame origins (DH), the camera``, is clear of the table
       plane (``table_z``, world; the first link, bolted to the table, is exempt) and of every
       keep-out volume (:class:`Capsule`, :class:`Box`, world; e.g. the actor arm's volume)
       by ``clearance`` m. Table and capsules are exact (a segment's lowest point is an end;
       segment-segment distance); for a box the distance is evaluated at points at most
       :data:`LINK_SAMPLE_M` apart along each link and the half spacing is subtracted, so the
       check is conservative (a point-to-convex-set distance is 1-Lipschitz along the link);
    4. optionally (``q_start`` given) every configuration of the straight joint-space ``movej``
       path from ``q_start`` sampled every :data:`PATH_SAMPLE_RAD` (the driver's step) passes
       2 and 3.

    The camera pose is ``base_pose @ FK(q) @ camera_offset``. A mover given a camera pose
    rather than joints gets them by IK from a seed (:meth:`ArmViewLimits.check_camera_pose`),
    and a pose given with its joints must match FK (``ik_consistency``).

Refusals raise :class:`ViewLimitError`; its ``limit`` attribute names the violated limit
(``reachable_area``, ``keep_out``, ``beam_height``, ``level``, ``joint_limits``,
``workspace_box``, ``table_clearance``, ``keep_out_volume``, ``path``, ``ik_consistency``,
``ik``) and the message says where. The vectorised ``feasible`` methods apply exactly the
checks of ``violation`` / ``check_*`` (tested against each other).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .ur5e_kinematics import (
    JOINT_LIMITS,
    IKError,
    forward_kinematics_all,
    inverse_kinematics,
)

__all__ = [
    "ARM_POINT_NAMES",
    "LINK_NAMES",
    "LINK_SAMPLE_M",
    "PATH_SAMPLE_RAD",
    "ArmViewLimits",
    "Box",
    "Capsule",
    "Disc",
    "LidarArea",
    "ViewLimitError",
]

#: Joint-space sampling step of the optional movej path check (rad), the driver's value.
PATH_SAMPLE_RAD = 0.02
#: Largest spacing of the points at which a link capsule's clearance is evaluated (m).
LINK_SAMPLE_M = 0.01
#: Names of the arm points of the box check, in order (as the driver's ``ARM_POINT_NAMES``).
ARM_POINT_NAMES = (
    "shoulder",
    "elbow",
    "wrist 1",
    "wrist 2",
    "wrist 3",
    "flange",
    "camera 25 %",
    "camera 50 %",
    "camera 75 %",
    "camera",
)
#: Names of the link capsules, in order (segments of the chain base .. flange, camera).
LINK_NAMES = (
    "base-shoulder",
    "shoulder-elbow",
    "elbow-wrist 1",
    "wrist 1-wrist 2",
    "wrist 2-wrist 3",
    "wrist 3-flange",
    "flange-camera",
)
_TOOL_FRACTIONS = np.array([0.25, 0.5, 0.75])
_JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")


class ViewLimitError(ValueError):
    """A sensor pose violates a limit; ``limit`` names which (see the module docstring)."""

    def __init__(self, limit: str, message: str) -> None:
        super().__init__(f"{limit}: {message}")
        self.limit = limit


def _finite(value: ArrayLike, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    a = np.array(value, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    a.setflags(write=False)
    return a


def _polygon(value: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.array(value, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 3:
        raise ValueError(f"{name} must be an (N >= 3, 2) array of x-y vertices, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    a.setflags(write=False)
    return a


def _fmt(p: NDArray[np.float64]) -> str:
    return np.array2string(np.asarray(p), precision=3, separator=", ")


# -- planar geometry (vectorised over points) ----------------------------------------------
def _inside(poly: NDArray[np.float64], xy: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Even-odd point-in-polygon test of (n, 2) points (boundary points may go either way)."""
    x, y = xy[:, 0:1], xy[:, 1:2]
    a, b = poly, np.roll(poly, -1, axis=0)
    crosses = (a[None, :, 1] > y) != (b[None, :, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
            b[None, :, 1] - a[None, :, 1]
        )
    hit = crosses & (x < xc)
    return np.asarray(np.count_nonzero(hit, axis=1) % 2 == 1)


def _edge_distance(poly: NDArray[np.float64], xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance (n,) from each point to the polygon's boundary."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a  # (E, 2)
    ap = xy[:, None, :] - a[None]  # (n, E, 2)
    den = np.maximum(np.einsum("ei,ei->e", ab, ab), 1e-300)
    t = np.clip(np.einsum("nei,ei->ne", ap, ab) / den, 0.0, 1.0)
    d = ap - t[..., None] * ab[None]
    return np.asarray(np.sqrt(np.einsum("nei,nei->ne", d, d)).min(axis=1))


@dataclass(frozen=True)
class Disc:
    """A round keep-out zone in the world x-y plane: ``centre`` (2,) m, ``radius`` m (> 0)."""

    centre: NDArray[np.float64]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _finite(self.centre, (2,), "Disc.centre"))
        r = float(self.radius)
        if not (np.isfinite(r) and r > 0):
            raise ValueError(f"Disc.radius must be > 0, got {self.radius!r}")
        object.__setattr__(self, "radius", r)


@dataclass(frozen=True)
class LidarArea:
    """Where the mobile lidar may put its laser (see the module docstring).

    Attributes
    ----------
    polygon : (N, 2) float
        The mover's reachable area in ``world`` x-y (m), vertices in order (either sense).
    height : float
        Beam-plane height (world z, m): every laser pose has its origin at this z.
    keep_out_polygons : sequence of (M, 2) float
        Zones the laser position must stay out of (m).
    keep_out_discs : sequence of :class:`Disc`
        Round zones the laser position must stay out of.
    footprint_radius : float
        The laser position keeps this distance (m, >= 0) from the area's boundary and from
        every keep-out zone (the base's footprint around the laser).
    blocked_sector : (2,) float or None
        Laser-frame beam angles ``[start, end]`` (rad, counter-clockwise from +x, REP 103)
        that the mount blocks; those beams never see the object. None: the full 360 degrees.
    height_tolerance : float
        Accepted deviation of a checked pose from ``height`` (m).
    level_tolerance : float
        Accepted tilt of a checked pose's z axis from vertical (rad).
    """

    polygon: NDArray[np.float64]
    height: float
    keep_out_polygons: Sequence[NDArray[np.float64]] = ()
    keep_out_discs: Sequence[Disc] = ()
    footprint_radius: float = 0.0
    blocked_sector: tuple[float, float] | None = None
    height_tolerance: float = 1e-3
    level_tolerance: float = 1e-3

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "polygon", _polygon(self.polygon, "polygon"))
        set_(
            self,
            "keep_out_polygons",
            tuple(
                _polygon(p, f"keep_out_polygons[{i}]") for i, p in enumerate(self.keep_out_polygons)
            ),
        )
        discs = tuple(self.keep_out_discs)
        if not all(isinstance(d, Disc) for d in discs):
            raise ValueError("keep_out_discs must hold Disc objects")
        set_(self, "keep_out_discs", discs)
        h = float(self.height)
        if not np.isfinite(h):
            raise ValueError(f"height must be finite, got {self.height!r}")
        set_(self, "height", h)
        for name in ("footprint_radius", "height_tolerance", "level_tolerance"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
            set_(self, name, v)
        if self.blocked_sector is not None:
            s = _finite(self.blocked_sector, (2,), "blocked_sector")
            set_(self, "blocked_sector", (float(s[0]), float(s[1])))

    @property
    def bounds(self) -> NDArray[np.float64]:
        """(2, 2) ``[[x_min, y_min], [x_max, y_max]]`` of the reachable polygon (m)."""
        return np.stack([self.polygon.min(axis=0), self.polygon.max(axis=0)])

    def _violations(self, xy: NDArray[np.float64]) -> list[tuple[str, str, NDArray[np.bool_]]]:
        r = self.footprint_radius
        out: list[tuple[str, str, NDArray[np.bool_]]] = []
        inside = _inside(self.polygon, xy)
        if r > 0:
            inside &= _edge_distance(self.polygon, xy) >= r
        out.append(("reachable_area", f"outside the reachable area (margin {r:g} m)", ~inside))
        for i, poly in enumerate(self.keep_out_polygons):
            bad = _inside(poly, xy)
            if r > 0:
                bad |= _edge_distance(poly, xy) < r
            out.append(("keep_out", f"within {r:g} m of keep-out polygon {i}", bad))
        for i, d in enumerate(self.keep_out_discs):
            bad = np.hypot(xy[:, 0] - d.centre[0], xy[:, 1] - d.centre[1]) < d.radius + r
            out.append(
                (
                    "keep_out",
                    f"within {r:g} m of keep-out disc {i} (centre {_fmt(d.centre)} m, "
                    f"radius {d.radius:g} m)",
                    bad,
                )
            )
        return out

    def feasible(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """Which laser positions (n, 2) (world x-y, m) the mover may take (the checks of
        :meth:`violation`); non-finite positions are infeasible."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ok = np.all(np.isfinite(p), axis=1)
        q = np.where(ok[:, None], p, 0.0)
        for _, _, bad in self._violations(q):
            ok &= ~bad
        return ok

    def violation(self, xy: ArrayLike) -> tuple[str, str] | None:
        """``(limit, message)`` of the first limit the laser position (2,) violates, or None."""
        p = np.asarray(xy, dtype=np.float64).reshape(1, 2)
        if not np.all(np.isfinite(p)):
            return "reachable_area", f"position {_fmt(p[0])} is not finite"
        for limit, msg, bad in self._violations(p):
            if bad[0]:
                return limit, f"laser position {_fmt(p[0])} m {msg}"
        return None

    def check_pose(self, pose: ArrayLike) -> None:
        """Refuse a laser pose (4, 4) (laser -> world) the mover must not take.

        Raises
        ------
        ViewLimitError
            Naming the violated limit: ``beam_height`` (origin not at ``height``), ``level``
            (beam plane tilted), ``reachable_area`` or ``keep_out``.
        """
        t = np.asarray(pose, dtype=np.float64)
        if t.shape != (4, 4) or not np.all(np.isfinite(t)):
            raise ViewLimitError("reachable_area", "the pose must be a finite (4, 4) transform")
        dz = float(t[2, 3]) - self.height
        if abs(dz) > self.height_tolerance:
            raise ViewLimitError(
                "beam_height",
                f"laser at z = {t[2, 3]:.4f} m, the beam plane is at {self.height:.4f} m "
                f"(+-{self.height_tolerance:g} m)",
            )
        tilt = float(np.arccos(np.clip(t[2, 2], -1.0, 1.0)))
        if tilt > self.level_tolerance:
            raise ViewLimitError(
                "level",
                f"laser z axis tilted {tilt:.4f} rad from vertical (max {self.level_tolerance:g})",
            )
        why = self.violation(t[:2, 3])
        if why is not None:
            raise ViewLimitError(*why)


@dataclass(frozen=True)
class Capsule:
    """A keep-out volume: points within ``radius`` (m) of the segment ``a`` - ``b`` (world, m);
    ``a == b`` is a ball."""

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _finite(self.a, (3,), "Capsule.a"))
        object.__setattr__(self, "b", _finite(self.b, (3,), "Capsule.b"))
        r = float(self.radius)
        if not (np.isfinite(r) and r >= 0):
            raise ValueError(f"Capsule.radius must be >= 0, got {self.radius!r}")
        object.__setattr__(self, "radius", r)

    def segment_distance(
        self, p: NDArray[np.float64], q: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Distance (...,) from the segments ``p`` - ``q`` (..., 3) to the volume (negative
        when they enter it): the closest points of two segments, clamped (Ericson, Real-Time
        Collision Detection, 5.1.9)."""
        d1 = q - p
        d2 = self.b - self.a
        r = p - self.a
        aa = np.einsum("...i,...i->...", d1, d1)
        e = float(d2 @ d2)
        f = r @ d2
        c = np.einsum("...i,...i->...", d1, r)
        bb = d1 @ d2
        tiny = 1e-18
        with np.errstate(divide="ignore", invalid="ignore"):
            if e <= tiny:  # the volume is a ball
                s = np.where(aa > tiny, np.clip(-c / aa, 0.0, 1.0), 0.0)
                t = np.zeros_like(s)
            else:
                denom = aa * e - bb * bb
                s = np.where(denom > tiny, np.clip((bb * f - c * e) / denom, 0.0, 1.0), 0.0)
                t = (bb * s + f) / e
                s = np.where(t < 0, np.clip(-c / aa, 0.0, 1.0), s)
                s = np.where(t > 1, np.clip((bb - c) / aa, 0.0, 1.0), s)
                t = np.clip(t, 0.0, 1.0)
                point = aa <= tiny  # a degenerate link: a point
                s = np.where(point, 0.0, s)
                t = np.where(point, np.clip(f / e, 0.0, 1.0), t)
            s = np.nan_to_num(s)
        diff = (p + s[..., None] * d1) - (self.a + t[..., None] * d2)
        return np.asarray(np.sqrt(np.einsum("...i,...i->...", diff, diff)) - self.radius)

    def distance(self, pts: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance (...,) from points (..., 3) to the volume (negative inside)."""
        ab = self.b - self.a
        den = float(ab @ ab)
        t = np.zeros(pts.shape[:-1]) if den == 0 else np.clip((pts - self.a) @ ab / den, 0, 1)
        d = pts - (self.a + t[..., None] * ab)
        return np.asarray(np.sqrt(np.einsum("...i,...i->...", d, d)) - self.radius)


@dataclass(frozen=True)
class Box:
    """A keep-out volume: the axis-aligned box ``lo`` .. ``hi`` (world, m)."""

    lo: NDArray[np.float64]
    hi: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(self, "lo", _finite(self.lo, (3,), "Box.lo"))
        object.__setattr__(self, "hi", _finite(self.hi, (3,), "Box.hi"))
        if np.any(self.lo > self.hi):
            raise ValueError("Box.lo must not exceed Box.hi on any axis")

    def distance(self, pts: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance (...,) from points (..., 3) to the box (0 inside: conservative)."""
        d = np.maximum(np.maximum(self.lo - pts, pts - self.hi), 0.0)
        return np.asarray(np.sqrt(np.einsum("...i,...i->...", d, d)))


def _default_lower() -> NDArray[np.float64]:
    return np.array(JOINT_LIMITS[:, 0])


def _default_upper() -> NDArray[np.float64]:
    return np.array(JOINT_LIMITS[:, 1])


@dataclass(frozen=True)
class ArmViewLimits:
    """Limits of the helper arm's camera configurations (see the module docstring).

    Attributes
    ----------
    base_pose : (4, 4) float
        Helper arm ``base`` -> world (the artifact spec's ``sensor.arm`` base).
    camera_offset : (4, 4) float
        ``tool0`` -> camera optical frame (the artifact's mount).
    joint_lower, joint_upper : (6,) float
        Joint limits (rad), within the UR5e's ``JOINT_LIMITS``.
    workspace_min, workspace_max : (3,) float
        Arm-safety box in the arm's ``base`` frame (m), as ``camera_arm_safety.workspace_*``.
    link_radii : (7,) float
        Capsule radius of every link (m), order :data:`LINK_NAMES`.
    table_z : float
        Table plane (world z, m).
    clearance : float
        Distance every link capsule keeps from the table and from every keep-out volume (m).
    keep_out : sequence of :class:`Capsule` or :class:`Box`
        Volumes (world) no link may enter, e.g. the actor arm's reach around its base.
    q_start : (6,) float or None
        The arm's current joints (rad): when given, the whole ``movej`` path is checked too.
    """

    base_pose: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    camera_offset: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    joint_lower: NDArray[np.float64] = field(default_factory=_default_lower)
    joint_upper: NDArray[np.float64] = field(default_factory=_default_upper)
    workspace_min: NDArray[np.float64] = field(default_factory=lambda: np.array([-0.9, -0.9, 0.0]))
    workspace_max: NDArray[np.float64] = field(default_factory=lambda: np.array([0.9, 0.9, 1.2]))
    link_radii: NDArray[np.float64] = field(
        default_factory=lambda: np.array([0.06, 0.05, 0.045, 0.045, 0.045, 0.04, 0.04])
    )
    table_z: float = 0.0
    clearance: float = 0.02
    keep_out: Sequence[Capsule | Box] = ()
    q_start: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "base_pose", _finite(self.base_pose, (4, 4), "base_pose"))
        set_(self, "camera_offset", _finite(self.camera_offset, (4, 4), "camera_offset"))
        for name, shape in (("joint_lower", (6,)), ("joint_upper", (6,)),
                            ("workspace_min", (3,)), ("workspace_max", (3,)),
                            ("link_radii", (7,))):  # fmt: skip
            set_(self, name, _finite(getattr(self, name), shape, name))
        if np.any(self.joint_lower >= self.joint_upper):
            raise ValueError("joint_lower must be below joint_upper for every joint")
        if np.any(self.joint_lower < JOINT_LIMITS[:, 0]) or np.any(
            self.joint_upper > JOINT_LIMITS[:, 1]
        ):
            raise ValueError("joint limits exceed the UR5e's JOINT_LIMITS")
        if np.any(self.workspace_min >= self.workspace_max):
            raise ValueError("workspace_min must be below workspace_max on every axis")
        if np.any(self.link_radii < 0):
            raise ValueError("link_radii must be >= 0")
        for name in ("table_z", "clearance"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or (name == "clearance" and v < 0):
                raise ValueError(f"{name} must be finite (clearance >= 0), got {v!r}")
            set_(self, name, v)
        vols = tuple(self.keep_out)
        if not all(isinstance(v, (Capsule, Box)) for v in vols):
            raise ValueError("keep_out must hold Capsule or Box volumes")
        set_(self, "keep_out", vols)
        if self.q_start is not None:
            set_(self, "q_start", _finite(self.q_start, (6,), "q_start"))

    # -- geometry ------------------------------------------------------------------------
    def chain(self, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World points of the link chain (..., 8, 3) (base origin, six joint-frame origins,
        camera) and the camera poses (..., 4, 4) (optical frame -> world) for ``q`` (..., 6)."""
        frames = self.base_pose @ forward_kinematics_all(q)  # (..., 6, 4, 4) world
        cam = frames[..., 5, :, :] @ self.camera_offset
        base = np.broadcast_to(self.base_pose[:3, 3], frames.shape[:-3] + (1, 3))
        pts = np.concatenate([base, frames[..., :3, 3], cam[..., None, :3, 3]], axis=-2)
        return pts, cam

    def camera_poses(self, q: ArrayLike) -> NDArray[np.float64]:
        """Camera optical frame -> world (..., 4, 4) for joints ``q`` (..., 6) rad."""
        return self.chain(q)[1]

    def _box_points(self, chain: NDArray[np.float64]) -> NDArray[np.float64]:
        """The driver's arm points (..., 10, 3) in the arm's base frame."""
        inv = np.linalg.inv(self.base_pose)
        local = chain @ inv[:3, :3].T + inv[:3, 3]
        joints, flange, cam = local[..., 1:7, :], local[..., 6, :], local[..., 7, :]
        tool = flange[..., None, :] + _TOOL_FRACTIONS[:, None] * (cam - flange)[..., None, :]
        return np.concatenate([joints, tool, cam[..., None, :]], axis=-2)

    def _link_samples(
        self, chain: NDArray[np.float64]
    ) -> tuple[list[NDArray[np.float64]], NDArray[np.float64]]:
        """Points (..., m_i, 3) along every link i and the half spacing (7,) between them."""
        a, b = chain[..., :-1, :], chain[..., 1:, :]
        length = np.linalg.norm(b - a, axis=-1)  # (..., 7)
        max_len = length.reshape(-1, 7).max(axis=0) if length.size else np.zeros(7)
        out, half = [], np.empty(7)
        for i in range(7):
            m = max(2, int(np.ceil(max_len[i] / LINK_SAMPLE_M)) + 1)
            s = np.linspace(0.0, 1.0, m)
            out.append(a[..., i, None, :] + s[:, None] * (b - a)[..., i, None, :])
            half[i] = 0.5 * max_len[i] / (m - 1)
        return out, half

    def _chain_violations(
        self, chain: NDArray[np.float64]
    ) -> list[tuple[str, str, NDArray[np.bool_]]]:
        """(limit, what, bad (...,)) of the box, table and keep-out checks of chains (..., 8, 3)."""
        out: list[tuple[str, str, NDArray[np.bool_]]] = []
        pts = self._box_points(chain)
        outside = np.any((pts < self.workspace_min) | (pts > self.workspace_max), axis=-1)
        for j, name in enumerate(ARM_POINT_NAMES):
            out.append(("workspace_box", name, outside[..., j]))
        a, b = chain[..., :-1, :], chain[..., 1:, :]  # (..., 7, 3) link end points
        boxes = any(isinstance(v, Box) for v in self.keep_out)
        samples, half = self._link_samples(chain) if boxes else ([], np.zeros(7))
        for i, name in enumerate(LINK_NAMES):
            need = self.link_radii[i] + self.clearance
            if i > 0:  # the first link stands on the table; a segment's lowest point is an end
                low = np.minimum(a[..., i, 2], b[..., i, 2])
                out.append(("table_clearance", name, low - need < self.table_z))
            for k, vol in enumerate(self.keep_out):
                if isinstance(vol, Capsule):  # exact segment-segment distance
                    d = vol.segment_distance(a[..., i, :], b[..., i, :])
                    bad = d < need
                else:  # sampled, minus the half spacing (conservative)
                    bad = vol.distance(samples[i]).min(axis=-1) < need + half[i]
                out.append(("keep_out_volume", f"{name} (keep-out volume {k})", bad))
        return out

    def _path(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """The movej path (n, 6) from ``q_start`` to ``q`` (6,)."""
        assert self.q_start is not None
        n = max(2, int(np.ceil(np.max(np.abs(q - self.q_start)) / PATH_SAMPLE_RAD)) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        return np.asarray(self.q_start + s * (q - self.q_start))

    # -- checks --------------------------------------------------------------------------
    def feasible(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Which joint vectors (n, 6) rad pass every check of :meth:`check_joints`."""
        qa = np.asarray(q, dtype=np.float64).reshape(-1, 6)
        ok = np.all(np.isfinite(qa), axis=1)
        qa = np.where(ok[:, None], qa, 0.0)
        ok &= np.all((qa >= self.joint_lower) & (qa <= self.joint_upper), axis=1)
        chain, _ = self.chain(qa)
        for _, _, bad in self._chain_violations(chain):
            ok &= ~bad
        if self.q_start is not None and np.any(ok):
            idx = np.flatnonzero(ok)
            paths = [self._path(qa[i]) for i in idx]  # every path in one batch
            seg = np.repeat(np.arange(idx.size), [p.shape[0] for p in paths])
            pc, _ = self.chain(np.concatenate(paths))
            bad_any = np.zeros(seg.shape[0], dtype=bool)
            for _, _, bad in self._chain_violations(pc):
                bad_any |= bad
            ok[idx[np.unique(seg[bad_any])]] = False
        return ok

    def violation(self, q: ArrayLike) -> tuple[str, str] | None:
        """``(limit, message)`` of the first limit the joints ``q`` (6,) violate, or None."""
        qa = np.asarray(q, dtype=np.float64).reshape(-1)
        if qa.shape != (6,) or not np.all(np.isfinite(qa)):
            return "joint_limits", f"q must be 6 finite joint angles, got {_fmt(qa)}"
        bad = (qa < self.joint_lower) | (qa > self.joint_upper)
        if np.any(bad):
            j = int(np.argmax(bad))
            return "joint_limits", (
                f"{_JOINT_NAMES[j]} at {qa[j]:.4f} rad outside "
                f"[{self.joint_lower[j]:.4f}, {self.joint_upper[j]:.4f}]"
            )
        chain, _ = self.chain(qa)
        for limit, what, b in self._chain_violations(chain):
            if b:
                return limit, self._describe(limit, what, chain)
        if self.q_start is not None:
            path = self._path(qa)
            pc, _ = self.chain(path)
            for limit, what, b in self._chain_violations(pc):
                if np.any(b):
                    k = int(np.argmax(b))
                    return "path", (
                        f"movej from q_start: {limit} ({self._describe(limit, what, pc[k])}) "
                        f"at sample {k + 1} of {path.shape[0]}"
                    )
        return None

    def _describe(self, limit: str, what: str, chain: NDArray[np.float64]) -> str:
        if limit == "workspace_box":
            p = self._box_points(chain)[ARM_POINT_NAMES.index(what)]
            return (
                f"{what} at {_fmt(p)} m (base frame) leaves the arm-safety box "
                f"[{_fmt(self.workspace_min)}, {_fmt(self.workspace_max)}]"
            )
        if limit == "table_clearance":
            return (
                f"link {what} comes closer than {self.clearance:g} m to the table "
                f"(z = {self.table_z:g} m)"
            )
        return f"link {what} comes closer than {self.clearance:g} m"

    def check_joints(self, q: ArrayLike, camera_pose: ArrayLike | None = None) -> None:
        """Refuse joints ``q`` (6,) rad the camera arm must not take (every check, in order:
        joint limits, box, table, keep-out volumes, path). With ``camera_pose`` (4, 4), also
        refuse when FK does not put the camera there (``ik_consistency``, 1 mm / 1 mrad).

        Raises
        ------
        ViewLimitError
            Naming the violated limit.
        """
        why = self.violation(q)
        if why is not None:
            raise ViewLimitError(*why)
        if camera_pose is not None:
            want = np.asarray(camera_pose, dtype=np.float64)
            got = self.camera_poses(np.asarray(q, dtype=np.float64))
            dp = float(np.linalg.norm(got[:3, 3] - want[:3, 3]))
            dr = float(np.abs(got[:3, :3] - want[:3, :3]).max())
            if dp > 1e-3 or dr > 1e-3:
                raise ViewLimitError(
                    "ik_consistency",
                    f"FK(q) puts the camera {dp:.4f} m / {dr:.4f} from the requested pose",
                )

    def check_camera_pose(self, camera_pose: ArrayLike, q_seed: ArrayLike) -> NDArray[np.float64]:
        """Joints (6,) that put the camera at ``camera_pose`` (4, 4) by IK from ``q_seed``
        (the arm's branch), after every check of :meth:`check_joints`.

        Raises
        ------
        ViewLimitError
            ``ik`` when no solution within the joint limits exists on the seed's branch, else
            the violated limit.
        """
        want = np.asarray(camera_pose, dtype=np.float64)
        if want.shape != (4, 4) or not np.all(np.isfinite(want)):
            raise ViewLimitError("ik", "the camera pose must be a finite (4, 4) transform")
        t_tool = np.linalg.inv(self.base_pose) @ want @ np.linalg.inv(self.camera_offset)
        lim = np.stack([self.joint_lower, self.joint_upper], axis=1)
        try:
            q = inverse_kinematics(t_tool, np.asarray(q_seed, dtype=np.float64), joint_limits=lim)
        except IKError as exc:
            raise ViewLimitError("ik", str(exc)) from exc
        self.check_joints(q, want)
        return q
