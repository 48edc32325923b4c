"""The graph's QoS profiles (voa_ros_common.qos)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, ReliabilityPolicy, qos_profile_sensor_data

from voa_ros_common.qos import QOS_LATCHED, QOS_RELIABLE, QOS_SENSOR


def test_sensor_qos_is_rclpys_sensor_data_profile() -> None:
    assert QOS_SENSOR == qos_profile_sensor_data
    assert QOS_SENSOR.reliability == ReliabilityPolicy.BEST_EFFORT and QOS_SENSOR.depth == 5


def test_latched_and_reliable_profiles() -> None:
    assert QOS_LATCHED.durability == DurabilityPolicy.TRANSIENT_LOCAL and QOS_LATCHED.depth == 1
    assert QOS_LATCHED.reliability == ReliabilityPolicy.RELIABLE
    assert QOS_RELIABLE.reliability == ReliabilityPolicy.RELIABLE and QOS_RELIABLE.depth == 10
    assert QOS_RELIABLE.durability == DurabilityPolicy.VOLATILE
