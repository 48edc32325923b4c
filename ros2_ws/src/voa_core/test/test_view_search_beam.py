"""The per-beam lidar likelihood in the view search (issue #23): the beam-by-beam evaluation of
``LidarBeamModel`` against the literal loop of its docstring, and the pose-subsample surrogate
of ``PredictedVoa`` (the search ranks on it, the reported VOA is exact)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType, SimpleNamespace

import numpy as np
import pytest

from voa_core import similarity as simlib
from voa_core import view_search as vs
from voa_core.lidar_prediction import LDS01, predict_lidar
from voa_core.objects import builtin_mesh
from voa_core.sensor_configs import look_at_yaw_pose
from voa_core.view_limits import Disc, LidarArea
from voa_core.view_search import LidarViewSpace, PredictedVoa, search_lidar_view, search_view

INF = math.inf
DROP = np.array([0.5, 0.0])
#: lidar_beam_model as fitted by ``voa calibrate`` on build/artifacts/mug_lidar (2026-12-22).
FITTED = dict(
    alpha=0.17262761013883735, lambda_short=0.05040248339093937, max_range=3.5, min_range=0.12,
    p_return_when_none=0.0013474133959113892, sigma=0.0031331593340489655,
    w_hit=0.9405159517997057, w_max=0.04616127141724411, w_rand=0.003472690355962212,
    w_short=0.009850086427087972,
)  # fmt: skip


def _sibling(name: str) -> ModuleType:
    """A test module of this directory (the literal loops of test_calibrated_likelihood)."""
    key = f"_voa_core_test_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, Path(__file__).with_name(f"{name}.py"))
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[key] = mod
        spec.loader.exec_module(mod)
    return sys.modules[key]


LIT = _sibling("test_calibrated_likelihood")


def _sector_scans(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The literal test's random scans (NaN, +inf, 0.0, -inf, too close, beyond range) framed by
    beams without any return (+inf / 0.0 in every scan), plus a beam every real scan returns on
    (the whole-column block), one only the real scans return on (predicted none) and one only
    the poses return on (real none)."""
    real, pred = LIT.random_lidar(rng, 7, 9, 17)
    n_r, n_p = real.shape[0], pred.shape[0]
    none_r = np.where(rng.random((n_r, 9)) < 0.5, INF, 0.0)
    none_p = np.where(rng.random((n_p, 9)) < 0.5, INF, 0.0)
    all_ret = rng.uniform(0.2, 0.9, (n_r, 1))
    pred_all = rng.uniform(0.2, 0.9, (n_p, 1))
    pred_all[0] = INF  # the invisible pose stays invisible
    only_real = rng.uniform(0.2, 0.9, (n_r, 1))
    only_pred = rng.uniform(0.2, 0.9, (n_p, 1))
    real = np.hstack([none_r[:, :5], real, all_ret, none_r[:, 5:], only_real, none_r[:, :1]])
    pred = np.hstack(
        [none_p[:, :5], pred, pred_all, none_p[:, 5:], np.full((n_p, 1), INF), only_pred]
    )
    return real, pred


