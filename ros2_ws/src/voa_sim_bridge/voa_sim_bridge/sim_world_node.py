"""``sim_world``: the lab's twin in one process, behind the lab's topics and wire protocols.

One MuJoCo world (table, the artifact's object, the actor UR5e with its gripper, the helper's
lidar or depth camera) and, on 127.0.0.1 only:

* the simulated UR5e controller (URScript socket, RTDE, dashboard) driving the MuJoCo arm, so
  the actor's real driver code runs unchanged against it;
* the simulated 2FG7 XML-RPC server acting on the MuJoCo fingers.

ROS side:

* ``/voa/episode`` -> drop the object at the drop point (orientation seeded by
  ``Episode.seed``), let it settle, classify it against the artifact's stable poses and publish
  ``/voa/sim/true_pose`` (with the nearest pose of the artifact's pose set);
* ``/voa/sim/place_sensor`` (``PlaceSensor``) moves the helper's sensor: to a configuration, or
  to a searched view (``config_index`` -1, issue #23) only inside the view limits
  (:func:`voa_core.view_search.view_limits_from_model` with this world's actor base: the
  laser's area, or the camera arm's limits on the request's joints or by IK from the
  configurations' joints), else it refuses with the violated limit;
* ``/scan`` (``sensor_msgs/LaserScan``, REP 117, LDS-01 angles, ``lidar_rate`` Hz) or
  ``/camera/depth/image_raw`` 32FC1 + ``camera_info`` from the current sensor pose.

The twin's imperfections (``twin_profile``, default ``lab``:
:mod:`voa_sim_bridge.twin_imperfections`): the object in the world is the real object scaled
against the artifact's mesh and each configuration's mount is off by its calibration error
(one draw per ``seed``); every sensor placement adds the mover's repeatability error (keyed by
the episode's seed and the placement's number in the episode) and every reading the sensor's
own errors (keyed by the placement and the reading's number). ``ideal`` is the exact twin.

The controller's clock thread steps the physics in real time; every other MuJoCo access holds
``world.lock``.
"""

from __future__ import annotations

import sys
import threading
from typing import Any

import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, LaserScan
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from voa_core import names
from voa_core.artifact import load_artifact
from voa_core.ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD, UR5E_HOME_Q
from voa_core.view_limits import ViewLimitError
from voa_core.view_search import view_limits_from_model
from voa_interfaces.msg import Episode, TruePose
from voa_interfaces.srv import PlaceSensor
from voa_ros_common.conversions import matrix_to_pose_msg, mesh_marker, pose_msg_to_matrix
from voa_ros_common.node_runner import run_node
from voa_ros_common.parameters import ParameterSpec, above, at_least, between, declare_parameters
from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE, QOS_SENSOR
from voa_sim_bridge import DEFAULT_DROP_HEIGHT_M, DEFAULT_OBJECT_MASS_KG
from voa_sim_bridge.artifact_world import (
    collision_parts,
    drop_from_prior,
    nearest_pose_index,
    sim_gripper,
)
from voa_sim_bridge.drop import drop_object
from voa_sim_bridge.mujoco_backend import MuJoCoArmBackend, MuJoCoGripperBackend
from voa_sim_bridge.scene import build_world
from voa_sim_bridge.scene_object import ObjectSpec
from voa_sim_bridge.sensor_messages import depth_messages, scan_message
from voa_sim_bridge.sim_sensors import LidarParams, SimDepthCamera, SimLidar
from voa_sim_bridge.twin_imperfections import (
    DEFAULT_PROFILE,
    PROFILES,
    STREAM_READING,
    STREAM_SENSOR_PLACEMENT,
    SessionDraw,
    get_profile,
    perturb_sensor_pose,
    scaled_object,
    stream,
)
from voa_sim_bridge.twofg7_server import SimulatedTwoFG7
from voa_sim_bridge.ur_controller import SimulatedURController
from voa_sim_bridge.world_config import WorldConfig

LOOPBACK = ("127.0.0.1", "localhost")


#: Marker namespace of the simulator's true object pose on ``/voa/markers``.
TRUE_POSE_MARKER_NS = "true_pose"


