"""Depth validation: REP 118 conversion, every rejection path, downsampling, intrinsics."""

from __future__ import annotations

import numpy as np
import pytest

from voa_core.depth_image import (
    SIMILARITY_DOWNSAMPLE,
    CameraIntrinsics,
    DepthImageError,
    DepthRejectReason,
    DownsampleMethod,
    check_intrinsics_match,
    depth_to_metres,
    downsample_depth,
    intrinsics_from_camera_info,
    scale_intrinsics,
)

K_REALSENSE = [901.41, 0.0, 644.32, 0.0, 901.41, 362.86, 0.0, 0.0, 1.0]


def _reason(excinfo: pytest.ExceptionInfo[DepthImageError]) -> DepthRejectReason:
    return excinfo.value.reason


# --- conversion ---------------------------------------------------------------------------------
def test_16uc1_millimetres_little_and_big_endian_with_row_padding() -> None:
    mm = np.array([[0, 1000, 65535], [250, 1, 4000]], dtype=np.uint16)
    for big in (0, 1):
        rows = mm.astype(">u2" if big else "<u2").tobytes()
        padded = b"".join(rows[i * 6 : (i + 1) * 6] + b"\xee\xee" for i in range(2))
        out = depth_to_metres("16UC1", 3, 2, 8, big, padded)
        assert out.dtype == np.float32 and out.shape == (2, 3)
        np.testing.assert_allclose(out, mm * 1e-3, rtol=1e-6)
        assert out[0, 0] == 0.0


def test_32fc1_metres_invalid_values_become_zero() -> None:
    m = np.array([[1.5, np.nan, np.inf], [-np.inf, -0.2, 0.0]], dtype=np.float32)
    out = depth_to_metres("32FC1", 3, 2, 12, 0, m.tobytes())
    np.testing.assert_array_equal(out, [[1.5, 0, 0], [0, 0, 0]])
    out_be = depth_to_metres("32FC1", 3, 2, 12, True, m.astype(">f4").tobytes())
    np.testing.assert_array_equal(out_be, out)


@pytest.mark.parametrize(
    ("args", "reason", "match"),
    [
        (("rgb8", 2, 2, 6, 0, bytes(12)), DepthRejectReason.ENCODING, "16UC1, 32FC1"),
        (("mono16", 2, 2, 4, 0, bytes(8)), DepthRejectReason.ENCODING, "mono16"),
        (("16UC1", 0, 2, 0, 0, b""), DepthRejectReason.EMPTY, "0x2"),
        (("16UC1", 3, -1, 6, 0, b""), DepthRejectReason.EMPTY, "3x-1"),
        (("16UC1", 4, 2, 6, 0, bytes(12)), DepthRejectReason.STEP, "shorter"),
        (("32FC1", 2, 2, 4, 0, bytes(8)), DepthRejectReason.STEP, "8 B"),
        (("16UC1", 2, 2, 4, 0, bytes(7)), DepthRejectReason.SIZE, "7 B"),
        (("16UC1", 2, 2, 4, 0, bytes(9)), DepthRejectReason.SIZE, "step \\* height"),
        (("16UC1", 2, 2, 4, 2, bytes(8)), DepthRejectReason.ENDIANNESS, "0 or 1"),
    ],
)
def test_every_rejection_names_the_problem(args: tuple, reason: DepthRejectReason, match: str):
    with pytest.raises(DepthImageError, match=match) as info:
        depth_to_metres(*args)
    assert _reason(info) is reason
    assert isinstance(info.value, ValueError)
    assert str(info.value).startswith(reason.value)


# --- downsampling -------------------------------------------------------------------------------
def test_downsample_min_valid_and_median_ignore_invalid() -> None:
    d = np.array(
        [
            [1.0, 0.0, 2.0, 2.0, 9.0],
            [3.0, 5.0, 2.0, 4.0, 9.0],
            [0.0, 0.0, 1.0, 6.0, 9.0],
            [0.0, 0.0, 3.0, 0.0, 9.0],
            [9.0, 9.0, 9.0, 9.0, 9.0],
        ],
        dtype=np.float32,
    )
    lo = downsample_depth(d, 2, "min_valid")
    np.testing.assert_array_equal(lo, [[1.0, 2.0], [0.0, 1.0]])  # last row / column cropped
    med = downsample_depth(d, 2, "median")
    np.testing.assert_array_equal(med, [[3.0, 2.0], [0.0, 3.0]])
    assert lo.dtype == med.dtype == np.float32
    np.testing.assert_array_equal(downsample_depth(d, 1), d)


