"""ROS 2 conventions shared by every VOA-Grasp node package.

:mod:`.qos` (topic QoS profiles),
:mod:`.conversions` (message <-> numpy), :mod:`.node_runner` (the node ``main()``). The graph's
topic, service and frame names are plain strings in :mod:`voa_core.names` (the bag formats
read recordings by them).
"""
