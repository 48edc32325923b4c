"""``voa prepare`` spec files: YAML loading and validation with field-named errors.

Schema (all lengths in metres, angles in radians, frames ``world`` = table surface, z up)::

    object:                      # exactly one of builtin / mesh
      builtin: mug               # mug | marker | spray_flask | mouse | endstop_holder
      mesh: path/to/part.stl     # relative to the spec file; obj, stl, ply, glb, gltf, off
      scale: 0.001               # file units -> m (mesh only; default 1)
      id: my_part                # object id (default: builtin name or the file stem)
    table_z: 0.0                 # table height in world
    drop_point: [0.5, 0.0]       # point of interest (x, y); its z is table_z
    stable_poses:                # all optional
      threshold: 0.0             # trimesh threshold
      min_probability: 0.0       # drop rarer categories
      merge_angle: 0.349         # rad, near-duplicate merging
      probabilities: [...]       # measured P(c), overrides the computed ones
      transforms: [[4 x 4], ...] # user-given categories (object -> world resting at the
                                 # origin; re-seated on z = 0 with the COM above the origin)
    gripper:
      name: robotiq_2f85         # onrobot_2fg7 | onrobot_2fg7_inward | robotiq_2f85
      max_width: 0.08            # optional overrides of any GripperModel field
    pose_set:
      mode: sampled              # sampled | explicit
      n: 256                     # sampled only: size and seed
      seed: 0
      mu_yaw: 0.0                # drop-prior parameters: mode sampled, or explicit with
      kappa: 0.001               #   prior: drop (an error with any other pose-set kind)
      cov_xy: 1.0e-4             # m^2: a number (isotropic) or a 2 x 2 matrix; default 1e-4
      poses: [{category: 0, yaw: 0.0, x: 0.5, y: 0.0}]   # explicit only (weight: given only)
      prior: uniform             # explicit only: uniform | given | drop
    grasps:
      mode: generated            # generated | explicit
      at: pose_set               # generated: pose_set (first n_poses poses) | categories
                                 # (first n_poses categories, yaw 0) | category_yaw (every
                                 # category x a yaw grid, at the drop point)
      n_poses: 8
      per_pose: 1                # grasps kept per generation pose
      n_yaw: 8                   # category_yaw: yaws per category, evenly spaced over
      yaw_span: 6.283185307179586  # yaw_span (rad) centred on pose_set.mu_yaw
      approach_tilts: [0.0, 0.785, -0.785]   # rad about the closing axis
      seed: 0
      friction: 0.5
      n_samples: 400
      table_clearance: 0.005
      pre_grasp_margin: 0.005    # m per side: the pre-grasp opening is width + 2 margin
      width_clearance: 0.005     # m: keep widths <= max_width - 2 clearance (default margin)
      horizontal_candidates: false   # also try chords made horizontal in world
      approach_sweep: 0.10       # m: fingers must not cross the object on the way in (optional)
      reachability:              # optional: drop grasps the actor UR5e cannot execute
        base_xyz: [0.0, -0.45, 0.0]          # (voa_core.grasps.ArmReach; {} = these defaults,
        base_yaw: 1.5707963267948966         #  false / absent = no reachability filter)
        tcp_offset: [0, 0, 0.16, 0, 0, 0]    # TCP in tool0, UR pose vector
        home_q: [0, -1.5708, 1.5708, -1.5708, -1.5708, 0]
        approach_distance: 0.10
        lift_height: 0.15
        ik_max_iter: 50          # per solve (the actor allows 200; solvable ones need < 20)
      list:                      # explicit: TCP pose (position + rotation or axes) + width
        - {position: [x, y, z], approach: [0, 0, -1], closing: [0, 1, 0], width: 0.03}
    grasp_scores:
      provider: analytic         # analytic | table | (registered providers)
      params: {sigma_xy: 0.01, n_samples: 16, seed: 0}
    sensor:
      type: lidar                # lidar | depth
      # lidar:
      ring: {distance: 0.4, height: 0.02, n: 16, start_angle: 0.0}
      range_min: 0.12
      range_max: 3.5
      n_beams: 360
      engine: embree             # embree | plain
      # depth:
      intrinsics: {fx: .., fy: .., cx: .., cy: .., width: .., height: ..}
                                 # or {preset: realsense_1280x720, scale: 0.125}
      arm: {base_xyz: [x, y, z], base_yaw: 0.0, camera_offset: [4 x 4], k: 6,
            n_samples: 20000, seed: 0, d_max: 1.0, d_min: 0.2, r_ref: null,
            min_clearance: 0.05}
      backend: raycast           # raycast | pyrender
      downsample: 2              # similarity is computed on images reduced by this factor
    similarity:                  # update functions to precompute (must fit the sensor):
                                 # tau1-tau6 (similarity.names(), the default) or a
                                 # calibrated likelihood (likelihood_names()) with its params
      - lidar_equivalence
      - {name: lidar_gaussian, params: {sigma: 1.0}}

Shipped specs (``voa_core/specs/<object>_<sensor>.yaml``) are set up the way a lab would run
the experiment, so that sensing matters (``bench/spec_quality.py`` prints E0, E* and VOA): a
low drop (von Mises kappa 3, 5 mm position std), facet-artefact categories dropped
(``min_probability``), grasps over every category x a yaw grid (``at: category_yaw``) that
the actor's UR5e can execute (``reachability``) and whose fingers do not run into the object
on the approach (``approach_sweep``), and analytic scores with the same pre-opening, friction
(1.0, as in the MuJoCo trials) and approach check, under 5 mm / 0.05 rad execution noise.
Each YAML's comments give the reasons.

Errors are :class:`SpecError` (a ``ValueError``) whose message starts with the dotted field
path, e.g. ``sensor.type: unknown sensor 'sonar' (valid: lidar, depth)``. Unknown fields are
errors too (typos do not pass silently).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from . import similarity as _similarity
from .depth_image import CameraIntrinsics
from .grasps import GRIPPERS, ArmReach, GripperModel, get_gripper
from .objects import BUILTIN_OBJECTS
from .poses import AUTHORS_KAPPA, DEFAULT_COV_XY
from .sensor_configs import REALSENSE_D4XX_1280x720

__all__ = ["SpecError", "Spec", "load_spec", "parse_spec", "SENSOR_TYPES", "shipped_spec_path"]

SENSOR_TYPES = ("lidar", "depth")
_TOP = (
    "object",
    "table_z",
    "drop_point",
    "stable_poses",
    "gripper",
    "pose_set",
    "grasps",
    "grasp_scores",
    "sensor",
    "similarity",
)


class SpecError(ValueError):
    """An invalid spec; the message starts with the offending field's dotted path."""


