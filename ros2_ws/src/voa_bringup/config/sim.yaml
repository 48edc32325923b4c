# Simulation: MuJoCo stand-ins on loopback behind the lab's topics and wire protocols.
/**/voa_sim_world:
  ros__parameters:
    controller_host: 127.0.0.1   # the simulated UR controller and 2FG7 bind loopback only
    script_port: 30002
    rtde_port: 30004
    dashboard_port: 29999
    gripper_port: 41414
    lidar_rate: 5.0              # Hz, as the LDS-01 (300 rpm)
    lidar_noise_std: 0.0         # m
    drop_mode: prior             # release in a pose of the drop prior (random: any orientation)
/**/voa_helper:
  ros__parameters:
    mover: simulated
    place_service: voa/sim/place_sensor
    move_timeout: 10.0
    observation_timeout: 10.0
/**/voa_actor:
  ros__parameters:
    execution: ur                # the real URScript/RTDE driver, against the simulated controller
    robot_host: 127.0.0.1
    script_port: 30002
    rtde_port: 30004
    dashboard_port: 29999
    gripper_host: 127.0.0.1
    gripper_port: 41414
    decision_timeout: 15.0
    assistance_timeout: 30.0
