# spray_flask / depth in simulation: the simulator mounts the artifact's gripper, here the
# Robotiq 2F-85 (MuJoCo Menagerie). The actor's TCP must be that gripper's TCP in tool0 (UR pose
# vector: x, y, z in m, rotation vector in rad); tests/test_launch_static.py checks it against
# the simulator's own tcp_offset, so this literal cannot drift from the simulated gripper.
/**/voa_actor:
  ros__parameters:
    tcp_offset: [0.0, 0.0, 0.1558, 0.0, 0.0, -1.5707963267948966]
