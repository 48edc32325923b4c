"""Tests of voa_core.similarity: tau1-tau6, the beam-mask rules, empty masks, bad input."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from voa_core import similarity as sim

INF = math.inf


def naive_lidar(
    a: np.ndarray,
    b: np.ndarray,
    name: str,
    mode="either_finite",
    pen=1.0,
    margin=0.008,
    sigma=1.0,
    max_range=INF,
    min_range=0.0,
) -> float:
    """Per-beam loop transcription of the documented rules, for one pair: NaN = not measured
    (the beam is left out for both scans), 0.0 = no echo (no return), then the beam mask."""
    diffs = []
    any_a = any_b = False
    for k in range(a.shape[0]):
        ak, bk = float(a[k]), float(b[k])
        if math.isnan(ak) or math.isnan(bk):
            continue
        if not isinstance(mode, str) and not mode[k]:
            continue
        ha = math.isfinite(ak) and ak != 0.0 and min_range <= ak <= max_range
        hb = math.isfinite(bk) and bk != 0.0 and min_range <= bk <= max_range
        any_a |= ha
        any_b |= hb
        if ha and hb:
            diffs.append(abs(ak - bk))
        elif (ha or hb) and not (isinstance(mode, str) and mode == "both_finite"):
            diffs.append(pen)
    if isinstance(mode, str) and mode == "both_finite" and not diffs and (any_a or any_b):
        return 0.0
    if name == "lidar_equivalence":
        return float(all(d <= margin + 1e-6 for d in diffs))
    d2 = sum(d * d for d in diffs)
    if name == "lidar_exp_norm":
        return math.exp(-math.sqrt(d2))
    return math.exp(-d2 / (2 * sigma**2))


def random_scans(rng: np.random.Generator, n: int, beams: int = 24) -> np.ndarray:
    base = rng.uniform(0.3, 1.5, beams)
    scans = base + rng.choice([0.0, 0.004, 0.02, 0.3], size=(n, beams), p=[0.5, 0.2, 0.2, 0.1])
    scans[rng.uniform(size=(n, beams)) < 0.3] = INF
    scans[rng.uniform(size=(n, beams)) < 0.05] = np.nan
    scans[rng.uniform(size=(n, beams)) < 0.05] = 0.0  # the LDS-01 driver's "no echo"
    scans[0] = INF  # one scan without any return
    return scans


def test_registry() -> None:
    assert sim.names() == [
        "lidar_equivalence",
        "lidar_exp_norm",
        "lidar_gaussian",
        "depth_ssim_structure",
        "depth_iou",
        "depth_contour",
    ]
    for name in sim.names():
        s = sim.get(name)
        assert s.name == name
        assert s.sensor == ("lidar" if name.startswith("lidar") else "depth")
    with pytest.raises(KeyError, match="valid names: lidar_equivalence"):
        sim.get("lidar_mse")
    with pytest.raises(TypeError):
        sim.get("lidar_gaussian", sgima=1.0)


def test_tau1_margin_hand_worked() -> None:
    tau1 = sim.get("lidar_equivalence")
    a = np.array([0.5, 0.6, INF, 0.7])
    assert tau1(a, a + np.array([0.008, -0.008, 0.0, 0.0])) == 1.0  # exactly at the margin
    assert tau1(a, a + np.array([0.0, 0.0, 0.0, 0.009])) == 0.0
    assert sim.get("lidar_equivalence", margin=0.01)(a, a + 0.009) == 1.0


def test_tau1_one_sided_return_is_not_equal() -> None:
    """One scan sees the object on beam 2 and the other does not: not equivalent by default."""
    a = np.array([0.5, 0.6, INF, INF])
    b = np.array([0.5, 0.6, 0.9, INF])
    assert sim.get("lidar_equivalence")(a, b) == 0.0
    # both_finite ignores the mismatching beam ...
    assert sim.get("lidar_equivalence", beam_mask="both_finite")(a, b) == 1.0
    # ... but disjoint returns have nothing in common: similarity 0, never vacuous equality.
    c = np.array([INF, INF, 0.9, 0.9])
    for mode in ("both_finite", "either_finite"):
        for name in ("lidar_equivalence", "lidar_exp_norm", "lidar_gaussian"):
            assert sim.get(name, beam_mask=mode)(a, c) < 0.5
    # Two scans without any return are identical observations.
    e = np.full(4, INF)
    for name in ("lidar_equivalence", "lidar_exp_norm", "lidar_gaussian"):
        assert sim.get(name, beam_mask="both_finite")(e, e) == 1.0
        assert sim.get(name)(e, e) == 1.0


def test_tau2_tau3_hand_worked() -> None:
    a = np.array([1.0, 1.0, 1.0, INF])
    b = np.array([1.03, 0.96, 1.0, INF])  # norm = sqrt(0.03^2 + 0.04^2) = 0.05
    assert sim.get("lidar_exp_norm")(a, b) == pytest.approx(math.exp(-0.05))
    assert sim.get("lidar_gaussian")(a, b) == pytest.approx(math.exp(-0.0025 / 2))
    assert sim.get("lidar_gaussian", sigma=0.05)(a, b) == pytest.approx(math.exp(-0.5))
    # A one-sided beam adds miss_penalty^2 to the squared norm.
    c = b.copy()
    c[3] = 2.0
    assert sim.get("lidar_exp_norm", miss_penalty=0.5)(a, c) == pytest.approx(
        math.exp(-math.sqrt(0.0025 + 0.25))
    )
    assert sim.get("lidar_exp_norm", beam_mask="both_finite")(a, c) == pytest.approx(
        math.exp(-0.05)
    )


def test_tau1_margin_boundary_is_the_same_in_float32_and_float64() -> None:
    """1.0 vs 1.008 m is within the 8 mm margin whether the scans are float32 or float64
    (float32(1.008) - 1.0 = 0.0080000162 m)."""
    tau1 = sim.get("lidar_equivalence")
    for lo, hi, expect in [(1.0, 1.008, 1.0), (1.0, 1.0081, 0.0), (3.4, 3.392, 1.0)]:
        a64, b64 = np.array([lo, 0.5]), np.array([hi, 0.5])
        for a, b in [(a64, b64), (a64.astype(np.float32), b64.astype(np.float32))]:
            assert tau1(a, b) == expect, (lo, hi, a.dtype)
            assert tau1.matrix(a[None], b[None])[0, 0] == expect
        # a float32 prediction against a float64 real scan (the artifacts store float32)
        assert tau1(a64.astype(np.float32), b64) == expect
    assert sim.RANGE_ATOL == pytest.approx(1e-6)


def test_zero_range_is_no_echo() -> None:
    """The LDS-01 driver writes 0.0 for "no echo": it is +inf (no return), also when
    min_range is 0 (the default)."""
    a = np.array([0.5, 0.0, 0.7, 0.0])
    b = np.array([0.5, INF, 0.7, INF])
    for kw in ({}, {"min_range": 0.12}, {"beam_mask": "both_finite"}):
        assert sim.get("lidar_equivalence", **kw)(a, b) == 1.0
        assert sim.get("lidar_exp_norm", **kw)(a, b) == 1.0
        assert sim.get("lidar_gaussian", **kw)(a, b) == 1.0
    # 0.0 against a return is a one-sided beam (miss_penalty 1 m), like inf against a return.
    c = np.array([0.5, 0.9, 0.7, INF])
    assert sim.get("lidar_exp_norm")(a, c) == pytest.approx(math.exp(-1.0))
    assert sim.get("lidar_exp_norm")(a, c) == sim.get("lidar_exp_norm")(b, c)
    r, has, measured = sim.lidar_beams(a[None])
    np.testing.assert_array_equal(has[0], [True, False, True, False])
    assert measured.all() and r[0, 1] == 0.0


def test_nan_beams_are_left_out_on_both_sides() -> None:
    """A NaN (not measured) beam takes no part in the comparison: never a mismatch, never a
    return; the real scan's NaN beams are left out for every pose alike."""
    rng = np.random.default_rng(21)
    pred = rng.uniform(0.3, 0.9, (6, 16))
    pred[:, 10:] = INF
    pred[2, 4] = INF  # pose 2 sees nothing on beam 4
    real = pred[[0, 2, 5]] + rng.uniform(-0.004, 0.004, (3, 16))
    real[0, [1, 4, 11]] = np.nan  # lost beams, incl. one where other poses see nothing
    real[1, 4] = np.nan  # the only beam where pose 2 differs from the rest
    keep0 = np.ones(16, bool)
    keep0[[1, 4, 11]] = False
    for name, kw in [
        ("lidar_equivalence", {}),
        ("lidar_exp_norm", {}),
        ("lidar_gaussian", {"sigma": 0.05}),
        ("lidar_exp_norm", {"beam_mask": "both_finite"}),
    ]:
        s = sim.get(name, **kw)
        m = s.matrix(real, pred)
        # Row 0 equals the comparison with the NaN beams deleted from every scan.
        np.testing.assert_allclose(m[0], s.matrix(real[:1, keep0], pred[:, keep0])[0], atol=1e-12)
        for i in range(3):
            for j in range(6):
                assert m[i, j] == pytest.approx(
                    naive_lidar(
                        real[i],
                        pred[j],
                        name,
                        kw.get("beam_mask", "either_finite"),
                        sigma=kw.get("sigma", 1.0),
                    ),
                    abs=1e-12,
                )
    tau1 = sim.get("lidar_equivalence")
    a = np.array([0.5, np.nan, 0.7])
    assert tau1(a, np.array([0.5, 0.9, 0.7])) == 1.0  # not a one-sided beam
    assert tau1(a, np.array([0.5, INF, 0.7])) == 1.0
    assert sim.get("lidar_exp_norm")(a, np.array([0.5, 0.9, 0.71])) == pytest.approx(
        math.exp(-0.01)
    )
    # Symmetric: a NaN in either scan leaves the beam out.
    assert tau1(np.array([0.5, 0.9, 0.7]), a) == 1.0


