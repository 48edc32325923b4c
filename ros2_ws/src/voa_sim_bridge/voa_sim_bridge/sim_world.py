"""A compiled MuJoCo scene at run time: named handles, object / sensor poses, the gripper.

:func:`voa_sim_bridge.scene.build_world` makes a :class:`SimWorld`; the sensors, the MuJoCo
controller backends, the drop and grasp trials work on it.
"""

from __future__ import annotations

import math
import threading

import numpy as np
from numpy.typing import ArrayLike, NDArray

from voa_sim_bridge.grippers import GripperKind
from voa_sim_bridge.mujoco_base import matrix_to_pos_quat, mujoco
from voa_sim_bridge.world_config import WorldConfig

__all__ = ["Gripper", "SimWorld"]


class SimWorld:
    """A compiled scene with named handles.

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    config : WorldConfig
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, config: WorldConfig) -> None:
        self.model = model
        self.data = data
        self.config = config
        #: Guards MuJoCo access shared between threads (controller clock, XML-RPC server).
        self.lock = threading.RLock()
        name = mujoco.mj_name2id
        obj_t = mujoco.mjtObj
        self.object_body = name(model, obj_t.mjOBJ_BODY, "object") if config.obj else -1
        if self.object_body >= 0:
            jnt = model.body_jntadr[self.object_body]
            self.object_qpos = int(model.jnt_qposadr[jnt])
            self.object_dof = int(model.jnt_dofadr[jnt])
        else:
            self.object_qpos = self.object_dof = -1
        self.lidar_body = name(model, obj_t.mjOBJ_BODY, "lidar") if config.lidar else -1
        self.camera_body = name(model, obj_t.mjOBJ_BODY, "depth_camera") if config.camera else -1
        self.camera_id = name(model, obj_t.mjOBJ_CAMERA, "depth") if config.camera else -1
        self.table_geom = name(model, obj_t.mjOBJ_GEOM, "table")
        prefix = "ur5e/gripper/" if (config.arm and not config.floating_gripper) else "gripper/"
        self.gripper_prefix = prefix
        self.tcp_site = name(model, obj_t.mjOBJ_SITE, prefix + "tcp") if config.gripper else -1
        self.gripper_mocap_body = (
            name(model, obj_t.mjOBJ_BODY, "gripper_mocap") if config.floating_gripper else -1
        )
        if config.floating_gripper:
            fb = name(model, obj_t.mjOBJ_BODY, "gripper_float")
            self.gripper_float_qpos = int(model.jnt_qposadr[model.body_jntadr[fb]])
            self.gripper_float_dof = int(model.jnt_dofadr[model.body_jntadr[fb]])
        else:
            self.gripper_float_qpos = self.gripper_float_dof = -1
        self.arm_joints = np.array(
            [
                name(model, obj_t.mjOBJ_JOINT, f"ur5e/{j}_joint")
                for j in (
                    "shoulder_pan",
                    "shoulder_lift",
                    "elbow",
                    "wrist_1",
                    "wrist_2",
                    "wrist_3",
                )
            ]
            if config.arm
            else [],
            dtype=np.int64,
        )
        self.arm_qpos = model.jnt_qposadr[self.arm_joints] if config.arm else np.zeros(0, int)
        self.arm_dof = model.jnt_dofadr[self.arm_joints] if config.arm else np.zeros(0, int)
        self.arm_actuators = (
            np.array(
                [
                    name(model, obj_t.mjOBJ_ACTUATOR, f"ur5e/{a}")
                    for a in (
                        "shoulder_pan",
                        "shoulder_lift",
                        "elbow",
                        "wrist_1",
                        "wrist_2",
                        "wrist_3",
                    )
                ]
            )
            if config.arm
            else np.zeros(0, int)
        )
        self.flange_site = (
            name(model, obj_t.mjOBJ_SITE, "ur5e/attachment_site") if config.arm else -1
        )
        # Bodies of the robot (arm and gripper) for contact checks: every body whose name
        # starts with the arm or gripper prefix.
        robot_prefixes = ("ur5e/", "gripper/")
        self.robot_bodies = np.array(
            [i for i in range(model.nbody) if model.body(i).name.startswith(robot_prefixes)],
            dtype=np.int64,
        )
        self.gripper: Gripper | None = Gripper(self) if config.gripper else None

    # ------------------------------------------------------------------ object
    def set_object_pose(self, t_world_object: ArrayLike) -> None:
        """Place the object at a (4, 4) ``world -> object`` transform, at rest."""
        if self.object_body < 0:
            raise ValueError("the world has no object")
        self._place_free_body(self.object_qpos, self.object_dof, t_world_object)

    def object_pose(self) -> NDArray[np.float64]:
        """Current (4, 4) ``world -> object`` transform."""
        if self.object_body < 0:
            raise ValueError("the world has no object")
        return self._body_pose(self.object_body)

    def object_velocity(self) -> tuple[float, float]:
        """Object linear speed (m/s) and angular speed (rad/s)."""
        v = self.data.qvel[self.object_dof : self.object_dof + 6]
        return float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))

    # ------------------------------------------------------------------ mocap sensors
    def _set_mocap(self, body: int, t: ArrayLike, what: str) -> None:
        if body < 0:
            raise ValueError(f"the world has no {what}")
        pos, quat = matrix_to_pos_quat(t)
        mid = self.model.body_mocapid[body]
        self.data.mocap_pos[mid] = pos
        self.data.mocap_quat[mid] = quat
        mujoco.mj_kinematics(self.model, self.data)

    def set_lidar_pose(self, t_world_laser: ArrayLike) -> None:
        """Put the lidar's ``laser`` frame at a (4, 4) transform in ``world``."""
        self._set_mocap(self.lidar_body, t_world_laser, "lidar")

    def lidar_pose(self) -> NDArray[np.float64]:
        """(4, 4) ``world -> laser``."""
        return self._body_pose(self.lidar_body)

    def set_camera_pose(self, t_world_optical: ArrayLike) -> None:
        """Put ``camera_depth_optical_frame`` at a (4, 4) transform in ``world``."""
        self._set_mocap(self.camera_body, t_world_optical, "camera")

    def camera_pose(self) -> NDArray[np.float64]:
        """(4, 4) ``world -> camera_depth_optical_frame``."""
        return self._body_pose(self.camera_body)

    def set_gripper_mocap_pose(self, t_world_tcp: ArrayLike) -> None:
        """Floating gripper: move its mocap target (the welded gripper follows) to a tcp pose."""
        self._set_mocap(self.gripper_mocap_body, t_world_tcp, "floating gripper")

    def teleport_gripper(self, t_world_tcp: ArrayLike) -> None:
        """Floating gripper: put target and gripper at a tcp pose (4, 4) at once, at rest."""
        self.set_gripper_mocap_pose(t_world_tcp)
        self._place_free_body(self.gripper_float_qpos, self.gripper_float_dof, t_world_tcp)

    def _place_free_body(self, qpos_adr: int, dof_adr: int, t_world_body: ArrayLike) -> None:
        """Set a free joint (qpos at ``qpos_adr``, dofs at ``dof_adr``) to a (4, 4) pose, at
        rest, and recompute the derived quantities."""
        pos, quat = matrix_to_pos_quat(t_world_body)
        self.data.qpos[qpos_adr : qpos_adr + 3] = pos
        self.data.qpos[qpos_adr + 3 : qpos_adr + 7] = quat
        self.data.qvel[dof_adr : dof_adr + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def tcp_pose(self) -> NDArray[np.float64]:
        """(4, 4) ``world -> tcp`` of the gripper."""
        if self.tcp_site < 0:
            raise ValueError("the world has no gripper")
        t = np.eye(4)
        t[:3, :3] = self.data.site_xmat[self.tcp_site].reshape(3, 3)
        t[:3, 3] = self.data.site_xpos[self.tcp_site]
        return t

    def _body_pose(self, body: int) -> NDArray[np.float64]:
        if body < 0:
            raise ValueError("no such body in this world")
        t = np.eye(4)
        t[:3, :3] = self.data.xmat[body].reshape(3, 3)
        t[:3, 3] = self.data.xpos[body]
        return t

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` timesteps."""
        mujoco.mj_step(self.model, self.data, nstep=n)

    def reset(self) -> None:
        """Reset to the model's default state (arm at its ``home`` keyframe when present)."""
        mujoco.mj_resetData(self.model, self.data)
        if self.model.nkey > 0:
            mujoco.mj_resetDataKeyframe(self.model, self.data, 0)
        mujoco.mj_forward(self.model, self.data)


class Gripper:
    """Command and measure the scene's parallel gripper (2F-85 or 2FG7-like).

    ``width`` is the distance between the inner faces of the two pads (m), measured from the
    simulated geometry. ``command_width`` sets the position actuator(s): exact for the 2FG7
    (slide joints), an approximately linear map to the 0-255 control for the 2F-85.
    """

    #: Menagerie 2F-85 stroke (m).
    F85_STROKE = 0.085

    def __init__(self, world: SimWorld) -> None:
        m = world.model
        self.world = world
        self.kind: GripperKind = world.config.gripper or "2fg7"
        pre = world.gripper_prefix
        gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, pre + n)  # noqa: E731
        aid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, pre + n)  # noqa: E731
        if self.kind == "2fg7":
            p = world.config.twofg7
            self.min_width, self.max_width = p.min_width, p.max_width
            self.pad_geoms = np.array([gid("left_pad"), gid("right_pad")])
            self.actuators = np.array([aid("left_finger_act"), aid("right_finger_act")])
        else:
            self.min_width, self.max_width = 0.0, self.F85_STROKE
            self.pad_geoms = np.array([gid("left_pad1"), gid("right_pad1")])
            self.actuators = np.array([aid("fingers_actuator")])
        if np.any(self.pad_geoms < 0) or np.any(self.actuators < 0):
            raise RuntimeError("gripper geoms/actuators not found in the compiled model")
        self.pad_bodies = m.geom_bodyid[self.pad_geoms]
        # every body of the gripper subtree (for contact queries)
        self.bodies = np.array(
            [i for i in range(m.nbody) if m.body(i).name.startswith(pre)], dtype=np.int64
        )

    def command_width(self, width: float) -> None:
        """Drive the fingers towards an opening ``width`` (m), clipped to the stroke."""
        if not math.isfinite(width):
            raise ValueError("width must be finite")
        w = min(max(width, self.min_width), self.max_width)
        if self.kind == "2fg7":
            self.world.data.ctrl[self.actuators] = (self.max_width - w) / 2
        else:
            self.world.data.ctrl[self.actuators] = 255.0 * (1.0 - w / self.F85_STROKE)

    def open(self) -> None:
        """Command the full opening."""
        self.command_width(self.max_width)

    def close(self) -> None:
        """Command the fully closed width (the fingers stop on whatever they grip)."""
        self.command_width(self.min_width)

    def width(self) -> float:
        """Measured opening (m): the gap along the tcp's y axis between the pads' innermost
        points (the inner faces for parallel pads; the 2F-85's pads may tilt under load)."""
        d, m = self.world.data, self.world.model
        y_axis = d.site_xmat[self.world.tcp_site].reshape(3, 3)[:, 1]
        centre = d.geom_xpos[self.pad_geoms]  # (2, 3)
        rot = d.geom_xmat[self.pad_geoms].reshape(2, 3, 3)
        # half extents along each box axis, projected on y: |R^T y| . size
        reach = np.abs(np.einsum("kij,i->kj", rot, y_axis))
        half = np.sum(reach * m.geom_size[self.pad_geoms], axis=1)  # (2,)
        cy = centre @ y_axis
        hi, lo = (0, 1) if cy[0] > cy[1] else (1, 0)
        return float((cy[hi] - half[hi]) - (cy[lo] + half[lo]))

    def pad_contacts(self, body: int) -> NDArray[np.bool_]:
        """(2,) bool: whether each pad's body touches ``body`` now."""
        d = self.world.data
        out = np.zeros(2, dtype=bool)
        if d.ncon == 0:
            return out
        g1 = d.contact.geom1[: d.ncon]
        g2 = d.contact.geom2[: d.ncon]
        b1 = self.world.model.geom_bodyid[g1]
        b2 = self.world.model.geom_bodyid[g2]
        for k, pb in enumerate(self.pad_bodies):
            out[k] = bool(np.any(((b1 == pb) & (b2 == body)) | ((b2 == pb) & (b1 == body))))
        return out
