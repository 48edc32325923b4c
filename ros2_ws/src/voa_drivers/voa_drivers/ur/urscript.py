"""URScript program builder that only ever formats validated numbers.

A program sent to the controller's script port is a ``def name():`` block: ``def`` in column 1,
an indented body, ``end`` in column 1. Sending a new ``def`` program replaces whatever program
runs on the controller.

Safety rule of this module: **no string from outside ever reaches a script.** Every statement is
built by a function of this module from

* finite ``float``/``int`` values (``bool``, ``str``, NaN and infinities are rejected),
* identifiers that match :data:`IDENTIFIER_RE` (program names, rpc handle names),
* IPv4 addresses parsed by :mod:`ipaddress` and integer ports (for ``rpc_factory``),
* message constants of the :class:`ScriptMessage` enum (for ``textmsg``).

Statements are :class:`Statement` objects; :meth:`URScriptProgram.add` accepts nothing else.

URScript facts used: ``movej(q, a, v, t=0, r=0)`` with ``q`` a joint list (rad), ``a`` rad/s^2,
``v`` rad/s; ``movel(pose, a, v, t=0, r=0)`` with ``pose`` ``p[x, y, z, rx, ry, rz]`` (m,
axis-angle rad) of the TCP in the base frame, ``a`` m/s^2, ``v`` m/s; ``set_tcp(pose)`` sets the
TCP offset from the flange (``tool0``); ``write_output_integer_register(n, value)`` (n 0..47)
publishes an integer to RTDE ``output_int_register_<n>``; ``rpc_factory("xmlrpc", url)`` returns
an XML-RPC handle whose methods call the remote server.
"""

from __future__ import annotations

import enum
import ipaddress
import math
import numbers
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "IDENTIFIER_RE",
    "ScriptMessage",
    "Statement",
    "URScriptProgram",
    "format_number",
    "format_int",
    "format_joint_vector",
    "format_pose",
    "movej",
    "movel",
    "set_tcp",
    "sleep",
    "stopj",
    "textmsg",
    "write_output_integer_register",
    "rpc_factory",
    "rpc_call",
    "wait_while_rpc_true",
]

#: Program and handle names: lower-case identifier, 1-31 characters.
IDENTIFIER_RE = re.compile(r"[a-z][a-z0-9_]{0,30}")
#: Digits after the decimal point: 1e-8 rad / 1e-8 m, far below any controller resolution.
FLOAT_DECIMALS = 8
#: Largest magnitude accepted for any float (guards against absurd values reaching a script).
MAX_ABS_VALUE = 1e6
#: ``output_int_register_<n>`` indices a program may write (0..47 on e-Series).
OUTPUT_INT_REGISTER_RANGE = (0, 47)
_INDENT = "  "
_URSCRIPT_KEYWORDS = frozenset(
    {"def", "end", "if", "else", "elif", "while", "return", "thread", "run", "kill", "sec",
     "global", "local", "and", "or", "not", "xor", "True", "False", "true", "false"}
)  # fmt: skip


class ScriptMessage(enum.Enum):
    """The only texts a program may log with ``textmsg`` (fixed, sanitised constants)."""

    MOTION_START = "voa: motion start"
    MOTION_DONE = "voa: motion done"
    GRIP_START = "voa: grip start"
    GRIP_DONE = "voa: grip done"


@dataclass(frozen=True)
class Statement:
    """One URScript line (without indentation), built only by this module's functions."""

    text: str
    opens_block: bool = False
    closes_block: bool = False


