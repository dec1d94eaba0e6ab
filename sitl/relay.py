"""A lossy, slow UDP link between a ground station and any vehicle (the SITL or MAVSDK's
server), for benchmarks and tests of the link itself.

:class:`LossyRelay` listens on 127.0.0.1 (the ground station sends to :attr:`port`, e.g.
``udpout:127.0.0.1:PORT``) and forwards every datagram to the vehicle's address, and the
vehicle's replies back to the last ground-station address heard. Each datagram, either way,
is dropped with probability ``loss`` and delayed by ``latency`` seconds of wall time (one way),
as a radio link would; the relay runs on a thread of its own. Unlike the SITL's own
``--loss`` / ``--latency``, it works for a vehicle that has no fault injection.
"""

from __future__ import annotations

import heapq
import itertools
import select
import socket
import threading
import time

import numpy as np


class LossyRelay:
    """Forward UDP datagrams between a ground station and ``vehicle`` (host, port).

    Use as a context manager, or call :meth:`start` / :meth:`stop`. ``dropped`` and
    ``forwarded`` count datagrams.
    """

    def __init__(
        self,
        vehicle: tuple[str, int],
        *,
        loss: float = 0.0,
        latency: float = 0.0,
        seed: int | None = None,
    ):
        if not 0.0 <= loss < 1.0:
            raise ValueError(f"loss must be in [0, 1), got {loss}")
        if latency < 0:
            raise ValueError(f"latency must be >= 0, got {latency}")
        self.vehicle = vehicle
        self.loss = float(loss)
        self.latency = float(latency)
        self._rng = np.random.default_rng(seed)
        self._gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._gcs_side.bind(("127.0.0.1", 0))
        self._vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_side.bind(("127.0.0.1", 0))
        for sock in (self._gcs_side, self._vehicle_side):
            sock.setblocking(False)
        self._gcs: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._order = itertools.count()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.forwarded = 0
        self.dropped = 0

    @property
    def port(self) -> int:
        """The port the ground station sends to."""
        return self._gcs_side.getsockname()[1]

    def start(self) -> LossyRelay:
        self._thread = threading.Thread(target=self._run, name="lossy relay", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._gcs_side.close()
        self._vehicle_side.close()

    def __enter__(self) -> LossyRelay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        sockets = [self._gcs_side, self._vehicle_side]
        while not self._stop.is_set():
            wait = 0.05
            if self._queue:
                wait = min(wait, max(0.0, self._queue[0][0] - time.monotonic()))
            ready, _, _ = select.select(sockets, [], [], wait)
            for sock in ready:
                self._read(sock)
            now = time.monotonic()
            while self._queue and self._queue[0][0] <= now:
                _, _, sock, data, dest = heapq.heappop(self._queue)
                try:
                    sock.sendto(data, dest)
                    self.forwarded += 1
                except OSError:
                    pass  # nobody listening: UDP drops it

    def _read(self, sock: socket.socket) -> None:
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # an ICMP error of an earlier send; select tells us if more waits
            if sock is self._gcs_side:
                self._gcs = addr
                out, dest = self._vehicle_side, self.vehicle
            elif self._gcs is None:
                continue  # the vehicle spoke first: nobody to hand it to yet
            else:
                out, dest = self._gcs_side, self._gcs
            if self.loss and self._rng.random() < self.loss:
                self.dropped += 1
                continue
            due = time.monotonic() + self.latency
            heapq.heappush(self._queue, (due, next(self._order), out, data, dest))
