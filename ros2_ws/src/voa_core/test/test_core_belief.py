"""Tests of voa_core.belief: Bayes update, degenerate convention, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from voa_core.belief import (
    as_belief,
    bayes_update,
    bayes_update_log,
    bayes_update_rows,
    bayes_update_rows_log,
    scaled_joint,
    scaled_likelihood,
    uniform,
)


def test_hand_worked_update() -> None:
    """prior (0.5, 0.3, 0.2), likelihood (0.1, 0.5, 1.0): joint (0.05, 0.15, 0.2), evidence
    0.4, posterior (0.125, 0.375, 0.5)."""
    r = bayes_update([0.5, 0.3, 0.2], [0.1, 0.5, 1.0])
    np.testing.assert_allclose(r.posterior, [0.125, 0.375, 0.5])
    assert r.degenerate is False
    assert r.log_evidence == pytest.approx(math.log(0.4))


def test_degenerate_update_returns_prior_unchanged() -> None:
    prior = np.array([0.0, 0.7, 0.3])
    r = bayes_update(prior, [1.0, 0.0, 0.0])  # likelihood only where the prior is 0
    assert r.degenerate is True
    np.testing.assert_array_equal(r.posterior, prior)
    assert r.log_evidence == -math.inf
    assert not np.any(np.isnan(r.posterior))


def test_prior_is_renormalised_and_not_mutated() -> None:
    prior = np.array([2.0, 2.0])
    r = bayes_update(prior, [1.0, 3.0])
    np.testing.assert_allclose(r.posterior, [0.25, 0.75])
    np.testing.assert_array_equal(prior, [2.0, 2.0])


def test_rows_match_single_updates() -> None:
    rng = np.random.default_rng(0)
    prior = rng.dirichlet(np.ones(6))
    lik = rng.uniform(size=(5, 6))
    lik[2] = 0.0
    rows = bayes_update_rows(prior, lik)
    for i in range(5):
        one = bayes_update(prior, lik[i])
        np.testing.assert_allclose(rows.posterior[i], one.posterior)
        assert rows.degenerate[i] == one.degenerate
        assert rows.log_evidence[i] == pytest.approx(one.log_evidence)
    assert rows.degenerate.tolist() == [False, False, True, False, False]


# Exact zeros or values >= 1e-6: prior-weighted products never underflow in linear space (that
# regime is the log-space update's, tested below), so the degenerate flag is exact here.
WEIGHTS = st.just(0.0) | st.floats(1e-6, 1e3)


@settings(max_examples=80, deadline=None)
@given(
    st.integers(1, 12).flatmap(
        lambda n: st.tuples(
            hnp.arrays(np.float64, n, elements=WEIGHTS).filter(lambda a: a.sum() > 0),
            hnp.arrays(np.float64, n, elements=WEIGHTS),
        )
    )
)
def test_posterior_is_a_distribution(pair) -> None:
    prior, lik = pair
    r = bayes_update(prior, lik)
    assert np.all(r.posterior >= 0)
    assert r.posterior.sum() == pytest.approx(1.0)
    # Support never grows: a pose with zero prior stays at zero.
    assert np.all(r.posterior[prior == 0] == 0)
    # Scaling the likelihood changes neither the posterior nor the degenerate flag.
    scaled = bayes_update(prior, 7.0 * lik)
    assert scaled.degenerate == r.degenerate
    np.testing.assert_allclose(scaled.posterior, r.posterior, atol=1e-12)


@pytest.mark.parametrize(
    ("prior", "lik", "match"),
    [
        ([0.5, 0.5], [1.0], "shape"),
        ([0.5, 0.5], [1.0, np.nan], "NaN"),
        ([0.5, 0.5], [1.0, np.inf], "NaN"),
        ([0.5, 0.5], [1.0, -1.0], "negative"),
        ([0.5, np.nan], [1.0, 1.0], "NaN"),
        ([1.5, -0.5], [1.0, 1.0], "negative"),
        ([0.0, 0.0], [1.0, 1.0], "sums to 0"),
        ([], [], "empty"),
        ([[0.5, 0.5]], [[1.0, 1.0]], "1-D"),
        (["a", "b"], [1.0, 1.0], "numeric"),
    ],
)
def test_bad_input(prior, lik, match) -> None:
    with pytest.raises(ValueError, match=match):
        bayes_update(prior, lik)


def test_rows_bad_input() -> None:
    with pytest.raises(ValueError, match="shape"):
        bayes_update_rows([0.5, 0.5], [1.0, 1.0])
    with pytest.raises(ValueError, match="negative"):
        bayes_update_rows([0.5, 0.5], [[1.0, -1.0]])


def test_as_belief_and_uniform() -> None:
    np.testing.assert_allclose(uniform(4), [0.25] * 4)
    with pytest.raises(ValueError):
        uniform(0)
    with pytest.raises(ValueError, match="length"):
        as_belief([1.0, 0.0], 3)
    with pytest.raises(ValueError, match="expected 1"):
        as_belief([0.5, 0.6], normalise=False)
    np.testing.assert_allclose(as_belief([0.5, 0.5], normalise=False), [0.5, 0.5])


# ------------------------------------------------------------------------------- log space


def test_log_update_equals_linear_update_where_both_are_representable() -> None:
    rng = np.random.default_rng(3)
    prior = rng.dirichlet(np.ones(7))
    prior[4] = 0.0
    lik = rng.uniform(size=(6, 7)) * (rng.uniform(size=(6, 7)) < 0.7)
    lik[5] = 0.0
    lik[3, [0, 1, 2, 3, 5, 6]] = 0.0  # only the zero-prior pose can explain observation 3
    with np.errstate(divide="ignore"):
        log_lik = np.log(lik) + 5.0  # a constant offset cancels
    rows = bayes_update_rows_log(prior, log_lik)
    lin = bayes_update_rows(prior, lik)
    np.testing.assert_allclose(rows.posterior, lin.posterior, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(rows.degenerate, lin.degenerate)
    assert rows.degenerate.tolist() == [False, False, False, True, False, True]
    np.testing.assert_allclose(rows.log_evidence, lin.log_evidence + 5.0, rtol=1e-12)
    for i in range(6):
        one = bayes_update_log(prior, log_lik[i])
        np.testing.assert_array_equal(one.posterior, rows.posterior[i])
        assert one.degenerate == rows.degenerate[i]
    np.testing.assert_array_equal(rows.posterior[3], as_belief(prior))


def test_log_update_far_below_linear_underflow() -> None:
    """Log-likelihoods -2000, -2001, -2003: exp() is 0 for all three, the posterior is
    (1, e^-1, e^-3) / (1 + e^-1 + e^-3)."""
    log_lik = np.array([-2000.0, -2001.0, -2003.0])
    assert bayes_update(uniform(3), np.exp(log_lik)).degenerate
    r = bayes_update_log(uniform(3), log_lik)
    z = 1 + math.exp(-1) + math.exp(-3)
    np.testing.assert_allclose(r.posterior, [1 / z, math.exp(-1) / z, math.exp(-3) / z])
    assert not r.degenerate
    assert r.log_evidence == pytest.approx(-2000.0 + math.log(z / 3))
    np.testing.assert_allclose(
        scaled_likelihood(log_lik[None]), [[1.0, math.exp(-1), math.exp(-3)]], rtol=1e-15
    )
    np.testing.assert_array_equal(scaled_likelihood(np.full((1, 3), -np.inf)), 0.0)


@pytest.mark.parametrize(
    ("log_lik", "match"),
    [([0.0, np.nan], "NaN"), ([0.0, np.inf], r"\+inf"), ([0.0], "shape"), (["a", "b"], "numeric")],
)
def test_log_update_bad_input(log_lik, match) -> None:
    with pytest.raises(ValueError, match=match):
        bayes_update_log([0.5, 0.5], log_lik)
    with pytest.raises(ValueError, match=match if match != "shape" else r"\(m, 2\)"):
        bayes_update_rows_log([0.5, 0.5], [log_lik])


# ------------------------------------------------- exact log space: the supported maximum (#21)


def test_a_row_that_peaks_at_a_zero_weight_pose_still_updates() -> None:
    """Row (0, -1000, -1001) with prior (0, 0.5, 0.5): the maximum over all poses is at the
    ruled-out pose 0, and exp(-1000) = 0, so scaling by it loses the update. Over the supported
    poses the posterior is (0, 1, e^-1) / (1 + e^-1)."""
    prior = np.array([0.0, 0.5, 0.5])
    row = np.array([[0.0, -1000.0, -1001.0]])
    assert not scaled_likelihood(row)[0, 1:].any()  # the all-pose maximum: underflow
    z = 1.0 + math.exp(-1.0)
    np.testing.assert_allclose(scaled_joint(prior, row), [[0.0, 1.0, math.exp(-1.0)]])
    np.testing.assert_allclose(scaled_likelihood(row, prior), [[0.0, 1.0, math.exp(-1.0)]])
    np.testing.assert_allclose(
        bayes_update_rows_log(prior, row).posterior, [[0.0, 1 / z, math.exp(-1.0) / z]]
    )
    # The prior enters the joint in log space: weights 0.9 / 0.1 shift the ratio by log 9.
    np.testing.assert_allclose(
        scaled_joint([0.0, 0.1, 0.9], row), [[0.0, math.exp(1.0) / 9.0, 1.0]], rtol=1e-12
    )
    # Every supported entry -inf: degenerate, all 0 (the caller keeps the prior).
    np.testing.assert_array_equal(scaled_joint(prior, [[0.0, -np.inf, -np.inf]]), 0.0)
    with pytest.raises(ValueError, match="last axis"):
        scaled_joint(prior, [[0.0, 1.0]])


@st.composite
def _prior_and_log_rows(draw):  # type: ignore[no-untyped-def]
    n = draw(st.integers(1, 6))
    m = draw(st.integers(1, 4))
    # Weights 0 or >= 1e-3 and logs >= -40: prior x exp(L) >= 4e-21, the direct product does
    # not underflow (a subnormal weight times e^-1 would, and then only the log form is right).
    w = draw(hnp.arrays(np.float64, n, elements=st.floats(1e-3, 1.0)))
    zero = draw(hnp.arrays(np.bool_, n))
    w = np.where(zero, 0.0, w)
    if not w.sum() > 0.0:
        w[draw(st.integers(0, n - 1))] = 1.0
    ll = draw(hnp.arrays(np.float64, (m, n), elements=st.floats(-40.0, 5.0)))
    lost = draw(hnp.arrays(np.bool_, (m, n)))
    return w, np.where(lost, -np.inf, ll)


@settings(max_examples=300, deadline=None)
@given(_prior_and_log_rows(), st.floats(-800.0, 800.0))
def test_log_space_posterior_equals_the_direct_product(pair, offset: float) -> None:
    """Property: where prior x exp(L) does not underflow, the log-space posterior (whatever
    constant is added to a row: here up to +-800, far outside exp's range) equals the direct
    product's, and both call the same rows degenerate."""
    prior, ll = pair
    direct = bayes_update_rows(prior, np.exp(ll))
    shifted = ll + offset
    logs = bayes_update_rows_log(prior, shifted)
    joint = scaled_joint(prior, shifted)
    tot = joint.sum(axis=1)
    np.testing.assert_array_equal(logs.degenerate, direct.degenerate)
    np.testing.assert_array_equal(tot == 0.0, direct.degenerate)
    live = ~direct.degenerate
    np.testing.assert_allclose(logs.posterior, direct.posterior, rtol=1e-9, atol=1e-300)
    np.testing.assert_allclose(
        joint[live] / tot[live, None], direct.posterior[live], rtol=1e-9, atol=1e-300
    )
    lin = scaled_likelihood(shifted, prior) * as_belief(prior)
    np.testing.assert_allclose(
        lin[live] / lin[live].sum(axis=1, keepdims=True),
        direct.posterior[live],
        rtol=1e-9,
        atol=1e-300,
    )