def _check_real(value: object, name: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {out!r}")
    if abs(out) > MAX_ABS_VALUE:
        raise ValueError(f"{name} magnitude {out!r} exceeds {MAX_ABS_VALUE}")
    return out


def format_number(value: object, name: str = "value") -> str:
    """Format one finite real number as a URScript float literal (fixed point, no exponent).

    Raises
    ------
    TypeError
        If ``value`` is not a real number (``bool`` and ``str`` included).
    ValueError
        If it is NaN, infinite or larger in magnitude than :data:`MAX_ABS_VALUE`.
    """
    out = _check_real(value, name)
    text = f"{out:.{FLOAT_DECIMALS}f}"
    return "0.0" if text.strip("-0.") == "" else text


def format_int(
    value: object, name: str = "value", lo: int | None = None, hi: int | None = None
) -> str:
    """Format an integer (a Python/numpy integer, not ``bool``) within ``[lo, hi]``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    iv = int(value)
    if (lo is not None and iv < lo) or (hi is not None and iv > hi):
        raise ValueError(f"{name} = {iv} outside [{lo}, {hi}]")
    return str(iv)


def _vector(values: Sequence[float] | np.ndarray, name: str, n: int = 6) -> list[str]:
    if isinstance(values, (str, bytes)):
        raise TypeError(f"{name} must be a sequence of {n} numbers, got a string")
    items = list(np.asarray(values).tolist()) if isinstance(values, np.ndarray) else list(values)
    if len(items) != n:
        raise ValueError(f"{name} must have {n} elements, got {len(items)}")
    return [format_number(v, f"{name}[{i}]") for i, v in enumerate(items)]


def format_joint_vector(q: Sequence[float] | np.ndarray, name: str = "q") -> str:
    """``[q0, ..., q5]`` (rad) as a URScript list literal."""
    return "[" + ", ".join(_vector(q, name)) + "]"


def format_pose(pose: Sequence[float] | np.ndarray, name: str = "pose") -> str:
    """``p[x, y, z, rx, ry, rz]`` (m, axis-angle rad) as a URScript pose literal."""
    return "p[" + ", ".join(_vector(pose, name)) + "]"


def _identifier(name: object, what: str) -> str:
    if not isinstance(name, str) or IDENTIFIER_RE.fullmatch(name) is None:
        raise ValueError(f"{what} must match {IDENTIFIER_RE.pattern!r}, got {name!r}")
    if name in _URSCRIPT_KEYWORDS:
        raise ValueError(f"{what} {name!r} is a URScript keyword")
    return name


def _positive(value: object, name: str) -> str:
    if _check_real(value, name) <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return format_number(value, name)


def _non_negative(value: object, name: str) -> str:
    if _check_real(value, name) < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return format_number(value, name)


def movej(
    q: Sequence[float] | np.ndarray, a: float, v: float, t: float = 0.0, r: float = 0.0
) -> Statement:
    """``movej(q, a=a, v=v, t=t, r=r)``: joint move, q (6,) rad, a rad/s^2, v rad/s, t s, r m."""
    return Statement(
        f"movej({format_joint_vector(q)}, a={_positive(a, 'a')}, v={_positive(v, 'v')}, "
        f"t={_non_negative(t, 't')}, r={_non_negative(r, 'r')})"
    )


def movel(
    pose: Sequence[float] | np.ndarray, a: float, v: float, t: float = 0.0, r: float = 0.0
) -> Statement:
    """``movel(p[...], a=a, v=v, t=t, r=r)``: linear TCP move in the base frame (m/s, m/s^2)."""
    return Statement(
        f"movel({format_pose(pose)}, a={_positive(a, 'a')}, v={_positive(v, 'v')}, "
        f"t={_non_negative(t, 't')}, r={_non_negative(r, 'r')})"
    )


def stopj(a: float) -> Statement:
    """``stopj(a)``: decelerate the joints to a stop at ``a`` rad/s^2."""
    return Statement(f"stopj({_positive(a, 'a')})")


def set_tcp(pose: Sequence[float] | np.ndarray) -> Statement:
    """``set_tcp(p[...])``: TCP offset (m, axis-angle rad) in the flange (``tool0``) frame."""
    return Statement(f"set_tcp({format_pose(pose, 'tcp')})")


def sleep(seconds: float) -> Statement:
    """``sleep(seconds)`` with ``seconds > 0``."""
    return Statement(f"sleep({_positive(seconds, 'seconds')})")


def textmsg(message: ScriptMessage) -> Statement:
    """``textmsg("...")`` for one of the fixed :class:`ScriptMessage` constants only."""
    if not isinstance(message, ScriptMessage):
        raise TypeError("textmsg accepts only ScriptMessage constants")
    return Statement(f'textmsg("{message.value}")')


def write_output_integer_register(index: int, value: int) -> Statement:
    """``write_output_integer_register(index, value)``; index 0..47, value int32."""
    lo, hi = OUTPUT_INT_REGISTER_RANGE
    return Statement(
        f"write_output_integer_register({format_int(index, 'index', lo, hi)}, "
        f"{format_int(value, 'value', -(2**31), 2**31 - 1)})"
    )


def rpc_factory(handle: str, host: str, port: int) -> Statement:
    """``handle = rpc_factory("xmlrpc", "http://<ipv4>:<port>")``.

    ``host`` must be a literal IPv4 address (hostnames are refused: the string is checked by
    :class:`ipaddress.IPv4Address` and re-formatted from the parsed value).
    """
    try:
        ip = ipaddress.IPv4Address(host)
    except (ipaddress.AddressValueError, ValueError, TypeError) as exc:
        raise ValueError(f"rpc host must be an IPv4 address, got {host!r}") from exc
    port_s = format_int(port, "port", 1, 65535)
    name = _identifier(handle, "rpc handle")
    return Statement(f'{name} = rpc_factory("xmlrpc", "http://{ip}:{port_s}")')


def rpc_call(handle: str, method: str, args: Iterable[tuple[str, object]]) -> Statement:
    """``handle.method(arg, ...)``: each arg given as ``("int"|"float", value)``.

    ``method`` must match :data:`IDENTIFIER_RE`; values are formatted as numbers only.
    """
    name = _identifier(handle, "rpc handle")
    meth = _identifier(method, "rpc method")
    parts: list[str] = []
    for i, (kind, value) in enumerate(args):
        if kind == "int":
            parts.append(format_int(value, f"{meth} arg {i}"))
        elif kind == "float":
            parts.append(format_number(value, f"{meth} arg {i}"))
        else:
            raise ValueError(f"rpc argument kind must be 'int' or 'float', got {kind!r}")
    return Statement(f"{name}.{meth}({', '.join(parts)})")


def wait_while_rpc_true(handle: str, method: str, index: int, poll_s: float) -> list[Statement]:
    """``while handle.method(index): sleep(poll_s) end`` (e.g. wait while the gripper is busy)."""
    call = rpc_call(handle, method, [("int", index)])
    return [
        Statement(f"while {call.text}:", opens_block=True),
        sleep(poll_s),
        Statement("end", closes_block=True),
    ]


class URScriptProgram:
    """A ``def <name>(): ... end`` program assembled from :class:`Statement` objects.

    Parameters
    ----------
    name : str
        Program name, must match :data:`IDENTIFIER_RE` (e.g. ``"voa_movej_3"``).

    Examples
    --------
    >>> prog = URScriptProgram("voa_demo")
    >>> _ = prog.add(movej([0, -1.57, 1.57, -1.57, -1.57, 0], a=1.0, v=0.5))
    >>> print(prog.build().splitlines()[0])
    def voa_demo():
    """

    def __init__(self, name: str) -> None:
        self.name = _identifier(name, "program name")
        self._body: list[Statement] = []

    def add(self, *statements: Statement) -> URScriptProgram:
        """Append statements (only :class:`Statement` instances); returns ``self``."""
        for st in statements:
            if not isinstance(st, Statement):
                raise TypeError(f"only Statement objects can be added, got {type(st).__name__}")
            self._body.append(st)
        return self

    def extend(self, statements: Iterable[Statement]) -> URScriptProgram:
        """Append every statement of ``statements``; returns ``self``."""
        return self.add(*list(statements))

    @property
    def statements(self) -> tuple[Statement, ...]:
        """The body statements in order."""
        return tuple(self._body)

    def build(self) -> str:
        """The program text: ``def`` and ``end`` in column 1, body indented, trailing newline.

        Raises
        ------
        ValueError
            If the body is empty or its blocks do not balance.
        """
        if not self._body:
            raise ValueError(f"program {self.name!r} has an empty body")
        lines = [f"def {self.name}():"]
        depth = 1
        for st in self._body:
            if st.closes_block:
                depth -= 1
                if depth < 1:
                    raise ValueError("unbalanced block: 'end' without an opening statement")
            lines.append(_INDENT * depth + st.text)
            if st.opens_block:
                depth += 1
        if depth != 1:
            raise ValueError("unbalanced block: a block was not closed")
        lines.append("end")
        return "\n".join(lines) + "\n"
