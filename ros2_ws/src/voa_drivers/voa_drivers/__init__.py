"""The lab hardware of VOA-Grasp as plain Python libraries (no ROS import).

- :mod:`voa_drivers.ur`: UR5e URScript builder, script sender (port 30002), RTDE client
  (30004), dashboard client (29999), motion safety limits, :class:`~voa_drivers.ur.URController`
  (arm motions);
- :mod:`voa_drivers.twofg7`: OnRobot 2FG7 XML-RPC client and URScript ``rpc_factory`` calls;
- :mod:`voa_drivers.lds01`: ROBOTIS LDS-01 serial protocol, revolution assembly, serial driver;
- :mod:`voa_drivers.realsense`: Intel RealSense depth source (``pyrealsense2``, optional);
- :mod:`voa_drivers.errors`: the one exception tree of all of them.
"""
