"""QoS of the VOA topics: one definition for every publisher and subscriber of the graph.

Latched state (beliefs, decisions, markers) is TRANSIENT_LOCAL depth 1, so late joiners get
the last one; commands and results are RELIABLE; sensor streams (the lab drivers, the
simulated sensors and their readers) are :data:`QOS_SENSOR`, rclpy's ``qos_profile_sensor_data``
settings: BEST_EFFORT depth 5 (a lost scan is not resent: the next one is newer).

Durability does not cover a node's first messages to a reader it has not matched yet (a latched
topic keeps its last message only, a volatile one none): a freshly started node holds them with
:class:`voa_ros_common.reader_gate.ReaderGate` (the helper does).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["QOS_LATCHED", "QOS_RELIABLE", "QOS_SENSOR"]

#: ``/voa/actor_belief``, ``/voa/sensor_choice``, ``/voa/markers``.
QOS_LATCHED = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: ``/voa/episode``, ``/voa/assistance``, ``/voa/grasp_outcome``, ``/voa/sim/true_pose``, goals.
QOS_RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: ``/scan``, ``/camera/depth/image_raw``, ``/camera/depth/camera_info`` and the driver nodes'
#: topics: equal to rclpy's ``qos_profile_sensor_data``, spelled out so the settings are read here.
QOS_SENSOR = QoSProfile(
    depth=5,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
