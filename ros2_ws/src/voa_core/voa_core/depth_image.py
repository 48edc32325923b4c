"""Depth image validation and conversion to float32 metres (REP 118), downsampling, intrinsics.

Plain functions on the fields of ``sensor_msgs/Image`` and ``sensor_msgs/CameraInfo`` (no ROS
imports), so they run the same on messages, bags and direct camera frames.

Two conventions, one rule:

* **On the wire** (``sensor_msgs/Image``, REP 118): 32FC1 carries metres with **NaN** for an
  invalid pixel (:func:`to_rep118_32fc1` encodes it); 16UC1 carries millimetres with 0 =
  invalid and is accepted on input.
* **Decoded arrays** (what :func:`depth_to_metres` returns, the artifact's predicted images, the
  similarity input): ``(h, w) float32`` metres with **0.0 = invalid**. Decoding folds NaN,
  +-inf, 0 and negative values into 0, so every consumer (actor, evaluation, dataset readers,
  similarity) masks the same pixels whatever the encoding; the similarity functions also take
  NaN as invalid directly (:mod:`voa_core.similarity`).

The conversion happens only at the message boundary, so the artifact's stored images (0 =
invalid) are unchanged.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ACCEPTED_ENCODINGS",
    "CameraIntrinsics",
    "DepthImageError",
    "DepthRejectReason",
    "DownsampleMethod",
    "SIMILARITY_DOWNSAMPLE",
    "check_intrinsics_match",
    "depth_to_metres",
    "downsample_depth",
    "intrinsics_from_camera_info",
    "scale_intrinsics",
    "to_rep118_32fc1",
]

MM_PER_M = 1000.0
# encoding -> (bytes per pixel, little-endian dtype, big-endian dtype, scale to metres)
_ENCODINGS: dict[str, tuple[int, str, str, float]] = {
    "16UC1": (2, "<u2", ">u2", 1.0 / MM_PER_M),
    "32FC1": (4, "<f4", ">f4", 1.0),
}
ACCEPTED_ENCODINGS = tuple(_ENCODINGS)


class DepthRejectReason(enum.Enum):
    """Why a depth frame (or its CameraInfo) was rejected."""

    ENCODING = "encoding"
    EMPTY = "empty"
    STEP = "step"
    SIZE = "size"
    ENDIANNESS = "endianness"
    CAMERA_INFO = "camera_info"
    NO_CAMERA_INFO = "no_camera_info"
    CAMERA_INFO_MISMATCH = "camera_info_mismatch"
    DOWNSAMPLE = "downsample"


class DepthImageError(ValueError):
    """A depth image or CameraInfo that cannot be used; ``reason`` says which check failed."""

    def __init__(self, reason: DepthRejectReason, message: str) -> None:
        super().__init__(f"{reason.value}: {message}")
        self.reason = reason


class DownsampleMethod(enum.Enum):
    """Block reduction used by :func:`downsample_depth`.

    Two uses need different rules: the similarity functions compare the artifact's predicted
    images with real ones reduced by :data:`SIMILARITY_DOWNSAMPLE` (both sides the same way,
    and every depth artifact on disk was built with it), while the helper's depth camera node
    offers the robust choices for the stream it republishes (parameter ``downsample_method``).
    """

    HALF_VALID_MEAN = "half_valid_mean"
    """Mean of the valid depths; a block with fewer than half of its pixels valid is invalid
    (0). The rule of the artifact's similarity input."""
    MIN_VALID = "min_valid"
    """Nearest valid depth in the block (conservative: a thin near obstacle is never lost)."""
    MEDIAN = "median"
    """Median of the valid depths in the block (robust to speckle, may erase thin objects)."""


#: The reduction of the similarity input: the artifact's predicted images and the real images
#: compared with them (evaluation, actor) are reduced with this rule.
SIMILARITY_DOWNSAMPLE = DownsampleMethod.HALF_VALID_MEAN


