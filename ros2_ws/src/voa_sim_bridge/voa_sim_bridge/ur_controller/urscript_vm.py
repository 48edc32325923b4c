"""The full URScript language for the simulated controller: parser, threads, 500 Hz scheduling.

:mod:`.urscript_interpreter` keeps the small line-by-line subset our own driver emits; every
program outside it (``ur_rtde``'s ``rtde_control`` control program, user scripts with
``if``/``while``/``thread`` ...) is compiled here and run by a :class:`VMProgram`.

Language (URScript, as the controller parses it; newlines are white space, so
``x = # comment`` followed by ``0  global y = 1`` on the next line is two statements):

* ``def name(params): ... end`` and ``thread name(): ... end`` (nested in the program),
  ``return [expr]``, ``if``/``elif``/``else``, ``while``, ``break``, ``continue``, ``halt``;
* ``[global|local] name = expr``, ``name[i] = expr`` (lists and poses), ``x = run t()``,
  ``join h``, ``kill h`` (killing ``0`` or a finished thread does nothing), ``enter_critical`` /
  ``exit_critical``;
* expressions: numbers, strings, ``True``/``False``, lists ``[...]``, poses ``p[...]`` (six
  values; ``p[i]`` with one index is indexing a variable called ``p``), ``a[i]``, calls with
  positional and named arguments, ``not``/``and``/``or``/``xor``, comparisons and ``+ - * / %``
  (element-wise on lists and poses, a number broadcast);
* scope: the program's top level writes globals; in a function or thread an assignment writes
  the global of that name if one exists, else a local (``local``/``global`` force either);
  arguments are passed by value.

Scheduling (the controller's, see the URScript manual's "Thread scheduling"): every runnable
thread runs, in creation order, once per 2 ms frame until it uses physical time -- ``sync()``
(one frame), ``sleep(t)``, a motion command (one frame per control step until it ends) -- or
blocks in ``join``. A thread inside ``enter_critical`` is the only one that runs until it
leaves. A thread running 100 000 loop iterations in one frame is stopped with "Infinite loop
detected". Killing a thread that is moving stops the arm. When the main thread ends, the
program ends and its threads are killed.

Built-ins: see :data:`BUILTINS` (implemented) and :data:`KNOWN_UNSUPPORTED` (real URScript
functions the twin does not model: calling one stops the program with a runtime error, logged
and sent as an RTDE text message, never a silent no-op). A name that is neither a built-in nor
defined in the program is a compile error, as on the controller.
"""

from __future__ import annotations

import math
import re
from abc import ABC, abstractmethod
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from voa_core import ur5e_kinematics as kin

from .trajectory import JointTrajectory, plan_movej, plan_movel
from .urscript_interpreter import (
    MOVEJ_DEFAULTS,
    MOVEL_DEFAULTS,
    ProgramCancelled,
    ProgramToken,
    URScriptCompileError,
    URScriptRuntimeError,
)

__all__ = [
    "VMHost",
    "VMProgram",
    "VMPose",
    "compile_vm_program",
    "BUILTINS",
    "KNOWN_UNSUPPORTED",
    "INFINITE_LOOP_ITERATIONS",
]

#: s a speedj/speedl goes on without a frame of its program (then the arm holds its target).
VELOCITY_HORIZON_S = 0.1
#: Loop iterations a thread may run inside one frame before "Infinite loop detected".
INFINITE_LOOP_ITERATIONS = 100_000

Gen = Generator[None, None, Any]


class VMHost(Protocol):
    """What a running :class:`VMProgram` needs from the controller (all thread-safe)."""

    dt: float

    def vm_wait_frame(self, after: int, token: ProgramToken, secondary: bool = False) -> int:
        """Block until a frame (tick) newer than ``after`` exists while the program may run
        (PLAYING, safety NORMAL/REDUCED, robot RUNNING; a ``secondary`` program only needs the
        tick); return its number. Raise ProgramCancelled when the program is stopped or
        replaced."""

    def vm_interrupts(self) -> int:
        """Counter bumped by pause, protective stop and stop (a motion re-plans after one)."""

    def vm_follow(self, traj: JointTrajectory) -> None:
        """Start ``traj`` now (replacing any motion)."""

    def vm_moving(self) -> bool:
        """True while the arm follows a trajectory."""

    def vm_hold(self) -> None:
        """Stop the arm where it is."""

    def vm_state(self) -> dict[str, Any]:
        """``q``, ``qd``, ``q_ref``, ``qd_ref``, ``tcp`` ((4, 4) tool0 -> TCP), ``time``."""

    def vm_read_register(self, name: str, default: Any) -> Any:
        """An RTDE input register (``input_int_register_3`` ...)."""

    def write_register(self, name: str, value: Any) -> None:
        """An output register (``output_double_register_0`` ...)."""

    def set_arm_tcp(self, tcp: NDArray[np.float64]) -> None:
        """The active TCP."""

    def log(self, level: str, text: str, source: str = "Controller") -> None:
        """Controller log line."""

    def vm_protective_stop(self, reason: str) -> None:
        """Enter a protective stop."""

    def rpc_proxy(self, url: str) -> Any:
        """XML-RPC client (loopback only)."""


# --- values --------------------------------------------------------------------------------


class VMPose:
    """A mutable URScript pose ``p[x, y, z, rx, ry, rz]``."""

    __slots__ = ("v",)

    def __init__(self, values: Any) -> None:
        vals = [float(x) for x in values]
        if len(vals) != 6:
            raise URScriptRuntimeError(f"a pose needs 6 values, got {len(vals)}")
        self.v = vals

    def __eq__(self, other: object) -> bool:
        return isinstance(other, VMPose) and self.v == other.v

    def __repr__(self) -> str:
        return "p[" + ", ".join(_num_text(x) for x in self.v) + "]"

    def array(self) -> NDArray[np.float64]:
        return np.array(self.v, dtype=np.float64)


@dataclass(eq=False)
class ThreadHandle:
    """The value of ``run t()``; never equal to a number (``h == 0`` is False)."""

    thread: _UThread

    def __repr__(self) -> str:
        return f"<thread {self.thread.name}#{self.thread.ident}>"


@dataclass(frozen=True)
class RpcHandle:
    url: str
    proxy: Any


def _num_text(x: float) -> str:
    if isinstance(x, bool):
        return "True" if x else "False"
    if isinstance(x, int):
        return str(x)
    return f"{x:.6g}"


def to_text(v: Any) -> str:
    """URScript's string conversion (textmsg, str)."""
    if isinstance(v, str):
        return v
    if isinstance(v, bool) or isinstance(v, (int, float)):
        return _num_text(v)
    if isinstance(v, list):
        return "[" + ", ".join(to_text(x) for x in v) + "]"
    return repr(v)


def _copy(v: Any) -> Any:
    if isinstance(v, list):
        return [_copy(x) for x in v]
    if isinstance(v, VMPose):
        return VMPose(v.v)
    return v


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _arith(op: str, a: Any, b: Any) -> Any:
    if _is_num(a) and _is_num(b):
        if op == "+":
            return a + b
        if op == "-":
            return a - b
        if op == "*":
            return a * b
        if op == "/":
            if b == 0:
                raise URScriptRuntimeError("division by zero")
            r = a / b
            if isinstance(a, int) and isinstance(b, int) and a % b == 0:
                return a // b
            return r
        if op == "%":
            if b == 0:
                raise URScriptRuntimeError("modulo by zero")
            return math.fmod(a, b) if isinstance(a, float) or isinstance(b, float) else a % b
    if op == "+" and isinstance(a, str) and isinstance(b, str):
        return a + b
    seq_a = a.v if isinstance(a, VMPose) else a
    seq_b = b.v if isinstance(b, VMPose) else b
    pose = isinstance(a, VMPose) or isinstance(b, VMPose)
    if isinstance(seq_a, list) or isinstance(seq_b, list):
        if isinstance(seq_a, list) and isinstance(seq_b, list):
            if len(seq_a) != len(seq_b):
                raise URScriptRuntimeError(
                    f"'{op}' on lists of lengths {len(seq_a)} and {len(seq_b)}"
                )
            out = [_arith(op, x, y) for x, y in zip(seq_a, seq_b)]
        elif isinstance(seq_a, list) and _is_num(b):
            out = [_arith(op, x, b) for x in seq_a]
        elif isinstance(seq_b, list) and _is_num(a):
            out = [_arith(op, a, y) for y in seq_b]
        else:
            raise URScriptRuntimeError(f"type error: {to_text(a)} {op} {to_text(b)}")
        return VMPose(out) if pose else out
    raise URScriptRuntimeError(f"type error: {to_text(a)} {op} {to_text(b)}")


def _compare(op: str, a: Any, b: Any) -> bool:
    if op == "==":
        return bool(a == b) if type(a) is type(b) or (_is_num(a) and _is_num(b)) else False
    if op == "!=":
        return not _compare("==", a, b)
    if not (_is_num(a) and _is_num(b)):
        raise URScriptRuntimeError(f"type error: {to_text(a)} {op} {to_text(b)}")
    if op == "<":
        return a < b
    if op == ">":
        return a > b
    if op == "<=":
        return a <= b
    return a >= b


def _truth(v: Any, what: str) -> bool:
    if isinstance(v, bool):
        return v
    if _is_num(v):
        return v != 0
    raise URScriptRuntimeError(f"{what}: expected a boolean, got {to_text(v)}")


# --- tokens --------------------------------------------------------------------------------

_TOKEN_RE = re.compile(
    r"""
    (?P<ws>[ \t\r\n]+)
  | (?P<comment>\#[^\n]*)
  | (?P<num>(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?)
  | (?P<str>"[^"\n]*"|'[^'\n]*')
  | (?P<name>[A-Za-z_]\w*)
  | (?P<op>==|!=|<=|>=|[-+*/%<>=()\[\],:.])
    """,
    re.VERBOSE,
)

