"""MuJoCo world and loopback stand-ins for the lab hardware (VOA-Grasp)."""

#: Observation sources of ``voa collect`` (:func:`voa_sim_bridge.collect.make_observer`); here,
#: not in the collect module, so that the command line lists them without importing MuJoCo.
OBSERVATION_BACKENDS = ("mujoco", "predicted")
