"""Value of Assistance (VOA) for grasping: the ROS-free core library.

Maths: ``belief`` (Bayes), ``poses`` (pose sets, the drop prior), ``similarity`` (the update
functions tau1-tau6), ``voa`` (VOA, Algorithm 2, assistance choice), ``metrics`` (delta,
delta*, advantage, Table I measures). Geometry: ``ur5e_kinematics``, ``ur5e_constants`` (home
pose, actor base), ``transforms``. Sensor data: ``depth_image`` (REP 118 decoding,
downsampling, camera intrinsics), ``laser_scan``. Object models: ``objects``,
``stable_poses``, ``pose_sets``, ``grasps``, ``grasp_scores``, ``sensor_configs``; prediction:
``lidar_prediction``, ``depth_prediction``; the artifact: ``spec``, ``artifact``, ``plots``.
Recordings: ``bags``, ``dataset`` (the dataset bag format), ``evaluation``, ``report``. The
``voa`` command: ``cli`` and its ``cli_*`` subcommands (more come from other packages through
the ``voa_core.cli`` entry points: ``collect``, ``reproduce``, ``grasp-scores`` in
``voa_sim_bridge``).
"""

__version__ = "0.1.0"
