"""Parallel-jaw grippers and grasp sets G (fixed grasps in the ``world`` frame).

Grasp convention. A grasp is the gripper's TCP pose in ``world`` (4 x 4) plus an opening width
(m). TCP frame: origin midway between the two finger pads' centres; **z = approach axis**
(from the wrist towards the object), **y = closing axis** (the fingers move along +-y),
x = y cross z. The ``width`` is the object width between the contacts at generation time; the
gripper pre-opens to ``min(width + 2 * pre_grasp_margin, max_width)``. As in the paper, the
actor chooses among fixed world-frame grasps around the drop point: they do not move with the
(unknown) object pose.

Gripper models (:data:`GRIPPERS`) are data. Values are from the vendors' public datasheets as
recalled by us, rounded, and not re-verified against the documents here; every value can be
overridden in a spec (``gripper: {name: ..., max_width: ...}``):

- OnRobot 2FG7 ("onrobot_2fg7", OnRobot 2FG7 datasheet / user manual): total stroke 38 mm;
  external grip 35-73 mm with the fingers mounted outwards ("onrobot_2fg7") or 1-39 mm mounted
  inwards ("onrobot_2fg7_inward"); force 20-140 N (matches the XML-RPC range in HARDWARE.md);
  standard fingertip about 16 mm wide, fingers about 50 mm long.
- Robotiq 2F-85 ("robotiq_2f85", Robotiq 2F-85/2F-140 instruction manual, section 6
  specifications): stroke 85 mm (0-85 mm), grip force 20-235 N, pads about 22 mm wide and
  about 37 mm long, fingers about 60 mm long.

Generation (:func:`generate_grasps`): for every category used, the object is placed at the
drop point with yaw 0 (:func:`generate_grasps_at` takes any object poses, e.g. every category
x a yaw grid, the spec's ``grasps.at: category_yaw``); surface points are sampled (seeded);
from each, a ray goes inward along the negative normal to the far side. A pair is an
antipodal candidate when both normals lie within the friction cone (half angle atan(mu)) of
the contact line and the width fits the gripper (``width <= max_width - 2 width_clearance``).
With ``horizontal_candidates`` the chord along the sample's inward normal made horizontal in
``world`` is tried too. The approach is the downward direction projected perpendicular to the
closing axis, tilted by the configured angles about the closing axis. Candidates are kept when
the fingers' boxes at the pre-grasp opening clear the table by ``table_clearance`` and do not
penetrate the object; they are ranked by approach verticality plus antipodal quality and
de-duplicated (centre closer than ``min_separation`` and axes within 30 degrees). When the
fingertips would touch the table, the TCP is backed off along -approach by up to 40 % of the
pad length (the contact then lies towards the pad's tip end); beyond that the candidate is
dropped.

Reachability (optional, :class:`ArmReach`): the actor executes a grasp as pre-grasp (TCP
``approach_distance`` back along the approach axis), grasp, lift (TCP ``lift_height`` up along
world z). A candidate is kept only when all three have an inverse-kinematics solution for the
actor's UR5e, solved the way the actor plans (``voa_actor.grasp_planning``): the pre-grasp
seeded at ``home_q``, the grasp and the lift seeded at the pre-grasp solution, so the arm stays
on the home configuration's branch. Defaults (:data:`ACTOR_ARM`, the lab and simulation
layout, :mod:`voa_core.ur5e_constants`): base at world (0, -0.45, 0) with yaw pi/2, ``home_q =
(0, -pi/2, pi/2, -pi/2, -pi/2, 0)`` (elbow up, tool down), TCP 0.16 m along the flange z
axis (the 2F-85 / 2FG7 fingertip centre), ``approach_distance = 0.10`` m, ``lift_height =
0.15`` m. Without it the actor would be handed grasps it cannot plan.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from .lidar_prediction import cast_rays, cast_rays_with_faces, make_intersector
from .ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD, UR5E_HOME_Q
from .ur5e_kinematics import DH_A, DH_D, IKError, inverse_kinematics, pose_vector_to_matrix

__all__ = [
    "ACTOR_ARM",
    "ArmReach",
    "GripperModel",
    "GRIPPERS",
    "get_gripper",
    "GraspSet",
    "finger_points",
    "finger_sweep_blocked",
    "fingertip_min_z",
    "generate_grasps",
    "generate_grasps_at",
    "grasp_frame",
    "inside_mesh",
]


@dataclass(frozen=True)
class GripperModel:
    """A parallel-jaw gripper (lengths in m, forces in N).

    Attributes
    ----------
    name : identifier used in specs.
    min_width, max_width : external grip width range between the pads.
    finger_width : pad extent along the TCP x axis.
    pad_length : pad extent along the approach (z) axis, centred on the TCP.
    finger_thickness : finger extent along the closing (y) axis.
    finger_length : from the pad centre back to the palm along -z.
    palm_width, palm_thickness : palm box across y and along z behind the fingers.
    min_force, max_force : grip force range.
    source : where the numbers come from.
    """

    name: str
    min_width: float
    max_width: float
    finger_width: float
    pad_length: float
    finger_thickness: float
    finger_length: float
    palm_width: float
    palm_thickness: float
    min_force: float
    max_force: float
    source: str = ""

    def __post_init__(self) -> None:
        if not 0 <= self.min_width < self.max_width:
            raise ValueError(
                f"gripper {self.name!r}: need 0 <= min_width < max_width, "
                f"got {self.min_width}, {self.max_width}"
            )
        for k in ("finger_width", "pad_length", "finger_thickness", "finger_length"):
            if not getattr(self, k) > 0:
                raise ValueError(f"gripper {self.name!r}: {k} must be > 0")

    def to_dict(self) -> dict[str, Any]:
        """Plain-type fields."""
        return {k: (float(v) if isinstance(v, float) else v) for k, v in asdict(self).items()}


GRIPPERS: dict[str, GripperModel] = {
    "onrobot_2fg7": GripperModel(
        name="onrobot_2fg7",
        min_width=0.035,
        max_width=0.073,
        finger_width=0.016,
        pad_length=0.020,
        finger_thickness=0.010,
        finger_length=0.050,
        palm_width=0.130,
        palm_thickness=0.030,
        min_force=20.0,
        max_force=140.0,
        source="OnRobot 2FG7 datasheet: stroke 38 mm, external grip 35-73 mm (fingers outward)",
    ),
    "robotiq_2f85": GripperModel(
        name="robotiq_2f85",
        min_width=0.0,
        max_width=0.085,
        finger_width=0.022,
        pad_length=0.037,
        finger_thickness=0.010,
        finger_length=0.060,
        palm_width=0.150,
        palm_thickness=0.040,
        min_force=20.0,
        max_force=235.0,
        source="Robotiq 2F-85 instruction manual, specifications: stroke 85 mm, force 20-235 N",
    ),
}
# The same gripper with its fingers mounted inwards: the 38 mm stroke sits lower.
GRIPPERS["onrobot_2fg7_inward"] = replace(
    GRIPPERS["onrobot_2fg7"],
    name="onrobot_2fg7_inward",
    min_width=0.001,
    max_width=0.039,
    source="OnRobot 2FG7 datasheet: stroke 38 mm, external grip 1-39 mm (fingers inward)",
)


def get_gripper(name: str, **overrides: float) -> GripperModel:
    """A gripper model by name, with optional field overrides (e.g. ``max_width=0.05``)."""
    try:
        g = GRIPPERS[name]
    except KeyError:
        raise ValueError(f"unknown gripper {name!r} (valid: {', '.join(GRIPPERS)})") from None
    bad = set(overrides) - {f for f in GripperModel.__dataclass_fields__ if f != "name"}
    if bad:
        raise ValueError(f"unknown gripper fields {sorted(bad)}")
    return replace(g, **overrides) if overrides else g  # type: ignore[arg-type]


@dataclass(frozen=True)
class GraspSet:
    """Fixed world-frame grasps.

    Attributes
    ----------
    poses : (G, 4, 4) float64 TCP -> world.
    widths : (G,) float64 object width between the contacts, m.
    categories : (G,) int64 category the grasp was generated for (-1: given explicitly).
    """

    poses: NDArray[np.float64]
    widths: NDArray[np.float64]
    categories: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))

    def __post_init__(self) -> None:
        p = np.asarray(self.poses, dtype=np.float64)
        w = np.asarray(self.widths, dtype=np.float64)
        if p.ndim != 3 or p.shape[1:] != (4, 4) or p.shape[0] == 0:
            raise ValueError(f"grasp poses must be (G >= 1, 4, 4), got {p.shape}")
        if w.shape != (p.shape[0],) or np.any(w < 0):
            raise ValueError(f"grasp widths must be (G,) >= 0, got {w.shape}")
        c = np.asarray(self.categories, dtype=np.int64)
        if c.size == 0:
            c = np.full(p.shape[0], -1, dtype=np.int64)
        if c.shape != (p.shape[0],):
            raise ValueError(f"grasp categories must be ({p.shape[0]},), got {c.shape}")
        rot = p[:, :3, :3]
        if not np.allclose(rot @ np.swapaxes(rot, 1, 2), np.eye(3), atol=1e-6):
            raise ValueError("grasp poses must have orthonormal rotations")
        object.__setattr__(self, "poses", p)
        object.__setattr__(self, "widths", w)
        object.__setattr__(self, "categories", c)

    def __len__(self) -> int:
        return int(self.poses.shape[0])


@dataclass(frozen=True)
class ArmReach:
    """The actor arm's reach: can a world-frame grasp be executed (see the module docstring)?

    Attributes
    ----------
    base_xyz : (3,) float, arm base origin in ``world`` (m).
    base_yaw : float, arm base rotation about world z (rad).
    tcp_offset : (6,) float, TCP in ``tool0`` as a UR pose vector (m, axis-angle rad).
    home_q : (6,) float, start configuration and IK seed (rad).
    approach_distance : float, pre-grasp stand-off along the approach axis (m, > 0).
    lift_height : float, lift along world +z after closing (m, > 0).
    ik_max_iter : int, iterations per IK solve (>= 1). The actor's planner allows 200; in
        the lab layout every solvable target converges in under 20, and a failing one runs to
        the limit, so 50 keeps generation fast. It can only err towards "unreachable".
    """

    base_xyz: tuple[float, float, float] = DEFAULT_ACTOR_BASE_IN_WORLD[:3]
    base_yaw: float = DEFAULT_ACTOR_BASE_IN_WORLD[3]
    tcp_offset: tuple[float, ...] = (0.0, 0.0, 0.16, 0.0, 0.0, 0.0)
    home_q: tuple[float, ...] = UR5E_HOME_Q
    approach_distance: float = 0.10
    lift_height: float = 0.15
    ik_max_iter: int = 50

    def __post_init__(self) -> None:
        for name, n in (("base_xyz", 3), ("tcp_offset", 6), ("home_q", 6)):
            a = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise ValueError(f"arm reach: {name} must be {n} finite numbers")
            object.__setattr__(self, name, tuple(float(v) for v in a))
        if not (np.isfinite(self.base_yaw)):
            raise ValueError("arm reach: base_yaw must be finite")
        if not (self.approach_distance > 0 and self.lift_height > 0):
            raise ValueError("arm reach: approach_distance and lift_height must be > 0")
        if int(self.ik_max_iter) < 1:
            raise ValueError("arm reach: ik_max_iter must be >= 1")
        object.__setattr__(self, "ik_max_iter", int(self.ik_max_iter))

    def base_in_world(self) -> NDArray[np.float64]:
        """(4, 4) base -> world."""
        c, s = np.cos(self.base_yaw), np.sin(self.base_yaw)
        t = np.eye(4)
        t[:2, :2] = [[c, -s], [s, c]]
        t[:3, 3] = self.base_xyz
        return t

    def to_dict(self) -> dict[str, Any]:
        """Plain-type fields (for model.yaml)."""
        return {
            "base_xyz": list(self.base_xyz),
            "base_yaw": float(self.base_yaw),
            "tcp_offset": list(self.tcp_offset),
            "home_q": list(self.home_q),
            "approach_distance": float(self.approach_distance),
            "lift_height": float(self.lift_height),
            "ik_max_iter": int(self.ik_max_iter),
        }

    def reachable(self, grasp_poses: ArrayLike) -> NDArray[np.bool_]:
        """(G,) bool: pre-grasp, grasp and lift of each (G, 4, 4) TCP -> world grasp solve.

        IK is a damped least-squares iteration per target (three per grasp), as the actor
        does it: a few ms per reachable grasp, up to ~0.1 s for one that fails to converge.
        Targets beyond an upper bound of the arm's reach are rejected without IK.
        """
        t = np.asarray(grasp_poses, dtype=np.float64).reshape(-1, 4, 4)
        t_base_w = np.linalg.inv(self.base_in_world())
        t_tcp_tool0 = np.linalg.inv(pose_vector_to_matrix(np.asarray(self.tcp_offset)))
        home = np.asarray(self.home_q)
        up_b = t_base_w[:3, :3] @ np.array([0.0, 0.0, 1.0])
        g_all = t_base_w @ t
        pre_all = g_all.copy()
        pre_all[:, :3, 3] -= self.approach_distance * g_all[:, :3, 2]
        lift_all = g_all.copy()
        lift_all[:, :3, 3] += self.lift_height * up_b
        # Cheap rejection first: a flange farther from the shoulder than the sum of the link
        # lengths and offsets (an upper bound of the reach) has no IK solution.
        shoulder = np.array([0.0, 0.0, DH_D[0]])
        flange = np.stack([pre_all, g_all, lift_all]) @ t_tcp_tool0
        dist = np.linalg.norm(flange[..., :3, 3] - shoulder, axis=-1).max(axis=0)
        maybe = dist <= float(np.abs(DH_A).sum() + DH_D[3:].sum())
        out = np.zeros(t.shape[0], dtype=bool)
        for i in np.flatnonzero(maybe):  # one IK chain per grasp (the iteration is sequential)
            g, pre, lift = g_all[i], pre_all[i], lift_all[i]
            try:
                n_it = self.ik_max_iter
                q_pre = inverse_kinematics(pre @ t_tcp_tool0, home, max_iter=n_it)
                inverse_kinematics(g @ t_tcp_tool0, q_pre, max_iter=n_it)
                inverse_kinematics(lift @ t_tcp_tool0, q_pre, max_iter=n_it)
            except IKError:
                continue
            out[i] = True
        return out


#: The actor arm of the lab and the simulation (see the module docstring).
ACTOR_ARM = ArmReach()


def grasp_frame(centre: ArrayLike, closing: ArrayLike, approach: ArrayLike) -> NDArray[np.float64]:
    """TCP poses (..., 4, 4) from centres, closing axes (y) and approach axes (z), world frame.

    ``approach`` is orthogonalised against ``closing``.
    """
    c = np.asarray(centre, dtype=np.float64)
    y = np.asarray(closing, dtype=np.float64)
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    z = np.asarray(approach, dtype=np.float64)
    z = z - np.sum(z * y, axis=-1, keepdims=True) * y
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(y, z)
    t = np.zeros(c.shape[:-1] + (4, 4))
    t[..., :3, 0], t[..., :3, 1], t[..., :3, 2], t[..., :3, 3] = x, y, z, c
    t[..., 3, 3] = 1.0
    return t


def _box_grid(
    centre: NDArray[np.float64], half: NDArray[np.float64], n: int = 3
) -> NDArray[np.float64]:
    """Grid points (n^3, 3) of an axis-aligned box in the TCP frame."""
    lin = np.linspace(-1.0, 1.0, n)
    g = np.stack(np.meshgrid(lin, lin, lin, indexing="ij"), axis=-1).reshape(-1, 3)
    return centre + g * half


def finger_points(gripper: GripperModel, opening: float, n: int = 3) -> NDArray[np.float64]:
    """Sample points (M, 3) of both finger boxes and the palm box, TCP frame, at ``opening``."""
    half_f = np.array(
        [gripper.finger_width / 2, gripper.finger_thickness / 2, gripper.finger_length / 2]
    )
    zc = gripper.pad_length / 2 - gripper.finger_length / 2  # fingertip at +pad_length/2
    yc = opening / 2 + gripper.finger_thickness / 2
    pts = [
        _box_grid(np.array([0.0, -yc, zc]), half_f, n),
        _box_grid(np.array([0.0, yc, zc]), half_f, n),
    ]
    palm_z = gripper.pad_length / 2 - gripper.finger_length - gripper.palm_thickness / 2
    half_p = np.array(
        [gripper.finger_width / 2, gripper.palm_width / 2, gripper.palm_thickness / 2]
    )
    pts.append(_box_grid(np.array([0.0, 0.0, palm_z]), half_p, n))
    return np.concatenate(pts)


def finger_sweep_blocked(
    mesh: trimesh.Trimesh,
    tcp_in_object: ArrayLike,
    gripper: GripperModel,
    openings: ArrayLike,
    sweep: float,
    intersector: Any = None,
) -> NDArray[np.bool_]:
    """Does the open gripper's finger volume, swept along the approach, cross the object?

    For each TCP pose (in the object frame) the edges of both finger boxes (3 x 2 lines per
    finger, along the approach axis) are followed from where the fingers' backs are
    ``sweep`` m before the grasp pose to the fingertips at the grasp pose. A surface crossing
    means the fingers hit the object on the way in or stand in it (e.g. a thin wall or floor
    between the point samples of :func:`finger_points`).

    Parameters
    ----------
    tcp_in_object : (N, 4, 4) float, TCP -> object frame.
    openings : (N,) float, pre-grasp opening (m).
    sweep : float, approach distance checked (m, >= 0; 0: the final pose only).

    Returns
    -------
    (N,) bool, True when blocked.
    """
    t = np.asarray(tcp_in_object, dtype=np.float64).reshape(-1, 4, 4)
    op = np.broadcast_to(np.asarray(openings, dtype=np.float64), (t.shape[0],))
    if sweep < 0:
        raise ValueError(f"sweep must be >= 0, got {sweep}")
    length = gripper.finger_length + float(sweep)
    z0 = gripper.pad_length / 2 - length
    xs = np.array([-0.5, 0.0, 0.5]) * gripper.finger_width * 0.98
    # (N, 12, 3) ray origins in the TCP frame: x grid x (inner, outer face) x (-y, +y finger).
    half = op[:, None] / 2 + np.array([0.0005, gripper.finger_thickness - 0.0005])[None]  # (N, 2)
    yy = np.concatenate([-half, half], axis=1)  # (N, 4)
    grid = np.zeros((t.shape[0], 3, 4, 3))
    grid[..., 0] = xs[None, :, None]
    grid[..., 1] = yy[:, None, :]
    grid[..., 2] = z0
    o_tcp = grid.reshape(t.shape[0], -1, 3)
    o = np.einsum("nij,nrj->nri", t[:, :3, :3], o_tcp) + t[:, None, :3, 3]
    d = np.broadcast_to(t[:, None, :3, 2], o.shape)
    of = np.ascontiguousarray(o.reshape(-1, 3))
    df = np.ascontiguousarray(d.reshape(-1, 3))
    crossed = cast_rays(mesh, of, df, intersector=intersector) <= length
    return np.asarray(crossed.reshape(t.shape[0], -1).any(axis=1))


def _finger_points_batch(
    gripper: GripperModel, openings: NDArray[np.float64], n: int = 3
) -> NDArray[np.float64]:
    """:func:`finger_points` for many openings, (N, M, 3): the points are affine in it."""
    a = finger_points(gripper, 0.0, n)
    b = finger_points(gripper, 1.0, n) - a
    return np.asarray(a[None] + np.asarray(openings, dtype=np.float64)[:, None, None] * b[None])


def _min_z_batch(
    poses: NDArray[np.float64], gripper: GripperModel, openings: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Vectorised :func:`fingertip_min_z` (box corners), (N,)."""
    pts = _finger_points_batch(gripper, openings, n=2)
    z = np.einsum("nj,nmj->nm", poses[:, 2, :3], pts) + poses[:, None, 2, 3]
    return np.asarray(z.min(axis=1))