def test_tau3_log_likelihood_does_not_underflow() -> None:
    """sigma = 0.02 m and one one-sided beam: omega = exp(-(1 + d^2) / 0.0008) underflows to 0
    for every pose, log omega does not, and the log-space Bayes update is not degenerate."""
    from voa_core.belief import bayes_update, bayes_update_log

    rng = np.random.default_rng(5)
    pred = rng.uniform(0.3, 0.9, (5, 12))
    pred[:, 8:] = INF
    obs = pred[3] + rng.uniform(-0.01, 0.01, 12)
    obs[8] = 0.6  # a return no prediction has (e.g. a cable), 1 m miss penalty
    tau3 = sim.get("lidar_gaussian", sigma=0.02)
    lin = tau3.matrix(obs[None], pred)[0]
    log = tau3.log_matrix(obs[None], pred)[0]
    assert np.all(lin == 0.0)  # linear space underflows
    expect = [
        -sum(d * d for d in diffs) / (2 * 0.02**2)
        for diffs in (
            [abs(obs[k] - pred[j, k]) if k < 8 else (1.0 if k == 8 else 0.0) for k in range(12)]
            for j in range(5)
        )
    ]
    np.testing.assert_allclose(log, expect, rtol=1e-12)
    prior = np.full(5, 0.2)
    assert bayes_update(prior, lin).degenerate
    res = bayes_update_log(prior, log)
    assert not res.degenerate and int(np.argmax(res.posterior)) == 3
    for i in range(5):  # posterior ratios are likelihood ratios
        assert res.posterior[i] / res.posterior[3] == pytest.approx(
            math.exp(expect[i] - expect[3]), rel=1e-9, abs=1e-300
        )
    assert res.log_evidence == pytest.approx(
        max(expect) + math.log(sum(0.2 * math.exp(e - max(expect)) for e in expect)), rel=1e-12
    )
    # tau2 likewise; tau1 is a hard rule: log 0 = -inf, a truly degenerate update.
    l2 = sim.get("lidar_exp_norm").log_matrix(obs[None], pred)[0]
    np.testing.assert_allclose(l2, -np.sqrt(-2 * 0.02**2 * np.array(expect)), rtol=1e-12)
    l1 = sim.get("lidar_equivalence").log_matrix(obs[None], pred)[0]
    assert np.all(l1 == -np.inf) and bayes_update_log(prior, l1).degenerate


