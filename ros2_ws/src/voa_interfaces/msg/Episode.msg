# One grasping episode: the object is dropped near drop_point and the actor must grasp it.
# Published in the lab by the operator's `voa lab episode` (docs/lab.md; fresh id
# <object>-lab-<UTC time>, the spec's drop point), in simulation by the demo or the tests; the
# helper and the actor start an episode on it.

std_msgs/Header header           # stamp: episode start; frame_id: "world" (table surface, z up)
string episode_id                # unique id of the episode, e.g. "mug-0003"
string object_id                 # object model id of the artifact, e.g. "mug"
geometry_msgs/Point drop_point   # m, world frame; the table surface is z = 0
float64 drop_height              # m above the table surface
uint32 seed                      # seed of a simulated drop (0 in the lab)