KEYWORDS = frozenset(
    "def thread end if elif else while return global local run join kill halt break "
    "continue enter_critical exit_critical and or not xor True False sec".split()
)


@dataclass(frozen=True)
class _Tok:
    kind: str  # num str name kw op eof
    text: str
    line: int


def _tokenize(text: str) -> list[_Tok]:
    out: list[_Tok] = []
    pos, line = 0, 1
    while pos < len(text):
        m = _TOKEN_RE.match(text, pos)
        if m is None:
            raise URScriptCompileError(f"unexpected character {text[pos]!r}", line)
        kind = m.lastgroup or ""
        s = m.group()
        if kind == "name" and s in KEYWORDS:
            kind = "kw"
        if kind not in ("ws", "comment"):
            out.append(_Tok(kind, s, line))
        line += s.count("\n")
        pos = m.end()
    out.append(_Tok("eof", "", line))
    return out


# --- AST -----------------------------------------------------------------------------------


class _Frame:
    __slots__ = ("locals", "vm", "thread", "top")

    def __init__(self, vm: VMProgram, thread: _UThread, top: bool) -> None:
        self.locals: dict[str, Any] = {}
        self.vm = vm
        self.thread = thread
        self.top = top


class _Node(ABC):
    __slots__ = ("line", "timed")
    line: int
    timed: bool

    @abstractmethod
    def ev(self, fr: _Frame) -> Any:
        """Plain evaluation (no time used); every expression node defines it."""

    def gev(self, fr: _Frame) -> Gen:  # evaluation that may use time (generator)
        return self.ev(fr)
        yield  # pragma: no cover


class _Const(_Node):
    __slots__ = ("value",)

    def __init__(self, value: Any, line: int) -> None:
        self.value, self.line, self.timed = value, line, False

    def ev(self, fr: _Frame) -> Any:
        return self.value


class _Name(_Node):
    __slots__ = ("name",)

    def __init__(self, name: str, line: int) -> None:
        self.name, self.line, self.timed = name, line, False

    def ev(self, fr: _Frame) -> Any:
        n = self.name
        if n in fr.locals:
            return fr.locals[n]
        g = fr.vm.globals
        if n in g:
            return g[n]
        if n == "pi":
            return math.pi
        raise URScriptRuntimeError(f"Variable '{n}' is not initialized (line {self.line})")


class _ListLit(_Node):
    __slots__ = ("items", "pose")

    def __init__(self, items: list[_Node], pose: bool, line: int) -> None:
        self.items, self.pose, self.line = items, pose, line
        self.timed = any(i.timed for i in items)

    def ev(self, fr: _Frame) -> Any:
        vals = [i.ev(fr) for i in self.items]
        return VMPose(vals) if self.pose else vals

    def gev(self, fr: _Frame) -> Gen:
        vals = []
        for i in self.items:
            vals.append((yield from i.gev(fr)))
        return VMPose(vals) if self.pose else vals


def _index(container: Any, idx: Any, line: int) -> int:
    seq = container.v if isinstance(container, VMPose) else container
    if not isinstance(seq, list):
        raise URScriptRuntimeError(f"line {line}: {to_text(container)} cannot be indexed")
    if isinstance(idx, float) and idx.is_integer():
        idx = int(idx)
    if not isinstance(idx, int) or isinstance(idx, bool) or not 0 <= idx < len(seq):
        raise URScriptRuntimeError(f"line {line}: index {to_text(idx)} out of range")
    return idx


class _Index(_Node):
    __slots__ = ("target", "index")

    def __init__(self, target: _Node, index: _Node, line: int) -> None:
        self.target, self.index, self.line = target, index, line
        self.timed = target.timed or index.timed

    def ev(self, fr: _Frame) -> Any:
        c = self.target.ev(fr)
        i = _index(c, self.index.ev(fr), self.line)
        return (c.v if isinstance(c, VMPose) else c)[i]

    def gev(self, fr: _Frame) -> Gen:
        c = yield from self.target.gev(fr)
        i = _index(c, (yield from self.index.gev(fr)), self.line)
        return (c.v if isinstance(c, VMPose) else c)[i]


class _Unary(_Node):
    __slots__ = ("op", "operand")

    def __init__(self, op: str, operand: _Node, line: int) -> None:
        self.op, self.operand, self.line, self.timed = op, operand, line, operand.timed

    def _apply(self, v: Any) -> Any:
        if self.op == "not":
            return not _truth(v, "not")
        if self.op == "-":
            return _arith("*", -1, v) if not _is_num(v) else -v
        return v

    def ev(self, fr: _Frame) -> Any:
        return self._apply(self.operand.ev(fr))

    def gev(self, fr: _Frame) -> Gen:
        return self._apply((yield from self.operand.gev(fr)))


class _Binary(_Node):
    __slots__ = ("op", "left", "right")

    def __init__(self, op: str, left: _Node, right: _Node, line: int) -> None:
        self.op, self.left, self.right, self.line = op, left, right, line
        self.timed = left.timed or right.timed

    def _apply(self, a: Any, b: Any) -> Any:
        op = self.op
        if op in ("==", "!=", "<", ">", "<=", ">="):
            return _compare(op, a, b)
        if op == "xor":
            return _truth(a, "xor") != _truth(b, "xor")
        try:
            return _arith(op, a, b)
        except URScriptRuntimeError as exc:
            raise URScriptRuntimeError(f"line {self.line}: {exc}") from None

    def ev(self, fr: _Frame) -> Any:
        op = self.op
        if op == "and":
            return _truth(self.left.ev(fr), "and") and _truth(self.right.ev(fr), "and")
        if op == "or":
            return _truth(self.left.ev(fr), "or") or _truth(self.right.ev(fr), "or")
        return self._apply(self.left.ev(fr), self.right.ev(fr))

    def gev(self, fr: _Frame) -> Gen:
        a = yield from self.left.gev(fr)
        if self.op == "and":
            return _truth(a, "and") and _truth((yield from self.right.gev(fr)), "and")
        if self.op == "or":
            return _truth(a, "or") or _truth((yield from self.right.gev(fr)), "or")
        return self._apply(a, (yield from self.right.gev(fr)))


class _Call(_Node):
    __slots__ = ("name", "args", "kwargs", "obj")

    def __init__(
        self, name: str, args: list[_Node], kwargs: dict[str, _Node], line: int, obj: str | None
    ) -> None:
        self.name, self.args, self.kwargs, self.line, self.obj = name, args, kwargs, line, obj
        self.timed = True  # resolved after parsing (user functions and timed built-ins)

    def _args(self, fr: _Frame) -> tuple[list[Any], dict[str, Any]]:
        return [_copy(a.ev(fr)) for a in self.args], {
            k: _copy(v.ev(fr)) for k, v in self.kwargs.items()
        }

    def ev(self, fr: _Frame) -> Any:  # untimed: built-ins, RPC calls and pure user functions
        args, kwargs = self._args(fr)
        if self.obj is not None:
            return _rpc_call(fr, self.obj, self.name, args, self.line)
        func = fr.vm.functions.get(self.name)
        if func is not None:
            return fr.vm.call_user_plain(fr.thread, func, args, kwargs, self.line)
        return fr.vm.call_builtin(fr, self.name, args, kwargs, self.line)

    def gev(self, fr: _Frame) -> Gen:
        args = []
        for a in self.args:
            args.append(_copy((yield from a.gev(fr))))
        kwargs = {}
        for k, v in self.kwargs.items():
            kwargs[k] = _copy((yield from v.gev(fr)))
        if self.obj is not None:
            return _rpc_call(fr, self.obj, self.name, args, self.line)
        vm = fr.vm
        func = vm.functions.get(self.name)
        if func is not None:
            return (yield from vm.call_user(fr.thread, func, args, kwargs, self.line))
        timed = TIMED_BUILTINS.get(self.name)
        if timed is not None:
            return (yield from timed(vm, fr.thread, _bind(self.name, args, kwargs, self.line)))
        return vm.call_builtin(fr, self.name, args, kwargs, self.line)


class _Run(_Node):
    __slots__ = ("name",)

    def __init__(self, name: str, line: int) -> None:
        self.name, self.line, self.timed = name, line, False

    def ev(self, fr: _Frame) -> Any:
        return fr.vm.start_thread(self.name, self.line)


def _rpc_call(fr: _Frame, obj: str, method: str, args: list[Any], line: int) -> Any:
    handle = _Name(obj, line).ev(fr)
    if not isinstance(handle, RpcHandle):
        raise URScriptRuntimeError(f"line {line}: '{obj}' is not an rpc_factory handle")
    wire = [x.v if isinstance(x, VMPose) else x for x in args]
    try:
        return getattr(handle.proxy, method)(*wire)
    except Exception as exc:  # XML-RPC faults, socket errors
        raise URScriptRuntimeError(f"XML-RPC call {method} to {handle.url} failed: {exc}") from exc


# --- statements ----------------------------------------------------------------------------


class _Break(Exception):
    pass


class _Continue(Exception):
    pass


class _Return(Exception):
    def __init__(self, value: Any) -> None:
        self.value = value


class _Halt(Exception):
    pass


class _ThreadKilled(BaseException):
    pass


class _Stmt(ABC):
    __slots__ = ("line",)

    @abstractmethod
    def run(self, fr: _Frame) -> Gen:
        """Execute the statement, yielding where it uses time; every statement defines it."""


