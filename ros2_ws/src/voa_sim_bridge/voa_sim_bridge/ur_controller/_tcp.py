"""A small threaded TCP server base: one accept thread, one thread per connection.

``stop()`` closes the listener, shuts every connection down (which wakes the blocked reads),
and joins every thread it started, so nothing outlives the server.
"""

from __future__ import annotations

import logging
import socket
import threading
from abc import ABC, abstractmethod

__all__ = ["TcpServer", "JOIN_TIMEOUT"]

#: Seconds ``stop()`` waits for each thread to end.
JOIN_TIMEOUT = 5.0
_ACCEPT_POLL = 0.1

_LOG = logging.getLogger("voa_sim_bridge.ur_controller")


class TcpServer(ABC):
    """Base class; subclasses implement :meth:`handle` (runs in the connection's thread).

    Parameters
    ----------
    host : str
        Address to bind; only loopback addresses are accepted.
    port : int
        TCP port; 0 picks a free one (see :attr:`port` after :meth:`start`).
    name : str
        Used in thread names and log lines.
    """

    def __init__(self, host: str, port: int, name: str) -> None:
        if host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError(f"the simulated controller binds loopback only, got {host!r}")
        if not 0 <= int(port) <= 65535:
            raise ValueError(f"invalid port {port}")
        self.host = "127.0.0.1" if host == "localhost" else host
        self._requested_port = int(port)
        self.name = name
        self._listener: socket.socket | None = None
        self._accept_thread: threading.Thread | None = None
        self._conns: dict[socket.socket, threading.Thread] = {}
        # A handler leaves _conns before it has finished (it still closes its socket), so
        # stop() joins from this set, which only ever drops threads that have ended.
        self._handlers: set[threading.Thread] = set()
        self._conns_lock = threading.Lock()
        self._stopping = threading.Event()
        self._port = 0
        self._accepted = 0

    @property
    def port(self) -> int:
        """The bound port (valid after :meth:`start`)."""
        return self._port

    @property
    def stopping(self) -> bool:
        """True once :meth:`stop` was called."""
        return self._stopping.is_set()

    def start(self) -> None:
        """Bind, listen and start accepting (raises OSError if the port is taken)."""
        if self._listener is not None:
            raise RuntimeError(f"{self.name} already started")
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.host, self._requested_port))
        except OSError:
            sock.close()
            raise
        sock.listen(8)
        sock.settimeout(_ACCEPT_POLL)
        self._listener = sock
        self._port = sock.getsockname()[1]
        self._accept_thread = threading.Thread(
            target=self._accept_loop, name=f"{self.name}-accept", daemon=True
        )
        self._accept_thread.start()
        _LOG.info("%s listening on %s:%d", self.name, self.host, self._port)

    def _accept_loop(self) -> None:
        assert self._listener is not None
        while not self._stopping.is_set():
            try:
                conn, addr = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                break
            conn.settimeout(None)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            t = threading.Thread(
                target=self._run_handler, args=(conn, addr), name=f"{self.name}-conn", daemon=True
            )
            with self._conns_lock:
                if self._stopping.is_set():
                    conn.close()
                    break
                self._conns[conn] = t
                self._accepted += 1
                self._handlers = {h for h in self._handlers if h.is_alive()}
                self._handlers.add(t)
            t.start()

    def _run_handler(self, conn: socket.socket, addr: tuple) -> None:
        try:
            self.handle(conn, addr)
        except OSError:
            pass  # peer went away or we are stopping
        except Exception:
            _LOG.exception("%s: connection handler failed", self.name)
        finally:
            with self._conns_lock:
                self._conns.pop(conn, None)
            try:
                conn.close()
            except OSError:
                pass

    @abstractmethod
    def handle(self, conn: socket.socket, addr: tuple) -> None:
        """Serve one connection until it closes."""

    def connection_count(self) -> int:
        """Number of open client connections."""
        with self._conns_lock:
            return len(self._conns)

    @property
    def connections_accepted(self) -> int:
        """Client connections accepted since :meth:`start` (open or closed)."""
        with self._conns_lock:
            return self._accepted

    def drop_connections(self) -> int:
        """Shut every open client connection down (the peer sees the connection close; the
        listener stays, so clients can reconnect); returns how many were dropped."""
        with self._conns_lock:
            conns = list(self._conns)
        for conn in conns:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        return len(conns)

    def stop(self) -> None:
        """Close everything and join every thread; safe to call twice."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        if self._listener is not None:
            try:
                # Wakes the accept thread at once (Linux); close alone waits for its poll.
                self._listener.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            try:
                self._listener.close()
            except OSError:
                pass
        if self._accept_thread is not None:
            self._accept_thread.join(JOIN_TIMEOUT)
        with self._conns_lock:
            conns = list(self._conns)
            handlers = list(self._handlers)
        for conn in conns:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._on_stop()
        for t in handlers:
            if t.ident is not None:  # never started if the accept thread outlived its join
                t.join(JOIN_TIMEOUT)

    def _on_stop(self) -> None:  # noqa: B027 (optional hook, empty by default)
        """Hook for subclasses: wake their extra threads before the joins."""


def recv_exact(conn: socket.socket, n: int) -> bytes | None:
    """Read exactly ``n`` bytes, or ``None`` if the peer closed first."""
    buf = bytearray()
    while len(buf) < n:
        chunk = conn.recv(n - len(buf))
        if not chunk:
            return None
        buf.extend(chunk)
    return bytes(buf)