def test_max_range_and_explicit_mask() -> None:
    a = np.array([0.5, 0.6, 2.5])  # beam 2 beyond 1 m: a wall, no object
    b = np.array([0.5, 0.6, INF])
    assert sim.get("lidar_equivalence")(a, b) == 0.0
    assert sim.get("lidar_equivalence", max_range=1.0)(a, b) == 1.0
    mask = np.array([True, True, False])
    assert sim.get("lidar_equivalence", beam_mask=mask)(a, b) == 1.0
    assert sim.get("lidar_exp_norm", beam_mask=mask)(a, b + [0.1, 0, 0]) == pytest.approx(
        math.exp(-0.1)
    )
    assert sim.get("lidar_equivalence", min_range=0.55)(a, np.array([INF, 0.6, 2.5])) == 1.0


LIDAR_NAMES = ["lidar_equivalence", "lidar_exp_norm", "lidar_gaussian"]
BEAM_MODES = ["either_finite", "both_finite", "mask"]


@pytest.mark.parametrize("name", LIDAR_NAMES)
@pytest.mark.parametrize("mode", BEAM_MODES)
def test_lidar_matrix_equals_naive_loop(name, mode, monkeypatch) -> None:
    monkeypatch.setattr(sim, "CHUNK_BYTES", 2000)  # force several chunks in tau1
    # A fixed seed per case (str hashes are randomised per interpreter run).
    rng = np.random.default_rng(100 + 10 * LIDAR_NAMES.index(name) + BEAM_MODES.index(mode))
    a = random_scans(rng, 9)
    b = np.concatenate([a[:4], random_scans(rng, 6)])
    bm = rng.uniform(size=a.shape[1]) < 0.7 if mode == "mask" else mode
    kw = {"beam_mask": bm, "miss_penalty": 0.7}
    if name == "lidar_gaussian":
        kw["sigma"] = 0.4
    s = sim.get(name, **kw)
    m = s.matrix(a, b)
    assert m.shape == (9, 10) and m.dtype == np.float64
    for i in range(9):
        for j in range(10):
            ref = naive_lidar(a[i], b[j], name, bm, 0.7, sigma=0.4)
            assert m[i, j] == pytest.approx(ref, abs=1e-9), (i, j)
            assert s(a[i], b[j]) == pytest.approx(m[i, j], abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    hnp.arrays(
        np.float64,
        (5, 12),
        elements=st.sampled_from([INF, 0.3, 0.304, 0.31, 1.0]) | st.floats(0.1, 3.0),
    )
)
def test_lidar_properties(scans) -> None:
    for name in ("lidar_equivalence", "lidar_exp_norm", "lidar_gaussian"):
        for mode in ("either_finite", "both_finite"):
            m = sim.get(name, beam_mask=mode).matrix(scans, scans)
            assert np.all((m >= 0) & (m <= 1))
            np.testing.assert_allclose(m, m.T, atol=1e-12)
            np.testing.assert_allclose(np.diag(m), 1.0, atol=1e-12)


