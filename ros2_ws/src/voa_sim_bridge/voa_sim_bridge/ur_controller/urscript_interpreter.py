"""A URScript subset: compile ``def name(): ... end`` programs and run them against a host.

Supported (what the actor's driver emits), one statement per line, any indentation:

* ``movej(q, a=1.4, v=1.05, t=0, r=0)`` -- ``q`` a joint list ``[j0, ..., j5]`` (rad) or a pose
  ``p[x, y, z, rx, ry, rz]`` (m, axis-angle rad; solved by IK from the current joints);
* ``movel(pose, a=1.2, v=0.25, t=0, r=0)`` -- ``pose`` a pose, or a joint list (its forward
  kinematics); straight tool line;
* ``set_tcp(pose)`` -- the active TCP, ``p[x, y, z, rx, ry, rz]`` in ``tool0`` (m, axis-angle
  rad); used by ``movel``, pose targets of ``movej`` and ``actual_TCP_pose`` (and kept after the
  program ends, as on the controller);
* ``stopj(a)`` -- stop the arm (rad/s^2; the simulation's stops are instantaneous);
* ``write_output_integer_register(n, value)`` -- ``n`` 0..47, ``value`` a 32-bit integer,
  read back over RTDE as ``output_int_register_<n>``;
* ``sleep(t)`` (s, simulated time);
* ``textmsg(s1[, s2])`` -- writes ``s1`` followed by ``s2`` to the controller log;
* assignments ``[local|global] name = expression`` with expressions made of numbers, strings,
  booleans, lists, poses, names, ``pi``, unary minus and ``+ - * /``;
* ``name = rpc_factory("xmlrpc", "http://host:port")`` and method calls on such a handle,
  ``name.method(args)`` or ``x = name.method(args)`` (an XML-RPC call, e.g. the 2FG7's
  ``twofg_grip_external(0, 40.0, 40, 50)``);
* comments (``#``) and blank lines.

Everything else (``popup``, ``if``/``while``/``thread``, nested ``def``, unknown functions,
undefined names, ...) is a *compile error*: the whole program is rejected before anything runs,
like the controller does, and the error is logged in the controller's style::

    Compile error: <reason> (program 'name', line 3: popup("hi"))

Positional arguments follow the URScript signatures (``movej(q, a, v, t, r)``). The blend radius
``r`` is accepted and ignored (every move stops at its target). ``sec`` programs may not move,
stop the arm or sleep (compile error), as on the controller.
"""

from __future__ import annotations

import ast
import re
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from voa_core import ur5e_kinematics as kin

from .trajectory import JointTrajectory, plan_movej, plan_movel

__all__ = [
    "Pose",
    "Program",
    "ProgramHost",
    "ProgramToken",
    "ProgramCancelled",
    "URScriptCompileError",
    "URScriptRuntimeError",
    "compile_program",
    "MOVEJ_DEFAULTS",
    "MOVEL_DEFAULTS",
    "OUTPUT_INT_REGISTERS",
]

#: URScript defaults (a rad/s^2, v rad/s, t s, r m) of movej.
MOVEJ_DEFAULTS = {"a": 1.4, "v": 1.05, "t": 0.0, "r": 0.0}
#: URScript defaults (a m/s^2, v m/s, t s, r m) of movel.
MOVEL_DEFAULTS = {"a": 1.2, "v": 0.25, "t": 0.0, "r": 0.0}

_MOVE_PARAMS = ("a", "v", "t", "r")


class URScriptCompileError(ValueError):
    """The program is outside the supported subset; nothing of it runs.

    Attributes
    ----------
    line : int
        1-based line number in the submitted text (0 when the whole program is malformed).
    reason : str
        What is wrong.
    """

    def __init__(self, reason: str, line: int = 0, source: str = "", program: str = "") -> None:
        self.reason = reason
        self.line = line
        self.source = source
        self.program = program
        where = f" (program '{program}', line {line}: {source.strip()})" if line else ""
        super().__init__(f"Compile error: {reason}{where}")


class URScriptRuntimeError(RuntimeError):
    """A statement failed while running (IK failure, XML-RPC fault, bad value...)."""


