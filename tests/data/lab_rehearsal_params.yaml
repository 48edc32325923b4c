# lab.launch.py params_file:= of the lab rehearsal (tests/test_lab_rehearsal.py): the UR5e is
# the simulated controller on loopback, whose clock falls behind on a loaded machine (sim.yaml
# sets the same); everything else is the lab's own configuration.
/**/voa_actor:
  ros__parameters:
    rtde_clock_drift: 1.0
