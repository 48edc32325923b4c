"""Tests of voa_core.voa: hand-worked cases, the paper's FLASK example, properties, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from voa_core import voa
from voa_core.voa import (
    best_grasp,
    choose_assistance,
    chosen_grasps,
    max_voa_configuration,
    value_of_assistance,
    value_of_assistance_general,
    voa_all,
    voa_details,
    voa_reference_loop,
)

# FLASK-like grasp scores (rows = poses 0..3, columns = grasps 0..3). The paper's figure values
# are not in its text; this matrix is built to satisfy what the text states about FLASK in
# simulation: "with a uniform belief ... grasp 2 ...; if the belief associates a high
# probability to pose 2 or 3, the agent should attempt grasp 0".
FLASK = np.array(
    [
        [0.0, 0.3, 0.9, 0.1],
        [0.1, 0.6, 0.8, 0.2],
        [0.9, 0.2, 0.4, 0.0],
        [0.8, 0.1, 0.5, 0.3],
    ]
)


def argmax_grasp_loop(weights, gamma) -> int:
    """Literal g_max: expected score of every grasp by a sum over poses, the first maximum."""
    n_p, n_g = len(gamma), len(gamma[0])
    best, best_q = 0, -math.inf
    for g in range(n_g):
        q = 0.0
        for p in range(n_p):
            q += float(weights[p]) * float(gamma[p][g])
        if q > best_q:
            best, best_q = g, q
    return best


def block_similarity(labels: np.ndarray) -> np.ndarray:
    """0/1 equivalence relation: S[k, j] = 1 iff poses k and j share a label."""
    return (labels[:, None] == labels[None, :]).astype(np.float64)


# ----------------------------------------------------------------------------- hand-worked


def test_flask_uniform_belief_picks_grasp_2() -> None:
    g, e = best_grasp(np.full(4, 0.25), FLASK)
    assert g == 2
    assert e == pytest.approx((0.9 + 0.8 + 0.4 + 0.5) / 4)


@pytest.mark.parametrize(
    "belief",
    [
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.05, 0.05, 0.85, 0.05],
        [0.05, 0.05, 0.05, 0.85],
        [0.0, 0.0, 0.5, 0.5],
    ],
)
def test_flask_belief_on_pose_2_or_3_picks_grasp_0(belief: list[float]) -> None:
    assert best_grasp(belief, FLASK)[0] == 0


def test_flask_voa_hand_worked() -> None:
    """Uniform belief over the 4 FLASK poses; no help -> grasp 2, mean score 0.65.

    Config A tells {0,1} from {2,3}: rows 0,1 -> posterior uniform on {0,1}, expected scores
    (0.05, 0.45, 0.85, 0.15) -> grasp 2, scores 0.9, 0.8; rows 2,3 -> uniform on {2,3},
    (0.85, 0.15, 0.45, 0.15) -> grasp 0, scores 0.9, 0.8. With help: 0.85; VOA = 0.20.
    Config B tells {0,2} from {1,3}: both halves still choose grasp 2 -> VOA = 0.
    Config C (identity, perfect information) -> 0.85 - 0.65 = 0.20 as well.
    The helper picks config A (lowest index among the maxima).
    """
    b = np.full(4, 0.25)
    s_a = block_similarity(np.array([0, 0, 1, 1]))
    s_b = block_similarity(np.array([0, 1, 0, 1]))
    s_c = np.eye(4)
    v = voa_all(b, FLASK, np.stack([s_a, s_b, s_c]))
    np.testing.assert_allclose(v, [0.20, 0.0, 0.20], atol=1e-12)
    assert choose_assistance(v) == 0
    d = voa_details(b, FLASK, s_a)
    assert d.no_help_grasp == 2
    np.testing.assert_array_equal(d.chosen_grasp, [2, 2, 0, 0])
    assert d.expected_without_help == pytest.approx(0.65)
    assert d.expected_with_help == pytest.approx(0.85)
    np.testing.assert_allclose(d.score_with_help, [0.9, 0.8, 0.9, 0.8])
    np.testing.assert_allclose(d.posterior_confidence, [0.85, 0.85, 0.85, 0.85])
    assert not d.degenerate.any()


def test_two_pose_soft_similarity_hand_worked() -> None:
    """beta = (0.6, 0.4), Gamma = I (grasp g only works at pose g). No help: grasp 0, 0.6.

    S = [[1, .5], [.5, 1]]: true pose 0 -> posterior ∝ (0.6, 0.2) -> grasp 0, score 1; true
    pose 1 -> ∝ (0.3, 0.4) -> grasp 1, score 1. VOA = 1 - 0.6 = 0.4.
    S = [[1, .8], [.8, 1]]: true pose 1 -> ∝ (0.48, 0.4) -> grasp 0, score 0. VOA = 0.
    S = [[1, 2/3], [2/3, 1]]: true pose 1 -> ∝ (0.4, 0.4), an exact tie (0.6 * 2/3 rounds to
    0.39999999999999997) -> lowest index 0 by the tie tolerance -> VOA = 0.
    """
    b = np.array([0.6, 0.4])
    gamma = np.eye(2)
    assert value_of_assistance(b, gamma, [[1, 0.5], [0.5, 1]]) == pytest.approx(0.4)
    assert value_of_assistance(b, gamma, [[1, 0.8], [0.8, 1]]) == pytest.approx(0.0, abs=1e-15)
    s_tie = np.array([[1, 2 / 3], [2 / 3, 1]])
    assert value_of_assistance(b, gamma, s_tie) == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_array_equal(voa_details(b, gamma, s_tie).chosen_grasp, [0, 0])
    assert voa_reference_loop(b, gamma, s_tie)[0] == pytest.approx(0.0, abs=1e-15)


def test_non_transitive_margin_rule_gives_negative_voa() -> None:
    """A margin rule need not be transitive: 0 ~ 1, 1 ~ 2, but 0 !~ 2. Uniform belief,
    Gamma = [[.6, .5], [0, 1], [1, .05]]. No help: grasp 0 (1.6/3 vs 1.55/3), mean 1.6/3.
    Row 0: posterior on {0,1}: (0.6, 1.5)/2 -> grasp 1, score at pose 0 = 0.5 (loses 0.1).
    Row 1: posterior uniform on all -> grasp 0, no change.
    Row 2: posterior on {1,2}: (1.0, 1.05)/2 -> grasp 1, score at pose 2 = 0.05 (loses 0.95).
    VOA = (-0.1 + 0 - 0.95) / 3 = -0.35: reported, not clipped.
    """
    s = np.array([[1, 1, 0], [1, 1, 1], [0, 1, 1]], dtype=float)
    gamma = np.array([[0.6, 0.5], [0.0, 1.0], [1.0, 0.05]])
    b = np.full(3, 1 / 3)
    assert value_of_assistance(b, gamma, s) == pytest.approx(-0.35)
    assert voa_reference_loop(b, gamma, s)[0] == pytest.approx(-0.35)
    assert choose_assistance([value_of_assistance(b, gamma, s)]) is None


def test_degenerate_rows_keep_the_prior() -> None:
    """Row 1 of S is all zero: that observation is impossible, the actor keeps the prior and
    chooses the no-help grasp 1 (expected scores 0.45, 0.6), not argmax of an all-zero row (0).
    Row 0 -> posterior on pose 0 -> grasp 1 as well. VOA = 0, confidences (1.0, 0.6)."""
    b = np.array([0.5, 0.5])
    gamma = np.array([[0.0, 1.0], [0.9, 0.2]])
    s = np.array([[1.0, 0.0], [0.0, 0.0]])
    d = voa_details(b, gamma, s)
    np.testing.assert_array_equal(d.degenerate, [False, True])
    assert d.no_help_grasp == 1
    np.testing.assert_array_equal(d.chosen_grasp, [1, 1])
    assert d.voa == pytest.approx(0.0)
    np.testing.assert_allclose(d.posterior_confidence, [1.0, 0.6])
    assert voa_all(b, gamma, s[None])[0] == pytest.approx(0.0)
    assert voa_reference_loop(b, gamma, s)[0] == pytest.approx(0.0)
    # A row zero only where the prior is zero is also degenerate.
    b2 = np.array([1.0, 0.0])
    s2 = np.array([[0.0, 1.0], [0.0, 1.0]])
    assert voa_details(b2, gamma, s2).degenerate.all()


def test_actor_belief_differs_from_helper() -> None:
    """Helper sure of pose 1, actor sure of pose 0 (Algorithm 2 with two beliefs).
    Actor without help: grasp 0; the helper's mean score without help is Gamma[1, 0] = 0.
    Identity S, true pose 1: actor posterior ∝ S[1] * (1, 0) = 0 -> degenerate, keeps grasp 0.
    So VOA = 0 (the actor cannot be convinced). A soft S = [[1, .1], [.1, 1]] with actor
    belief (0.9, 0.1): row 1 ∝ (0.09, 0.1) -> grasp 1, score 1 -> VOA = 1.
    """
    gamma = np.eye(2)
    helper = np.array([0.0, 1.0])
    assert value_of_assistance(helper, gamma, np.eye(2), actor_belief=[1.0, 0.0]) == 0.0
    soft = np.array([[1.0, 0.1], [0.1, 1.0]])
    v = value_of_assistance(helper, gamma, soft, actor_belief=[0.9, 0.1])
    assert v == pytest.approx(1.0)
    ref = voa_reference_loop(helper, gamma, soft, actor_belief=[0.9, 0.1])
    assert ref[0] == pytest.approx(1.0)
    assert voa_all(helper, gamma, [soft], actor_belief=[0.9, 0.1])[0] == pytest.approx(1.0)


def test_choose_assistance_cost_and_ties() -> None:
    assert choose_assistance([0.1, 0.3, 0.3]) == 1
    assert choose_assistance([0.1, 0.3, 0.3], cost=0.3) is None
    assert choose_assistance([0.1, 0.3, 0.3], cost=0.2) == 1
    assert choose_assistance([0.1, 0.3, 0.3], cost=[0.0, 0.25, 0.1]) == 2
    assert choose_assistance([0.0, -0.1]) is None
    assert choose_assistance([]) is None


def test_one_tie_rule_for_every_argmax_over_configurations() -> None:
    """choose_assistance takes max_voa_configuration's rule on the net VOA: 0.3 and 0.1 + 0.2
    differ by 5.6e-17 (rounding), a tie, so the lowest index wins; np.argmax would take 2."""
    rounded = [0.0, 0.3, 0.1 + 0.2]
    assert int(np.argmax(rounded)) == 2  # float order: 0.1 + 0.2 is the larger
    assert choose_assistance(rounded) == 1
    assert max_voa_configuration(rounded) == 1
    # With a per-configuration cost the rule applies to voa - cost.
    third = 1.0 / 3.0
    assert choose_assistance([0.5, third + 0.5, 1.5 - 2 * third], cost=[0.5, 0.5, 0.5]) == 1
    assert choose_assistance([0.5, 0.7, 0.7 + 1e-9], cost=0.1) == 2  # a real difference


def test_max_voa_configuration_is_argmax_whatever_the_sign() -> None:
    """x* for the evaluation: argmax VOA, lowest index on ties (incl. rounding-level ties),
    also when no VOA is positive (choose_assistance then says None)."""
    assert max_voa_configuration([0.1, 0.3, 0.3]) == 1
    assert max_voa_configuration([0.0, 0.0, 0.0]) == 0
    assert max_voa_configuration([-0.2, -0.1, -0.1]) == 1
    assert choose_assistance([-0.2, -0.1, -0.1]) is None
    third = 1.0 / 3.0
    assert max_voa_configuration([0.1, third, 1.0 - 2.0 * third]) == 1  # 1e-17 apart: a tie
    assert max_voa_configuration([0.1, 0.3, 0.3 + 1e-9]) == 2
    for bad in ([], [[0.1]], [0.1, np.nan], [np.inf]):
        with pytest.raises(ValueError):
            max_voa_configuration(bad)


def test_chosen_grasps_with_real_observations() -> None:
    b = np.full(4, 0.25)
    g, deg = chosen_grasps(b, FLASK, block_similarity(np.array([0, 0, 1, 1])))
    np.testing.assert_array_equal(g, [2, 2, 0, 0])
    assert not deg.any()


def test_voa_all_accepts_memmap_and_generator(tmp_path) -> None:
    rng = np.random.default_rng(3)
    n, x = 20, 7
    b = rng.dirichlet(np.ones(n))
    gamma = rng.uniform(size=(n, 5))
    stack = rng.uniform(size=(x, n, n)).astype(np.float32)
    expected = np.array([value_of_assistance(b, gamma, s) for s in stack])
    mm = np.lib.format.open_memmap(
        tmp_path / "s.npy", mode="w+", dtype=np.float32, shape=stack.shape
    )
    mm[:] = stack
    mm.flush()
    ro = np.load(tmp_path / "s.npy", mmap_mode="r")
    np.testing.assert_allclose(voa_all(b, gamma, ro), expected, atol=1e-12)
    np.testing.assert_allclose(voa_all(b, gamma, (s for s in stack)), expected, atol=1e-12)
    # A tiny chunk budget forces one configuration per chunk: same answer.
    np.testing.assert_allclose(voa_all(b, gamma, ro, max_chunk_bytes=1), expected, atol=1e-12)
    assert voa_all(b, gamma, iter([])).shape == (0,)


# ------------------------------------------------------------------------------ properties

SETTINGS = settings(max_examples=60, deadline=None)


@st.composite
def problems(draw: st.DrawFn, max_p: int = 8, max_g: int = 5):
    n = draw(st.integers(1, max_p))
    g = draw(st.integers(1, max_g))
    unit = st.floats(0.0, 1.0, allow_nan=False, width=64)
    belief = draw(hnp.arrays(np.float64, n, elements=unit).filter(lambda a: a.sum() > 1e-3))
    # Quantised scores make exact ties (and near-ties after rounding) frequent.
    gamma = draw(hnp.arrays(np.float64, (n, g), elements=st.sampled_from([0.0, 0.25, 0.5, 1.0])))
    if draw(st.booleans()):
        gamma = gamma + draw(hnp.arrays(np.float64, (n, g), elements=st.floats(0, 1e-3)))
        gamma = np.clip(gamma, 0, 1)
    return belief, gamma


@SETTINGS
@given(problems(), st.data())
def test_voa_nonnegative_for_equivalence_relations(prob, data) -> None:
    belief, gamma = prob
    n = belief.shape[0]
    labels = np.array(data.draw(st.lists(st.integers(0, 3), min_size=n, max_size=n)))
    perm = np.array(data.draw(st.permutations(list(range(n)))))
    s = block_similarity(labels[perm])
    assert value_of_assistance(belief, gamma, s) >= -1e-9


@SETTINGS
@given(problems())
def test_voa_zero_when_uninformative(prob) -> None:
    belief, gamma = prob
    n = belief.shape[0]
    assert value_of_assistance(belief, gamma, np.ones((n, n))) == pytest.approx(0.0, abs=1e-12)
    assert value_of_assistance(belief, gamma, np.full((n, n), 0.3)) == pytest.approx(0.0, abs=1e-12)


@SETTINGS
@given(problems())
def test_voa_identity_is_perfect_information_gain(prob) -> None:
    belief, gamma = prob
    b = belief / belief.sum()
    n, n_g = gamma.shape
    g0 = argmax_grasp_loop(b, gamma)
    perfect = 0.0
    for p in range(n):
        perfect += b[p] * (max(gamma[p, g] for g in range(n_g)) - gamma[p, g0])
    assert value_of_assistance(b, gamma, np.eye(n)) == pytest.approx(perfect, abs=1e-9)


@SETTINGS
@given(problems(), st.data())
def test_vectorised_equals_algorithm2_loop(prob, data) -> None:
    belief, gamma = prob
    n = belief.shape[0]
    x = data.draw(st.integers(1, 4))
    elems = st.sampled_from([0.0, 0.1, 0.5, 1.0]) | st.floats(0, 1)
    stack = data.draw(hnp.arrays(np.float64, (x, n, n), elements=elems))
    actor = None
    if data.draw(st.booleans()):
        actor = data.draw(
            hnp.arrays(np.float64, n, elements=st.floats(0, 1)).filter(lambda a: a.sum() > 1e-3)
        )
    ref = voa_reference_loop(belief, gamma, stack, actor_belief=actor)
    vec = voa_all(belief, gamma, stack, actor_belief=actor)
    one = [value_of_assistance(belief, gamma, s, actor_belief=actor) for s in stack]
    gen = voa_all(belief, gamma, iter(list(stack)), actor_belief=actor, max_chunk_bytes=1)
    np.testing.assert_allclose(vec, ref, atol=1e-9)
    np.testing.assert_allclose(one, ref, atol=1e-9)
    np.testing.assert_allclose(gen, ref, atol=1e-9)
    for k, s in enumerate(stack):
        d = voa_details(belief, gamma, s, actor_belief=actor)
        assert d.voa == pytest.approx(ref[k], abs=1e-9)
        assert d.expected_with_help - d.expected_without_help == pytest.approx(d.voa, abs=1e-12)


def test_vectorised_equals_loop_on_random_larger_cases() -> None:
    rng = np.random.default_rng(11)
    for n, g, x in [(30, 6, 5), (17, 3, 3), (1, 1, 2)]:
        b = rng.dirichlet(np.ones(n))
        b[rng.uniform(size=n) < 0.2] = 0.0
        if b.sum() == 0:
            b[0] = 1.0
        gamma = rng.uniform(size=(n, g))
        stack = rng.uniform(size=(x, n, n)) * (rng.uniform(size=(x, n, n)) < 0.4)
        np.testing.assert_allclose(
            voa_all(b, gamma, stack), voa_reference_loop(b, gamma, stack), atol=1e-12
        )


# ------------------------------------------------------------------- general (Monte Carlo)


def test_general_matches_deterministic_form() -> None:
    """Deterministic sampler (observation = pose index) + likelihood = rows of S equals Eq.
    voasimple exactly, with zero standard error."""
    rng = np.random.default_rng(5)
    n = 12
    b = rng.dirichlet(np.ones(n))
    gamma = rng.uniform(size=(n, 4))
    s = rng.uniform(size=(n, n)) * (rng.uniform(size=(n, n)) < 0.5)
    res = value_of_assistance_general(
        b, b, gamma, lambda idx, r: idx.copy(), lambda obs: s[obs], n_samples=3, seed=0
    )
    assert res.voa == pytest.approx(value_of_assistance(b, gamma, s), abs=1e-12)
    assert res.stderr == pytest.approx(0.0, abs=1e-12)


def test_general_monte_carlo_converges_to_exact_discrete_value() -> None:
    """Discrete observation model: o in {0, 1, 2} with confusion C[p, o] = P(o | p). The exact
    VOA is sum_p beta_h(p) sum_o C[p, o] Gamma[p, g(o)] - sum_p beta_h(p) Gamma[p, g0], with
    g(o) = argmax_g sum_j C[j, o] beta_a(j) Gamma[j, g]."""
    conf = np.array([[0.8, 0.15, 0.05], [0.1, 0.8, 0.1], [0.05, 0.25, 0.7]])
    gamma = np.array([[0.9, 0.1], [0.2, 0.7], [0.3, 0.6]])
    b_h = np.array([0.5, 0.3, 0.2])
    b_a = np.array([0.4, 0.4, 0.2])
    g0 = argmax_grasp_loop(b_a, gamma)
    g_o = [argmax_grasp_loop([conf[j, o] * b_a[j] for j in range(3)], gamma) for o in range(3)]
    exact = sum(b_h[p] * conf[p, o] * gamma[p, g_o[o]] for p in range(3) for o in range(3))
    exact -= sum(b_h[p] * gamma[p, g0] for p in range(3))

    def sample(idx: np.ndarray, r: np.random.Generator) -> np.ndarray:
        u = r.uniform(size=idx.shape[0])
        return (u[:, None] > np.cumsum(conf[idx], axis=1)).sum(axis=1)

    res = value_of_assistance_general(
        b_h, b_a, gamma, sample, lambda o: conf[:, o].T, n_samples=4000, seed=1, max_batch=1000
    )
    assert abs(res.voa - exact) < 4 * res.stderr + 1e-9
    assert res.stderr < 0.01
    again = value_of_assistance_general(
        b_h, b_a, gamma, sample, lambda o: conf[:, o].T, n_samples=4000, seed=1
    )
    assert again.voa == res.voa  # seeded: reproducible


def test_general_stderr_is_undefined_with_one_sample() -> None:
    rng = np.random.default_rng(8)
    n = 6
    b = rng.dirichlet(np.ones(n))
    gamma = rng.uniform(size=(n, 3))
    s = rng.uniform(size=(n, n))
    res = value_of_assistance_general(
        b, b, gamma, lambda idx, r: idx.copy(), lambda obs: s[obs], n_samples=1, seed=0
    )
    assert math.isnan(res.stderr)
    assert res.voa == pytest.approx(value_of_assistance(b, gamma, s), abs=1e-12)
    two = value_of_assistance_general(
        b, b, gamma, lambda idx, r: idx.copy(), lambda obs: s[obs], n_samples=2, seed=0
    )
    assert two.stderr == 0.0  # a deterministic sampler: no spread


def test_general_with_log_likelihoods_far_below_underflow() -> None:
    """Log-likelihoods -1000 - 5 * |p - o| (o = the true pose index): exp() is 0 everywhere,
    so the linear form keeps the prior (VOA 0); in log space the actor identifies the pose and
    the VOA is the perfect-information gain."""
    gamma = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    b = np.array([0.4, 0.3, 0.2, 0.1])
    idx = np.arange(4)

    def log_lik(obs: np.ndarray) -> np.ndarray:
        return -1000.0 - 5.0 * np.abs(obs[:, None] - idx[None, :]).astype(np.float64)

    perfect = 0.0
    g0 = argmax_grasp_loop(b, gamma)
    for p in range(4):
        perfect += b[p] * (max(gamma[p]) - gamma[p, g0])
    res = value_of_assistance_general(
        b, b, gamma, lambda i, r: i.copy(), log_lik, n_samples=2, log_likelihood=True
    )
    assert res.voa == pytest.approx(perfect, abs=1e-12) and res.degenerate_fraction == 0.0
    lin = value_of_assistance_general(
        b, b, gamma, lambda i, r: i.copy(), lambda o: np.exp(log_lik(o)), n_samples=2
    )
    assert lin.voa == 0.0 and lin.degenerate_fraction == pytest.approx(1.0)


#: The issue-#21 case: three poses, grasp 1 succeeds at poses 0 and 1, grasp 0 at pose 2.
SHARP_GAMMA = np.array([[0.0, 1.0], [0.0, 1.0], [1.0, 0.0]])
#: The actor has ruled pose 0 out; the helper believes it most.
SHARP_ACTOR = np.array([0.0, 0.4, 0.6])
SHARP_HELPER = np.array([0.8, 0.0, 0.2])
#: log p(o_k | p_j) of a sharp likelihood (tau3 with sigma = 1 mm on one beam, ranges 0.5,
#: 0.545, 0.6 m: -d^2 / 2 sigma^2): every off-diagonal entry is below exp's range.
SHARP_LOG = -np.square(
    np.subtract.outer(np.array([0.5, 0.545, 0.6]), np.array([0.5, 0.545, 0.6]))
) / (2 * 0.001**2)


def test_general_sharp_likelihood_peaking_at_a_ruled_out_pose() -> None:
    """By hand: the actor's prior (0, 0.4, 0.6) picks grasp 0 (0.6 > 0.4). True pose 0
    (helper weight 0.8): the row (0, -1012.5, -5000) peaks at the ruled-out pose 0; over the
    supported poses the posterior is all on pose 1 (e^-1012.5 * 0.4 vs e^-5000 * 0.6), the
    actor picks grasp 1, gain Gamma[0, 1] - Gamma[0, 0] = 1. True pose 2 (weight 0.2): the
    posterior is on pose 2, grasp 0, gain 0. VOA = 0.8 * 1 + 0.2 * 0 = 0.8. Scaling the row
    by its maximum over all poses rounds the supported entries to 0: a "degenerate" update,
    grasp 0, VOA 0."""
    assert SHARP_LOG[0, 1] == pytest.approx(-1012.5) and SHARP_LOG[0, 2] == pytest.approx(-5000)
    res = value_of_assistance_general(
        SHARP_HELPER,
        SHARP_ACTOR,
        SHARP_GAMMA,
        lambda idx, rng: idx.copy(),
        lambda obs: SHARP_LOG[obs],
        n_samples=3,
        seed=0,
        log_likelihood=True,
    )
    assert res.voa == pytest.approx(0.8, abs=1e-12)
    assert res.stderr == 0.0 and res.degenerate_fraction == 0.0


def test_general_rejects_bad_callables() -> None:
    b = np.full(3, 1 / 3)
    gamma = np.eye(3)
    with pytest.raises(ValueError, match="returned"):
        value_of_assistance_general(b, b, gamma, lambda i, r: i[:-1], lambda o: np.ones((2, 3)))
    with pytest.raises(ValueError, match="shape"):
        value_of_assistance_general(b, b, gamma, lambda i, r: i, lambda o: np.ones((len(o), 2)))
    with pytest.raises(ValueError, match="NaN"):
        value_of_assistance_general(
            b, b, gamma, lambda i, r: i, lambda o: np.full((len(o), 3), np.nan)
        )
    with pytest.raises(ValueError, match="negative"):
        value_of_assistance_general(b, b, gamma, lambda i, r: i, lambda o: -np.ones((len(o), 3)))
    with pytest.raises(ValueError):
        value_of_assistance_general(b, b, gamma, lambda i, r: i, lambda o: np.eye(3)[o], 0)


# ------------------------------------------------------------------------------- bad input

B3 = np.full(3, 1 / 3)
G3 = np.eye(3)
S3 = np.eye(3)


@pytest.mark.parametrize(
    ("belief", "gamma", "match"),
    [
        ([0.5, 0.5], G3, "length"),
        ([[1 / 3] * 3], G3, "1-D"),
        ([np.nan, 0.5, 0.5], G3, "NaN"),
        ([-0.1, 0.6, 0.5], G3, "negative"),
        ([0.0, 0.0, 0.0], G3, "sums to 0"),
        (B3, np.ones(3), "matrix"),
        (B3, np.full((3, 2), np.nan), "NaN"),
        (B3, np.full((3, 2), 1.5), r"\[0, 1\]"),
        (B3, -np.ones((3, 2)), r"\[0, 1\]"),
        (B3, np.zeros((3, 0)), "non-empty"),
    ],
)
def test_bad_beliefs_and_scores_rejected_everywhere(belief, gamma, match) -> None:
    with pytest.raises(ValueError, match=match):
        best_grasp(belief, gamma)
    with pytest.raises(ValueError, match=match):
        value_of_assistance(belief, gamma, S3)
    with pytest.raises(ValueError, match=match):
        voa_all(belief, gamma, S3[None])
    with pytest.raises(ValueError, match=match):
        voa_details(belief, gamma, S3)
    with pytest.raises(ValueError, match=match):
        voa_reference_loop(belief, gamma, S3[None])
    with pytest.raises(ValueError, match=match):
        chosen_grasps(belief, gamma, S3)


@pytest.mark.parametrize(
    ("s", "match"),
    [
        (np.eye(2), r"\(3, 3\)"),
        (np.ones((3, 4)), r"\(3, 3\)"),
        (np.where(np.eye(3) > 0, np.nan, 0.0), "NaN"),
        (-np.eye(3), "negative"),
        (np.full((3, 3), np.inf), "NaN or inf"),
    ],
)
def test_bad_similarity_rejected(s, match) -> None:
    with pytest.raises(ValueError, match=match):
        value_of_assistance(B3, G3, s)
    with pytest.raises(ValueError, match=match):
        voa_all(B3, G3, [S3, s])
    if s.shape == (3, 3):
        with pytest.raises(ValueError, match=match):
            voa_all(B3, G3, np.stack([S3, s]))
        with pytest.raises(ValueError, match=match):
            voa_reference_loop(B3, G3, s)


def test_bad_stack_types_rejected() -> None:
    with pytest.raises(ValueError, match="X"):
        voa_all(B3, G3, np.ones((3, 3, 3, 1)))
    with pytest.raises(ValueError, match="iterable"):
        voa_all(B3, G3, 5)
    with pytest.raises(ValueError, match="2-D"):
        voa_all(B3, G3, [np.ones(3)])
    with pytest.raises(ValueError, match="positive"):
        voa_all(B3, G3, [S3], max_chunk_bytes=0)
    with pytest.raises(ValueError, match="2-D"):
        value_of_assistance(B3, G3, np.ones((1, 3, 3)))


def test_choose_assistance_bad_input() -> None:
    with pytest.raises(ValueError, match="finite"):
        choose_assistance([0.1, np.nan])
    with pytest.raises(ValueError, match="1-D"):
        choose_assistance([[0.1]])
    with pytest.raises(ValueError, match="cost"):
        choose_assistance([0.1, 0.2], cost=[0.1])
    with pytest.raises(ValueError, match="finite"):
        choose_assistance([0.1], cost=np.inf)


def test_tie_tolerance_is_documented_constant() -> None:
    assert 0 < voa.TIE_ATOL < 1e-9


def test_tau1_margin_rule_on_real_scans_is_not_transitive() -> None:
    """Three one-beam scans 0.500, 0.006 m and 0.012 m apart: tau1 (8 mm) relates 0~1 and
    1~2 but not 0~2, which is exactly the S of the negative-VOA case above."""
    from voa_core.similarity import get

    scans = np.array([[0.500], [0.506], [0.512]])
    s = get("lidar_equivalence").matrix(scans, scans)
    np.testing.assert_array_equal(s, [[1, 1, 0], [1, 1, 1], [0, 1, 1]])
    gamma = np.array([[0.6, 0.5], [0.0, 1.0], [1.0, 0.05]])
    assert value_of_assistance(np.full(3, 1 / 3), gamma, s) == pytest.approx(-0.35)


def test_a_row_of_subnormal_likelihoods_still_picks_the_posteriors_grasp() -> None:
    """Found by hypothesis: one pose, likelihood 5e-324. ``S @ [beta*Gamma | beta]`` underflowed
    to expected scores (0, 0) with a positive evidence, so the actor 'chose' grasp 0 (score 0)
    instead of the prior's grasp 1 (0.25): VOA -0.25 where Algorithm 2 gives 0."""
    belief, gamma = np.array([1.0]), np.array([[0.0, 0.25]])
    stack = np.array([[[5e-324]]])
    assert voa_reference_loop(belief, gamma, stack)[0] == 0.0
    assert voa_all(belief, gamma, stack)[0] == 0.0
    assert value_of_assistance(belief, gamma, stack[0]) == 0.0
    assert list(voa_details(belief, gamma, stack[0]).chosen_grasp) == [1]
    # Two poses, tiny likelihoods that differ: the posterior still follows their ratio.
    belief2, gamma2 = np.array([0.5, 0.5]), np.array([[1.0, 0.0], [0.0, 1.0]])
    s2 = np.array([[[4e-320, 1e-321], [1e-321, 4e-320]]])
    ref2 = voa_reference_loop(belief2, gamma2, s2)
    np.testing.assert_allclose(voa_all(belief2, gamma2, s2), ref2)
    assert ref2[0] == pytest.approx(0.5)
    # A prior weight of 5e-324 (also found by hypothesis): beta * Gamma underflowed to 0.
    belief3 = np.array([5e-324, 0.0, 1.0])
    gamma3 = np.array([[0.25, 0.25], [0.25, 0.25], [0.0, 0.25]])
    s3 = np.array([np.eye(3), [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]])
    s3[1, 0] = [1.0, 0.0, 0.0]
    ref3 = voa_reference_loop(belief3, gamma3, s3)
    np.testing.assert_allclose(voa_all(belief3, gamma3, s3), ref3, atol=1e-12)
    assert [value_of_assistance(belief3, gamma3, m) for m in s3] == pytest.approx(ref3, abs=1e-12)


def test_the_general_voa_does_not_underflow_on_subnormal_likelihoods() -> None:
    """The Monte Carlo VOA's linear path forms the same products: the one pose with
    likelihood 5e-324 must keep the prior's grasp 1 (VOA 0), not 'choose' grasp 0 (-0.25)."""
    belief, gamma = np.array([1.0]), np.array([[0.0, 0.25]])
    res = value_of_assistance_general(
        belief,
        belief,
        gamma,
        lambda idx, rng: np.zeros((idx.shape[0], 1)),
        lambda obs: np.full((len(obs), 1), 5e-324),
        n_samples=4,
        seed=0,
    )
    assert res.voa == 0.0
