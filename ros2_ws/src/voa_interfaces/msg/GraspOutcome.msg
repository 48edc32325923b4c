# What the actor did and what came of it.

std_msgs/Header header           # stamp: end of the grasp attempt; frame_id: "world"
string episode_id
string object_id
int32 grasp_index                # index into the artifact's grasp set; -1 if none was chosen
float64 expected_score           # expected grasp success of that grasp under the used belief
bool assisted                    # the belief included the helper's observation
int32 config_index               # configuration of that observation; -1 if none
bool executed                    # true once any arm program or gripper command was sent
                                 # (something may have moved); false in dry-run and when
                                 # refused before anything was sent
bool success                     # object lifted and held (measured); false if not executed
string reason                    # "" on success, else e.g. "protective_stop", "no_grip_detected"
string failed_step               # "" on success; else "plan", "connect" or the grasp step:
                                 # open, pre_grasp, approach, close, lift, retreat
string[] steps_completed         # grasp steps carried out: those before a driver failure;
                                 # all six when the sequence ran through (on success, and
                                 # after a grip that caught nothing: failed_step "close")
int32 commands_sent              # arm programs + gripper commands sent; -1 = unknown
float64[] belief                 # (|P|,) the belief the grasp was chosen on
