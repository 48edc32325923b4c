"""``docs/parameters.md``: every node's parameter table, generated from the node's own table.

Each node module holds ``PARAMETERS`` (a tuple of
:class:`voa_ros_common.parameters.ParameterSpec`), the one source of its declarations, range
checks and documentation; :func:`parameters_markdown` renders them all, and
:func:`update_document` replaces the text between :data:`BEGIN` and :data:`END` of the docs page
(``scripts/param_docs.py`` writes it, ``tests/test_parameter_docs.py`` keeps it equal).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass

from voa_core import names
from voa_ros_common.parameters import ParameterSpec, check_table, markdown_table

__all__ = [
    "BEGIN",
    "END",
    "NODES",
    "NodeTable",
    "parameters_markdown",
    "update_document",
]

BEGIN = "<!-- parameters:begin (scripts/param_docs.py) -->"
END = "<!-- parameters:end -->"


@dataclass(frozen=True)
class NodeTable:
    """A node whose parameters the docs list: its name, the module holding ``PARAMETERS``,
    the console script and one line about it."""

    node: str
    module: str
    executable: str
    about: str

    def table(self) -> Sequence[ParameterSpec]:
        """The module's ``PARAMETERS`` (imports the module)."""
        specs = importlib.import_module(self.module).PARAMETERS
        check_table(specs)
        return tuple(specs)


#: Every node of the workspace that declares parameters, in the order of the docs.
NODES: tuple[NodeTable, ...] = (
    NodeTable(
        names.ACTOR_NODE,
        "voa_actor.actor_node",
        "voa_actor actor",
        "belief, grasp choice and execution",
    ),
    NodeTable(
        names.HELPER_NODE,
        "voa_helper.helper_node",
        "voa_helper helper",
        "VOA planner, sensor mover, assistance",
    ),
    NodeTable(
        names.LDS01_NODE,
        "voa_helper.lds01_node",
        "voa_helper lds01_driver",
        "the LDS-01 lidar (lab)",
    ),
    NodeTable(
        names.DEPTH_CAMERA_NODE,
        "voa_helper.depth_camera_node",
        "voa_helper depth_camera",
        "the depth stream (lab)",
    ),
    NodeTable(
        names.RECORDER_NODE,
        "voa_recording.recorder_node",
        "voa_recording recorder",
        "bag recorder",
    ),
    NodeTable(names.PLAYER_NODE, "voa_recording.player_node", "voa_recording player", "bag player"),
    NodeTable(
        names.SIM_WORLD_NODE,
        "voa_sim_bridge.sim_world_node",
        "voa_sim_bridge sim_world",
        "the MuJoCo twin (simulation)",
    ),
    NodeTable(
        names.PREDICTED_SENSOR_NODE,
        "voa_sim_bridge.predicted_sensor_node",
        "voa_sim_bridge predicted_sensor",
        "artifact-backed sensor stand-in (tests)",
    ),
)


def parameters_markdown(nodes: Sequence[NodeTable] = NODES) -> str:
    """The generated part of the docs page: one section and table per node."""
    parts = []
    for entry in nodes:
        parts.append(
            f"### `{entry.node}` ({entry.about})\n\n"
            f"`ros2 run {entry.executable}`, module `{entry.module}`, parameter-file section "
            f"`/**/{entry.node}`.\n\n{markdown_table(entry.table())}"
        )
    return "\n".join(parts)


def update_document(text: str, generated: str) -> str:
    """``text`` with the part between :data:`BEGIN` and :data:`END` replaced by ``generated``.

    Raises
    ------
    ValueError
        The markers are missing or out of order.
    """
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"the document has no {BEGIN} ... {END} markers")
    return f"{text[: start + len(BEGIN)]}\n{generated}{text[end:]}"
