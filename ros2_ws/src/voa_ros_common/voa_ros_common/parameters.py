"""Node parameters as data: one typed table per node, declared, checked and documented from it.

Each node module holds a tuple of :class:`ParameterSpec` (name, type, default, unit, range,
description) and calls :func:`declare_parameters` first in its ``__init__``, before anything with
side effects (loading the artifact, connecting, threads)::

    PARAMETERS = (
        ParameterSpec("joint_speed", float, 0.5, "rad/s", above(0.0), "movej speed"),
        ParameterSpec("execution", str, "dry_run", choices=("dry_run", "ur", "ur_rtde")),
    )
    values = declare_parameters(self, PARAMETERS)      # {"joint_speed": 0.5, ...}

:func:`declare_parameters`

1. refuses every key of the node's parameter overrides (``--params-file`` sections matching
   the node, ``-p name:=value``, the constructor's ``parameter_overrides``) that neither the
   table nor rclpy itself (``use_sim_time``, ...) declares, naming the key and the closest
   declared name (``difflib``): rclpy applies overrides only to declared names, so a mistyped
   key (``joint_sped``) would otherwise leave the default in force without a word;
2. takes each value from the overrides or the default, checks its type (an integer is accepted
   for a float, as YAML writes ``1`` for ``1.0``), range, choices and length, and reports every
   failure at once;
3. declares the parameters with those values (the descriptor carries the description, unit
   and range; ``ros2 param describe`` shows them).

Any failure raises :class:`ParameterError` (a ``ValueError``); ``run_node`` turns it into
``<node> cannot start: <message>`` and exit code 1.

Where the overrides come from: rclpy (Jazzy) has no public accessor for a node's overrides.
``Node._parameter_overrides`` is the mapping rclpy's own ``declare_parameter`` reads them from,
filled by rcl, which matches the parameter files' sections against the node's full name
(``/**/<node>`` wildcards included), plus the constructor's ``parameter_overrides``; comparing
it with the table therefore finds exactly the overrides rclpy would drop. (The documented
alternative, ``automatically_declare_parameters_from_overrides=True``, declares every override
untyped before the table can be applied.) If a future rclpy renames it, the check fails loudly
(:func:`parameter_overrides` raises) rather than passing by accident.

The docs' tables come from the same tuples (:func:`markdown_table`; ``scripts/param_docs.py``
writes ``docs/parameters.md``).
"""

from __future__ import annotations

import array
import difflib
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

__all__ = [
    "PARAMETER_TYPES",
    "ParameterError",
    "ParameterSpec",
    "Range",
    "above",
    "at_least",
    "between",
    "check_table",
    "closest_name",
    "declare_parameters",
    "markdown_table",
    "parameter_overrides",
    "spec_group",
]

#: The parameter types a table may use, with the ROS parameter type each is declared as.
PARAMETER_TYPES: dict[Any, Parameter.Type] = {
    bool: Parameter.Type.BOOL,
    int: Parameter.Type.INTEGER,
    float: Parameter.Type.DOUBLE,
    str: Parameter.Type.STRING,
    list[bool]: Parameter.Type.BOOL_ARRAY,
    list[int]: Parameter.Type.INTEGER_ARRAY,
    list[float]: Parameter.Type.DOUBLE_ARRAY,
    list[str]: Parameter.Type.STRING_ARRAY,
}
_ELEMENT_TYPES = {list[bool]: bool, list[int]: int, list[float]: float, list[str]: str}
_TYPE_NAMES = {
    bool: "bool",
    int: "int",
    float: "float",
    str: "str",
    list[bool]: "bool[]",
    list[int]: "int[]",
    list[float]: "float[]",
    list[str]: "str[]",
}
#: ``difflib.get_close_matches`` cutoff for the "did you mean" of an unknown key.
CLOSEST_NAME_CUTOFF = 0.6


class ParameterError(ValueError):
    """A parameter the node refuses at start (unknown key, wrong type, out of range)."""


