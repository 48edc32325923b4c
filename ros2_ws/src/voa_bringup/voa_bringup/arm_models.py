"""The UR5e models of a cell for robot_state_publisher and RViz (plain Python, no launch import).

One :class:`ArmModel` per arm: the actor arm (links as ur_description names them) and, with a
depth artifact whose spec has a camera arm (``sensor.arm``), the helper's camera arm (links
and joints prefixed :data:`voa_ros_common.tf.CAMERA_ARM_PREFIX`, as its ``joint_states`` are).
The launch files start one robot_state_publisher per model with ``urdf/voa_ur5e.urdf.xacro``
and :meth:`ArmModel.xacro_args`, its ``robot_description`` remapped to the model's
:attr:`~ArmModel.description_topic` (the two publishers must not share one topic), and
``voa.rviz`` has one RobotModel display per topic.

Each model hangs from ``world`` at the pose the nodes publish on ``tf_static`` for that arm's
``base_link`` (the actor: ``base_in_world`` of its parameters; the helper: the spec's
``sensor.arm.base_xyz`` / ``base_yaw``), so the model and the nodes' frames agree.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from voa_bringup.params import ParameterFileError, node_parameters
from voa_core import names
from voa_core.ur5e_constants import DEFAULT_ACTOR_BASE_IN_WORLD
from voa_ros_common.tf import CAMERA_ARM_PREFIX

__all__ = [
    "ACTOR_ARM",
    "CAMERA_ARM",
    "ArmModel",
    "artifact_camera_arm",
    "lab_arm_models",
]

ACTOR_ARM = "actor_arm"
CAMERA_ARM = "camera_arm"


@dataclass(frozen=True)
class ArmModel:
    """One arm's model: its name, frame prefix and controller ``base`` pose in world.

    Attributes
    ----------
    name : str
        ``actor_arm`` or ``camera_arm`` (the URDF's robot name).
    tf_prefix : str
        Prefix of every link and joint ('' or ``camera_arm_``).
    base_in_world : (4,) tuple of float
        x, y, z (m) and yaw about world z (rad) of the arm's controller ``base`` frame.
    description_topic : str
        Relative topic of its ``robot_description``.
    """

    name: str
    tf_prefix: str
    base_in_world: tuple[float, float, float, float]
    description_topic: str

    @property
    def node_name(self) -> str:
        """Name of its robot_state_publisher node."""
        return f"{self.name}_state_publisher"

    def xacro_args(self) -> list[str]:
        """``name:=... tf_prefix:=... xyz:=... rpy:=...`` for ``voa_ur5e.urdf.xacro``:
        ``base_link`` is the controller ``base`` turned by pi about z (ur_description)."""
        x, y, z, yaw = self.base_in_world
        return [
            f"name:={self.name}",
            f"tf_prefix:={self.tf_prefix}",
            f"xyz:={x!r} {y!r} {z!r}",
            f"rpy:=0 0 {yaw + math.pi!r}",
        ]

    def xacro_command(self, xacro_file: str | Path) -> str:
        """The shell command that prints its URDF (launch's ``Command`` substitution)."""
        return shlex.join(["xacro", str(xacro_file), *self.xacro_args()])


def _pose(values: Sequence[Any], what: str) -> tuple[float, float, float, float]:
    try:
        x, y, z, yaw = (float(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise ParameterFileError(f"{what} must be x, y, z, yaw, got {values!r}") from exc
    return x, y, z, yaw


def artifact_camera_arm(artifact_dir: str | Path) -> tuple[float, float, float, float] | None:
    """The camera arm's ``base`` in world (x, y, z, yaw) of a depth artifact's spec
    (``sensor.arm.base_xyz`` / ``base_yaw``, as the helper publishes it), None without one."""
    meta_path = Path(artifact_dir).expanduser() / "model.yaml"
    try:
        meta = yaml.safe_load(meta_path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterFileError(f"{meta_path}: unreadable ({exc})") from exc
    spec = meta.get("spec") if isinstance(meta, Mapping) else None
    sensor = (spec or {}).get("sensor") or {}
    arm = sensor.get("arm")
    if sensor.get("type") != "depth" or not isinstance(arm, Mapping):
        return None
    if "base_xyz" not in arm or "base_yaw" not in arm:
        raise ParameterFileError(f"{meta_path}: sensor.arm has no base_xyz / base_yaw")
    return _pose([*arm["base_xyz"], arm["base_yaw"]], f"{meta_path}: sensor.arm base")


def lab_arm_models(
    files: Sequence[str | Path], camera_arm_base: tuple[float, float, float, float] | None
) -> list[ArmModel]:
    """The cell's arm models: the actor arm at the ``base_in_world`` that ``files`` give the
    actor (else its default), and the camera arm at ``camera_arm_base`` when there is one
    (:func:`artifact_camera_arm`)."""
    actor_base = node_parameters(list(files), names.ACTOR_NODE).get(
        "base_in_world", DEFAULT_ACTOR_BASE_IN_WORLD
    )
    models = [
        ArmModel(
            ACTOR_ARM,
            "",
            _pose(actor_base, "base_in_world"),
            names.ACTOR_ARM_DESCRIPTION_TOPIC,
        )
    ]
    if camera_arm_base is not None:
        models.append(
            ArmModel(
                CAMERA_ARM,
                CAMERA_ARM_PREFIX,
                camera_arm_base,
                names.CAMERA_ARM_DESCRIPTION_TOPIC,
            )
        )
    return models
