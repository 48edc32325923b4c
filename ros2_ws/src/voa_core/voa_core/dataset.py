"""The dataset bag format (version 1): writing the paper's data protocol into a rosbag2 bag.

A dataset bag holds, for every pose ``k`` of an artifact's pose set and every sensor
configuration ``x``, a real (or simulated) observation of the object at pose ``k`` from ``x``
together with the true pose. :func:`write_dataset` runs the protocol with any
:class:`Observer` (``voa collect`` in :mod:`voa_sim_bridge` passes MuJoCo simulation; the
:class:`PredictedObserver` here is a physics-free stand-in);
:func:`voa_core.evaluation.load_dataset` reads the format back onto the artifact's
(configuration, pose) grid.

Format
------
``metadata.yaml`` ``custom_data["voa_dataset"]`` and, first in the bag, a ``std_msgs/String``
on :data:`~voa_core.names.DATASET_INFO_TOPIC` (``/voa/dataset/info``) hold the same YAML
mapping: ``format: voa_dataset``, ``version: 1``, ``object_id``, ``sensor_type``,
``artifact_dir``, ``artifact_hash`` (:func:`voa_core.evaluation.artifact_hash`),
``pose_set_id`` (:func:`voa_core.artifact.pose_set_id`), ``n_poses``, ``n_configs``,
``backend``, ``noise_std``, ``placement_xy_std``, ``placement_yaw_std``, ``seed``, and
``twin_profile`` (the name of the twin's imperfection profile the readings were simulated with,
``ideal`` for none; absent from lab recordings) with ``twin_profile_params`` (its parameters as
a mapping). Then per pose
``k`` (episode id :func:`dataset_episode_id`, ``<object>-dataset-k<k:05d>``):

- :data:`~voa_core.names.TRUE_POSE_TOPIC` (``/voa/sim/true_pose``)
  ``voa_interfaces/TruePose``: ``nearest_pose_index = k``, category, and the yaw, x, y and
  full object pose in ``world`` where the object actually was (pose ``k`` of the pose set,
  plus the placement error if any);
- per configuration ``x``, :data:`~voa_core.names.DATASET_OBSERVATION_TOPIC`
  (``/voa/dataset/observation``) ``voa_interfaces/Assistance``: ``config_index = x``, the
  sensor pose, and the observation (``scan``: REP 117 ranges, m; or ``depth`` 32FC1 m,
  NaN = invalid as REP 118 asks, with ``camera_info``).

Off-grid readings (``drops > 0``, ``voa collect --drops N``): after the grid, per drop ``i``
(episode id :func:`dataset_drop_episode_id`, ``<object>-dataset-d<i:05d>``) the object is
dropped from the artifact's drop prior and read where it comes to rest, the way the nodes meet
it: a ``TruePose`` with the real pose and its nearest pose of the set
(``nearest_pose_index``), then one observation per configuration. They are the calibration's
readings between the set's poses (:mod:`voa_core.likelihood_fit`); Table I and Table II keep
using the grid only. The description then also records ``drop_collision``, the contact
geometry the drops were simulated with (``hull`` or ``coacd``, when the observer states it).

Timestamps (bag and headers) are synthetic: the start time plus 1 ms per message, so the order
is the protocol's.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import yaml
from numpy.typing import NDArray

from voa_core.artifact import ObjectModel, pose_set_id
from voa_core.bags import BagWriter, make_typestore
from voa_core.depth_image import to_rep118_32fc1
from voa_core.evaluation import (
    artifact_hash,
    dataset_drop_episode_id,
    is_drop_episode,
)
from voa_core.names import DATASET_INFO_TOPIC, DATASET_OBSERVATION_TOPIC, TRUE_POSE_TOPIC

__all__ = [
    "DATASET_FORMAT_VERSION",
    "Observer",
    "PredictedObserver",
    "assistance_message",
    "dataset_drop_episode_id",
    "dataset_episode_id",
    "is_drop_episode",
    "true_pose_message",
    "write_dataset",
]

DATASET_FORMAT_VERSION = 1
_NS_PER_MSG = 1_000_000  # 1 ms between synthetic timestamps


class Observer(Protocol):
    """A source of real observations for the protocol (an observer that also takes off-grid
    readings has ``drop(i)`` and ``observe_drop(i, x)``, see :func:`write_dataset`)."""

    def observe(self, k: int, x: int) -> NDArray[np.float32]:
        """Observation of the object at pose ``k`` from configuration ``x`` (artifact shape)."""
        ...

    def close(self) -> None:
        """Release resources (idempotent)."""
        ...


def _noisy(obs: NDArray[np.float32], std: float, rng: np.random.Generator, lidar: bool) -> Any:
    out = np.array(obs, dtype=np.float32)
    if std > 0:
        ok = np.isfinite(out) if lidar else out > 0
        out[ok] += rng.normal(0.0, std, int(ok.sum())).astype(np.float32)
        if not lidar:
            out[ok & (out <= 0)] = 0.0
    return out


class PredictedObserver:
    """The artifact's predicted observations plus seeded Gaussian noise (``noise_std``, m)."""

    def __init__(self, model: ObjectModel, noise_std: float = 0.0, seed: int = 0) -> None:
        if noise_std < 0:
            raise ValueError("noise_std must be >= 0")
        self.model = model
        self.noise_std = float(noise_std)
        self._rng = np.random.default_rng(seed)

    def observe(self, k: int, x: int) -> NDArray[np.float32]:
        obs = np.asarray(self.model.observations[x, k])
        out: NDArray[np.float32] = _noisy(
            obs, self.noise_std, self._rng, self.model.sensor_type == "lidar"
        )
        return out

    def close(self) -> None:
        return None


