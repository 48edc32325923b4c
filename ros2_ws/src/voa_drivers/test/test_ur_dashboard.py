"""Dashboard client against the simulated controller (voa_sim_bridge) and against scripted
reply servers."""

from __future__ import annotations

import socket
import threading

import pytest

from voa_drivers.errors import (
    CommandRejected,
    ConnectionFailed,
    ConnectionLost,
    DriverTimeout,
    ProtocolError,
)
from voa_drivers.ur.dashboard import DashboardClient, DashboardSafetyStatus, ProgramState
from voa_sim_bridge.ur_controller import RuntimeState, SimulatedURController

pytestmark = pytest.mark.timeout(30)

#: A program that plays until stopped (simulated seconds).
PLAYS_ON = "def voa_program():\n  sleep(600)\nend\n"


def test_queries_and_actions_against_the_simulator():
    with (
        SimulatedURController(script_port=None, rtde_port=None, dashboard_port=0) as sim,
        DashboardClient("127.0.0.1", sim.dashboard_port) as d,
    ):
        sim.submit_script('def voa_program():\n  textmsg("done")\nend\n')
        sim.wait_program_finished(5.0)  # the last program names the programState reply
        assert d.robotmode() == "RUNNING"
        assert d.safetystatus() is DashboardSafetyStatus.NORMAL
        assert d.program_state() == ProgramState("STOPPED", "voa_program")
        assert d.is_in_remote_control() is True
        assert d.running() is False
        assert d.stop() == "Stopped"
        sim.submit_script(PLAYS_ON)
        sim.wait_until(lambda st: st.runtime_state == RuntimeState.PLAYING, 5.0, "PLAYING")
        assert d.pause() == "Pausing program"
        assert d.unlock_protective_stop() == "Protective stop releasing"
        assert d.close_safety_popup() == "closing safety popup"
        sim.power_off()  # nothing can play with the arm powered off
        with pytest.raises(CommandRejected, match="Failed to execute: play"):
            d.play()
        assert sim.dashboard_server.commands_received[:3] == [
            "robotmode",
            "safetystatus",
            "programState",
        ]
    d.close()  # idempotent


class LineServer:
    """Sends ``greeting`` then answers each received line with the next canned reply."""

    def __init__(self, greeting: bytes, replies: list[bytes]) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(1)
        self.port = self.sock.getsockname()[1]
        self.greeting, self.replies = greeting, replies
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        try:
            conn, _ = self.sock.accept()
        except OSError:
            return
        with conn:
            conn.sendall(self.greeting)
            for reply in self.replies:
                if not conn.recv(1024):
                    return
                conn.sendall(reply)
            conn.recv(1024)

    def __enter__(self) -> LineServer:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.sock.close()
        self.thread.join(timeout=5.0)


GREETING = b"Connected: Universal Robots Dashboard Server\n"


def test_reply_parsing_edge_cases():
    replies = [
        b"Robotmode: POWER_OFF\n",
        b"Safetystatus: PROTECTIVE_STOP\n",
        b"PLAYING  \n",
        b"Cannot unlock protective stop until 5s after occurrence. Always inspect cause of "
        b"protective stop before unlocking\n",
        b"Robotmode: FLYING\n",
    ]
    with LineServer(GREETING, replies) as srv, DashboardClient("127.0.0.1", srv.port) as d:
        assert d.robotmode() == "POWER_OFF"
        assert d.safetystatus() is DashboardSafetyStatus.PROTECTIVE_STOP
        assert d.program_state() == ProgramState("PLAYING", "")
        with pytest.raises(CommandRejected, match="5s after occurrence"):
            d.unlock_protective_stop()
        with pytest.raises(ProtocolError, match="unknown robot mode"):
            d.robotmode()


def test_bad_greeting_timeout_and_close():
    with LineServer(b"Hello\n", []) as srv:
        with pytest.raises(ProtocolError, match="greeting"):
            DashboardClient("127.0.0.1", srv.port).connect()
    with LineServer(GREETING, [b""]) as srv:
        d = DashboardClient("127.0.0.1", srv.port, reply_timeout=0.3)
        d.connect()
        with pytest.raises(DriverTimeout, match="reply to 'robotmode'"):
            d.robotmode()
    with LineServer(GREETING, []) as srv:
        d = DashboardClient("127.0.0.1", srv.port)
        d.connect()
        with pytest.raises(ConnectionLost):
            d.robotmode()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ConnectionFailed):
        DashboardClient("127.0.0.1", port, connect_timeout=0.3).connect()
