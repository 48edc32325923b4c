# marker observed by the helper's depth. Artifact: voa prepare voa_core/specs/marker_depth.yaml.
# The update function must be one the artifact precomputed (voa show DIR lists them).
/**/voa_helper:
  ros__parameters:
    update_function: depth_iou
    sensing_cost: 0.0          # grasp-success probability the best VOA must exceed
/**/voa_actor:
  ros__parameters:
    update_function: depth_iou     # the actor's belief update (the helper computes VOA with it)
