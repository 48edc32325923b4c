# Ground truth of a drop: the simulator's, or in the lab the operator's label of where the
# object lay (`voa lab label`, docs/lab.md), on the same topic voa/sim/true_pose, so that
# `voa evaluate` pairs it with the episode's observations either way.

std_msgs/Header header           # frame_id: "world"
string episode_id
string object_id
int32 category                   # stable-pose category index of the object model
float64 yaw                      # rad about the table normal
float64 x                        # m, world
float64 y                        # m, world
geometry_msgs/Pose pose          # full object pose in world (object mesh frame)
int32 nearest_pose_index         # closest pose of the artifact's pose set; -1 if none
