"""A daemon thread handing a live link's messages to a consumer (monitor, sample recorder).

Imports no pymavlink, so modules that MAVProxy loads may use it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable
from typing import Any


class MessagePump:
    """Hand every message of ``types`` (None: every type) that ``conn`` receives, from any
    sender, to ``handle`` on a daemon thread. Use as a context manager or call
    :meth:`start` / :meth:`stop`; ``conn`` is a :class:`~dcs_gcs.link.connection.MavConnection`.
    """

    def __init__(
        self, conn: Any, types: Iterable[str] | None, handle: Callable[[Any], None], name: str
    ):
        self.conn = conn
        self._types = types
        self._handle = handle
        self._name = name
        self._stop = threading.Event()
        self._sub = None
        self._thread: threading.Thread | None = None

    def start(self):
        self._sub = self.conn.subscribe(self._types, from_target=False)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self._sub.get(0.1)
            if msg is not None:
                self._handle(msg)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._sub is not None:
            self._sub.close()
            self._sub = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
