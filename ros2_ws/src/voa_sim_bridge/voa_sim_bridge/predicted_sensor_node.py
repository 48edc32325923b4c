"""``predicted_sensor``: a sensor stand-in that publishes the artifact's predicted observations.

It plays the simulator's sensor side without physics: it serves ``PlaceSensor`` (the sensor
"moves" to a configuration of the artifact, or to a searched view, ``config_index`` -1, inside
:func:`voa_core.view_search.view_limits_from_model`'s limits, issue #23: then the observation
is predicted at that pose) and publishes, at ``rate`` Hz, the predicted
observation ``O_hat(p_true, x)`` of the configured true pose from the current configuration,
as the lab drivers would (``sensor_msgs/LaserScan`` on ``/scan``, REP 117; or 32FC1 depth +
CameraInfo). Gaussian range noise (``noise_std``, m) is optional and seeded; ``fault``
corrupts every scan (NaN beams, a missing beam, no returns, a wrong angle increment) to test
the consumers; ``unmeasured_after_placement`` publishes the first ``fault_scans`` scans after
each placement with every beam NaN ("not measured", as the LDS-01 driver marks the beams of
lost packets, e.g. while the device resynchronises) and clean scans after them. Useful to
test the node graph deterministically, and to replay "what the model expects" against a real
actor.

The true pose is ``true_pose_index`` (index into the artifact's pose set), or it follows
``/voa/sim/true_pose`` (``TruePose.nearest_pose_index``) when that topic publishes.
"""

from __future__ import annotations

import sys
import threading

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, LaserScan
from std_msgs.msg import Header

from voa_core import names
from voa_core.artifact import load_artifact
from voa_interfaces.msg import TruePose
from voa_interfaces.srv import PlaceSensor
from voa_ros_common.node_runner import run_node
from voa_ros_common.parameters import ParameterSpec, above, at_least, declare_parameters
from voa_ros_common.qos import QOS_RELIABLE, QOS_SENSOR
from voa_sim_bridge.sensor_messages import depth_messages, scan_message

#: Faults the stand-in can inject into its lidar scans, for robustness tests of the consumers.
FAULTS = (
    "none",
    "nan_ranges",
    "wrong_beam_count",
    "no_return",
    "wrong_increment",
    "unmeasured_after_placement",
)


#: The stand-in's parameters (docs/parameters.md is generated from this table).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("artifact_dir", str, "", description="object-model artifact folder; required"),
    ParameterSpec("true_pose_index", int, 0, "", at_least(0), "true pose (pose-set index)"),
    ParameterSpec(
        "initial_config", int, -1, "", at_least(-1), "configuration before any placement; -1 none"
    ),
    ParameterSpec("rate", float, 5.0, "Hz", above(0.0), "publish rate"),
    ParameterSpec("noise_std", float, 0.0, "m", at_least(0.0), "range noise std"),
    ParameterSpec("frame_id", str, names.LASER_FRAME, description="frame of the published scan"),
    ParameterSpec("seed", int, 0, description="noise seed"),
    ParameterSpec(
        "fault", str, "none", description="inject a fault into the scans", choices=FAULTS
    ),
    ParameterSpec(
        "fault_scans", int, 2, "", at_least(0), "scans hit by unmeasured_after_placement"
    ),
)


