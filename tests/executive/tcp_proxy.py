"""A loopback TCP proxy for partition tests (issue 12 pt 3): put it between a Zenoh client (or a
router of a mesh) and the router it connects to, then ``cut()`` and ``heal()`` the link.

``cut()`` resets every live connection (RST: both ends notice at once) and refuses new ones
(accepted and closed at once, so the client's reconnection keeps retrying); ``heal()`` lets them
through again.  Loopback only, bounded (at most ``max_connections`` at once, and it stops by itself
after ``lifetime`` seconds), and closed by ``with``."""

from __future__ import annotations

import socket
import struct
import threading
import time

from executive import bus


class TcpProxy:
    def __init__(self, target_port: int, *, max_connections: int = 16, lifetime: float = 300.0) -> None:
        self.target = ("127.0.0.1", int(target_port))
        self.port = bus.free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.max_connections = max_connections
        self.lifetime = lifetime
        self.cut_count = 0
        self.accepted = 0
        self._cut = False
        self._lock = threading.Lock()
        self._conns: list[tuple[socket.socket, socket.socket]] = []
        self._stop = threading.Event()
        self._server: socket.socket | None = None
        self._thread: threading.Thread | None = None

    @classmethod
    def to(cls, endpoint: str, **kw) -> "TcpProxy":
        """A proxy to the router at ``tcp/127.0.0.1:PORT``."""
        return cls(int(endpoint.rsplit(":", 1)[1]), **kw)

    def __enter__(self) -> "TcpProxy":
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind(("127.0.0.1", self.port))
        srv.listen(16)
        srv.settimeout(0.1)
        self._server = srv
        self._started = time.monotonic()
        self._thread = threading.Thread(target=self._accept_loop, name=f"proxy-{self.port}", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)
        self._reset_all()
        if self._server is not None:
            self._server.close()
            self._server = None

    @property
    def live(self) -> int:
        with self._lock:
            return len(self._conns)

    def cut(self) -> None:
        """Drop every live connection and refuse new ones until :meth:`heal`."""
        with self._lock:
            self._cut = True
            self.cut_count += 1
        self._reset_all()

    def heal(self) -> None:
        with self._lock:
            self._cut = False

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _reset(sock: socket.socket) -> None:
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # RST, not FIN
        except OSError:
            pass
        try:
            sock.close()
        except OSError:
            pass

    def _reset_all(self) -> None:
        with self._lock:
            conns, self._conns = self._conns, []
        for a, b in conns:
            self._reset(a)
            self._reset(b)

    def _accept_loop(self) -> None:
        while not self._stop.is_set() and time.monotonic() - self._started < self.lifetime:
            try:
                client, _ = self._server.accept()
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            with self._lock:
                refuse = self._cut or len(self._conns) >= self.max_connections
            if refuse:
                self._reset(client)
                continue
            try:
                upstream = socket.create_connection(self.target, timeout=2.0)
            except OSError:
                self._reset(client)
                continue
            for sk in (client, upstream):
                sk.settimeout(0.2)
                sk.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._conns.append((client, upstream))
                self.accepted += 1
            for src, dst in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pump, args=(src, dst), daemon=True).start()
        self._reset_all()  # lifetime over: it stops by itself

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        while not self._stop.is_set():
            try:
                data = src.recv(65536)
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                break
            if not data:
                break
            try:
                dst.sendall(data)
            except OSError:
                break
        with self._lock:
            pair = next((p for p in self._conns if src in p), None)
            if pair is not None:
                self._conns.remove(pair)
        if pair is not None:
            self._reset(pair[0])
            self._reset(pair[1])
