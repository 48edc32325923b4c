"""``voa calibrate`` over several split seeds, and the diagnosis of a reliability miss (#21).

Usage::

    .venv/bin/python bench/calibration_seeds.py ART BAG [--seeds 0 1 2] [--drop-category C]

``ART`` is an *uncalibrated* copy of the artifact (nothing is written into it). Per seed it
prints the held-out log-loss of the fitted model and of the best tau, top-1 and the largest
reliability deviation (bins >= 30 entries), for:

- ``all``: every reading (what ``voa calibrate`` does);
- ``grid`` / ``drops``: the grid's or the drops' readings only;
- ``no-cat-C-drops`` (with ``--drop-category C``): every reading but the drops that came to
  rest in category C (to test whether those readings are the outliers);
- ``brier``: the same fit with the exponent chosen by the Brier score of the training
  posteriors instead of their log-loss (a proper score that weighs a confidently wrong reading
  less);
- ``edge`` (lidar): ``p_return_when_none`` replaced by the frequency of a real return on the
  beams predicted empty that are next to a predicted return (+-1 beam), exponent by log-loss:
  what an edge-aware spurious-return category would give (the global frequency is dominated by
  the background beams, which cancel in the posterior).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from scipy.optimize import minimize_scalar

from voa_core import likelihood_fit as lf
from voa_core import similarity
from voa_core.artifact import load_artifact
from voa_core.calibration import (
    _em,
    _max_depth,
    _real_input,
    calibrate,
    max_reliability_deviation,
    pose_split,
    reading_log_likelihood,
)
from voa_core.evaluation import Readings, load_dataset


def _subset(ds, mask):  # type: ignore[no-untyped-def]
    r = ds.readings
    rr = Readings(
        r.config[mask], r.nearest[mask], r.off_grid[mask], r.true_pose[mask], r.observations[mask]
    )
    return dataclasses.replace(ds, readings=rr)


def _brier_alpha(ll: np.ndarray, t: np.ndarray, prior: np.ndarray) -> float:
    def loss(a: float) -> float:
        lp, _ = lf.log_posterior(ll, prior, a)
        p = np.exp(lp)
        p[np.arange(t.size), t] -= 1.0
        return float((p**2).sum(axis=1).mean())

    return float(minimize_scalar(loss, bounds=(1e-4, 1.0), method="bounded").x)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("artifact")
    ap.add_argument("bag")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--holdout", type=float, default=0.3)
    ap.add_argument("--drop-category", type=int, default=None)
    args = ap.parse_args()
    model = load_artifact(args.artifact)
    ds = load_dataset(args.bag, model)
    r = ds.readings
    assert r is not None
    cat = r.true_pose[:, 0].astype(int)
    subsets = {"all": np.ones(len(r), bool), "grid": ~r.off_grid, "drops": r.off_grid}
    if args.drop_category is not None:
        subsets[f"no-cat-{args.drop_category}-drops"] = ~(r.off_grid & (cat == args.drop_category))
    pred = np.asarray(model.similarity_input())
    real = _real_input(model, r.observations)
    prior = np.asarray(model.pose_set.weights)
    for seed in args.seeds:
        for name, mask in subsets.items():
            res = calibrate(model, _subset(ds, mask), holdout=args.holdout, seed=seed)
            best = min(t.log_loss for t in res.tau_metrics.values())
            m = res.metrics
            print(
                f"seed {seed} {name:16s} n_test {res.provenance['n_test']:4d} alpha "
                f"{res.params['alpha']:.3f} log-loss {m.log_loss:.3f} (best tau {best:.3f}) "
                f"top1 {m.top1:.3f} maxdev {max_reliability_deviation(m.reliability):.3f}",
                flush=True,
            )
        # Brier exponent, same EM (all training readings) and same test readings as 'all'.
        test = pose_split(model.n_poses, args.holdout, seed)[r.nearest]
        train = ~test
        md = _max_depth(pred, real) if model.sensor_type == "depth" else 2.0
        params, _ = _em(res.name, model, real[train], pred[r.config[train], r.nearest[train]], md)
        sim1 = similarity.get(res.name, **{**params, "alpha": 1.0})
        ll = reading_log_likelihood(sim1, pred, real, r.config)
        a = _brier_alpha(ll[train], r.nearest[train], prior)
        m = lf.posterior_metrics(ll[test], r.nearest[test], prior, exponent=a)
        print(
            f"seed {seed} {'brier':16s} n_test {int(test.sum()):4d} alpha {a:.3f} log-loss "
            f"{m.log_loss:.3f} top1 {m.top1:.3f} "
            f"maxdev {max_reliability_deviation(m.reliability):.3f}",
            flush=True,
        )
        if model.sensor_type != "lidar":
            continue
        assert model.lidar is not None
        hi = float(model.lidar.range_max)
        pt = pred[r.config[train], r.nearest[train]]
        pr = np.isfinite(pt) & (pt > 0) & (pt <= hi)
        o = real[train]
        rr = np.isfinite(o) & (o > 0) & (o <= hi)
        edge = (np.roll(pr, 1, axis=1) | np.roll(pr, -1, axis=1)) & ~pr & ~np.isnan(o)
        p_edge = float(rr[edge].mean())
        sim_e = similarity.get(res.name, **{**params, "alpha": 1.0, "p_return_when_none": p_edge})
        ll = reading_log_likelihood(sim_e, pred, real, r.config)
        a = lf.fit_exponent(ll[train], r.nearest[train], prior).alpha
        m = lf.posterior_metrics(ll[test], r.nearest[test], prior, exponent=a)
        print(
            f"seed {seed} {'edge':16s} n_test {int(test.sum()):4d} alpha {a:.3f} log-loss "
            f"{m.log_loss:.3f} top1 {m.top1:.3f} "
            f"maxdev {max_reliability_deviation(m.reliability):.3f} (p_return_when_none "
            f"{params['p_return_when_none']:.4f} -> {p_edge:.4f} next to a return)",
            flush=True,
        )


if __name__ == "__main__":
    main()