class ProgramCancelled(Exception):
    """Raised inside a running program when it is stopped or replaced."""


@dataclass(frozen=True)
class Pose:
    """URScript pose ``p[x, y, z, rx, ry, rz]`` (m, axis-angle rad)."""

    values: tuple[float, float, float, float, float, float]

    def array(self) -> NDArray[np.float64]:
        """The pose as a (6,) float array."""
        return np.array(self.values, dtype=np.float64)

    def __str__(self) -> str:
        return "p[" + ", ".join(f"{v:.6g}" for v in self.values) + "]"


@dataclass
class ProgramToken:
    """Cancellation flag shared by a running program and its controller."""

    cancelled: threading.Event = field(default_factory=threading.Event)

    def check(self) -> None:
        """Raise :class:`ProgramCancelled` if the program was cancelled."""
        if self.cancelled.is_set():
            raise ProgramCancelled()


class ProgramHost(Protocol):
    """What a running program needs from the controller."""

    def run_motion(
        self, plan: Callable[[NDArray[np.float64]], JointTrajectory], token: ProgramToken
    ) -> None:
        """Plan from the current reference joints with ``plan`` and block until the motion ends
        (re-planning from where the arm stopped after a pause); raise ProgramCancelled."""

    def sim_sleep(self, seconds: float, token: ProgramToken) -> None:
        """Block for ``seconds`` of simulated, un-paused time; raise ProgramCancelled."""

    def log(self, level: str, text: str) -> None:
        """Add a line to the controller log."""

    def arm_tcp(self) -> NDArray[np.float64]:
        """The active ``tool0 -> TCP`` transform (4, 4)."""

    def set_arm_tcp(self, tcp: NDArray[np.float64]) -> None:
        """Make ``tcp`` ((4, 4) ``tool0 -> TCP``) the active TCP."""

    def rpc_proxy(self, url: str) -> Any:
        """An XML-RPC client for ``url`` (raise URScriptRuntimeError if unreachable)."""

    def stop_arm(self) -> None:
        """Bring the arm to a standstill (``stopj``)."""

    def write_register(self, name: str, value: Any) -> None:
        """Set the output register ``name`` (e.g. ``output_int_register_3``)."""


# --- expressions --------------------------------------------------------------------------

_ALLOWED_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: lambda x, y: x + y,
    ast.Sub: lambda x, y: x - y,
    ast.Mult: lambda x, y: x * y,
    ast.Div: lambda x, y: x / y,
}
_CONSTANTS = {"pi": float(np.pi)}


@dataclass(frozen=True)
class _Expr:
    node: ast.expr

    def evaluate(self, env: dict[str, Any]) -> Any:
        return _eval(self.node, env)


def _eval(node: ast.expr, env: dict[str, Any]) -> Any:
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name):
        if node.id in env:
            return env[node.id]
        return _CONSTANTS[node.id]
    if isinstance(node, ast.List):
        return [_eval(e, env) for e in node.elts]
    if isinstance(node, ast.Subscript):
        items = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
        vals = [_eval(e, env) for e in items]
        return Pose(tuple(float(v) for v in vals))  # type: ignore[arg-type]
    if isinstance(node, ast.UnaryOp):
        v = _eval(node.operand, env)
        if isinstance(node.op, ast.USub):
            return -v
        if isinstance(node.op, ast.UAdd):
            return +v
        return not v
    if isinstance(node, ast.BinOp):
        left, right = _eval(node.left, env), _eval(node.right, env)
        try:
            return _ALLOWED_BINOPS[type(node.op)](left, right)
        except (TypeError, ZeroDivisionError) as exc:
            raise URScriptRuntimeError(f"bad operands: {exc}") from exc
    raise URScriptRuntimeError(f"cannot evaluate {ast.dump(node)}")  # unreachable after checks


