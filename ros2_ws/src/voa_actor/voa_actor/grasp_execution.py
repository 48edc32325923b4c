"""Grasp execution: the grasp task (open, pre-grasp, approach, close, lift, retreat) over the arm
driver (:class:`voa_drivers.ur.URController`, arm motions only) and the gripper driver
(:class:`voa_drivers.twofg7.TwoFG7Client`).

The task lives here, not in the arm driver, because it is the actor's: which steps, in which
order, and what counts as success. Each step is one driver call; every motion target and the
gripper command are checked against the limits before anything moves, and any driver error
stops the sequence at its step (no later step is commanded).

What was commanded is recorded, so a failure is reported truthfully: the exception carries
``step`` (the failing step), ``steps_completed`` and ``commands_sent`` (arm programs sent and
gripper commands issued before the failure); :func:`grasp_report` turns a result or an
exception into what the actor publishes (``GraspOutcome``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_drivers.errors import LimitViolation, RobotNotReady
from voa_drivers.twofg7 import GripResult, TwoFG7Client
from voa_drivers.ur.motion import MotionResult, URController

__all__ = [
    "DROP_STEP",
    "GRASP_STEPS",
    "GraspExecutor",
    "GraspPlan",
    "GraspReport",
    "GraspResult",
    "grasp_report",
]

#: The steps of one grasp, in order (``exc.step`` of a failure names one of them).
GRASP_STEPS = ("open", "pre_grasp", "approach", "close", "lift", "retreat")
#: The step before ``open`` when the gripper may still hold an object and the arm is not over
#: the drop area: a movej to ``GraspPlan.drop_q`` (not one of :data:`GRASP_STEPS`).
DROP_STEP = "drop"
#: The gripper steps (one command each); the other steps are arm motions (one program each).
GRIPPER_STEPS = ("open", "close")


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
    object_width_mm : float or None
        The object's width between the contacts (mm). A grasp wider than the gripper's maximum
        width is refused before anything moves (never capped: fingers opened to their maximum
        would land on the object, #26); None = not checked.
    drop_area : (3,) float or None
        Where a still-held object may be let go: ``(x, y, radius)`` in the base frame (m), a
        disc around the episode's drop point; the TCP must be within it before the gripper
        opens while it may hold an object. None = no drop area (such an open is refused).
    drop_q : (6,) float or None
        Joints with the TCP over the drop area (movej), where the arm goes first when the
        gripper may hold an object and the TCP is outside the area.
    """

    pre_grasp_q: NDArray[np.float64]
    approach_pose: NDArray[np.float64]
    lift_pose: NDArray[np.float64]
    retreat_q: NDArray[np.float64]
    grip_width_mm: float
    grip_force_n: float = 40.0
    grip_speed_pct: float = 50.0
    open_width_mm: float | None = None
    object_width_mm: float | None = None
    drop_area: NDArray[np.float64] | None = None
    drop_q: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        for name in ("pre_grasp_q", "approach_pose", "lift_pose", "retreat_q", "drop_q"):
            if name == "drop_q" and self.drop_q is None:
                continue
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.shape != (6,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be 6 finite numbers")
            object.__setattr__(self, name, arr)
        if self.drop_area is not None:
            area = np.asarray(self.drop_area, dtype=np.float64)
            if area.shape != (3,) or not np.all(np.isfinite(area)) or area[2] <= 0:
                raise ValueError("drop_area must be (x, y, radius > 0), finite")
            object.__setattr__(self, "drop_area", area)

    def over_drop_area(self, tcp_pose: ArrayLike) -> bool:
        """True when the TCP position (base frame, m) lies over the drop area (in x, y)."""
        if self.drop_area is None:
            return False
        p = np.asarray(tcp_pose, dtype=np.float64)[:2]
        return bool(np.hypot(*(p - self.drop_area[:2])) <= self.drop_area[2])


@dataclass(frozen=True)
class GraspResult:
    """Outcome of :meth:`GraspExecutor.execute`.

    ``success`` is True when the grip held after the close and still after the lift.
    """

    success: bool
    grip_after_close: GripResult | None
    grip_after_lift: GripResult | None
    motions: dict[str, MotionResult] = field(default_factory=dict)
    #: Steps carried out, in order (all of :data:`GRASP_STEPS` when the sequence ran through;
    #: the dry run skips the gripper steps).
    steps_completed: tuple[str, ...] = ()
    #: Arm programs sent to the controller plus gripper commands issued (0 in the dry run).
    commands_sent: int = 0


@dataclass(frozen=True)
class GraspReport:
    """What the actor reports about one grasp attempt (the fields of ``GraspOutcome``).

    Attributes
    ----------
    executed : bool
        True once any arm program or gripper command was sent (something may have moved).
    success : bool
        The object was held after the close and after the lift.
    failed_step : str
        "" on success; else the step that failed (one of :data:`GRASP_STEPS`, or the caller's
        own, e.g. ``"plan"``).
    reason : str
        "" on success; else why (e.g. ``"no_grip_detected"``, ``"LimitViolation: ..."``).
    steps_completed : tuple of str
    commands_sent : int
    operator_step : str
        What the operator must do before the arm moves again, when a stop ended the grasp
        (e-stop, safeguard stop, protective stop, power off: ``voa_drivers.ur.stops``); "".
    """

    executed: bool
    success: bool
    failed_step: str
    reason: str
    steps_completed: tuple[str, ...] = ()
    commands_sent: int = 0
    operator_step: str = ""


def grasp_report(
    result: GraspResult | None = None, error: BaseException | None = None
) -> GraspReport:
    """The report of a finished :meth:`GraspExecutor.execute` (``result``) or of the exception
    it raised (``error``, with the ``step`` / ``steps_completed`` / ``commands_sent`` the
    executor attached; an exception without that record may have come after a motion, so it is
    reported as executed with ``commands_sent = -1``, unknown)."""
    if error is not None:
        step = str(getattr(error, "step", ""))
        # Without the executor's record nobody knows whether something moved: say it may have.
        sent = getattr(error, "commands_sent", None)
        stop = str(getattr(error, "stop", "") or "")  # e.g. robot_emergency_stop
        return GraspReport(
            executed=sent is None or int(sent) > 0,
            success=False,
            failed_step=step,
            reason=(
                f"{step + ': ' if step else ''}{stop + ': ' if stop else ''}"
                f"{type(error).__name__}: {error}"
            ),
            steps_completed=tuple(getattr(error, "steps_completed", ())),
            commands_sent=-1 if sent is None else int(sent),
            operator_step=str(getattr(error, "operator_step", "") or ""),
        )
    if result is None:
        raise ValueError("grasp_report needs a result or an error")
    failed, reason = "", ""
    if not result.success:
        close = result.grip_after_close
        if close is None or not close.success:
            failed, reason = "close", "no_grip_detected"
        else:  # held at the close, lost during the lift: the step says which
            failed, reason = "lift", "no_grip_detected"
    return GraspReport(
        executed=result.commands_sent > 0,
        success=bool(result.success),
        failed_step=failed,
        reason=reason,
        steps_completed=result.steps_completed,
        commands_sent=result.commands_sent,
    )


def _annotate(exc: BaseException, step: str, done: list[str], sent: int) -> None:
    """Attach where the grasp stopped and what had been commanded to a driver exception."""
    exc.step = step  # type: ignore[attr-defined]
    exc.steps_completed = tuple(done)  # type: ignore[attr-defined]
    exc.commands_sent = sent  # type: ignore[attr-defined]
    exc.add_note(f"grasp stopped at step '{step}'")
    exc.add_note(f"{sent} command(s) sent; steps completed: {', '.join(done) or 'none'}")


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
        may_hold: bool = False,
    ) -> GraspResult:
        """Open, pre-grasp (movej), approach (movel), close, lift (movel), retreat (movej).

        The gripper may still hold an object (``may_hold``: the caller's record, e.g. its last
        grasp closed on the object and nothing opened since; or the gripper reports a grip
        now): then it opens only with the TCP over ``plan.drop_area``, after a movej to
        ``plan.drop_q`` (step :data:`DROP_STEP`) when the arm is elsewhere, and is refused
        (nothing sent) without a drop area.

        Before anything moves, every target is checked against the arm's limits (joint limits,
        the workspace box, speed caps) and the gripper command against the gripper's model (a
        refusal names the step whose target broke the limit, with ``commands_sent == 0``); a
        grasp wider than the gripper's maximum width (``plan.object_width_mm``) is refused at
        the ``open`` step; otherwise the close and open widths are clamped into the model's
        width range (closing "to 0 mm" means closing until contact, the opening at most the
        maximum). Any driver error stops the sequence: no later step
        is commanded, and the exception propagates with the failing step in ``exc.step``, the
        steps done in ``exc.steps_completed``, the number of arm programs sent and gripper
        commands issued in ``exc.commands_sent`` (a LimitViolation from the driver's path check
        at the approach comes after the open and the pre-grasp: 2 commands sent) and a note.
        A failed grip (no object) is not an error: the arm still lifts and retreats and
        ``success`` is False.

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
            err = RobotNotReady("a grasp needs a TwoFG7Client (GraspExecutor(arm, gripper))")
            _annotate(err, "open", [], 0)
            raise err
        jv = arm.defaults["joint_speed"] if joint_speed is None else joint_speed
        tv = arm.defaults["tool_speed"] if tool_speed is None else tool_speed
        close_w = open_w = 0.0
        gripper = self.gripper
        step = "pre_grasp"
        try:  # nothing is sent here: a failure names the step whose target is refused
            joints = [("pre_grasp", plan.pre_grasp_q), ("retreat", plan.retreat_q)]
            if plan.drop_q is not None:
                joints.append((DROP_STEP, plan.drop_q))
            for name, q in joints:
                step = name
                arm.limits.check_movej(q, jv, arm.defaults["joint_acc"])
            for name, pose in (("approach", plan.approach_pose), ("lift", plan.lift_pose)):
                step = name
                arm.limits.check_movel(pose, tv, arm.defaults["tool_acc"])
            if use_gripper:
                assert gripper is not None
                step = "open"
                model = gripper.model if gripper.model is not None else gripper.connect()
                lo, hi = model.min_width_mm, model.max_width_mm
                if plan.object_width_mm is not None and plan.object_width_mm > hi:
                    raise LimitViolation(
                        f"grasp width {plan.object_width_mm:.1f} mm exceeds the gripper's "
                        f"maximum {hi:.1f} mm ({model.source} range): refused, not capped "
                        "(an artifact built for another gripper or finger mounting?)"
                    )
                close_w = float(np.clip(plan.grip_width_mm, lo, hi))
                open_w = (
                    hi if plan.open_width_mm is None else float(np.clip(plan.open_width_mm, lo, hi))
                )
                step = "close"
                gripper.validate(close_w, plan.grip_force_n, plan.grip_speed_pct)
                step = "open"
                gripper.validate(open_w, plan.grip_force_n, plan.grip_speed_pct)
        except Exception as exc:  # nothing was sent: any error names the refused step
            _annotate(exc, step, [], 0)
            raise
        motions: dict[str, MotionResult] = {}
        grip_close: GripResult | None = None
        grip_lift: GripResult | None = None
        done: list[str] = []
        programs_before = arm.programs_sent
        gripper_commands = 0

        def sent() -> int:
            # Arm programs count when the controller was sent them (the driver's counter);
            # a gripper command counts once issued: a call that failed may still have moved.
            return arm.programs_sent - programs_before + gripper_commands

        step = "open"
        try:
            # The arm first: a stopped arm (e-stop, safeguard stop, power off ...) refuses here,
            # before the gripper moves, with nothing sent.
            ready = arm.check_ready()
            if gripper is not None and use_gripper:
                # A gripper that may still hold an object opens only over the drop area.
                if may_hold or gripper.status().grip_detected:
                    tcp = None if ready is None else ready.actual_tcp_pose
                    if tcp is None or not plan.over_drop_area(tcp):
                        if plan.drop_q is None or plan.drop_area is None:
                            raise RobotNotReady(
                                "the gripper may still hold the object and the arm is not "
                                "over the drop area (none planned): not opened; take the "
                                "object out of the gripper, or give the plan a drop area"
                            )
                        step = DROP_STEP
                        motions[step] = arm.movej(plan.drop_q, speed=joint_speed)
                        there = motions[step].final_state
                        if there is None or not plan.over_drop_area(there.actual_tcp_pose):
                            raise RobotNotReady(
                                "drop: the arm reached drop_q but its TCP is not over the drop "
                                f"area {plan.drop_area}: not opened"
                            )
                        done.append(step)
                        step = "open"
                arm.raise_if_cancelled()
                gripper_commands += 1
                gripper.release(open_w, plan.grip_speed_pct)
                done.append(step)
            step = "pre_grasp"
            motions[step] = arm.movej(plan.pre_grasp_q, speed=joint_speed)
            done.append(step)
            step = "approach"
            motions[step] = arm.movel(plan.approach_pose, speed=tool_speed)
            done.append(step)
            step = "close"
            if gripper is not None and use_gripper:
                arm.raise_if_cancelled()
                gripper_commands += 1
                grip_close = gripper.grip(close_w, plan.grip_force_n, plan.grip_speed_pct)
                done.append(step)
            step = "lift"
            motions[step] = arm.movel(plan.lift_pose, speed=tool_speed)
            if gripper is not None and use_gripper:
                grip_lift = gripper.status()
            done.append(step)
            step = "retreat"
            motions[step] = arm.movej(plan.retreat_q, speed=joint_speed)
            done.append(step)
        except Exception as exc:  # any error: say where it stopped and what had been sent
            _annotate(exc, step, done, sent())
            raise
        success = bool(grip_close and grip_close.success and grip_lift and grip_lift.success)
        return GraspResult(success, grip_close, grip_lift, motions, tuple(done), sent())
