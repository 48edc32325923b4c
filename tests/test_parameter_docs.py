"""docs/parameters.md equals the tables generated from the nodes' own ``PARAMETERS``, every node
that declares parameters declares them from its table, and every row is documented (no ROS
node started: the tables are module data)."""

from __future__ import annotations

import ast
from pathlib import Path

from voa_bringup.parameter_docs import NODES, parameters_markdown, update_document

ROOT = Path(__file__).resolve().parents[1]
PARAMETERS_MD = ROOT / "docs" / "parameters.md"
SRC = ROOT / "ros2_ws" / "src"
#: The one module that calls rclpy's declare_parameter(s) for the nodes.
DECLARING_MODULE = SRC / "voa_ros_common" / "voa_ros_common" / "parameters.py"


def test_the_parameters_page_equals_the_generated_tables() -> None:
    text = PARAMETERS_MD.read_text()
    assert update_document(text, parameters_markdown()) == text, (
        "docs/parameters.md differs from the nodes' tables: run python scripts/param_docs.py"
    )


def test_every_parameter_has_a_description_and_a_unit_where_it_is_a_quantity() -> None:
    for entry in NODES:
        for spec in entry.table():
            assert spec.description, f"{entry.node}: {spec.name} has no description"
            if (
                spec.range is not None
                and spec.type is float
                and spec.name.endswith(
                    ("_timeout", "_time", "_speed", "_std", "_height", "_radius")
                )
            ):
                assert spec.unit, f"{entry.node}: {spec.name} has no unit"


def test_no_node_declares_a_parameter_outside_its_table() -> None:
    """Every call of rclpy's ``declare_parameter`` / ``declare_parameters`` in the node
    packages is in ``voa_ros_common.parameters``; each node module in the docs has a table."""
    offenders, with_table = [], set()
    for path in sorted(SRC.glob("*/*/**/*.py")):
        if path == DECLARING_MODULE or "test" in path.relative_to(SRC).parts:
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in (
                "declare_parameter",
                "declare_parameters",
            ):
                offenders.append(f"{path.relative_to(SRC)}:{node.lineno}")
        for stmt in tree.body:
            target = getattr(stmt, "target", None)  # PARAMETERS: tuple[...] = (...)
            if isinstance(target, ast.Name) and target.id == "PARAMETERS":
                with_table.add(".".join(path.relative_to(SRC).with_suffix("").parts[1:]))
    assert not offenders, f"parameters declared outside a table: {offenders}"
    assert with_table == {entry.module for entry in NODES}, "a table missing from the docs"
    for entry in NODES:
        assert entry.table(), f"{entry.module} has an empty PARAMETERS"
