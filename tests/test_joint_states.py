"""``/joint_states`` from RTDE (voa_ros_common.tf.JointStatePublisher + ur_joint_reader) over
the real UR driver against the simulated UR5e controller on loopback (private netns).

Nothing is published before the arm is connected; once it is, the messages carry the UR joint
names and the controller's ``actual_q``, also while a motion holds the driver's lock.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from voa_core import names
from voa_core.ur5e_constants import UR5E_HOME_Q
from voa_drivers.ur import MotionTimeouts, URController
from voa_sim_bridge.ur_controller import KinematicArmBackend, SimulatedURController

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

HOME = np.array(UR5E_HOME_Q)


def test_joint_states_follow_rtde(probe) -> None:
    from sensor_msgs.msg import JointState

    from voa_ros_common.tf import (
        CAMERA_ARM_PREFIX,
        QOS_JOINT_STATES,
        UR_JOINT_NAMES,
        JointStatePublisher,
        ur_joint_reader,
    )

    sim = SimulatedURController(
        KinematicArmBackend(HOME), script_port=0, rtde_port=0, dashboard_port=0, dt=0.008
    )
    sim.start()
    arm = URController(
        "127.0.0.1",
        rtde_port=sim.rtde_port,
        script_port=sim.script_port,
        dashboard_port=sim.dashboard_port,
        timeouts=MotionTimeouts(stale=1.0, start=1.5, reconnect=1.5),
    )
    connected = threading.Event()
    received: list[JointState] = []
    probe.node.create_subscription(
        JointState, names.JOINT_STATES_TOPIC, received.append, QOS_JOINT_STATES
    )
    pub = JointStatePublisher(
        probe.node, ur_joint_reader(arm, connected.is_set), CAMERA_ARM_PREFIX, rate_hz=20.0
    )
    try:
        probe.spin_until(lambda: pub.pub.get_subscription_count() > 0, 20.0, "the subscription")
        probe.spin(0.5)
        assert received == [] and pub.published == 0  # not connected: nothing
        arm.connect()
        connected.set()
        probe.spin_until(lambda: len(received) >= 3, 20.0, "joint states")
        msg = received[-1]
        assert list(msg.name) == [CAMERA_ARM_PREFIX + n for n in UR_JOINT_NAMES]
        np.testing.assert_allclose(msg.position, HOME, atol=1e-9)
        goal = HOME + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
        done = threading.Thread(target=arm.movej, args=(goal,), kwargs={"timeout": 30.0})
        done.start()
        # During the motion the driver holds its lock; the states still come (last_state).
        probe.spin_until(
            lambda: 0.01 < received[-1].position[0] - HOME[0] < 0.29,
            30.0,
            "a joint state mid-motion",
        )
        done.join(timeout=40.0)
        probe.spin_until(
            lambda: abs(received[-1].position[0] - goal[0]) < 1e-3, 20.0, "the goal joints"
        )
        assert pub.read_errors == 0
    finally:
        pub.close()
        arm.close()
        sim.stop()


def test_the_poller_ends_quietly_when_the_context_shuts_down_first() -> None:
    """Ctrl-C shuts the rclpy context down before a node closes its threads: the poller must
    end without publishing on the dead handle (a traceback in the lab rehearsal's log)."""
    import rclpy
    from rclpy.context import Context

    from voa_ros_common.tf import JointStatePublisher

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("joint_states_shutdown_probe", context=context)
    errors: list[BaseException] = []
    old_hook = threading.excepthook
    threading.excepthook = lambda args: errors.append(args.exc_value)
    reads = threading.Event()

    def read_q():
        reads.set()
        return list(HOME)

    try:
        pub = JointStatePublisher(node, read_q, rate_hz=200.0)
        assert reads.wait(5.0)
        rclpy.shutdown(context=context)
        pub._thread.join(timeout=5.0)
        assert not pub._thread.is_alive()  # it ended by itself, close() was never called
        assert errors == [] and pub.read_errors == 0
    finally:
        threading.excepthook = old_hook
        node.destroy_node()
        rclpy.try_shutdown(context=context)
