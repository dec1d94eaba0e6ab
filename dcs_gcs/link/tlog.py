"""Telemetry logs (``.tlog``): every MAVLink packet in and out, as pymavlink's tools read them.

A ``.tlog`` is a sequence of records: an 8-byte big-endian timestamp (microseconds since the
UNIX epoch) followed by one raw MAVLink packet (v1 or v2, signed or not). pymavlink's
``mavutil.mavlink_connection("x.tlog")``, ``mavlogdump.py`` and MAVProxy read it.

:class:`TlogWriter` is thread-safe. A packet is queued in memory; a background thread writes
the queue to the operating system at least every ``flush_interval`` seconds, so a process that
is killed loses at most that much of the log (the OS keeps what was written), and a sender (the
offboard setpoint stream) never waits on the disk. :func:`read_tlog` reads a log back and stops
cleanly at a record cut off mid-way.
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

_STAMP = struct.Struct(">Q")
_MARKER_V1, _MARKER_V2 = 0xFE, 0xFD
_SIGNATURE_LEN = 13


class TlogWriter:
    """Append MAVLink packets with timestamps to ``path`` (truncated unless ``append``).

    Use as a context manager, or call :meth:`close`. ``count`` is the number of records.
    """

    def __init__(self, path: str | Path, *, flush_interval: float = 0.5, append: bool = False):
        self.path = Path(path)
        self.flush_interval = float(flush_interval)
        self._file = open(self.path, "ab" if append else "wb")  # noqa: SIM115 (closed in close())
        self._lock = threading.Lock()  # the queue; never held during file I/O
        self._io_lock = threading.Lock()  # the file
        self._queue: list[bytes] = []
        self._closed = threading.Event()
        self.count = 0
        self._flusher = threading.Thread(target=self._flush_loop, name="tlog flush", daemon=True)
        self._flusher.start()

    def write(self, packet: bytes | bytearray, timestamp: float | None = None) -> None:
        """Record one raw packet, stamped ``timestamp`` (UNIX seconds; now by default)."""
        stamp = time.time() if timestamp is None else timestamp
        usec = int(stamp * 1e6) & ~3  # pymavlink keeps the low 2 bits for a link number
        record = _STAMP.pack(usec) + bytes(packet)
        with self._lock:
            if self._closed.is_set():
                return
            self._queue.append(record)
            self.count += 1

    def flush(self) -> None:
        """Write the queued records to the operating system."""
        with self._io_lock:
            with self._lock:
                records, self._queue = self._queue, []
            if records and not self._file.closed:
                self._file.write(b"".join(records))
                self._file.flush()

    def _flush_loop(self) -> None:
        while not self._closed.wait(self.flush_interval):
            self.flush()

    def close(self) -> None:
        """Write what is queued and close (idempotent)."""
        with self._lock:
            self._closed.set()
        if self._flusher.is_alive() and self._flusher is not threading.current_thread():
            self._flusher.join(timeout=2.0)
        self.flush()
        with self._io_lock:
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def packet_length(buf: bytes | bytearray | memoryview, offset: int = 0) -> int | None:
    """Length of the MAVLink packet starting at ``offset`` (None: not a packet start, or the
    header is cut off)."""
    if offset + 3 > len(buf):
        return None
    marker, payload = buf[offset], buf[offset + 1]
    if marker == _MARKER_V2:
        signed = buf[offset + 2] & 0x01
        return 10 + payload + 2 + (_SIGNATURE_LEN if signed else 0)
    if marker == _MARKER_V1:
        return 6 + payload + 2
    return None


def read_tlog(path: str | Path) -> Iterator[tuple[float, Any]]:
    """Yield ``(unix_time, message)`` for every complete, valid record of a ``.tlog``.

    Stops at the first record that is cut off or does not start with a MAVLink marker (a
    log truncated by a killed process ends that way); records with a bad checksum are
    skipped.
    """
    data = Path(path).read_bytes()
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    offset = 0
    while offset + _STAMP.size < len(data):
        (usec,) = _STAMP.unpack_from(data, offset)
        start = offset + _STAMP.size
        length = packet_length(data, start)
        if length is None or start + length > len(data):
            return
        offset = start + length
        try:
            msg = parser.decode(bytearray(data[start:offset]))
        except mavlink.MAVError:
            continue
        yield usec * 1e-6, msg