@dataclass(frozen=True)
class Range:
    """An interval of numbers; None = unbounded on that side; ``*_open``: bound excluded.
    ``Range()`` is every finite number."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def __post_init__(self) -> None:
        if self.low is not None and self.high is not None and self.low > self.high:
            raise ValueError(f"range low {self.low} > high {self.high}")

    def contains(self, value: float) -> bool:
        """True when ``value`` lies in the interval (NaN and +-inf never do: an unbounded side
        is open)."""
        if not math.isfinite(value):
            return False
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return not (
            self.high is not None and (value >= self.high if self.high_open else value > self.high)
        )

    def __str__(self) -> str:
        lo = "-inf" if self.low is None else _format_number(self.low)
        hi = "inf" if self.high is None else _format_number(self.high)
        left = "(" if self.low is None or self.low_open else "["
        right = ")" if self.high is None or self.high_open else "]"
        return f"{left}{lo}, {hi}{right}"


def at_least(low: float) -> Range:
    """``[low, inf)``."""
    return Range(low=low)


def above(low: float) -> Range:
    """``(low, inf)``."""
    return Range(low=low, low_open=True)


def between(low: float, high: float) -> Range:
    """``[low, high]``."""
    return Range(low=low, high=high)


@dataclass(frozen=True)
class ParameterSpec:
    """One row of a node's parameter table.

    Attributes
    ----------
    name : str
        Full parameter name (``safety.max_joint_speed``: a nested key in YAML).
    type : type
        ``bool``, ``int``, ``float``, ``str`` or ``list[...]`` of one of them.
    default : Any
        Value without an override; must pass the checks below (a table cannot document a
        default it would refuse). Lists are stored as tuples.
    unit : str
        SI unit of a number (``m``, ``s``, ``rad/s``); '' for none.
    range : Range, optional
        Allowed values of a number, or of every element of a list of numbers.
    description : str
        One line for ``ros2 param describe`` and the docs.
    choices : tuple of str
        Allowed values of a string (or of every element of a list of strings); empty = any.
    length : int, optional
        Number of elements a list must have.
    default_from : str
        The default is the value of this parameter (declared earlier in the table), e.g. a
        cost that defaults to another cost; ``default`` is then documentation only.
    """

    name: str
    type: Any
    default: Any
    unit: str = ""
    range: Range | None = None
    description: str = ""
    choices: tuple[str, ...] = ()
    length: int | None = None
    default_from: str = ""

    def __post_init__(self) -> None:
        if not self.name or self.name.startswith(".") or self.name.endswith("."):
            raise ValueError(f"bad parameter name {self.name!r}")
        if self.type not in PARAMETER_TYPES:
            raise ValueError(
                f"parameter {self.name}: type {self.type!r} is not one of "
                f"{', '.join(_TYPE_NAMES.values())}"
            )
        if self.range is not None and self.type not in (int, float, list[int], list[float]):
            raise ValueError(f"parameter {self.name}: a range needs a number type")
        if self.choices and self.type not in (str, list[str]):
            raise ValueError(f"parameter {self.name}: choices need a string type")
        if self.length is not None and self.type not in _ELEMENT_TYPES:
            raise ValueError(f"parameter {self.name}: a length needs a list type")
        default = self.coerce(self.default, "default")
        object.__setattr__(
            self, "default", tuple(default) if isinstance(default, list) else default
        )
        problem = self.problem(default)
        if problem:
            raise ValueError(f"parameter {self.name}: the default {problem}")

    @property
    def ros_type(self) -> Parameter.Type:
        """The ROS parameter type it is declared as."""
        return PARAMETER_TYPES[self.type]

    @property
    def type_name(self) -> str:
        """``float``, ``float[]``, ... (the docs' type column)."""
        return _TYPE_NAMES[self.type]

    def coerce(self, value: Any, source: str = "value") -> Any:
        """``value`` as this parameter's Python type (int -> float for floats; a list for
        lists); raises :class:`ParameterError` naming the parameter when the type is wrong."""
        if self.type in _ELEMENT_TYPES:
            if not isinstance(value, list | tuple | array.array):
                raise ParameterError(
                    f"parameter {self.name}: {source} {value!r} is not a list ({self.type_name})"
                )
            element = _ELEMENT_TYPES[self.type]
            return [self._coerce_scalar(v, element, source) for v in value]
        return self._coerce_scalar(value, self.type, source)

    def _coerce_scalar(self, value: Any, kind: type, source: str) -> Any:
        if kind is float and isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, kind) and (kind is bool or not isinstance(value, bool)):
            return value
        raise ParameterError(
            f"parameter {self.name}: {source} {value!r} is a {type(value).__name__}, "
            f"expected {self.type_name}"
        )

    def problem(self, value: Any) -> str:
        """Why ``value`` (already coerced) is refused, as ``must ..., got ...``; '' when it
        passes range, choices and length."""
        items = list(value) if self.type in _ELEMENT_TYPES else [value]
        if self.length is not None and len(items) != self.length:
            return f"must have {self.length} elements, got {len(items)}: {_format_value(value)}"
        each = "every element " if self.type in _ELEMENT_TYPES else ""
        for item in items:
            if self.range is not None and not self.range.contains(item):
                unit = f" {self.unit}" if self.unit else ""
                return f"{each}must be in {self.range}, got {_format_value(item)}{unit}"
            if self.choices and item not in self.choices:
                return f"{each}must be one of {', '.join(self.choices)}, got {item!r}"
        return ""

    def descriptor(self) -> ParameterDescriptor:
        """The ROS descriptor: description with the unit, range or choices as constraints."""
        text = f"{self.description} [{self.unit}]" if self.unit else self.description
        return ParameterDescriptor(description=text, additional_constraints=self.constraints())

    def constraints(self) -> str:
        """The range / choices / length as text ('' for none)."""
        parts = []
        if self.range is not None:
            parts.append(str(self.range))
        if self.choices:
            parts.append(" | ".join(self.choices))
        if self.length is not None:
            parts.append(f"{self.length} elements")
        return ", ".join(parts)


