"""The twin's imperfection model: each error's statistics against its parameters, the ``ideal``
profile against the readings of the twin before profiles existed, and seeded determinism."""

from __future__ import annotations

import hashlib
import math
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from voa_core.artifact import load_artifact
from voa_sim_bridge import TWIN_PROFILE_NAMES
from voa_sim_bridge.twin_imperfections import (
    LDS01_BEAMS_PER_PACKET,
    PROFILES,
    DepthErrorModel,
    LidarErrorModel,
    PlacementErrorModel,
    SessionDraw,
    TwinProfile,
    apply_depth_errors,
    apply_lidar_range_errors,
    get_profile,
    lidar_beam_angles_jittered,
    lidar_incidence,
    perturb_object_pose,
    perturb_sensor_pose,
    scaled_pose,
    stream,
)

ROOT = Path(__file__).resolve().parents[4]
LIDAR_SPEC = ROOT / "tests" / "data" / "mug_lidar_small.yaml"


def _within(sample_std: float, true_std: float, n: int, k: float = 4.0) -> bool:
    """A sample std of n normal draws lies within k standard errors (~ sigma / sqrt(2 n))."""
    return abs(sample_std - true_std) <= k * true_std / math.sqrt(2 * n)


# --------------------------------------------------------------------------- profiles
def test_profile_names_match_the_command_line_list() -> None:
    assert tuple(PROFILES) == TWIN_PROFILE_NAMES
    assert PROFILES["ideal"].is_ideal
    assert not PROFILES["lab"].is_ideal and not PROFILES["datasheet"].is_ideal


def test_profile_round_trip_and_typos_are_refused() -> None:
    lab = PROFILES["lab"]
    assert TwinProfile.from_dict(lab.as_dict()) == lab
    d = lab.as_dict()
    d["lidar"]["precison_near_m"] = 0.001
    with pytest.raises(ValueError, match="precison_near_m"):
        TwinProfile.from_dict(d)
    with pytest.raises(ValueError, match="unknown twin profile"):
        get_profile("lab2")
    with pytest.raises(ValueError, match="finite"):
        LidarErrorModel(precision_near_m=-1.0)
    with pytest.raises(ValueError, match="finite"):
        DepthErrorModel(noise_at_1m=math.nan)


def test_lab_lidar_errors_stay_inside_the_datasheet_limits() -> None:
    """The LDS-01 datasheet's limits (+-15 mm / +-5 % accuracy, +-10 mm / +-3.5 % precision)
    bound the lab profile's errors at two standard deviations."""
    lab = PROFILES["lab"].lidar
    assert 2 * lab.accuracy_near_m <= 0.015 and 2 * lab.accuracy_far_frac <= 0.05
    assert 2 * lab.precision_near_m <= 0.010 and 2 * lab.precision_far_frac <= 0.035
    ds = PROFILES["datasheet"].lidar
    assert (ds.accuracy_near_m, ds.precision_near_m) == (0.0075, 0.005)
    assert (ds.accuracy_far_frac, ds.precision_far_frac) == (0.025, 0.0175)


# --------------------------------------------------------------------------- lidar
@pytest.mark.parametrize("r0, band", [(0.3, "near"), (2.0, "far")])
def test_range_bias_and_noise_spread_per_band(r0: float, band: str) -> None:
    m = LidarErrorModel(
        accuracy_near_m=0.004,
        accuracy_far_frac=0.01,
        precision_near_m=0.002,
        precision_far_frac=0.005,
    )
    n_read, b = 2000, 360
    dist = np.full(b, r0)
    hit = np.ones(b, dtype=bool)
    errs = np.empty((n_read, b))
    for i in range(n_read):
        r, ret, lost = apply_lidar_range_errors(dist, hit, hit, None, m, stream(0, 99, i))
        assert ret.all() and not lost.any()
        errs[i] = r - r0
    bias, noise = errs.mean(axis=1), errs - errs.mean(axis=1, keepdims=True)
    want_bias = 0.004 if band == "near" else 0.01 * r0
    want_noise = 0.002 if band == "near" else 0.005 * r0
    assert _within(float(bias.std()), want_bias, n_read)
    # per-beam spread (the mean removed: b - 1 degrees of freedom per reading)
    assert _within(float(noise.std() * math.sqrt(b / (b - 1))), want_noise, n_read * b)
    # the bias is shared by the beams of a reading, the noise is not
    assert (
        abs(
            np.corrcoef(errs[:, 0], errs[:, 1])[0, 1]
            - want_bias**2 / (want_bias**2 + want_noise**2)
        )
        < 0.1
    )


