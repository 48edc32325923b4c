"""The default limits of a searched view (issue #23): what the helper's movers, the simulator
and ``voa trial`` check when nothing else is configured."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from voa_core.artifact import load_artifact
from voa_core.ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD
from voa_core.view_limits import ArmViewLimits, LidarArea, ViewLimitError
from voa_core.view_search import lidar_area_from_model, view_limits_from_model


def test_the_lidar_area_holds_the_ring_and_keeps_out_of_the_drop_and_the_actor(
    mug_artifact: Path,
) -> None:
    model = load_artifact(mug_artifact)
    area = view_limits_from_model(model)
    assert isinstance(area, LidarArea)
    d = float(model.spec["sensor"]["ring"]["distance"])
    assert area.height == pytest.approx(float(model.spec["sensor"]["ring"]["height"]))
    for pose in model.sensor_poses:  # every fixed configuration is a feasible view
        area.check_pose(pose)
    poi = np.asarray(model.poi[:2], dtype=np.float64)
    refused = {
        "drop area": (poi + [0.3 * d, 0.0], "keep_out"),
        "actor base": (np.asarray(DEFAULT_ACTOR_BASE_IN_WORLD[:2]) + [0.2, 0.1], "keep_out"),
        "beyond reach": (poi + [1.3 * d, 0.0], "reachable_area"),
    }
    for what, (xy, limit) in refused.items():
        pose = np.array(model.sensor_poses[0])
        pose[:2, 3] = xy
        with pytest.raises(ViewLimitError) as exc:
            area.check_pose(pose)
        assert exc.value.limit == limit, what
    wider = lidar_area_from_model(model, reach=2.0)
    assert wider.feasible((poi + [1.3 * d, 0.0])[None])[0]
    with pytest.raises(ValueError):
        lidar_area_from_model(model, reach=0.0)


def test_the_camera_arm_limits_keep_out_of_the_actor_arm() -> None:
    from voa_core.sensor_configs import DEFAULT_CAMERA_OFFSET

    class Depth:  # the fields view_limits_from_model reads from a depth artifact
        sensor_type = "depth"
        table_z = 0.0
        spec = {
            "sensor": {
                "arm": {
                    "base_xyz": [0.5, -0.45, 0.0],
                    "base_yaw": float(np.pi / 2),
                    "camera_offset": DEFAULT_CAMERA_OFFSET.tolist(),
                }
            }
        }

    lim = view_limits_from_model(Depth(), actor_base_xy=[0.0, -0.45])
    assert isinstance(lim, ArmViewLimits) and len(lim.keep_out) == 1
    cap = lim.keep_out[0]
    assert np.allclose(cap.a[:2], [0.0, -0.45]) and cap.b[2] == pytest.approx(0.9)
