# endstop_holder observed by the helper's lidar. Artifact: voa prepare voa_core/specs/endstop_holder_lidar.yaml.
# update_function: auto, or a name the artifact holds (voa show DIR lists them; tau1-tau6 stay selectable).
/**/voa_helper:
  ros__parameters:
    update_function: auto          # the calibrated likelihood if the artifact holds one (voa calibrate), else lidar_exp_norm
    sensing_cost: 0.0          # grasp-success probability the best VOA must exceed
/**/voa_actor:
  ros__parameters:
    update_function: auto          # the calibrated likelihood if the artifact holds one (voa calibrate), else lidar_exp_norm
