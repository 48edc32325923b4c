"""MuJoCo world and loopback stand-ins for the lab hardware (VOA-Grasp)."""

#: Observation sources of ``voa collect`` (:func:`voa_sim_bridge.collect.make_observer`); here,
#: not in the collect module, so that the command line lists them without importing MuJoCo.
OBSERVATION_BACKENDS = ("mujoco", "predicted")

#: The simulated object's mass (kg) and the simulator node's release height (m) when none is
#: given; here for the same reason, so that the closed-loop trials default to the node's
#: values without importing MuJoCo.
DEFAULT_OBJECT_MASS_KG = 0.15
DEFAULT_DROP_HEIGHT_M = 0.1

#: Names of the twin's imperfection profiles (:data:`voa_sim_bridge.twin_imperfections.PROFILES`,
#: tested equal); here so that command lines list them without importing the module.
TWIN_PROFILE_NAMES = ("ideal", "lab", "datasheet")