class _ExprStmt(_Stmt):
    __slots__ = ("expr",)

    def __init__(self, expr: _Node, line: int) -> None:
        self.expr, self.line = expr, line

    def run(self, fr: _Frame) -> Gen:
        if self.expr.timed:
            yield from self.expr.gev(fr)
        else:
            self.expr.ev(fr)

    def exec(self, fr: _Frame) -> None:
        self.expr.ev(fr)


class _Assign(_Stmt):
    __slots__ = ("name", "index", "value", "scope")

    def __init__(
        self, name: str, index: _Node | None, value: _Node, scope: str | None, line: int
    ) -> None:
        self.name, self.index, self.value, self.scope, self.line = name, index, value, scope, line

    def run(self, fr: _Frame) -> Gen:
        v = (yield from self.value.gev(fr)) if self.value.timed else self.value.ev(fr)
        self._store(fr, v)

    def exec(self, fr: _Frame) -> None:
        self._store(fr, self.value.ev(fr))

    def _store(self, fr: _Frame, v: Any) -> None:
        v = _copy(v)
        if self.index is not None:
            target = _Name(self.name, self.line).ev(fr)
            i = _index(target, self.index.ev(fr), self.line)
            if isinstance(target, VMPose):
                if not _is_num(v):
                    raise URScriptRuntimeError(f"line {self.line}: a pose holds numbers")
                target.v[i] = float(v)
            else:
                target[i] = v
            return
        n = self.name
        if self.scope == "global" or (self.scope is None and fr.top):
            fr.vm.globals[n] = v
            fr.locals.pop(n, None) if fr.top else None
        elif self.scope == "local" or n in fr.locals or n not in fr.vm.globals:
            fr.locals[n] = v
        else:
            fr.vm.globals[n] = v


class _If(_Stmt):
    __slots__ = ("branches", "orelse")

    def __init__(
        self, branches: list[tuple[_Node, list[_Stmt]]], orelse: list[_Stmt] | None, line: int
    ) -> None:
        self.branches, self.orelse, self.line = branches, orelse, line

    def run(self, fr: _Frame) -> Gen:
        for cond, body in self.branches:
            c = (yield from cond.gev(fr)) if cond.timed else cond.ev(fr)
            if _truth(c, f"line {cond.line}: if"):
                yield from _run_block(body, fr)
                return
        if self.orelse is not None:
            yield from _run_block(self.orelse, fr)

    def exec(self, fr: _Frame) -> None:
        for cond, body in self.branches:
            if _truth(cond.ev(fr), f"line {cond.line}: if"):
                _exec_block(body, fr)
                return
        if self.orelse is not None:
            _exec_block(self.orelse, fr)


class _While(_Stmt):
    __slots__ = ("cond", "body")

    def __init__(self, cond: _Node, body: list[_Stmt], line: int) -> None:
        self.cond, self.body, self.line = cond, body, line

    def run(self, fr: _Frame) -> Gen:
        th = fr.thread
        cond = self.cond
        while True:
            c = (yield from cond.gev(fr)) if cond.timed else cond.ev(fr)
            if not _truth(c, f"line {cond.line}: while"):
                return
            th.iterations += 1
            if th.iterations > INFINITE_LOOP_ITERATIONS:
                raise URScriptRuntimeError(
                    f"line {self.line}: Infinite loop detected (thread '{th.name}' used no "
                    "time in its frame)"
                )
            try:
                yield from _run_block(self.body, fr)
            except _Break:
                return
            except _Continue:
                continue

    def exec(self, fr: _Frame) -> None:
        th = fr.thread
        while _truth(self.cond.ev(fr), f"line {self.cond.line}: while"):
            th.iterations += 1
            if th.iterations > INFINITE_LOOP_ITERATIONS:
                raise URScriptRuntimeError(
                    f"line {self.line}: Infinite loop detected (thread '{th.name}' used no "
                    "time in its frame)"
                )
            try:
                _exec_block(self.body, fr)
            except _Break:
                return
            except _Continue:
                continue


class _Simple(_Stmt):
    __slots__ = ("kind", "expr")

    def __init__(self, kind: str, expr: _Node | None, line: int) -> None:
        self.kind, self.expr, self.line = kind, expr, line

    def run(self, fr: _Frame) -> Gen:
        k = self.kind
        if k == "return":
            v = None
            if self.expr is not None:
                v = (yield from self.expr.gev(fr)) if self.expr.timed else self.expr.ev(fr)
            raise _Return(v)
        if k == "break":
            raise _Break()
        if k == "continue":
            raise _Continue()
        if k == "halt":
            raise _Halt()
        if k == "enter_critical":
            fr.thread.critical += 1
        elif k == "exit_critical":
            fr.thread.critical = max(0, fr.thread.critical - 1)
        elif k in ("kill", "join"):
            assert self.expr is not None
            h = self.expr.ev(fr)
            if k == "kill":
                fr.vm.kill(h, fr.thread)
            else:
                yield from fr.vm.join(h, fr.thread, self.line)

    def exec(self, fr: _Frame) -> None:
        for _ in self.run(fr):  # never a join here (a join makes the function timed)
            raise AssertionError("a pure function used time")


def _run_block(body: list[_Stmt], fr: _Frame) -> Gen:
    for st in body:
        yield from st.run(fr)


def _exec_block(body: list[_Stmt], fr: _Frame) -> None:
    for st in body:
        st.exec(fr)  # type: ignore[attr-defined]


def _stmts_timed(stmts: list[_Stmt]) -> bool:
    """True if running ``stmts`` may use time (after :func:`_resolve_timed`)."""
    for st in stmts:
        if isinstance(st, _ExprStmt) and st.expr.timed:
            return True
        if isinstance(st, _Assign) and (
            st.value.timed or (st.index is not None and st.index.timed)
        ):
            return True
        if isinstance(st, _If) and (
            any(c.timed or _stmts_timed(b) for c, b in st.branches)
            or (st.orelse is not None and _stmts_timed(st.orelse))
        ):
            return True
        if isinstance(st, _While) and (st.cond.timed or _stmts_timed(st.body)):
            return True
        if isinstance(st, _Simple) and (
            st.kind == "join" or (st.expr is not None and st.expr.timed)
        ):
            return True
    return False


@dataclass
class _Func:
    name: str
    params: list[tuple[str, _Node | None]]
    body: list[_Stmt]
    is_thread: bool
    line: int
    #: No statement uses time: called without the generator machinery (much faster).
    pure: bool = False


# --- parser --------------------------------------------------------------------------------


