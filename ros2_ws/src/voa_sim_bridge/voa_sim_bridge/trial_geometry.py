"""Geometric certainty tests of the grasp trials: when the outcome is decided without physics.

Both tests below prove that the gripper can never touch the object again (or at all), so the
object stays where it rests and the attempt fails (a success needs the object lifted by
``success_lift`` between both pads). They are conservative: "separated" is only answered when
a separating axis with a margin exists; anything else is "not certain" and the simulation goes
on.

* :func:`separated` - separating-axis test between the convex hulls of two point sets along
  given axes, with a margin (m). Testing a subset of the full SAT axis set can only miss a
  separation, never invent one.
* :class:`GeomPoints` - vertices of a set of MuJoCo geoms in their geom frames (boxes: the 8
  corners; meshes: the mesh vertices, whose hull MuJoCo collides; other primitives: the corners
  of a box containing them) and their hull face normals, so the world vertices at the current
  state are one matrix product.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import NDArray

from voa_sim_bridge.mujoco_base import mujoco

__all__ = ["GeomPoints", "separated", "separation_gap", "candidate_axes", "cross_all"]

_CORNERS = np.array(
    [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64
)


#: Largest number of edge-edge cross products tested (a many-faced hull would cost more than
#: the physics steps the test can save).
_MAX_EDGE_PAIRS = 600


def separated(
    a: NDArray[np.float64], b: NDArray[np.float64], axes: NDArray[np.float64], margin: float
) -> bool:
    """Whether conv(a) and conv(b) are at least ``margin`` apart along one of ``axes``.

    Parameters
    ----------
    a : (Na, 3) float
        Points (m, world).
    b : (Nb, 3) float
    axes : (K, 3) float
        Unit axes to test.
    margin : float
        Required gap (m).
    """
    pa = a @ axes.T
    pb = b @ axes.T
    gap = np.maximum(pb.min(axis=0) - pa.max(axis=0), pa.min(axis=0) - pb.max(axis=0))
    return bool(np.any(gap > margin))


def separation_gap(
    a: NDArray[np.float64], b: NDArray[np.float64], axes: NDArray[np.float64]
) -> float:
    """The largest gap (m) between conv(a) and conv(b) along ``axes`` (negative: overlap along
    every axis, by at least that much). See :func:`separated` for the shapes."""
    pa = a @ axes.T
    pb = b @ axes.T
    gap = np.maximum(pb.min(axis=0) - pa.max(axis=0), pa.min(axis=0) - pb.max(axis=0))
    return float(np.max(gap))


def cross_all(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """(na * nb, 3) cross products of every row of ``a`` (na, 3) with every row of ``b``
    (nb, 3) (``numpy.cross`` costs ~50 us of overhead per call, this a few)."""
    ax, ay, az = a[:, 0, None], a[:, 1, None], a[:, 2, None]
    bx, by, bz = b[None, :, 0], b[None, :, 1], b[None, :, 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1).reshape(
        -1, 3
    )


def candidate_axes(
    edges_a: NDArray[np.float64],
    edges_b: NDArray[np.float64],
    extra: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """SAT axes of two convex sets: world axes, cross products of every edge direction of one
    with every edge direction of the other, and ``extra`` (the face normals of both).

    Parameters
    ----------
    edges_a, edges_b : (ea, 3), (eb, 3) float
        Edge directions (world). With the face normals of both in ``extra`` this is the full
        axis set of two polytopes, so "separated" is then exact up to the margin.

    Returns
    -------
    (K, 3) float
        Unit axes (near-zero cross products dropped).
    """
    ea = np.asarray(edges_a, dtype=np.float64).reshape(-1, 3)
    eb = np.asarray(edges_b, dtype=np.float64).reshape(-1, 3)
    parts = [np.eye(3)]
    if len(ea) * len(eb) <= _MAX_EDGE_PAIRS:  # else a subset: still valid, only weaker
        parts.append(cross_all(ea, eb))
    if extra is not None and len(extra):
        parts.append(np.asarray(extra, dtype=np.float64).reshape(-1, 3))
    allax = np.concatenate(parts, axis=0)
    n = np.linalg.norm(allax, axis=1)
    keep = n > 1e-6
    return allax[keep] / n[keep, None]


@dataclass
class GeomPoints:
    """Local vertices (geom frames) and hull normals of some geoms of a compiled model.

    Attributes
    ----------
    geoms : (n,) int
        Geom ids.
    local : list of (k_i, 3) float
        Vertices of geom i in its own frame (m).
    normals : list of (f_i, 3) float
        Unit face normals of the hull of ``local[i]`` (geom frame).
    edges : list of (e_i, 3) float
        Unit edge directions of that hull (geom frame), for the edge-edge axes of the SAT.
    """

    geoms: NDArray[np.int64]
    local: list[NDArray[np.float64]]
    normals: list[NDArray[np.float64]]
    edges: list[NDArray[np.float64]]

    @classmethod
    def of(cls, model: mujoco.MjModel, geoms: NDArray[np.int64], boxed: bool = False) -> GeomPoints:
        """From the compiled model; ``boxed``: replace each mesh by the box containing it
        (a superset, so separation stays proven)."""
        local: list[NDArray[np.float64]] = []
        normals: list[NDArray[np.float64]] = []
        edges: list[NDArray[np.float64]] = []
        for gid in np.asarray(geoms, dtype=np.int64):
            gtype = int(model.geom_type[gid])
            size = np.asarray(model.geom_size[gid], dtype=np.float64)
            if gtype == int(mujoco.mjtGeom.mjGEOM_MESH):
                mid = int(model.geom_dataid[gid])
                adr, num = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
                v = np.array(model.mesh_vert[adr : adr + num], dtype=np.float64)
                if boxed and len(v) > 8:
                    # the box containing the mesh in its geom frame (MuJoCo's mesh frame is
                    # its inertia frame, so this box is tight): few axes, fast tests
                    lo, hi = v.min(axis=0), v.max(axis=0)
                    v = (lo + hi) / 2 + _CORNERS * ((hi - lo) / 2)[None, :]
            else:
                if gtype == int(mujoco.mjtGeom.mjGEOM_BOX):
                    half = size
                elif gtype == int(mujoco.mjtGeom.mjGEOM_SPHERE):
                    half = np.full(3, size[0])
                elif gtype == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
                    half = np.array([size[0], size[0], size[1] + size[0]])
                elif gtype == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
                    half = np.array([size[0], size[0], size[1]])
                elif gtype == int(mujoco.mjtGeom.mjGEOM_ELLIPSOID):
                    half = size
                else:  # planes, height fields: cannot be bounded, never call them separated
                    half = np.full(3, 1e3)
                v = _CORNERS * half[None, :]
            local.append(v)
            try:
                hull = trimesh.convex.convex_hull(v)
                nrm = np.unique(np.round(hull.face_normals, 6), axis=0)
                e = hull.vertices[hull.edges_unique[:, 1]] - hull.vertices[hull.edges_unique[:, 0]]
                e = e / np.linalg.norm(e, axis=1, keepdims=True)
                # one direction per line: sign-normalise, then drop duplicates
                e = (
                    e
                    * np.where(e[:, [np.argmax(np.abs(r)) for r in e]].diagonal() < 0, -1, 1)[
                        :, None
                    ]
                )
                edg = np.unique(np.round(e, 5), axis=0)
            except Exception:  # degenerate (flat) vertex sets: the box axes still apply
                nrm = np.eye(3)
                edg = np.eye(3)
            normals.append(np.asarray(nrm, dtype=np.float64))
            edges.append(np.asarray(edg, dtype=np.float64))
        return cls(np.asarray(geoms, dtype=np.int64), local, normals, edges)

    def world(self, data: mujoco.MjData, i: int) -> tuple[NDArray[np.float64], NDArray]:
        """(k, 3) world vertices and (3, 3) rotation of geom ``i`` at ``data``'s kinematics."""
        gid = self.geoms[i]
        rot = data.geom_xmat[gid].reshape(3, 3)
        return self.local[i] @ rot.T + data.geom_xpos[gid], rot

    def in_frame(
        self, data: mujoco.MjData, i: int, t_frame_world: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """(k, 3) vertices of geom ``i`` in a frame given by its (4, 4) ``frame <- world``."""
        w, _ = self.world(data, i)
        return w @ t_frame_world[:3, :3].T + t_frame_world[:3, 3]
