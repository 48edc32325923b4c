"""The workspace box bounds the whole arm, not only the flange and the TCP, and a movel's whole
path, not only its end points."""

from __future__ import annotations

import numpy as np
import pytest

from voa_core.ur5e_kinematics import (
    forward_kinematics,
    forward_kinematics_all,
    inverse_kinematics,
    matrix_to_pose_vector,
    pose_vector_to_matrix,
)
from voa_drivers.errors import LimitViolation
from voa_drivers.ur import MotionTimeouts, SafetyLimits, URController
from voa_drivers.ur.safety import ARM_POINT_NAMES

sim_ur = pytest.importorskip("voa_sim_bridge.ur_controller")

pytestmark = pytest.mark.timeout(60)
HOME = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
#: Forearm folded down: the elbow is the only high point (z 0.559 m; everything else <= 0.24 m).
ELBOW_UP = np.array([0.0, -1.2, 2.2, -2.6, -1.5708, 0.0])


def test_arm_points_are_the_joint_frames_the_tool_and_the_tcp():
    limits = SafetyLimits()
    pts = limits.arm_points(ELBOW_UP)
    assert pts.shape == (len(ARM_POINT_NAMES), 3)
    frames = forward_kinematics_all(ELBOW_UP)
    np.testing.assert_allclose(pts[:6], frames[:, :3, 3])
    tcp = forward_kinematics(ELBOW_UP) @ pose_vector_to_matrix(limits.tcp_offset)
    np.testing.assert_allclose(pts[-1], tcp[:3, 3])
    np.testing.assert_allclose(pts[7], (pts[5] + pts[-1]) / 2)  # tool midpoint
    # Batches: (n, 6) -> (n, 10, 3).
    assert limits.arm_points(np.stack([HOME, ELBOW_UP])).shape == (2, len(ARM_POINT_NAMES), 3)


def test_only_the_elbow_leaves_the_box():
    z = SafetyLimits().arm_points(ELBOW_UP)[:, 2]
    elbow = ARM_POINT_NAMES.index("elbow")
    others = np.delete(z, elbow)
    assert z[elbow] > 0.5 and others.max() < 0.3  # the fixture really isolates the elbow
    limits = SafetyLimits(workspace_max=np.array([0.9, 0.9, 0.4]))
    with pytest.raises(LimitViolation, match="(upper arm|elbow): .* leaves the workspace box"):
        limits.check_movej(ELBOW_UP, 0.5, 1.0)
    # The flange and TCP alone (the old check) would have passed.
    flange, tcp = limits.tcp_points(ELBOW_UP)
    assert flange[2] < 0.4 and tcp[2] < 0.4


def _top(limits: SafetyLimits, q: np.ndarray) -> float:
    """The highest surface point (z, m) of the arm's link capsules at ``q``."""
    ends, radii = limits.body_capsules(q)
    return float(np.max(ends[..., 2].max(axis=-1) + radii))


def _line_targets(x: float, z: float, ys: np.ndarray) -> list[np.ndarray]:
    """Joint solutions for flange positions (x, y, z), orientation of HOME, along y."""
    t = forward_kinematics(HOME)
    q, out = HOME.copy(), []
    for y in ys:
        t = t.copy()
        t[:3, 3] = (x, y, z)
        q = inverse_kinematics(t, q)
        out.append(q)
    return out


@pytest.fixture
def sim():
    with sim_ur.SimulatedURController(
        script_port=0, rtde_port=0, dashboard_port=0, realtime_factor=4.0
    ) as ctl:
        yield ctl


def test_only_the_middle_of_a_movel_leaves_the_box(sim):
    """The TCP moves on a straight line in y; the elbow rises in the middle of the path (the top
    of its housing is lower at the ends than near y = -0.35 m)."""
    ys = np.linspace(-0.45, -0.25, 21)
    qs = _line_targets(-0.25, 0.25, ys)
    top = np.array([_top(SafetyLimits(), q) for q in qs])
    zmax = round(float(max(top[0], top[-1])) + 0.002, 3)
    assert top.max() > zmax + 0.002
    tight = SafetyLimits(workspace_max=np.array([0.9, 0.9, zmax]))
    tcp = pose_vector_to_matrix(tight.tcp_offset)
    goal = matrix_to_pose_vector(forward_kinematics(qs[-1]) @ tcp)
    tight.check_movel(goal, 0.1, 0.5)  # the end points pass
    ports = dict(rtde_port=sim.rtde_port, script_port=sim.script_port, dashboard_port=None)
    with URController("127.0.0.1", timeouts=MotionTimeouts(start=3.0), **ports) as loose:
        loose.movej(qs[0])  # HOME's elbow is above zmax: get there with the loose box
    with URController("127.0.0.1", limits=tight, **ports) as ur:
        with pytest.raises(LimitViolation, match=r"movel: (upper arm|elbow) at sample \d+ of \d+"):
            ur.movel(goal)
        assert ur.programs_sent == 0
