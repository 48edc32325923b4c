# The lab's OnRobot 2FG7 with its fingers mounted OUTWARD (external grip 35-73 mm): the TCP of
# the actor (UR pose vector in tool0: x, y, z in m, rotation vector in rad), the centre between
# the fingertips. lab.launch.py takes this file when the artifact was built for onrobot_2fg7
# (mouse, and the lab specs spray_flask_*_2fg7). Turning the fingers round changes the width
# range, not the fingertip height: the same 0.175 m as the inward mounting until measured
# (docs/lab.md, "TCP"). Measure it on the lab arm (pendant TCP wizard) and write it here.
/**/voa_actor:
  ros__parameters:
    tcp_offset: [0.0, 0.0, 0.175, 0.0, 0.0, 0.0]