def test_packet_loss_is_whole_packets_at_its_rate() -> None:
    m = LidarErrorModel(packet_loss_prob=0.1)
    b, n = 360, 3000
    dist, hit = np.full(b, 1.0), np.ones(b, dtype=bool)
    lost_packets = 0
    for i in range(n):
        _, _, lost = apply_lidar_range_errors(dist, hit, hit, None, m, stream(1, 99, i))
        per_packet = lost.reshape(-1, LDS01_BEAMS_PER_PACKET)
        assert (per_packet.all(axis=1) | ~per_packet.any(axis=1)).all()  # all or none
        lost_packets += int(per_packet[:, 0].sum())
    frac = lost_packets / (n * b / LDS01_BEAMS_PER_PACKET)
    assert abs(frac - 0.1) < 4 * math.sqrt(0.1 * 0.9 / (n * 60))


def test_surface_loss_only_off_the_object() -> None:
    m = LidarErrorModel(surface_loss_prob=0.2)
    b = 360
    dist, hit = np.full(b, 1.0), np.ones(b, dtype=bool)
    on_obj = np.arange(b) < 180
    kept_obj = kept_other = 0
    n = 500
    for i in range(n):
        _, ret, _ = apply_lidar_range_errors(dist, hit, on_obj, None, m, stream(2, 99, i))
        kept_obj += int(ret[on_obj].sum())
        kept_other += int(ret[~on_obj].sum())
    assert kept_other == n * 180
    assert abs(1 - kept_obj / (n * 180) - 0.2) < 4 * math.sqrt(0.2 * 0.8 / (n * 180))


def test_grazing_loss_follows_the_incidence_ramp() -> None:
    m = LidarErrorModel(grazing_start_rad=math.radians(60), grazing_full_rad=math.radians(80))
    b = 300
    inc = np.repeat(np.radians([30.0, 70.0, 85.0]), 100)
    dist, hit = np.full(b, 1.0), np.ones(b, dtype=bool)
    kept = np.zeros(3)
    n = 400
    for i in range(n):
        _, ret, _ = apply_lidar_range_errors(dist, hit, hit, inc, m, stream(3, 99, i))
        kept += ret.reshape(3, 100).sum(axis=1)
    kept /= n * 100
    assert kept[0] == 1.0 and kept[2] == 0.0
    assert abs(kept[1] - 0.5) < 4 * math.sqrt(0.25 / (n * 100))


def test_incidence_of_a_flat_wall_is_the_beam_angle() -> None:
    """A wall at x = 1 m seen by beams at angle a: hit at 1 / cos a, incidence a."""
    a = np.radians(np.arange(-60, 61, 1.0))
    dist = 1.0 / np.cos(a)
    geom = np.zeros(a.size, dtype=np.int32)
    inc = lidar_incidence(a, dist, geom)
    # the ends have one neighbour (one-sided tangent), still on the wall
    np.testing.assert_allclose(inc, np.abs(a), atol=1e-9)
    # an isolated hit has no tangent
    geom2 = np.arange(a.size, dtype=np.int32)
    assert np.isnan(lidar_incidence(a, dist, geom2)).all()


def test_quantisation_to_whole_millimetres() -> None:
    m = LidarErrorModel(precision_near_m=0.003, quantum_m=0.001)
    dist, hit = np.full(360, 0.4123), np.ones(360, dtype=bool)
    r, _, _ = apply_lidar_range_errors(dist, hit, hit, None, m, stream(4, 99, 0))
    np.testing.assert_allclose(r * 1000, np.round(r * 1000), atol=1e-9)
    assert np.unique(r).size > 3


def test_packet_angle_jitter_spread() -> None:
    m = LidarErrorModel(angle_jitter_rad=0.002)
    base = np.arange(360) * (2 * math.pi / 360)
    offs = []
    for i in range(300):
        j = lidar_beam_angles_jittered(base, m, stream(5, 99, i)) - base
        per = j.reshape(-1, LDS01_BEAMS_PER_PACKET)
        assert np.ptp(per, axis=1).max() < 1e-12  # one offset per packet
        offs.append(per[:, 0])
    assert _within(float(np.concatenate(offs).std()), 0.002, 300 * 60)


