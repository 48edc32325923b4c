"""View search beyond the fixed candidate set (issue #23): voa_core.view_limits and
voa_core.view_search."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as MplPath

from voa_core import similarity as simlib
from voa_core.artifact import load_artifact
from voa_core.depth_image import CameraIntrinsics, downsample_depth
from voa_core.depth_prediction import predict_depth
from voa_core.lidar_prediction import LidarModel, predict_lidar
from voa_core.objects import builtin_mesh
from voa_core.sensor_configs import (
    DEFAULT_CAMERA_OFFSET,
    depth_camera_configs,
    look_at_yaw_pose,
    optical_look_at,
)
from voa_core.stable_poses import rotation_z
from voa_core.view_limits import (
    LINK_NAMES,
    ArmViewLimits,
    Box,
    Capsule,
    Disc,
    LidarArea,
    ViewLimitError,
)
from voa_core.view_prediction import (
    RayCaster,
    _depth_hits,
    downsample_hits,
    predict_depth_culled,
)
from voa_core.view_search import (
    ArmViewSpace,
    LidarViewSpace,
    PredictedVoa,
    arm_limits_from_model,
    blocked_beams,
    predict_lidar_culled,
    predicted_observations,
    search_depth_view,
    search_lidar_view,
    search_view,
)
from voa_core.voa import voa_all

SQUARE = np.array([[-0.1, -0.6], [1.1, -0.6], [1.1, 0.6], [-0.1, 0.6]])
DROP = np.array([0.5, 0.0])


def _area(**kw: object) -> LidarArea:
    args: dict[str, object] = {
        "polygon": SQUARE,
        "height": 0.03,
        "keep_out_discs": [Disc(DROP, 0.15), Disc(np.array([0.0, -0.45]), 0.25)],
    }
    args.update(kw)
    return LidarArea(**args)  # type: ignore[arg-type]


def _arm_base() -> np.ndarray:
    t = rotation_z(np.pi / 2)
    t[:3, 3] = [0.5, -0.45, 0.0]
    return t


class Recorder:
    """A cheap synthetic objective on the laser / joint parameters that records every call."""

    def __init__(self, fn):  # type: ignore[no-untyped-def]
        self.fn = fn
        self.poses: list[np.ndarray] = []
        self.params: list[np.ndarray] = []

    def __call__(self, poses: np.ndarray, params: np.ndarray) -> np.ndarray:
        self.poses.extend(poses)
        self.params.extend(params)
        return np.asarray(self.fn(params), dtype=np.float64)


def _bump(peak: np.ndarray, width: float, height: float = 1.0):  # type: ignore[no-untyped-def]
    return lambda p: height * np.exp(-np.sum((p[:, :2] - peak) ** 2, axis=1) / (2 * width**2))


# -- the refusal of a pose outside the limits ------------------------------------------------
def test_lidar_refusal_names_the_violated_limit() -> None:
    area = _area(footprint_radius=0.05)
    ok = look_at_yaw_pose([0.9, 0.3, 0.03], [0.5, 0.0, 0.03])
    area.check_pose(ok)  # inside, clear of every zone
    cases = {
        "reachable_area": look_at_yaw_pose([1.5, 0.0, 0.03], [0.5, 0.0, 0.03]),
        "keep_out": look_at_yaw_pose([0.6, 0.05, 0.03], [0.5, 0.0, 0.03]),
        "beam_height": look_at_yaw_pose([0.9, 0.3, 0.10], [0.5, 0.0, 0.10]),
    }
    for limit, pose in cases.items():
        with pytest.raises(ViewLimitError) as err:
            area.check_pose(pose)
        assert err.value.limit == limit
        assert str(err.value).startswith(limit)
    # Within the footprint of the boundary: refused, named as the area.
    with pytest.raises(ViewLimitError, match="reachable_area"):
        area.check_pose(look_at_yaw_pose([1.08, 0.0, 0.03], [0.5, 0.0, 0.03]))
    # The actor's base disc.
    with pytest.raises(ViewLimitError, match="keep-out disc 1"):
        area.check_pose(look_at_yaw_pose([0.1, -0.3, 0.03], [0.5, 0.0, 0.03]))
    tilted = ok.copy()
    tilted[:3, :3] = tilted[:3, :3] @ np.array(
        [[1, 0, 0], [0, np.cos(0.1), -np.sin(0.1)], [0, np.sin(0.1), np.cos(0.1)]]
    )
    with pytest.raises(ViewLimitError) as err:
        area.check_pose(tilted)
    assert err.value.limit == "level"
    # A keep-out polygon.
    area2 = _area(keep_out_polygons=[np.array([[0.8, 0.2], [1.0, 0.2], [1.0, 0.4], [0.8, 0.4]])])
    with pytest.raises(ViewLimitError, match="keep-out polygon 0"):
        area2.check_pose(ok)


def test_arm_refusal_names_the_violated_limit() -> None:
    base = _arm_base()
    keep = Capsule(np.array([0.0, -0.45, 0.0]), np.array([0.0, -0.45, 1.0]), 0.25)
    lim = ArmViewLimits(base_pose=base, camera_offset=DEFAULT_CAMERA_OFFSET, keep_out=[keep])
    good = np.array([0.0, -1.2, 1.2, -1.6, -1.57, 0.0])
    lim.check_joints(good)
    bad_joint = good.copy()
    bad_joint[2] = 3.5  # the elbow's limit is +-pi
    with pytest.raises(ViewLimitError) as err:
        lim.check_joints(bad_joint)
    assert err.value.limit == "joint_limits" and "elbow" in str(err.value)
    down = np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.0])  # upper arm pointing below the table
    lim_nobox = ArmViewLimits(
        base_pose=base,
        camera_offset=DEFAULT_CAMERA_OFFSET,
        workspace_min=np.array([-2.0, -2.0, -2.0]),
        workspace_max=np.array([2.0, 2.0, 2.0]),
    )
    with pytest.raises(ViewLimitError) as err:
        lim_nobox.check_joints(down)
    assert err.value.limit == "table_clearance"
    with pytest.raises(ViewLimitError) as err:
        lim.check_joints(down)
    assert err.value.limit == "workspace_box"  # the box (z >= 0 in base) comes first
    # Turn the arm to the actor's side: the keep-out capsule around the actor's base.
    towards_actor = good.copy()
    towards_actor[0] = -np.pi / 2
    why = lim.violation(towards_actor)
    assert why is not None and why[0] == "keep_out_volume", why
    with pytest.raises(ViewLimitError, match="keep-out volume 0"):
        lim.check_joints(towards_actor)
    # A camera pose that the joints do not produce.
    pose = lim.camera_poses(good)
    lim.check_joints(good, pose)
    moved = pose.copy()
    moved[0, 3] += 0.01
    with pytest.raises(ViewLimitError) as err:
        lim.check_joints(good, moved)
    assert err.value.limit == "ik_consistency"
    # IK from a nearby seed reproduces the joints; an unreachable pose is refused by IK.
    q = lim.check_camera_pose(pose, good + 0.05)
    np.testing.assert_allclose(lim.camera_poses(q), pose, atol=1e-5)
    far = pose.copy()
    far[:3, 3] += [3.0, 0.0, 0.0]
    with pytest.raises(ViewLimitError) as err:
        lim.check_camera_pose(far, good)
    assert err.value.limit == "ik"
    # The movej path from q_start through the table is refused though the target is fine.
    start = np.array([0.0, -1.2, 1.2, -1.6, -1.57, 0.0])
    target = np.array([2.69, 2.94, -3.05, 2.28, 3.02, 2.87])  # the elbow dips below z = 0
    free = ArmViewLimits(base_pose=base, camera_offset=DEFAULT_CAMERA_OFFSET)
    assert free.violation(start) is None and free.violation(target) is None
    via = ArmViewLimits(base_pose=base, camera_offset=DEFAULT_CAMERA_OFFSET, q_start=start)
    why = via.violation(target)
    assert why is not None and why[0] == "path", why
    assert not via.feasible(target[None])[0]


def test_feasible_agrees_with_violation() -> None:
    rng = np.random.default_rng(3)
    area = _area(footprint_radius=0.04)
    xy = rng.uniform([-0.3, -0.8], [1.3, 0.8], (400, 2))
    assert np.array_equal(area.feasible(xy), [area.violation(p) is None for p in xy])
    keep = Box(np.array([-0.4, -0.8, 0.0]), np.array([0.3, -0.2, 0.6]))
    lim = ArmViewLimits(base_pose=_arm_base(), camera_offset=DEFAULT_CAMERA_OFFSET, keep_out=[keep])
    q = rng.uniform(-np.pi, np.pi, (300, 6))
    ok = lim.feasible(q)
    assert 0 < ok.sum() < len(q)
    assert np.array_equal(ok, [lim.violation(v) is None for v in q])


# -- the search finds a known optimum ---------------------------------------------------------
def test_search_finds_the_optimum_of_a_synthetic_landscape() -> None:
    from scipy.optimize import minimize

    area = _area()
    space = LidarViewSpace(area, DROP)
    # A broad lower hill next to the fixed ring and a narrow high peak far from it.
    peak = np.array([0.95, 0.42])
    land = lambda p: _bump(np.array([0.5, 0.45]), 0.25, 0.5)(p) + _bump(peak, 0.12)(p)  # noqa: E731
    optimum = minimize(
        lambda v: -land(v[None])[0], peak, method="Nelder-Mead", options={"xatol": 1e-10}
    ).x
    assert area.violation(optimum) is None
    ring = np.array([[0.9, 0.0, 0.03], [0.5, 0.4, 0.03]])
    fixed = space.params_of(look_at_yaw_pose(ring, [0.5, 0.0, 0.03]))
    fn = Recorder(land)
    res = search_view(space, fn, fixed_params=fixed, max_evaluations=120, seed=1)
    assert np.linalg.norm(res.params - optimum) < 0.01, res.params
    assert res.voa >= res.best_fixed_voa and not res.from_fixed
    assert res.n_evaluations <= 120
    # Fixed configurations were scored first.
    np.testing.assert_array_equal(res.evaluated_params[:2], fixed)
    np.testing.assert_allclose(res.fixed_voa, land(fixed))
    # Not one lucky seed: most seeds climb the narrow peak rather than the hill.
    errs = [
        np.linalg.norm(
            search_view(
                space, lambda x, p: land(p), fixed_params=fixed, max_evaluations=120, seed=s
            ).params
            - optimum
        )  # fmt: skip
        for s in range(20)
    ]
    assert sum(e < 0.02 for e in errs) >= 17, np.round(errs, 3)


def test_arm_search_finds_the_optimum_of_a_synthetic_landscape() -> None:
    lim = ArmViewLimits(base_pose=_arm_base(), camera_offset=DEFAULT_CAMERA_OFFSET)
    intr = CameraIntrinsics(width=32, height=18, fx=22.5, fy=22.5, cx=16.0, cy=9.0)
    space = ArmViewSpace(lim, poi=[0.5, 0.0, 0.0], intrinsics=intr)
    q_star = np.array([0.3, -1.3, 1.4, -1.7, -1.5, 0.2])
    assert lim.violation(q_star) is None
    fn = Recorder(lambda q: np.exp(-np.sum((q - q_star) ** 2, axis=1) / (2 * 0.3**2)))
    fixed = np.array([[0.0, -1.2, 1.2, -1.6, -1.57, 0.0]])
    res = search_view(space, fn, fixed_params=fixed, max_evaluations=400, seed=0)
    assert np.abs(res.params - q_star).max() < 0.05, res.params - q_star
    assert res.voa >= res.best_fixed_voa


def test_same_seed_same_result_other_seed_other_samples() -> None:
    space = LidarViewSpace(_area(), DROP)
    fn = _bump(np.array([0.9, -0.3]), 0.1)

    def run(seed: int):  # type: ignore[no-untyped-def]
        return search_view(space, lambda x, p: fn(p), max_evaluations=60, seed=seed)

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a.evaluated_params, b.evaluated_params)
    np.testing.assert_array_equal(a.params, b.params)
    assert a.voa == b.voa and a.n_evaluations == b.n_evaluations
    assert not np.array_equal(a.evaluated_params[:10], c.evaluated_params[:10])


def test_budgets_and_cost() -> None:
    space = LidarViewSpace(_area(), DROP)
    fn = Recorder(_bump(np.array([0.9, -0.3]), 0.1))
    res = search_view(space, fn, max_evaluations=25, seed=0)
    assert res.n_evaluations == len(fn.params) <= 25
    res_t = search_view(space, lambda x, p: fn.fn(p), max_evaluations=10**6, time_budget=0.2)
    assert res_t.stopped_by in ("time", "converged") and res_t.elapsed_s < 5.0
    # A cost that grows with the distance from (0.1, 0.5) moves the optimum towards it.
    home = np.array([0.1, 0.5])
    flat = lambda x, p: np.full(len(p), 0.5)  # noqa: E731
    res_c = search_view(
        space,
        flat,
        cost=lambda poses: np.linalg.norm(poses[:, :2, 3] - home, axis=1),
        max_evaluations=150,
        seed=0,
    )
    assert np.linalg.norm(res_c.params - home) < 0.02
    assert res_c.objective == pytest.approx(res_c.voa - np.linalg.norm(res_c.params - home))


def test_infeasible_fixed_configurations_are_reported_not_used() -> None:
    space = LidarViewSpace(_area(), DROP)
    fn = Recorder(lambda p: p[:, 0])
    fixed = np.array([[0.5, 0.05], [0.9, 0.0]])  # the first lies in the drop keep-out
    res = search_view(space, fn, fixed_params=fixed, max_evaluations=20)
    assert res.fixed_feasible.tolist() == [False, True]
    assert np.isnan(res.fixed_voa[0]) and res.best_fixed_index == 1
    assert not any(np.allclose(p, fixed[0]) for p in fn.params)
    with pytest.raises(ValueError, match="no feasible candidate"):
        tiny = LidarArea(polygon=[[0.45, -0.01], [0.55, -0.01], [0.5, 0.01]], height=0.03,
                         keep_out_discs=[Disc(DROP, 0.15)])  # fmt: skip
        search_view(LidarViewSpace(tiny, DROP), fn, max_evaluations=20)


# -- safety as a property ---------------------------------------------------------------------
@st.composite
def star_polygon(draw, centre_box: float = 1.0, r_lo: float = 0.2, r_hi: float = 1.0):  # type: ignore[no-untyped-def]
    n = draw(st.integers(3, 9))
    cx = draw(st.floats(-centre_box, centre_box))
    cy = draw(st.floats(-centre_box, centre_box))
    radii = draw(st.lists(st.floats(r_lo, r_hi), min_size=n, max_size=n))
    offset = draw(st.floats(0, 2 * np.pi))
    ang = offset + 2 * np.pi * np.arange(n) / n
    return np.column_stack([cx + np.array(radii) * np.cos(ang), cy + np.array(radii) * np.sin(ang)])


def _dense_boundary(poly: np.ndarray, step: float = 5e-4) -> np.ndarray:
    a, b = poly, np.roll(poly, -1, axis=0)
    pts = []
    for p, q in zip(a, b, strict=True):
        n = max(2, int(np.ceil(np.linalg.norm(q - p) / step)) + 1)
        pts.append(p + np.linspace(0, 1, n)[:, None] * (q - p))
    return np.concatenate(pts)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    poly=star_polygon(),
    holes=st.lists(star_polygon(r_lo=0.05, r_hi=0.3), max_size=2),
    discs=st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.02, 0.5)), max_size=3),
    footprint=st.floats(0.0, 0.08),
    seed=st.integers(0, 2**16),
)
def test_lidar_search_never_scores_or_returns_an_infeasible_pose(
    poly, holes, discs, footprint, seed
) -> None:  # type: ignore[no-untyped-def]
    area = LidarArea(
        polygon=poly,
        height=0.05,
        keep_out_polygons=holes,
        keep_out_discs=[Disc(np.array([x, y]), r) for x, y, r in discs],
        footprint_radius=footprint,
    )
    space = LidarViewSpace(area, [0.0, 0.0])
    peak = np.asarray(poly).mean(axis=0)
    fn = Recorder(_bump(peak, 0.3))
    fixed = np.random.default_rng(seed).uniform(-1.5, 1.5, (4, 2))  # some are outside
    try:
        res = search_view(space, fn, fixed_params=fixed, max_evaluations=40, seed=seed,
                          max_rejection_rounds=10)  # fmt: skip
    except ValueError as exc:
        assert "no feasible candidate" in str(exc)
        assert not fn.params
        return
    # Independent check: matplotlib's point-in-polygon, distances to densely sampled edges
    # (at most 0.5 mm apart; a sampled distance is never below the true one).
    outer = MplPath(poly)
    zones = [MplPath(h) for h in holes]
    edges = [_dense_boundary(np.asarray(p)) for p in [poly, *holes]]
    tol = 1e-9
    for pose in [*fn.poses, res.sensor_pose]:
        area.check_pose(pose)  # never raises
        xy = pose[:2, 3]
        assert outer.contains_point(xy, radius=0.0)
        assert not any(z.contains_point(xy, radius=0.0) for z in zones)
        for e in edges:
            assert np.min(np.linalg.norm(e - xy, axis=1)) >= footprint - tol
        for x, y, r in discs:
            assert np.hypot(xy[0] - x, xy[1] - y) >= r + footprint - tol
        assert abs(pose[2, 3] - 0.05) < 1e-12 and pose[2, 2] == 1.0
    assert res.voa == max(fn.fn(np.asarray(fn.params)))


def _dense_link_clearance(lim: ArmViewLimits, q: np.ndarray) -> tuple[float, list[float]]:
    """Independent check: each link sampled every 1 mm; min (table margin, keep-out margins)."""
    chain, _ = lim.chain(q)
    table, keep = np.inf, [np.inf] * len(lim.keep_out)
    for i in range(7):
        a, b = chain[i], chain[i + 1]
        n = max(2, int(np.linalg.norm(b - a) / 0.001) + 1)
        pts = a + np.linspace(0, 1, n)[:, None] * (b - a)
        r = lim.link_radii[i] + lim.clearance
        if i > 0:
            table = min(table, float(pts[:, 2].min() - r - lim.table_z))
        for k, vol in enumerate(lim.keep_out):
            if isinstance(vol, Box):
                d = np.linalg.norm(np.maximum(np.maximum(vol.lo - pts, pts - vol.hi), 0), axis=1)
            else:
                ab = vol.b - vol.a
                t = np.clip((pts - vol.a) @ ab / max(ab @ ab, 1e-300), 0, 1)
                d = np.linalg.norm(pts - (vol.a + t[:, None] * ab), axis=1) - vol.radius
            keep[k] = min(keep[k], float(d.min() - r))
    return table, keep


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    boxes=st.lists(
        st.tuples(st.floats(-0.6, 0.6), st.floats(-1.0, 0.0), st.floats(0.05, 0.4)), max_size=2
    ),
    capsule_r=st.floats(0.05, 0.3),
    z_hi=st.floats(0.6, 1.2),
    seed=st.integers(0, 2**16),
)
def test_arm_search_never_scores_or_returns_an_infeasible_pose(
    boxes, capsule_r, z_hi, seed
) -> None:  # type: ignore[no-untyped-def]
    vols: list[Box | Capsule] = [
        Box(np.array([x - s, y - s, 0.0]), np.array([x + s, y + s, 2 * s])) for x, y, s in boxes
    ]
    vols.append(Capsule(np.array([0.0, -0.45, 0.0]), np.array([0.0, -0.45, 0.8]), capsule_r))
    lim = ArmViewLimits(
        base_pose=_arm_base(),
        camera_offset=DEFAULT_CAMERA_OFFSET,
        workspace_max=np.array([0.9, 0.9, z_hi]),
        keep_out=vols,
    )
    intr = CameraIntrinsics(width=32, height=18, fx=22.5, fy=22.5, cx=16.0, cy=9.0)
    space = ArmViewSpace(lim, poi=[0.5, 0.0, 0.0], intrinsics=intr, centring_weight=0.1)
    fn = Recorder(lambda q: -np.sum((q - 0.3) ** 2, axis=1))
    try:
        res = search_view(space, fn, n_seed=8, population=8, max_evaluations=30, seed=seed)
    except ValueError as exc:
        assert "no feasible candidate" in str(exc)
        return
    base_inv = np.linalg.inv(lim.base_pose)
    for q in [*fn.params, res.params]:
        lim.check_joints(q)  # never raises
        assert np.all(q >= lim.joint_lower) and np.all(q <= lim.joint_upper)
        chain, cam = lim.chain(q)
        local = chain @ base_inv[:3, :3].T + base_inv[:3, 3]
        assert np.all(local[1:] >= lim.workspace_min - 1e-12)
        assert np.all(local[1:] <= lim.workspace_max + 1e-12)
        table, keep = _dense_link_clearance(lim, q)
        assert table >= -1e-9 and min(keep, default=0.0) >= -1e-9


# -- prediction on demand ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def mug() -> object:
    return builtin_mesh("mug")


def _object_poses(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = rotation_z(rng.uniform(-np.pi, np.pi, n))
    t[:, :3, 3] = np.column_stack(
        [0.5 + rng.normal(0, 0.01, n), rng.normal(0, 0.01, n), np.zeros(n)]
    )
    return np.asarray(t)


def test_culled_lidar_prediction_equals_predict_lidar(mug) -> None:  # type: ignore[no-untyped-def]
    tp = _object_poses(12, 0)
    pos = np.array([[0.9, 0.0, 0.03], [0.3, 0.25, 0.05], [0.52, 0.0, 0.04], [2.0, 2.0, 0.03]])
    tx = look_at_yaw_pose(pos, [0.5, 0.0, 0.03])
    model = LidarModel(360, 0.0, 0.12, 3.5)
    full = predict_lidar(mug, tp, tx, model=model, table_z=0.0)
    np.testing.assert_array_equal(predict_lidar_culled(mug, tp, tx, model=model, table_z=0.0), full)
    sector = (np.pi * 0.9, np.pi * 1.1)
    blocked = blocked_beams(model, sector)
    assert blocked.sum() == 37  # 36 degrees at 1 degree a beam, both ends included
    part = predict_lidar_culled(mug, tp, tx, model=model, blocked_sector=sector)
    assert np.all(np.isposinf(part[..., blocked]))
    np.testing.assert_array_equal(part[..., ~blocked], full[..., ~blocked])
    # Rotating the laser by the blocked sector's centre hides the object from the first laser.
    turned = tx[:1].copy()
    turned[0, :3, :3] = turned[0, :3, :3] @ rotation_z(np.pi)[:3, :3]
    assert np.all(~np.isfinite(predict_lidar_culled(mug, tp, turned, model=model,
                                                    blocked_sector=sector)))  # fmt: skip


def test_predicted_voa_support_and_cache(mug) -> None:  # type: ignore[no-untyped-def]
    n, g = 24, 10
    rng = np.random.default_rng(1)
    tp = _object_poses(n, 2)
    gamma = rng.uniform(0, 1, (n, g))
    belief = rng.dirichlet(np.ones(n))
    belief[[3, 7, 11]] = 0.0
    sim = simlib.get("lidar_exp_norm")
    tx = look_at_yaw_pose(np.array([[0.8, 0.1, 0.03], [0.3, -0.2, 0.03]]), [0.5, 0.0, 0.03])
    fn = PredictedVoa(mug, tp, gamma, belief, sim, sensor="lidar")
    assert fn.support.tolist() == [i for i in range(n) if i not in (3, 7, 11)]
    got = fn(tx)
    obs = predict_lidar(mug, tp, tx)
    want = voa_all(belief, gamma, np.stack([sim.matrix(o, o) for o in obs]))
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert fn.n_computed == 2
    np.testing.assert_array_equal(fn(tx[::-1]), got[::-1])
    assert fn.n_computed == 2  # both from the cache
    s = fn.similarity_matrix(tx[0])
    assert s is not None and s.shape == (n - 3, n - 3)
    # The log-space likelihood (tau3 with a sharp sigma) scores without underflow.
    sharp = simlib.get("lidar_gaussian", sigma=0.002)
    lg = PredictedVoa(mug, tp, gamma, belief, sharp, sensor="lidar", log_space=True)(tx)
    assert np.all(np.isfinite(lg))


# -- real artifacts ---------------------------------------------------------------------------
def test_searched_voa_at_least_best_fixed_on_the_small_mug(mug_artifact: Path) -> None:
    model = load_artifact(mug_artifact)
    area = _area()
    belief = model.pose_set.weights
    assert np.all(area.feasible(model.sensor_poses[:, :2, 3]))
    gains = {}
    for name in model.similarity:
        res = search_lidar_view(model, name, belief, area, max_evaluations=64, seed=0)
        assert res.voa >= res.best_fixed_voa
        assert res.n_evaluations <= 64
        # The fixed set's VOA is the helper's decision on the stored stack (not predicted).
        stored = voa_all(belief, model.grasp_scores, model.similarity[name])
        np.testing.assert_array_equal(res.fixed_voa, stored)
        assert res.best_fixed_voa == stored.max()
        area.check_pose(res.sensor_pose)
        gains[name] = res.voa - res.best_fixed_voa
        # Predicted again on demand: the artifact's own observations give the same VOA.
        again = search_lidar_view(
            model, name, belief, area, max_evaluations=12, seed=0, use_stored_fixed=False
        )
        sim = model.similarity_function(name)
        obs = np.asarray(model.observations)
        fixed = voa_all(belief, model.grasp_scores, np.stack([sim.matrix(o, o) for o in obs]))
        np.testing.assert_allclose(again.fixed_voa, fixed, atol=1e-12)
        assert again.voa >= again.best_fixed_voa
        # What the actor needs for the chosen pose: its predicted scans of every pose.
        pred = predicted_observations(model, res.sensor_pose)
        assert pred.shape == (model.n_poses, 360)
        np.testing.assert_array_equal(
            predicted_observations(model, model.sensor_poses[3]), model.observations[3]
        )
    assert max(gains.values()) > 0.005, gains  # the search finds better views than the ring


def test_depth_search_from_the_fixed_configurations(mug) -> None:  # type: ignore[no-untyped-def]
    intr = CameraIntrinsics(width=40, height=24, fx=28.0, fy=28.0, cx=20.0, cy=12.0)
    base = _arm_base()
    cfg = depth_camera_configs([0.5, 0.0, 0.0], intr, k=3, n_samples=4000, seed=0,
                               base_pose=base, d_max=0.8, d_min=0.2)  # fmt: skip
    lim = ArmViewLimits(base_pose=base, camera_offset=DEFAULT_CAMERA_OFFSET)
    assert lim.feasible(cfg.joints).all()
    n = 8
    tp = _object_poses(n, 4)
    gamma = np.random.default_rng(5).uniform(0, 1, (n, 6))
    fn = PredictedVoa(mug, tp, gamma, np.ones(n), simlib.get("depth_iou"), sensor="depth",
                      intrinsics=intr)  # fmt: skip
    space = ArmViewSpace(lim, poi=[0.5, 0.0, 0.0], intrinsics=intr)
    res = search_view(space, fn, fixed_params=cfg.joints, max_evaluations=30, seed=0)
    assert res.voa >= res.best_fixed_voa >= np.nanmax(res.fixed_voa) - 1e-15
    lim.check_joints(res.params, res.sensor_pose)

    # A model-built limit set carries the spec's base and mount.
    class _M:  # the fields arm_limits_from_model reads
        spec = {"sensor": {"arm": {"base_xyz": [0.5, -0.45, 0.0], "base_yaw": np.pi / 2,
                                   "camera_offset": DEFAULT_CAMERA_OFFSET.tolist()}}}  # fmt: skip
        table_z = 0.0

    lm = arm_limits_from_model(_M(), clearance=0.03)
    np.testing.assert_allclose(lm.base_pose, base, atol=1e-12)
    assert lm.clearance == 0.03 and len(LINK_NAMES) == lm.link_radii.shape[0]


def test_depth_culled_prediction_and_sparse_downsampling(mug) -> None:  # type: ignore[no-untyped-def]
    intr = CameraIntrinsics(width=64, height=36, fx=45.0, fy=45.0, cx=32.1, cy=17.9)
    lim = ArmViewLimits(base_pose=_arm_base(), camera_offset=DEFAULT_CAMERA_OFFSET)
    q = np.random.default_rng(2).uniform(-np.pi, np.pi, (10, 6))
    cfg = depth_camera_configs([0.5, 0.0, 0.0], intr, k=6, n_samples=4000, seed=0,
                               base_pose=lim.base_pose, d_max=0.8, d_min=0.2)  # fmt: skip
    near = [
        optical_look_at([0.5, 0.3, 0.2], [0.5, 0.0, 0.0]),
        optical_look_at([0.52, 0.01, 0.04], [0.5, 0.3, 0.0]),  # inside the mug's box
        optical_look_at([0.5, 0.12, 0.05], [0.5, 0.0, 0.05]),  # very close: box past the image
    ]
    cams = np.concatenate([lim.camera_poses(q), cfg.camera_poses, np.stack(near)])
    tp = _object_poses(10, 3)
    full = predict_depth(mug, tp, cams, intr)
    assert (full > 0).sum() > 1000  # the fixed and the near cameras see the mug
    np.testing.assert_array_equal(predict_depth_culled(mug, tp, cams, intr), full)
    kk, rr, t = _depth_hits(RayCaster(mug), tp, cams, intr)
    for f in (2, 3):
        want = downsample_depth(full, f)
        got = downsample_hits(kk, rr, t, cams.shape[0] * tp.shape[0], intr, f).reshape(want.shape)
        np.testing.assert_array_equal(got > 0, want > 0)
        np.testing.assert_allclose(got, want, rtol=3e-7)


def test_restricted_similarity_inputs_give_the_same_matrix(mug) -> None:  # type: ignore[no-untyped-def]
    n = 16
    tp = _object_poses(n, 6)
    gamma = np.random.default_rng(0).uniform(0, 1, (n, 4))
    tx = look_at_yaw_pose(np.array([[0.8, 0.1, 0.03]]), [0.5, 0.0, 0.03])
    for name, kw in (("lidar_equivalence", {}), ("lidar_exp_norm", {"max_range": 1.0}),
                     ("lidar_gaussian", {"beam_mask": "both_finite"})):  # fmt: skip
        sim = simlib.get(name, **kw)
        fn = PredictedVoa(mug, tp, gamma, np.ones(n), sim, sensor="lidar")
        obs = fn.predict(tx)[0]
        np.testing.assert_array_equal(fn.matrix(obs), sim.matrix(obs, obs))
    intr = CameraIntrinsics(width=64, height=36, fx=45.0, fy=45.0, cx=32.0, cy=18.0)
    cam = ArmViewLimits(base_pose=_arm_base(), camera_offset=DEFAULT_CAMERA_OFFSET)
    iou = simlib.get("depth_iou")
    fd = PredictedVoa(mug, tp, gamma, np.ones(n), iou, sensor="depth", intrinsics=intr)
    cfg = depth_camera_configs([0.5, 0.0, 0.0], intr, k=1, n_samples=3000, seed=1,
                               base_pose=cam.base_pose, d_max=0.8, d_min=0.2)  # fmt: skip
    img = fd.predict(cfg.camera_poses)[0]
    assert (img > 0).any()
    np.testing.assert_array_equal(fd.matrix(img), iou.matrix(img, img))


def test_fixed_values_and_exact_rescoring(mug) -> None:  # type: ignore[no-untyped-def]
    space = LidarViewSpace(_area(), DROP)
    fn = Recorder(_bump(np.array([0.9, -0.3]), 0.1))
    fixed = np.array([[0.9, 0.0], [0.5, 0.4]])
    res = search_view(space, fn, fixed_params=fixed, fixed_values=[0.5, 2.0], max_evaluations=20)
    assert not any(np.allclose(p, f) for p in fn.params for f in fixed)  # not predicted
    assert res.n_evaluations == len(fn.params) <= 20
    np.testing.assert_array_equal(res.fixed_voa, [0.5, 2.0])
    assert res.from_fixed and res.best_fixed_index == 1 and res.voa == 2.0  # nothing beats it
    # A surrogate that is off by a bump: the exact re-scoring decides.
    exact = Recorder(_bump(np.array([0.9, -0.3]), 0.1))
    sur = Recorder(lambda p: _bump(np.array([0.9, -0.3]), 0.1)(p) + 0.3 * p[:, 0])
    res = search_view(space, sur, fixed_params=fixed, exact_objective=exact, n_exact=2,
                      max_evaluations=40, seed=0)  # fmt: skip
    assert len(exact.params) == 2 + 2  # the surrogate-scored fixed set and the two best
    assert res.voa == pytest.approx(float(exact.fn(res.params[None])[0]))
    assert res.voa >= res.best_fixed_voa
    np.testing.assert_allclose(res.fixed_voa, exact.fn(fixed))
    assert res.n_evaluations == len(sur.params) + len(exact.params)


def test_search_depth_view_on_a_depth_model(mug) -> None:  # type: ignore[no-untyped-def]
    from types import SimpleNamespace

    intr = CameraIntrinsics(width=64, height=36, fx=45.0, fy=45.0, cx=32.1, cy=17.9)
    base = _arm_base()
    cfg = depth_camera_configs([0.5, 0.0, 0.0], intr, k=3, n_samples=4000, seed=0,
                               base_pose=base, d_max=0.8, d_min=0.2)  # fmt: skip
    n = 8
    tp = _object_poses(n, 7)
    gamma = np.random.default_rng(8).uniform(0, 1, (n, 5))
    iou = simlib.get("depth_iou")
    obs = downsample_depth(predict_depth(mug, tp, cfg.camera_poses, intr), 2)
    stack = np.stack([iou.matrix(o, o) for o in obs]).astype(np.float32)
    model = SimpleNamespace(
        sensor_type="depth", mesh=mug, pose_transforms=tp, grasp_scores=gamma, n_poses=n,
        intrinsics=intr, downsample=2, lidar=None, table_z=0.0, poi=np.array([0.5, 0.0, 0.0]),
        sensor_joints=cfg.joints, sensor_poses=cfg.camera_poses,
        similarity={"depth_iou": stack}, similarity_params={"depth_iou": {}},
        similarity_function=lambda name: simlib.get(name),
        spec={"sensor": {"arm": {"base_xyz": [0.5, -0.45, 0.0], "base_yaw": np.pi / 2,
                                 "camera_offset": DEFAULT_CAMERA_OFFSET.tolist()}}},
    )  # fmt: skip
    belief = np.full(n, 1.0 / n)
    res = search_depth_view(model, "depth_iou", belief, max_evaluations=20, seed=0)
    np.testing.assert_array_equal(res.fixed_voa, voa_all(belief, gamma, stack))
    assert res.voa >= res.best_fixed_voa
    arm_limits_from_model(model).check_joints(res.params, res.sensor_pose)
    # The reported VOA is the exact model's: the observations the actor would predict.
    exact = PredictedVoa.from_model(model, "depth_iou", belief)
    assert res.voa == pytest.approx(float(exact(res.sensor_pose[None])[0]), abs=1e-12)
    pred = predicted_observations(model, res.sensor_pose)
    assert pred.shape == (n, 18, 32)


def test_capsule_segment_distance_matches_dense_sampling() -> None:
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, 1.0, 4001)
    for k in range(200):
        a = rng.normal(size=3)
        b = a.copy() if k % 5 == 0 else rng.normal(size=3)  # some balls
        cap = Capsule(a, b, 0.1)
        p = rng.normal(size=(16, 3))
        q = p if k % 7 == 0 else p + rng.normal(size=(16, 3))  # some point links
        exact = cap.segment_distance(p, q)
        dense = cap.distance(p[:, None, :] + s[None, :, None] * (q - p)[:, None, :]).min(axis=1)
        assert np.all(exact <= dense + 1e-12)
        np.testing.assert_allclose(exact, dense, atol=2e-5)


def test_blocked_mount_sector_makes_the_yaw_a_parameter() -> None:
    area = _area(blocked_sector=(0.75 * np.pi, 1.25 * np.pi))
    space = LidarViewSpace(area, DROP)
    assert space.dim == 3 and space.periodic.tolist() == [False, False, True]
    target = np.array([0.9, -0.3, 2.5])  # position and yaw

    def land(p: np.ndarray) -> np.ndarray:
        dyaw = (p[:, 2] - target[2] + np.pi) % (2 * np.pi) - np.pi
        return np.exp(-np.sum((p[:, :2] - target[:2]) ** 2, axis=1) / 0.02 - dyaw**2 / 0.5)

    fn = Recorder(land)
    res = search_view(space, fn, max_evaluations=150, seed=0)
    assert np.linalg.norm(res.params[:2] - target[:2]) < 0.02
    assert abs((res.params[2] - target[2] + np.pi) % (2 * np.pi) - np.pi) < 0.05
    for pose, p in zip(fn.poses, fn.params, strict=True):
        area.check_pose(pose)
        assert -np.pi <= p[2] <= np.pi
        assert np.isclose(np.arctan2(pose[1, 0], pose[0, 0]), p[2])
    # Without a blocked sector the laser faces the point of interest: two parameters.
    free = LidarViewSpace(_area(), DROP)
    pose = free.poses(np.array([[0.9, 0.3]]))[0]
    assert free.dim == 2 and np.allclose(pose[:2, 0], (DROP - [0.9, 0.3]) / 0.5)


def test_the_real_objective_is_deterministic(mug_artifact: Path) -> None:
    model = load_artifact(mug_artifact)
    belief = model.pose_set.weights

    def run(seed: int):  # type: ignore[no-untyped-def]
        return search_lidar_view(
            model, "lidar_exp_norm", belief, _area(), max_evaluations=30, seed=seed
        )

    a, b = run(3), run(3)
    np.testing.assert_array_equal(a.evaluated_params, b.evaluated_params)
    np.testing.assert_array_equal(a.evaluated_objective, b.evaluated_objective)
    assert a.voa == b.voa and np.array_equal(a.sensor_pose, b.sensor_pose)
