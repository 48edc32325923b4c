# Lab: the real UR5e + 2FG7 and the helper's sensor. The addresses come from launch
# arguments (robot_ip, gripper_ip): no address is a constant here.
/**/lds01_driver:
  ros__parameters:
    port: /dev/lds01             # udev link (docs/lab.md); /dev/ttyUSB0 without the rule
    baud: 230400
    frame_id: laser
    topic: scan                  # relative: /scan, or /<namespace>/scan in a cell namespace
    range_min: 0.12
    range_max: 3.5
    checksum: false              # the LDS-01 checksum algorithm is unverified
/**/depth_camera:
  ros__parameters:
    mode: topic                  # republish the vendor driver's REP 118 stream
    # realsense2_camera's defaults (camera_namespace camera, camera_name camera); relative, so
    # in a cell namespace start the camera driver with camera_namespace:=<namespace>/camera.
    input_image_topic: camera/camera/depth/image_rect_raw
    input_camera_info_topic: camera/camera/depth/camera_info
    output_image_topic: camera/depth/image_raw
    output_camera_info_topic: camera/depth/camera_info
    downsample: 1
/**/voa_helper:
  ros__parameters:
    mover: manual                # or mobile_lidar / camera_arm
    move_timeout: 120.0
    observation_timeout: 10.0
    min_measured_fraction: 0.8   # send a scan only if 80 % of the object's beams were measured
    # The camera arm's own limits (base frame of the helper UR5e, m); its TCP defaults to the
    # artifact's camera frame (camera_arm_tcp_offset), never the gripper's.
    camera_arm_safety:
      workspace_min: [-0.9, -0.9, 0.0]
      workspace_max: [0.9, 0.9, 1.2]
      max_joint_speed: 1.0       # rad/s
      max_joint_acc: 1.4         # rad/s^2
/**/voa_actor:
  ros__parameters:
    execution: ur                # lab.launch.py execution:=dry_run plans and checks, sends nothing
    # The actor arm's base frame in world (x, y, z in m, yaw in rad about world z; world = the
    # table surface, docs/lab.md "The cell"): MEASURE it. The default puts the base 0.45 m on
    # the -y side of the world origin, x axis along world +y; the specs drop at (0.5, 0).
    # The TCP is not here: config/grippers/<gripper>.yaml, one file per finger mounting.
    base_in_world: [0.0, -0.45, 0.0, 1.5707963267948966]
    script_port: 30002
    rtde_port: 30004
    dashboard_port: 29999
    gripper_port: 41414
    decision_timeout: 30.0
    assistance_timeout: 180.0
    joint_speed: 0.5             # rad/s movej; lower it for the first runs of a new set-up
    tool_speed: 0.1              # m/s movel (approach, lift)
    min_measured_fraction: 0.8   # use a scan only if 80 % of the object's beams were measured
    # The lab's safety box for every point of the actor arm (joint frames, tool, TCP), in the
    # arm's base frame (m): nothing below the table surface (z >= 0), +-0.9 m around the base.
    safety:
      workspace_min: [-0.9, -0.9, 0.0]
      workspace_max: [0.9, 0.9, 1.2]
      clearance: 0.03            # m: every link's surface this far from the box faces and the table
      max_joint_speed: 1.0       # rad/s, cap of joint_speed
      max_joint_acc: 1.4         # rad/s^2
      max_tool_speed: 0.25       # m/s, cap of tool_speed
      max_tool_acc: 1.2          # m/s^2
