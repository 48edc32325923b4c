"""The workspace box and the table plane bound the arm's body (#22 part 2, item 1): every link
as a capsule with its radius, the gripper body, the fingers as a box at full opening, with a
clearance; not only the joint-frame origins and points on the tool axis."""

from __future__ import annotations

import time

import numpy as np
import pytest

from voa_core.ur5e_kinematics import inverse_kinematics, pose_vector_to_matrix
from voa_drivers.errors import LimitViolation
from voa_drivers.ur import SafetyLimits
from voa_drivers.ur.safety import BODY_PART_NAMES, LINK_CAPSULES, SHOULDER_OFFSET_M

HOME = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
#: Forearm folded down: the elbow is the only high point (its frame origin at z 0.559 m).
ELBOW_UP = np.array([0.0, -1.2, 2.2, -2.6, -1.5708, 0.0])


def _q_for_tcp(pose: list[float], limits: SafetyLimits) -> np.ndarray:
    t = pose_vector_to_matrix(pose) @ np.linalg.inv(pose_vector_to_matrix(limits.tcp_offset))
    return inverse_kinematics(t, HOME)


def _old_points_inside(limits: SafetyLimits, q: np.ndarray) -> bool:
    """The check before: joint-frame origins, tool-axis points and the TCP in the box."""
    pts = limits.arm_points(q)
    return bool(np.all(pts >= limits.workspace_min) and np.all(pts <= limits.workspace_max))


def test_a_link_surface_leaves_the_box_while_its_axis_is_inside():
    loose = SafetyLimits()
    top_axis = float(loose.arm_points(ELBOW_UP)[:, 2].max())
    ends, radii = loose.body_capsules(ELBOW_UP)
    top_surface = float(np.max(ends[..., 2].max(axis=-1) + radii))
    assert top_surface > top_axis + 0.05  # the housings stand out of the axis by their radius
    # ELBOW_UP's TCP is below z = 0: this test is about the top face only.
    low = dict(workspace_min=np.array([-0.9, -0.9, -0.2]), table_z=-0.2)
    tight = SafetyLimits(workspace_max=np.array([0.9, 0.9, top_axis + 0.01]), **low)
    assert _old_points_inside(tight, ELBOW_UP)  # what the old check saw: inside
    with pytest.raises(LimitViolation, match=r"movej: (upper arm|elbow): its surface leaves"):
        tight.check_movej(ELBOW_UP, 0.5, 1.0)
    # Just above the surface, the same configuration passes.
    SafetyLimits(workspace_max=np.array([0.9, 0.9, top_surface + 0.001]), **low).check_movej(
        ELBOW_UP, 0.5, 1.0
    )


def test_the_upper_arm_lies_out_along_the_shoulder_axis():
    """The ~0.138 m shoulder offset: the upper arm's capsule is off the plane of the DH frame
    origins, so a box face between the two refuses it."""
    lim = SafetyLimits()
    ends, _ = lim.body_capsules(HOME)
    upper = BODY_PART_NAMES.index("upper arm")
    origins = lim.arm_points(HOME)[:2]  # shoulder and elbow frame origins
    off = ends[upper] - origins  # (2, 3): both ends moved out along the joint axis
    np.testing.assert_allclose(np.linalg.norm(off, axis=-1), SHOULDER_OFFSET_M, atol=1e-9)
    axis_y = float(origins[:, 1].mean())
    side = 1.0 if ends[upper, 0, 1] > axis_y else -1.0
    # A wall between the frame origins' plane and the upper arm.
    wall = axis_y + side * 0.05
    lo, hi = np.array([-0.9, -0.9, 0.0]), np.array([0.9, 0.9, 1.2])
    (hi if side > 0 else lo)[1] = wall
    tight = SafetyLimits(workspace_min=lo, workspace_max=hi)
    with pytest.raises(LimitViolation, match="shoulder|upper arm|elbow"):
        tight.check_arm_path(HOME[None], "home")


def test_the_fingers_below_the_table_while_the_tcp_is_above():
    lim = SafetyLimits()
    q = _q_for_tcp([-0.45, -0.15, 0.005, 0.0, np.pi, 0.0], lim)  # top-down, TCP 5 mm up
    assert _old_points_inside(lim, q)
    with pytest.raises(LimitViolation, match=r"fingers: .* z -0.005 m < the table plane"):
        lim.check_movej(q, 0.5, 1.0)
    # 15 mm up the fingertips (10 mm beyond the TCP) clear the table; the fingers keep no
    # clearance (they reach down to the object), even with the lab's 0.03 m for the links.
    SafetyLimits(clearance=0.03).check_movej(
        _q_for_tcp([-0.45, -0.15, 0.015, 0.0, np.pi, 0.0], lim), 0.5, 1.0
    )