def shipped_spec_path(name: str) -> Path:
    """Path of a spec shipped in ``voa_core/specs`` (``'mug_lidar'`` or ``'mug_lidar.yaml'``)."""
    stem = name[:-5] if name.endswith(".yaml") else name
    p = Path(__file__).parent / "specs" / f"{stem}.yaml"
    if not p.is_file():
        have = sorted(q.stem for q in (Path(__file__).parent / "specs").glob("*.yaml"))
        raise SpecError(f"spec: no shipped spec {stem!r} (shipped: {', '.join(have)})")
    return p


def _map(v: Any, path: str, allowed: tuple[str, ...] | None = None) -> dict[str, Any]:
    if v is None:
        v = {}
    if not isinstance(v, Mapping):
        raise SpecError(f"{path}: expected a mapping, got {type(v).__name__}")
    if allowed is not None:
        for k in v:
            if k not in allowed:
                raise SpecError(f"{path}.{k}: unknown field (valid: {', '.join(allowed)})")
    return dict(v)


def _num(
    d: Mapping[str, Any],
    key: str,
    path: str,
    default: float | None = None,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
) -> float:
    if key not in d or d[key] is None:
        if default is None:
            raise SpecError(f"{path}.{key}: missing")
        return float(default)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SpecError(f"{path}.{key}: expected a number, got {v!r}")
    v = float(v)
    if not np.isfinite(v):
        raise SpecError(f"{path}.{key}: must be finite, got {v}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise SpecError(f"{path}.{key}: must be {'>' if lo_open else '>='} {lo}, got {v}")
    if hi is not None and v > hi:
        raise SpecError(f"{path}.{key}: must be <= {hi}, got {v}")
    return v


def _int(d: Mapping[str, Any], key: str, path: str, default: int | None = None, lo: int = 0) -> int:
    if key not in d or d[key] is None:
        if default is None:
            raise SpecError(f"{path}.{key}: missing")
        return int(default)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise SpecError(f"{path}.{key}: expected an integer, got {v!r}")
    if v < lo:
        raise SpecError(f"{path}.{key}: must be >= {lo}, got {v}")
    return int(v)


def _choice(
    d: Mapping[str, Any],
    key: str,
    path: str,
    valid: tuple[str, ...],
    default: str | None,
    what: str,
) -> str:
    v = d.get(key, default)
    if v is None:
        raise SpecError(f"{path}.{key}: missing (valid: {', '.join(valid)})")
    if v not in valid:
        raise SpecError(f"{path}.{key}: unknown {what} {v!r} (valid: {', '.join(valid)})")
    return str(v)


def _array(v: Any, path: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise SpecError(f"{path}: expected numbers of shape {shape}, got {v!r}") from None
    if a.shape != shape:
        raise SpecError(f"{path}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise SpecError(f"{path}: values must be finite")
    return a


@dataclass
class Spec:
    """A validated spec (plain types, defaults filled in).

    ``data`` is the normalised mapping (what model.yaml records); the other attributes are the
    parsed pieces the pipeline uses.
    """

    data: dict[str, Any]
    object_id: str
    mesh_path: Path | None
    mesh_scale: float
    table_z: float
    drop_point: np.ndarray  # (2,)
    gripper: GripperModel
    sensor_type: str
    intrinsics: CameraIntrinsics | None = None
    source: Path | None = None
    similarity: list[tuple[str, dict[str, Any]]] = field(default_factory=list)


def _object(v: Any, base: Path | None) -> tuple[dict[str, Any], str, Path | None, float]:
    d = _map(v, "object", ("builtin", "mesh", "scale", "id"))
    if ("builtin" in d) == ("mesh" in d):
        raise SpecError("object: give exactly one of 'builtin' or 'mesh'")
    if "builtin" in d:
        b = d["builtin"]
        if b not in BUILTIN_OBJECTS:
            raise SpecError(
                f"object.builtin: unknown object {b!r} (valid: {', '.join(BUILTIN_OBJECTS)})"
            )
        if "scale" in d:
            raise SpecError("object.scale: only applies to 'mesh'")
        oid = str(d.get("id", b))
        return {"builtin": b, "id": oid}, oid, None, 1.0
    m = d["mesh"]
    if not isinstance(m, str) or not m:
        raise SpecError(f"object.mesh: expected a file path, got {m!r}")
    p = Path(m)
    if not p.is_absolute() and base is not None:
        p = base / p
    if not p.is_file():
        raise SpecError(f"object.mesh: mesh file {str(p)!r} does not exist")
    scale = _num(d, "scale", "object", 1.0, lo=0.0, lo_open=True)
    oid = str(d.get("id", p.stem))
    return {"mesh": str(p), "scale": scale, "id": oid}, oid, p, scale


def _gripper(v: Any) -> tuple[dict[str, Any], GripperModel]:
    fields = tuple(f for f in GripperModel.__dataclass_fields__ if f not in ("name", "source"))
    d = _map(v, "gripper", ("name",) + fields)
    name = _choice(d, "name", "gripper", tuple(GRIPPERS), None, "gripper")
    over = {k: _num(d, k, "gripper", lo=0.0) for k in fields if k in d}
    base = GRIPPERS[name]
    lo = over.get("min_width", base.min_width)
    hi = over.get("max_width", base.max_width)
    if hi <= 0:
        raise SpecError(f"gripper.max_width: must be > 0, got {hi}")
    if lo >= hi:
        raise SpecError(f"gripper.min_width: impossible width range {lo} >= max_width {hi} m")
    if hi > 0.5:
        raise SpecError(f"gripper.max_width: {hi} m is not a parallel-jaw gripper stroke (> 0.5 m)")
    try:
        g = get_gripper(name, **over)
    except ValueError as exc:
        raise SpecError(f"gripper: {exc}") from exc
    return {"name": name, **over}, g


def _cov(v: Any, path: str) -> list[list[float]]:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        if not v > 0:
            raise SpecError(f"{path}: variance must be > 0, got {v}")
        return (float(v) * np.eye(2)).tolist()
    a = _array(v, path, (2, 2))
    if not np.allclose(a, a.T) or np.any(np.linalg.eigvalsh(a) <= 0):
        raise SpecError(f"{path}: must be symmetric positive definite")
    return a.tolist()


_PRIOR_KEYS = ("mu_yaw", "kappa", "cov_xy")


def _pose_set(v: Any) -> dict[str, Any]:
    """Normalised ``pose_set``. Every key must apply to the chosen kind (a key that would be
    ignored is an error): ``n``, ``seed`` only for ``sampled``; ``poses``, ``prior`` only for
    ``explicit``; the drop-prior parameters for ``sampled`` and ``explicit`` with
    ``prior: drop``; a pose's ``weight`` only with ``prior: given``."""
    p = "pose_set"
    d = _map(v, p, ("mode", "n", "seed", "poses", "prior") + _PRIOR_KEYS)
    mode = _choice(d, "mode", p, ("sampled", "explicit"), "sampled", "pose set mode")
    out: dict[str, Any] = {"mode": mode}
    if mode == "sampled":
        for k in ("poses", "prior"):
            if k in d:
                raise SpecError(f"{p}.{k}: only for mode 'explicit'")
        out["n"] = _int(d, "n", p, None, lo=1)
        out["seed"] = _int(d, "seed", p, 0)
        uses_prior = True
    else:
        for k in ("n", "seed"):
            if k in d:
                raise SpecError(f"{p}.{k}: only for mode 'sampled'")
        prior = _choice(d, "prior", p, ("uniform", "given", "drop"), "uniform", "prior")
        poses = d.get("poses")
        if not isinstance(poses, list) or not poses:
            raise SpecError(f"{p}.poses: expected a non-empty list of {{category, yaw, x, y}}")
        for i, q in enumerate(poses):
            qm = _map(q, f"{p}.poses[{i}]", ("category", "yaw", "x", "y", "weight"))
            _int(qm, "category", f"{p}.poses[{i}]")
            for k in ("yaw", "x", "y"):
                _num(qm, k, f"{p}.poses[{i}]")
            if "weight" in qm:
                if prior != "given":
                    raise SpecError(
                        f"{p}.poses[{i}].weight: only for prior 'given' (prior is {prior!r})"
                    )
                _num(qm, "weight", f"{p}.poses[{i}]", lo=0.0)
        out["poses"] = [dict(q) for q in poses]
        out["prior"] = prior
        uses_prior = prior == "drop"
        if not uses_prior:
            for k in _PRIOR_KEYS:
                if k in d:
                    raise SpecError(
                        f"{p}.{k}: only for mode 'sampled' or prior 'drop' (prior is {prior!r})"
                    )
    if uses_prior:
        out["mu_yaw"] = _num(d, "mu_yaw", p, 0.0)
        out["kappa"] = _num(d, "kappa", p, AUTHORS_KAPPA, lo=0.0)
        out["cov_xy"] = _cov(d.get("cov_xy", float(DEFAULT_COV_XY[0, 0])), f"{p}.cov_xy")
    return out


def _reachability(v: Any, path: str) -> dict[str, Any] | None:
    """Normalised ``grasps.reachability`` (None: no filter); defaults from ArmReach."""
    if v is None or v is False:
        return None
    if v is True:
        v = {}
    fields = (
        "base_xyz",
        "base_yaw",
        "tcp_offset",
        "home_q",
        "approach_distance",
        "lift_height",
        "ik_max_iter",
    )
    d = _map(v, path, fields)
    dflt = ArmReach()
    try:
        reach = ArmReach(
            base_xyz=tuple(_array(d.get("base_xyz", dflt.base_xyz), f"{path}.base_xyz", (3,))),
            base_yaw=_num(d, "base_yaw", path, dflt.base_yaw),
            tcp_offset=tuple(
                _array(d.get("tcp_offset", dflt.tcp_offset), f"{path}.tcp_offset", (6,))
            ),
            home_q=tuple(_array(d.get("home_q", dflt.home_q), f"{path}.home_q", (6,))),
            approach_distance=_num(
                d, "approach_distance", path, dflt.approach_distance, lo=0.0, lo_open=True
            ),
            lift_height=_num(d, "lift_height", path, dflt.lift_height, lo=0.0, lo_open=True),
            ik_max_iter=_int(d, "ik_max_iter", path, dflt.ik_max_iter, lo=1),
        )
    except ValueError as exc:
        if isinstance(exc, SpecError):
            raise
        raise SpecError(f"{path}: {exc}") from exc
    return reach.to_dict()


def _grasps(v: Any, gripper: GripperModel) -> dict[str, Any]:
    p = "grasps"
    keys = (
        "mode",
        "at",
        "n_poses",
        "per_pose",
        "seed",
        "friction",
        "n_samples",
        "table_clearance",
        "pre_grasp_margin",
        "n_yaw",
        "yaw_span",
        "width_clearance",
        "horizontal_candidates",
        "approach_sweep",
        "approach_tilts",
        "reachability",
        "list",
    )
    d = _map(v, p, keys)
    mode = _choice(d, "mode", p, ("generated", "explicit"), "generated", "grasp mode")
    out: dict[str, Any] = {"mode": mode}
    if mode == "generated":
        out["at"] = _choice(
            d, "at", p, ("pose_set", "categories", "category_yaw"), "pose_set", "location"
        )
        out["n_poses"] = _int(d, "n_poses", p, 8, lo=1)
        out["per_pose"] = _int(d, "per_pose", p, 1, lo=1)
        if out["at"] == "category_yaw":
            out["n_yaw"] = _int(d, "n_yaw", p, 8, lo=1)
            out["yaw_span"] = _num(d, "yaw_span", p, 2 * np.pi, lo=0.0, hi=2 * np.pi)
        else:
            for k in ("n_yaw", "yaw_span"):
                if k in d:
                    raise SpecError(f"{p}.{k}: only for at: category_yaw")
        if "approach_tilts" in d:
            t = d["approach_tilts"]
            if not isinstance(t, list) or not t:
                raise SpecError(f"{p}.approach_tilts: expected a non-empty list of angles (rad)")
            ta = _array(t, f"{p}.approach_tilts", (len(t),))
            if np.any(np.abs(ta) >= np.pi / 2):
                raise SpecError(f"{p}.approach_tilts: tilts must be within (-pi/2, pi/2)")
            out["approach_tilts"] = ta.tolist()
        reach = _reachability(d.get("reachability"), f"{p}.reachability")
        if reach is not None:
            out["reachability"] = reach
        out["seed"] = _int(d, "seed", p, 0)
        out["friction"] = _num(d, "friction", p, 0.5, lo=0.0, lo_open=True)
        out["n_samples"] = _int(d, "n_samples", p, 400, lo=1)
        out["table_clearance"] = _num(d, "table_clearance", p, 0.005, lo=0.0)
        out["pre_grasp_margin"] = _num(d, "pre_grasp_margin", p, 0.005, lo=0.0)
        hc = d.get("horizontal_candidates", False)
        if not isinstance(hc, bool):
            raise SpecError(f"{p}.horizontal_candidates: expected true or false, got {hc!r}")
        if hc:
            out["horizontal_candidates"] = True
        if "approach_sweep" in d:
            out["approach_sweep"] = _num(d, "approach_sweep", p, lo=0.0)
        if "width_clearance" in d:
            out["width_clearance"] = _num(d, "width_clearance", p, lo=0.0)
            if 2 * out["width_clearance"] >= gripper.max_width:
                raise SpecError(f"{p}.width_clearance: leaves no width for the gripper")
        return out
    lst = d.get("list")
    if not isinstance(lst, list) or not lst:
        raise SpecError(f"{p}.list: expected a non-empty list of grasps")
    norm = []
    for i, g in enumerate(lst):
        q = f"{p}.list[{i}]"
        gm = _map(g, q, ("position", "rotation", "approach", "closing", "width"))
        pos = _array(gm.get("position"), f"{q}.position", (3,))
        w = _num(gm, "width", q, lo=0.0)
        if not gripper.min_width <= w <= gripper.max_width:
            raise SpecError(
                f"{q}.width: {w} m is outside the gripper's range "
                f"[{gripper.min_width}, {gripper.max_width}] m ({gripper.name})"
            )
        item: dict[str, Any] = {"position": pos.tolist(), "width": w}
        if "rotation" in gm:
            r = _array(gm["rotation"], f"{q}.rotation", (3, 3))
            if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
                raise SpecError(f"{q}.rotation: not a rotation matrix")
            item["rotation"] = r.tolist()
        else:
            a = _array(gm.get("approach"), f"{q}.approach", (3,))
            c = _array(gm.get("closing"), f"{q}.closing", (3,))
            if np.linalg.norm(np.cross(a, c)) < 1e-6 * np.linalg.norm(a) * np.linalg.norm(c):
                raise SpecError(f"{q}.approach: parallel to closing (or zero)")
            item["approach"], item["closing"] = a.tolist(), c.tolist()
        norm.append(item)
    out["list"] = norm
    return out


def _scores(v: Any, base: Path | None) -> dict[str, Any]:
    from .grasp_scores import provider_names

    d = _map(v, "grasp_scores", ("provider", "params"))
    valid = tuple(provider_names())
    name = _choice(d, "provider", "grasp_scores", valid, "analytic", "provider")
    params = _map(d.get("params"), "grasp_scores.params")
    if name == "table" and isinstance(params.get("path"), str) and base is not None:
        pth = Path(params["path"])
        params["path"] = str(pth if pth.is_absolute() else base / pth)
        if not Path(params["path"]).is_file():
            raise SpecError(f"grasp_scores.params.path: file {params['path']!r} does not exist")
    return {"provider": name, "params": params}


def _intrinsics(v: Any) -> tuple[dict[str, Any], CameraIntrinsics]:
    p = "sensor.intrinsics"
    d = _map(v, p, ("preset", "scale", "fx", "fy", "cx", "cy", "width", "height"))
    if "preset" in d:
        if d["preset"] != "realsense_1280x720":
            raise SpecError(
                f"{p}.preset: unknown preset {d['preset']!r} (valid: realsense_1280x720)"
            )
        intr = REALSENSE_D4XX_1280x720.scaled(_num(d, "scale", p, 1.0, lo=0.0, lo_open=True))
    else:
        try:
            intr = CameraIntrinsics(
                fx=_num(d, "fx", p, lo=0.0, lo_open=True),
                fy=_num(d, "fy", p, lo=0.0, lo_open=True),
                cx=_num(d, "cx", p),
                cy=_num(d, "cy", p),
                width=_int(d, "width", p, lo=1),
                height=_int(d, "height", p, lo=1),
            )
        except ValueError as exc:
            if isinstance(exc, SpecError):
                raise
            raise SpecError(f"{p}: {exc}") from exc
    if intr.width * intr.height > 1280 * 960:
        raise SpecError(f"{p}: {intr.width} x {intr.height} is too large for precomputation")
    return intr.to_dict(), intr


def _sensor(v: Any) -> tuple[dict[str, Any], CameraIntrinsics | None]:
    p = "sensor"
    d = _map(v, p)
    st = _choice(d, "type", p, SENSOR_TYPES, None, "sensor")
    if st == "lidar":
        _map(d, p, ("type", "ring", "range_min", "range_max", "n_beams", "engine", "table"))
        ring = _map(d.get("ring"), f"{p}.ring", ("distance", "height", "n", "start_angle"))
        out: dict[str, Any] = {
            "type": st,
            "ring": {
                "distance": _num(ring, "distance", f"{p}.ring", 0.4, lo=0.0, lo_open=True),
                "height": _num(ring, "height", f"{p}.ring", 0.02),
                "n": _int(ring, "n", f"{p}.ring", 4, lo=1),
                "start_angle": _num(ring, "start_angle", f"{p}.ring", 0.0),
            },
            "range_min": _num(d, "range_min", p, 0.12, lo=0.0),
            "range_max": _num(d, "range_max", p, 3.5, lo=0.0, lo_open=True),
            "n_beams": _int(d, "n_beams", p, 360, lo=1),
            "engine": _choice(d, "engine", p, ("embree", "plain"), "embree", "ray engine"),
            "table": bool(d.get("table", False)),
        }
        if out["range_min"] >= out["range_max"]:
            raise SpecError(f"{p}.range_min: must be < range_max")
        if out["ring"]["distance"] < out["range_min"]:
            raise SpecError(f"{p}.ring.distance: closer than range_min, the object is unseen")
        return out, None
    _map(d, p, ("type", "intrinsics", "arm", "backend", "downsample"))
    intr_d, intr = _intrinsics(d.get("intrinsics"))
    arm = _map(
        d.get("arm"),
        f"{p}.arm",
        (
            "base_xyz",
            "base_yaw",
            "camera_offset",
            "k",
            "n_samples",
            "seed",
            "d_max",
            "d_min",
            "r_ref",
            "min_clearance",
        ),
    )
    from .sensor_configs import DEFAULT_CAMERA_OFFSET

    q = f"{p}.arm"
    arm_out = {
        "base_xyz": _array(arm.get("base_xyz", [0.0, -0.5, 0.0]), f"{q}.base_xyz", (3,)).tolist(),
        "base_yaw": _num(arm, "base_yaw", q, 0.0),
        "camera_offset": _array(
            arm.get("camera_offset", DEFAULT_CAMERA_OFFSET.tolist()), f"{q}.camera_offset", (4, 4)
        ).tolist(),
        "k": _int(arm, "k", q, 6, lo=1),
        "n_samples": _int(arm, "n_samples", q, 20000, lo=1),
        "seed": _int(arm, "seed", q, 0),
        "d_max": _num(arm, "d_max", q, 1.0, lo=0.0, lo_open=True),
        "d_min": _num(arm, "d_min", q, 0.2, lo=0.0),
        "r_ref": None if arm.get("r_ref") is None else _num(arm, "r_ref", q, lo=0.0, lo_open=True),
        "min_clearance": _num(arm, "min_clearance", q, 0.05, lo=0.0),
    }
    if arm_out["d_min"] >= arm_out["d_max"]:
        raise SpecError(f"{q}.d_min: must be < d_max")
    out = {
        "type": st,
        "intrinsics": intr_d,
        "arm": arm_out,
        "backend": _choice(d, "backend", p, ("raycast", "pyrender"), "raycast", "depth backend"),
        "downsample": _int(d, "downsample", p, 1, lo=1),
    }
    ds = int(out["downsample"])
    if intr.width // ds < 8 or intr.height // ds < 8:
        raise SpecError(f"{p}.downsample: leaves fewer than 8 x 8 pixels")
    return out, intr


def _similarities(v: Any, sensor_type: str) -> list[tuple[str, dict[str, Any]]]:
    # tau1-tau6 are the defaults; a calibrated likelihood (with its fitted params) may be named.
    default = [n for n in _similarity.names() if _similarity.get(n).sensor == sensor_type]
    valid = _similarity.names() + _similarity.likelihood_names()
    if v is None:
        return [(n, {}) for n in default]
    if not isinstance(v, list) or not v:
        raise SpecError("similarity: expected a non-empty list of names or {name, params}")
    out: list[tuple[str, dict[str, Any]]] = []
    for i, item in enumerate(v):
        q = f"similarity[{i}]"
        if isinstance(item, str):
            name, params = item, {}
        else:
            m = _map(item, q, ("name", "params"))
            name, params = str(m.get("name")), _map(m.get("params"), f"{q}.params")
        if name not in valid:
            raise SpecError(f"{q}.name: unknown similarity {name!r} (valid: {', '.join(valid)})")
        try:
            sim = _similarity.get(str(name), **params)
        except (TypeError, ValueError) as exc:
            raise SpecError(f"{q}.params: {exc}") from exc
        if sim.sensor != sensor_type:
            raise SpecError(
                f"{q}.name: {name!r} is a {sim.sensor} similarity but sensor.type is "
                f"{sensor_type!r} (valid: {', '.join(default)})"
            )
        if any(n == name for n, _ in out):
            raise SpecError(f"{q}.name: {name!r} listed twice")
        out.append((str(name), params))
    return out


def parse_spec(data: Any, base_dir: str | Path | None = None, source: Path | None = None) -> Spec:
    """Validate a spec mapping (see the module docstring) and fill in defaults.

    Parameters
    ----------
    data
        The parsed YAML.
    base_dir
        Directory relative paths (mesh, score table) are resolved against.

    Raises
    ------
    SpecError
    """
    base = None if base_dir is None else Path(base_dir)
    d = _map(data, "spec", _TOP)
    for req in ("object", "gripper", "sensor"):
        if req not in d:
            raise SpecError(f"{req}: missing")
    obj, oid, mesh_path, scale = _object(d["object"], base)
    table_z = _num(d, "table_z", "spec", 0.0)
    drop = _array(d.get("drop_point", [0.5, 0.0]), "drop_point", (2,))
    sp = _map(
        d.get("stable_poses"),
        "stable_poses",
        ("threshold", "min_probability", "merge_angle", "probabilities", "transforms"),
    )
    stable: dict[str, Any] = {
        "threshold": _num(sp, "threshold", "stable_poses", 0.0, lo=0.0),
        "min_probability": _num(sp, "min_probability", "stable_poses", 0.0, lo=0.0, hi=1.0),
        "merge_angle": _num(sp, "merge_angle", "stable_poses", float(np.deg2rad(20.0)), lo=0.0),
    }
    if sp.get("probabilities") is not None:
        pr = sp["probabilities"]
        if not isinstance(pr, list) or not pr:
            raise SpecError("stable_poses.probabilities: expected a list of numbers")
        arr = _array(pr, "stable_poses.probabilities", (len(pr),))
        if np.any(arr < 0) or arr.sum() <= 0:
            raise SpecError("stable_poses.probabilities: must be >= 0 and not all 0")
        stable["probabilities"] = arr.tolist()
    if sp.get("transforms") is not None:
        tr = sp["transforms"]
        if not isinstance(tr, list) or not tr:
            raise SpecError("stable_poses.transforms: expected a list of 4 x 4 matrices")
        mats = [_array(t, f"stable_poses.transforms[{i}]", (4, 4)) for i, t in enumerate(tr)]
        for i, t in enumerate(mats):
            r = t[:3, :3]
            if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
                raise SpecError(f"stable_poses.transforms[{i}]: not a rigid transform")
        if "probabilities" in stable and len(stable["probabilities"]) != len(mats):
            raise SpecError(
                f"stable_poses.probabilities: {len(stable['probabilities'])} values for "
                f"{len(mats)} transforms"
            )
        stable["transforms"] = [t.tolist() for t in mats]
    grip_d, gripper = _gripper(d["gripper"])
    pose_set = _pose_set(d.get("pose_set", {"n": 64}))
    grasps = _grasps(d.get("grasps"), gripper)
    scores = _scores(d.get("grasp_scores"), base)
    sensor, intr = _sensor(d["sensor"])
    sims = _similarities(d.get("similarity"), sensor["type"])
    norm = {
        "object": obj,
        "table_z": table_z,
        "drop_point": drop.tolist(),
        "stable_poses": stable,
        "gripper": grip_d,
        "pose_set": pose_set,
        "grasps": grasps,
        "grasp_scores": scores,
        "sensor": sensor,
        "similarity": [{"name": n, "params": p} for n, p in sims],
    }
    return Spec(
        data=norm,
        object_id=oid,
        mesh_path=mesh_path,
        mesh_scale=scale,
        table_z=table_z,
        drop_point=drop,
        gripper=gripper,
        sensor_type=sensor["type"],
        intrinsics=intr,
        source=source,
        similarity=sims,
    )


def load_spec(path: str | Path) -> Spec:
    """Read and validate a spec YAML file (or a shipped spec name such as ``'mug_lidar'``)."""
    p = Path(path)
    if not p.is_file():
        if p.suffix in ("", ".yaml") and len(p.parts) == 1:
            p = shipped_spec_path(str(path))
        else:
            raise SpecError(f"spec: file {str(p)!r} does not exist")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise SpecError(f"spec: {p} is not valid YAML: {exc}") from exc
    return parse_spec(data, base_dir=p.parent, source=p.resolve())