def _check_expr(node: ast.expr, names: set[str]) -> None:
    """Raise ValueError (a compile reason) if ``node`` leaves the expression subset."""
    if isinstance(node, ast.Constant):
        if not isinstance(node.value, (int, float, str, bool)):
            raise ValueError(f"unsupported literal {node.value!r}")
        return
    if isinstance(node, ast.Name):
        if node.id not in names and node.id not in _CONSTANTS:
            raise ValueError(f"name '{node.id}' is not defined")
        return
    if isinstance(node, ast.List):
        for e in node.elts:
            _check_expr(e, names)
        return
    if isinstance(node, ast.Subscript):
        if not (isinstance(node.value, ast.Name) and node.value.id == "p"):
            raise ValueError("list indexing is not supported")
        items = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
        if len(items) != 6:
            raise ValueError(f"a pose needs 6 values, got {len(items)}")
        for e in items:
            _check_expr(e, names)
        return
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd, ast.Not)):
        _check_expr(node.operand, names)
        return
    if isinstance(node, ast.BinOp) and type(node.op) in _ALLOWED_BINOPS:
        _check_expr(node.left, names)
        _check_expr(node.right, names)
        return
    if isinstance(node, ast.Call):
        fname = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
        raise ValueError(f"function '{fname}' is not supported here")
    raise ValueError(f"unsupported expression '{ast.unparse(node)}'")


# --- statements ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Statement(ABC):
    line: int
    source: str

    @abstractmethod
    def run(self, host: ProgramHost, env: dict[str, Any], token: ProgramToken) -> None:
        """Execute the statement against the controller host."""


@dataclass(frozen=True)
class _Move(_Statement):
    kind: str  # "movej" | "movel"
    target: _Expr
    params: dict[str, _Expr]

    def run(self, host: ProgramHost, env: dict[str, Any], token: ProgramToken) -> None:
        defaults = MOVEJ_DEFAULTS if self.kind == "movej" else MOVEL_DEFAULTS
        vals = {
            k: float(self.params[k].evaluate(env)) if k in self.params else v
            for k, v in defaults.items()
        }
        if vals["a"] <= 0 or vals["v"] <= 0 or vals["t"] < 0:
            raise URScriptRuntimeError(f"{self.kind}: a and v must be > 0 and t >= 0 ({vals})")
        target = self.target.evaluate(env)
        tcp = host.arm_tcp()
        if isinstance(target, Pose):
            pose = target.array()
            joints = None
        elif isinstance(target, list) and len(target) == 6:
            joints = np.array([float(x) for x in target])
            pose = None
        else:
            raise URScriptRuntimeError(f"{self.kind}: target must be 6 joints or a pose")
        a, v, t = vals["a"], vals["v"], vals["t"]
        kind = self.kind

        def plan(q_ref: NDArray[np.float64]) -> JointTrajectory:
            try:
                if kind == "movej":
                    goal = joints
                    if goal is None:
                        t_goal = kin.pose_vector_to_matrix(pose) @ np.linalg.inv(tcp)
                        goal = kin.inverse_kinematics(t_goal, q_ref)
                    return plan_movej(q_ref, goal, a=a, v=v, t=t)
                goal_pose = pose
                if goal_pose is None:
                    goal_pose = kin.matrix_to_pose_vector(kin.forward_kinematics(joints) @ tcp)
                return plan_movel(q_ref, goal_pose, a=a, v=v, t=t, tcp=tcp)
            except kin.IKError as exc:
                raise URScriptRuntimeError(f"{kind}: inverse kinematics failed: {exc}") from exc

        host.run_motion(plan, token)


@dataclass(frozen=True)
class _Sleep(_Statement):
    seconds: _Expr

    def run(self, host: ProgramHost, env: dict[str, Any], token: ProgramToken) -> None:
        s = float(self.seconds.evaluate(env))
        if s < 0:
            raise URScriptRuntimeError(f"sleep: negative time {s}")
        host.sim_sleep(s, token)


@dataclass(frozen=True)
class _Stopj(_Statement):
    acceleration: _Expr

    def run(self, host: ProgramHost, env: dict[str, Any], token: ProgramToken) -> None:
        a = float(self.acceleration.evaluate(env))
        if not a > 0:
            raise URScriptRuntimeError(f"stopj: acceleration must be > 0, got {a}")
        host.stop_arm()


#: Indices of ``output_int_register_<n>`` on e-Series.
OUTPUT_INT_REGISTERS = range(48)
_INT32 = (-(2**31), 2**31 - 1)