def depth_to_metres(
    encoding: str,
    width: int,
    height: int,
    step: int,
    is_bigendian: int | bool,
    data: bytes | bytearray | memoryview,
) -> NDArray[np.float32]:
    """Validate a depth image and convert it to metres with 0 = invalid.

    Parameters
    ----------
    encoding : str
        ``"16UC1"`` (uint16 millimetres, 0 = invalid) or ``"32FC1"`` (float32 metres).
    width, height : int
        Image size [pixels], both > 0.
    step : int
        Row length [bytes], >= width * bytes per pixel (rows may be padded).
    is_bigendian : int or bool
        0 / 1 as in ``sensor_msgs/Image``; both byte orders are decoded explicitly.
    data : bytes-like
        Exactly ``step * height`` bytes.

    Returns
    -------
    numpy.ndarray
        (height, width) float32 depth [m]; 0.0 where invalid (0 mm, NaN, +-inf, negative).

    Raises
    ------
    DepthImageError
        Naming the failed check: ENCODING, EMPTY, STEP, SIZE or ENDIANNESS.
    """
    if encoding not in _ENCODINGS:
        raise DepthImageError(
            DepthRejectReason.ENCODING,
            f"encoding {encoding!r} is not a REP 118 depth encoding; expected one of "
            f"{', '.join(ACCEPTED_ENCODINGS)}",
        )
    bpp, le_dtype, be_dtype, scale = _ENCODINGS[encoding]
    width, height, step = int(width), int(height), int(step)
    if width <= 0 or height <= 0:
        raise DepthImageError(DepthRejectReason.EMPTY, f"image is {width}x{height}")
    if step < width * bpp:
        raise DepthImageError(
            DepthRejectReason.STEP,
            f"step {step} B is shorter than a {width}-pixel {encoding} row ({width * bpp} B)",
        )
    if len(data) != step * height:
        raise DepthImageError(
            DepthRejectReason.SIZE,
            f"data has {len(data)} B but step * height = {step} * {height} = {step * height} B",
        )
    if is_bigendian not in (0, 1, False, True):
        raise DepthImageError(
            DepthRejectReason.ENDIANNESS, f"is_bigendian must be 0 or 1, got {is_bigendian!r}"
        )
    dtype = np.dtype(be_dtype if is_bigendian else le_dtype)
    rows = np.frombuffer(data, dtype=np.uint8).reshape(height, step)[:, : width * bpp]
    raw = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
    if encoding == "16UC1":
        return (raw.astype(np.float32) * np.float32(scale)).astype(np.float32)
    depth = raw.astype(np.float32)
    # REP 118: NaN marks an invalid 32FC1 pixel; +-inf and negatives are no depth either.
    depth[~np.isfinite(depth) | (depth < 0.0)] = 0.0
    return depth