@pytest.mark.parametrize("extra", [*LIT.LIDAR_PARAMS, {**FITTED, "max_range": 1.0}])
def test_beam_blocks_equal_the_literal_loop(extra: dict) -> None:
    rng = np.random.default_rng(7 + len(extra))
    prm = LIT.full_params(extra)
    model = simlib.get("lidar_beam_model", **prm)
    real, pred = _sector_scans(rng)
    ll_ref, lm_ref = LIT.naive_lidar(real, pred, prm)
    np.testing.assert_allclose(model.log_likelihood(real, pred), ll_ref, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(model.log_matrix(real, pred), lm_ref, rtol=1e-11, atol=1e-9)
    # The search's case: the predicted scans compared with themselves (no NaN).
    ll_self, lm_self = LIT.naive_lidar(pred, pred, prm)
    np.testing.assert_allclose(model.log_likelihood(pred, pred), ll_self, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(model.log_matrix(pred, pred), lm_self, rtol=1e-11, atol=1e-9)
    # Real scans in another order give the rows in that order (blocks scatter to their rows).
    perm = rng.permutation(real.shape[0])
    np.testing.assert_allclose(
        model.log_likelihood(real[perm], pred), ll_ref[perm], rtol=1e-11, atol=1e-9
    )


@pytest.mark.parametrize("extra", [*LIT.LIDAR_PARAMS, {**FITTED, "max_range": 1.0}])
def test_scan_and_beam_loops_each_equal_the_literal_loop(
    extra: dict, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The mixture has two loops (by real scan for few scans, by beam for many); each alone
    gives the literal loop's values, for one real scan and for all of them, and the model
    takes the scan loop for one scan and the beam loop for many."""
    rng = np.random.default_rng(11 + len(extra))
    prm = LIT.full_params(extra)
    real, pred = _sector_scans(rng)
    cls = type(simlib.get("lidar_beam_model", **prm))
    used: list[str] = []
    for name in ("_mixture_by_scan", "_mixture_by_beam"):
        loop = getattr(cls, name)

        def spy(self, *a, _loop=loop, _name=name):  # type: ignore[no-untyped-def]
            used.append(_name)
            return _loop(self, *a)

        monkeypatch.setattr(cls, name, spy)
    model = simlib.get("lidar_beam_model", **prm)
    _, lm_ref = LIT.naive_lidar(real, pred, prm)
    for rows in (slice(0, 1), slice(None)):
        got = model.log_matrix(real[rows], pred)
        np.testing.assert_allclose(got, lm_ref[rows], rtol=1e-11, atol=1e-9)
    assert used == ["_mixture_by_scan", "_mixture_by_beam"]
    # Each loop alone on both shapes: 0 takes the scan loop always, a huge factor the beam loop.
    for steps, loop in ((0, "_mixture_by_scan"), (10**9, "_mixture_by_beam")):
        monkeypatch.setattr(simlib, "_BY_SCAN_STEPS", steps)
        used.clear()
        for rows in (slice(0, 1), slice(None)):
            got = model.log_matrix(real[rows], pred)
            np.testing.assert_allclose(got, lm_ref[rows], rtol=1e-11, atol=1e-9)
        assert used == [loop, loop]


#: Object poses around the drop point (the view-search tests' own, seeded).
_poses = _sibling("test_view_search")._object_poses


@pytest.fixture(scope="module")
def mug():  # type: ignore[no-untyped-def]
    return builtin_mesh("mug")


def test_beam_matrix_of_lds01_scans_equals_the_pairwise_beam_terms(mug) -> None:  # type: ignore[no-untyped-def]
    """At the search's scale (LDS-01, 360 beams, the object on a few dozen): every entry equals
    ``alpha * sum_i beam_log_likelihood`` of the aligned pair (an independent code path), with
    noisy real scans and lost (NaN) beams."""
    tp = _poses(40, 3)
    tx = look_at_yaw_pose(np.array([[0.9, 0.05, 0.03]]), [0.5, 0.0, 0.03])
    pred = predict_lidar(mug, tp, tx, model=LDS01)[0].astype(np.float64)
    rng = np.random.default_rng(4)
    real = np.where(np.isfinite(pred), pred + rng.normal(0, 0.004, pred.shape), pred)[:25]
    real[rng.random(real.shape) < 0.05] = np.nan
    model = simlib.get("lidar_beam_model", **FITTED)
    ret = np.isfinite(pred) & (pred > 0)
    assert 10 <= ret.any(axis=0).sum() <= 60  # a sector: most beams see nothing
    for obs in (real, pred):
        ref = np.empty((obs.shape[0], pred.shape[0]))
        for j in range(pred.shape[0]):
            terms = model.beam_log_likelihood(obs, np.broadcast_to(pred[j], obs.shape))
            ref[:, j] = FITTED["alpha"] * np.nansum(terms, axis=1)
        got = model.log_likelihood(obs, pred)
        np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-9)
        assert np.ptp(got) > 1.0  # the poses are told apart
        bound = FITTED["alpha"] * model.reference_log_bound(obs).sum(axis=1)
        np.testing.assert_allclose(
            model.log_matrix(obs, pred), np.minimum(ref - bound[:, None], 0.0), atol=1e-9
        )


# -- the pose-subsample surrogate --------------------------------------------------------------
def test_systematic_subsample_weights() -> None:
    rng = np.random.default_rng(0)
    bh = rng.dirichlet(np.ones(50))
    bh[[4, 9]] = 0.0
    bh /= bh.sum()
    sel, wh, wa = vs._systematic_subsample(bh, bh, 20, 3)
    assert sel.size <= 20 and np.all(np.diff(sel) > 0) and np.all(bh[sel] > 0)
    assert wh.sum() == pytest.approx(1.0) and np.array_equal(wh, wa)
    np.testing.assert_allclose(wh * 20, np.round(wh * 20), atol=1e-9)  # counts / m
    again = vs._systematic_subsample(bh, bh, 20, 3)
    assert np.array_equal(again[0], sel) and np.array_equal(again[1], wh)
    # Two beliefs: drawn from their mean, weighted by beta / q.
    ba = np.roll(bh, 7)
    sel2, wh2, wa2 = vs._systematic_subsample(bh, ba, 20, 3)
    assert np.all(bh[sel2] + ba[sel2] > 0)
    assert wh2.sum() == pytest.approx(1.0) and wa2.sum() == pytest.approx(1.0)
    both = (bh[sel2] > 0) & (ba[sel2] > 0)
    ratio = (wh2[both] / wa2[both]) / (bh[sel2][both] / ba[sel2][both])
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)  # w_h / w_a proportional to bh / ba
    assert np.all((wh2 == 0) == (bh[sel2] == 0)) and np.all((wa2 == 0) == (ba[sel2] == 0))
    # Many draws on few poses: every pose drawn, weights the beliefs.
    sel3, wh3, _ = vs._systematic_subsample(bh, bh, 100000, 0)
    np.testing.assert_allclose(wh3, bh[sel3], atol=1e-4)


def _objective(mug, sim, n: int = 64, subsample: int = 0, seed: int = 5):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    gamma = rng.uniform(0, 1, (n, 12))
    belief = rng.dirichlet(np.ones(n))
    fn = PredictedVoa(mug, _poses(n, seed), gamma, belief, sim, sensor="lidar",
                      subsample=subsample)  # fmt: skip
    return fn, gamma, belief


def test_subsample_objective_and_its_exact_counterpart(mug) -> None:  # type: ignore[no-untyped-def]
    sim = simlib.get("lidar_beam_model", **FITTED)
    exact, gamma, belief = _objective(mug, sim)
    assert not exact.subsampled and exact.exact() is exact
    big, _, _ = _objective(mug, sim, subsample=64)  # the whole support: exact
    assert not big.subsampled and big.exact() is big
    sur, _, _ = _objective(mug, sim, subsample=20)
    assert sur.subsampled and sur.support.size <= 20
    tx = look_at_yaw_pose(np.array([[0.9, 0.1, 0.03], [0.35, -0.3, 0.03]]), [0.5, 0.0, 0.03])
    ex = sur.exact()
    assert ex is not sur and not ex.subsampled and ex.support.size == 64
    np.testing.assert_array_equal(ex(tx), exact(tx))
    # The surrogate is the VOA of the drawn poses with their weights.
    sel, w, _ = vs._systematic_subsample(belief, belief, 20, 0)
    want = PredictedVoa(mug, _poses(64, 5)[sel], gamma[sel], w, sim, sensor="lidar")(tx)
    np.testing.assert_allclose(sur(tx), want, rtol=1e-12)
    with pytest.raises(ValueError, match="subsample"):
        _objective(mug, sim, subsample=-1)


def _area() -> LidarArea:
    square = [[-0.1, -0.6], [1.1, -0.6], [1.1, 0.6], [-0.1, 0.6]]
    keep_out = [Disc(DROP, 0.15), Disc(np.array([0.0, -0.45]), 0.25)]
    return LidarArea(polygon=square, height=0.03, keep_out_discs=keep_out)


def _space() -> LidarViewSpace:
    return LidarViewSpace(_area(), DROP)


def test_subsampled_search_reports_the_exact_voa_and_is_seeded(mug) -> None:  # type: ignore[no-untyped-def]
    sim = simlib.get("lidar_beam_model", **FITTED)
    space = _space()

    def run(seed: int):  # type: ignore[no-untyped-def]
        fn, _, _ = _objective(mug, sim, subsample=20)
        res = search_view(space, fn, exact_objective=fn.exact(), n_exact=2, max_evaluations=10,
                          seed=seed)  # fmt: skip
        return fn, res

    fn, res = run(0)
    assert res.n_evaluations == 12  # 10 on the surrogate, 2 re-scored exactly
    exact, _, _ = _objective(mug, sim)
    np.testing.assert_allclose(res.voa, exact(res.sensor_pose[None])[0], rtol=1e-12, atol=1e-15)
    # ... and the chosen pose is the best of the exactly re-scored ones
    surrogate_best = np.argsort(-res.evaluated_objective, kind="stable")[:2]
    rescored = exact(space.poses(res.evaluated_params[surrogate_best]))
    assert res.voa == pytest.approx(rescored.max(), rel=1e-12)
    _, res2 = run(0)
    np.testing.assert_array_equal(res2.params, res.params)
    assert res2.voa == res.voa
    _, res3 = run(1)
    assert not np.array_equal(res3.evaluated_params, res.evaluated_params)


def _fake_lidar_model(mug, n: int = 40):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(2)
    ring = look_at_yaw_pose(
        np.array([[0.9, 0.0, 0.03], [0.5, 0.4, 0.03], [0.1, 0.1, 0.03]]), [0.5, 0.0, 0.03]
    )
    return SimpleNamespace(
        sensor_type="lidar", poi=np.array([0.5, 0.0, 0.03]), sensor_poses=ring, mesh=mug,
        pose_transforms=_poses(n, 8), grasp_scores=rng.uniform(0, 1, (n, 10)), spec={},
        lidar=None, table_z=None, intrinsics=None, downsample=1, similarity={},
    )  # fmt: skip


def test_search_lidar_view_ranks_the_beam_model_on_the_surrogate(mug, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    model = _fake_lidar_model(mug)
    belief = np.full(40, 1 / 40)
    area = _area()
    monkeypatch.setattr(vs, "BEAM_SUBSAMPLE", 16)
    beam = simlib.get("lidar_beam_model", **FITTED)
    res = search_lidar_view(model, beam, belief, area, max_evaluations=8, seed=0)
    assert res.n_evaluations == 8 + 3 + 2  # 8 searched, the 3 fixed and the best 2 re-scored
    exact = PredictedVoa.from_model(model, beam, belief)
    np.testing.assert_allclose(res.voa, exact(res.sensor_pose[None])[0], rtol=1e-12)
    np.testing.assert_allclose(res.fixed_voa, exact(model.sensor_poses), rtol=1e-12)
    # subsample=0: exact throughout; tau2 never subsamples by default
    assert search_lidar_view(model, beam, belief, area, max_evaluations=8,
                             subsample=0).n_evaluations == 8  # fmt: skip
    tau2 = simlib.get("lidar_exp_norm")
    assert search_lidar_view(model, tau2, belief, area, max_evaluations=8).n_evaluations == 8