#: Server ports: 0 lets the system choose one.
_PORT = between(0, 65535)

#: The simulator's parameters (docs/parameters.md is generated from this table).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("artifact_dir", str, "", description="object-model artifact folder; required"),
    ParameterSpec(
        "controller_host",
        str,
        "127.0.0.1",
        description="bind address of the simulated controller and 2FG7 (loopback only)",
        choices=LOOPBACK,
    ),
    ParameterSpec("script_port", int, 30002, "", _PORT, "URScript port"),
    ParameterSpec("rtde_port", int, 30004, "", _PORT, "RTDE port"),
    ParameterSpec("dashboard_port", int, 29999, "", _PORT, "dashboard port"),
    ParameterSpec(
        "extra_script_ports",
        list[int],
        (0,),
        "",
        _PORT,
        "more URScript ports, e.g. [30001, 30003] (0 = none; ur_rtde uploads to 30003)",
    ),
    ParameterSpec("gripper_port", int, 41414, "", _PORT, "2FG7 XML-RPC port"),
    ParameterSpec("lidar_rate", float, 5.0, "Hz", above(0.0), "scan rate"),
    ParameterSpec(
        "lidar_noise_std", float, 0.0, "m", at_least(0.0), "range noise std on top of the profile"
    ),
    ParameterSpec("depth_noise_std", float, 0.0, "m", at_least(0.0), "depth noise std"),
    ParameterSpec(
        "arm_base",
        list[float],
        DEFAULT_ACTOR_BASE_IN_WORLD,
        "m, rad",
        description="actor base x, y, z, yaw in world",
        length=4,
    ),
    ParameterSpec(
        "home_q", list[float], UR5E_HOME_Q, "rad", description="initial joints", length=6
    ),
    ParameterSpec("object_mass", float, DEFAULT_OBJECT_MASS_KG, "kg", above(0.0), "object mass"),
    ParameterSpec(
        "collision", str, "auto", description="object contacts", choices=("auto", "hull", "coacd")
    ),
    ParameterSpec(
        "drop_mode",
        str,
        "prior",
        description="prior: release in a pose drawn from the artifact's drop prior; random: "
        "release with a uniformly random orientation",
        choices=("prior", "random"),
    ),
    ParameterSpec(
        "inject_protective_stop_after",
        float,
        0.0,
        "s",
        at_least(0.0),
        "fault injection: protective stop after this much arm motion; 0 = off",
    ),
    ParameterSpec("seed", int, 0, description="sensor noise seed"),
    ParameterSpec(
        "twin_profile",
        str,
        DEFAULT_PROFILE,
        description="the twin's imperfections: ideal, lab (the paper's lab errors), datasheet",
        choices=tuple(PROFILES),
    ),
)