def spec_group(
    prefix: str,
    defaults: Mapping[str, Any],
    descriptions: Mapping[str, str],
    units: Mapping[str, str] | None = None,
    *,
    description_prefix: str = "",
) -> tuple[ParameterSpec, ...]:
    """Specs ``<prefix><name>`` for a library's parameter mapping (e.g. a driver's limits,
    ``SafetyLimits().as_parameters()``): the type follows each default (a float or a list of
    floats), descriptions and units come from the library's own tables, so they are not typed
    twice. The library checks the values itself (``from_parameters``)."""
    units = units or {}
    specs = []
    for name, default in defaults.items():
        kind = list[float] if isinstance(default, list | tuple) else type(default)
        specs.append(
            ParameterSpec(
                f"{prefix}{name}",
                kind,
                default,
                units.get(name, ""),
                description=f"{description_prefix}{descriptions[name]}",
            )
        )
    return tuple(specs)


def check_table(specs: Iterable[ParameterSpec]) -> None:
    """A table's own consistency: unique names, ``default_from`` naming an earlier parameter
    of the same type. Raises ValueError."""
    seen: dict[str, ParameterSpec] = {}
    for spec in specs:
        if spec.name in seen:
            raise ValueError(f"parameter {spec.name} is declared twice")
        if spec.default_from:
            source = seen.get(spec.default_from)
            if source is None or source.type != spec.type:
                raise ValueError(
                    f"parameter {spec.name}: default_from {spec.default_from!r} is not an "
                    f"earlier {spec.type_name} parameter of the table"
                )
        seen[spec.name] = spec


def closest_name(name: str, candidates: Iterable[str]) -> str | None:
    """The declared name closest to ``name`` (``difflib``), None when none is close."""
    matches = difflib.get_close_matches(name, sorted(candidates), n=1, cutoff=CLOSEST_NAME_CUTOFF)
    return matches[0] if matches else None


