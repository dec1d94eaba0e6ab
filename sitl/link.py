"""The vehicle's MAVLink 2 link over UDP, with loss and latency injection and signing.

``udpout:HOST:PORT`` sends to a ground station listening on HOST:PORT (MAVSDK
``udpin://HOST:PORT``) and takes its replies on the socket's own port. ``udpin:HOST:PORT``
binds HOST:PORT (port 0 picks a free one) and answers every peer it has heard from.

Fault injection: each datagram in either direction is dropped with probability ``loss`` and
delayed by ``latency`` simulation seconds (one way). Signing: with a 32-byte key the link signs
everything it sends and delivers only correctly signed messages; unsigned and wrongly signed
ones are dropped and counted in :attr:`LinkStats.rejected_unsigned` /
:attr:`LinkStats.rejected_bad_signature`, and change nothing else: the signature is checked
before the stream's timestamp is looked at (pymavlink's ``check_signature`` records the
timestamp of any packet first, so one forged packet with a future timestamp would lock its
stream out for good), and a ``udpin`` link adds a peer only for a packet it accepts.
"""

from __future__ import annotations

import hashlib
import heapq
import hmac
import itertools
import socket
import time
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

#: Most peers a ``udpin`` link answers at once (the most recently heard).
MAX_PEERS = 8
#: Start of the signing timestamp epoch (2015-01-01), Unix seconds.
_SIGNING_EPOCH = 1420070400


class LinkConfigError(ValueError):
    """A connection string that cannot be used."""


@dataclass
class LinkStats:
    """Packet counters of one link."""

    received: int = 0  #: datagrams delivered with at least one accepted message
    sent: int = 0  #: datagrams written to the socket
    dropped_in: int = 0  #: incoming datagrams dropped by loss injection
    dropped_out: int = 0  #: outgoing datagrams dropped by loss injection
    rejected_unsigned: int = 0  #: unsigned messages refused (signing on)
    rejected_bad_signature: int = 0  #: wrongly signed messages refused (signing on)
    parse_errors: int = 0  #: bytes that were not a valid MAVLink packet


