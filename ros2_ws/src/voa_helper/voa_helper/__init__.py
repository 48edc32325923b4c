"""Helper side of VOA-Grasp: the helper node (VOA planner + assistance), sensor movers, and the
lidar and depth camera nodes.

The sensor nodes (:mod:`voa_helper.lds01_node`, :mod:`voa_helper.depth_camera_node`) are thin
ROS adapters over the ROS-free drivers in :mod:`voa_drivers` (LDS-01, RealSense) and the depth
image rules of :mod:`voa_core.depth_image`.
"""