class SimWorldNode(Node):
    """MuJoCo twin of the lab (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__(names.SIM_WORLD_NODE)
        v = declare_parameters(self, PARAMETERS)
        path, host = v["artifact_dir"], v["controller_host"]
        script_port, rtde_port = v["script_port"], v["rtde_port"]
        dashboard_port, gripper_port = v["dashboard_port"], v["gripper_port"]
        # More URScript ports (the controller's 30001 and 30003 take programs too; ur_rtde's
        # control interface uploads to 30003): an execution: ur_rtde actor needs [30003].
        extra_script_ports = [x for x in v["extra_script_ports"] if x > 0]
        self.lidar_rate = v["lidar_rate"]
        noise, depth_noise = v["lidar_noise_std"], v["depth_noise_std"]
        base, home = v["arm_base"], v["home_q"]
        self.object_mass = v["object_mass"]
        collision_mode = v["collision"]
        self.drop_mode = v["drop_mode"]
        self.pstop_after = v["inject_protective_stop_after"]
        self._moving_time = 0.0
        self._pstop_fired = False
        self._log_seen = 0
        seed = v["seed"]
        self.profile = get_profile(v["twin_profile"])
        if host not in LOOPBACK:
            raise ValueError(f"the simulated controller binds loopback only, got {host!r}")
        if not path:
            raise ValueError("parameter artifact_dir is required")
        self.model = load_artifact(path)
        m = self.model
        gripper_kind, gripper_params, _ = sim_gripper(m)
        intr = m.intrinsics if m.sensor_type == "depth" else None
        collision, parts = collision_parts(m, collision_mode)
        self.session = SessionDraw.draw(
            self.profile, seed, m.n_configs, planar=m.sensor_type == "lidar"
        )
        real_mesh, parts = scaled_object(m.mesh, parts, self.session.mesh_scale)
        self._placements = 0
        self._readings = 0
        self._episode_seed = 0
        config = WorldConfig(
            obj=ObjectSpec(mesh=real_mesh, mass=self.object_mass, collision=collision, parts=parts),
            arm=True,
            arm_base=tuple(base),  # type: ignore[arg-type]
            gripper=gripper_kind,
            twofg7=gripper_params,
            camera=intr,
            lidar=m.sensor_type == "lidar",
        )
        self.world = build_world(config)
        self.lock = self.world.lock
        # Park the object far from the robot until the first drop.
        with self.lock:
            park = np.eye(4)
            park[:3, 3] = [m.poi[0], m.poi[1], 0.5]
            self.world.set_object_pose(park)
        self.arm = MuJoCoArmBackend(self.world, q0=home)
        self.gripper = MuJoCoGripperBackend(self.world)
        self.twofg7 = SimulatedTwoFG7(
            self.gripper, host=host, port=gripper_port, drive_backend=False
        )
        self.controller = SimulatedURController(
            self.arm,
            host=host,
            script_port=script_port,
            rtde_port=rtde_port,
            dashboard_port=dashboard_port,
            extra_script_ports=tuple(extra_script_ports),
            steppers=[self.twofg7.step, self._count_motion],
        )
        self.lidar = None
        self.camera = None
        self._depth_noise, self._seed = depth_noise, seed
        if m.sensor_type == "lidar":
            lm = m.lidar
            params = LidarParams(
                n_beams=lm.n_beams if lm else 360,
                angle_min=lm.angle_min if lm else 0.0,
                range_min=lm.range_min if lm else 0.12,
                range_max=lm.range_max if lm else 3.5,
                noise_std=noise,
                errors=self.profile.lidar,
            )
            self.lidar = SimLidar(self.world, params, seed=seed)
            self.pub_scan = self.create_publisher(LaserScan, names.SCAN_TOPIC, QOS_SENSOR)
        else:
            self._camera_factory = SimDepthCamera
            self.pub_depth = self.create_publisher(Image, names.DEPTH_IMAGE_TOPIC, QOS_SENSOR)
            self.pub_info = self.create_publisher(CameraInfo, names.CAMERA_INFO_TOPIC, QOS_SENSOR)
        self.sensor_pose = np.array(m.sensor_poses[0], dtype=np.float64)
        self._set_sensor_pose(self.sensor_pose)
        #: Where a searched view may be (the helper's movers check the same limits).
        self.view_limits = view_limits_from_model(m, actor_base_xy=[base[0], base[1]])

        self._cb = ReentrantCallbackGroup()
        self.pub_true = self.create_publisher(TruePose, names.TRUE_POSE_TOPIC, QOS_RELIABLE)
        # The true pose in RViz, next to the helper's belief markers (same latched topic; RViz
        # keeps markers per (namespace, id), so the two publishers do not overwrite each other).
        self.pub_markers = self.create_publisher(MarkerArray, names.MARKERS_TOPIC, QOS_LATCHED)
        self.create_subscription(
            Episode, names.EPISODE_TOPIC, self._on_episode, QOS_RELIABLE, callback_group=self._cb
        )
        self.create_service(
            PlaceSensor, names.PLACE_SENSOR_SERVICE, self._on_place, callback_group=self._cb
        )
        self._stop = threading.Event()
        self._camera_ready = threading.Event()
        self._sensor_thread = threading.Thread(target=self._sensor_loop, name="sim-sensor")
        self.twofg7.start()
        self.controller.start()
        self._sensor_thread.start()
        self.get_logger().info(
            f"sim world: {m.object_id} ({m.sensor_type}), gripper {gripper_kind}; UR controller "
            f"on {host}:{self.controller.script_port}/{self.controller.rtde_port}/"
            f"{self.controller.dashboard_port}, 2FG7 on {host}:{self.twofg7.port}; twin profile "
            f"{self.profile.name} (object scale {self.session.mesh_scale:.4f})"
        )

    # -- sensors ------------------------------------------------------------------------------
    def _set_sensor_pose(self, pose: np.ndarray) -> None:
        with self.lock:
            if self.lidar is not None:
                self.lidar.set_pose(pose)
            else:
                self.world.set_camera_pose(pose)

    def _count_motion(self, dt: float) -> None:
        # Measured joint speed, so any commanded motion counts, whatever planned it.
        if float(np.abs(self.arm.joint_velocities()).max()) > 1e-3:
            self._moving_time += dt

    def _service_controller(self) -> None:
        """Forward the controller's log to ROS; fire an injected protective stop when due."""
        entries = self.controller.log_messages()
        for e in entries[self._log_seen :]:
            text = f"[{e.source}] {e.text}"
            if e.level == "ERROR":
                self.get_logger().error(text)
            elif e.level == "WARNING":
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)
        self._log_seen = len(entries)
        if self.pstop_after > 0 and not self._pstop_fired and self._moving_time >= self.pstop_after:
            self._pstop_fired = True
            self.controller.trigger_protective_stop("injected fault (inject_protective_stop_after)")

    def _sensor_loop(self) -> None:
        """Publish at ``lidar_rate`` Hz from one thread, which also owns the GL context."""
        if self.model.sensor_type == "depth":
            # The object only, as the paper's depth pipeline segments it from table and robot.
            self.camera = self._camera_factory(
                self.world,
                noise_std=self._depth_noise,
                show_table=False,
                show_robot=False,
                seed=self._seed,
                errors=self.profile.depth,
            )
        period = 1.0 / self.lidar_rate
        try:
            while not self._stop.wait(period):
                try:
                    self._service_controller()
                    self._publish_sensor()
                except Exception as exc:  # keep the twin alive; say what broke
                    self.get_logger().error(
                        f"sensor publish failed: {exc!r}", throttle_duration_sec=5.0
                    )
        finally:
            if self.camera is not None:
                self.camera.close()

    def _on_place(self, req: PlaceSensor.Request, res: PlaceSensor.Response) -> Any:
        try:
            pose = pose_msg_to_matrix(req.target.pose)
        except ValueError as exc:
            res.success, res.message = False, f"bad target pose: {exc}"
            return res
        if int(req.config_index) < 0:
            why = self._refusal(pose, np.asarray(req.joints, dtype=np.float64))
            if why:
                res.success, res.message = False, why
                return res
        self.sensor_pose = pose
        real = pose
        if not self.profile.is_ideal:
            # where the mover really put it; the mover reports the commanded pose, as a real
            # mover reports what it believes
            self._placements += 1
            real = perturb_sensor_pose(
                pose,
                self.profile,
                self.session,
                int(req.config_index),
                stream(self._seed, STREAM_SENSOR_PLACEMENT, self._episode_seed, self._placements),
                planar=self.model.sensor_type == "lidar",
            )
        self._set_sensor_pose(real)
        res.success = True
        res.message = "sensor placed"
        res.reached = req.target
        return res

    def _refusal(self, pose: np.ndarray, joints: np.ndarray) -> str:
        """Why a searched view cannot be taken ("" when it can): the laser's area, or the
        camera arm's limits on the given joints (with the pose they must give) or, without
        joints, on an IK solution from one of the configurations' joints."""
        lim = self.view_limits
        try:
            if self.model.sensor_type == "lidar":
                lim.check_pose(pose)
            elif joints.size:
                lim.check_joints(joints, pose)
            else:
                seeds = self.model.sensor_joints
                err: ViewLimitError | None = None
                for q in [] if seeds is None else seeds:
                    try:
                        lim.check_camera_pose(pose, q)
                        return ""
                    except ViewLimitError as exc:
                        err = err or exc
                raise err or ViewLimitError("ik", "no joints to solve IK from")
        except ViewLimitError as exc:
            return f"refused: {exc.limit}: {exc}"
        return ""

    def _reading_rng(self) -> Any:
        if self.profile.is_ideal:
            return None
        self._readings += 1
        return stream(
            self._seed, STREAM_READING, self._episode_seed, self._placements, self._readings
        )

    def _publish_sensor(self) -> None:
        now = self.get_clock().now()
        if self.lidar is not None:
            with self.lock:
                ranges = self.lidar.scan(errors_rng=self._reading_rng())
            lp = self.lidar.params
            self.pub_scan.publish(
                scan_message(
                    ranges,
                    angle_min=lp.angle_min,
                    angle_increment=lp.angle_increment,
                    range_min=lp.range_min,
                    range_max=lp.range_max,
                    scan_time=1.0 / self.lidar_rate,
                    stamp=now.nanoseconds * 1e-9,
                )
            )
        elif self.camera is not None:
            with self.lock:
                depth = self.camera.render(errors_rng=self._reading_rng())
            header = Header(stamp=now.to_msg(), frame_id=names.DEPTH_OPTICAL_FRAME)
            img, info = depth_messages(depth, self.camera.intrinsics, header)
            self.pub_depth.publish(img)
            self.pub_info.publish(info)

    # -- drops --------------------------------------------------------------------------------
    def _on_episode(self, msg: Episode) -> None:
        if msg.object_id != self.model.object_id:
            self.get_logger().error(
                f"episode {msg.episode_id} is for {msg.object_id!r}; this world holds "
                f"{self.model.object_id!r}: no drop"
            )
            return
        point = (msg.drop_point.x, msg.drop_point.y)
        if point == (0.0, 0.0):
            point = (float(self.model.poi[0]), float(self.model.poi[1]))
        height = msg.drop_height if msg.drop_height > 0 else DEFAULT_DROP_HEIGHT_M
        self._episode_seed, self._placements, self._readings = int(msg.seed), 0, 0
        # The drop steps the world directly (faster than real time); the controller's clock
        # waits on the lock meanwhile.
        with self.lock:
            if self.drop_mode == "random":
                result = drop_object(
                    self.world,
                    self.model.stable.transforms,
                    drop_point=point,
                    height=height,
                    seed=int(msg.seed),
                )
            else:
                result = drop_from_prior(self.world, self.model, point, height, int(msg.seed))
        tp = result.pose
        out = TruePose()
        out.header.stamp = self.get_clock().now().to_msg()
        out.header.frame_id = names.WORLD_FRAME
        out.episode_id = msg.episode_id
        out.object_id = self.model.object_id
        out.category = int(tp.category)
        out.yaw, out.x, out.y = float(tp.yaw), float(tp.x), float(tp.y)
        out.pose = matrix_to_pose_msg(tp.transform)
        out.nearest_pose_index = nearest_pose_index(self.model, tp.category, tp.yaw, tp.x, tp.y)
        self.pub_true.publish(out)
        truth = mesh_marker(
            TRUE_POSE_MARKER_NS,
            0,
            self.model.mesh.vertices,
            self.model.mesh.faces,
            tp.transform,
            (0.1, 0.9, 0.1, 0.6),
            names.WORLD_FRAME,
            out.header.stamp,
        )
        self.pub_markers.publish(MarkerArray(markers=[truth]))
        self.get_logger().info(
            f"episode {msg.episode_id}: dropped, settled={result.settled} in {result.sim_time:.2f}"
            f" s sim: category {tp.category}, yaw {tp.yaw:.2f}, ({tp.x:.3f}, {tp.y:.3f}) m, "
            f"nearest pose {out.nearest_pose_index}"
        )

    def object_height(self) -> float:
        with self.lock:
            return float(self.world.object_pose()[2, 3])

    def destroy_node(self) -> None:
        self._stop.set()
        if self._sensor_thread.is_alive():
            self._sensor_thread.join(timeout=5.0)
        self.controller.stop()
        self.twofg7.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``sim_world``; returns the exit code (construction errors propagate)."""
    return run_node(SimWorldNode, args=args, executor_threads=3)


if __name__ == "__main__":
    sys.exit(main())