def fingertip_min_z(
    poses: ArrayLike, gripper: GripperModel, openings: ArrayLike
) -> NDArray[np.float64]:
    """Lowest world z (G,) of the finger and palm boxes of grasps at their openings."""
    t = np.asarray(poses, dtype=np.float64)
    op = np.broadcast_to(np.asarray(openings, dtype=np.float64), (t.shape[0],))
    out = np.empty(t.shape[0])
    for i in range(t.shape[0]):  # G is small; box corners only
        pts = finger_points(gripper, float(op[i]), n=2)
        out[i] = float((pts @ t[i, :3, :3].T + t[i, :3, 3])[:, 2].min())
    return out


def inside_mesh(
    mesh: trimesh.Trimesh, points: NDArray[np.float64], intersector: Any = None
) -> NDArray[np.bool_]:
    """Point-in-mesh test (N,) bool for a watertight mesh, one ray per point.

    A ray from the point along a fixed, irrational direction is cast; the point is inside when
    the first surface it meets faces away from it (the ray exits: normal . direction > 0).
    """
    inter = make_intersector(mesh, "embree") if intersector is None else intersector
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    d = np.array([0.5773502691896258, 0.5773502691896258, 0.5773502691896258])
    d = d + np.array([0.0123, -0.0071, 0.0037])
    d /= np.linalg.norm(d)
    dirs = np.broadcast_to(d, pts.shape)
    tri = np.asarray(inter.intersects_first(pts, np.ascontiguousarray(dirs)), dtype=np.int64)
    hit = tri >= 0
    out = np.zeros(pts.shape[0], dtype=bool)
    out[hit] = mesh.face_normals[tri[hit]] @ d > 0
    return out