class _Parser:
    def __init__(self, toks: list[_Tok], program: str) -> None:
        self.toks = toks
        self.i = 0
        self.program = program
        self.functions: dict[str, _Func] = {}
        self.calls: list[_Call] = []
        self.runs: list[_Run] = []

    def error(self, msg: str, tok: _Tok | None = None) -> URScriptCompileError:
        tok = tok or self.peek()
        return URScriptCompileError(msg, tok.line, tok.text, self.program)

    def peek(self, k: int = 0) -> _Tok:
        return self.toks[min(self.i + k, len(self.toks) - 1)]

    def next(self) -> _Tok:
        t = self.toks[self.i]
        self.i += 1
        return t

    def at(self, kind: str, text: str | None = None, k: int = 0) -> bool:
        t = self.peek(k)
        return t.kind == kind and (text is None or t.text == text)

    def expect(self, kind: str, text: str | None = None) -> _Tok:
        if not self.at(kind, text):
            t = self.peek()
            raise self.error(f"expected {text or kind}, got {t.text or 'end of program'!r}")
        return self.next()

    # statements
    def block(self, stops: tuple[str, ...]) -> list[_Stmt]:
        out: list[_Stmt] = []
        while not (self.peek().kind == "kw" and self.peek().text in stops):
            if self.at("eof"):
                raise self.error(f"missing {' / '.join(repr(s) for s in stops)}")
            st = self.statement()
            if st is not None:
                out.append(st)
        return out

    def funcdef(self, is_thread: bool) -> None:
        start = self.next()
        name = self.expect("name").text
        self.expect("op", "(")
        params: list[tuple[str, _Node | None]] = []
        while not self.at("op", ")"):
            pname = self.expect("name").text
            default = None
            if self.at("op", "="):
                self.next()
                default = self.expr()
            params.append((pname, default))
            if not self.at("op", ")"):
                self.expect("op", ",")
        self.next()
        self.expect("op", ":")
        if is_thread and params:
            raise self.error("a thread takes no parameters", start)
        body = self.block(("end",))
        self.next()
        if name in self.functions:
            raise self.error(f"'{name}' is defined twice", start)
        self.functions[name] = _Func(name, params, body, is_thread, start.line)

    def statement(self) -> _Stmt | None:
        t = self.peek()
        line = t.line
        if t.kind == "kw":
            kw = t.text
            if kw in ("def", "thread"):
                self.funcdef(kw == "thread")
                return None
            if kw == "if":
                self.next()
                branches = [(self.expr(), self._colon_block(("elif", "else", "end")))]
                orelse = None
                while True:
                    k = self.next()
                    if k.text == "elif":
                        branches.append((self.expr(), self._colon_block(("elif", "else", "end"))))
                    elif k.text == "else":
                        orelse = self._colon_block(("end",))
                        self.expect("kw", "end")
                        break
                    else:
                        break
                return _If(branches, orelse, line)
            if kw == "while":
                self.next()
                cond = self.expr()
                body = self._colon_block(("end",))
                self.expect("kw", "end")
                return _While(cond, body, line)
            if kw == "return":
                self.next()
                value = None if self._ends_statement() else self.expr()
                return _Simple("return", value, line)
            if kw in ("break", "continue", "halt", "enter_critical", "exit_critical"):
                self.next()
                return _Simple(kw, None, line)
            if kw in ("kill", "join"):
                self.next()
                return _Simple(kw, self.expr(), line)
            if kw in ("global", "local"):
                self.next()
                return self._assignment(kw, line)
            raise self.error(f"unexpected '{kw}'")
        if t.kind == "name" and (self.at("op", "=", 1) or self.at("op", "[", 1)):
            return self._assignment(None, line)
        expr = self.expr()
        if not isinstance(expr, _Call):
            raise self.error("a statement must be an assignment or a call", t)
        return _ExprStmt(expr, line)

    def _ends_statement(self) -> bool:
        t = self.peek()
        return t.kind == "eof" or (t.kind == "kw" and t.text not in ("not", "True", "False"))

    def _colon_block(self, stops: tuple[str, ...]) -> list[_Stmt]:
        self.expect("op", ":")
        return self.block(stops)

    def _assignment(self, scope: str | None, line: int) -> _Stmt:
        name = self.expect("name").text
        index = None
        if self.at("op", "["):
            self.next()
            index = self.expr()
            self.expect("op", "]")
        self.expect("op", "=")
        if self.at("kw", "run"):
            self.next()
            tname = self.expect("name").text
            self.expect("op", "(")
            self.expect("op", ")")
            run = _Run(tname, line)
            self.runs.append(run)
            value: _Node = run
        else:
            value = self.expr()
        return _Assign(name, index, value, scope, line)

    # expressions (precedence: or/xor < and < not < comparison < + - < * / % < unary)
    def expr(self) -> _Node:
        left = self._and()
        while self.at("kw", "or") or self.at("kw", "xor"):
            op = self.next()
            left = _Binary(op.text, left, self._and(), op.line)
        return left

    def _and(self) -> _Node:
        left = self._not()
        while self.at("kw", "and"):
            op = self.next()
            left = _Binary("and", left, self._not(), op.line)
        return left

    def _not(self) -> _Node:
        if self.at("kw", "not"):
            op = self.next()
            return _Unary("not", self._not(), op.line)
        return self._cmp()

    def _cmp(self) -> _Node:
        left = self._add()
        while self.peek().kind == "op" and self.peek().text in ("==", "!=", "<", ">", "<=", ">="):
            op = self.next()
            left = _Binary(op.text, left, self._add(), op.line)
        return left

    def _add(self) -> _Node:
        left = self._mul()
        while self.peek().kind == "op" and self.peek().text in ("+", "-"):
            op = self.next()
            left = _Binary(op.text, left, self._mul(), op.line)
        return left

    def _mul(self) -> _Node:
        left = self._unary()
        while self.peek().kind == "op" and self.peek().text in ("*", "/", "%"):
            op = self.next()
            left = _Binary(op.text, left, self._unary(), op.line)
        return left

    def _unary(self) -> _Node:
        if self.peek().kind == "op" and self.peek().text in ("-", "+"):
            op = self.next()
            operand = self._unary()
            if isinstance(operand, _Const) and _is_num(operand.value):
                return _Const(-operand.value if op.text == "-" else operand.value, op.line)
            return _Unary(op.text, operand, op.line)
        return self._postfix()

    def _postfix(self) -> _Node:
        node = self._atom()
        while self.at("op", "["):
            t = self.next()
            for idx in self._items("]"):  # m[i, j] is row i, column j of a matrix
                node = _Index(node, idx, t.line)
        return node

    def _items(self, close: str) -> list[_Node]:
        items: list[_Node] = []
        while not self.at("op", close):
            items.append(self.expr())
            if not self.at("op", close):
                self.expect("op", ",")
        self.next()
        return items

    def _atom(self) -> _Node:
        t = self.next()
        if t.kind == "num":
            v: Any = float(t.text) if any(c in t.text for c in ".eE") else int(t.text)
            return _Const(v, t.line)
        if t.kind == "str":
            return _Const(t.text[1:-1], t.line)
        if t.kind == "kw" and t.text in ("True", "False"):
            return _Const(t.text == "True", t.line)
        if t.kind == "op" and t.text == "(":
            e = self.expr()
            self.expect("op", ")")
            return e
        if t.kind == "op" and t.text == "[":
            return _ListLit(self._items("]"), False, t.line)
        if t.kind == "name":
            if t.text == "p" and self.at("op", "["):
                save = self.i
                self.next()
                items = self._items("]")
                if len(items) == 6:
                    return _ListLit(items, True, t.line)
                if len(items) != 1:
                    raise self.error(f"a pose needs 6 values, got {len(items)}", t)
                self.i = save  # p[i]: indexing a variable named p
            if self.at("op", "."):
                self.next()
                method = self.expect("name").text
                self.expect("op", "(")
                args, kwargs = self._call_args()
                call = _Call(method, args, kwargs, t.line, t.text)
                call.timed = False
                return call
            if self.at("op", "("):
                self.next()
                args, kwargs = self._call_args()
                call = _Call(t.text, args, kwargs, t.line, None)
                self.calls.append(call)
                return call
            return _Name(t.text, t.line)
        raise self.error(f"unexpected {t.text or 'end of program'!r}", t)

    def _call_args(self) -> tuple[list[_Node], dict[str, _Node]]:
        args: list[_Node] = []
        kwargs: dict[str, _Node] = {}
        while not self.at("op", ")"):
            if self.at("name") and self.at("op", "=", 1):
                key = self.next().text
                self.next()
                kwargs[key] = self.expr()
            else:
                if kwargs:
                    raise self.error("positional argument after a named one")
                args.append(self.expr())
            if not self.at("op", ")"):
                self.expect("op", ",")
        self.next()
        return args, kwargs


def _resolve_timed(node: Any, functions: dict[str, _Func]) -> bool:
    """Set ``timed`` bottom-up: a call is timed if it calls a user function or a timed
    built-in (or has a timed argument)."""
    if isinstance(node, _Call):
        args_timed = [_resolve_timed(a, functions) for a in node.args] + [
            _resolve_timed(v, functions) for v in node.kwargs.values()
        ]
        if node.obj is not None:
            node.timed = any(args_timed)
        else:
            f = functions.get(node.name)
            node.timed = (
                (f is not None and not f.pure) or node.name in TIMED_BUILTINS or any(args_timed)
            )
        return node.timed
    if isinstance(node, _ListLit):
        node.timed = any([_resolve_timed(i, functions) for i in node.items])
    elif isinstance(node, _Index):
        node.timed = any(
            [_resolve_timed(node.target, functions), _resolve_timed(node.index, functions)]
        )
    elif isinstance(node, _Unary):
        node.timed = _resolve_timed(node.operand, functions)
    elif isinstance(node, _Binary):
        node.timed = any(
            [_resolve_timed(node.left, functions), _resolve_timed(node.right, functions)]
        )
    elif isinstance(node, _Node):
        return node.timed
    return bool(getattr(node, "timed", False))


def _walk_stmts(stmts: list[_Stmt], functions: dict[str, _Func]) -> None:
    for st in stmts:
        if isinstance(st, _ExprStmt):
            _resolve_timed(st.expr, functions)
        elif isinstance(st, _Assign):
            _resolve_timed(st.value, functions)
            if st.index is not None:
                _resolve_timed(st.index, functions)
        elif isinstance(st, _If):
            for cond, body in st.branches:
                _resolve_timed(cond, functions)
                _walk_stmts(body, functions)
            if st.orelse:
                _walk_stmts(st.orelse, functions)
        elif isinstance(st, _While):
            _resolve_timed(st.cond, functions)
            _walk_stmts(st.body, functions)
        elif isinstance(st, _Simple) and st.expr is not None:
            _resolve_timed(st.expr, functions)