@pytest.mark.parametrize(
    ("a", "b", "match"),
    [
        (np.ones(4), np.ones(5), "beams"),
        (np.array([0.5, -0.1]), np.ones(2), ">= 0"),
        (np.ones((2, 2)), np.ones((2, 2)), "1-D"),
        (np.array(["a", "b"]), np.ones(2), "numeric"),
    ],
)
def test_lidar_bad_input(a, b, match) -> None:
    with pytest.raises(ValueError, match=match):
        sim.get("lidar_exp_norm")(a, b)


def test_lidar_bad_matrix_input_and_params() -> None:
    s = sim.get("lidar_equivalence")
    with pytest.raises(ValueError, match=r"\(n, B\)"):
        s.matrix(np.ones(4), np.ones((2, 4)))
    with pytest.raises(ValueError, match="beam_mask has shape"):
        sim.get("lidar_gaussian", beam_mask=np.ones(3, dtype=bool)).matrix(
            np.ones((1, 4)), np.ones((1, 4))
        )
    for kw in (
        {"margin": -1.0},
        {"margin": np.nan},
        {"miss_penalty": -1.0},
        {"beam_mask": "any"},
        {"beam_mask": np.ones(3)},
        {"max_range": 0.1, "min_range": 0.2},
    ):
        with pytest.raises(ValueError):
            sim.get("lidar_equivalence", **kw)
    with pytest.raises(ValueError, match="sigma"):
        sim.get("lidar_gaussian", sigma=0.0)


