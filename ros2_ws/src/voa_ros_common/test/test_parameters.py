"""``voa_ros_common.parameters``: the table's own checks (plain), and declaring it on a node whose
overrides come from a parameter file (``ros``: an in-process node in a private context)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from voa_ros_common.parameters import (
    ParameterError,
    ParameterSpec,
    Range,
    above,
    at_least,
    between,
    check_table,
    closest_name,
    declare_parameters,
    markdown_table,
)

#: A small table with one parameter of each feature.
TABLE = (
    ParameterSpec("joint_speed", float, 0.5, "rad/s", above(0.0), "movej speed"),
    ParameterSpec("tool_speed", float, 0.1, "m/s", above(0.0), "movel speed"),
    ParameterSpec("execution", str, "dry_run", choices=("dry_run", "ur")),
    ParameterSpec("port", int, 30002, "", between(1, 65535), "a port"),
    ParameterSpec("base", list[float], (0.0, -0.45, 0.0, 1.57), "m, rad", length=4),
    ParameterSpec("offset", list[float], (), "m", description="[] = derived"),
    ParameterSpec("cost", float, 0.0, "", Range(), "a cost"),
    ParameterSpec("cost_base", float, 0.0, "", Range(), "defaults to cost", default_from="cost"),
    ParameterSpec("safety.max_joint_speed", float, 1.0, "rad/s", description="cap"),
)


# -- the table (no ROS) ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("rng", "inside", "outside", "text"),
    [
        (above(0.0), [1e-9, 5.0], [0.0, -1.0, math.inf, math.nan], "(0.0, inf)"),
        (at_least(0.0), [0.0, 2.0], [-1e-9, math.inf], "[0.0, inf)"),
        (between(1, 3), [1, 2, 3], [0, 4], "[1, 3]"),
        (Range(), [-1e9, 0.0, 1e9], [math.nan, -math.inf], "(-inf, inf)"),
    ],
)
def test_a_range_holds_its_inside_and_reads_as_an_interval(rng, inside, outside, text) -> None:
    assert all(rng.contains(v) for v in inside)
    assert not any(rng.contains(v) for v in outside)
    assert str(rng) == text


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"type": float, "default": 0.0, "range": above(0.0)}, "the default must be in"),
        ({"type": float, "default": "0.5"}, "is a str, expected float"),
        ({"type": int, "default": True}, "is a bool, expected int"),
        ({"type": str, "default": "x", "choices": ("a", "b")}, "must be one of a, b"),
        ({"type": list[float], "default": [0.0], "length": 2}, "must have 2 elements"),
        ({"type": dict, "default": {}}, "is not one of"),
        ({"type": str, "default": "", "range": above(0.0)}, "a range needs a number type"),
    ],
)
def test_a_spec_refuses_a_default_it_would_refuse_and_bad_types(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        ParameterSpec("p", **kwargs)


def test_values_are_coerced_to_the_table_type_and_refused_otherwise() -> None:
    speed, base = TABLE[0], TABLE[4]
    assert speed.coerce(1) == 1.0 and isinstance(speed.coerce(1), float)  # YAML's 1 for 1.0
    assert base.coerce([0, 1, 2, 3]) == [0.0, 1.0, 2.0, 3.0]
    for bad in (True, "fast", [0.5]):
        with pytest.raises(ParameterError, match="parameter joint_speed"):
            speed.coerce(bad)
    assert base.problem([0.0, 1.0]) == "must have 4 elements, got 2: [0.0, 1.0]"
    assert speed.problem(0.0) == "must be in (0.0, inf), got 0.0 rad/s"


def test_a_table_with_a_repeated_name_or_a_bad_default_source_is_refused() -> None:
    check_table(TABLE)
    with pytest.raises(ValueError, match="declared twice"):
        check_table((TABLE[0], TABLE[0]))
    with pytest.raises(ValueError, match="default_from 'cost'"):
        check_table((TABLE[7],))  # its source comes later or not at all


def test_the_closest_declared_name_is_suggested() -> None:
    declared = [spec.name for spec in TABLE]
    assert closest_name("joint_sped", declared) == "joint_speed"
    assert closest_name("safety.max_joint_sped", declared) == "safety.max_joint_speed"
    assert closest_name("zzz", declared) is None


def test_the_markdown_table_has_one_row_per_spec_and_escapes_pipes() -> None:
    text = markdown_table(TABLE)
    lines = text.splitlines()
    assert lines[0] == "| name | type | default | unit | range | description |"
    assert len(lines) == 2 + len(TABLE)
    assert "| `joint_speed` | float | `0.5` | rad/s | (0.0, inf) | movej speed |" in lines
    assert "| `execution` | str | `dry_run` | - | dry_run \\| ur |  |" in lines
    assert "| `cost_base` | float | = `cost` | - | (-inf, inf) | defaults to cost |" in lines
    assert "| `offset` | float[] | `[]` | m | - | [] = derived |" in lines


# -- on a node ---------------------------------------------------------------------------------
@pytest.fixture
def node_with_file(tmp_path: Path) -> Iterator[Any]:
    """``make(params)``: an rclpy node ``probe`` in a private context initialised with
    ``--params-file`` holding ``/**/probe: ros__parameters: params``."""
    import rclpy
    from rclpy.node import Node

    made: list[tuple[Any, Any]] = []

    def make(params: dict[str, Any], *extra_args: str) -> Any:
        path = tmp_path / f"params_{len(made)}.yaml"
        path.write_text(yaml.safe_dump({"/**/probe": {"ros__parameters": params}}))
        ctx = rclpy.Context()
        rclpy.init(
            args=["probe", "--ros-args", "--params-file", str(path), *extra_args], context=ctx
        )
        node = Node("probe", context=ctx)
        made.append((node, ctx))
        return node

    yield make
    for node, ctx in made:
        node.destroy_node()
        ctx.try_shutdown()


@pytest.mark.ros
def test_a_mistyped_key_in_a_params_file_is_refused_naming_the_closest_name(node_with_file):
    node = node_with_file({"joint_sped": 0.2, "safety": {"max_joint_sped": 0.5}})
    with pytest.raises(ParameterError) as err:
        declare_parameters(node, TABLE)
    text = str(err.value)
    assert "unknown parameter 'joint_sped' (did you mean 'joint_speed'?)" in text
    assert "unknown parameter 'safety.max_joint_sped' (did you mean " in text
    assert "'safety.max_joint_speed'" in text
    assert not node.has_parameter("joint_speed")  # nothing declared on a refused start


@pytest.mark.ros
def test_values_from_the_file_are_typed_and_defaults_fill_the_rest(node_with_file) -> None:
    from rclpy.parameter import Parameter

    node = node_with_file(
        {"joint_speed": 1, "execution": "ur", "cost": 0.25, "safety": {"max_joint_speed": 0.8}},
        "-p",
        "use_sim_time:=false",  # rclpy's own parameter: accepted
    )
    values = declare_parameters(node, TABLE)
    assert values["joint_speed"] == 1.0 and isinstance(values["joint_speed"], float)
    assert values["execution"] == "ur" and values["tool_speed"] == 0.1
    assert values["cost_base"] == 0.25  # default_from: the value of cost
    assert values["safety.max_joint_speed"] == 0.8
    assert values["base"] == [0.0, -0.45, 0.0, 1.57]
    assert node.get_parameter("joint_speed").value == 1.0
    assert node.get_parameter("offset").type_ == Parameter.Type.DOUBLE_ARRAY  # not a byte array
    assert list(node.get_parameter("offset").value) == []
    described = node.describe_parameter("joint_speed")
    assert described.description == "movej speed [rad/s]"
    assert described.additional_constraints == "(0.0, inf)"


@pytest.mark.ros
def test_every_bad_value_is_named_in_one_refusal(node_with_file) -> None:
    node = node_with_file({"tool_speed": 0.0, "execution": "fast", "port": "x", "base": [0.0, 1.0]})
    with pytest.raises(ParameterError) as err:
        declare_parameters(node, TABLE)
    text = str(err.value)
    assert "parameter tool_speed must be in (0.0, inf), got 0.0 m/s" in text
    assert "parameter execution must be one of dry_run, ur, got 'fast'" in text
    assert "parameter port: value 'x' is a str, expected int" in text
    assert "parameter base must have 4 elements, got 2" in text
