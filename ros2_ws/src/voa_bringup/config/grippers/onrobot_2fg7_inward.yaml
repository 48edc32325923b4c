# The lab's OnRobot 2FG7 with its fingers mounted INWARD (external grip 1-39 mm): the TCP of the
# actor (UR pose vector in tool0: x, y, z in m, rotation vector in rad), the centre between the
# fingertips. lab.launch.py takes this file when the artifact was built for onrobot_2fg7_inward
# (marker, endstop_holder, and the lab specs mug_*_2fg7). The one source of the lab TCP of this
# mounting: the driver's set_tcp, the grasp planning and the safety box all use it.
# 0.175 m: flange to fingertip centre as documented for the lab arm (docs/lab.md, "TCP"); it is
# NOT the simulated parametric 2FG7's 0.08 m (config/objects/sim/*) nor the 0.16 m the specs'
# reachability filter assumes. Measure it on the lab arm (pendant TCP wizard) and write it here.
/**/voa_actor:
  ros__parameters:
    tcp_offset: [0.0, 0.0, 0.175, 0.0, 0.0, 0.0]
