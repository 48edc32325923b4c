"""A LaserScan whose angle_min or angle_increment is NaN or infinite is rejected and counted,
never compared with the artifact's beams (a NaN passes every tolerance test: it compares False).
"""

from __future__ import annotations

import logging
from types import SimpleNamespace

import numpy as np
import pytest

from voa_actor.actor_node import ActorNode, scan_to_ranges
from voa_actor.belief_tracker import ObservationRejected, RejectReason
from voa_core.lidar_prediction import LidarModel

LIDAR = LidarModel()


def _scan(angle_min: float = LIDAR.angle_min, angle_increment: float = LIDAR.angle_increment):
    ranges = np.full(LIDAR.n_beams, 1.0, dtype=np.float32)
    return SimpleNamespace(ranges=ranges, angle_min=angle_min, angle_increment=angle_increment)


MODEL = SimpleNamespace(lidar=LIDAR, object_id="mug")
BAD_ANGLES = [
    {"angle_min": float("nan")},
    {"angle_increment": float("nan")},
    {"angle_min": float("inf")},
    {"angle_increment": float("-inf")},
]


@pytest.mark.parametrize("bad", BAD_ANGLES, ids=["nan-min", "nan-inc", "inf-min", "-inf-inc"])
def test_non_finite_scan_angles_are_rejected(bad):
    with pytest.raises(ObservationRejected, match="scan angles are not finite") as info:
        scan_to_ranges(_scan(**bad), MODEL)
    assert info.value.reason is RejectReason.WRONG_SHAPE


def test_the_model_geometry_still_passes():
    out = scan_to_ranges(_scan(), MODEL)
    assert out.shape == (LIDAR.n_beams,)


def test_a_non_finite_scan_is_counted_and_the_belief_untouched():
    """The actor's update path: the rejection is counted by reason, the belief not updated."""

    class _Belief:
        def update(self, *args: object) -> None:
            raise AssertionError("a rejected scan reached the belief update")

    actor = SimpleNamespace(
        model=MODEL,
        belief=_Belief(),
        rejections={},
        get_logger=lambda: logging.getLogger("actor"),
    )
    actor._reject = lambda reason, detail: ActorNode._reject(actor, reason, detail)
    msg = SimpleNamespace(
        object_id="mug", sensor_type="lidar", scan=_scan(angle_increment=float("nan"))
    )
    for n in (1, 2):
        assert ActorNode._apply(actor, msg) == (False, -1)
        assert actor.rejections == {"wrong_shape": n}
