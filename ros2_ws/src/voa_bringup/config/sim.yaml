# Simulation: MuJoCo stand-ins on loopback behind the lab's topics and wire protocols.
/**/voa_sim_world:
  ros__parameters:
    controller_host: 127.0.0.1   # the simulated UR controller and 2FG7 bind loopback only
    script_port: 30002
    rtde_port: 30004
    dashboard_port: 29999
    gripper_port: 41414
    lidar_rate: 5.0              # Hz, as the LDS-01 (300 rpm)
    lidar_noise_std: 0.0         # m, extra Gaussian range noise on top of the profile
    twin_profile: lab            # the twin's imperfections: lab (the paper's lab errors), ideal, datasheet
    drop_mode: prior             # release in a pose of the drop prior (random: any orientation)
/**/voa_helper:
  ros__parameters:
    mover: simulated
    place_service: voa/sim/place_sensor
    move_timeout: 10.0
    observation_timeout: 10.0
    # Issue #15; these defaults are the paper's decision: shared belief, noise-free O_hat, one
    # observation, the same cost (sensing_cost, or cost_base when set) for every configuration.
    helper_model: shared         # own: the helper's own belief and the noise model below
    range_noise_std: 0.0         # m, own model: lidar range noise
    beam_dropout: 0.0            # own model: probability that a beam is not measured (NaN)
    depth_noise_std: 0.0         # m, own model: depth noise
    n_samples: 32                # own model: Monte Carlo samples per configuration
    seed: 0                      # own model: seed (with the episode id and the step)
    cost_per_metre: 0.0          # cost per metre of sensor travel (success probability)
    cost_per_radian: 0.0         # cost per radian of sensor rotation
    max_observations: 1          # > 1: sequential, decide again after each observation
    belief_timeout: 10.0         # s, sequential: wait for the actor's updated belief
    travel_speed: 0.0            # m/s of the simulated mover (0: placed at once)
    turn_speed: 0.0              # rad/s of the simulated mover (0: turned at once)
/**/voa_actor:
  ros__parameters:
    execution: ur                # the real URScript/RTDE driver, against the simulated controller
    robot_host: 127.0.0.1
    script_port: 30002
    rtde_port: 30004
    dashboard_port: 29999
    gripper_host: 127.0.0.1
    gripper_port: 41414
    # The simulated controller's clock (its RTDE timestamp) falls behind when the machine is
    # loaded: state age is then judged by arrival after the drain, not by the controller clock.
    rtde_clock_drift: 1.0
    decision_timeout: 15.0
    assistance_timeout: 30.0
