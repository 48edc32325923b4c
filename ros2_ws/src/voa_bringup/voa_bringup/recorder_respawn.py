"""The lab's recorder, started again into a new bag when it exits for any reason but a full disk.

launch's ``respawn=True`` restarts the *same* command, so a respawned recorder would be given the
bag it had just closed (it refuses an existing bag) and would be restarted on a full disk too.
:class:`RecorderRespawner` instead watches each recorder process (an ``OnProcessExit``
handler of the real ``launch``) and, after :data:`RECORDER_RESPAWN_DELAY_S`, starts a new one
into the next free ``<first bag>_r2``, ``_r3``, ...  (:func:`respawn_bag_path`, next to the
first, so a day's folder keeps a launch's bags together), unless

- it exited with :data:`voa_recording.recorder_node.EXIT_DISK_FULL` (3: low space, a write
  failing with ENOSPC / EDQUOT / EFBIG, or too little space at its start): a new bag would fail
  the same way, and the operator must free space (docs/lab.md);
- the launch is shutting down (Ctrl-C: the recorder's exit is the shutdown's);
- :data:`MAX_STARTUP_FAILURES` recorders in a row could not start (exit code 1: a bad
  parameter, an unwritable data folder), which another try would not change;
- :data:`MAX_QUICK_EXITS` recorders in a row ended within :data:`QUICK_EXIT_S` of their start
  for any reason (a disk failing every write with EIO): no new empty bag every few seconds.

Every decision is logged by the launch. With a ``data_dir``, the lab session file
(``voa_bringup.lab_session``) follows: ``bag`` names the bag being recorded, ``bags`` every bag
of this launch in order, ``recorder`` the state (``recording`` / ``stopped: ...``).

Only ``launch`` is needed (not ``launch_ros``): the caller's ``make_action(bag, generation)``
builds the process (a launch_ros ``Node`` in ``lab.launch.py``, an ``ExecuteProcess`` in the
tests). In a namespaced launch that action must carry the namespace itself (absolute): a
respawned node is started from the event handler, outside the ``PushRosNamespace`` group.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import launch.logging
from launch.actions import OpaqueFunction, RegisterEventHandler, TimerAction
from launch.event_handlers import OnProcessExit

from voa_bringup.lab_session import SessionError, update_session
from voa_recording.recorder_node import EXIT_DISK_FULL
from voa_ros_common.node_runner import EXIT_STARTUP_FAILED

__all__ = [
    "MAX_QUICK_EXITS",
    "MAX_STARTUP_FAILURES",
    "QUICK_EXIT_S",
    "RECORDER_RESPAWN_DELAY_S",
    "RecorderRespawner",
    "respawn_bag_path",
]

#: s between a recorder's exit and the start of the next one.
RECORDER_RESPAWN_DELAY_S = 2.0
#: Recorders in a row that could not start (exit code 1) after which none is started again.
MAX_STARTUP_FAILURES = 3
#: s: a recorder that ends sooner after its start is a quick exit ...
QUICK_EXIT_S = 10.0
#: ... and after this many quick exits in a row none is started again.
MAX_QUICK_EXITS = 5


def respawn_bag_path(first: Path, generation: int) -> Path:
    """``<first>_r<generation>`` for the ``generation``-th recorder of a launch (>= 2), or the
    next number whose folder does not exist yet."""
    if generation < 2:
        raise ValueError(f"generation must be >= 2 (1 records into {first}), got {generation}")
    first = Path(first)
    k = generation
    while (path := first.with_name(f"{first.name}_r{k}")).exists():
        k += 1
    return path


class RecorderRespawner:
    """Starts the recorder and, on its exit, the next one (see the module docstring).

    Parameters
    ----------
    first_bag : path
        The bag of the first recorder (must not exist: the launch checks it).
    make_action : callable (bag, generation) -> launch ExecuteProcess / Node
        A new action for each recorder (generation 1, 2, ...); an action executes only once.
    delay : float
        s before a new recorder is started.
    data_dir : path, optional
        The lab data folder whose ``session.yaml`` names the bags.
    max_startup_failures : int
        See :data:`MAX_STARTUP_FAILURES`.
    clock : callable () -> float
        Monotonic seconds (injectable for tests), for :data:`QUICK_EXIT_S`.
    """

    def __init__(
        self,
        first_bag: Path,
        make_action: Callable[[Path, int], Any],
        *,
        delay: float = RECORDER_RESPAWN_DELAY_S,
        data_dir: Path | None = None,
        max_startup_failures: int = MAX_STARTUP_FAILURES,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not delay >= 0.0:
            raise ValueError(f"delay must be >= 0, got {delay}")
        if max_startup_failures < 1:
            raise ValueError(f"max_startup_failures must be >= 1, got {max_startup_failures}")
        self.first_bag = Path(first_bag)
        self.make_action = make_action
        self.delay = float(delay)
        self.data_dir = None if data_dir is None else Path(data_dir)
        self.max_startup_failures = int(max_startup_failures)
        #: Every bag a recorder of this launch was started into, in order.
        self.bags: list[Path] = []
        #: (generation, exit code) of every recorder that exited.
        self.exits: list[tuple[int, int]] = []
        self._startup_failures = 0
        self._quick_exits = 0
        self._clock = clock
        self._log = launch.logging.get_logger("voa_bringup.recorder_respawn")

    def actions(self) -> list[Any]:
        """The launch entities of the first recorder (its exit handler, then the process)."""
        return self._start(self.first_bag)

    def _start(self, bag: Path) -> list[Any]:
        self.bags.append(bag)
        generation = len(self.bags)
        action = self.make_action(bag, generation)
        started = self._clock()

        def on_exit(event: Any, context: Any) -> list[Any] | None:
            lived = self._clock() - started
            return self._on_exit(generation, bag, int(event.returncode), context, lived)

        handler = OnProcessExit(target_action=action, on_exit=on_exit, handle_once=True)
        return [RegisterEventHandler(handler), action]

    def _on_exit(
        self, generation: int, bag: Path, code: int, context: Any, lived: float = math.inf
    ) -> list[Any] | None:
        self.exits.append((generation, code))
        if context.is_shutdown:
            return None  # Ctrl-C / the launch ending: the recorder closed its bag for it
        if code == EXIT_DISK_FULL:
            self._log.error(
                f"the recorder stopped on a full disk (exit code {code}, bag {bag}): not "
                "started again, nothing is recorded from now on; free space in "
                f"{bag.parent} and start the lab again (docs/lab.md)"
            )
            self._session(recorder=f"stopped: full disk (exit code {code})")
            return None
        self._startup_failures = self._startup_failures + 1 if code == EXIT_STARTUP_FAILED else 0
        if self._startup_failures >= self.max_startup_failures:
            self._log.error(
                f"{self._startup_failures} recorders in a row could not start (exit code "
                f"{code}, last bag {bag}): not started again; see the recorder's log"
            )
            self._session(recorder=f"stopped: could not start (exit code {code})")
            return None
        self._quick_exits = self._quick_exits + 1 if lived < QUICK_EXIT_S else 0
        if self._quick_exits >= MAX_QUICK_EXITS:
            self._log.error(
                f"{self._quick_exits} recorders in a row ended within {QUICK_EXIT_S:g} s of "
                f"their start (last: exit code {code}, bag {bag}): not started again; see the "
                "recorder's log"
            )
            self._session(recorder=f"stopped: {self._quick_exits} quick exits (exit code {code})")
            return None
        self._log.warning(
            f"the recorder exited with code {code} (bag {bag}, which stays readable): "
            f"recording again into a new bag in {self.delay:g} s"
        )
        return [TimerAction(period=self.delay, actions=[OpaqueFunction(function=self._respawn)])]

    def _respawn(self, context: Any) -> list[Any]:
        if context.is_shutdown:
            return []
        bag = respawn_bag_path(self.first_bag, len(self.bags) + 1)
        entities = self._start(bag)
        self._log.warning(f"recorder {len(self.bags)} of this launch records into {bag}")
        self._session(bag=str(bag), bags=[str(b) for b in self.bags], recorder="recording")
        return entities

    def _session(self, **changes: Any) -> None:
        if self.data_dir is None:
            return
        try:
            update_session(self.data_dir, **changes)
        except (SessionError, OSError) as exc:  # the recording goes on without the file
            self._log.warning(f"could not update the lab session in {self.data_dir}: {exc}")