def parse_url(url: str) -> tuple[str, str, int]:
    """``udpout:HOST:PORT`` / ``udpin:HOST:PORT`` (also ``udpout://``) -> (kind, host, port)."""
    text = url.strip()
    kind, sep, rest = text.partition(":")
    if not sep or kind not in ("udpout", "udpin"):
        raise LinkConfigError(f"{url!r}: expected udpout:HOST:PORT or udpin:HOST:PORT")
    rest = rest.removeprefix("//")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        raise LinkConfigError(f"{url!r}: expected {kind}:HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise LinkConfigError(f"{url!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535 or (kind == "udpout" and port == 0):
        raise LinkConfigError(f"{url!r}: port {port} is out of range")
    return kind, host, port


def parse_signing_key(text: str) -> bytes:
    """A signing key given as 64 hex digits -> 32 bytes."""
    try:
        key = bytes.fromhex(text.strip())
    except ValueError:
        raise LinkConfigError("signing key must be hexadecimal digits") from None
    if len(key) != 32:
        raise LinkConfigError(f"signing key must be 32 bytes (64 hex digits), got {len(key)}")
    return key


class _Codec(mavlink.MAVLink):
    """pymavlink's MAVLink 2 codec whose signature check looks at the stream's timestamp
    only once the signature is known to be right, so a packet that fails it changes no state
    (pymavlink itself records the timestamp first)."""

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        signed_part, signature = bytes(msgbuf[:-6]), bytes(msgbuf[-6:])
        expected = hashlib.sha256(self.signing.secret_key + signed_part).digest()[:6]
        if not hmac.compare_digest(expected, signature):
            return False
        return super().check_signature(msgbuf, srcSystem, srcComponent)


class Link:
    """A MAVLink 2 endpoint on one UDP socket.

    ``now`` arguments are simulation seconds (for latency). ``send`` queues a message;
    ``receive`` returns the messages due; ``flush`` writes the datagrams due.
    """

    def __init__(
        self,
        url: str,
        sysid: int = 1,
        compid: int = 1,
        *,
        loss: float = 0.0,
        latency: float = 0.0,
        signing_key: bytes | None = None,
        rng: np.random.Generator | None = None,
    ):
        if not 0.0 <= loss < 1.0:
            raise LinkConfigError(f"loss must be in [0, 1), got {loss}")
        if latency < 0:
            raise LinkConfigError(f"latency must be >= 0, got {latency}")
        self.kind, host, port = parse_url(url)
        self.url = url
        self.loss = float(loss)
        self.latency = float(latency)
        self.stats = LinkStats()
        self._rng = rng if rng is not None else np.random.default_rng()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self.kind == "udpin":
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self._sock.bind((host, port))
                self._peers: dict[tuple[str, int], float] = {}
                self._target = None
            else:
                ip = socket.gethostbyname(host)
                self._sock.bind(("127.0.0.1" if ip.startswith("127.") else "", 0))
                self._target = (ip, port)
        except OSError as exc:
            self._sock.close()
            raise LinkConfigError(f"{url!r}: cannot open UDP socket ({exc})") from None
        self._sock.setblocking(False)
        self.mav = _Codec(self, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.signing = signing_key is not None
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = int((time.time() - _SIGNING_EPOCH) * 1e5)
            self.mav.signing.allow_unsigned_callback = self._refuse
            self._seen_badsig = 0
        self._copies = 1
        self._order = itertools.count()
        self._inbox: list[tuple[float, int, bytes, tuple[str, int]]] = []
        self._outbox: list[tuple[float, int, bytes]] = []
        self._now = 0.0

    # addresses ---------------------------------------------------------------------
    @property
    def local_address(self) -> tuple[str, int]:
        """The socket's own (host, port)."""
        return self._sock.getsockname()[:2]

    def fileno(self) -> int:
        return self._sock.fileno()

    def _destinations(self) -> list[tuple[str, int]]:
        if self._target is not None:
            return [self._target]
        return list(self._peers)

    # sending -----------------------------------------------------------------------
    def send(self, msg, now: float | None = None, copies: int = 1) -> None:
        """Queue ``msg`` (a pymavlink message) at simulation time ``now``.

        ``copies > 1`` sends the same packet (same sequence number) that many times in one
        datagram, each copy lost or delivered independently (loss is per packet).
        """
        if now is not None:
            self._now = now
        self._copies = copies
        try:
            self.mav.send(msg)
        finally:
            self._copies = 1

    def write(self, buf: bytes) -> None:
        """pymavlink's file interface: one packed packet (and its copies) is one datagram."""
        kept = 0
        for _ in range(self._copies):
            if self.loss and self._rng.random() < self.loss:
                self.stats.dropped_out += 1
            else:
                kept += 1
        if not kept:
            return
        data = bytes(buf) * kept
        if self.latency:
            heapq.heappush(self._outbox, (self._now + self.latency, next(self._order), data))
        else:
            self._write_now(data)

    def _write_now(self, buf: bytes) -> None:
        for dest in self._destinations():
            try:
                self._sock.sendto(buf, dest)
                self.stats.sent += 1
            except OSError:
                # Nobody listening (ICMP port unreachable) or a full buffer: UDP drops it.
                pass

    def flush(self, now: float) -> None:
        """Write the delayed datagrams due at ``now``."""
        self._now = now
        while self._outbox and self._outbox[0][0] <= now:
            _, _, buf = heapq.heappop(self._outbox)
            self._write_now(buf)

    # receiving ---------------------------------------------------------------------
    def _refuse(self, mav, msg_id: int) -> bool:
        """Signing callback: refuse everything not correctly signed, and count it."""
        if mav.signing.badsig_count > self._seen_badsig:
            self._seen_badsig = mav.signing.badsig_count
            self.stats.rejected_bad_signature += 1
        else:
            self.stats.rejected_unsigned += 1
        return False

    def _read_socket(self) -> None:
        while True:
            try:
                data, addr = self._sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                # ICMP errors from an earlier send surface here on some systems.
                continue
            if self.loss and self._rng.random() < self.loss:
                self.stats.dropped_in += 1
                continue
            due = self._now + self.latency
            heapq.heappush(self._inbox, (due, next(self._order), data, addr))

    def _heard(self, addr: tuple[str, int]) -> None:
        """Answer ``addr`` from now on (``udpin``): it sent a message we accept."""
        if self._target is None:
            self._peers.pop(addr, None)
            self._peers[addr] = time.monotonic()
            while len(self._peers) > MAX_PEERS:
                self._peers.pop(next(iter(self._peers)))

    def receive(self, now: float) -> list:
        """Messages due at simulation time ``now`` (correctly signed ones, if signing)."""
        self._now = now
        self._read_socket()
        out = []
        while self._inbox and self._inbox[0][0] <= now:
            _, _, data, addr = heapq.heappop(self._inbox)
            accepted = 0
            for msg in self.mav.parse_buffer(data) or ():
                if msg.get_type() == "BAD_DATA":
                    if not (self.signing and "signature" in str(getattr(msg, "reason", ""))):
                        self.stats.parse_errors += 1
                    continue
                out.append(msg)
                accepted += 1
            if accepted:
                self.stats.received += 1
                self._heard(addr)
        return out

    def next_due(self) -> float | None:
        """Simulation time of the earliest delayed datagram, if any."""
        times = [q[0][0] for q in (self._inbox, self._outbox) if q]
        return min(times) if times else None

    def close(self) -> None:
        self._sock.close()
