"""Test harness for ROS 2 node processes.

Nodes under test run as their own processes (``python -m pkg.module --ros-args ...`` or a
console script) with the parent's environment, so the ROS wheels' library path and the
network-namespace settings carry over. Waits go by matched endpoints, never by bare sleeps,
and every wait has a named timeout and fails saying what it waited for.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from voa_bringup.params import parameter_files, params_file_args
from voa_bringup.processes import (  # noqa: F401 (re-exported for the tests)
    TIMEOUT_SHUTDOWN,
    NodeLauncher,
    NodeProcess,
    NodeProcessError,
    python_node,
)
from voa_core import names

TIMEOUT_DISCOVERY = 20.0  # s: DDS discovery in a fresh namespace takes 0.2-4 s, with margin
TIMEOUT_MESSAGE = 20.0  # s: first message on a topic after discovery
TIMEOUT_SERVICE = 20.0  # s: a service server appearing

REPO_ROOT = Path(__file__).resolve().parents[1]


def bringup_node(
    module: str,
    *,
    obj: str = "mug",
    sensor: str = "lidar",
    setup: str = "sim",
    params: dict[str, Any] | None = None,
    namespace: str = "",
) -> list[str]:
    """argv of ``module`` with the launch files' parameters of ``obj`` / ``sensor`` (the files
    of :func:`voa_bringup.params.parameter_files`, as ``sim.launch.py`` passes them) and only
    ``params`` on top: ``-p`` follows ``--params-file`` on the command line, and of two settings
    of one parameter rcl keeps the later one. ``namespace``: the node's namespace
    (``-r __ns:=/<namespace>``, as ``ros2 run ... --ros-args -r __ns:=...``; the files' sections
    are ``/**/<node>``, so they still apply)."""
    files = parameter_files(setup, obj, sensor)
    ns_args = ["-r", f"__ns:=/{namespace.strip('/')}"] if namespace.strip("/") else []
    return python_node(module, *ns_args, *params_file_args(files), params=params)


def network_is_isolated() -> bool:
    """True inside a network namespace whose only interface is loopback (the network rule)."""
    return network_interfaces() == ["lo"] and (
        os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    )


def network_interfaces() -> list[str]:
    """Interfaces of this process's network namespace (``/proc/self/net/dev`` is per-netns)."""
    try:
        with open("/proc/self/net/dev") as f:
            lines = f.read().splitlines()[2:]
    except OSError:
        return []
    return sorted(line.split(":", 1)[0].strip() for line in lines)


def wait_until(
    predicate: Callable[[], bool],
    timeout: float,
    what: str,
    *,
    spin: Callable[[float], None] | None = None,
    processes: Sequence[NodeProcess] = (),
) -> None:
    """Spin (or poll) until ``predicate()``; fail naming ``what`` after ``timeout`` seconds.

    Fails at once if one of ``processes`` dies meanwhile, with its log.
    """
    deadline = time.monotonic() + timeout
    while not predicate():
        for proc in processes:
            proc.assert_alive()
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        if spin is not None:
            spin(0.05)
        else:
            time.sleep(0.02)


class RosProbe:
    """An rclpy node in the test process for waiting on graph state and collecting messages."""

    def __init__(self, name: str = "voa_test_probe") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.node = rclpy.create_node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def spin(self, seconds: float) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def spin_until(
        self,
        predicate: Callable[[], bool],
        timeout: float,
        what: str,
        processes: Sequence[NodeProcess] = (),
    ) -> None:
        wait_until(predicate, timeout, what, spin=self.spin, processes=processes)

    def wait_for_publisher(
        self, topic: str, timeout: float = TIMEOUT_DISCOVERY, processes: Sequence[NodeProcess] = ()
    ) -> None:
        self.spin_until(
            lambda: self.node.count_publishers(topic) > 0,
            timeout,
            f"a publisher on {topic}",
            processes,
        )

    def wait_for_subscriber(
        self, topic: str, timeout: float = TIMEOUT_DISCOVERY, processes: Sequence[NodeProcess] = ()
    ) -> None:
        self.spin_until(
            lambda: self.node.count_subscribers(topic) > 0,
            timeout,
            f"a subscriber on {topic}",
            processes,
        )

    def episode_publisher(
        self,
        *,
        episode_readers: int,
        belief_readers: int,
        timeout: float = TIMEOUT_DISCOVERY,
        processes: Sequence[NodeProcess] = (),
        namespace: str = "/",
    ) -> Any:
        """A ``voa/episode`` publisher in ``namespace``, returned once the graph is ready for an
        episode: ``episode_readers`` subscriptions match it and ``voa/actor_belief`` has
        ``belief_readers`` subscribers (the probe's own included; the helper triggers on the
        actor's prior belief, so it must be listening before the episode starts)."""
        from voa_interfaces.msg import Episode
        from voa_ros_common.qos import QOS_RELIABLE

        episode_topic = names.resolve_name(names.EPISODE_TOPIC, namespace)
        belief_topic = names.resolve_name(names.ACTOR_BELIEF_TOPIC, namespace)
        pub = self.node.create_publisher(Episode, episode_topic, QOS_RELIABLE)
        self.spin_until(
            lambda: pub.get_subscription_count() >= episode_readers,
            timeout,
            f"{episode_readers} subscription(s) to {episode_topic}",
            processes,
        )
        self.spin_until(
            lambda: self.node.count_subscribers(belief_topic) >= belief_readers,
            timeout,
            f"{belief_readers} subscriber(s) of {belief_topic}",
            processes,
        )
        return pub

    def collect(self, msg_type: Any, topic: str, qos: Any = 10) -> list[Any]:
        """Subscribe and return the (growing) list of received messages."""
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def wait_for_messages(
        self,
        received: list[Any],
        count: int,
        what: str,
        timeout: float = TIMEOUT_MESSAGE,
        processes: Sequence[NodeProcess] = (),
    ) -> None:
        self.spin_until(lambda: len(received) >= count, timeout, f"{count} x {what}", processes)

    def call_service(
        self,
        srv_type: Any,
        name: str,
        request: Any,
        timeout: float = TIMEOUT_SERVICE,
        processes: Sequence[NodeProcess] = (),
    ) -> Any:
        client = self.node.create_client(srv_type, name)
        try:
            self.spin_until(client.service_is_ready, timeout, f"service {name}", processes)
            future = client.call_async(request)
            self.spin_until(future.done, timeout, f"a response from {name}", processes)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