@dataclass
class VMProgram:
    """A compiled URScript program (any ``def``/``sec``); :meth:`run` executes it on a host.

    Attributes
    ----------
    name, kind, text : str
        ``def``/``sec`` name, kind and the submitted text.
    functions : dict
        Functions and threads defined in the program.
    globals : dict
        Global variables while (and after) it runs.
    trace : list, optional
        Set to a list to record ``(frame, thread name, event)`` for tests (textmsg lines and
        motion starts).
    """

    name: str
    kind: str
    text: str
    body: list[_Stmt]
    functions: dict[str, _Func]
    globals: dict[str, Any] = field(default_factory=dict)
    trace: list[tuple[int, str, str]] | None = None

    @property
    def moves(self) -> bool:
        return True

    # --- execution state (per run) ---
    def _reset(self, host: Any, token: ProgramToken) -> None:
        self.host = host
        self.token = token
        self.globals = {}
        self.threads: list[_UThread] = []
        self.frame_no = 0
        self.next_id = 1
        self.motion_owner: _UThread | None = None
        self.motion_seq = 0
        self.velocity: tuple[_UThread, NDArray[np.float64], float, NDArray[np.float64]] | None = (
            None
        )
        self.tcp_target_speed = np.zeros(6)
        self.velocity_frame = 0
        self.halted = False
        self.waypoint: NDArray[np.float64] | None = None  # goal joints of the last move

    def run(self, host: Any, token: ProgramToken) -> None:
        """Run to the end on ``host``; raises ProgramCancelled or URScriptRuntimeError."""
        self._reset(host, token)
        main = _UThread(self, "main", None)
        self.threads.append(main)
        try:
            frame = -1
            while main.alive and not self.halted:
                frame = host.vm_wait_frame(frame, token, self.kind == "sec")
                self.frame_no = frame
                self._apply_velocity()
                self._run_frame()
        finally:
            for th in self.threads:
                th.close()
            if self.velocity is not None or self.motion_owner is not None:
                self.velocity = None
                self.motion_owner = None

    def run_frames(self, host: Any, token: ProgramToken, frames: int) -> bool:
        """Test helper: run at most ``frames`` frames without waiting for a clock (the host's
        ``vm_wait_frame`` is not used); True if the main thread ended."""
        self._reset(host, token)
        main = _UThread(self, "main", None)
        self.threads.append(main)
        for f in range(frames):
            self.frame_no = f
            self._apply_velocity()
            self._run_frame()
            if hasattr(host, "advance"):
                host.advance()
            if not main.alive or self.halted:
                break
        done = not main.alive or self.halted
        for th in self.threads:
            th.close()
        return done

    def _run_frame(self) -> None:
        for th in self.threads:
            th.iterations = 0
        i = 0
        while i < len(self.threads):
            crit = [t for t in self.threads if t.alive and t.critical > 0]
            th = self.threads[i]
            i += 1
            if not th.alive or th.frame_done == self.frame_no:
                continue
            if crit and th is not crit[0]:
                continue
            th.step()
            if th.error is not None:
                err = th.error
                raise err
            if th.critical > 0 and th.alive:
                # it yielded inside a critical section: nobody else runs this frame
                break
        self.threads = [t for t in self.threads if t.alive or t.name == "main"]

    # --- threads ---
    def start_thread(self, name: str, line: int) -> ThreadHandle:
        func = self.functions.get(name)
        if func is None or not func.is_thread:
            raise URScriptRuntimeError(f"line {line}: '{name}' is not a thread")
        th = _UThread(self, name, func)
        self.threads.append(th)
        self.record(f"run {name}")
        return ThreadHandle(th)

    def kill(self, h: Any, by: _UThread) -> None:
        if not isinstance(h, ThreadHandle) or not h.thread.alive:
            return  # kill 0 / a finished thread: nothing to do (ur_rtde relies on it)
        th = h.thread
        if th is by:
            raise _ThreadKilled()
        self.record(f"kill {th.name}")
        th.close()
        self._release_motion(th)

    def join(self, h: Any, by: _UThread, line: int) -> Gen:
        if not isinstance(h, ThreadHandle):
            raise URScriptRuntimeError(f"line {line}: join needs a thread")
        while h.thread.alive:
            yield

    def _release_motion(self, th: _UThread) -> None:
        if self.motion_owner is th:
            self.motion_owner = None
            self.motion_seq += 1
            if self.velocity is not None and self.velocity[0] is th:
                self.velocity = None
            self.host.vm_hold()

    def record(self, event: str, thread: _UThread | None = None) -> None:
        if self.trace is not None:
            th = thread or _CURRENT.get("thread")
            self.trace.append((self.frame_no, th.name if th else "?", event))

    # --- calls ---
    def call_user(
        self, caller: _UThread, func: _Func, args: list[Any], kwargs: dict[str, Any], line: int
    ) -> Gen:
        if func.is_thread:
            raise URScriptRuntimeError(f"line {line}: '{func.name}' is a thread: use run")
        if len(args) > len(func.params):
            raise URScriptRuntimeError(f"line {line}: too many arguments to {func.name}")
        fr = _Frame(self, caller, False)
        for (pname, _default), value in zip(func.params, args):
            fr.locals[pname] = value
        for pname, default in func.params[len(args) :]:
            if pname in kwargs:
                fr.locals[pname] = kwargs.pop(pname)
            elif default is not None:
                fr.locals[pname] = default.ev(fr)
            else:
                raise URScriptRuntimeError(f"line {line}: {func.name} needs '{pname}'")
        if kwargs:
            raise URScriptRuntimeError(f"line {line}: {func.name} has no parameter {kwargs}")
        try:
            yield from _run_block(func.body, fr)
        except _Return as r:
            return r.value
        return None

    def call_user_plain(
        self, caller: _UThread, func: _Func, args: list[Any], kwargs: dict[str, Any], line: int
    ) -> Any:
        """Call a pure function (no statement uses time) without generators."""
        if func.is_thread:
            raise URScriptRuntimeError(f"line {line}: '{func.name}' is a thread: use run")
        params = func.params
        if len(args) > len(params):
            raise URScriptRuntimeError(f"line {line}: too many arguments to {func.name}")
        fr = _Frame(self, caller, False)
        loc = fr.locals
        for (pname, _default), value in zip(params, args):
            loc[pname] = value
        for pname, default in params[len(args) :]:
            if pname in kwargs:
                loc[pname] = kwargs.pop(pname)
            elif default is not None:
                loc[pname] = default.ev(fr)
            else:
                raise URScriptRuntimeError(f"line {line}: {func.name} needs '{pname}'")
        if kwargs:
            raise URScriptRuntimeError(f"line {line}: {func.name} has no parameter {kwargs}")
        try:
            _exec_block(func.body, fr)
        except _Return as r:
            return r.value
        return None

    def call_builtin(
        self, fr: _Frame, name: str, args: list[Any], kwargs: dict[str, Any], line: int
    ) -> Any:
        f = BUILTINS.get(name)
        if f is None:
            raise URScriptRuntimeError(
                f"line {line}: {name}() is not supported by the simulated controller"
            )
        return f(self, fr, _bind(name, args, kwargs, line))

    def _apply_velocity(self) -> None:
        """Integrate the active speedj/speedl command by one frame."""
        if self.velocity is None:
            return
        owner, target, acc, current = self.velocity
        dt = self.host.dt
        # the time since the last update: one frame, or more when frames were missed
        elapsed = max(1, self.frame_no - self.velocity_frame) * dt
        self.velocity_frame = self.frame_no
        diff = target - current
        lead = float(np.max(np.abs(diff)))
        step = acc * elapsed
        if lead <= step or lead < 1e-12:
            current = target.copy()
        else:
            current = current + diff * (step / lead)
        self.velocity = (owner, target, acc, current)
        st = self.host.vm_state()
        q0 = st["q_ref"]
        # On at the commanded speed: the next frame replaces it, and frames the program misses
        # (a loaded machine) do not slow the arm down (VELOCITY_HORIZON_S at most).
        times = np.array([0.0, max(2 * dt, VELOCITY_HORIZON_S)])
        self.host.vm_follow(JointTrajectory(times, q0[None, :] + times[:, None] * current))


_CURRENT: dict[str, Any] = {}


class _UThread:
    """One URScript thread: a generator advanced one frame at a time."""

    def __init__(self, vm: VMProgram, name: str, func: _Func | None) -> None:
        self.vm = vm
        self.name = name
        self.ident = vm.next_id
        vm.next_id += 1
        self.critical = 0
        self.iterations = 0
        self.frame_done = -1
        self.alive = True
        self.error: BaseException | None = None
        fr = _Frame(vm, self, func is None)
        body = vm.body if func is None else func.body
        self.gen: Iterator[None] = self._body(body, fr)

    def _body(self, body: list[_Stmt], fr: _Frame) -> Gen:
        try:
            yield from _run_block(body, fr)
        except _Halt:
            self.vm.halted = True  # halt ends the program, from any thread
        except (_Return, _ThreadKilled):
            pass

    def step(self) -> None:
        _CURRENT["thread"] = self
        try:
            next(self.gen)
            self.frame_done = self.vm.frame_no
        except StopIteration:
            self.alive = False
            self.vm._release_motion(self) if self.vm.motion_owner is self else None
        except (URScriptRuntimeError, ProgramCancelled) as exc:
            self.alive = False
            self.error = exc
        except _Halt:
            self.alive = False
        except (_Break, _Continue):
            self.alive = False
            self.error = URScriptRuntimeError("break/continue outside a loop")
        except Exception as exc:  # a built-in got values of the wrong type
            self.alive = False
            self.error = URScriptRuntimeError(f"thread '{self.name}': {exc}")
        finally:
            _CURRENT.pop("thread", None)
        if self.name == "main" and not self.alive and self.error is None:
            pass

    def close(self) -> None:
        if self.alive:
            self.alive = False
            try:
                self.gen.close()  # type: ignore[attr-defined]
            except Exception:
                pass


# --- argument binding ------------------------------------------------------------------------

#: Positional parameter names of the built-ins (for named arguments).
SIGNATURES: dict[str, tuple[str, ...]] = {
    "movej": ("q", "a", "v", "t", "r"),
    "movel": ("pose", "a", "v", "t", "r"),
    "movep": ("pose", "a", "v", "r"),
    "speedj": ("qd", "a", "t"),
    "speedl": ("xd", "a", "t", "aRot"),
    "servoj": ("q", "a", "v", "t", "lookahead_time", "gain"),
    "servol": ("pose", "a", "v", "t", "lookahead_time", "gain"),
    "stopj": ("a",),
    "stopl": ("a", "aRot"),
    "sleep": ("t",),
    "sync": (),
    "textmsg": ("s1", "s2"),
    "get_inverse_kin": ("x", "qnear", "maxPositionError", "maxOrientationError", "tcp"),
    "get_inverse_kin_has_solution": (
        "pose",
        "qnear",
        "maxPositionError",
        "maxOrientationError",
        "tcp",
    ),
    "get_forward_kin": ("q", "tcp"),
    "interpolate_pose": ("p_from", "p_to", "alpha"),
    "tool_contact": ("direction",),
    "set_payload": ("m", "cog"),
    "set_target_payload": ("m", "cog", "inertia"),
    "freedrive_mode": ("freeAxes", "feature"),
    "rtde_set_watchdog": ("variable_name", "min_frequency", "action"),
    "force_mode": ("task_frame", "selection_vector", "wrench", "type", "limits"),
}


def _bind(name: str, args: list[Any], kwargs: dict[str, Any], line: int) -> dict[str, Any]:
    sig = SIGNATURES.get(name)
    if sig is None:
        out: dict[str, Any] = {str(i): a for i, a in enumerate(args)}
        out.update(kwargs)
        out["_n"] = len(args)
        out["_line"] = line
        return out
    if len(args) > len(sig):
        raise URScriptRuntimeError(f"line {line}: {name} takes at most {len(sig)} arguments")
    out = dict(zip(sig, args))
    for k, v in kwargs.items():
        if k not in sig:
            raise URScriptRuntimeError(f"line {line}: {name} has no parameter '{k}'")
        out[k] = v
    for i, k in enumerate(sig):
        if k in out:
            out[str(i)] = out[k]
    out["_n"] = len(args) + len(kwargs)
    out["_line"] = line
    return out