class PredictedSensorNode(Node):
    def __init__(self) -> None:
        super().__init__(names.PREDICTED_SENSOR_NODE)
        v = declare_parameters(self, PARAMETERS)
        self.true_index = v["true_pose_index"]
        self.config = v["initial_config"]
        rate = v["rate"]
        self.noise_std = v["noise_std"]
        self.frame_id = v["frame_id"]
        seed = v["seed"]
        self.fault = v["fault"]
        self.fault_scans = v["fault_scans"]
        self._since_placement = 0
        self.model = load_artifact(v["artifact_dir"])
        if not 0 <= self.true_index < self.model.n_poses:
            raise ValueError(f"true_pose_index {self.true_index} not in [0, {self.model.n_poses})")
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        #: (P, ...) observations predicted at the searched view the sensor is at (None: none)
        self._searched: np.ndarray | None = None
        if self.model.sensor_type == "lidar":
            self.pub = self.create_publisher(LaserScan, names.SCAN_TOPIC, QOS_SENSOR)
        else:
            self.pub = self.create_publisher(Image, names.DEPTH_IMAGE_TOPIC, QOS_SENSOR)
            self.pub_info = self.create_publisher(CameraInfo, names.CAMERA_INFO_TOPIC, QOS_SENSOR)
        self.create_service(PlaceSensor, names.PLACE_SENSOR_SERVICE, self._on_place)
        self.create_subscription(TruePose, names.TRUE_POSE_TOPIC, self._on_true_pose, QOS_RELIABLE)
        self.create_timer(1.0 / rate, self._publish)
        self.published = 0

    def _on_true_pose(self, msg: TruePose) -> None:
        if 0 <= msg.nearest_pose_index < self.model.n_poses:
            with self._lock:
                self.true_index = int(msg.nearest_pose_index)

    def _on_place(self, req: PlaceSensor.Request, res: PlaceSensor.Response):
        if req.config_index == -1:
            return self._place_searched(req, res)
        if not 0 <= req.config_index < self.model.n_configs:
            res.success = False
            res.message = (
                f"config_index {req.config_index} not in [0, {self.model.n_configs}): this "
                "stand-in only reaches the artifact's configurations"
            )
            return res
        with self._lock:
            self.config = int(req.config_index)
            self._searched = None
            self._since_placement = 0
        res.success = True
        res.message = f"at configuration {req.config_index}"
        res.reached = req.target
        return res

    def _place_searched(self, req: PlaceSensor.Request, res: PlaceSensor.Response):
        """A searched view: refused outside the view limits (the movers' checks), else the
        observations of every set pose predicted at it (full resolution for depth)."""
        from voa_core.depth_prediction import predict_depth
        from voa_core.view_limits import ViewLimitError
        from voa_core.view_search import predicted_observations, view_limits_from_model
        from voa_ros_common.conversions import pose_msg_to_matrix

        m = self.model
        try:
            pose = pose_msg_to_matrix(req.target.pose)
            lim = view_limits_from_model(m)
            if m.sensor_type == "lidar":
                lim.check_pose(pose)
                obs = predicted_observations(m, pose)
            else:
                joints = np.asarray(req.joints, dtype=np.float64)
                if joints.size:
                    lim.check_joints(joints, pose)
                else:
                    lim.check_camera_pose(pose, m.sensor_joints[0])
                assert m.intrinsics is not None
                obs = predict_depth(m.mesh, m.pose_transforms, pose[None], m.intrinsics)[0]
        except ViewLimitError as exc:
            res.success, res.message = False, f"refused: {exc.limit}: {exc}"
            return res
        except ValueError as exc:
            res.success, res.message = False, f"bad target pose: {exc}"
            return res
        with self._lock:
            self.config = -1
            self._searched = np.asarray(obs, dtype=np.float32)
            self._since_placement = 0
        res.success = True
        res.message = "at the searched view"
        res.reached = req.target
        return res

    def _publish(self) -> None:
        with self._lock:
            x, k = self.config, self.true_index
            since = self._since_placement
            self._since_placement += 1
            searched = self._searched
        if x < 0 and searched is None:
            return
        obs = np.array(
            self.model.observations[x, k] if x >= 0 else searched[k],  # type: ignore[index]
            dtype=np.float32,
        )
        now = self.get_clock().now()
        if self.model.sensor_type == "lidar":
            lidar = self.model.lidar
            assert lidar is not None
            if self.noise_std > 0:
                finite = np.isfinite(obs)
                obs[finite] += self._rng.normal(0.0, self.noise_std, int(finite.sum()))
            increment = float(lidar.angle_increment)
            if self.fault == "nan_ranges":
                obs[::3] = np.nan
            elif self.fault == "wrong_beam_count":
                obs = obs[:-1]
            elif self.fault == "no_return":
                obs[:] = np.inf
            elif self.fault == "wrong_increment":
                increment *= 2
            elif self.fault == "unmeasured_after_placement" and since < self.fault_scans:
                obs[:] = np.nan
            self.pub.publish(
                scan_message(
                    obs,
                    angle_min=lidar.angle_min,
                    angle_increment=increment,
                    range_min=lidar.range_min,
                    range_max=lidar.range_max,
                    scan_time=0.2,
                    stamp=now.nanoseconds * 1e-9,
                    frame_id=self.frame_id,
                )
            )
        else:
            intr = self.model.intrinsics
            assert intr is not None
            if self.noise_std > 0:
                valid = obs > 0
                obs[valid] += self._rng.normal(0.0, self.noise_std, int(valid.sum()))
            header = Header(stamp=now.to_msg(), frame_id=names.DEPTH_OPTICAL_FRAME)
            img, info = depth_messages(obs, intr, header)
            self.pub.publish(img)
            self.pub_info.publish(info)
        self.published += 1


def main(args: list[str] | None = None) -> int:
    """Console script ``predicted_sensor``; returns the exit code (construction errors
    propagate)."""
    return run_node(PredictedSensorNode, args=args)


if __name__ == "__main__":
    sys.exit(main())
