"""The pipe side of a `SharedCurriculum`: threads of the main process serving its hub.

A `multiprocessing.connection.Listener` on a Unix socket (with a random key) accepts one
connection per worker env, whichever way its process was started (fork, forkserver,
spawn: gymnasium's ``AsyncVectorEnv``, SB3's ``SubprocVecEnv``); a thread per connection
answers its requests through the hub. A connection that breaks without the worker's
``bye`` (its process died) drops the worker (`Hub.leave`, logged). `PipeServer.close`
ends every thread and connection it started.
"""

from __future__ import annotations

import contextlib
import secrets
import threading
from dataclasses import dataclass
from multiprocessing.connection import Client, Connection, Listener
from typing import Any

from .shared_hub import Hub, Reply

#: How often a serving thread looks whether the server is closing, in seconds.
POLL = 0.2


@dataclass(frozen=True)
class PipeLink:
    """What a worker needs to reach a `PipeServer` (picklable)."""

    address: str
    authkey: bytes
    replace: bool = False  # a second env of the same worker index is refused

    def connect(self, timeout: float | None) -> PipeClient:
        return PipeClient(Client(self.address, authkey=self.authkey), timeout)


class PipeClient:
    """A worker's connection: one request, then its answer."""

    def __init__(self, conn: Connection, timeout: float | None) -> None:
        self.conn, self.timeout = conn, timeout

    def call(self, request: dict[str, Any]) -> Reply:
        """Send ``request``, wait for the answer (`TimeoutError` after ``timeout`` s)."""
        self.conn.send(request)
        if self.timeout is not None and not self.conn.poll(self.timeout):
            raise TimeoutError(f"the shared curriculum did not answer within {self.timeout} s")
        reply: Reply = self.conn.recv()
        return reply

    def close(self) -> None:
        self.conn.close()


class PipeServer:
    """Serves ``hub`` to worker connections from threads of this process."""

    def __init__(self, hub: Hub) -> None:
        self.hub = hub
        self.authkey = secrets.token_bytes(32)
        self._listener = Listener(family="AF_UNIX", authkey=self.authkey)
        self.address: str = str(self._listener.address)
        self._closing = threading.Event()
        self._lock = threading.Lock()
        self.threads: list[threading.Thread] = []
        self._acceptor = threading.Thread(
            target=self._accept, name="acl-llm-shared-accept", daemon=True
        )
        self._acceptor.start()

    @property
    def link(self) -> PipeLink:
        return PipeLink(self.address, self.authkey)

    def _accept(self) -> None:
        while not self._closing.is_set():
            try:
                conn = self._listener.accept()
            except (OSError, EOFError):  # a failed handshake, or the listener closed
                continue
            if self._closing.is_set():
                conn.close()
                return
            thread = threading.Thread(
                target=self._serve, args=(conn,), name="acl-llm-shared-worker", daemon=True
            )
            with self._lock:
                self.threads.append(thread)
            thread.start()

    def _serve(self, conn: Connection) -> None:
        """Answer one connection until its ``bye``, its end, or the server's close."""
        worker: int | None = None  # the worker this connection said hello for
        clean = False
        try:
            while not self._closing.is_set():
                if not conn.poll(POLL):
                    continue
                request = conn.recv()
                reply = self.hub.handle(int(request["worker"]), request)
                if request["op"] == "hello" and "refused" not in reply:
                    worker = int(request["worker"])
                conn.send(reply)
                if request["op"] == "bye":
                    clean = True
                    return
        except (EOFError, OSError):
            pass  # the worker's process ended without a bye
        finally:
            conn.close()
            if worker is not None and not clean and not self._closing.is_set():
                with self.hub.lock:
                    self.hub.leave(worker, clean=False)

    def close(self) -> None:
        """Stop accepting, end every serving thread and close every connection."""
        if self._closing.is_set():
            return
        self._closing.set()
        with contextlib.suppress(OSError, EOFError):  # wakes the acceptor's accept()
            Client(self.address, authkey=self.authkey).close()
        self._acceptor.join(timeout=5)
        self._listener.close()
        with self._lock:
            threads = list(self.threads)
        for thread in threads:
            thread.join(timeout=5)
