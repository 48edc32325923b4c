"""ActorBelief: validation before any change, Bayes with the artifact's orientation."""

from __future__ import annotations

import numpy as np
import pytest

from voa_actor.belief_tracker import ActorBelief, ObservationRejected, RejectReason
from voa_core import similarity
from voa_core.belief import bayes_update

GAMMA = np.array([[0.9, 0.1], [0.2, 0.8], [0.5, 0.5]])


def _lidar_model() -> ActorBelief:
    pred = np.full((2, 3, 360), np.inf, dtype=np.float32)
    pred[0, 0, :10] = 0.5  # config 0: pose 0 seen at 0.5 m, pose 1 at 0.6 m, pose 2 unseen
    pred[0, 1, :10] = 0.6
    pred[1] = pred[0, 0]  # config 1 cannot tell the poses apart... except pose-by-pose equal
    return ActorBelief([0.5, 0.3, 0.2], GAMMA, pred, similarity.get("lidar_equivalence"))


def test_update_with_the_predicted_observation_of_pose_1() -> None:
    actor = _lidar_model()
    obs = actor.predicted[0, 1]
    outcome = actor.update(obs, 0, "lidar")
    # tau1: only pose 1 matches within 8 mm on every beam.
    assert outcome.posterior == pytest.approx([0.0, 1.0, 0.0])
    assert not outcome.degenerate
    assert actor.choose_grasp() == (1, pytest.approx(0.8))
    actor.reset()
    assert actor.belief == pytest.approx([0.5, 0.3, 0.2])


def test_likelihood_orientation_matches_the_artifact_matrices() -> None:
    rng = np.random.default_rng(0)
    pred = rng.uniform(0.3, 0.9, (1, 4, 360)).astype(np.float32)
    sim = similarity.get("lidar_exp_norm")
    actor = ActorBelief(np.ones(4) / 4, rng.uniform(size=(4, 3)), pred, sim)
    s = sim.matrix(pred[0], pred[0])  # the artifact's S[k, j]
    for k in range(4):
        assert actor.likelihood(pred[0, k], 0, "lidar") == pytest.approx(s[k])
        expected = bayes_update(actor.prior, s[k]).posterior
        assert actor.update(pred[0, k], 0, "lidar").posterior == pytest.approx(expected)
        actor.reset()


def test_degenerate_update_keeps_the_prior() -> None:
    actor = _lidar_model()
    obs = np.full(360, np.inf, dtype=np.float32)
    obs[200:210] = 2.0  # seen where no pose predicts anything
    outcome = actor.update(obs, 0, "lidar")
    assert outcome.degenerate
    assert outcome.posterior == pytest.approx(actor.prior)


@pytest.mark.parametrize(
    ("obs", "config", "sensor", "reason"),
    [
        (np.full(360, 0.5), 2, "lidar", RejectReason.UNKNOWN_CONFIG),
        (np.full(360, 0.5), -1, "lidar", RejectReason.UNKNOWN_CONFIG),
        (np.full(359, 0.5), 0, "lidar", RejectReason.WRONG_SHAPE),
        (np.full(360, np.nan), 0, "lidar", RejectReason.TOO_FEW_MEASURED),
        (np.full(360, np.inf), 0, "lidar", RejectReason.ALL_INVALID),
        (np.full(360, 0.5), 0, "depth", RejectReason.WRONG_SENSOR),
    ],
)
def test_rejections_leave_the_belief_unchanged(obs, config, sensor, reason) -> None:
    actor = _lidar_model()
    actor.belief = np.array([0.2, 0.3, 0.5])
    with pytest.raises(ObservationRejected) as info:
        actor.update(obs, config, sensor)
    assert info.value.reason is reason
    assert actor.belief == pytest.approx([0.2, 0.3, 0.5])


def test_depth_observations() -> None:
    pred = np.zeros((1, 2, 8, 8), dtype=np.float32)
    pred[0, 0, 0:3, 0:3] = 0.5
    pred[0, 1, 4:7, 4:7] = 0.5
    actor = ActorBelief([0.5, 0.5], GAMMA[:2], pred, similarity.get("depth_iou"))
    obs = pred[0, 1].copy()
    obs[0, 0] = np.nan  # invalid pixels count as no depth, not as an error
    assert actor.update(obs, 0, "depth").posterior == pytest.approx([0.0, 1.0])
    with pytest.raises(ObservationRejected, match="all_invalid"):
        actor.update(np.zeros((8, 8)), 0, "depth")
    with pytest.raises(ValueError, match="4-D"):
        ActorBelief([0.5, 0.5], GAMMA[:2], pred[:, :, 0], similarity.get("depth_iou"))


def test_an_observation_from_a_searched_view_updates_on_its_predicted_observations() -> None:
    """#23: a view outside the configurations is compared with O_hat predicted at it, exactly
    as a configuration's; a bad observation is rejected before any change; the belief so far
    is the prior of the update (sequential sensing)."""
    actor, again = _lidar_model(), _lidar_model()
    at_view = actor.predicted[0].copy()  # a view that sees what configuration 0 sees
    first = actor.update(actor.predicted[1, 0], 1, "lidar")  # an earlier reading, config 1
    again.update(again.predicted[1, 0], 1, "lidar")
    out = actor.update_at_view(at_view[1], at_view, "lidar")
    ref = again.update(again.predicted[0, 1], 0, "lidar")
    assert out.prior == pytest.approx(first.posterior)
    assert out.posterior == pytest.approx(ref.posterior) and actor.belief == pytest.approx(
        again.belief
    )
    before = actor.belief.copy()
    with pytest.raises(ObservationRejected) as exc:
        actor.update_at_view(np.full(359, 0.5), at_view, "lidar")
    assert exc.value.reason is RejectReason.WRONG_SHAPE
    assert actor.belief == pytest.approx(before)
