"""QoS of the VOA topics: one definition for every publisher and subscriber of the graph.

Latched state (beliefs, decisions, markers) is TRANSIENT_LOCAL depth 1, so late joiners get
the last one; commands and results are RELIABLE; sensor streams use rclpy's
``qos_profile_sensor_data`` (BEST_EFFORT), as the lab drivers do.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["QOS_LATCHED", "QOS_RELIABLE"]

#: ``/voa/actor_belief``, ``/voa/sensor_choice``, ``/voa/markers``.
QOS_LATCHED = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: ``/voa/episode``, ``/voa/assistance``, ``/voa/grasp_outcome``, ``/voa/sim/true_pose``, goals.
QOS_RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
