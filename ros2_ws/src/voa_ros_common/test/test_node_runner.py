"""``run_node``: the node ``main()`` sequence, each run in its own process (rclpy inits once
per process), signals included. Runs only in the private network namespace (``ros``)."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.ros

PROBE = Path(__file__).with_name("runner_probe.py")
TIMEOUT_SPINNING_S = 30.0  # the probe's first callback (interpreter + rclpy start-up)
TIMEOUT_EXIT_S = 20.0  # exit after a stop


class Probe:
    """``runner_probe.py <mode>``; its stdout is read line by line in a thread, stderr too."""

    def __init__(self, mode: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(PROBE), mode],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        self._stderr: list[str] = []
        assert self.proc.stdout is not None and self.proc.stderr is not None
        self._readers = [
            threading.Thread(target=self._read_stdout, args=(self.proc.stdout,), daemon=True),
            threading.Thread(target=self._stderr.extend, args=(self.proc.stderr,), daemon=True),
        ]
        for t in self._readers:
            t.start()

    def _read_stdout(self, stream: Any) -> None:
        for line in stream:
            self.lines.put(line.rstrip("\n"))

    def wait_for(self, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.seen:
            left = deadline - time.monotonic()
            if left <= 0:
                self.proc.kill()
                pytest.fail(f"no {text!r} within {timeout} s; stdout {self.seen}")
            try:
                self.seen.append(self.lines.get(timeout=left))
            except queue.Empty:
                continue

    def finish(self) -> tuple[int, list[str], str]:
        """(exit code, every stdout line, stderr) once the probe exited."""
        try:
            self.proc.wait(timeout=TIMEOUT_EXIT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            pytest.fail(f"the probe did not exit within {TIMEOUT_EXIT_S} s; stdout {self.seen}")
        for t in self._readers:  # both pipes are at EOF once the process is gone
            t.join(timeout=5.0)
        while not self.lines.empty():
            self.seen.append(self.lines.get())
        return self.proc.returncode, self.seen, "".join(self._stderr)


@pytest.mark.parametrize("mode", ["spin", "multi_threaded", "stop_on_signal"])
def test_sigint_stops_the_spin_destroys_the_node_and_exits_0(mode: str) -> None:
    probe = Probe(mode)
    probe.wait_for("spinning", TIMEOUT_SPINNING_S)
    probe.proc.send_signal(signal.SIGINT)
    code, out, err = probe.finish()
    assert code == 0, err[-2000:]
    assert out.count("destroyed") == 1 and "handlers restored" in out
    assert "Traceback" not in err


def test_stop_on_signal_takes_sigterm_between_two_callbacks() -> None:
    probe = Probe("slow_callback")
    probe.wait_for("callback start", TIMEOUT_SPINNING_S)
    probe.proc.send_signal(signal.SIGTERM)
    code, out, err = probe.finish()
    assert code == 0, err[-2000:]
    # the callback that was running when the signal came finished before the node went away
    assert out.index("callback end") < out.index("destroyed")
    assert out[-2:] == ["destroyed", "handlers restored"]


def test_external_shutdown_ends_the_spin_with_exit_0() -> None:
    probe = Probe("external_shutdown")
    code, out, err = probe.finish()
    assert code == 0, err[-2000:]
    assert "spinning" in out and out.count("destroyed") == 1


def test_run_replaces_the_spin_and_exits_0_when_the_work_is_done() -> None:
    code, out, err = Probe("run").finish()
    assert code == 0, err[-2000:]
    assert out[:2] == ["work done by runner_probe", "destroyed"]


def test_a_startup_error_is_logged_and_exits_1_without_a_traceback() -> None:
    code, out, err = Probe("startup_error").finish()
    assert code == 1
    # rclpy's console logging goes to stderr; stdout is checked too, as it may be redirected
    assert "runner_probe cannot start: the probe's device is missing" in err + "\n".join(out)
    assert "Traceback" not in err and "destroyed" not in out


def test_any_other_constructor_error_propagates_after_the_shutdown() -> None:
    code, out, err = Probe("crash").finish()
    assert code == 1
    assert "RuntimeError: a bug in the constructor" in err and "Traceback" in err
    assert "cannot start" not in err


def test_executor_threads_must_be_positive() -> None:
    from voa_ros_common.node_runner import run_node

    with pytest.raises(ValueError, match="executor_threads"):
        run_node(lambda: None, executor_threads=0)  # type: ignore[arg-type, return-value]
