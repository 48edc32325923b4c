"""A tiny node started through :func:`voa_ros_common.node_runner.run_node`, one process per run.

``python runner_probe.py <mode>``; prints ``spinning`` once its first callback ran, ``destroyed``
from ``destroy_node``, ``handlers restored`` when the SIGINT / SIGTERM handlers are the ones it
had before, and exits with ``run_node``'s code. Used by ``test_node_runner.py``.
"""

from __future__ import annotations

import signal
import sys
import time

import rclpy
from rclpy.node import Node

from voa_ros_common.node_runner import run_node

#: s a ``slow_callback`` callback takes: a stop request arrives while it runs.
SLOW_CALLBACK_S = 1.0


class ProbeNode(Node):
    """Prints when it spins and when it is destroyed; behaviour set by ``mode``."""

    def __init__(self, mode: str) -> None:
        super().__init__("runner_probe")
        self.mode = mode
        self.ticks = 0
        self.create_timer(0.05, self._tick)

    def _tick(self) -> None:
        self.ticks += 1
        if self.ticks == 1:
            print("spinning", flush=True)
        if self.mode == "external_shutdown":
            rclpy.shutdown()
        elif self.mode == "slow_callback":
            print("callback start", flush=True)
            time.sleep(SLOW_CALLBACK_S)
            print("callback end", flush=True)

    def destroy_node(self) -> None:
        print("destroyed", flush=True)
        super().destroy_node()


def _fail_to_start() -> ProbeNode:
    raise ValueError("the probe's device is missing")


def _crash() -> ProbeNode:
    raise RuntimeError("a bug in the constructor")


def _work(node: ProbeNode) -> None:
    print(f"work done by {node.get_name()}", flush=True)


def main(mode: str) -> int:
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    if mode == "startup_error":
        code = run_node(_fail_to_start, startup_errors=(ValueError,), logger_name="runner_probe")
    elif mode == "crash":
        code = run_node(_crash, startup_errors=(ValueError,), logger_name="runner_probe")
    elif mode == "run":
        code = run_node(lambda: ProbeNode(mode), run=_work)
    else:
        code = run_node(
            lambda: ProbeNode(mode),
            executor_threads=2 if mode == "multi_threaded" else 1,
            stop_on_signal=mode in ("stop_on_signal", "slow_callback"),
        )
    if all(signal.getsignal(sig) is h for sig, h in before.items()):
        print("handlers restored", flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
