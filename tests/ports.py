"""Loopback ports for the tests, free of races between pytest-xdist workers.

``sitl.launcher.free_udp_port`` asks the kernel for an ephemeral port and releases it, so
another worker's next ephemeral socket may be given the same port before the test binds it.
:func:`free_udp_port` here takes ports below the kernel's ephemeral range
(``/proc/sys/net/ipv4/ip_local_port_range``), which the kernel never hands out by itself, in a
block of its own for each worker (``PYTEST_XDIST_WORKER``), in turn, each one checked free for
UDP and TCP before it is returned.
"""

from __future__ import annotations

import itertools
import os
import socket
from pathlib import Path

LOWEST = 20000


def _ephemeral_low() -> int:
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768  # Linux's default


def _block() -> range:
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    count = max(int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1), index + 1)
    high = max(_ephemeral_low(), LOWEST + 1000 * count)
    size = (high - LOWEST) // count
    return range(LOWEST + index * size, LOWEST + (index + 1) * size)


_PORTS = itertools.cycle(_block())


def _bindable(port: int) -> bool:
    for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
        with socket.socket(socket.AF_INET, kind) as sock:
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


def free_udp_port() -> int:
    """The next port of this worker's block that is free on 127.0.0.1 (UDP and TCP)."""
    for _ in range(1000):
        port = next(_PORTS)
        if _bindable(port):
            return port
    raise RuntimeError("no free port in 1000 tries of this worker's block")
