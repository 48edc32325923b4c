# mug observed by the helper's lidar. Artifact: voa prepare voa_core/specs/mug_lidar.yaml.
# The update function must be one the artifact precomputed (voa show DIR lists them).
/**/voa_helper:
  ros__parameters:
    update_function: lidar_exp_norm
    sensing_cost: 0.0          # grasp-success probability the best VOA must exceed
/**/voa_actor:
  ros__parameters:
    update_function: lidar_exp_norm     # the actor's belief update (the helper computes VOA with it)
