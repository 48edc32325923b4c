"""Named joint configurations and mounting of the lab's UR5e arms (one definition each).

The actor arm (the one that grasps) stands at :data:`DEFAULT_ACTOR_BASE_IN_WORLD` in the lab and
in the simulation; the planner, the grasp reachability filter, the simulated world and the
simulated controller take their defaults from here. The helper's camera arm has no default
placement: a depth spec states it (``sensor.arm.base_xyz`` / ``base_yaw``).

Joint vectors are (shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3) in radians;
placements are (x, y, z, yaw) of the arm's ``base`` frame in ``world`` (m, rad about world z).
"""

from __future__ import annotations

import math

__all__ = [
    "DEFAULT_ACTOR_BASE_IN_WORLD",
    "MENAGERIE_UR5E_HOME_Q",
    "UR5E_HOME_Q",
]

#: The arm's start and retreat configuration (rad): elbow up, tool pointing down. The value the
#: lab programs use (``movej([0, -1.5708, 1.5708, -1.5708, -1.5708, 0])``); the IK seed of the
#: grasp planner, so grasps are solved on this configuration's branch.
UR5E_HOME_Q: tuple[float, float, float, float, float, float] = (
    0.0,
    -1.5708,
    1.5708,
    -1.5708,
    -1.5708,
    0.0,
)

#: The ``home`` keyframe of the MuJoCo Menagerie UR5e model (rad): :data:`UR5E_HOME_Q` with the
#: shoulder turned by -pi/2. A freshly built simulated world starts here (the scene rebuilds
#: the keyframe it drops when it assembles the arm), and so does a simulated arm given no start
#: joints; the simulation node starts its arm at its ``home_q`` (default :data:`UR5E_HOME_Q`).
MENAGERIE_UR5E_HOME_Q: tuple[float, float, float, float, float, float] = (
    -1.5708,
    -1.5708,
    1.5708,
    -1.5708,
    -1.5708,
    0.0,
)

#: The actor arm's ``base`` in ``world``: (x, y, z) m and yaw rad: 0.45 m on the -y side of the
#: world origin, turned so that its x axis points along world +y. The drop point is not the
#: origin: every shipped spec drops at ``drop_point`` (0.5, 0), 0.67 m from this base (the lab
#: sets its measured base in ``lab.yaml``; ``scripts/lab_cell_figure.py`` draws both, #26).
DEFAULT_ACTOR_BASE_IN_WORLD: tuple[float, float, float, float] = (0.0, -0.45, 0.0, math.pi / 2)