def to_rep118_32fc1(depth: ArrayLike) -> NDArray[np.float32]:
    """Decoded depth (0 = invalid) -> the 32FC1 payload REP 118 asks for (NaN = invalid).

    Parameters
    ----------
    depth : array_like, shape (h, w)
        Metres; 0, NaN, +-inf or negative = invalid.

    Returns
    -------
    numpy.ndarray
        (h, w) float32 metres, NaN where invalid (a new array; the input is not modified).
    """
    d = np.array(depth, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        d[~(np.isfinite(d) & (d > 0.0))] = np.nan
    return d


def downsample_depth(
    depth: ArrayLike,
    factor: int,
    method: DownsampleMethod | str = SIMILARITY_DOWNSAMPLE,
) -> NDArray[np.float32]:
    """Block-wise downsampling by an integer factor that ignores invalid (0) pixels.

    Rows and columns beyond the last whole block (``h % factor``, ``w % factor``) are cropped
    at the bottom / right, which leaves the principal point's origin unchanged (see
    :func:`scale_intrinsics`). A block with no valid pixel is 0.

    Parameters
    ----------
    depth : array_like
        (..., h, w) depth image(s) [m], 0 = invalid; leading axes are a batch.
    factor : int
        Block size >= 1 (1 returns a float32 copy).
    method : DownsampleMethod or str
        ``"half_valid_mean"`` (default, :data:`SIMILARITY_DOWNSAMPLE`), ``"min_valid"`` or
        ``"median"`` (see :class:`DownsampleMethod`).

    Returns
    -------
    numpy.ndarray
        (..., h // factor, w // factor) float32 depth [m].

    Raises
    ------
    DepthImageError
        (DOWNSAMPLE) if the input is not at least 2-d, the factor is not an integer >= 1 or
        is larger than the image, or the method is unknown.
    """
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim < 2:
        raise DepthImageError(
            DepthRejectReason.DOWNSAMPLE, f"depth must be at least 2-d (..., h, w), got {d.shape}"
        )
    try:
        m = DownsampleMethod(method)
    except ValueError as exc:
        raise DepthImageError(
            DepthRejectReason.DOWNSAMPLE,
            f"unknown method {method!r}; use {[x.value for x in DownsampleMethod]}",
        ) from exc
    f = int(factor)
    if f < 1 or f != factor:
        raise DepthImageError(DepthRejectReason.DOWNSAMPLE, f"factor must be an int >= 1: {factor}")
    h, w = d.shape[-2:]
    if f > h or f > w:
        raise DepthImageError(
            DepthRejectReason.DOWNSAMPLE, f"factor {f} is larger than the {w}x{h} image"
        )
    if f == 1:
        return d.copy()
    hb, wb = h // f, w // f
    lead = d.shape[:-2]
    tiles = d[..., : hb * f, : wb * f].reshape(lead + (hb, f, wb, f))
    if m is DownsampleMethod.HALF_VALID_MEAN:
        valid_px = tiles > 0
        n_valid = valid_px.sum(axis=(-3, -1))
        total = np.where(valid_px, tiles, 0.0).sum(axis=(-3, -1))
        with np.errstate(divide="ignore", invalid="ignore"):
            mean = np.where(n_valid * 2 >= f * f, total / np.maximum(n_valid, 1), 0.0)
        return mean.astype(np.float32)
    # (..., hb, wb, f * f): the pixels of each block on the last axis
    blocks = np.moveaxis(tiles, -3, -2).reshape(lead + (hb, wb, f * f))
    valid = blocks > 0.0
    if m is DownsampleMethod.MIN_VALID:
        out = np.where(valid, blocks, np.inf).min(axis=-1)
        out[~np.isfinite(out)] = 0.0
        return out.astype(np.float32)
    # Median of the valid values: sort with invalid as +inf, then average the two middle valid
    # entries (equal for an odd count). Faster than nanmedian by avoiding NaN handling.
    srt = np.sort(np.where(valid, blocks, np.inf), axis=-1)
    count = valid.sum(axis=-1)
    lo = np.maximum(count - 1, 0) // 2  # count 0 -> index 0 (masked below)
    hi = count // 2
    mid_lo = np.take_along_axis(srt, lo[..., None], axis=-1)[..., 0]
    mid_hi = np.take_along_axis(srt, hi[..., None], axis=-1)[..., 0]
    with np.errstate(invalid="ignore"):  # inf + inf in all-invalid blocks, masked below
        out = np.where(count > 0, 0.5 * (mid_lo + mid_hi), 0.0)
    return out.astype(np.float32)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a depth image (optical frame: x right, y down, z forward).

    Pixel coordinates follow ROS/OpenCV (``sensor_msgs/CameraInfo``): integer (u, v) at pixel
    centres, (0, 0) the top-left pixel's centre; a point (X, Y, Z) in the optical frame
    projects to ``u = fx X / Z + cx``, ``v = fy Y / Z + cy``. The one intrinsics type of the
    workspace: artifacts, predicted depth, the simulated camera, drivers and messages.

    Attributes
    ----------
    width, height : int
        Image size [pixels] the intrinsics apply to, both >= 1.
    fx, fy : float
        Focal lengths [pixels], both > 0.
    cx, cy : float
        Principal point [pixels].

    Raises
    ------
    DepthImageError
        (CAMERA_INFO; a ``ValueError``) for a non-positive focal length or image size.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if not (self.fx > 0 and self.fy > 0):
            raise DepthImageError(
                DepthRejectReason.CAMERA_INFO, f"fx, fy must be > 0, got {self.fx}, {self.fy}"
            )
        if int(self.width) < 1 or int(self.height) < 1:
            raise DepthImageError(
                DepthRejectReason.CAMERA_INFO,
                f"width, height must be >= 1, got {self.width}, {self.height}",
            )

    def k_matrix(self) -> NDArray[np.float64]:
        """Return the (3, 3) float64 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view [degrees] from ``fy`` and ``height``."""
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    def scaled(self, factor: float) -> CameraIntrinsics:
        """Intrinsics of the same camera at ``factor`` times the resolution (e.g. 1/8).

        A camera mode of another resolution, not a block reduction of an image (that is
        :func:`scale_intrinsics`): the size is rounded, ``round(width * factor)``. Pixel
        centres stay consistent: ``c' = (c + 0.5) * factor - 0.5``.

        Raises
        ------
        ValueError
            If ``factor`` is not > 0.
        """
        if not factor > 0:
            raise ValueError(f"factor must be > 0, got {factor}")
        return CameraIntrinsics(
            width=int(round(self.width * factor)),
            height=int(round(self.height * factor)),
            fx=self.fx * factor,
            fy=self.fy * factor,
            cx=(self.cx + 0.5) * factor - 0.5,
            cy=(self.cy + 0.5) * factor - 0.5,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-type fields, in the order ``model.yaml`` of an artifact stores them."""
        return {
            "fx": float(self.fx),
            "fy": float(self.fy),
            "cx": float(self.cx),
            "cy": float(self.cy),
            "width": int(self.width),
            "height": int(self.height),
        }


def intrinsics_from_camera_info(
    width: int,
    height: int,
    k: Sequence[float] | NDArray[np.floating],
    *,
    binning_x: int = 0,
    binning_y: int = 0,
    roi_width: int = 0,
    roi_height: int = 0,
    roi_x_offset: int = 0,
    roi_y_offset: int = 0,
) -> CameraIntrinsics:
    """Intrinsics of the image described by a ``sensor_msgs/CameraInfo``.

    Parameters
    ----------
    width, height : int
        CameraInfo ``width``/``height`` (full calibrated resolution) [pixels].
    k : sequence of 9 float
        Row-major K matrix.
    binning_x, binning_y : int
        CameraInfo binning (0 or 1 = none); the image is ``width // binning_x`` wide and
        fx, cx are scaled like :func:`scale_intrinsics`.
    roi_width, roi_height, roi_x_offset, roi_y_offset : int
        CameraInfo ROI; only the full image (zero size, or the whole image) is supported.

    Returns
    -------
    CameraIntrinsics
        For the image as published (after binning).

    Raises
    ------
    DepthImageError
        (CAMERA_INFO) for a non-finite or non-positive focal length, a K that is not a pinhole
        matrix, a bad size, a sub-image ROI or a negative binning.
    """
    kk = np.asarray(k, dtype=np.float64).reshape(-1)
    if kk.size != 9 or not np.all(np.isfinite(kk)):
        raise DepthImageError(DepthRejectReason.CAMERA_INFO, f"K must be 9 finite numbers: {kk}")
    fx, fy, cx, cy = kk[0], kk[4], kk[2], kk[5]
    if not (fx > 0 and fy > 0):
        raise DepthImageError(
            DepthRejectReason.CAMERA_INFO,
            f"K has fx={fx}, fy={fy}: uncalibrated or invalid CameraInfo (all-zero K?)",
        )
    if kk[1] != 0.0 or kk[3] != 0.0 or kk[6] != 0.0 or kk[7] != 0.0 or kk[8] != 1.0:
        raise DepthImageError(DepthRejectReason.CAMERA_INFO, f"K is not a pinhole matrix: {kk}")
    if int(width) <= 0 or int(height) <= 0:
        raise DepthImageError(DepthRejectReason.CAMERA_INFO, f"size {width}x{height}")
    full_roi = (roi_width, roi_height) in ((0, 0), (int(width), int(height)))
    if not full_roi or roi_x_offset or roi_y_offset:
        raise DepthImageError(
            DepthRejectReason.CAMERA_INFO,
            f"ROI {roi_width}x{roi_height}+{roi_x_offset}+{roi_y_offset} is not supported",
        )
    if binning_x < 0 or binning_y < 0:
        raise DepthImageError(DepthRejectReason.CAMERA_INFO, "binning must be >= 0")
    intr = CameraIntrinsics(int(width), int(height), float(fx), float(fy), float(cx), float(cy))
    bx, by = max(1, int(binning_x)), max(1, int(binning_y))
    if bx == by == 1:
        return intr
    return _scale_xy(intr, bx, by)


def scale_intrinsics(intr: CameraIntrinsics, factor: int) -> CameraIntrinsics:
    """Intrinsics of the image produced by :func:`downsample_depth` with ``factor``.

    Block (i, j) covers original pixels i*f..i*f+f-1, whose centre is at i*f + (f-1)/2, so
    ``u' = (u + 0.5) / f - 0.5``: ``fx' = fx / f`` and ``cx' = (cx + 0.5) / f - 0.5`` (same for
    y); the size is ``width // f`` x ``height // f``.

    Raises
    ------
    DepthImageError
        (DOWNSAMPLE) if the factor is not an integer in 1..min(width, height).
    """
    f = int(factor)
    if f != factor or not 1 <= f <= min(intr.width, intr.height):
        raise DepthImageError(DepthRejectReason.DOWNSAMPLE, f"bad downsampling factor {factor}")
    return intr if f == 1 else _scale_xy(intr, f, f)


def _scale_xy(intr: CameraIntrinsics, fx_div: int, fy_div: int) -> CameraIntrinsics:
    return CameraIntrinsics(
        width=intr.width // fx_div,
        height=intr.height // fy_div,
        fx=intr.fx / fx_div,
        fy=intr.fy / fy_div,
        cx=(intr.cx + 0.5) / fx_div - 0.5,
        cy=(intr.cy + 0.5) / fy_div - 0.5,
    )


def check_intrinsics_match(intr: CameraIntrinsics, width: int, height: int) -> None:
    """Raise DepthImageError (CAMERA_INFO_MISMATCH) unless ``intr`` is for this image size."""
    if (intr.width, intr.height) != (int(width), int(height)):
        raise DepthImageError(
            DepthRejectReason.CAMERA_INFO_MISMATCH,
            f"CameraInfo is for {intr.width}x{intr.height} but the image is {width}x{height}",
        )
