"""ROS 2 conventions shared by every VOA-Grasp node package.

:mod:`.qos` (topic QoS profiles), :mod:`.names` (topic, service and frame names),
:mod:`.conversions` (message <-> numpy), :mod:`.node_runner` (the node ``main()``).
"""
