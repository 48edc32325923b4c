"""Lost LDS-01 packets: NaN beams are "not measured", left out of every pose's likelihood.

The scan is a real driver revolution: the true pose's predicted ranges are encoded as the 60
LDS-01 packets of one revolution (``packets_for_revolution``), packets are dropped from the
byte stream, and the driver's parser, ``RevolutionAssembler`` and ``revolution_to_scan`` build
the LaserScan ranges (NaN on the beams of the missing packets). The actor's Bayes update is
compared with a masked likelihood computed here by a literal loop over poses and beams.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from voa_actor.belief_tracker import ActorBelief, ObservationRejected, RejectReason
from voa_core import similarity
from voa_core.scan_coverage import scan_coverage
from voa_drivers.lds01.protocol import (
    PACKET_LEN,
    LdsPacketParser,
    RevolutionAssembler,
    packets_for_revolution,
)
from voa_drivers.lds01.scan import revolution_to_scan

N_POSES, N_BEAMS = 4, 360
#: Scan beams (LaserScan order) where the object can be: 280..319 (40 beams).
OBJECT_BEAMS = np.arange(280, 320)
GAMMA = np.array([[0.9, 0.1], [0.2, 0.8], [0.5, 0.5], [0.3, 0.6]])
PRIOR = np.array([0.4, 0.3, 0.2, 0.1])


def _predicted() -> np.ndarray:
    """(1, P, 360) float32 O_hat: each pose sees the object on part of the object beams."""
    rng = np.random.default_rng(7)
    pred = np.full((1, N_POSES, N_BEAMS), np.inf, dtype=np.float32)
    for j in range(N_POSES):
        lo, hi = 280 + 3 * j, 311 + 3 * j  # 31 beams each, shifted per pose (union 280..319)
        pred[0, j, lo:hi] = rng.uniform(0.30, 0.45, hi - lo)
    return pred


def _device_mm(scan_ranges: np.ndarray) -> np.ndarray:
    """LaserScan ranges (m, +inf = no return) -> the device's (360,) uint16 mm, device order
    (LaserScan beam k is device beam 359 - k; 0 mm = no echo)."""
    dev = scan_ranges[::-1].astype(np.float64)
    mm = np.where(np.isfinite(dev), np.round(dev * 1000.0), 0.0)
    return mm.astype(np.uint16)


def _lds01_scan(scan_ranges: np.ndarray, drop_packets: tuple[int, ...]) -> np.ndarray:
    """One revolution through the LDS-01 wire format and the driver, with packets lost."""
    stream = packets_for_revolution(300.0, _device_mm(scan_ranges))
    packets = [stream[k * PACKET_LEN : (k + 1) * PACKET_LEN] for k in range(60)]
    kept = b"".join(p for k, p in enumerate(packets) if k not in drop_packets)
    # The next revolution's first packet ends this one's last packet (sync look-ahead).
    parser = LdsPacketParser()
    assembler = RevolutionAssembler()
    revs = [r for pkt in parser.feed(kept + packets[0]) if (r := assembler.add(pkt)) is not None]
    assert len(revs) == 1 and revs[0].packets_received == 60 - len(drop_packets)
    return revolution_to_scan(revs[0], stamp=0.0).ranges


def _returns(value: float) -> bool:
    return math.isfinite(value) and value != 0.0


def _masked_tau2(obs: np.ndarray, pred: np.ndarray, miss_penalty: float = 1.0) -> np.ndarray:
    """exp(-||o - O_hat(p)||) over the measured beams, 'either_finite' rule, pose by pose."""
    out = np.empty(pred.shape[0])
    for j in range(pred.shape[0]):
        total = 0.0
        for b in range(obs.shape[0]):
            o, p = float(obs[b]), float(pred[j, b])
            if math.isnan(o):  # not measured: left out for every pose
                continue
            if _returns(o) and _returns(p):
                total += (o - p) ** 2
            elif _returns(o) != _returns(p):
                total += miss_penalty**2
        out[j] = math.exp(-math.sqrt(total))
    return out


def _masked_tau1(obs: np.ndarray, pred: np.ndarray, margin: float = 0.008) -> np.ndarray:
    out = np.empty(pred.shape[0])
    for j in range(pred.shape[0]):
        ok = True
        for b in range(obs.shape[0]):
            o, p = float(obs[b]), float(pred[j, b])
            if math.isnan(o):
                continue
            if _returns(o) != _returns(p) or (_returns(o) and abs(o - p) > margin + 1e-6):
                ok = False
        out[j] = 1.0 if ok else 0.0
    return out


@pytest.mark.parametrize(
    ("name", "reference"),
    [("lidar_exp_norm", _masked_tau2), ("lidar_equivalence", _masked_tau1)],
)
def test_a_revolution_that_lost_one_packet_updates_with_the_masked_likelihood(name, reference):
    pred = _predicted()
    true_pose = 2
    # Packet 11 holds device beams 66..71 = scan beams 288..293: object beams of every pose.
    scan = _lds01_scan(pred[0, true_pose], drop_packets=(11,))
    lost = np.flatnonzero(np.isnan(scan))
    np.testing.assert_array_equal(lost, np.arange(288, 294))
    actor = ActorBelief(PRIOR, GAMMA, pred, similarity.get(name))
    outcome = actor.update(scan, 0, "lidar")
    lik = reference(scan, pred[0])
    np.testing.assert_allclose(outcome.likelihood, lik, rtol=1e-9, atol=1e-300)
    expected = lik * PRIOR / np.sum(lik * PRIOR)
    np.testing.assert_allclose(outcome.posterior, expected, rtol=1e-9)
    np.testing.assert_allclose(actor.belief, expected, rtol=1e-9)
    assert not outcome.degenerate
    assert scan_coverage(scan, pred[0], actor.similarity).measured == 40 - 6


def test_a_revolution_that_lost_the_object_is_rejected_and_the_belief_kept():
    pred = _predicted()
    # Packets 7..10: device beams 42..65 = scan beams 294..317, 24 of the 40 object beams.
    scan = _lds01_scan(pred[0, 1], drop_packets=(7, 8, 9, 10))
    actor = ActorBelief(PRIOR, GAMMA, pred, similarity.get("lidar_exp_norm"))
    before = actor.belief.copy()
    coverage = actor.coverage(scan, 0)
    assert (coverage.object_beams, coverage.measured, coverage.lost) == (40, 16, 24)
    assert not coverage.usable
    with pytest.raises(ObservationRejected) as info:
        actor.update(scan, 0, "lidar")
    assert info.value.reason is RejectReason.TOO_FEW_MEASURED
    assert "16 of 40 object beams measured" in str(info.value)
    np.testing.assert_array_equal(actor.belief, before)


def test_the_threshold_is_the_actors_parameter():
    pred = _predicted()
    scan = _lds01_scan(pred[0, 1], drop_packets=(7, 8, 9, 10))  # 16 / 40 = 40 % measured
    lenient = ActorBelief(
        PRIOR, GAMMA, pred, similarity.get("lidar_exp_norm"), min_measured_fraction=0.4
    )
    lik = _masked_tau2(scan, pred[0])
    np.testing.assert_allclose(lenient.update(scan, 0, "lidar").likelihood, lik, rtol=1e-9)
    with pytest.raises(ValueError, match="min_measured_fraction"):
        ActorBelief(PRIOR, GAMMA, pred, similarity.get("lidar_exp_norm"), min_measured_fraction=2)


def test_lost_beams_away_from_the_object_do_not_count():
    pred = _predicted()
    # Packets 20..25: device beams 120..155 = scan beams 204..239, no pose sees the object there.
    scan = _lds01_scan(pred[0, 0], drop_packets=(20, 21, 22, 23, 24, 25))
    coverage = scan_coverage(scan, pred[0], similarity.get("lidar_exp_norm"))
    assert coverage.lost == 36 and coverage.measured == coverage.object_beams == 40
    actor = ActorBelief(PRIOR, GAMMA, pred, similarity.get("lidar_exp_norm"))
    lik = _masked_tau2(scan, pred[0])
    np.testing.assert_allclose(actor.update(scan, 0, "lidar").likelihood, lik, rtol=1e-9)
