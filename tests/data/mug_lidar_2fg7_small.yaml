# Small mug + lidar model with the lab gripper (2FG7, fingers inward) for the lab rehearsal
# (tests/test_lab_rehearsal.py, |P| = 64, |X| = 8).
# Schema: voa_core/spec.py. Lengths m, angles rad, world = table surface (z up).
object:
  builtin: mug
table_z: 0.0
drop_point: [0.5, 0.0]
stable_poses:
  min_probability: 0.01   # drop categories rarer than 1 % (renormalised)
gripper:
  name: onrobot_2fg7_inward   # the lab 2FG7, fingers inward (1-39 mm): the mug's rim wall
pose_set:
  mode: sampled
  n: 64
  seed: 0
  kappa: 0.001            # the authors' value: almost uniform yaw
  cov_xy: 1.0e-4          # m^2 (1 cm std per axis): a low drop
grasps:
  mode: generated
  at: pose_set            # antipodal grasps for the object at the first poses of the set
  n_poses: 8
  per_pose: 1
  seed: 0
  pre_grasp_margin: 0.005
grasp_scores:
  provider: analytic
  params: {sigma_xy: 0.01, n_samples: 16, seed: 0, pre_grasp_margin: 0.005}
sensor:
  type: lidar
  ring: {distance: 0.4, height: 0.03, n: 8}   # facing the drop point
similarity:
  - lidar_equivalence
  - lidar_exp_norm
  - lidar_gaussian
