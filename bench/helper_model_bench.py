"""Benchmark of the helper's own model (issue #15). Every figure is a ratio measured in this run.

Problem (synthetic, seeded): a lidar model of |X| = 16 configurations, |P| = 256 poses,
|G| = 96 grasps, 360 beams per scan. Each configuration sees the object on a window of 40
beams (an object of ~0.25 m at ~0.4 m); a pose's ranges there are a smooth function of its
yaw and position, some poses show fewer beams (the object's extent changes with the yaw).
Grasp g succeeds best at a yaw phi_g: Gamma = 0.95 exp(-wrap(theta_p - phi_g)^2 / (2 0.35^2)).
Prior: a random Dirichlet belief. The actor's update is tau2 (``lidar_exp_norm``) with
``max_range = 1`` m; the helper's model: range noise 0.01 m, beam dropout 0.02 (NaN), the
measured-beam rule 0.8.

Cases
-----
own         ``OwnModelVoa.estimate`` (helper belief != actor belief, 32 samples per
            configuration) against the deterministic decision of the same size
            (``voa_core.voa.voa_all`` on the similarity stack, the paper's Eq. voasimple).
            Target: own < 50 ms. The ratio own / deterministic is reported.
sequential  One re-decision of the helper after an observation: its own update
            (``helper_update``), the estimate on its posterior and the actor's (which the actor
            computes and publishes, so it is not timed here), the travel cost from the sensor's
            new pose and the stop rule. Target: < 20 ms.
loop        (informational) the vectorised estimate against the literal loop
            ``own_model_voa_loop`` on a reduced size (|X| = 2, |P| = 32, 4 samples per pose
            for the loop, which does |X| |P|^2 n similarity calls).

Usage::

    .venv/bin/python bench/helper_model_bench.py          # all cases (~30 s on 2 cores)
    .venv/bin/python bench/helper_model_bench.py --quick  # fewer repeats

Exit status 0 when every target is met, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from voa_bench import best_time

from voa_core import similarity as simlib
from voa_core.belief import bayes_update
from voa_core.helper_voa import OwnModelVoa, own_model_voa_loop
from voa_core.sensing_cost import TravelCost
from voa_core.sensor_configs import lidar_ring
from voa_core.sensor_noise import StochasticSensorModel
from voa_core.sequential import next_observation
from voa_core.voa import max_voa_configuration, voa_all

N_BEAMS = 360
WINDOW = 40


def synthetic_lidar(n_x: int, n_p: int, n_g: int, seed: int) -> dict[str, np.ndarray]:
    """Predicted scans (X, P, 360) float32 [m], grasp scores (P, G), beliefs and poses."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-np.pi, np.pi, n_p)
    pos = rng.normal(0.0, 0.03, (n_p, 2))
    pred = np.full((n_x, n_p, N_BEAMS), np.inf, dtype=np.float32)
    k = np.arange(WINDOW)
    for x in range(n_x):
        start = (x * N_BEAMS // n_x) % (N_BEAMS - WINDOW)
        view = 2 * np.pi * x / n_x
        rel = yaw[:, None] - view
        r = (
            0.40
            + 0.03 * np.cos(2 * rel + k[None, :] / 6.0)
            + 0.01 * np.sin(rel + k[None, :] / 3.0)
            + pos[:, :1] * np.cos(view)
            + pos[:, 1:] * np.sin(view)
        )
        extent = (WINDOW * (0.6 + 0.4 * np.abs(np.cos(rel)))).astype(int)  # (P, 1)
        r[k[None, :] >= extent] = np.inf
        pred[x, :, start : start + WINDOW] = r
    phi = np.linspace(-np.pi, np.pi, n_g, endpoint=False)
    d = np.angle(np.exp(1j * (yaw[:, None] - phi[None, :])))
    gamma = 0.95 * np.exp(-(d**2) / (2 * 0.35**2))
    return {
        "pred": pred,
        "gamma": gamma,
        "beta_h": rng.dirichlet(np.ones(n_p)),
        "beta_a": rng.dirichlet(np.ones(n_p)),
        "poses": lidar_ring((0.0, 0.0), 0.4, 0.05, n=n_x),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    a = ap.parse_args(argv)
    reps = 5 if a.quick else 20
    n_x, n_p, n_g, n_s = 16, 256, 96, 32
    prob = synthetic_lidar(n_x, n_p, n_g, seed=1)
    pred, gamma = prob["pred"], prob["gamma"]
    sim = simlib.get("lidar_exp_norm", max_range=1.0)
    noise = StochasticSensorModel(range_noise_std=0.01, beam_dropout=0.02)
    stack = np.stack([sim.matrix(pred[x], pred[x]) for x in range(n_x)]).astype(np.float32)
    t0 = time.perf_counter()
    model = OwnModelVoa(gamma, pred, sim, noise, deterministic_likelihood=stack)
    t_build = time.perf_counter() - t0
    b_h, b_a = prob["beta_h"], prob["beta_a"]
    ok = True
    print(f"helper_model_bench  numpy {np.__version__}  cpus {os.cpu_count()}  quick={a.quick}")

    est = model.estimate(b_h, b_a, n_samples=n_s, seed=0)
    t_own = best_time(lambda: model.estimate(b_h, b_a, n_samples=n_s, seed=0), reps)
    t_det = best_time(lambda: voa_all(b_a, gamma, stack), reps)
    c_own = best_time(
        lambda: model.estimate(b_h, b_a, n_samples=n_s, seed=0), reps, time.process_time
    )
    c_det = best_time(lambda: voa_all(b_a, gamma, stack), reps, time.process_time)
    good = t_own < 0.050
    ok &= good
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cpus")
    print(
        f"[own]        |X|={n_x} |P|={n_p} |G|={n_g} B={N_BEAMS}, {n_s} samples/config: "
        f"own-model estimate {1e3 * t_own:.1f} ms (target < 50 ms) {'PASS' if good else 'FAIL'}; "
        f"deterministic voa_all {1e3 * t_det:.1f} ms -> ratio {t_own / t_det:.2f}x; CPU time "
        f"{1e3 * c_own:.1f} ms vs {1e3 * c_det:.1f} ms; "
        f"construction {1e3 * t_build:.0f} ms (once per artifact); median stderr "
        f"{np.median(est.stderr):.4f}, max |voa - deterministic| "
        f"{np.max(np.abs(est.voa - est.deterministic_voa)):.4f}"
    )

    # One re-decision after the helper sensed from the best configuration.
    x0 = max_voa_configuration(est.voa)
    obs = noise.perturb(pred[x0, [int(np.argmax(b_h))]], np.random.default_rng(9))[0]
    cost = TravelCost(base=0.01, per_metre=0.05, per_radian=0.01)
    here = prob["poses"][x0]

    # The actor updates in its own process; the helper reads the posterior it publishes.
    actor_post = bayes_update(b_a, sim.matrix(obs[None], pred[x0])[0]).posterior

    def redecide() -> object:
        helper_post = model.helper_update(b_h, obs, x0).posterior
        e = model.estimate(helper_post, actor_post, n_samples=n_s, seed=1)
        return next_observation(e.voa, cost.costs(prob["poses"], here), 1, 3)

    step = redecide()
    t_seq = best_time(redecide, reps)
    c_seq = best_time(redecide, reps, time.process_time)
    good = t_seq < 0.020
    ok &= good
    print(
        f"[sequential] re-decision after one observation (helper update, estimate on both "
        f"posteriors, travel cost, stop rule): {1e3 * t_seq:.1f} ms (target < 20 ms) "
        f"{'PASS' if good else 'FAIL'}; {t_seq / t_det:.2f}x the deterministic "
        f"decision; CPU time {1e3 * c_seq:.1f} ms; next: {step.reason} "  # type: ignore[attr-defined]
        f"{step.config_index}"  # type: ignore[attr-defined]
    )

    # The same re-decision with the paper's shared, noise-free model (helper_model: shared):
    # the VOA of Eq. voasimple on the actor's posterior, the travel cost and the stop rule.
    def redecide_shared() -> object:
        return next_observation(
            voa_all(actor_post, gamma, stack), cost.costs(prob["poses"], here), 1, 3
        )

    t_seq_shared = best_time(redecide_shared, reps)
    good_shared = t_seq_shared < 0.020
    ok &= good_shared
    print(
        f"[sequential] shared-model re-decision (VOA on the actor's posterior, travel cost, "
        f"stop rule): {1e3 * t_seq_shared:.1f} ms (target < 20 ms) "
        f"{'PASS' if good_shared else 'FAIL'}"
    )

    small = synthetic_lidar(2, 32, 16, seed=2)
    sm = OwnModelVoa(small["gamma"], small["pred"], sim, noise)
    t_vec = best_time(lambda: sm.estimate(small["beta_h"], n_samples=32 * 4, seed=0), reps)
    t_loop = best_time(
        lambda: own_model_voa_loop(
            small["gamma"], small["pred"], sim, noise, small["beta_h"], n_samples=4, seed=0
        ),
        1,
    )
    print(
        f"[loop]       |X|=2 |P|=32 |G|=16, {32 * 4} samples/config: vectorised "
        f"{1e3 * t_vec:.2f} ms, literal loop {t_loop:.2f} s -> {t_loop / t_vec:.0f}x "
        "(informational)"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
