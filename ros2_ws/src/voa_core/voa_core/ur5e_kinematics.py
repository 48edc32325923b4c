"""UR5e kinematics from Universal Robots' published DH parameters.

Source: Universal Robots, "DH parameters for calculations of kinematics and dynamics"
(UR5e column). Standard (distal) DH convention: ``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``.
Frames follow the controller: ``base`` (the controller's base frame, z up) to ``tool0``
(flange, no TCP offset). At q = 0 the flange sits at (-0.8172, -0.2329, 0.0628) m, the value
the controller reports for the zero configuration.

All angles in radians, lengths in metres. Functions take batches (``(..., 6)``) and return
arrays; nothing here loops in Python over a batch.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DH_D",
    "DH_A",
    "DH_ALPHA",
    "JOINT_LIMITS",
    "JOINT_SPEED_LIMITS",
    "joint_limit_violation",
    "forward_kinematics",
    "forward_kinematics_all",
    "inverse_kinematics",
    "pose_vector_to_matrix",
    "matrix_to_pose_vector",
    "IKError",
]

#: DH offsets along z_i (m), UR5e.
DH_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
#: DH lengths along x_i (m), UR5e.
DH_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
#: DH twists about x_i (rad), UR5e.
DH_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])
#: Joint position limits (rad), (6, 2) lower/upper: +-2 pi (+-360 degrees) for every joint but
#: the elbow, +-pi for the elbow. UR states a +-360 degree working range for all six joints, but
#: its own robot description limits the elbow to +-180 degrees: beyond about +-pi the upper arm
#: runs into the forearm (the shoulder-lift link is in the way), so no elbow motion can cross it.
JOINT_LIMITS = np.array(
    [
        [-2 * np.pi, 2 * np.pi],  # shoulder_pan
        [-2 * np.pi, 2 * np.pi],  # shoulder_lift
        [-np.pi, np.pi],  # elbow
        [-2 * np.pi, 2 * np.pi],  # wrist_1
        [-2 * np.pi, 2 * np.pi],  # wrist_2
        [-2 * np.pi, 2 * np.pi],  # wrist_3
    ]
)
JOINT_LIMITS.setflags(write=False)
#: Joint speed limits (rad/s), (6,): UR states 180 degrees/s for every UR5e joint (base,
#: shoulder, elbow and the three wrists).
JOINT_SPEED_LIMITS = np.full(6, np.pi)
JOINT_SPEED_LIMITS.setflags(write=False)
#: Joint names in order, for messages.
_JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")


def joint_limit_violation(q: ArrayLike, limits: ArrayLike | None = None) -> str | None:
    """Why ``q`` (6,) rad lies outside ``limits`` ((6, 2) rad, default :data:`JOINT_LIMITS`), or
    None when every joint is within them (limits included)."""
    qa = np.asarray(q, dtype=np.float64).reshape(6)
    lim = JOINT_LIMITS if limits is None else np.asarray(limits, dtype=np.float64)
    bad = (qa < lim[:, 0]) | (qa > lim[:, 1])
    if not np.any(bad):
        return None
    j = int(np.argmax(bad))
    return f"{_JOINT_NAMES[j]} at {qa[j]:.4f} rad outside [{lim[j, 0]:.4f}, {lim[j, 1]:.4f}]"


class IKError(ValueError):
    """No joint configuration reaches the requested pose within tolerance."""


def _dh_transforms(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-joint DH transforms, shape ``(..., 6, 4, 4)``."""
    ct, st = np.cos(q), np.sin(q)
    ca, sa = np.cos(DH_ALPHA), np.sin(DH_ALPHA)
    t = np.zeros(q.shape + (4, 4))
    t[..., 0, 0] = ct
    t[..., 0, 1] = -st * ca
    t[..., 0, 2] = st * sa
    t[..., 0, 3] = DH_A * ct
    t[..., 1, 0] = st
    t[..., 1, 1] = ct * ca
    t[..., 1, 2] = -ct * sa
    t[..., 1, 3] = DH_A * st
    t[..., 2, 1] = sa
    t[..., 2, 2] = ca
    t[..., 2, 3] = DH_D
    t[..., 3, 3] = 1.0
    return t