@dataclass(frozen=True)
class _WriteIntRegister(_Statement):
    index: _Expr
    value: _Expr

    def run(self, host: ProgramHost, env: dict[str, Any], token: ProgramToken) -> None:
        n, v = self.index.evaluate(env), self.value.evaluate(env)
        if isinstance(n, bool) or not isinstance(n, int) or n not in OUTPUT_INT_REGISTERS:
            raise URScriptRuntimeError(f"write_output_integer_register: bad register {n!r}")
        if isinstance(v, bool) or not isinstance(v, int) or not _INT32[0] <= v <= _INT32[1]:
            raise URScriptRuntimeError(
                f"write_output_integer_register: value must be a 32-bit integer, got {v!r}"
            )
        host.write_register(f"output_int_register_{n}", v)


def _to_text(v: Any) -> str:
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, list):
        return "[" + ", ".join(_to_text(x) for x in v) + "]"
    return str(v)


@dataclass(frozen=True)
class _Textmsg(_Statement):
    parts: tuple[_Expr, ...]

    def run(self, host: ProgramHost, env: dict[str, Any], token: ProgramToken) -> None:
        host.log("INFO", "".join(_to_text(p.evaluate(env)) for p in self.parts))


@dataclass(frozen=True)
class _SetTcp(_Statement):
    pose: _Expr

    def run(self, host: ProgramHost, env: dict[str, Any], token: ProgramToken) -> None:
        value = self.pose.evaluate(env)
        vec = np.asarray(getattr(value, "values", value), dtype=np.float64)
        if vec.shape != (6,) or not np.all(np.isfinite(vec)):
            raise URScriptRuntimeError(f"set_tcp needs a pose p[x, y, z, rx, ry, rz], got {value}")
        host.set_arm_tcp(kin.pose_vector_to_matrix(vec))


@dataclass(frozen=True)
class _Assign(_Statement):
    name: str
    value: _Expr

    def run(self, host: ProgramHost, env: dict[str, Any], token: ProgramToken) -> None:
        env[self.name] = self.value.evaluate(env)


@dataclass(frozen=True)
class _RpcFactory(_Statement):
    name: str
    url: str

    def run(self, host: ProgramHost, env: dict[str, Any], token: ProgramToken) -> None:
        env[self.name] = _RpcHandle(self.url, host.rpc_proxy(self.url))


@dataclass(frozen=True)
class _RpcHandle:
    url: str
    proxy: Any


@dataclass(frozen=True)
class _RpcCall(_Statement):
    handle: str
    method: str
    args: tuple[_Expr, ...]
    result: str | None

    def run(self, host: ProgramHost, env: dict[str, Any], token: ProgramToken) -> None:
        handle = env[self.handle]
        if not isinstance(handle, _RpcHandle):
            raise URScriptRuntimeError(f"'{self.handle}' is not an rpc_factory handle")
        args = [a.evaluate(env) for a in self.args]
        args = [list(a.values) if isinstance(a, Pose) else a for a in args]
        try:
            value = getattr(handle.proxy, self.method)(*args)
        except Exception as exc:  # XML-RPC faults, socket errors, protocol errors
            raise URScriptRuntimeError(
                f"XML-RPC call {self.method} to {handle.url} failed: {exc}"
            ) from exc
        if self.result is not None:
            env[self.result] = value


# --- compiler -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Program:
    """A compiled program.

    Attributes
    ----------
    name : str
        The ``def``/``sec`` name.
    kind : str
        ``"def"`` (main program, replaces the running one) or ``"sec"`` (secondary program).
    statements : tuple
        Compiled statements, in order.
    text : str
        The submitted text.
    """

    name: str
    kind: str
    statements: tuple[_Statement, ...]
    text: str

    @property
    def moves(self) -> bool:
        """True if the program contains motion or sleep statements."""
        return any(isinstance(s, (_Move, _Sleep)) for s in self.statements)

    def run(self, host: ProgramHost, token: ProgramToken) -> None:
        """Execute every statement; raises ProgramCancelled or URScriptRuntimeError."""
        env: dict[str, Any] = {}
        for st in self.statements:
            token.check()
            try:
                st.run(host, env, token)
            except (ProgramCancelled, URScriptRuntimeError):
                raise
            except Exception as exc:  # values of the wrong type at run time
                raise URScriptRuntimeError(f"line {st.line}: {exc}") from exc


