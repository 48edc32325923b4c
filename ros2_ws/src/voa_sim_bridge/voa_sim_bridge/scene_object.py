"""The graspable object of the MuJoCo scene and its collision geometry.

MuJoCo collides a mesh geom through its convex hull, so by default (``collision="hull"``) the
object is one mesh geom: rays and rendering see the real triangles, contacts see the hull. For
resting poses this is exact (a body rests on its hull; trimesh's stable poses are hull poses
too); for grasps it is an approximation that fills concave regions (a mug's cavity, the
endstop holder's slot), so a finger cannot enter them. With ``collision="coacd"`` (PyPI
``coacd``, tested with 1.0.14) contacts use a convex decomposition (group 3 parts, masses by
hull volume; :func:`convex_decomposition`) and the true mesh becomes visual only.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
import trimesh
from numpy.typing import NDArray

from voa_sim_bridge import DEFAULT_OBJECT_MASS_KG
from voa_sim_bridge.mujoco_base import GROUP_OBJECT, GROUP_ROBOT_COLLISION, mujoco

try:  # optional: only collision="coacd" needs it
    import coacd
except ImportError:  # pragma: no cover - depends on the installation
    coacd = None

__all__ = ["ObjectSpec", "add_object", "convex_decomposition"]


@dataclass(frozen=True)
class ObjectSpec:
    """The graspable object.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Mesh in the object frame, metres. Should be watertight (mass properties).
    mass : float
        kg.
    friction : (3,) float
        MuJoCo sliding, torsional, rolling friction coefficients.
    collision : {"hull", "coacd"}
        Contact geometry (see the module docstring).
    """

    mesh: trimesh.Trimesh
    mass: float = DEFAULT_OBJECT_MASS_KG
    friction: tuple[float, float, float] = (1.0, 0.01, 0.0005)
    collision: Literal["hull", "coacd"] = "hull"
    #: Precomputed convex parts (vertices (n, 3), faces (m, 3)) for ``collision="coacd"``;
    #: computed with :func:`convex_decomposition` when None.
    parts: tuple[tuple[NDArray[np.float64], NDArray[np.int64]], ...] | None = None

    def __post_init__(self) -> None:
        if not self.mass > 0:
            raise ValueError(f"object mass must be positive, got {self.mass}")
        if self.collision not in ("hull", "coacd"):
            raise ValueError(f"collision must be 'hull' or 'coacd', got {self.collision!r}")
        if len(self.mesh.faces) == 0:
            raise ValueError("object mesh has no faces")


def add_object(spec: mujoco.MjSpec, obj: ObjectSpec) -> None:
    """Add the free-jointed body ``object`` (visual mesh, contact hull or convex parts)."""
    mesh = obj.mesh
    body = spec.worldbody.add_body(name="object")
    body.add_freejoint(name="object_free")
    m = spec.add_mesh(name="object_mesh")
    m.uservert = np.asarray(mesh.vertices, dtype=np.float64).reshape(-1).tolist()
    m.userface = np.asarray(mesh.faces, dtype=np.int32).reshape(-1).tolist()
    common = dict(friction=list(obj.friction), condim=4, solref=[0.004, 1.0])
    parts: list[trimesh.Trimesh] = []
    if obj.collision == "coacd":
        raw = obj.parts if obj.parts is not None else convex_decomposition(mesh)
        parts = [trimesh.Trimesh(np.asarray(v), np.asarray(f), process=False) for v, f in raw]
    if not parts:
        body.add_geom(
            name="object_geom",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname="object_mesh",
            mass=obj.mass,
            group=GROUP_OBJECT,
            rgba=[0.85, 0.35, 0.2, 1.0],
            **common,
        )
        return
    body.add_geom(
        name="object_geom",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="object_mesh",
        contype=0,
        conaffinity=0,
        mass=0.0,
        group=GROUP_OBJECT,
        rgba=[0.85, 0.35, 0.2, 1.0],
    )
    vols = np.array([max(p.convex_hull.volume, 1e-12) for p in parts])
    for i, (part, vol) in enumerate(zip(parts, vols, strict=True)):
        pm = spec.add_mesh(name=f"object_part{i}")
        pm.uservert = np.asarray(part.vertices, dtype=np.float64).reshape(-1).tolist()
        pm.userface = np.asarray(part.faces, dtype=np.int32).reshape(-1).tolist()
        body.add_geom(
            name=f"object_part{i}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"object_part{i}",
            mass=obj.mass * vol / vols.sum(),
            group=GROUP_ROBOT_COLLISION,
            **common,
        )


def _coacd_worker(
    vertices: NDArray[np.float64],
    faces: NDArray[np.int64],
    threshold: float,
    max_parts: int,
    seed: int,
    queue: object,
) -> None:
    """Child-process body of :func:`convex_decomposition` (puts the parts on ``queue``)."""
    assert coacd is not None  # checked by the parent before it started this process
    coacd.set_log_level("error")
    res = coacd.run_coacd(
        coacd.Mesh(vertices, faces), threshold=threshold, max_convex_hull=max_parts, seed=seed
    )
    parts = [(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)) for v, f in res]
    queue.put(parts)  # type: ignore[attr-defined]


def convex_decomposition(
    mesh: trimesh.Trimesh,
    *,
    threshold: float = 0.05,
    max_parts: int = 16,
    seed: int = 0,
    timeout: float = 300.0,
) -> tuple[tuple[NDArray[np.float64], NDArray[np.int64]], ...]:
    """Approximate convex decomposition with CoACD (PyPI ``coacd``), in a child process.

    The child process shields the caller from CoACD's native aborts (version 1.0.14 aborts
    with ``std::logic_error`` on some inputs, e.g. the shipped ``spray_flask``). Costs here:
    endstop_holder 0.7 s (3 parts), mug 19 s (16 parts).

    Parameters
    ----------
    threshold : float
        CoACD concavity threshold (smaller: more parts).
    max_parts : int
        Upper bound on the number of convex parts.

    Returns
    -------
    tuple of (vertices (n, 3) float, faces (m, 3) int)

    Raises
    ------
    ValueError
        If ``coacd`` is not installed, or the decomposition crashed or timed out.
    """
    if coacd is None:
        raise ValueError("collision='coacd' needs the PyPI package 'coacd' (pip install coacd)")
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(
        target=_coacd_worker,
        args=(
            np.asarray(mesh.vertices, dtype=np.float64),
            np.asarray(mesh.faces, dtype=np.int64),
            threshold,
            max_parts,
            seed,
            queue,
        ),
        daemon=True,
    )
    proc.start()
    result = None
    deadline = time.monotonic() + timeout
    try:
        # poll: a crashed child never answers, so do not block on the queue alone
        while result is None and time.monotonic() < deadline:
            try:
                result = queue.get(timeout=0.2)
            except Exception:  # queue.Empty
                if not proc.is_alive():
                    try:
                        result = queue.get(timeout=0.5)  # answered just before exiting
                    except Exception:
                        break
    finally:
        if result is not None:
            proc.join(5.0)
        if proc.is_alive():
            proc.kill()
        proc.join()
        queue.close()
    if result is None:
        timed_out = time.monotonic() >= deadline
        why = f"timed out after {timeout} s" if timed_out else f"exit code {proc.exitcode}"
        raise ValueError(f"CoACD decomposition failed ({why}); use collision='hull'")
    if not result:
        raise ValueError("CoACD returned no parts")
    return tuple(result)