def parameter_overrides(node: Node) -> dict[str, Any]:
    """The node's parameter overrides as ``{name: value}`` (see the module docstring)."""
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(overrides, dict):
        raise RuntimeError(
            "rclpy's Node has no _parameter_overrides mapping: this rclpy is not supported by "
            "voa_ros_common.parameters (written against ROS 2 Jazzy)"
        )
    return {name: param.value for name, param in overrides.items()}


def declare_parameters(node: Node, specs: Sequence[ParameterSpec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` after checking every override against them.

    Parameters
    ----------
    node : rclpy.node.Node
        The node, right after ``super().__init__`` (rclpy's own parameters are declared).
    specs : sequence of ParameterSpec
        The node's table.

    Returns
    -------
    dict
        ``{name: value}`` of every spec (lists as lists, numbers as their table type).

    Raises
    ------
    ParameterError
        An override the table does not declare (naming it and the closest declared name), or
        values of the wrong type, out of range, not a choice or of the wrong length (all of
        them in one message).
    """
    check_table(specs)
    overrides = parameter_overrides(node)
    table = {spec.name: spec for spec in specs}
    own = set(node.list_parameters([], 0).names) - set(table)  # rclpy's: use_sim_time, ...
    unknown = sorted(set(overrides) - set(table) - own)
    if unknown:
        lines = []
        for key in unknown:
            near = closest_name(key, set(table) | own)
            hint = f"did you mean {near!r}?" if near else "no declared name is close"
            lines.append(f"unknown parameter {key!r} ({hint})")
        raise ParameterError(
            f"node {node.get_name()} does not declare "
            f"{'these parameters' if len(lines) > 1 else 'this parameter'} (rclpy would ignore "
            f"{'them' if len(lines) > 1 else 'it'} and keep the default; the node's parameters: "
            f"docs/parameters.md): " + "; ".join(lines)
        )
    values: dict[str, Any] = {}
    problems: list[str] = []
    for spec in specs:
        if spec.name in overrides:
            try:
                value = spec.coerce(overrides[spec.name], "value")
            except ParameterError as exc:
                problems.append(str(exc))
                continue
        elif spec.default_from:
            value = values.get(spec.default_from, table[spec.default_from].default)
        else:
            value = spec.default
        value = list(value) if isinstance(value, tuple | list) else value
        problem = spec.problem(value)
        if problem:
            problems.append(f"parameter {spec.name} {problem}")
        values[spec.name] = value
    if problems:
        raise ParameterError(f"node {node.get_name()}: " + "; ".join(problems))
    for spec in specs:
        value = values[spec.name]
        if isinstance(value, list) and not value:
            # An empty list would be declared as a byte array: declare the type, then the value.
            node.declare_parameter(
                spec.name, spec.ros_type, spec.descriptor(), ignore_override=True
            )
            node.set_parameters([Parameter(spec.name, spec.ros_type, [])])
        else:
            node.declare_parameter(spec.name, value, spec.descriptor(), ignore_override=True)
    return values


def _format_number(value: float) -> str:
    if isinstance(value, bool) or not isinstance(value, float):
        return str(value)
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    text = format(value, ".6g")
    return text if any(c in text for c in ".en") else f"{text}.0"  # a float reads as one


def _format_value(value: Any) -> str:
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    if isinstance(value, str):
        return repr(value) if value == "" else value
    if isinstance(value, bool):
        return "true" if value else "false"
    return _format_number(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def markdown_table(specs: Sequence[ParameterSpec]) -> str:
    """The docs' Markdown table of ``specs`` (name, type, default, unit, range, description)."""
    rows = [
        "| name | type | default | unit | range | description |",
        "|---|---|---|---|---|---|",
    ]
    for spec in specs:
        default = (
            f"= `{spec.default_from}`" if spec.default_from else f"`{_format_value(spec.default)}`"
        )
        rows.append(
            "| "
            + " | ".join(
                _cell(cell)
                for cell in (
                    f"`{spec.name}`",
                    spec.type_name,
                    default,
                    spec.unit or "-",
                    spec.constraints() or "-",
                    spec.description,
                )
            )
            + " |"
        )
    return "\n".join(rows) + "\n"