# --------------------------------------------------------------------------- placement
def test_object_placement_offsets_spread() -> None:
    prof = TwinProfile(
        "t", placement=PlacementErrorModel(object_xy_m=(0.001, 0.003), object_yaw_rad=0.02)
    )
    t0 = np.eye(4)
    t0[:3, 3] = [0.5, 0.1, 0.02]
    d = np.array([perturb_object_pose(t0, prof, stream(6, 99, i))[1] for i in range(4000)])
    for col, want in enumerate((0.001, 0.003, 0.02)):
        assert _within(float(d[:, col].std()), want, 4000)
    t, (dx, dy, dyaw) = perturb_object_pose(t0, prof, stream(6, 99, 0))
    np.testing.assert_allclose(t[:2, 3], [0.5 + dx, 0.1 + dy], atol=1e-12)
    assert math.isclose(math.atan2(t[1, 0], t[0, 0]), dyaw, abs_tol=1e-12)
    assert t[2, 3] == t0[2, 3]


def test_session_draws_calibration_offsets_and_scale() -> None:
    pl = PlacementErrorModel(mesh_scale=0.02, config_xy_m=0.002, config_rot_rad=0.004)
    prof = TwinProfile("t", placement=pl)
    scales, dx, rz = [], [], []
    for seed in range(600):
        s = SessionDraw.draw(prof, seed, 4, planar=True)
        scales.append(s.mesh_scale)
        dx += list(s.config_offsets[:, 0, 3])
        rz += list(np.arctan2(s.config_offsets[:, 1, 0], s.config_offsets[:, 0, 0]))
        assert np.all(s.config_offsets[:, 2, 3] == 0.0)  # planar: no height error
    assert _within(float(np.std(np.asarray(scales) - 1.0)), 0.02, 600)
    assert _within(float(np.std(dx)), 0.002, 2400)
    assert _within(float(np.std(rz)), 0.004, 2400)
    # a session is its seed
    a = SessionDraw.draw(prof, 7, 4, planar=False)
    b = SessionDraw.draw(prof, 7, 4, planar=False)
    assert a.mesh_scale == b.mesh_scale and np.array_equal(a.config_offsets, b.config_offsets)


def test_sensor_pose_error_is_calibration_then_repeatability() -> None:
    pl = PlacementErrorModel(config_xy_m=0.002, sensor_xy_m=0.001)
    prof = TwinProfile("t", placement=pl)
    s = SessionDraw.draw(prof, 3, 2, planar=True)
    cmd = np.eye(4)
    cmd[:3, 3] = [0.2, 0.0, 0.03]
    same = perturb_sensor_pose(cmd, prof, s, 1, None, planar=True)
    np.testing.assert_allclose(same, cmd @ s.config_offsets[1])
    free = perturb_sensor_pose(cmd, prof, s, -1, None, planar=True)
    np.testing.assert_array_equal(free, cmd)  # a searched pose has no calibration entry
    shifts = np.array(
        [
            perturb_sensor_pose(cmd, prof, s, 1, stream(8, 99, i), planar=True)[:3, 3] - same[:3, 3]
            for i in range(3000)
        ]
    )
    assert _within(float(shifts[:, 0].std()), 0.001, 3000)
    assert np.all(shifts[:, 2] == 0.0)


def test_scaled_pose_keeps_the_object_on_the_table() -> None:
    v = np.array([[0, 0, -0.01], [0.02, 0, 0.03], [0, 0.02, 0.0]], dtype=np.float64)
    t = np.eye(4)
    t[2, 3] = 0.01  # lowest vertex at z = 0
    t2 = scaled_pose(t, v, 1.05)
    z = (1.05 * v) @ t2[:3, :3].T + t2[:3, 3]
    assert math.isclose(float(z[:, 2].min()), 0.0, abs_tol=1e-12)


# --------------------------------------------------------------------------- depth
def _square(h: int = 40, w: int = 60, z: float = 0.5) -> np.ndarray:
    d = np.zeros((h, w), dtype=np.float32)
    d[10:30, 20:40] = z
    return d


def test_depth_noise_grows_with_the_square_of_the_distance() -> None:
    m = DepthErrorModel(noise_at_1m=0.004)
    for z in (0.5, 1.0, 2.0):
        img = np.full((100, 100), z, dtype=np.float32)
        out = apply_depth_errors(img, m, stream(9, 99, int(z * 10)), fx=100.0)
        assert (out > 0).all()
        assert _within(float((out - z).std()), 0.004 * z * z, img.size)


def test_edge_pixels_invalid_at_their_rate_and_only_edges() -> None:
    m = DepthErrorModel(edge_invalid_prob=0.3)
    img = _square()
    inner = np.zeros_like(img, dtype=bool)
    inner[11:29, 21:39] = True
    edge = (img > 0) & ~inner
    lost = 0
    n = 300
    for i in range(n):
        out = apply_depth_errors(img, m, stream(10, 99, i), fx=100.0)
        assert (out[inner] > 0).all() and (out[img == 0] == 0).all()
        lost += int((out[edge] == 0).sum())
    frac = lost / (n * int(edge.sum()))
    assert abs(frac - 0.3) < 4 * math.sqrt(0.21 / (n * int(edge.sum())))


