"""The helper's RViz markers (``voa_helper.markers``), checked without RViz or ROS nodes.

The marker array must hold one arrow per pose of the pose set coloured monotonically by the
belief weight, the object mesh at the most likely pose, one arrow per sensor configuration
coloured monotonically by VOA, and the chosen sensor (deleted when the helper declines).
"""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker

from voa_core import names
from voa_core.artifact import load_artifact
from voa_core.transforms import position_quaternion_to_matrix
from voa_helper.markers import (
    NS_BELIEF,
    NS_CHOSEN,
    NS_CONFIGS,
    NS_OBJECT_ML,
    build_markers,
    level_colour,
)
from voa_helper.planner import VoaPlanner


def _pose(m: Marker) -> np.ndarray:
    p, o = m.pose.position, m.pose.orientation
    return position_quaternion_to_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])


def _redness(m: Marker) -> float:
    return m.color.r - m.color.b


@pytest.fixture(scope="module")
def model(mug_artifact):
    return load_artifact(mug_artifact)


def _assert_monotone(values: np.ndarray, markers: list[Marker]) -> None:
    order = np.argsort(values, kind="stable")
    red = np.array([_redness(markers[i]) for i in order])
    assert np.all(np.diff(red) >= 0), "colour must not get bluer as the value grows"
    # Strictly redder where the value is strictly larger.
    v = values[order]
    assert np.all(np.diff(red)[np.diff(v) > 0] > 0)
    assert _redness(markers[int(np.argmax(values))]) == pytest.approx(1.0)
    assert _redness(markers[int(np.argmin(values))]) == pytest.approx(-1.0)


def test_belief_and_voa_markers(model) -> None:
    rng = np.random.default_rng(3)
    w = rng.dirichlet(np.ones(model.n_poses))
    decision = VoaPlanner(model.grasp_scores, model.similarity["lidar_exp_norm"], 0.0).decide(w)
    assert decision.config_index is not None
    arr = build_markers(model, w, decision, Time(sec=5))
    by_ns: dict[str, list[Marker]] = {}
    for m in arr.markers:
        assert m.header.frame_id == names.WORLD_FRAME
        by_ns.setdefault(m.ns, []).append(m)
    assert len(by_ns[NS_BELIEF]) == model.n_poses
    assert len(by_ns[NS_CONFIGS]) == model.n_configs
    assert len(by_ns[NS_OBJECT_ML]) == 1 and len(by_ns[NS_CHOSEN]) == 1
    # Marker ids are unique per namespace (RViz replaces markers by (ns, id)).
    for ms in by_ns.values():
        assert len({m.id for m in ms}) == len(ms)

    belief = sorted(by_ns[NS_BELIEF], key=lambda m: m.id)
    _assert_monotone(w, belief)
    ps = model.pose_set
    for i, m in enumerate(belief):
        assert m.type == Marker.ARROW
        t = _pose(m)
        assert t[0, 3] == pytest.approx(ps.x[i]) and t[1, 3] == pytest.approx(ps.y[i])
        assert np.arctan2(t[1, 0], t[0, 0]) == pytest.approx(
            np.arctan2(np.sin(ps.yaw[i]), np.cos(ps.yaw[i]))
        )
    configs = sorted(by_ns[NS_CONFIGS], key=lambda m: m.id)
    _assert_monotone(decision.voa, configs)
    for x, m in enumerate(configs):
        np.testing.assert_allclose(_pose(m), model.sensor_poses[x], atol=1e-9)

    mesh = by_ns[NS_OBJECT_ML][0]
    assert mesh.type == Marker.TRIANGLE_LIST
    assert len(mesh.points) == 3 * len(model.mesh.faces)
    np.testing.assert_allclose(_pose(mesh), model.pose_transforms[int(np.argmax(w))], atol=1e-9)
    chosen = by_ns[NS_CHOSEN][0]
    assert chosen.action == Marker.ADD
    np.testing.assert_allclose(_pose(chosen), model.sensor_poses[decision.config_index], atol=1e-9)


def test_declined_assistance_deletes_the_chosen_sensor(model) -> None:
    w = np.asarray(model.pose_set.weights)
    decision = VoaPlanner(model.grasp_scores, model.similarity["lidar_exp_norm"], 1.0).decide(w)
    assert decision.config_index is None
    arr = build_markers(model, None, decision, Time())
    chosen = [m for m in arr.markers if m.ns == NS_CHOSEN]
    assert len(chosen) == 1 and chosen[0].action == Marker.DELETE
    assert not any(m.ns == NS_BELIEF for m in arr.markers)


def test_bad_weights_are_refused(model) -> None:
    with pytest.raises(ValueError, match="weights"):
        build_markers(model, np.ones(model.n_poses + 1), None, Time())
    with pytest.raises(ValueError, match="finite"):
        build_markers(model, -np.ones(model.n_poses), None, Time())


def test_level_colour_is_monotone() -> None:
    levels = np.linspace(0.0, 1.0, 11)
    r = [level_colour(v).r for v in levels]
    b = [level_colour(v).b for v in levels]
    assert np.all(np.diff(r) > 0) and np.all(np.diff(b) < 0)