def test_lidar_full_size_matrices_are_symmetric_with_unit_diagonal() -> None:
    """200 full 360-beam scans (timing is measured in bench/, not here)."""
    rng = np.random.default_rng(2)
    scans = rng.uniform(0.5, 1.0, (200, 360))
    scans[1::2] = scans[0::2] + rng.uniform(-0.45, 0.45, (100, 360))  # within the 0.5 m margin
    scans[:, 100:] = INF
    m1 = sim.get("lidar_equivalence", margin=0.5).matrix(scans, scans)
    m2 = sim.get("lidar_gaussian", sigma=0.5).matrix(scans, scans)
    assert m1.shape == m2.shape == (200, 200)
    np.testing.assert_array_equal(np.diag(m1), 1.0)
    np.testing.assert_array_equal(np.diag(m2), 1.0)
    np.testing.assert_array_equal(m1, m1.T)
    np.testing.assert_allclose(m2, m2.T, rtol=0, atol=1e-12)
    assert np.all(m1[np.arange(0, 200, 2), np.arange(1, 200, 2)] == 1.0)
    assert m1.sum() < 200 * 200 / 2
    for i, j in [(0, 1), (3, 150), (199, 42), (198, 199)]:
        assert m1[i, j] == naive_lidar(scans[i], scans[j], "lidar_equivalence", margin=0.5)
        assert m2[i, j] == pytest.approx(
            naive_lidar(scans[i], scans[j], "lidar_gaussian", sigma=0.5), rel=1e-9
        )


# ------------------------------------------------------------------------------- depth


def rect_image(h: int, w: int, r0: int, r1: int, c0: int, c1: int, depth: float = 1.0):
    img = np.zeros((h, w))
    img[r0:r1, c0:c1] = depth
    return img


def test_iou_hand_worked_and_empty_masks() -> None:
    a = rect_image(10, 10, 0, 4, 0, 4)  # 16 px
    b = rect_image(10, 10, 2, 6, 2, 6)  # 16 px, overlap 2x2 = 4, union 28
    e = np.zeros((10, 10))
    n = np.full((10, 10), np.nan)
    tau5 = sim.get("depth_iou")
    assert tau5(a, b) == pytest.approx(4 / 28)
    assert tau5(a, a) == 1.0
    assert tau5(e, n) == 1.0  # two empty masks (0 and NaN both invalid)
    assert tau5(a, e) == 0.0
    m = tau5.matrix(np.stack([a, b, e]), np.stack([a, e]))
    np.testing.assert_allclose(m, [[1, 0], [4 / 28, 0], [0, 1]])


def window_weights(size: int = 11, sigma: float = 1.5) -> list[list[float]]:
    """Normalised 2-D Gaussian window, written out from its definition."""
    half = size // 2
    g = [math.exp(-((i - half) ** 2) / (2 * sigma**2)) for i in range(size)]
    tot = sum(g)
    return [[gi * gj / tot**2 for gj in g] for gi in g]


def reflect(i: int, n: int) -> int:
    """Index into ``n`` pixels mirrored at the borders, edge pixel repeated (fedcba|abcdef)."""
    while i < 0 or i >= n:
        i = -i - 1 if i < 0 else 2 * n - i - 1
    return i


def ssim_structure_loop(a: np.ndarray, b: np.ndarray, c: float, size=11, sigma=1.5) -> float:
    """Direct windowed SSIM structure term, pixel by pixel with two-pass moments (float64)."""
    a = [[float(v) if math.isfinite(v) and v > 0 else 0.0 for v in row] for row in a]
    b = [[float(v) if math.isfinite(v) and v > 0 else 0.0 for v in row] for row in b]
    h, w = len(a), len(a[0])
    wt = window_weights(size, sigma)
    half = size // 2
    total = 0.0
    for r in range(h):
        for q in range(w):
            win = [
                (
                    wt[u][v],
                    a[reflect(r + u - half, h)][reflect(q + v - half, w)],
                    b[reflect(r + u - half, h)][reflect(q + v - half, w)],
                )
                for u in range(size)
                for v in range(size)
            ]
            ma = sum(k * x for k, x, _ in win)
            mb = sum(k * y for k, _, y in win)
            va = sum(k * (x - ma) ** 2 for k, x, _ in win)
            vb = sum(k * (y - mb) ** 2 for k, _, y in win)
            cov = sum(k * (x - ma) * (y - mb) for k, x, y in win)
            total += (cov + c) / (math.sqrt(va) * math.sqrt(vb) + c)
    return min(max(total / (h * w), 0.0), 1.0)


