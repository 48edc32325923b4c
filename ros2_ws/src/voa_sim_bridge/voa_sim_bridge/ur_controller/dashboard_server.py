"""Dashboard server (the controller's port 29999): one text command per line, one line back.

On connect the server greets with ``Connected: Universal Robots Dashboard Server``. Commands are
case-insensitive; replies (e-Series texts):

==============================  =====================================================
command                         reply
==============================  =====================================================
``play``                        ``Starting program`` / ``Failed to execute: play``
``stop``                        ``Stopped`` / ``Failed to execute: stop``
``pause``                       ``Pausing program`` / ``Failed to execute: pause``
``quit``                        ``Disconnected`` (then the server closes the connection)
``robotmode``                   ``Robotmode: RUNNING`` (any :class:`RobotMode` name)
``safetystatus``                ``Safetystatus: NORMAL`` (any :class:`SafetyMode` name)
``safetymode``                  ``Safetymode: NORMAL``
``programState``                ``STOPPED <name>`` / ``PLAYING <name>`` / ``PAUSED <name>``
``running``                     ``Program running: true`` / ``Program running: false``
``unlock protective stop``      ``Protective stop releasing`` / ``Cannot unlock ...``
``close safety popup``          ``closing safety popup``
``close popup``                 ``closing popup``
``popup <text>``                ``showing popup``
``addToLog <text>``             ``Added log message`` / ``No log message to add``
``get loaded program``          ``Loaded program: <name>`` / ``No program loaded``
``load <file>``                 ``File not found: <file>`` (no program files in the sim)
``power on`` / ``power off``    ``Powering on`` / ``Powering off``
``brake release``               ``Brake releasing``
``is in remote control``        ``true``
``isProgramSaved``              ``true <name>``
``PolyscopeVersion``            ``URSoftware <major>.<minor>.<bugfix>.<build> (simulated)``
``version``                     ``<major>.<minor>.<bugfix>.<build>``
``get robot model``             ``UR5``
``get serial number``           the configured serial number
``shutdown``                    ``Shutting down`` (the simulation keeps running)
anything else                   ``could not understand: '<command>'``
==============================  =====================================================

``<name>`` is the running program's ``def`` name (the last one after it ended), or
``<unnamed>`` if none ran yet.
"""

from __future__ import annotations

import socket
import threading

from ._tcp import TcpServer
from .ports import ControllerPort
from .state import UNLOCK_REFUSED, RobotMode, RuntimeState, SafetyMode

__all__ = ["DashboardServer", "BANNER"]

#: Greeting sent on connect.
BANNER = "Connected: Universal Robots Dashboard Server"


class DashboardServer(TcpServer):
    """Dashboard text protocol on ``host:port`` for a controller.

    Attributes
    ----------
    commands_received : list of str
        Every command line received (stripped), in arrival order over all connections.
    """

    def __init__(self, controller: ControllerPort, host: str, port: int) -> None:
        super().__init__(host, port, "ur-dashboard")
        self.controller = controller
        self.commands_received: list[str] = []
        self._record_lock = threading.Lock()

    def handle(self, conn: socket.socket, addr: tuple) -> None:
        conn.sendall((BANNER + "\n").encode())
        buf = b""
        while not self.stopping:
            data = conn.recv(4096)
            if not data:
                return
            buf += data
            while b"\n" in buf:
                raw, buf = buf.split(b"\n", 1)
                command = raw.decode("utf-8", "replace").strip()
                if not command:
                    continue
                with self._record_lock:
                    self.commands_received.append(command)
                reply, close = self.reply(command)
                conn.sendall((reply + "\n").encode())
                if close:
                    return

    def reply(self, command: str) -> tuple[str, bool]:
        """The reply line for ``command`` and whether to close the connection."""
        ctl = self.controller
        cmd = " ".join(command.split())
        low = cmd.lower()
        ver = ".".join(str(v) for v in ctl.controller_version)
        if low == "play":
            return ("Starting program" if ctl.play() else "Failed to execute: play"), False
        if low == "stop":
            ctl.stop_program()
            return "Stopped", False
        if low == "pause":
            return ("Pausing program" if ctl.pause() else "Failed to execute: pause"), False
        if low == "quit":
            return "Disconnected", True
        state = ctl.state()
        if low == "robotmode":
            return f"Robotmode: {RobotMode(state.robot_mode).name}", False
        if low == "safetystatus":
            return f"Safetystatus: {SafetyMode(state.safety_mode).name}", False
        if low == "safetymode":
            return f"Safetymode: {SafetyMode(state.safety_mode).name}", False
        if low == "programstate":
            rs, name = ctl.program_state()
            label = {RuntimeState.PLAYING: "PLAYING", RuntimeState.PAUSED: "PAUSED"}.get(
                rs, "STOPPED"
            )
            return f"{label} {name}", False
        if low == "running":
            running = ctl.program_running()
            return f"Program running: {'true' if running else 'false'}", False
        if low == "unlock protective stop":
            return (
                "Protective stop releasing" if ctl.unlock_protective_stop() else UNLOCK_REFUSED
            ), False
        if low == "close safety popup":
            return "closing safety popup", False
        if low == "close popup":
            return "closing popup", False
        if low.startswith("popup"):
            return "showing popup", False
        if low.startswith("addtolog"):
            msg = cmd[len("addToLog") :].strip()
            if not msg:
                return "No log message to add", False
            ctl.log("INFO", msg, "Dashboard")
            return "Added log message", False
        if low == "get loaded program":
            _, name = ctl.program_state()
            return (
                "No program loaded" if name == "<unnamed>" else f"Loaded program: {name}"
            ), False
        if low.startswith("load "):
            return f"File not found: {cmd[5:].strip()}", False
        if low == "power on":
            ctl.power_on()
            return "Powering on", False
        if low == "power off":
            ctl.power_off()
            return "Powering off", False
        if low == "brake release":
            ctl.brake_release()
            return "Brake releasing", False
        if low == "is in remote control":
            return "true", False
        if low == "isprogramsaved":
            return f"true {ctl.program_state()[1]}", False
        if low == "polyscopeversion":
            return f"URSoftware {ver} (simulated)", False
        if low == "version":
            return ver, False
        if low == "get robot model":
            return "UR5", False
        if low == "get serial number":
            return ctl.serial_number, False
        if low == "shutdown":
            return "Shutting down", False
        return f"could not understand: '{command}'", False
