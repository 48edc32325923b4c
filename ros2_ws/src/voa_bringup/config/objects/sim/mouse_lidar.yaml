# mouse / lidar in simulation: the simulator mounts the artifact's gripper, here the
# parametric 2FG7 (onrobot_2fg7). The actor's TCP must be that gripper's TCP in tool0 (UR pose
# vector: x, y, z in m, rotation vector in rad); tests/test_launch_static.py checks it against
# the simulator's own tcp_offset, so this literal cannot drift from the simulated gripper.
/**/voa_actor:
  ros__parameters:
    tcp_offset: [0.0, 0.0, 0.08, 0.0, 0.0, 0.0]
