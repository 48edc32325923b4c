"""Cost of one sensing action: a fixed cost plus the travel from the sensor's current pose.

``cost(x) = base + per_metre * |t_x - t_now| + per_radian * angle(R_now^T R_x)``, in the units
of the VOA (grasp-success probability), so ``VOA_x - cost(x)`` is the net value of taking the
observation from configuration ``x`` (issue #15).

API
---
* ``pose_distance(a, b) -> (metres, radians)``: translation distance and rotation angle between
  poses ``(..., 4, 4)`` (broadcast), both ``(...,)`` float64.
* ``TravelCost(base=0.0, per_metre=0.0, per_radian=0.0)`` (frozen dataclass):
  ``.costs(config_poses (X, 4, 4), current_pose (4, 4) | None) -> (X,)``. With
  ``current_pose=None`` (the mover does not know where it is) only ``base`` is charged.
  ``.is_constant`` is True when the travel terms are 0 (the cost does not depend on poses).

The rotation angle is that of the relative rotation ``R_now^T R_x``, in [0, pi]
(:func:`rotation_angle`). For a lidar on a mobile base this is the heading change;
for the camera arm it is the orientation change of the camera frame (the arm's joint travel is
not modelled: the cost is of the sensor's path, a straight line and a shortest rotation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["TravelCost", "pose_distance", "rotation_angle"]


def _poses(a: ArrayLike, name: str) -> NDArray[np.float64]:
    t = np.asarray(a, dtype=np.float64)
    if t.ndim < 2 or t.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must be (..., 4, 4) homogeneous transforms, got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} contains NaN or inf")
    return t


def rotation_angle(r: ArrayLike) -> NDArray[np.float64]:
    """Angle [rad] in [0, pi] of rotation matrices ``(..., 3, 3)``.

    ``angle = atan2(sin, cos)`` with ``2 sin = |vee(R - R^T)|`` and ``2 cos = trace - 1``: the
    skew part keeps ``sin`` to full absolute precision near 0 and near pi, where
    ``arccos((trace - 1) / 2)`` loses half the digits.
    """
    m = np.asarray(r, dtype=np.float64)
    two_sin = np.sqrt(
        (m[..., 2, 1] - m[..., 1, 2]) ** 2
        + (m[..., 0, 2] - m[..., 2, 0]) ** 2
        + (m[..., 1, 0] - m[..., 0, 1]) ** 2
    )
    two_cos = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2] - 1.0
    out: NDArray[np.float64] = np.arctan2(two_sin, two_cos)
    return out


def pose_distance(a: ArrayLike, b: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Translation distance [m] and rotation angle [rad] between poses (broadcast).

    Parameters
    ----------
    a, b : array_like, shape (..., 4, 4)
        Homogeneous transforms (sensor -> world), translation in metres.

    Returns
    -------
    distance : ndarray, shape (...,), float64, metres
    angle : ndarray, shape (...,), float64, radians in [0, pi]
    """
    ta, tb = _poses(a, "a"), _poses(b, "b")
    dist = np.linalg.norm(tb[..., :3, 3] - ta[..., :3, 3], axis=-1)
    rel = np.swapaxes(ta[..., :3, :3], -1, -2) @ tb[..., :3, :3]
    return np.asarray(dist, dtype=np.float64), rotation_angle(rel)


@dataclass(frozen=True)
class TravelCost:
    """Sensing cost of each configuration from where the sensor is now.

    Attributes
    ----------
    base : float
        Cost of any observation, success-probability units (finite; the VOA must exceed it).
    per_metre : float
        Cost per metre of sensor travel, >= 0.
    per_radian : float
        Cost per radian of sensor rotation, >= 0.
    """

    base: float = 0.0
    per_metre: float = 0.0
    per_radian: float = 0.0

    def __post_init__(self) -> None:
        if not math.isfinite(float(self.base)):
            raise ValueError(f"base must be finite, got {self.base!r}")
        for name in ("per_metre", "per_radian"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        object.__setattr__(self, "base", float(self.base))
        object.__setattr__(self, "per_metre", float(self.per_metre))
        object.__setattr__(self, "per_radian", float(self.per_radian))

    @property
    def is_constant(self) -> bool:
        """True when the cost is ``base`` for every configuration wherever the sensor is."""
        return self.per_metre == 0.0 and self.per_radian == 0.0

    def costs(self, config_poses: ArrayLike, current_pose: ArrayLike | None) -> NDArray:
        """Cost of sensing from each configuration.

        Parameters
        ----------
        config_poses : array_like, shape (X, 4, 4)
            Sensor pose of every configuration (sensor -> world, metres).
        current_pose : array_like, shape (4, 4), or None
            Where the sensor is now; None (unknown) charges ``base`` only.

        Returns
        -------
        ndarray, shape (X,), float64
        """
        poses = _poses(config_poses, "config_poses")
        if poses.ndim != 3:
            raise ValueError(f"config_poses must be (X, 4, 4), got {poses.shape}")
        out = np.full(poses.shape[0], self.base)
        if current_pose is None or self.is_constant:
            return out
        now = _poses(current_pose, "current_pose")
        if now.shape != (4, 4):
            raise ValueError(f"current_pose must be (4, 4), got {now.shape}")
        dist, angle = pose_distance(now[None], poses)
        return out + self.per_metre * dist + self.per_radian * angle
