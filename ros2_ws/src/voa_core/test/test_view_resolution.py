"""The calibration report's per-configuration resolution (``calibration.view_resolution``)."""

from __future__ import annotations

import numpy as np
import pytest

from voa_core.calibration import view_resolution


def test_view_resolution_is_the_true_poses_posterior_weight_per_reading() -> None:
    rng = np.random.default_rng(3)
    x, p = 3, 7
    s = rng.uniform(0.0, 1.0, (x, p, p))
    w = rng.uniform(0.1, 1.0, p)
    w[2] = 0.0  # a pose the prior does not support is left out of the median and the mean
    got = view_resolution(s, w)
    for c in range(x):
        own = []
        for k in range(p):
            if w[k] == 0:
                continue
            post = [s[c, k, j] * w[j] for j in range(p)]
            own.append(post[k] / sum(post))
        wk = np.array([w[k] for k in range(p) if w[k] > 0])
        assert got[c, 0] == pytest.approx(np.median(own))
        assert got[c, 1] == pytest.approx(float(np.dot(own, wk / wk.sum())))


def test_two_poses_with_one_reading_cap_the_weight_at_their_prior_share() -> None:
    # configuration 0 tells poses 0 and 1 apart; configuration 1 sees them identically
    s = np.array([np.eye(3), [[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]])
    w = np.array([0.25, 0.25, 0.5])
    got = view_resolution(s, w)
    np.testing.assert_allclose(got[0], [1.0, 1.0])
    np.testing.assert_allclose(got[1], [0.5, 0.25 * 0.5 * 2 + 0.5 * 1.0])
    with pytest.raises(ValueError, match="matrices"):
        view_resolution(s[0], w)
