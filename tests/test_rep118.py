"""REP 118 depth: 32FC1 messages carry NaN for invalid pixels, and every consumer masks them.

Decoded arrays keep 0 = invalid (the artifact's predicted images are unchanged); the encoders
(the lab depth camera node's and the simulator's :func:`depth_to_image_msg`, the dataset
writer) put NaN on the wire, and the decoders (the actor's depth observation, the evaluation's
dataset reader) and the similarity functions treat NaN exactly as they treat 0 (and as a 16UC1
0 mm pixel).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from voa_actor.actor_node import depth_to_observation
from voa_core import dataset, evaluation, similarity
from voa_core.bags import make_typestore
from voa_core.depth_image import depth_to_metres, to_rep118_32fc1
from voa_ros_common.conversions import depth_from_image_msg, depth_to_image_msg
from voa_sim_bridge.sensor_messages import depth_messages

H, W = 6, 8


@pytest.fixture
def depth() -> np.ndarray:
    """A (6, 8) depth image in m with invalid pixels (0) in a block and a row."""
    rng = np.random.default_rng(7)
    d = rng.uniform(0.4, 0.9, size=(H, W)).astype(np.float32)
    d[1:3, 2:5] = 0.0
    d[5, :] = 0.0
    return d


def _payload(msg) -> np.ndarray:
    dt = ">f4" if msg.is_bigendian else "<f4"
    return np.frombuffer(bytes(msg.data), dtype=dt).reshape(msg.height, msg.step // 4)


def _mm_image(depth: np.ndarray) -> Image:
    """The same image as a 16UC1 message (mm, 0 = invalid), as a RealSense driver sends it."""
    mm = np.round(depth * 1000.0).astype("<u2")
    msg = Image(height=H, width=W, encoding="16UC1", is_bigendian=0, step=2 * W)
    msg.data = mm.tobytes()
    return msg


def test_32fc1_messages_carry_nan_for_invalid_pixels(depth) -> None:
    invalid = depth == 0.0
    lab = depth_to_image_msg(depth, Header(frame_id="camera_depth_optical_frame"))
    sim, _ = depth_messages(depth, SimpleNamespace(fx=50.0, fy=50.0, cx=3.5, cy=2.5), Header())
    for msg in (lab, sim):
        assert msg.encoding == "32FC1"
        px = _payload(msg)
        assert np.array_equal(np.isnan(px), invalid)
        assert not np.any(px == 0.0)
        np.testing.assert_array_equal(px[~invalid], depth[~invalid])
    # NaN, +-inf and negative input pixels are all invalid on the wire.
    odd = depth.copy()
    odd[0, :4] = [np.nan, np.inf, -np.inf, -0.5]
    expected = invalid.copy()
    expected[0, :4] = True
    assert np.array_equal(np.isnan(to_rep118_32fc1(odd)), expected)


def test_dataset_observations_carry_nan(depth) -> None:
    ts = make_typestore()
    img = dataset._image(ts, 0, depth)
    px = np.frombuffer(bytes(img.data), dtype="<f4").reshape(H, W)
    assert img.encoding == "32FC1"
    assert np.array_equal(np.isnan(px), depth == 0.0)


def test_every_consumer_masks_nan_as_invalid(depth) -> None:
    nan_msg = depth_to_image_msg(depth, Header())
    mm_msg = _mm_image(depth)
    mm_depth = np.round(depth * 1000.0) / 1000.0  # what 16UC1 can represent

    # The ROS-free decoder and the message helper: NaN -> 0, like 16UC1's 0 mm.
    for decoded in (
        depth_from_image_msg(nan_msg),
        depth_to_metres("32FC1", W, H, nan_msg.step, nan_msg.is_bigendian, bytes(nan_msg.data)),
    ):
        assert not np.any(np.isnan(decoded))
        np.testing.assert_array_equal(decoded, depth)
    np.testing.assert_allclose(depth_from_image_msg(mm_msg), mm_depth, atol=1e-6)

    # The actor's depth observation (downsampled like the artifact's similarity input).
    model = SimpleNamespace(intrinsics=None, downsample=2)
    from_nan = depth_to_observation(nan_msg, model)
    from_zero = depth_to_observation(
        Image(
            height=H,
            width=W,
            encoding="32FC1",
            is_bigendian=0,
            step=4 * W,
            data=depth.astype("<f4").tobytes(),
        ),
        model,
    )
    assert not np.any(np.isnan(from_nan))
    np.testing.assert_array_equal(from_nan, from_zero)
    np.testing.assert_allclose(depth_to_observation(mm_msg, model), from_zero, atol=1e-3)
    assert np.array_equal(depth_to_observation(mm_msg, model) == 0, from_zero == 0)

    # The evaluation's dataset reader.
    ev_model = SimpleNamespace(sensor_type="depth", observations=np.zeros((1, 1, H, W)))
    assist = SimpleNamespace(sensor_type="depth", depth=nan_msg)
    np.testing.assert_array_equal(evaluation._observation(assist, ev_model), depth)

    # The similarity functions: a NaN image compares exactly as its 0 twin.
    twin_nan = np.where(depth == 0.0, np.nan, depth).astype(np.float32)
    other = np.roll(depth, 1, axis=1)
    depth_functions = [n for n in similarity.names() if n.startswith("depth_")]
    assert len(depth_functions) == 3  # tau4-tau6
    for name in depth_functions:
        sim = similarity.get(name)
        a = sim.matrix(np.stack([depth, other]), np.stack([depth, other]))
        b = sim.matrix(np.stack([twin_nan, other]), np.stack([twin_nan, other]))
        np.testing.assert_array_equal(a, b, err_msg=name)