def test_projector_shadow_width_is_the_disparity_step() -> None:
    """A near square (0.4 m) on a far plane (0.8 m): the second view, b to the camera's +x,
    cannot see the far pixels just to the near square's left, over fx b (1/z_near - 1/z_far)."""
    fx, b = 200.0, 0.05
    img = np.full((40, 100), 0.8, dtype=np.float32)
    img[10:30, 50:70] = 0.4
    out = apply_depth_errors(img, DepthErrorModel(shadow_baseline_m=b), stream(11, 99), fx=fx)
    width = fx * b * (1 / 0.4 - 1 / 0.8)  # 12.5 px
    row = out[20]
    invalid = np.flatnonzero(row == 0)
    assert invalid.min() == 50 - math.floor(width) and invalid.max() == 49
    assert (out[:10] > 0).all() and (out[10:30, 50:70] > 0).all()


def test_specular_hole_fraction() -> None:
    """Single-pixel holes: Poisson(f n) picks with replacement lose 1 - exp(-f) of n pixels."""
    m = DepthErrorModel(specular_hole_frac=0.2, specular_hole_radius_px=0.5)
    img = np.full((60, 60), 0.5, dtype=np.float32)
    lost = [
        float((apply_depth_errors(img, m, stream(12, 99, i), fx=100.0) == 0).mean())
        for i in range(200)
    ]
    assert abs(float(np.mean(lost)) - (1 - math.exp(-0.2))) < 0.01


def test_depth_quantisation() -> None:
    m = DepthErrorModel(noise_at_1m=0.01, quantum_m=0.001)
    out = apply_depth_errors(_square(z=0.61234), m, stream(13, 99), fx=100.0)
    v = out[out > 0].astype(np.float64)
    np.testing.assert_allclose(v * 1000, np.round(v * 1000), atol=1e-3)


# --------------------------------------------------------------------------- in MuJoCo
@pytest.fixture(scope="module")
def artifacts(tmp_path_factory) -> tuple[Path, Path]:
    """The small mug lidar model of the node-graph tests and the small mug depth model of
    test_bag_collect.py."""
    root = tmp_path_factory.mktemp("twin")
    src = (Path(__file__).parent / "test_bag_collect.py").read_text()
    depth_spec = re.search(r'DEPTH_SPEC = """(.*?)"""', src, re.S).group(1)  # type: ignore[union-attr]
    (root / "mugd.yaml").write_text(depth_spec)
    out = []
    for spec, name in ((LIDAR_SPEC, "mugl"), (root / "mugd.yaml", "mugd")):
        subprocess.run(
            [
                sys.executable,
                "-m",
                "voa_core.cli",
                "prepare",
                str(spec),
                "--out",
                str(root / name),
                "--quiet",
            ],
            check=True,
        )
        out.append(root / name)
    return out[0], out[1]


#: sha256 of the readings below, made by the twin before twin profiles existed (commit
#: 81a65cb, ``MujocoObserver(model, noise_std=0.003, seed=5, placement_xy=0.002,
#: placement_yaw=0.01)``, poses 0-3 x every configuration, lidar model then depth model).
#: Regenerate it from that commit if the test specs or the pose sampling change.
IDEAL_READINGS_SHA256 = "76cbe079a9ea5f78642587b04ee4ff9b42e336a7b96435b8bcc117fdee788f8e"


def test_ideal_profile_reproduces_the_twin_before_profiles_bit_for_bit(artifacts) -> None:
    from voa_sim_bridge.collect import MujocoObserver

    h = hashlib.sha256()
    for art in artifacts:
        m = load_artifact(art)
        obs = MujocoObserver(
            m, noise_std=0.003, seed=5, placement_xy=0.002, placement_yaw=0.01, profile="ideal"
        )
        try:
            for k in range(4):
                for x in range(m.n_configs):
                    h.update(np.ascontiguousarray(obs.observe(k, x)).tobytes())
        finally:
            obs.close()
    assert h.hexdigest() == IDEAL_READINGS_SHA256


