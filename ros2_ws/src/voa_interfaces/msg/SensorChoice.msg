# The helper's decision: VOA of every candidate sensor configuration and the one it takes.

std_msgs/Header header           # frame_id: "world"
string episode_id
string object_id
string sensor_type               # "lidar" or "depth"
string update_function           # similarity of the actor's update, e.g. "lidar_exp_norm"
int32 config_index               # chosen configuration index in the artifact; -1: no assistance, or a searched view (searched true)
geometry_msgs/Pose sensor_pose   # chosen sensor pose in world (laser or camera optical frame), the searched pose itself when searched
float64[] voa                    # (|X|,) VOA of every configuration, grasp-success probability
float64 expected_score_without_help  # expected grasp success of the no-help grasp, in [0, 1]
float64 expected_score_with_help     # expected grasp success after the chosen observation
float64 sensing_cost             # cost the best VOA had to exceed, grasp-success units
bool assist                      # true: the helper senses from config_index and sends it
float64 decision_time            # s spent computing the VOA of all configurations
float64[] voa_stderr             # (|X|,) standard error of voa; 0: exact (helper_model "shared")
float64[] costs                  # (|X|,) cost of an observation from each configuration now
string helper_model              # "shared" (actor's belief, noise-free O_hat) or "own"
bool sequential                  # true: the helper decides again after each observation; the actor grasps after its final word (assist false) or decision_timeout
int32 observations_taken         # observations the helper delivered in this episode before this decision
string reason                    # "assist", "no_gain", "budget_spent", "wrong object", "no_actor_belief", ...
string sensor_search             # "fixed" (the artifact's configurations) or "continuous" (the helper searches the poses it can reach, issue #23)
bool searched                    # true: sensor_pose is a searched view outside the fixed set (config_index -1, assist true)
float64[] sensor_joints          # the camera arm's joints (rad) that put the camera at sensor_pose (a searched depth view); empty otherwise
float64 chosen_voa               # VOA of the chosen view (voa[config_index] for a fixed one, the searched VOA when searched)
int32 best_fixed_index           # the best fixed configuration on the same belief (the search starts from it); -1: none