def _strip_comment(line: str) -> str:
    out, in_str = [], False
    for ch in line:
        if ch == '"':
            in_str = not in_str
        if ch == "#" and not in_str:
            break
        out.append(ch)
    return "".join(out).rstrip()


_UNSUPPORTED_KEYWORDS = frozenset(
    {
        "if",
        "elif",
        "else",
        "while",
        "for",
        "thread",
        "def",
        "sec",
        "return",
        "halt",
        "end",
        "break",
        "continue",
        "run",
        "join",
        "kill",
        "enter_critical",
        "exit_critical",
    }
)


def _call_args(
    call: ast.Call, fname: str, names: set[str], positional: tuple[str, ...], required: int
) -> dict[str, _Expr]:
    if len(call.args) > len(positional):
        raise ValueError(f"{fname} takes at most {len(positional)} arguments")
    out: dict[str, _Expr] = {}
    for pname, arg in zip(positional, call.args):
        _check_expr(arg, names)
        out[pname] = _Expr(arg)
    for kw in call.keywords:
        if kw.arg is None or kw.arg not in positional:
            raise ValueError(f"{fname} has no parameter '{kw.arg}'")
        if kw.arg in out:
            raise ValueError(f"{fname}: parameter '{kw.arg}' given twice")
        _check_expr(kw.value, names)
        out[kw.arg] = _Expr(kw.value)
    for pname in positional[:required]:
        if pname not in out:
            raise ValueError(f"{fname} needs parameter '{pname}'")
    return out


def _compile_statement(
    code: str, line_no: int, source: str, names: set[str], rpc_names: set[str], kind: str
) -> _Statement:
    lowered = code.lstrip()
    first_word = re.match(r"[A-Za-z_]\w*", lowered)
    if first_word is not None and first_word.group(0) in _UNSUPPORTED_KEYWORDS:
        raise ValueError(f"'{first_word.group(0)}' is not supported by the simulated controller")
    text = lowered
    for prefix in ("local ", "global "):
        if text.startswith(prefix):
            text = text[len(prefix) :]
    try:
        tree = ast.parse(text, mode="exec")
    except SyntaxError as exc:
        raise ValueError(f"syntax error: {exc.msg}") from exc
    if len(tree.body) != 1:
        raise ValueError("one statement per line")
    node = tree.body[0]
    if isinstance(node, ast.Assign):
        if len(node.targets) != 1 or not isinstance(node.targets[0], ast.Name):
            raise ValueError("only 'name = expression' assignments are supported")
        target = node.targets[0].id
        value = node.value
        if isinstance(value, ast.Call) and isinstance(value.func, ast.Name):
            if value.func.id != "rpc_factory":
                raise ValueError(f"function '{value.func.id}' is not supported")
            if (
                len(value.args) != 2
                or value.keywords
                or not all(
                    isinstance(a, ast.Constant) and isinstance(a.value, str) for a in value.args
                )
            ):
                raise ValueError('rpc_factory needs two string literals ("xmlrpc", url)')
            rpc_type, url = value.args[0].value, value.args[1].value  # type: ignore[attr-defined]
            if rpc_type != "xmlrpc":
                raise ValueError(f"rpc_factory type '{rpc_type}' is not supported")
            names.add(target)
            rpc_names.add(target)
            return _RpcFactory(line_no, source, target, url)
        if isinstance(value, ast.Call) and isinstance(value.func, ast.Attribute):
            stmt = _compile_rpc_call(value, line_no, source, names, rpc_names, target)
            names.add(target)
            rpc_names.discard(target)
            return stmt
        _check_expr(value, names)
        names.add(target)
        rpc_names.discard(target)
        return _Assign(line_no, source, target, _Expr(value))
    if not (isinstance(node, ast.Expr) and isinstance(node.value, ast.Call)):
        raise ValueError(f"unsupported statement '{text}'")
    call = node.value
    if isinstance(call.func, ast.Attribute):
        return _compile_rpc_call(call, line_no, source, names, rpc_names, None)
    if not isinstance(call.func, ast.Name):
        raise ValueError(f"unsupported call '{text}'")
    fname = call.func.id
    if fname in ("movej", "movel"):
        if kind == "sec":
            raise ValueError(f"{fname} is not allowed in a secondary program")
        args = _call_args(
            call, fname, names, ("q" if fname == "movej" else "pose",) + _MOVE_PARAMS, 1
        )
        target_expr = args.pop("q" if fname == "movej" else "pose")
        return _Move(line_no, source, fname, target_expr, args)
    if fname == "sleep":
        if kind == "sec":
            raise ValueError("sleep is not allowed in a secondary program")
        args = _call_args(call, fname, names, ("t",), 1)
        return _Sleep(line_no, source, args["t"])
    if fname == "stopj":
        if kind == "sec":
            raise ValueError("stopj is not allowed in a secondary program")
        args = _call_args(call, fname, names, ("a",), 1)
        return _Stopj(line_no, source, args["a"])
    if fname == "write_output_integer_register":
        args = _call_args(call, fname, names, ("n", "value"), 2)
        return _WriteIntRegister(line_no, source, args["n"], args["value"])
    if fname == "set_tcp":
        args = _call_args(call, fname, names, ("pose",), 1)
        return _SetTcp(line_no, source, args["pose"])
    if fname == "textmsg":
        args = _call_args(call, fname, names, ("s1", "s2"), 1)
        return _Textmsg(line_no, source, tuple(args[k] for k in ("s1", "s2") if k in args))
    if fname == "popup":
        raise ValueError("popup is not supported by the simulated controller")
    raise ValueError(f"function '{fname}' is not supported")