def test_the_fingertips_beyond_the_tcp_leave_the_box():
    lim = SafetyLimits()
    q = _q_for_tcp([-0.6, -0.13, 0.3, 0.0, -np.pi / 2, 0.0], lim)  # approach along -x
    tcp_x = float(lim.tcp_points(q)[1][0])
    assert float(lim.finger_corners(q)[:, 0].min()) == pytest.approx(tcp_x - 0.01)
    tight = SafetyLimits(workspace_min=np.array([tcp_x - 0.005, -0.9, 0.0]))
    assert _old_points_inside(tight, q)  # the TCP is the old check's outermost point
    with pytest.raises(LimitViolation, match=r"fingers: .* x -0.610 m < the box's minimum"):
        tight.check_movej(q, 0.5, 1.0)
    SafetyLimits(workspace_min=np.array([tcp_x - 0.011, -0.9, 0.0])).check_movej(q, 0.5, 1.0)


def test_a_wrist_within_the_clearance_of_the_table_is_refused():
    lim = SafetyLimits()
    rv = [0.0, np.pi / 2, 0.0]  # tool axis horizontal, 0.07 m above the table
    q = _q_for_tcp([-0.5, -0.13, 0.07, *rv], lim)
    assert _old_points_inside(lim, q)
    SafetyLimits(clearance=0.0).check_movej(q, 0.5, 1.0)  # 25 mm between wrist and table
    with pytest.raises(
        LimitViolation, match=r"wrist \d: .*clearance 0.030 m\): z 0.025 m < the table plane"
    ):
        SafetyLimits(clearance=0.03).check_movej(q, 0.5, 1.0)
    # The same clearance from the box's faces: a box floor above the table counts too.
    with pytest.raises(LimitViolation, match=r"wrist \d: .* the box's minimum 0.010 m \+ 0.030"):
        SafetyLimits(clearance=0.03, workspace_min=[-0.9, -0.9, 0.01]).check_movej(q, 0.5, 1.0)


def test_the_table_plane_is_its_own_limit():
    """A box floor below the table does not let the arm into the table."""
    lim = SafetyLimits(workspace_min=[-0.9, -0.9, -0.5], table_z=0.0)
    q = _q_for_tcp([-0.45, -0.15, 0.005, 0.0, np.pi, 0.0], lim)
    with pytest.raises(LimitViolation, match="fingers: .*the table plane 0.000 m"):
        lim.check_movej(q, 0.5, 1.0)
    SafetyLimits(workspace_min=[-0.9, -0.9, -0.5], table_z=-0.1).check_movej(q, 0.5, 1.0)


def test_body_parameters_are_validated_and_round_trip():
    lim = SafetyLimits.from_parameters({"clearance": 0.03, "table_z": 0.0})
    assert SafetyLimits.from_parameters(lim.as_parameters()).as_parameters() == lim.as_parameters()
    assert lim.as_parameters()["clearance"] == 0.03
    flat = {"finger_box_min": [0.0, 0.0, 0.0], "finger_box_max": [0.0, 1.0, 1.0]}
    for bad in ({"clearance": -0.01}, {"gripper_radius": float("nan")}, {"table_z": np.inf}, flat):
        with pytest.raises(ValueError):
            SafetyLimits.from_parameters(bad)
    assert len(BODY_PART_NAMES) == len(LINK_CAPSULES) + 2


def test_the_path_check_is_one_batch():
    """A movej's samples are checked in one vectorised pass (figure in docs/hardware.md)."""
    lim = SafetyLimits(clearance=0.03)
    start = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
    end = start + np.array([3.0, 0.3, -0.3, 0.2, 0.2, 3.0])
    s = np.linspace(0.0, 1.0, 151)[:, None]
    path = start + s * (end - start)
    lim.check_arm_path(path)
    t0 = time.perf_counter()
    for _ in range(20):
        lim.check_arm_path(path)
    per_path = (time.perf_counter() - t0) / 20
    assert per_path < 0.05, f"{per_path * 1e3:.1f} ms for 151 samples"