def ssim_structure_global_loop(a: np.ndarray, b: np.ndarray, c: float) -> float:
    """Whole-image structure term: sigma and covariance over every pixel (invalid = 0 m)."""
    xs = [float(v) if math.isfinite(v) and v > 0 else 0.0 for v in np.ravel(a)]
    ys = [float(v) if math.isfinite(v) and v > 0 else 0.0 for v in np.ravel(b)]
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sx = math.sqrt(sum((x - mx) ** 2 for x in xs) / n)
    sy = math.sqrt(sum((y - my) ** 2 for y in ys) / n)
    cov = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / n
    return min(max((cov + c) / (sx * sy + c), 0.0), 1.0)


def depth_scenes() -> np.ndarray:
    """Small float32 depth images: flat and textured objects, a noisy table at 1.4 m."""
    rng = np.random.default_rng(7)
    h, w = 20, 24
    imgs = np.zeros((8, h, w))
    imgs[0, 3:17, 4:20] = 1.4  # flat rectangle
    imgs[1, 3:17, 4:20] = rng.uniform(1.3, 1.5, (14, 16))  # textured rectangle, same place
    imgs[2] = 1.4 + rng.normal(0.0, 0.002, (h, w))  # table, 2 mm noise
    imgs[3] = imgs[2]
    imgs[3, 6:14, 8:18] -= 0.05  # an object 5 cm tall on it
    imgs[4] = imgs[2]
    imgs[4, 7:15, 8:18] -= 0.05  # the object moved by one pixel
    imgs[5] = 1.4  # flat table
    imgs[6, 5:15, 10:22] = np.linspace(0.5, 1.0, 12)[None, :]  # a slope
    imgs[6, 0, 0] = np.nan
    imgs[7] = 0.0  # nothing valid
    return imgs.astype(np.float32)


def test_ssim_structure_matches_a_direct_windowed_loop() -> None:
    """tau4 (local form) against the per-pixel definition to 1e-9, incl. flat surfaces at a
    non-zero depth where float32 moments leave a false local sd of ~3e-4 m."""
    imgs = depth_scenes()
    tau4 = sim.get("depth_ssim_structure")
    m = tau4.matrix(imgs, imgs)
    assert tau4.c == pytest.approx(4.5e-4)
    for i, j in [(1, 0), (0, 1), (2, 5), (3, 4), (2, 3), (6, 1), (6, 7), (3, 3), (5, 7)]:
        ref = ssim_structure_loop(imgs[i].astype(np.float64), imgs[j].astype(np.float64), tau4.c)
        assert m[i, j] == pytest.approx(ref, abs=1e-9), (i, j)
    np.testing.assert_allclose(np.diag(m), 1.0, atol=1e-12)
    np.testing.assert_allclose(m, m.T, atol=1e-12)
    # Different windows, one pair: the parameters reach the computation.
    t2 = sim.get("depth_ssim_structure", window=5, window_sigma=1.0, data_range=2.0)
    assert t2.c == pytest.approx(1.8e-3)
    ref = ssim_structure_loop(imgs[3].astype(np.float64), imgs[4].astype(np.float64), t2.c, 5, 1.0)
    assert t2(imgs[3], imgs[4]) == pytest.approx(ref, abs=1e-9)


def test_ssim_structure_global_form_matches_a_direct_loop() -> None:
    imgs = depth_scenes()
    tau4g = sim.get("depth_ssim_structure", form="global")
    m = tau4g.matrix(imgs, imgs)
    for i in range(len(imgs)):
        for j in range(len(imgs)):
            ref = ssim_structure_global_loop(imgs[i], imgs[j], tau4g.c)
            assert m[i, j] == pytest.approx(ref, abs=1e-9), (i, j)
    np.testing.assert_allclose(m, m.T, atol=1e-12)
    # Two small objects far apart: every window is flat in one of the images, so the local
    # form is exactly 1; the global form sees the anti-correlated images.
    far = np.stack([rect_image(20, 24, 2, 6, 2, 6), rect_image(20, 24, 14, 18, 18, 22)])
    assert sim.get("depth_ssim_structure")(far[0], far[1]) == pytest.approx(1.0, abs=1e-12)
    assert tau4g(far[0], far[1]) == pytest.approx(
        ssim_structure_global_loop(far[0], far[1], tau4g.c), abs=1e-12
    )
    assert tau4g(far[0], far[1]) < 0.05
    with pytest.raises(ValueError, match="form"):
        sim.get("depth_ssim_structure", form="mean")