def _compile_rpc_call(
    call: ast.Call,
    line_no: int,
    source: str,
    names: set[str],
    rpc_names: set[str],
    result: str | None,
) -> _Statement:
    func = call.func
    assert isinstance(func, ast.Attribute)
    if not isinstance(func.value, ast.Name) or func.value.id not in rpc_names:
        raise ValueError(f"'{ast.unparse(func.value)}' is not an rpc_factory handle")
    if call.keywords:
        raise ValueError("XML-RPC calls take positional arguments only")
    for a in call.args:
        _check_expr(a, names)
    return _RpcCall(
        line_no, source, func.value.id, func.attr, tuple(_Expr(a) for a in call.args), result
    )


def compile_program(text: str) -> Program:
    """Compile one ``def``/``sec`` program.

    Parameters
    ----------
    text : str
        The program: header ``def name():`` (or ``sec name():``) in column 1, body lines, and
        ``end`` in column 1.

    Raises
    ------
    URScriptCompileError
        If the text is not one well-formed program of the supported subset.
    """
    lines = text.replace("\r\n", "\n").split("\n")
    idx = [i for i, ln in enumerate(lines) if _strip_comment(ln).strip()]
    if not idx:
        raise URScriptCompileError("empty program")
    first, last = idx[0], idx[-1]
    header = _strip_comment(lines[first])
    parts = header.split(None, 1)
    if len(parts) != 2 or parts[0] not in ("def", "sec") or not header.endswith("):"):
        raise URScriptCompileError(
            "a program starts with 'def name():' in column 1", first + 1, lines[first]
        )
    kind = parts[0]
    name = parts[1][:-2].rstrip()
    if not name.endswith("(") or not name[:-1].isidentifier():
        raise URScriptCompileError(
            "a program starts with 'def name():' in column 1", first + 1, lines[first]
        )
    name = name[:-1]
    if _strip_comment(lines[last]) != "end":
        raise URScriptCompileError(
            "a program ends with 'end' in column 1", last + 1, lines[last], name
        )
    names: set[str] = set()
    rpc_names: set[str] = set()
    statements: list[_Statement] = []
    for i in idx:
        if i in (first, last):
            continue
        code = _strip_comment(lines[i])
        try:
            statements.append(_compile_statement(code, i + 1, lines[i], names, rpc_names, kind))
        except ValueError as exc:
            raise URScriptCompileError(str(exc), i + 1, lines[i], name) from exc
    return Program(name, kind, tuple(statements), text)