def _arg(b: dict[str, Any], i: int, default: Any = None) -> Any:
    return b.get(str(i), default)


def _f(v: Any, what: str) -> float:
    if not _is_num(v):
        raise URScriptRuntimeError(f"{what}: expected a number, got {to_text(v)}")
    return float(v)


def _vec6(v: Any, what: str) -> NDArray[np.float64]:
    seq = v.v if isinstance(v, VMPose) else v
    if not isinstance(seq, list) or len(seq) != 6 or not all(_is_num(x) for x in seq):
        raise URScriptRuntimeError(f"{what}: expected 6 numbers, got {to_text(v)}")
    out = np.array(seq, dtype=np.float64)
    if not np.all(np.isfinite(out)):
        raise URScriptRuntimeError(f"{what}: non-finite value in {to_text(v)}")
    return out


def _pose_m(v: Any, what: str) -> NDArray[np.float64]:
    return kin.pose_vector_to_matrix(_vec6(v, what))


def _m_pose(m: NDArray[Any]) -> VMPose:
    return VMPose(kin.matrix_to_pose_vector(m))


# --- timed built-ins (generators) --------------------------------------------------------------


def _motion(
    vm: VMProgram, th: _UThread, plan: Callable[[NDArray[np.float64]], JointTrajectory], what: str
) -> Gen:
    """Plan from the reference joints, follow, one frame per control step until done."""
    host = vm.host
    while True:
        epoch = host.vm_interrupts()
        try:
            traj = plan(host.vm_state()["q_ref"])
        except kin.IKError as exc:
            raise URScriptRuntimeError(f"{what}: inverse kinematics failed: {exc}") from exc
        vm.velocity = None
        vm.motion_owner = th
        vm.motion_seq += 1
        seq = vm.motion_seq
        vm.waypoint = traj.goal
        host.vm_follow(traj)
        vm.record(f"{what} start")
        replan = False
        while True:
            yield
            if vm.motion_seq != seq:
                return  # another thread took the arm
            if host.vm_interrupts() != epoch:
                replan = True  # paused / protective stop: re-plan from where the arm is
                break
            if not host.vm_moving():
                break
        if not replan:
            if vm.motion_owner is th:
                vm.motion_owner = None
            vm.record(f"{what} done")
            return


def _move_params(
    b: dict[str, Any], defaults: dict[str, float], what: str
) -> tuple[float, float, float]:
    a = _f(b.get("a", defaults["a"]), f"{what} a")
    v = _f(b.get("v", defaults["v"]), f"{what} v")
    t = _f(b.get("t", defaults["t"]), f"{what} t")
    if a <= 0 or v <= 0 or t < 0:
        raise URScriptRuntimeError(f"{what}: a and v must be > 0 and t >= 0")
    return a, v, t


def _b_movej(vm: VMProgram, th: _UThread, b: dict[str, Any]) -> Gen:
    a, v, t = _move_params(b, MOVEJ_DEFAULTS, "movej")
    target = b.get("q")
    tcp = vm.host.vm_state()["tcp"]
    vec = _vec6(target, "movej")

    def plan(q_ref: NDArray[np.float64]) -> JointTrajectory:
        goal = vec
        if isinstance(target, VMPose):
            goal = kin.inverse_kinematics(
                kin.pose_vector_to_matrix(vec) @ np.linalg.inv(tcp), q_ref
            )
        return plan_movej(q_ref, goal, a=a, v=v, t=t)

    yield from _motion(vm, th, plan, "movej")


def _b_movel(vm: VMProgram, th: _UThread, b: dict[str, Any], what: str = "movel") -> Gen:
    a, v, t = _move_params(b, MOVEL_DEFAULTS if what != "movep" else {**MOVEL_DEFAULTS}, what)
    target = b.get("pose")
    tcp = vm.host.vm_state()["tcp"]
    vec = _vec6(target, what)

    def plan(q_ref: NDArray[np.float64]) -> JointTrajectory:
        goal = vec
        if not isinstance(target, VMPose):
            goal = kin.matrix_to_pose_vector(kin.forward_kinematics(vec) @ tcp)
        return plan_movel(q_ref, goal, a=a, v=v, t=t, tcp=tcp)

    yield from _motion(vm, th, plan, what)


def _b_movep(vm: VMProgram, th: _UThread, b: dict[str, Any]) -> Gen:
    # movep keeps a constant tool speed through blends; without blending it is a movel.
    yield from _b_movel(vm, th, {**b, "t": 0.0}, "movep")


def _b_sleep(vm: VMProgram, th: _UThread, b: dict[str, Any]) -> Gen:
    t = _f(b.get("t"), "sleep")
    if t < 0:
        raise URScriptRuntimeError(f"sleep: negative time {t}")
    frames = max(1, int(math.ceil(t / vm.host.dt - 1e-9)))
    for _ in range(frames):
        yield


def _b_sync(vm: VMProgram, th: _UThread, b: dict[str, Any]) -> Gen:
    yield


def _speed(vm: VMProgram, th: _UThread, qd: NDArray[np.float64], a: float, t: float | None) -> Gen:
    if a <= 0:
        raise URScriptRuntimeError("speed: acceleration must be > 0")
    current = vm.velocity[3] if vm.velocity is not None else vm.host.vm_state()["qd_ref"]
    if vm.motion_owner is not th or vm.velocity is None:
        vm.motion_seq += 1
    vm.motion_owner = th
    if vm.velocity is None:
        vm.velocity_frame = vm.frame_no
    vm.velocity = (th, qd, a, np.asarray(current, dtype=np.float64))
    seq = vm.motion_seq
    dt = vm.host.dt
    frames = None if t is None else max(1, int(round(t / dt)))
    n = 0
    while True:
        yield
        n += 1
        if vm.motion_seq != seq or vm.velocity is None:
            return
        if frames is not None and n >= frames:
            return
        if frames is None and np.allclose(vm.velocity[3], qd, atol=1e-12):
            return


def _b_speedj(vm: VMProgram, th: _UThread, b: dict[str, Any]) -> Gen:
    qd = _vec6(b.get("qd"), "speedj")
    a = _f(b.get("a"), "speedj a")
    t = b.get("t")
    yield from _speed(vm, th, qd, a, None if t is None else _f(t, "speedj t"))


def _b_speedl(vm: VMProgram, th: _UThread, b: dict[str, Any]) -> Gen:
    xd = _vec6(b.get("xd"), "speedl")
    a = _f(b.get("a"), "speedl a")
    st = vm.host.vm_state()
    jac = _jacobian_tcp(st["q_ref"], st["tcp"])
    qd = np.asarray(np.linalg.lstsq(jac, xd, rcond=None)[0], dtype=np.float64)
    t = b.get("t")
    vm.tcp_target_speed = xd
    yield from _speed(vm, th, qd, a, None if t is None else _f(t, "speedl t"))


def _jacobian_tcp(q: NDArray[np.float64], tcp: NDArray[np.float64]) -> NDArray[np.float64]:
    eps = 1e-6
    t0 = kin.forward_kinematics(q) @ tcp
    jac = np.zeros((6, 6))
    for i in range(6):
        dq = q.copy()
        dq[i] += eps
        t1 = kin.forward_kinematics(dq) @ tcp
        jac[:3, i] = (t1[:3, 3] - t0[:3, 3]) / eps
        m = np.eye(4)
        m[:3, :3] = t1[:3, :3] @ t0[:3, :3].T
        jac[3:, i] = kin.matrix_to_pose_vector(m)[3:] / eps
    return jac


def _b_servoj(vm: VMProgram, th: _UThread, b: dict[str, Any]) -> Gen:
    q = _vec6(b.get("q"), "servoj")
    dt = vm.host.dt
    t = _f(b.get("t", dt), "servoj t")
    if t <= 0:
        raise URScriptRuntimeError("servoj: t must be > 0")
    frames = max(1, int(round(t / dt)))
    q0 = vm.host.vm_state()["q_ref"]
    times = np.arange(frames + 1) * dt
    w = (times / times[-1])[:, None]
    vm.velocity = None
    vm.motion_owner = th
    vm.motion_seq += 1
    seq = vm.motion_seq
    vm.host.vm_follow(JointTrajectory(times, q0[None, :] + w * (q - q0)[None, :]))
    for _ in range(frames):
        yield
        if vm.motion_seq != seq:
            return


def _b_servol(vm: VMProgram, th: _UThread, b: dict[str, Any]) -> Gen:
    st = vm.host.vm_state()
    t_goal = _pose_m(b.get("pose"), "servol") @ np.linalg.inv(st["tcp"])
    try:
        q = kin.inverse_kinematics(t_goal, st["q_ref"])
    except kin.IKError as exc:
        raise URScriptRuntimeError(f"servol: inverse kinematics failed: {exc}") from exc
    yield from _b_servoj(vm, th, {**b, "q": list(q)})


