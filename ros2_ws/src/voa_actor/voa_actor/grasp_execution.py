"""Grasp execution: the grasp task (open, pre-grasp, approach, close, lift, retreat) over the arm
driver (:class:`voa_drivers.ur.URController`, arm motions only) and the gripper driver
(:class:`voa_drivers.twofg7.TwoFG7Client`).

The task lives here, not in the arm driver, because it is the actor's: which steps, in which
order, and what counts as success. Each step is one driver call; every motion target and the
gripper command are checked against the limits before anything moves, and any driver error
stops the sequence at its step (no later step is commanded).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from voa_drivers.errors import RobotNotReady, VoaDriverError
from voa_drivers.twofg7 import GripResult, TwoFG7Client
from voa_drivers.ur.motion import MotionResult, URController

__all__ = ["GRASP_STEPS", "GraspExecutor", "GraspPlan", "GraspResult"]

#: The steps of one grasp, in order (``exc.step`` of a failure names one of them).
GRASP_STEPS = ("open", "pre_grasp", "approach", "close", "lift", "retreat")


@dataclass(frozen=True)
class GraspPlan:
    """Targets of one grasp: pre-grasp (joints), approach (TCP pose), close, lift, retreat.

    Attributes
    ----------
    pre_grasp_q : (6,) float
        Joint configuration above the object (rad), reached with movej.
    approach_pose : (6,) float
        TCP pose at the grasp (m, axis-angle rad, base frame), reached with movel.
    lift_pose : (6,) float
        TCP pose after lifting (movel).
    retreat_q : (6,) float
        Joint configuration to retreat to (movej).
    grip_width_mm, grip_force_n, grip_speed_pct : float
        2FG7 close command; the width is the target the fingers close towards (mm).
    open_width_mm : float or None
        Opening before the approach (mm); None = the gripper's maximum width.
    """

    pre_grasp_q: NDArray[np.float64]
    approach_pose: NDArray[np.float64]
    lift_pose: NDArray[np.float64]
    retreat_q: NDArray[np.float64]
    grip_width_mm: float
    grip_force_n: float = 40.0
    grip_speed_pct: float = 50.0
    open_width_mm: float | None = None

    def __post_init__(self) -> None:
        for name in ("pre_grasp_q", "approach_pose", "lift_pose", "retreat_q"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.shape != (6,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be 6 finite numbers")
            object.__setattr__(self, name, arr)


@dataclass(frozen=True)
class GraspResult:
    """Outcome of :meth:`GraspExecutor.execute`.

    ``success`` is True when the grip held after the close and still after the lift.
    """

    success: bool
    grip_after_close: GripResult | None
    grip_after_lift: GripResult | None
    motions: dict[str, MotionResult] = field(default_factory=dict)


class GraspExecutor:
    """Runs :class:`GraspPlan` s on one arm and its gripper.

    Parameters
    ----------
    arm : URController
        The arm driver (connected by the caller). In its dry-run mode nothing moves and the
        gripper is not used: limits are checked and the scripts returned.
    gripper : TwoFG7Client or None
        The gripper driver; required unless ``arm.dry_run``.
    """

    def __init__(self, arm: URController, gripper: TwoFG7Client | None) -> None:
        self.arm = arm
        self.gripper = gripper

    def execute(
        self,
        plan: GraspPlan,
        *,
        joint_speed: float | None = None,
        tool_speed: float | None = None,
    ) -> GraspResult:
        """Open, pre-grasp (movej), approach (movel), close, lift (movel), retreat (movej).

        Before anything moves, every target is checked against the arm's limits (joint limits,
        the workspace box, speed caps) and the gripper command against the gripper's model; the
        close and open widths are first clamped into the model's width range (closing "to
        0 mm" means closing until contact). Any driver error stops the sequence: no later step
        is commanded, and the exception (with the failing step in ``exc.step`` and a note)
        propagates. A failed grip (no object) is not an error: the arm still lifts and retreats
        and ``success`` is False.

        Raises
        ------
        RobotNotReady
            No gripper was given (and the arm is not in dry-run).
        LimitViolation
            A target or the gripper command breaks the limits; nothing was sent.
        VoaDriverError
            Any driver failure during the sequence, with ``exc.step`` set.
        """
        arm = self.arm
        use_gripper = not arm.dry_run
        if use_gripper and self.gripper is None:
            raise RobotNotReady("a grasp needs a TwoFG7Client (GraspExecutor(arm, gripper))")
        jv = arm.defaults["joint_speed"] if joint_speed is None else joint_speed
        tv = arm.defaults["tool_speed"] if tool_speed is None else tool_speed
        for q in (plan.pre_grasp_q, plan.retreat_q):
            arm.limits.check_movej(q, jv, arm.defaults["joint_acc"])
        for pose in (plan.approach_pose, plan.lift_pose):
            arm.limits.check_movel(pose, tv, arm.defaults["tool_acc"])
        close_w = open_w = 0.0
        gripper = self.gripper
        if use_gripper:
            assert gripper is not None
            model = gripper.model if gripper.model is not None else gripper.connect()
            lo, hi = model.min_width_mm, model.max_width_mm
            close_w = float(np.clip(plan.grip_width_mm, lo, hi))
            open_w = (
                hi if plan.open_width_mm is None else float(np.clip(plan.open_width_mm, lo, hi))
            )
            gripper.validate(close_w, plan.grip_force_n, plan.grip_speed_pct)
            gripper.validate(open_w, plan.grip_force_n, plan.grip_speed_pct)
        motions: dict[str, MotionResult] = {}
        grip_close: GripResult | None = None
        grip_lift: GripResult | None = None
        step = "open"
        try:
            if gripper is not None and use_gripper:
                arm.raise_if_cancelled()
                gripper.release(open_w, plan.grip_speed_pct)
            step = "pre_grasp"
            motions[step] = arm.movej(plan.pre_grasp_q, speed=joint_speed)
            step = "approach"
            motions[step] = arm.movel(plan.approach_pose, speed=tool_speed)
            step = "close"
            if gripper is not None and use_gripper:
                arm.raise_if_cancelled()
                grip_close = gripper.grip(close_w, plan.grip_force_n, plan.grip_speed_pct)
            step = "lift"
            motions[step] = arm.movel(plan.lift_pose, speed=tool_speed)
            if gripper is not None and use_gripper:
                grip_lift = gripper.status()
            step = "retreat"
            motions[step] = arm.movej(plan.retreat_q, speed=joint_speed)
        except VoaDriverError as exc:
            exc.step = step  # type: ignore[attr-defined]
            exc.add_note(f"grasp stopped at step '{step}'")
            raise
        success = bool(grip_close and grip_close.success and grip_lift and grip_lift.success)
        return GraspResult(success, grip_close, grip_lift, motions)