def test_ssim_structure_more_than_128_hypotheses() -> None:
    """cv2 blurs at most 128 channels per call; the hypotheses are processed in parts."""
    imgs = depth_scenes()
    many = np.concatenate([imgs] * 17)  # 136 images
    m = sim.get("depth_ssim_structure").matrix(imgs[:2], many)
    np.testing.assert_allclose(m, np.tile(m[:, :8], (1, 17)), rtol=0, atol=1e-15)


def test_contour_similarity() -> None:
    tau6 = sim.get("depth_contour")
    square = rect_image(60, 60, 10, 30, 10, 30)
    moved = rect_image(60, 60, 30, 50, 35, 55)
    big = rect_image(60, 60, 5, 45, 5, 45)
    bar = rect_image(60, 60, 25, 30, 0, 60)
    disk = np.zeros((60, 60))
    yy, xx = np.mgrid[:60, :60]
    disk[(yy - 30) ** 2 + (xx - 30) ** 2 < 15**2] = 1.0
    empty = np.zeros((60, 60))
    speck = np.zeros((60, 60))
    speck[3, 3] = 1.0
    assert tau6(square, moved) == pytest.approx(1.0, abs=1e-6)  # translation invariant
    assert tau6(square, big) > 0.98  # (almost) scale invariant
    assert tau6(square, bar) < tau6(square, disk) < 1.0
    d = cv2.matchShapes(
        tau6.largest_contour(square > 0), tau6.largest_contour(bar > 0), cv2.CONTOURS_MATCH_I1, 0.0
    )
    assert tau6(square, bar) == pytest.approx(math.exp(-d))
    assert sim.get("depth_contour", k=3.0)(square, bar) == pytest.approx(math.exp(-3 * d))
    assert tau6(empty, empty) == 1.0
    assert tau6(square, empty) == 0.0
    assert tau6(speck, empty) == 1.0  # a speck has no usable contour
    assert tau6(speck, square) == 0.0


def test_contour_symmetry_depends_on_the_method() -> None:
    """I1 / I2 are symmetric in the two contours; I3 divides by the first one's moments."""
    yy, xx = np.mgrid[:60, :60]
    shapes = np.stack(
        [
            rect_image(60, 60, 10, 30, 10, 30),
            rect_image(60, 60, 25, 30, 0, 60),
            ((yy - 30) ** 2 + (xx - 30) ** 2 < 15**2).astype(float),
            ((yy - 30) ** 2 / 4 + (xx - 30) ** 2 < 12**2).astype(float),
        ]
    )
    for method in (cv2.CONTOURS_MATCH_I1, cv2.CONTOURS_MATCH_I2):
        m = sim.get("depth_contour", method=method).matrix(shapes, shapes)
        np.testing.assert_allclose(m, m.T, rtol=0, atol=1e-12)
    m3 = sim.get("depth_contour", method=cv2.CONTOURS_MATCH_I3).matrix(shapes, shapes)
    assert np.abs(m3 - m3.T).max() > 0.01


@pytest.mark.parametrize("name", ["depth_ssim_structure", "depth_iou", "depth_contour"])
def test_depth_bad_input(name) -> None:
    s = sim.get(name)
    with pytest.raises(ValueError, match="sizes differ"):
        s.matrix(np.ones((1, 4, 4)), np.ones((1, 4, 5)))
    with pytest.raises(ValueError, match=r"\(n, H, W\)"):
        s.matrix(np.ones((4, 4)), np.ones((1, 4, 4)))
    with pytest.raises(ValueError, match=">= 0"):
        s(-np.ones((4, 4)), np.ones((4, 4)))
    with pytest.raises(ValueError, match="2-D"):
        s(np.ones(4), np.ones(4))


def test_depth_bad_params() -> None:
    for name, kw in [
        ("depth_ssim_structure", {"data_range": 0.0}),
        ("depth_ssim_structure", {"window": 4}),
        ("depth_ssim_structure", {"window_sigma": -1.0}),
        ("depth_contour", {"k": 0.0}),
        ("depth_contour", {"method": 7}),
        ("depth_contour", {"min_contour_area": -1.0}),
    ]:
        with pytest.raises(ValueError):
            sim.get(name, **kw)