def _b_stop(vm: VMProgram, th: _UThread, b: dict[str, Any], what: str) -> Gen:
    a = _f(b.get("a"), what)
    if not a > 0:
        raise URScriptRuntimeError(f"{what}: deceleration must be > 0, got {a}")
    host = vm.host
    st = host.vm_state()
    qd = vm.velocity[3] if vm.velocity is not None else np.asarray(st["qd_ref"])
    vm.velocity = None
    vm.motion_seq += 1
    vm.motion_owner = th
    seq = vm.motion_seq
    lead = float(np.max(np.abs(qd)))
    if lead < 1e-9:
        host.vm_hold()
        vm.motion_owner = None
        yield
        return
    if what == "stopl":
        a = a * 2.0  # tool deceleration (m/s^2) applied in joint space: the idealised stop
    t_stop = lead / a
    n = max(1, int(math.ceil(t_stop / host.dt)))
    times = np.linspace(0.0, n * host.dt, n + 1)
    tt = np.minimum(times, t_stop)[:, None]
    pos = st["q_ref"][None, :] + qd[None, :] * (tt - tt**2 / (2 * t_stop))
    host.vm_follow(JointTrajectory(times, pos))
    vm.record(f"{what} start")
    while True:
        yield
        if vm.motion_seq != seq or not host.vm_moving():
            break
    if vm.motion_owner is th:
        vm.motion_owner = None


TIMED_BUILTINS: dict[str, Callable[[VMProgram, _UThread, dict[str, Any]], Gen]] = {
    "movej": _b_movej,
    "movel": _b_movel,
    "movep": _b_movep,
    "sleep": _b_sleep,
    "sync": _b_sync,
    "speedj": _b_speedj,
    "speedl": _b_speedl,
    "servoj": _b_servoj,
    "servol": _b_servol,
    "stopj": lambda vm, th, b: _b_stop(vm, th, b, "stopj"),
    "stopl": lambda vm, th, b: _b_stop(vm, th, b, "stopl"),
}


# --- untimed built-ins -------------------------------------------------------------------------

B = Callable[[VMProgram, _Frame, dict[str, Any]], Any]


def _reg_index(b: dict[str, Any], hi: int = 48) -> int:
    n = _arg(b, 0)
    if isinstance(n, float) and n.is_integer():
        n = int(n)
    if not isinstance(n, int) or isinstance(n, bool) or not 0 <= n < hi:
        raise URScriptRuntimeError(f"line {b['_line']}: bad register index {to_text(n)}")
    return n