def forward_kinematics_all(q: ArrayLike) -> NDArray[np.float64]:
    """Transforms ``base -> frame i`` for i = 1..6.

    Parameters
    ----------
    q : (..., 6) float
        Joint angles (rad).

    Returns
    -------
    (..., 6, 4, 4) float
        Homogeneous transforms of the frames after each joint; the last is ``tool0``.
    """
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape[-1:] != (6,):
        raise ValueError(f"q must have shape (..., 6), got {qa.shape}")
    if not np.all(np.isfinite(qa)):
        raise ValueError("q contains non-finite values")
    t = _dh_transforms(qa)
    out = np.empty_like(t)
    acc = t[..., 0, :, :]
    out[..., 0, :, :] = acc
    for i in range(1, 6):  # six fixed matmuls over the whole batch
        acc = acc @ t[..., i, :, :]
        out[..., i, :, :] = acc
    return out


def forward_kinematics(q: ArrayLike) -> NDArray[np.float64]:
    """Transform ``base -> tool0`` (flange), ``(..., 4, 4)``, for joints ``q`` (..., 6) rad."""
    return forward_kinematics_all(q)[..., 5, :, :]


def pose_vector_to_matrix(pose: ArrayLike) -> NDArray[np.float64]:
    """UR pose vector ``[x, y, z, rx, ry, rz]`` (m, axis-angle rad) -> ``(..., 4, 4)`` transform."""
    p = np.asarray(pose, dtype=np.float64)
    if p.shape[-1:] != (6,):
        raise ValueError(f"pose must have shape (..., 6), got {p.shape}")
    rv = p[..., 3:]
    theta = np.linalg.norm(rv, axis=-1, keepdims=True)
    safe = np.where(theta > 1e-12, theta, 1.0)
    k = rv / safe
    kx, ky, kz = k[..., 0], k[..., 1], k[..., 2]
    zero = np.zeros_like(kx)
    kmat = np.stack(
        [
            np.stack([zero, -kz, ky], -1),
            np.stack([kz, zero, -kx], -1),
            np.stack([-ky, kx, zero], -1),
        ],
        -2,
    )
    th = theta[..., None]
    eye = np.broadcast_to(np.eye(3), kmat.shape)
    rot = eye + np.sin(th) * kmat + (1 - np.cos(th)) * (kmat @ kmat)
    rot = np.where(theta[..., None] > 1e-12, rot, eye)
    out = np.zeros(p.shape[:-1] + (4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = p[..., :3]
    out[..., 3, 3] = 1.0
    return out


def matrix_to_pose_vector(t: ArrayLike) -> NDArray[np.float64]:
    """``(..., 4, 4)`` transform -> UR pose vector ``[x, y, z, rx, ry, rz]`` (m, axis-angle rad).

    The rotation vector has norm in [0, pi]; at exactly pi its sign is ambiguous, as on the
    controller.
    """
    m = np.asarray(t, dtype=np.float64)
    r = m[..., :3, :3]
    cos_th = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos_th)
    w = np.stack(
        [r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1
    )
    sin_th = np.sin(theta)
    small = sin_th > 1e-6
    rv = np.where(
        small[..., None], w * (theta / np.where(small, 2 * sin_th, 1.0))[..., None], 0.5 * w
    )
    # Near theta = pi the antisymmetric part vanishes: take the axis from R + I instead.
    near_pi = (~small) & (cos_th < 0)
    if np.any(near_pi):
        b = (r[near_pi] + np.eye(3)) / 2.0
        idx = np.argmax(np.diagonal(b, axis1=-2, axis2=-1), axis=-1)
        col = np.take_along_axis(b, idx[:, None, None].repeat(3, axis=1), axis=2)[..., 0]
        axis = col / np.linalg.norm(col, axis=-1, keepdims=True)
        rv[near_pi] = axis * theta[near_pi][:, None]
    return np.concatenate([m[..., :3, 3], rv], axis=-1)


def _pose_error(t_cur: NDArray[np.float64], t_goal: NDArray[np.float64]) -> NDArray[np.float64]:
    """6-vector error (position m, orientation rad) in the base frame, shape ``(..., 6)``."""
    dp = t_goal[..., :3, 3] - t_cur[..., :3, 3]
    r_err = t_goal[..., :3, :3] @ np.swapaxes(t_cur[..., :3, :3], -1, -2)
    rot4 = np.zeros(r_err.shape[:-2] + (4, 4))
    rot4[..., :3, :3] = r_err
    rot4[..., 3, 3] = 1.0
    dr = matrix_to_pose_vector(rot4)[..., 3:]
    return np.concatenate([dp, dr], axis=-1)


def _jacobian(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Geometric Jacobian of ``tool0`` in the base frame, shape ``(..., 6, 6)``."""
    frames = forward_kinematics_all(q)
    z_axes = np.concatenate(
        [np.broadcast_to([0.0, 0.0, 1.0], q.shape[:-1] + (1, 3)), frames[..., :5, :3, 2]], axis=-2
    )
    origins = np.concatenate([np.zeros(q.shape[:-1] + (1, 3)), frames[..., :5, :3, 3]], axis=-2)
    p_end = frames[..., 5, None, :3, 3]
    jv = np.cross(z_axes, p_end - origins)
    return np.concatenate([np.swapaxes(jv, -1, -2), np.swapaxes(z_axes, -1, -2)], axis=-2)


def inverse_kinematics(
    t_goal: ArrayLike,
    q_seed: ArrayLike,
    *,
    tol_pos: float = 1e-5,
    tol_rot: float = 1e-4,
    max_iter: int = 200,
    damping: float = 1e-3,
    joint_limits: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Joint angles that put ``tool0`` at ``t_goal``, found by damped least squares from a seed.

    The solution stays on the branch of the seed (elbow, wrist, shoulder), which is what a
    ``movel`` from the current joint state needs. Angles are returned within +-pi of the seed,
    and must lie within ``joint_limits`` ((6, 2) rad, default :data:`JOINT_LIMITS`): the same
    pose 2 pi further on is no solution, since reaching it means turning through the limit.

    Parameters
    ----------
    t_goal : (4, 4) float
        Target transform ``base -> tool0`` (m).
    q_seed : (6,) float
        Start configuration (rad), usually the current joint state.

    Raises
    ------
    IKError
        If the pose is not reached within ``tol_pos`` (m) and ``tol_rot`` (rad), or only
        outside the joint limits.
    """
    goal = np.asarray(t_goal, dtype=np.float64)
    q = np.asarray(q_seed, dtype=np.float64).copy()
    if goal.shape != (4, 4) or q.shape != (6,):
        raise ValueError("t_goal must be (4, 4) and q_seed (6,)")
    if not (np.all(np.isfinite(goal)) and np.all(np.isfinite(q))):
        raise ValueError("non-finite input to inverse_kinematics")
    seed = q.copy()
    for _ in range(max_iter):
        err = _pose_error(forward_kinematics(q), goal)
        if np.linalg.norm(err[:3]) < tol_pos and np.linalg.norm(err[3:]) < tol_rot:
            sol = seed + (q - seed + np.pi) % (2 * np.pi) - np.pi
            why = joint_limit_violation(sol, joint_limits)
            if why is not None:
                raise IKError(f"IK solution outside the joint limits: {why}")
            return sol
        jac = _jacobian(q)
        step = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(6), err)
        norm = np.linalg.norm(step)
        if norm > 0.5:  # keep steps small so the solver does not jump branches
            step *= 0.5 / norm
        q = q + step
    raise IKError(
        f"IK did not converge: position error {np.linalg.norm(err[:3]):.2e} m, "
        f"orientation error {np.linalg.norm(err[3:]):.2e} rad"
    )