def dataset_episode_id(object_id: str, k: int) -> str:
    """Episode id of pose ``k`` in a dataset bag."""
    return f"{object_id}-dataset-k{k:05d}"


# -- rosbags message construction ------------------------------------------------------------
def _stamp(ts: Any, t_ns: int) -> Any:
    return ts.types["builtin_interfaces/msg/Time"](
        sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9)
    )


def _header(ts: Any, t_ns: int, frame: str) -> Any:
    return ts.types["std_msgs/msg/Header"](stamp=_stamp(ts, t_ns), frame_id=frame)


def _pose(ts: Any, t: NDArray[np.float64]) -> Any:
    from scipy.spatial.transform import Rotation

    qx, qy, qz, qw = Rotation.from_matrix(np.asarray(t)[:3, :3]).as_quat()
    p = ts.types["geometry_msgs/msg/Point"](x=float(t[0, 3]), y=float(t[1, 3]), z=float(t[2, 3]))
    q = ts.types["geometry_msgs/msg/Quaternion"](x=float(qx), y=float(qy), z=float(qz), w=float(qw))
    return ts.types["geometry_msgs/msg/Pose"](position=p, orientation=q)


def _empty_scan(ts: Any, t_ns: int) -> Any:
    return ts.types["sensor_msgs/msg/LaserScan"](
        header=_header(ts, t_ns, ""),
        angle_min=0.0,
        angle_max=0.0,
        angle_increment=0.0,
        time_increment=0.0,
        scan_time=0.0,
        range_min=0.0,
        range_max=0.0,
        ranges=np.zeros(0, np.float32),
        intensities=np.zeros(0, np.float32),
    )


def _image(ts: Any, t_ns: int, depth: NDArray[np.float32] | None) -> Any:
    # REP 118: invalid pixels (0 in the decoded observation) travel as NaN in 32FC1.
    d = np.zeros((0, 0), np.float32) if depth is None else to_rep118_32fc1(depth).astype("<f4")
    h, w = d.shape
    return ts.types["sensor_msgs/msg/Image"](
        header=_header(ts, t_ns, "camera_depth_optical_frame" if depth is not None else ""),
        height=h,
        width=w,
        encoding="32FC1" if depth is not None else "",
        is_bigendian=0,
        step=w * 4,
        data=np.frombuffer(d.tobytes(), dtype=np.uint8),
    )


def _camera_info(ts: Any, t_ns: int, model: ObjectModel | None) -> Any:
    k = None if model is None else model.intrinsics
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    kk = np.zeros(9) if k is None else np.array([k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1.0])
    pp = np.zeros(12) if k is None else np.array([k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1, 0.0])
    return ts.types["sensor_msgs/msg/CameraInfo"](
        header=_header(ts, t_ns, "camera_depth_optical_frame" if k is not None else ""),
        height=0 if k is None else int(k.height),
        width=0 if k is None else int(k.width),
        distortion_model="plumb_bob" if k is not None else "",
        d=np.zeros(5 if k is not None else 0),
        k=kk,
        r=np.eye(3).reshape(-1) if k is not None else np.zeros(9),
        p=pp,
        binning_x=0,
        binning_y=0,
        roi=roi,
    )


