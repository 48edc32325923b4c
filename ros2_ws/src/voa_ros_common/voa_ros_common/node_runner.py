"""The ``main()`` of every VOA node: init, construct, spin, clean shutdown (the Jazzy sequence).

:func:`run_node` does what each node's console script needs::

    rclpy.init(args)                      # SignalHandlerOptions.NO with stop_on_signal
    node = node_factory()                 # startup_errors, ParameterError -> logged, exit 1
    executor.spin_once(timeout) until shutdown or a stop request   # or run(node)
    # KeyboardInterrupt / ExternalShutdownException end the spin normally (exit code 0)
    node.destroy_node(); rclpy.try_shutdown()   # always, also after an error

A node that cannot go on (its reader thread died, its bag cannot be written) raises
:class:`NodeFailed` from a callback: logged as an error, the same cleanup, exit code
:data:`EXIT_NODE_FAILED`, so a launch ``respawn`` or an operator sees it. Any other exception
propagates (traceback, non-zero exit of the console script) after the same cleanup.

The executor spins in steps of at most :data:`STOP_POLL_SECONDS` rather than in one
``executor.spin()``: rclpy's SIGINT handler shuts the context down from its own thread, and a
wait without a timeout can miss that (the process then hangs until killed), or a wait set built
in that instant fails with ``RCLError`` (ros2/rclpy#1166). Both are the shutdown the signal
asked for, so both end the spin with exit code 0.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from types import FrameType
from typing import Any, TypeVar

import rclpy
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from voa_ros_common.parameters import ParameterError

__all__ = [
    "EXIT_NODE_FAILED",
    "EXIT_OK",
    "EXIT_STARTUP_FAILED",
    "STOP_POLL_SECONDS",
    "NodeFailed",
    "run_node",
]

NodeT = TypeVar("NodeT", bound=Node)

#: Exit code of a node that ran and shut down (signal, external shutdown, or its work done).
EXIT_OK = 0
#: Exit code of a node whose construction raised one of ``startup_errors``.
EXIT_STARTUP_FAILED = 1
#: Exit code of a node that ran and then failed (:class:`NodeFailed` raised by a callback).
EXIT_NODE_FAILED = 2
#: s: longest wait of the executor between two checks for a shutdown or a requested stop.
STOP_POLL_SECONDS = 0.05
#: Signals that request a stop with ``stop_on_signal``.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class NodeFailed(RuntimeError):
    """Raised by a node's callback when the node cannot continue (the message says why)."""


def _make_executor(threads: int) -> Executor:
    return SingleThreadedExecutor() if threads == 1 else MultiThreadedExecutor(num_threads=threads)


def _stop_worker_threads(executor: Executor) -> None:
    """Ends a ``MultiThreadedExecutor``'s worker threads (Jazzy's rclpy never shuts down its
    ``ThreadPoolExecutor``). Without this a SIGINT's ``KeyboardInterrupt`` that strikes while
    the pool starts a worker (between the thread's start and its registration for the
    interpreter's exit hook) leaves a non-daemon worker waiting on the pool's queue forever, and
    the process hangs at exit after ``run_node`` returned (4 of 8 SIGINTs on two loaded
    cores). The pool's own shutdown wakes every worker of its queue, registered or not;
    callbacks still running finish as before (not waited for here: the interpreter's exit
    joins them)."""
    pool = getattr(executor, "_executor", None)
    if isinstance(pool, ThreadPoolExecutor):
        pool.shutdown(wait=False)


def _spin(executor: Executor, stop_requested: threading.Event) -> None:
    """Spin until the context is shut down or a stop is requested (see the module docstring)."""
    while rclpy.ok() and not stop_requested.is_set():
        try:
            executor.spin_once(timeout_sec=STOP_POLL_SECONDS)
        except _rclpy.RCLError:
            if rclpy.ok():
                raise
            return  # the context went down under the wait set: an external shutdown


def run_node(
    node_factory: Callable[[], NodeT],
    *,
    args: list[str] | None = None,
    executor_threads: int = 1,
    stop_on_signal: bool = False,
    startup_errors: tuple[type[Exception], ...] = (),
    logger_name: str = "",
    run: Callable[[NodeT], object] | None = None,
) -> int:
    """Run one node until it is stopped; returns the process exit code.

    Parameters
    ----------
    node_factory : callable
        Builds the node (after ``rclpy.init``), e.g. the node class.
    args : list of str, optional
        Command-line arguments for ``rclpy.init`` (``--ros-args ...``); None = ``sys.argv``.
    executor_threads : int
        1: a ``SingleThreadedExecutor``; more: a ``MultiThreadedExecutor`` with that many
        threads (for nodes whose callbacks block, e.g. on a service answer).
    stop_on_signal : bool
        False: rclpy's signal handlers; SIGINT ends the spin with ``KeyboardInterrupt``, which
        may strike inside a callback. True: rclpy installs no handlers; SIGINT and SIGTERM only
        request the stop, which is taken between two callbacks (within
        :data:`STOP_POLL_SECONDS`), for nodes that must not be interrupted mid-write. The
        previous handlers are restored on return.
    startup_errors : tuple of exception types
        Exceptions of the node's construction that mean "cannot start" (a missing device, a
        bad parameter): logged as ``<logger_name> cannot start: <error>``, exit code
        :data:`EXIT_STARTUP_FAILED`. Others propagate. A
        :class:`~voa_ros_common.parameters.ParameterError` (an undeclared key in a parameter
        file, a value out of range) is always one of them.
    logger_name : str
        rclpy logger of that message; default the factory's ``__name__``.
    run : callable, optional
        Replaces the executor: called with the node, returns when the node's work is done
        (a player that publishes a bag and exits). ``KeyboardInterrupt`` and
        ``ExternalShutdownException`` end it like a spin.

    Returns
    -------
    int
        :data:`EXIT_OK`, :data:`EXIT_STARTUP_FAILED` or :data:`EXIT_NODE_FAILED`.
    """
    if executor_threads < 1:
        raise ValueError(f"executor_threads must be >= 1, got {executor_threads}")
    stop_requested = threading.Event()
    previous_handlers: dict[signal.Signals, Any] = {}

    def request_stop(signum: int, frame: FrameType | None) -> None:
        stop_requested.set()

    node: NodeT | None = None
    executor: Executor | None = None
    exit_code = EXIT_OK
    try:
        if stop_on_signal:
            # Installed before init, so a signal during startup is a stop request too.
            for sig in STOP_SIGNALS:
                previous_handlers[sig] = signal.signal(sig, request_stop)
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        else:
            rclpy.init(args=args)
        try:
            node = node_factory()
        except (ParameterError, *startup_errors) as exc:
            name = logger_name or getattr(node_factory, "__name__", "node")
            get_logger(name).error(f"{name} cannot start: {exc}")
            return EXIT_STARTUP_FAILED
        if run is not None:
            run(node)
        else:
            executor = _make_executor(executor_threads)
            executor.add_node(node)
            _spin(executor, stop_requested)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except NodeFailed as exc:
        name = logger_name or getattr(node_factory, "__name__", "node")
        get_logger(name).error(f"{name} failed: {exc}")
        exit_code = EXIT_NODE_FAILED
    finally:
        if executor is not None:
            _stop_worker_threads(executor)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous_handlers.items():
            signal.signal(sig, handler)
    return exit_code