def test_downsample_vectorised_matches_bruteforce_on_random_image() -> None:
    rng = np.random.default_rng(3)
    d = rng.uniform(0.3, 2.0, (37, 50)).astype(np.float32)
    d[rng.random(d.shape) < 0.4] = 0.0
    f = 4
    lo = downsample_depth(d, f, "min_valid")
    med = downsample_depth(d, f, "median")
    for i in range(37 // f):
        for j in range(50 // f):
            block = d[i * f : (i + 1) * f, j * f : (j + 1) * f]
            v = block[block > 0]
            assert lo[i, j] == (v.min() if v.size else 0.0)
            assert med[i, j] == pytest.approx(np.median(v) if v.size else 0.0)


@pytest.mark.parametrize(
    ("factor", "method", "match"),
    [
        (0, "min_valid", "factor"),
        (2.5, "min_valid", "factor"),
        (9, "median", "larger"),
        (2, "mean", "unknown method"),
    ],
)
def test_downsample_rejects_bad_arguments(factor, method, match) -> None:
    with pytest.raises(DepthImageError, match=match) as info:
        downsample_depth(np.ones((8, 8), np.float32), factor, method)
    assert _reason(info) is DepthRejectReason.DOWNSAMPLE
    with pytest.raises(DepthImageError, match="2-d"):
        downsample_depth(np.ones(8, np.float32), 2)


def test_downsample_default_is_the_similarity_rule_and_batches_match_single_images() -> None:
    rng = np.random.default_rng(5)
    batch = rng.uniform(0.3, 2.0, (2, 3, 12, 10)).astype(np.float32)
    batch[rng.random(batch.shape) < 0.45] = 0.0
    assert SIMILARITY_DOWNSAMPLE is DownsampleMethod.HALF_VALID_MEAN
    for method in DownsampleMethod:
        out = downsample_depth(batch, 3, method)
        assert out.shape == (2, 3, 4, 3) and out.dtype == np.float32
        for i in range(2):
            for j in range(3):
                np.testing.assert_array_equal(out[i, j], downsample_depth(batch[i, j], 3, method))
    np.testing.assert_array_equal(
        downsample_depth(batch, 3), downsample_depth(batch, 3, "half_valid_mean")
    )
    block = np.array([[1.0, 3.0], [0.0, 0.0]], np.float32)  # 2 of 4 valid: kept, mean 2
    np.testing.assert_array_equal(downsample_depth(block, 2), [[2.0]])
    block[0, 1] = 0.0  # 1 of 4 valid: invalid
    np.testing.assert_array_equal(downsample_depth(block, 2), [[0.0]])


def test_camera_intrinsics_validate_and_keep_the_artifact_field_order() -> None:
    intr = CameraIntrinsics(width=160, height=90, fx=112.7, fy=112.6, cx=80.3, cy=45.1)
    assert list(intr.to_dict()) == ["fx", "fy", "cx", "cy", "width", "height"]
    assert CameraIntrinsics(**intr.to_dict()) == intr
    assert intr.fovy_deg == pytest.approx(np.degrees(2 * np.arctan(45 / 112.6)))
    half = intr.scaled(0.5)
    assert (half.width, half.height, half.fx) == (80, 45, 112.7 / 2)
    for bad in ({"fx": 0.0}, {"fy": -1.0}, {"width": 0}):
        with pytest.raises(DepthImageError, match="must be") as info:
            CameraIntrinsics(**(intr.to_dict() | bad))
        assert _reason(info) is DepthRejectReason.CAMERA_INFO


# --- intrinsics ---------------------------------------------------------------------------------
def test_intrinsics_from_camera_info_and_k_matrix() -> None:
    intr = intrinsics_from_camera_info(1280, 720, K_REALSENSE)
    assert intr == CameraIntrinsics(1280, 720, 901.41, 901.41, 644.32, 362.86)
    np.testing.assert_allclose(intr.k_matrix().reshape(-1), K_REALSENSE)
    full_roi = intrinsics_from_camera_info(1280, 720, K_REALSENSE, roi_width=1280, roi_height=720)
    assert full_roi == intr


def test_scaled_intrinsics_project_block_centres_consistently() -> None:
    intr = intrinsics_from_camera_info(1280, 720, K_REALSENSE)
    f = 4
    small = scale_intrinsics(intr, f)
    assert (small.width, small.height) == (320, 180)
    # a 3-d point projecting to original pixel u lands at (u + 0.5) / f - 0.5 downsampled
    pts = np.array([[0.1, -0.05, 1.0], [-0.3, 0.2, 0.7]])
    uv = pts[:, :2] / pts[:, 2:] * [intr.fx, intr.fy] + [intr.cx, intr.cy]
    uv_small = pts[:, :2] / pts[:, 2:] * [small.fx, small.fy] + [small.cx, small.cy]
    np.testing.assert_allclose(uv_small, (uv + 0.5) / f - 0.5)
    assert scale_intrinsics(intr, 1) == intr
    binned = intrinsics_from_camera_info(1280, 720, K_REALSENSE, binning_x=2, binning_y=2)
    assert binned == scale_intrinsics(intr, 2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"k": [0.0] * 9}, "uncalibrated"),
        ({"k": K_REALSENSE[:8]}, "9 finite"),
        ({"k": [float("nan")] + K_REALSENSE[1:]}, "9 finite"),
        ({"k": K_REALSENSE[:1] + [0.5] + K_REALSENSE[2:]}, "pinhole"),
        ({"width": 0}, "size"),
        ({"roi_width": 100, "roi_height": 100}, "ROI"),
        ({"roi_x_offset": 4}, "ROI"),
        ({"binning_x": -1}, "binning"),
    ],
)
def test_camera_info_rejections(kwargs: dict, match: str) -> None:
    args = {"width": 1280, "height": 720, "k": K_REALSENSE} | kwargs
    with pytest.raises(DepthImageError, match=match) as info:
        intrinsics_from_camera_info(**args)
    assert _reason(info) is DepthRejectReason.CAMERA_INFO


def test_scale_and_match_errors() -> None:
    intr = intrinsics_from_camera_info(1280, 720, K_REALSENSE)
    with pytest.raises(DepthImageError, match="factor"):
        scale_intrinsics(intr, 0)
    with pytest.raises(DepthImageError, match="factor"):
        scale_intrinsics(intr, 721)
    check_intrinsics_match(intr, 1280, 720)
    with pytest.raises(DepthImageError, match="640x480") as info:
        check_intrinsics_match(intr, 640, 480)
    assert _reason(info) is DepthRejectReason.CAMERA_INFO_MISMATCH