def _b_textmsg(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> None:
    text = to_text(b.get("s1", "")) + (to_text(b["s2"]) if "s2" in b else "")
    vm.record(f"textmsg {text}", fr.thread)
    vm.host.log("INFO", text, "URControl")


def _b_write_int(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> None:
    n, v = _reg_index(b), _arg(b, 1)
    if isinstance(v, float) and v.is_integer():
        v = int(v)
    if not isinstance(v, int) or isinstance(v, bool) or not -(2**31) <= v < 2**31:
        raise URScriptRuntimeError(f"write_output_integer_register: {to_text(v)} is not int32")
    vm.host.write_register(f"output_int_register_{n}", v)


def _b_write_float(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> None:
    n = _reg_index(b)
    vm.host.write_register(f"output_double_register_{n}", _f(_arg(b, 1), "write_output_float"))


def _b_write_bool(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> None:
    n = _reg_index(b, 128)
    vm.host.write_register(f"output_bit_register_{n}", _truth(_arg(b, 1), "write_output_boolean"))


def _b_read(kind: str, default: Any, hi: int = 48) -> B:
    def f(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> Any:
        return vm.host.vm_read_register(f"{kind}{_reg_index(b, hi)}", default)

    return f


def _state(key: str) -> B:
    def f(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> Any:
        return [float(x) for x in vm.host.vm_state()[key]]

    return f


def _tcp_pose(target: bool) -> B:
    def f(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> VMPose:
        st = vm.host.vm_state()
        return _m_pose(kin.forward_kinematics(st["q_ref" if target else "q"]) @ st["tcp"])

    return f


def _b_flange(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> VMPose:
    return _m_pose(kin.forward_kinematics(vm.host.vm_state()["q"]))


def _b_tcp_speed(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> list[float]:
    st = vm.host.vm_state()
    return [float(x) for x in _jacobian_tcp(st["q_ref"], st["tcp"]) @ st["qd_ref"]]


def _b_ik(vm: VMProgram, fr: _Frame, b: dict[str, Any], has_solution: bool = False) -> Any:
    st = vm.host.vm_state()
    x = b.get("x", b.get("pose"))
    tcp = _pose_m(b["tcp"], "get_inverse_kin tcp") if "tcp" in b else st["tcp"]
    qnear = _vec6(b["qnear"], "get_inverse_kin qnear") if "qnear" in b else st["q"]
    try:
        q = kin.inverse_kinematics(_pose_m(x, "get_inverse_kin") @ np.linalg.inv(tcp), qnear)
    except kin.IKError as exc:
        if has_solution:
            return False
        raise URScriptRuntimeError(f"get_inverse_kin: no solution: {exc}") from exc
    return True if has_solution else [float(v) for v in q]


def _b_fk(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> VMPose:
    st = vm.host.vm_state()
    q = _vec6(b["q"], "get_forward_kin") if "q" in b else st["q"]
    tcp = _pose_m(b["tcp"], "get_forward_kin tcp") if "tcp" in b else st["tcp"]
    return _m_pose(kin.forward_kinematics(q) @ tcp)


def _b_pose_trans(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> VMPose:
    return _m_pose(_pose_m(_arg(b, 0), "pose_trans") @ _pose_m(_arg(b, 1), "pose_trans"))


def _b_pose_inv(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> VMPose:
    return _m_pose(np.linalg.inv(_pose_m(_arg(b, 0), "pose_inv")))


def _b_pose_add(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> VMPose:
    m1, m2 = _pose_m(_arg(b, 0), "pose_add"), _pose_m(_arg(b, 1), "pose_add")
    out = np.eye(4)
    out[:3, 3] = m1[:3, 3] + m2[:3, 3]
    out[:3, :3] = m2[:3, :3] @ m1[:3, :3]
    return _m_pose(out)


def _b_pose_sub(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> VMPose:
    m1, m2 = _pose_m(_arg(b, 0), "pose_sub"), _pose_m(_arg(b, 1), "pose_sub")
    out = np.eye(4)
    out[:3, 3] = m1[:3, 3] - m2[:3, 3]
    out[:3, :3] = m1[:3, :3] @ m2[:3, :3].T
    return _m_pose(out)


def _b_pose_dist(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> float:
    a, c = _vec6(_arg(b, 0), "pose_dist"), _vec6(_arg(b, 1), "pose_dist")
    return float(np.linalg.norm(a[:3] - c[:3]))


def _b_interpolate(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> VMPose:
    m0 = _pose_m(b.get("p_from"), "interpolate_pose")
    m1 = _pose_m(b.get("p_to"), "interpolate_pose")
    alpha = _f(b.get("alpha"), "interpolate_pose alpha")
    rel = np.eye(4)
    rel[:3, :3] = m1[:3, :3] @ m0[:3, :3].T
    rv = kin.matrix_to_pose_vector(rel)[3:]
    rot = kin.pose_vector_to_matrix(np.r_[0, 0, 0, alpha * rv])
    out = np.eye(4)
    out[:3, :3] = rot[:3, :3] @ m0[:3, :3]
    out[:3, 3] = m0[:3, 3] + alpha * (m1[:3, 3] - m0[:3, 3])
    return _m_pose(out)


def _b_norm(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> float:
    v = _arg(b, 0)
    if _is_num(v):
        return abs(float(v))
    seq = v.v if isinstance(v, VMPose) else v
    return float(np.linalg.norm(np.asarray(seq, dtype=np.float64)))


def _math1(f: Callable[[float], float], name: str) -> B:
    def g(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> float:
        try:
            return f(_f(_arg(b, 0), name))
        except ValueError as exc:
            raise URScriptRuntimeError(f"{name}: {exc}") from exc

    return g


def _b_set_tcp(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> None:
    vm.host.set_arm_tcp(_pose_m(_arg(b, 0), "set_tcp"))


def _b_get_tcp(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> VMPose:
    return _m_pose(vm.host.vm_state()["tcp"])


def _b_rpc_factory(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> RpcHandle:
    kind, url = _arg(b, 0), _arg(b, 1)
    if kind != "xmlrpc" or not isinstance(url, str):
        raise URScriptRuntimeError('rpc_factory needs ("xmlrpc", url)')
    return RpcHandle(url, vm.host.rpc_proxy(url))


def _b_set_digital_out(prefix: str, hi: int) -> B:
    def f(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> None:
        n = _reg_index(b, hi)
        on = _truth(_arg(b, 1), "set_digital_out")

        def mutate(regs: dict[str, Any]) -> None:
            bit = {"standard": 0, "configurable": 8, "tool": 16}[prefix] + n
            bits = int(regs.get("_digital_output_bits", 0))
            regs["_digital_output_bits"] = bits | (1 << bit) if on else bits & ~(1 << bit)

        vm.host.update_registers(mutate)

    return f


def _b_get_digital_out(prefix: str, hi: int) -> B:
    def f(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> bool:
        n = _reg_index(b, hi)
        bit = {"standard": 0, "configurable": 8, "tool": 16}[prefix] + n
        return bool(int(vm.host.vm_read_register("_digital_output_bits", 0)) >> bit & 1)

    return f


def _b_waypoint(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> VMPose:
    """The target of the move running now (its goal), else the target TCP pose."""
    st = vm.host.vm_state()
    q = vm.waypoint if vm.waypoint is not None and vm.host.vm_moving() else st["q_ref"]
    return _m_pose(kin.forward_kinematics(q) @ st["tcp"])


def _b_is_steady(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> bool:
    st = vm.host.vm_state()
    return bool(not vm.host.vm_moving() and np.max(np.abs(st["qd"])) < 1e-6)


def _b_within_limits(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> bool:
    v = _arg(b, 0)
    if isinstance(v, VMPose):
        try:
            kin.inverse_kinematics(
                _pose_m(v, "is_within_safety_limits") @ np.linalg.inv(vm.host.vm_state()["tcp"]),
                vm.host.vm_state()["q"],
            )
        except kin.IKError:
            return False
        return True
    return kin.joint_limit_violation(_vec6(v, "is_within_safety_limits")) is None


def _b_protective_stop(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> None:
    vm.host.vm_protective_stop("protective_stop() called by the program")


def _const(value: Any) -> B:
    return lambda vm, fr, b: _copy(value)


def _noop(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> None:
    return None


def _b_str(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> str:
    return to_text(_arg(b, 0))


def _b_to_num(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> Any:
    s = _arg(b, 0)
    try:
        return int(s) if re.fullmatch(r"[-+]?\d+", str(s)) else float(s)
    except ValueError as exc:
        raise URScriptRuntimeError(f"to_num: {exc}") from exc


def _b_length(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> int:
    v = _arg(b, 0)
    if isinstance(v, (str, list)):
        return len(v)
    if isinstance(v, VMPose):
        return 6
    raise URScriptRuntimeError(f"length: {to_text(v)} has no length")


def _b_history(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> list[float]:
    return [float(x) for x in vm.host.vm_state()["q"]]


def _b_watchdog(vm: VMProgram, fr: _Frame, b: dict[str, Any]) -> None:
    vm.host.log(
        "INFO",
        f"rtde_set_watchdog({b.get('variable_name')}, {b.get('min_frequency')}): not enforced "
        "by the simulation",
        "URControl",
    )


#: Implemented untimed built-ins.
BUILTINS: dict[str, B] = {
    "textmsg": _b_textmsg,
    "write_output_integer_register": _b_write_int,
    "write_output_float_register": _b_write_float,
    "write_output_boolean_register": _b_write_bool,
    "read_input_integer_register": _b_read("input_int_register_", 0),
    "read_input_float_register": _b_read("input_double_register_", 0.0),
    "read_input_boolean_register": _b_read("input_bit_register_", False, 128),
    "read_output_integer_register": _b_read("output_int_register_", 0),
    "read_output_float_register": _b_read("output_double_register_", 0.0),
    "read_output_boolean_register": _b_read("output_bit_register_", False, 128),
    "get_actual_joint_positions": _state("q"),
    "get_actual_joint_speeds": _state("qd"),
    "get_target_joint_positions": _state("q_ref"),
    "get_target_joint_speeds": _state("qd_ref"),
    "get_actual_tcp_pose": _tcp_pose(False),
    "get_target_tcp_pose": _tcp_pose(True),
    "get_actual_tool_flange_pose": _b_flange,
    "get_target_tcp_speed": _b_tcp_speed,
    "get_actual_tcp_speed": _b_tcp_speed,
    "get_actual_joint_positions_history": _b_history,
    "get_inverse_kin": _b_ik,
    "get_inverse_kin_has_solution": lambda vm, fr, b: _b_ik(vm, fr, b, True),
    "get_forward_kin": _b_fk,
    "pose_trans": _b_pose_trans,
    "pose_inv": _b_pose_inv,
    "pose_add": _b_pose_add,
    "pose_sub": _b_pose_sub,
    "pose_dist": _b_pose_dist,
    "interpolate_pose": _b_interpolate,
    "norm": _b_norm,
    "sqrt": _math1(math.sqrt, "sqrt"),
    "sin": _math1(math.sin, "sin"),
    "cos": _math1(math.cos, "cos"),
    "tan": _math1(math.tan, "tan"),
    "acos": _math1(math.acos, "acos"),
    "asin": _math1(math.asin, "asin"),
    "atan": _math1(math.atan, "atan"),
    "atan2": lambda vm, fr, b: math.atan2(_f(_arg(b, 0), "atan2"), _f(_arg(b, 1), "atan2")),
    "floor": lambda vm, fr, b: int(math.floor(_f(_arg(b, 0), "floor"))),
    "ceil": lambda vm, fr, b: int(math.ceil(_f(_arg(b, 0), "ceil"))),
    "round": lambda vm, fr, b: int(round(_f(_arg(b, 0), "round"))),
    "fabs": _math1(abs, "fabs"),
    "pow": lambda vm, fr, b: _f(_arg(b, 0), "pow") ** _f(_arg(b, 1), "pow"),
    "d2r": _math1(math.radians, "d2r"),
    "r2d": _math1(math.degrees, "r2d"),
    "length": _b_length,
    "str_cat": lambda vm, fr, b: to_text(_arg(b, 0)) + to_text(_arg(b, 1)),
    "to_str": _b_str,
    "to_num": _b_to_num,
    "set_tcp": _b_set_tcp,
    "get_tcp_offset": _b_get_tcp,
    "rpc_factory": _b_rpc_factory,
    "set_standard_digital_out": _b_set_digital_out("standard", 8),
    "set_digital_out": _b_set_digital_out("standard", 8),
    "set_configurable_digital_out": _b_set_digital_out("configurable", 8),
    "set_tool_digital_out": _b_set_digital_out("tool", 2),
    "get_standard_digital_out": _b_get_digital_out("standard", 8),
    "get_configurable_digital_out": _b_get_digital_out("configurable", 8),
    "get_tool_digital_out": _b_get_digital_out("tool", 2),
    "is_steady": _b_is_steady,
    "get_target_waypoint": _b_waypoint,
    "is_within_safety_limits": _b_within_limits,
    "protective_stop": _b_protective_stop,
    "get_steptime": lambda vm, fr, b: float(vm.host.dt),
    "rtde_set_watchdog": _b_watchdog,
    # Payload, force-mode tuning and gravity only change dynamics the kinematic twin does not
    # model; they are accepted (the control script sets them on every start) and logged.
    "set_payload": _noop,
    "set_target_payload": _noop,
    "force_mode_set_gain_scaling": _noop,
    "force_mode_set_damping": _noop,
    "set_gravity": _noop,
    "get_target_payload": _const(0.0),
    "get_target_payload_cog": _const([0.0, 0.0, 0.0]),
    "get_target_payload_inertia": _const([0.0] * 6),
    "get_joint_torques": _const([0.0] * 6),
    "zero_ftsensor": _noop,
}

#: Real URScript functions the twin does not model: calling one is a runtime error.
KNOWN_UNSUPPORTED = frozenset(
    """
    popup force_mode end_force_mode teach_mode end_teach_mode freedrive_mode
    end_freedrive_mode get_freedrive_status tool_contact servoc movec ft_rtde_input_enable
    enable_external_ft_sensor direct_torque get_mass_matrix
    get_coriolis_and_centrifugal_torques get_jacobian get_jacobian_time_derivative
    get_target_joint_accelerations set_analog_out set_standard_analog_out set_tool_voltage
    socket_open socket_close socket_send_string socket_read_ascii_float
    set_safety_mode_transition_hardness
    path_offset_enable position_deviation_warning get_actual_tcp_force get_tcp_force
    set_analog_inputrange get_standard_analog_in get_standard_digital_in get_digital_in
    get_configurable_digital_in get_tool_digital_in get_analog_in get_tool_analog_in
    conveyor_pulse_decode encoder_enable_pulse_decode screw_driving set_input_actions_to_default
    request_boolean_from_primary_client request_integer_from_primary_client
    request_float_from_primary_client request_string_from_primary_client
    """.split()
)


def compile_vm_program(text: str) -> VMProgram:
    """Compile a full URScript ``def``/``sec`` program (see the module docstring).

    Raises
    ------
    URScriptCompileError
        Syntax errors, a call to a name that is neither a built-in nor defined, ``run`` of
        something that is not a thread, or a ``sec`` program with motion.
    """
    toks = _tokenize(text.replace("\r\n", "\n"))
    if not toks or toks[0].kind != "kw" or toks[0].text not in ("def", "sec"):
        t = toks[0]
        raise URScriptCompileError("a program starts with 'def name():'", t.line, t.text)
    kind = toks[0].text
    if len(toks) < 5 or toks[1].kind != "name":
        raise URScriptCompileError("a program starts with 'def name():'", 1, toks[0].text)
    name = toks[1].text
    p = _Parser(toks, name)
    p.i = 2
    p.expect("op", "(")
    p.expect("op", ")")
    p.expect("op", ":")
    body = p.block(("end",))
    p.next()
    if not p.at("eof"):
        raise p.error("text after the program's 'end'")
    for call in p.calls:
        n = call.name
        if n in p.functions:
            if p.functions[n].is_thread:
                raise URScriptCompileError(
                    f"'{n}' is a thread: start it with run", call.line, n, name
                )
            continue
        if n not in BUILTINS and n not in TIMED_BUILTINS and n not in KNOWN_UNSUPPORTED:
            raise URScriptCompileError(f"name '{n}' is not defined", call.line, n, name)
        if kind == "sec" and n in TIMED_BUILTINS:
            raise URScriptCompileError(
                f"{n} is not allowed in a secondary program", call.line, n, name
            )
    for run in p.runs:
        f = p.functions.get(run.name)
        if f is None or not f.is_thread:
            raise URScriptCompileError(f"'{run.name}' is not a thread", run.line, run.name, name)
    # Purity by fixed point: start optimistic, drop every function that may use time.
    for f in p.functions.values():
        f.pure = not f.is_thread
    changed = True
    while changed:
        changed = False
        for f in p.functions.values():
            _walk_stmts(f.body, p.functions)
            for _, d in f.params:
                if d is not None:
                    _resolve_timed(d, p.functions)
            if f.pure and (
                _stmts_timed(f.body) or any(d is not None and d.timed for _, d in f.params)
            ):
                f.pure = False
                changed = True
    _walk_stmts(body, p.functions)
    return VMProgram(name, kind, text, body, p.functions)