def _scan(ts: Any, t_ns: int, model: ObjectModel, ranges: NDArray[np.float32]) -> Any:
    lm = model.lidar
    assert lm is not None
    return ts.types["sensor_msgs/msg/LaserScan"](
        header=_header(ts, t_ns, "laser"),
        angle_min=float(lm.angle_min),
        angle_max=float(lm.angle_min + (lm.n_beams - 1) * lm.angle_increment),
        angle_increment=float(lm.angle_increment),
        time_increment=0.0,
        scan_time=0.0,
        range_min=float(lm.range_min),
        range_max=float(lm.range_max),
        ranges=np.asarray(ranges, dtype=np.float32),
        intensities=np.zeros(0, np.float32),
    )


def assistance_message(
    ts: Any, model: ObjectModel, episode_id: str, x: int, obs: NDArray[np.float32], t_ns: int
) -> Any:
    """A rosbags ``voa_interfaces/msg/Assistance`` carrying observation ``obs`` from ``x``."""
    lidar = model.sensor_type == "lidar"
    return ts.types["voa_interfaces/msg/Assistance"](
        header=_header(ts, t_ns, "world"),
        episode_id=episode_id,
        object_id=model.object_id,
        sensor_type=model.sensor_type,
        config_index=int(x),
        sensor_pose=_pose(ts, model.sensor_poses[x]),
        scan=_scan(ts, t_ns, model, obs) if lidar else _empty_scan(ts, t_ns),
        depth=_image(ts, t_ns, None if lidar else obs),
        camera_info=_camera_info(ts, t_ns, None if lidar else model),
    )


def true_pose_message(
    ts: Any,
    model: ObjectModel,
    episode_id: str,
    k: int,
    t_ns: int,
    placed: tuple[NDArray[np.float64], tuple[float, float, float]] | None = None,
) -> Any:
    """A rosbags ``voa_interfaces/msg/TruePose`` of pose ``k`` of the pose set (``placed``:
    the actual transform and placement error, default none)."""
    ps = model.pose_set
    t, (dx, dy, dyaw) = placed if placed is not None else (model.pose_transforms[k], (0, 0, 0))
    return ts.types["voa_interfaces/msg/TruePose"](
        header=_header(ts, t_ns, "world"),
        episode_id=episode_id,
        object_id=model.object_id,
        category=int(ps.category[k]),
        yaw=float(ps.yaw[k]) + dyaw,
        x=float(ps.x[k]) + dx,
        y=float(ps.y[k]) + dy,
        pose=_pose(ts, np.asarray(t)),
        nearest_pose_index=int(k),
    )


def drop_true_pose_message(
    ts: Any,
    model: ObjectModel,
    episode_id: str,
    pose: tuple[int, float, float, float],
    transform: NDArray[np.float64],
    nearest: int,
    t_ns: int,
) -> Any:
    """A rosbags ``TruePose`` of a dropped object: its pose ``(category, yaw, x, y)``, (4, 4)
    transform in ``world`` and the nearest pose of the set."""
    c, yaw, x, y = pose
    return ts.types["voa_interfaces/msg/TruePose"](
        header=_header(ts, t_ns, "world"),
        episode_id=episode_id,
        object_id=model.object_id,
        category=int(c),
        yaw=float(yaw),
        x=float(x),
        y=float(y),
        pose=_pose(ts, np.asarray(transform)),
        nearest_pose_index=int(nearest),
    )


