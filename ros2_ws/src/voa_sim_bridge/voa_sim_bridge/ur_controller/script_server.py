"""URScript socket server (the role of the controller's port 30002).

Clients send program text; a connection may carry several programs, one after the other, and
may stay open. Framing, as on the controller: a program starts with ``def name():`` or
``sec name():`` in column 1 and ends with a line ``end`` in column 1; it is compiled and started
as soon as its ``end`` arrives (a ``def`` program replaces the running one). A non-blank line
outside any program is run as a one-line program named ``unnamed``. Text left unfinished when
the connection closes is discarded and logged (a final ``end`` without its newline is fine).

Not simulated: the real port also *streams* secondary-interface state packages (10 Hz) to every
client; this server sends nothing back (use RTDE for state). Compile errors and runtime
exceptions go to the controller log (:meth:`SimulatedURController.log_messages`), which is where
PolyScope shows them.
"""

from __future__ import annotations

import socket

from ._tcp import TcpServer
from .ports import ControllerPort
from .urscript_interpreter import URScriptCompileError

__all__ = ["ScriptServer", "ScriptFramer"]

_MAX_PROGRAM_BYTES = 1 << 20


class ScriptFramer:
    """Splits a byte stream into complete program texts (see the module docstring)."""

    def __init__(self) -> None:
        self._pending = ""
        self._program: list[str] | None = None

    @property
    def partial(self) -> bool:
        """True if an unfinished program is buffered."""
        return self._program is not None or bool(self._pending.strip())

    def feed(self, text: str) -> list[str]:
        """Add ``text``; return every program completed by it, in order."""
        self._pending += text.replace("\r\n", "\n")
        out: list[str] = []
        while "\n" in self._pending:
            line, self._pending = self._pending.split("\n", 1)
            self._line(line, out)
        if len(self._pending) > _MAX_PROGRAM_BYTES:
            raise ValueError("line too long")
        return out

    def _line(self, line: str, out: list[str]) -> None:
        if self._program is None:
            if line.startswith(("def ", "sec ")):
                self._program = [line]
            elif line.strip() and not line.lstrip().startswith("#"):
                out.append(f"def unnamed():\n  {line.strip()}\nend\n")
            return
        self._program.append(line)
        if line.rstrip() == "end" and not line[:1].isspace():
            out.append("\n".join(self._program) + "\n")
            self._program = None
        elif sum(len(x) for x in self._program) > _MAX_PROGRAM_BYTES:
            raise ValueError("program too long")


class ScriptServer(TcpServer):
    """Accepts URScript on ``host:port`` for a controller."""

    def __init__(self, controller: ControllerPort, host: str, port: int) -> None:
        super().__init__(host, port, "ur-script")
        self.controller = controller

    def handle(self, conn: socket.socket, addr: tuple) -> None:
        framer = ScriptFramer()
        while not self.stopping:
            data = conn.recv(65536)
            if not data:
                break
            try:
                programs = framer.feed(data.decode("utf-8", "replace"))
            except ValueError as exc:
                self.controller.log("ERROR", f"Script connection dropped: {exc}", "URControl")
                return
            for text in programs:
                try:
                    self.controller.submit_script(text)
                except URScriptCompileError:
                    pass  # already logged by the controller
        # A last line without its newline still counts once the sender closes.
        for text in framer.feed("\n") if framer.partial else []:
            try:
                self.controller.submit_script(text)
            except URScriptCompileError:
                pass
        if framer.partial:
            self.controller.log(
                "WARNING", "Connection closed before the program's 'end': discarded", "URControl"
            )