@pytest.mark.parametrize("which", [0, 1])
def test_lab_readings_differ_from_ideal_and_do_not_depend_on_order(artifacts, which) -> None:
    from voa_sim_bridge.collect import MujocoObserver

    m = load_artifact(artifacts[which])
    lab = MujocoObserver(m, seed=2, profile="lab")
    ideal = MujocoObserver(m, seed=2, profile="ideal")
    try:
        pairs = [(k, x) for k in range(3) for x in range(min(3, m.n_configs))]
        fwd = {p: lab.observe(*p) for p in pairs}
        back = {p: lab.observe(*p) for p in reversed(pairs)}
        for p in pairs:
            np.testing.assert_array_equal(fwd[p], back[p])  # keyed draws, not a sequence
        differ = [not np.array_equal(fwd[p], ideal.observe(*p), equal_nan=True) for p in pairs]
        assert all(differ)
        other = MujocoObserver(m, seed=3, profile="lab")
        try:
            assert not np.array_equal(other.observe(0, 0), fwd[(0, 0)], equal_nan=True)
        finally:
            other.close()
    finally:
        lab.close()
        ideal.close()


def test_lab_lidar_reading_has_the_real_drivers_values(artifacts) -> None:
    """Lost packets are NaN (not measured) in whole packets, every other beam a return in
    millimetres or +inf, as the LDS-01 driver publishes."""
    from voa_sim_bridge.collect import MujocoObserver

    m = load_artifact(artifacts[0])
    prof = replace(PROFILES["lab"], lidar=replace(PROFILES["lab"].lidar, packet_loss_prob=0.2))
    obs = MujocoObserver(m, seed=1, profile=prof)
    try:
        r = np.asarray(obs.observe(0, 0), dtype=np.float64)
    finally:
        obs.close()
    nan = np.isnan(r).reshape(-1, LDS01_BEAMS_PER_PACKET)
    assert nan.any() and (nan.all(axis=1) | ~nan.any(axis=1)).all()
    fin = r[np.isfinite(r)]
    assert fin.size > 0
    np.testing.assert_allclose(fin * 1000, np.round(fin * 1000), atol=1e-3)
    assert set(np.unique(r[~np.isnan(r) & ~np.isfinite(r)])) <= {np.inf}


def test_collect_records_the_profile_in_the_dataset(artifacts, tmp_path) -> None:
    from voa_core.evaluation import load_dataset
    from voa_sim_bridge.collect import collect_dataset

    m = load_artifact(artifacts[0])
    bag = collect_dataset(m, tmp_path / "bag", profile="lab", seed=4)
    ds = load_dataset([bag], m)
    assert ds.info["twin_profile"] == "lab"
    assert TwinProfile.from_dict(ds.info["twin_profile_params"]) == PROFILES["lab"]
    with pytest.raises(ValueError, match="twin profile"):
        collect_dataset(m, tmp_path / "bag2", backend="predicted", profile="lab")


#: The paper's lab Table I for HOLDER: lidar mean error per configuration I-IV (mm), depth mean
#: IoU per configuration I-VI.
PAPER_LIDAR_MEAN_MM = (1.6, 3.9, 0.8, 3.0)
PAPER_DEPTH_MEAN_IOU = (0.6, 0.5, 0.6, 0.6, 0.4, 0.3)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_lab_profile_gives_the_papers_table_one_for_holder(tmp_path) -> None:
    """The acceptance of the lab profile, on the shipped HOLDER specs (``voa collect --profile
    lab`` then Table I): lidar mean of the per-configuration means within [0.5, 2] x the paper's,
    their spread at least half the paper's; depth mean IoU within 0.1 of the paper's."""
    from voa_core.evaluation import load_dataset, table_one
    from voa_sim_bridge.collect import collect_dataset

    means = {}
    for sensor in ("lidar", "depth"):
        art = tmp_path / sensor
        subprocess.run(
            [
                sys.executable,
                "-m",
                "voa_core.cli",
                "prepare",
                f"endstop_holder_{sensor}",
                "--out",
                str(art),
                "--quiet",
            ],
            check=True,
        )
        m = load_artifact(art)
        bag = collect_dataset(m, tmp_path / f"bag_{sensor}", profile="lab", seed=0)
        means[sensor] = np.array([r.mean for r in table_one(m, load_dataset([bag], m))])
    paper = float(np.mean(PAPER_LIDAR_MEAN_MM))
    lidar = means["lidar"]
    assert 0.5 * paper <= lidar.mean() <= 2.0 * paper
    assert np.ptp(lidar) >= 0.5 * np.ptp(PAPER_LIDAR_MEAN_MM)
    assert abs(means["depth"].mean() - float(np.mean(PAPER_DEPTH_MEAN_IOU))) <= 0.1