def write_dataset(
    model: ObjectModel,
    out: str | Path,
    observer: Observer,
    *,
    backend_name: str = "custom",
    noise_std: float = 0.0,
    seed: int = 0,
    placement: tuple[float, float] = (0.0, 0.0),
    twin_profile: dict[str, Any] | None = None,
    drops: int = 0,
    poses: Sequence[int] | None = None,
    configs: Sequence[int] | None = None,
    start_ns: int | None = None,
    progress: bool = False,
) -> Path:
    """Run the protocol with ``observer`` and write the dataset bag ``out`` (the format above).

    Parameters
    ----------
    model : ObjectModel
    out : path
        Bag directory to create (must not exist).
    observer : Observer
        Source of the observations (closed by the caller).
    backend_name, noise_std, seed, placement
        Recorded in the dataset description (``placement``: xy m and yaw rad std). The
        observer's ``placement(k)`` method, if it has one, gives the true poses.
    twin_profile : mapping, optional
        The simulator's imperfection profile (``name`` and its parameters); None = ``ideal``.
    drops : int
        Off-grid readings after the grid: ``observer.drop(i)`` (returning ``(pose (c, yaw, x,
        y), (4, 4) transform, nearest pose index)``) then ``observer.observe_drop(i, x)`` per
        configuration, for ``i < drops``.
    poses, configs : sequence of int, optional
        Subsets (default: all).
    start_ns : int, optional
        First timestamp (default: now).
    progress : bool
        tqdm progress bar.

    Returns
    -------
    Path of the bag.
    """
    from tqdm import tqdm

    ks = list(range(model.n_poses)) if poses is None else [int(k) for k in poses]
    xs = list(range(model.n_configs)) if configs is None else [int(x) for x in configs]
    for k in ks:
        if not 0 <= k < model.n_poses:
            raise ValueError(f"pose {k} not in [0, {model.n_poses})")
    for x in xs:
        if not 0 <= x < model.n_configs:
            raise ValueError(f"configuration {x} not in [0, {model.n_configs})")
    if drops < 0:
        raise ValueError("drops must be >= 0")
    if drops and not (hasattr(observer, "drop") and hasattr(observer, "observe_drop")):
        raise ValueError(f"the {backend_name!r} observer cannot take off-grid readings (drops)")
    info = {
        "format": "voa_dataset",
        "version": DATASET_FORMAT_VERSION,
        "object_id": model.object_id,
        "sensor_type": model.sensor_type,
        "artifact_dir": str(Path(model.path).resolve()) if model.path is not None else "",
        "artifact_hash": artifact_hash(model),
        "pose_set_id": pose_set_id(model),
        "n_poses": model.n_poses,
        "n_configs": model.n_configs,
        "backend": backend_name,
        "noise_std": float(noise_std),
        "placement_xy_std": float(placement[0]),
        "placement_yaw_std": float(placement[1]),
        "seed": int(seed),
        "twin_profile": str((twin_profile or {}).get("name", "ideal")),
        "twin_profile_params": dict(twin_profile or {}),
        "drops": int(drops),
    }
    # the drops' contact geometry (hull / coacd): where a non-convex object comes to rest
    # depends on it (issue 21); absent in bags written before it was recorded
    collision = getattr(observer, "collision", None)
    if drops and collision is not None:
        info["drop_collision"] = str(collision)
    text = yaml.safe_dump(info, sort_keys=False)
    placed = getattr(observer, "placement", None)
    ts = make_typestore()
    t = int(time.time() * 1e9) if start_ns is None else int(start_ns)
    bar = tqdm(
        total=(len(ks) + int(drops)) * len(xs),
        disable=not progress,
        desc=f"voa collect {model.object_id}/{model.sensor_type}",
        unit="obs",
    )
    try:
        with BagWriter(out, typestore=ts, custom_data={"voa_dataset": text}) as w:
            w.write(
                DATASET_INFO_TOPIC,
                "std_msgs/msg/String",
                t,
                ts.types["std_msgs/msg/String"](data=text),
            )
            for k in ks:
                eid = dataset_episode_id(model.object_id, k)
                t += _NS_PER_MSG
                w.write(
                    TRUE_POSE_TOPIC,
                    "voa_interfaces/msg/TruePose",
                    t,
                    true_pose_message(
                        ts, model, eid, k, t, placed(k) if placed is not None else None
                    ),
                )
                for x in xs:
                    obs = observer.observe(k, x)
                    t += _NS_PER_MSG
                    w.write(
                        DATASET_OBSERVATION_TOPIC,
                        "voa_interfaces/msg/Assistance",
                        t,
                        assistance_message(ts, model, eid, x, obs, t),
                    )
                    bar.update()
            for i in range(int(drops)):
                eid = dataset_drop_episode_id(model.object_id, i)
                pose, transform, nearest = observer.drop(i)  # type: ignore[attr-defined]
                t += _NS_PER_MSG
                w.write(
                    TRUE_POSE_TOPIC,
                    "voa_interfaces/msg/TruePose",
                    t,
                    drop_true_pose_message(ts, model, eid, pose, transform, nearest, t),
                )
                for x in xs:
                    obs = observer.observe_drop(i, x)  # type: ignore[attr-defined]
                    t += _NS_PER_MSG
                    w.write(
                        DATASET_OBSERVATION_TOPIC,
                        "voa_interfaces/msg/Assistance",
                        t,
                        assistance_message(ts, model, eid, x, obs, t),
                    )
                    bar.update()
    finally:
        bar.close()
    return Path(out)