def _inside_any(
    mesh: trimesh.Trimesh, points_world: NDArray[np.float64], transforms: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """contains() of (K, M, 3) world points against the mesh at (K, 4, 4) poses -> (K,) any."""
    rot_t = np.swapaxes(transforms[:, :3, :3], 1, 2)
    local = np.einsum("kij,kmj->kmi", rot_t, points_world - transforms[:, None, :3, 3])
    inside = inside_mesh(mesh, local.reshape(-1, 3)).reshape(local.shape[:2])
    return np.asarray(inside.any(axis=1))


def generate_grasps(
    mesh: trimesh.Trimesh,
    category_transforms: ArrayLike,
    poi_xy: ArrayLike,
    gripper: GripperModel,
    *,
    categories: ArrayLike | None = None,
    per_category: int = 2,
    **kwargs: Any,
) -> GraspSet:
    """Antipodal grasps for each category placed at the drop point with yaw 0, in ``world``.

    Parameters
    ----------
    mesh
        Object mesh (m).
    category_transforms
        (C, 4, 4) stable-pose transforms (object -> world at the origin, yaw 0).
    poi_xy
        (2,) drop point in ``world``.
    gripper
        Gripper model (width range, finger boxes).
    categories
        Category indices to generate for (default: all).
    per_category
        Grasps kept per category (best first).
    **kwargs
        Passed to :func:`generate_grasps_at`.
    """
    st = np.asarray(category_transforms, dtype=np.float64)
    poi = np.asarray(poi_xy, dtype=np.float64).reshape(2)
    cats = np.arange(st.shape[0]) if categories is None else np.asarray(categories, np.int64)
    if cats.size and (cats.min() < 0 or cats.max() >= st.shape[0]):
        raise ValueError(f"categories must be in [0, {st.shape[0]})")
    tc = st[cats].copy()
    tc[:, :2, 3] += poi
    return generate_grasps_at(mesh, tc, cats, gripper, per_pose=per_category, **kwargs)


def generate_grasps_at(
    mesh: trimesh.Trimesh,
    object_transforms: ArrayLike,
    labels: ArrayLike,
    gripper: GripperModel,
    *,
    per_pose: int = 2,
    n_samples: int = 400,
    seed: int = 0,
    friction: float = 0.5,
    approach_tilts: ArrayLike = (0.0, np.pi / 4, -np.pi / 4),
    pre_grasp_margin: float = 0.005,
    table_z: float = 0.0,
    table_clearance: float = 0.005,
    min_separation: float = 0.01,
    reach: ArmReach | None = None,
    width_clearance: float | None = None,
    horizontal_candidates: bool = False,
    approach_sweep: float | None = None,
) -> GraspSet:
    """Antipodal grasps for the object at given world poses (e.g. poses of the pose set).

    Parameters
    ----------
    mesh
        Object mesh (m).
    object_transforms
        (K, 4, 4) object -> world poses to generate grasps for.
    labels
        (K,) int category of each pose (stored in :attr:`GraspSet.categories`).
    gripper
        Gripper model.
    per_pose
        Grasps kept per pose (best first).
    n_samples, seed
        Surface samples per pose and the seed of ``numpy.random.default_rng``.
    friction
        Coulomb coefficient mu; friction-cone half angle atan(mu).
    approach_tilts
        Rotations (rad) of the approach about the closing axis away from the most downward one.
    pre_grasp_margin, table_z, table_clearance, min_separation
        See the module docstring (m).
    width_clearance
        Object widths up to ``max_width - 2 * width_clearance`` are kept (m); default
        ``pre_grasp_margin`` (the full pre-opening fits). With a smaller value wide grasps are
        kept and pre-open to ``max_width``.
    horizontal_candidates
        Besides the chord along each sample's inward normal, also try the chord along that
        normal made horizontal in ``world`` (for top-down grasps on curved, e.g. dome-shaped,
        sides, where the inward normal points down into the table and misses the antipodal
        point). Default False (normal chords only).
    approach_sweep
        When given (m), candidates whose fingers cross the object over the last
        ``approach_sweep`` of the approach or at the grasp pose are dropped
        (:func:`finger_sweep_blocked`); ``None`` (default) checks sample points at the grasp
        pose only.
    reach
        When given, candidates the actor arm cannot execute are skipped (the next best one
        is tried); ``None`` (default) keeps the geometric filters only.

    Returns
    -------
    GraspSet

    Raises
    ------
    ValueError
        If no candidate survives the filters (e.g. the object is wider than the gripper).
    """
    transforms = np.asarray(object_transforms, dtype=np.float64)
    labels_arr = np.asarray(labels, dtype=np.int64).reshape(-1)
    if transforms.ndim != 3 or transforms.shape[1:] != (4, 4):
        raise ValueError(f"object_transforms must be (K, 4, 4), got {transforms.shape}")
    if labels_arr.shape != (transforms.shape[0],):
        raise ValueError("labels must have one entry per transform")
    per_category = int(per_pose)
    clear = float(pre_grasp_margin if width_clearance is None else width_clearance)
    if clear < 0:
        raise ValueError(f"width_clearance must be >= 0, got {clear}")
    cos_fc = np.cos(np.arctan(friction))
    tilts = np.asarray(approach_tilts, dtype=np.float64)
    rng = np.random.default_rng(seed)
    inter = make_intersector(mesh, "embree")
    out_t: list[NDArray[np.float64]] = []
    out_w: list[float] = []
    out_c: list[int] = []
    for tc, c in zip(transforms, labels_arr, strict=True):  # a handful of poses
        pts, fidx = trimesh.sample.sample_surface(mesh, int(n_samples), seed=rng.integers(2**31))
        nrm = mesh.face_normals[fidx]
        dirs = -nrm
        if horizontal_candidates:
            # Also close horizontally (in world): the inward normal minus its world-z part.
            up = tc[2, :3]  # world z in the object frame
            dh = dirs - (dirs @ up)[:, None] * up
            dn = np.linalg.norm(dh, axis=1)
            keep = dn > 0.3
            pts = np.concatenate([pts, pts[keep]])
            nrm = np.concatenate([nrm, nrm[keep]])
            dirs = np.concatenate([dirs, dh[keep] / dn[keep, None]])
        eps = 1e-5
        org = pts - eps * nrm
        t, faces = cast_rays_with_faces(mesh, org, dirs, intersector=inter)
        ok = np.isfinite(t)
        if not np.any(ok):
            continue
        p1, n1, line, t, org = pts[ok], nrm[ok], dirs[ok], t[ok], org[ok]
        p2 = org + t[:, None] * line
        n2 = mesh.face_normals[faces[ok]]
        width = np.linalg.norm(p2 - p1, axis=1)
        q_anti = np.minimum(np.sum(-n1 * line, axis=1), np.sum(n2 * line, axis=1))
        good = (
            (q_anti >= cos_fc)
            & (width >= gripper.min_width)
            & (width <= gripper.max_width - 2 * clear)
        )
        if not np.any(good):
            continue
        centre = 0.5 * (p1[good] + p2[good])
        closing = line[good]
        width, q_anti = width[good], q_anti[good]
        # To world.
        centre_w = centre @ tc[:3, :3].T + tc[:3, 3]
        closing_w = closing @ tc[:3, :3].T
        down = np.array([0.0, 0.0, -1.0])
        z0 = down - (closing_w @ down)[:, None] * closing_w
        zn = np.linalg.norm(z0, axis=1)
        has_dir = zn > 0.2  # closing axis not (near) vertical
        if not np.any(has_dir):
            continue
        centre_w, closing_w, width, q_anti = (
            centre_w[has_dir],
            closing_w[has_dir],
            width[has_dir],
            q_anti[has_dir],
        )
        z0 = z0[has_dir] / zn[has_dir, None]
        x0 = np.cross(closing_w, z0)
        # Tilted approaches: z = cos(a) z0 + sin(a) x0 (rotation about the closing axis).
        z = (
            np.cos(tilts)[None, :, None] * z0[:, None, :]
            + np.sin(tilts)[None, :, None] * x0[:, None]
        )
        nt = len(tilts)
        poses = grasp_frame(
            np.repeat(centre_w, nt, 0), np.repeat(closing_w, nt, 0), z.reshape(-1, 3)
        )
        w_rep = np.repeat(width, nt)
        quality = np.repeat(q_anti, nt) + (-poses[:, 2, 2])  # antipodal + verticality
        opening = np.minimum(w_rep + 2 * pre_grasp_margin, gripper.max_width)
        # Filters of every candidate at once (each candidate's outcome is independent).
        lift = table_z + table_clearance - _min_z_batch(poses, gripper, opening)
        back = lift / np.maximum(-poses[:, 2, 2], 1e-9)
        raised = lift > 0
        valid = ~raised | ((poses[:, 2, 2] < 0) & (back <= 0.4 * gripper.pad_length))
        # Back the TCP off along -approach so the contact moves towards the pad's tip end, as
        # long as it stays on the pad (at most 40 % of its length).
        shift = np.where(raised & valid, back, 0.0)
        poses[:, :3, 3] -= shift[:, None] * poses[:, :3, 2]
        fp = _finger_points_batch(gripper, opening)  # (N, M, 3) TCP frame
        fw = np.einsum("nij,nmj->nmi", poses[:, :3, :3], fp) + poses[:, None, :3, 3]
        valid &= ~_inside_any(mesh, fw, np.broadcast_to(tc, (len(poses), 4, 4)))
        if approach_sweep is not None:
            valid &= ~finger_sweep_blocked(
                mesh, np.linalg.inv(tc) @ poses, gripper, opening, approach_sweep, inter
            )
        order = np.argsort(-quality, kind="stable")
        order = order[valid[order]]
        kept: list[int] = []
        for i in order:  # greedy, stops after per_category survivors
            if len(kept) >= per_category:
                break
            dup = any(
                np.linalg.norm(poses[i, :3, 3] - poses[j, :3, 3]) < min_separation
                and abs(poses[i, :3, 1] @ poses[j, :3, 1]) > np.cos(np.pi / 6)
                and poses[i, :3, 2] @ poses[j, :3, 2] > np.cos(np.pi / 6)
                for j in kept
            )
            if dup:
                continue
            if reach is not None and not reach.reachable(poses[i : i + 1])[0]:
                continue
            kept.append(int(i))
        for i in kept:
            out_t.append(poses[i])
            out_w.append(float(w_rep[i]))
            out_c.append(int(c))
    if not out_t:
        raise ValueError(
            f"no antipodal grasp fits gripper {gripper.name!r} "
            f"(width {gripper.min_width}-{gripper.max_width} m) with table clearance"
            + ("" if reach is None else " within the arm's reach")
        )
    return GraspSet(np.stack(out_t), np.asarray(out_w), np.asarray(out_c, dtype=np.int64))
