"""RViz markers of the helper (``voa/markers``, ``visualization_msgs/MarkerArray``, latched).

One array holds everything, because the topic is TRANSIENT_LOCAL depth 1 and a late RViz only
gets the last message: the belief (one arrow per pose of the pose set at its (x, y) and yaw,
coloured by weight, plus the object mesh at the most likely pose), the VOA of every candidate
sensor configuration (arrows coloured by VOA) and the chosen sensor (a configuration or a
searched view). Every marker is in
``world``. The colour scale is monotone: a larger value is redder and less blue
(:func:`level_colour`).
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from numpy.typing import NDArray
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from voa_core import names
from voa_core.artifact import ObjectModel
from voa_helper.planner import VoaDecision
from voa_ros_common.conversions import matrix_to_pose_msg, mesh_marker

__all__ = [
    "NS_BELIEF",
    "NS_CHOSEN",
    "NS_CONFIGS",
    "NS_OBJECT_ML",
    "build_markers",
    "level_colour",
    "normalised_levels",
]

NS_BELIEF = "belief"
NS_OBJECT_ML = "object_ml"
NS_CONFIGS = "voa_configs"
NS_CHOSEN = "chosen_sensor"

_BELIEF_ARROW = (0.04, 0.004, 0.004)  # m: length, shaft and head width of a pose arrow
_CONFIG_ARROW = (0.08, 0.012, 0.012)
_CHOSEN_SPHERE = 0.05  # m


def normalised_levels(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """Map values linearly to [0, 1] (min -> 0, max -> 1; all equal -> 0).

    Parameters
    ----------
    values : ndarray, shape (n,)
        Finite values (weights or VOAs).
    """
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return v
    if not np.all(np.isfinite(v)):
        raise ValueError("marker values must be finite")
    span = float(v.max() - v.min())
    return np.zeros_like(v) if span == 0.0 else (v - v.min()) / span


def level_colour(level: float, alpha: float = 1.0) -> ColorRGBA:
    """Blue (level 0) to red (level 1) through purple: red rises and blue falls with level."""
    lv = float(np.clip(level, 0.0, 1.0))
    return ColorRGBA(r=lv, g=0.2, b=1.0 - lv, a=float(alpha))


def _marker(ns: str, idx: int, kind: int, stamp: Time) -> Marker:
    m = Marker()
    m.header.frame_id = names.WORLD_FRAME
    m.header.stamp = stamp
    m.ns = ns
    m.id = idx
    m.type = kind
    m.action = Marker.ADD
    return m


def _belief_markers(model: ObjectModel, weights: NDArray[np.float64], stamp: Time) -> list:
    ps = model.pose_set
    levels = normalised_levels(weights)
    out = []
    for i in range(len(ps)):
        m = _marker(NS_BELIEF, i, Marker.ARROW, stamp)
        t = np.eye(4)
        c, s = np.cos(ps.yaw[i]), np.sin(ps.yaw[i])
        t[:2, :2] = [[c, -s], [s, c]]
        # Slightly above the table so the arrows are not hidden in its surface.
        t[:3, 3] = (ps.x[i], ps.y[i], model.table_z + 0.002)
        m.pose = matrix_to_pose_msg(t)
        m.scale.x, m.scale.y, m.scale.z = _BELIEF_ARROW
        # Faint when unlikely, so the likely poses stand out in a dense pose set.
        m.color = level_colour(levels[i], alpha=0.25 + 0.75 * levels[i])
        out.append(m)
    ml = int(np.argmax(weights))
    out.append(
        mesh_marker(
            NS_OBJECT_ML,
            0,
            model.mesh.vertices,
            model.mesh.faces,
            model.pose_transforms[ml],
            (0.9, 0.6, 0.1, 0.8),
            names.WORLD_FRAME,
            stamp,
        )
    )
    return out


def _decision_markers(model: ObjectModel, decision: VoaDecision, stamp: Time) -> list:
    out = []
    levels = normalised_levels(decision.voa)
    for x, pose in enumerate(model.sensor_poses):
        m = _marker(NS_CONFIGS, x, Marker.ARROW, stamp)
        m.pose = matrix_to_pose_msg(pose)
        m.scale.x, m.scale.y, m.scale.z = _CONFIG_ARROW
        m.color = level_colour(levels[x])
        out.append(m)
    chosen = _marker(NS_CHOSEN, 0, Marker.SPHERE, stamp)
    if decision.config_index is None:
        # No assistance: remove a previous episode's chosen sensor.
        chosen.action = Marker.DELETE
    else:  # a configuration, or a searched view (#23: config_index -1, its own pose)
        pose = (
            decision.view.pose
            if decision.searched and decision.view is not None
            else model.sensor_poses[decision.config_index]
        )
        chosen.pose = matrix_to_pose_msg(pose)
        chosen.scale.x = chosen.scale.y = chosen.scale.z = _CHOSEN_SPHERE
        chosen.color = ColorRGBA(r=0.1, g=1.0, b=0.1, a=0.9)
    out.append(chosen)
    return out


def build_markers(
    model: ObjectModel,
    weights: NDArray[np.float64] | None,
    decision: VoaDecision | None,
    stamp: Time,
) -> MarkerArray:
    """The helper's whole marker array.

    Parameters
    ----------
    model : ObjectModel
    weights : ndarray, shape (P,), or None
        The latest actor belief over ``model.pose_set`` (non-negative, not all zero); None
        before the first belief.
    decision : VoaDecision or None
        The latest VOA decision; None before the first.
    stamp : builtin_interfaces/Time

    Raises
    ------
    ValueError
        Weights of the wrong length, negative, non-finite or all zero.
    """
    arr = MarkerArray()
    if weights is not None:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (len(model.pose_set),):
            raise ValueError(f"belief has {w.size} weights, pose set {len(model.pose_set)}")
        if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError("belief weights must be finite, >= 0 and not all zero")
        arr.markers.extend(_belief_markers(model, w, stamp))
    if decision is not None:
        arr.markers.extend(_decision_markers(model, decision, stamp))
    return arr
