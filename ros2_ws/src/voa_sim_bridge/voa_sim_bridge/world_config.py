"""What goes into the MuJoCo scene (:class:`WorldConfig`), read by the builder and the world."""

from __future__ import annotations

from dataclasses import dataclass, field

from voa_core.depth_image import CameraIntrinsics
from voa_core.ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD
from voa_sim_bridge.grippers import GripperKind, TwoFG7Params
from voa_sim_bridge.scene_object import ObjectSpec

__all__ = ["SIM_DEPTH_CAMERA", "WorldConfig"]


#: The simulated depth camera's default intrinsics: the RealSense depth stream of the authors'
#: code scaled to 640 x 480.
SIM_DEPTH_CAMERA = CameraIntrinsics(width=640, height=480, fx=450.7, fy=450.7, cx=319.5, cy=239.5)


@dataclass
class WorldConfig:
    """What goes into the scene.

    Parameters
    ----------
    obj : ObjectSpec or None
        The free-jointed object (body ``object``).
    arm : bool
        Add the Menagerie UR5e at ``arm_base`` (x, y, z m, yaw rad in ``world``).
    gripper : {"2f85", "2fg7"} or None
        Gripper at the arm's ``attachment_site`` (or on the floating mocap body).
    floating_gripper : bool
        Put the gripper on a mocap body ``gripper_mocap`` instead of the arm (grasp trials).
    camera : CameraIntrinsics or None
        Add the depth camera (mocap body ``depth_camera``).
    lidar : bool
        Add the helper lidar (mocap body ``lidar``).
    """

    obj: ObjectSpec | None = None
    arm: bool = True
    arm_base: tuple[float, float, float, float] = DEFAULT_ACTOR_BASE_IN_WORLD
    gripper: GripperKind | None = "2fg7"
    floating_gripper: bool = False
    twofg7: TwoFG7Params = field(default_factory=TwoFG7Params)
    camera: CameraIntrinsics | None = SIM_DEPTH_CAMERA
    lidar: bool = True
    table_size: tuple[float, float, float] = (1.4, 1.4, 0.05)
    timestep: float = 0.002
    #: Put the UR5e's link offsets on UR's DH values (:func:`voa_sim_bridge.scene.match_ur5e_dh`).
    exact_dh: bool = True
    #: near / far clip planes of the renderer (m).
    clip: tuple[float, float] = (0.02, 10.0)

    def __post_init__(self) -> None:
        if self.gripper not in (None, "2f85", "2fg7"):
            raise ValueError(f"unknown gripper {self.gripper!r}")
        if self.floating_gripper and self.gripper is None:
            raise ValueError("floating_gripper needs a gripper")
        if not self.timestep > 0:
            raise ValueError("timestep must be positive")
