"""Tests of voa_core.poses: PoseSet validation and the drop prior (appendix A)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from voa_core.pose_sets import explicit_pose_set, sampled_pose_set
from voa_core.poses import (
    AUTHORS_COV_XY,
    AUTHORS_KAPPA,
    DEFAULT_COV_XY,
    PoseSet,
    drop_prior_density,
    sample_drop_prior,
    weight_by_drop_prior,
    wrap_angle,
)


def test_pose_set_normalises_and_is_immutable() -> None:
    ps = PoseSet(
        np.array([0, 1]),
        np.array([0.0, 1.0]),
        np.array([0.1, 0.2]),
        np.array([0.3, 0.4]),
        np.array([1.0, 3.0]),
    )
    assert len(ps) == 2
    np.testing.assert_allclose(ps.weights, [0.25, 0.75])
    assert ps.category.dtype == np.int64
    with pytest.raises(ValueError):
        ps.x[0] = 5.0  # read-only array
    with pytest.raises(AttributeError):
        ps.x = np.zeros(2)  # type: ignore[misc]
    arr = ps.as_array()
    assert arr.shape == (2, 4) and arr.dtype == np.float64
    np.testing.assert_allclose(arr[1], [1, 1.0, 0.2, 0.4])
    back = PoseSet.from_array(arr, ps.weights)
    np.testing.assert_array_equal(back.category, ps.category)
    np.testing.assert_allclose(back.weights, ps.weights)
    u = PoseSet.uniform([0, 0, 2], [0, 1, 2], [0, 0, 0], [1, 1, 1])
    np.testing.assert_allclose(u.weights, [1 / 3] * 3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"x": np.zeros(3)}, "shape"),
        ({"yaw": np.array([np.nan, 0.0])}, "NaN"),
        ({"weights": np.array([-1.0, 2.0])}, ">= 0"),
        ({"weights": np.array([0.0, 0.0])}, "sum to 0"),
        ({"weights": np.array([np.inf, 1.0])}, "NaN"),
        ({"category": np.array([0.5, 1.0])}, "integral"),
        ({"category": np.array([-1, 1])}, ">= 0"),
        ({"category": np.zeros((2, 1))}, "1-D"),
    ],
)
def test_pose_set_validation(kwargs, match) -> None:
    base = {
        "category": np.array([0, 1]),
        "yaw": np.zeros(2),
        "x": np.zeros(2),
        "y": np.zeros(2),
        "weights": None,
    }
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        PoseSet(**base)


def test_pose_set_rejects_empty_and_bad_arrays() -> None:
    with pytest.raises(ValueError, match="at least one"):
        PoseSet.uniform([], [], [], [])
    with pytest.raises(ValueError, match=r"\(n, 4\)"):
        PoseSet.from_array(np.zeros((3, 3)))


def test_sampling_is_seeded_and_matches_the_prior() -> None:
    probs = np.array([0.6, 0.3, 0.1])
    cov = np.array([[0.01, 0.004], [0.004, 0.02]])
    a = sample_drop_prior(
        probs,
        [0.4, -0.1],
        20000,
        mu_yaw=[0.0, 1.0, -2.0],
        kappa=[4.0, 8.0, 0.0],
        cov_xy=cov,
        seed=7,
    )
    b = sample_drop_prior(
        probs,
        [0.4, -0.1],
        20000,
        mu_yaw=[0.0, 1.0, -2.0],
        kappa=[4.0, 8.0, 0.0],
        cov_xy=cov,
        seed=7,
    )
    np.testing.assert_array_equal(a.as_array(), b.as_array())
    np.testing.assert_allclose(a.weights, 1 / 20000)
    freq = np.bincount(a.category, minlength=3) / len(a)
    np.testing.assert_allclose(freq, probs, atol=0.015)
    xy = np.column_stack([a.x, a.y])
    np.testing.assert_allclose(xy.mean(axis=0), [0.4, -0.1], atol=0.005)
    np.testing.assert_allclose(np.cov(xy.T), cov, atol=0.001)
    assert np.all((a.yaw >= -math.pi) & (a.yaw < math.pi))
    c1 = a.yaw[a.category == 1]
    assert np.angle(np.exp(1j * c1).mean()) == pytest.approx(1.0, abs=0.03)
    # Mean resultant length of von Mises(kappa=8) is I1(8)/I0(8).
    from scipy.special import i0, i1

    assert abs(np.exp(1j * c1).mean()) == pytest.approx(i1(8.0) / i0(8.0), abs=0.01)


def test_one_default_position_covariance_in_m2() -> None:
    """The authors' constants stay available; the default position covariance is 1e-4 m^2
    (10 mm std per axis) for poses, pose_sets and the spec alike."""
    from voa_core.spec import parse_spec

    assert AUTHORS_KAPPA == 0.001
    np.testing.assert_array_equal(AUTHORS_COV_XY, 0.15 * np.eye(2))
    np.testing.assert_array_equal(DEFAULT_COV_XY, 1e-4 * np.eye(2))
    ps = sample_drop_prior([1.0], [0.0, 0.0], 5000, seed=0)
    assert np.var(ps.x) == pytest.approx(1e-4, rel=0.08)
    assert np.var(ps.y) == pytest.approx(1e-4, rel=0.08)
    ps2 = sampled_pose_set([1.0], [0.0, 0.0], 5000, seed=0)
    np.testing.assert_array_equal(ps2.x, ps.x)
    authors = sample_drop_prior([1.0], [0.0, 0.0], 5000, seed=0, cov_xy=AUTHORS_COV_XY)
    assert np.var(authors.x) == pytest.approx(0.15, rel=0.08)
    spec = parse_spec(
        {
            "object": {"builtin": "mug"},
            "gripper": {"name": "robotiq_2f85"},
            "pose_set": {"mode": "sampled", "n": 8},
            "sensor": {"type": "lidar"},
        }
    )
    np.testing.assert_array_equal(spec.data["pose_set"]["cov_xy"], DEFAULT_COV_XY)
    assert spec.data["pose_set"]["kappa"] == AUTHORS_KAPPA


def test_explicit_drop_prior_honours_mu_yaw() -> None:
    """Two poses at yaw 0 and pi, kappa 3: von Mises weights exp(3 cos(yaw - mu_yaw)), i.e.
    1 / (1 + e^6) = 0.0025 and e^6 / (1 + e^6) = 0.9975 with mu_yaw = pi, the other way round
    with mu_yaw = 0."""
    poses = [
        {"category": 0, "yaw": 0.0, "x": 0.5, "y": 0.0},
        {"category": 0, "yaw": math.pi, "x": 0.5, "y": 0.0},
    ]
    small = 1.0 / (1.0 + math.exp(6.0))
    kw = {"prior": "drop", "category_probs": [1.0], "drop_point_xy": [0.5, 0.0], "kappa": 3.0}
    flipped = explicit_pose_set(poses, 1, mu_yaw=math.pi, **kw)
    np.testing.assert_allclose(flipped.weights, [small, 1.0 - small], rtol=1e-12)
    np.testing.assert_allclose(explicit_pose_set(poses, 1, **kw).weights, [1 - small, small])
    quarter = explicit_pose_set(poses, 1, mu_yaw=math.pi / 2, **kw)
    np.testing.assert_allclose(quarter.weights, [0.5, 0.5], rtol=1e-12)


def test_explicit_pose_set_rejects_parameters_that_do_not_apply() -> None:
    poses = [{"category": 0, "yaw": 0.0, "x": 0.5, "y": 0.0}]
    for prior in ("uniform", "given"):
        for kw in ({"mu_yaw": 1.0}, {"kappa": 3.0}, {"cov_xy": 1e-4}):
            with pytest.raises(ValueError, match=f"^{next(iter(kw))}: only for prior 'drop'"):
                explicit_pose_set(poses, 1, prior=prior, **kw)
    with pytest.raises(ValueError, match=r"^poses\[0\]\.weight: only for prior 'given'"):
        explicit_pose_set([{**poses[0], "weight": 2.0}], 1)
    with pytest.raises(ValueError, match="unknown prior"):
        explicit_pose_set(poses, 1, prior="flat")


def test_density_matches_scipy() -> None:
    probs = np.array([0.2, 0.8])
    mu = np.array([[0.1, 0.2], [0.3, -0.1]])
    cov = np.array([[[0.02, 0.005], [0.005, 0.03]], [[0.05, 0.0], [0.0, 0.01]]])
    ps = PoseSet.uniform([0, 1, 1], [0.3, -2.0, 3.0], [0.15, 0.2, 0.5], [0.1, 0.0, -0.3])
    dens = drop_prior_density(ps, probs, mu, mu_yaw=[0.5, -1.0], kappa=[2.0, 0.001], cov_xy=cov)
    for i in range(3):
        c = int(ps.category[i])
        ref = (
            probs[c]
            * stats.vonmises.pdf(ps.yaw[i], [2.0, 0.001][c], loc=[0.5, -1.0][c])
            * stats.multivariate_normal.pdf([ps.x[i], ps.y[i]], mu[c], cov[c])
        )
        assert dens[i] == pytest.approx(ref, rel=1e-10)


def test_weight_by_prior_and_importance() -> None:
    ps = PoseSet.uniform([0, 0], [0.0, 0.0], [0.0, 0.3], [0.0, 0.0])
    w = weight_by_drop_prior(ps, [1.0], [0.0, 0.0], cov_xy=0.01 * np.eye(2))
    ratio = math.exp(-0.5 * 0.09 / 0.01)
    np.testing.assert_allclose(w.weights, [1 / (1 + ratio), ratio / (1 + ratio)])
    q = weight_by_drop_prior(
        ps, [1.0], [0.0, 0.0], cov_xy=0.01 * np.eye(2), proposal_density=[1.0, ratio]
    )
    np.testing.assert_allclose(q.weights, [0.5, 0.5])
    far = PoseSet.uniform([0], [0.0], [1e3], [0.0])
    with pytest.raises(ValueError, match="zero prior density"):
        weight_by_drop_prior(far, [1.0], [0.0, 0.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"category_probs": [0.5, -0.5]}, ">= 0"),
        ({"category_probs": [[1.0]]}, "1-D"),
        ({"drop_point_xy": [0.0, 0.0, 0.0]}, "drop_point_xy"),
        ({"drop_point_xy": [np.nan, 0.0]}, "NaN"),
        ({"kappa": -1.0}, "kappa"),
        ({"kappa": [1.0, 2.0, 3.0]}, "kappa"),
        ({"mu_yaw": np.nan}, "NaN"),
        ({"cov_xy": np.eye(3)}, "cov_xy"),
        ({"cov_xy": np.array([[1.0, 0.5], [0.0, 1.0]])}, "symmetric"),
        ({"cov_xy": np.array([[1.0, 2.0], [2.0, 1.0]])}, "positive definite"),
        ({"n": 0}, "positive integer"),
    ],
)
def test_prior_bad_input(kwargs, match) -> None:
    args = {"category_probs": [0.5, 0.5], "drop_point_xy": [0.0, 0.0], "n": 4}
    args.update(kwargs)
    n = args.pop("n")
    with pytest.raises(ValueError, match=match):
        sample_drop_prior(args.pop("category_probs"), args.pop("drop_point_xy"), n, **args)


def test_density_rejects_unknown_category() -> None:
    ps = PoseSet.uniform([3], [0.0], [0.0], [0.0])
    with pytest.raises(ValueError, match="categories"):
        drop_prior_density(ps, [0.5, 0.5], [0.0, 0.0])


def test_wrap_angle() -> None:
    np.testing.assert_allclose(
        wrap_angle([math.pi, -math.pi, 3 * math.pi / 2, 0.1]),
        [-math.pi, -math.pi, -math.pi / 2, 0.1],
    )
