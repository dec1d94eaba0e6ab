"""Connection URLs and a MAVLink 2 connection to one vehicle.

URLs (:class:`ConnectionUrl`) are accepted in pymavlink's form (``udpin:HOST:PORT``,
``udpout:HOST:PORT``, ``tcp:HOST:PORT``, ``tcpin:HOST:PORT``, a serial device
``/dev/ttyUSB0[:BAUD]``) and in MAVSDK's (``udpin://HOST:PORT``, ``udpout://HOST:PORT``,
``tcpout://HOST:PORT`` or the older ``tcp://``, ``tcpin://HOST:PORT``,
``serial:///dev/ttyUSB0:BAUD``), and converted both ways (a listening URL may give port 0:
the system picks a free one, see :attr:`MavConnection.local_port`) (:meth:`ConnectionUrl.pymavlink`,
:meth:`ConnectionUrl.mavsdk`) so that both backends reuse one URL.

:class:`MavConnection` opens the link with pymavlink (MAVLink 2, dialect ``common``), as
a ground station (system 255, component MAV_COMP_ID_MISSIONPLANNER by default). One
background thread reads every message, records it to the ``.tlog`` if one is given, and
hands it to the :class:`Subscription` queues that want it; the same thread sends a GCS
HEARTBEAT every second. Sending is thread-safe (``conn.send(msg)`` or
``conn.mav.<message>_send(...)``), and every outgoing packet is recorded too. With a
signing key, outgoing messages are signed and unsigned or wrongly signed incoming ones are
dropped (counted in :attr:`MavConnection.rejected`) without changing any state: the
signature is checked before the stream's timestamp is looked at (pymavlink records the
timestamp of every signed packet before it checks the signature, so one forged packet with
a future timestamp would shut the vehicle out), and a listening UDP link answers only
addresses it has accepted a message from. When signing keeps the link from working, the
errors say so (:class:`SigningMismatch`, :meth:`MavConnection.signing_problem`).
"""

from __future__ import annotations

import collections
import contextlib
import hashlib
import hmac
import re
import select
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from dcs_gcs.errors import LinkError
from dcs_gcs.link.roundtrip import RoundTrip
from dcs_gcs.link.tlog import TlogWriter

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER
DEFAULT_BAUD = 57600
DEFAULT_TARGET = (1, 1)


class ConnectionUrlError(LinkError):
    """A connection URL that cannot be parsed."""


class ConnectionFailed(LinkError):
    """The link could not be opened (port in use, no such device, ...)."""


class NoHeartbeat(LinkError):
    """The vehicle sent no HEARTBEAT within the timeout."""


class SigningKeyError(LinkError):
    """A signing key that is not 32 bytes of hex."""


class SigningMismatch(NoHeartbeat):
    """No heartbeat passed the signature check: the vehicle signs with another key, or does
    not sign while this link requires it."""


# --------------------------------------------------------------------------- URLs
_KINDS = ("udpin", "udpout", "tcp", "tcpin", "serial")
_PYMAVLINK = re.compile(r"^(udpin|udpout|udp|tcp|tcpin):([^:/]*):(\d+)$")
_MAVSDK = re.compile(r"^(udpin|udpout|udp|tcp|tcpout|tcpin)://([^:/]*):(\d+)$")
_SERIAL = re.compile(r"^(?:serial://)?(/dev/[^:,]+|COM\d+)(?:[:,](\d+))?$")


@dataclass(frozen=True)
class ConnectionUrl:
    """A parsed link address: ``kind`` one of udpin, udpout, tcp (client), tcpin, serial.

    For serial links ``host`` is the device and ``baud`` its rate; otherwise ``host`` and
    ``port`` are the socket address.
    """

    kind: str
    host: str
    port: int = 0
    baud: int = DEFAULT_BAUD

    @classmethod
    def parse(cls, url: str, baud: int | None = None) -> ConnectionUrl:
        """Parse a pymavlink- or MAVSDK-style URL; ``baud`` applies when the URL has none."""
        text = url.strip()
        m = _PYMAVLINK.match(text) or _MAVSDK.match(text)
        if m:
            scheme, host, port = m.group(1), m.group(2), int(m.group(3))
            kind = {"udp": "udpin", "tcpout": "tcp"}.get(scheme, scheme)
            listening = kind in ("udpin", "tcpin")
            if not (0 if listening else 1) <= port < 65536:
                raise ConnectionUrlError(f"{url!r}: port {port} is out of range 1-65535")
            if not host:
                if kind in ("udpout", "tcp"):
                    raise ConnectionUrlError(f"{url!r}: {kind} needs a host")
                host = "0.0.0.0"
            return cls(kind, host, port)
        m = _SERIAL.match(text)
        if m:
            rate = int(m.group(2)) if m.group(2) else (baud or DEFAULT_BAUD)
            if rate <= 0:
                raise ConnectionUrlError(f"{url!r}: baud rate must be positive")
            return cls("serial", m.group(1), 0, rate)
        raise ConnectionUrlError(
            f"{url!r} is not a connection URL (expected udpin:HOST:PORT, udpout:HOST:PORT, "
            "tcp:HOST:PORT, /dev/ttyX[:BAUD] or MAVSDK's udpin://HOST:PORT forms)"
        )

    def pymavlink(self) -> str:
        """The URL as pymavlink's ``mavlink_connection`` takes it (baud passed separately)."""
        if self.kind == "serial":
            return self.host
        return f"{self.kind}:{self.host}:{self.port}"

    def mavsdk(self) -> str:
        """The URL as MAVSDK 4's ``add_any_connection`` takes it."""
        if self.kind == "serial":
            return f"serial://{self.host}:{self.baud}"
        scheme = "tcpout" if self.kind == "tcp" else self.kind
        return f"{scheme}://{self.host}:{self.port}"

    def __str__(self) -> str:
        return self.pymavlink() + (f":{self.baud}" if self.kind == "serial" else "")


def parse_target(text: str) -> tuple[int, int]:
    """``SYS[:COMP]`` -> (system, component); the component defaults to 1 (autopilot)."""
    m = re.fullmatch(r"\s*(\d+)\s*(?::\s*(\d+)\s*)?", text)
    if not m:
        raise ConnectionUrlError(f"target {text!r}: expected SYS[:COMP], e.g. 1:1")
    system, comp = int(m.group(1)), int(m.group(2) or 1)
    if not (1 <= system <= 255 and 0 <= comp <= 255):
        raise ConnectionUrlError(f"target {text!r}: system 1-255, component 0-255")
    return system, comp


def parse_signing_key(key: str | bytes) -> bytes:
    """A MAVLink 2 signing key: 32 bytes, or 64 hex digits."""
    if isinstance(key, bytes):
        raw = key
    else:
        text = key.strip().lower().removeprefix("0x")
        if not re.fullmatch(r"[0-9a-f]{64}", text):
            raise SigningKeyError("signing key must be 64 hex digits (32 bytes)")
        raw = bytes.fromhex(text)
    if len(raw) != 32:
        raise SigningKeyError(f"signing key must be 32 bytes, got {len(raw)}")
    return raw


class _StrictSigning(mavlink.MAVLink):
    """pymavlink's MAVLink 2 codec, its signature check made to verify the signature before
    it touches the stream's timestamp: a packet that fails changes no state."""

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        tag = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
        return hmac.compare_digest(tag, bytes(msgbuf[-6:])) and super().check_signature(
            msgbuf, srcSystem, srcComponent
        )


def mavlink2_connection(
    url: ConnectionUrl, *, source_system: int, source_component: int
) -> mavutil.mavfile:
    """A pymavlink link (``mavutil.mavfile``) that speaks MAVLink 2 with the ``common``
    dialect whatever pymavlink's process-wide dialect is: its encoder/decoder is its own,
    so neither the ``MAVLINK20`` environment variable nor ``mavutil.set_dialect`` is touched.
    A ``tcp`` link connects once (pymavlink's retries print ``... sleeping`` on stdout and
    wait a second each). Raises OSError or ValueError when the link cannot be opened."""
    m = mavutil.mavlink_connection(
        url.pymavlink(),
        baud=url.baud,
        source_system=source_system,
        source_component=source_component,
        autoreconnect=False,
        retries=0,
    )
    m.mav = _StrictSigning(m, srcSystem=source_system, srcComponent=source_component)
    m.mav.robust_parsing = True
    m.WIRE_PROTOCOL_VERSION = mavlink.WIRE_PROTOCOL_VERSION
    m.first_byte = False  # no switch of the process-wide dialect on the first packet
    return m


# --------------------------------------------------------------------------- subscriptions
class Subscription:
    """A queue of incoming messages that match a filter; use as a context manager.

    ``get(timeout)`` returns the next message or None after ``timeout`` seconds. When
    ``maxlen`` messages are waiting, the oldest are dropped.
    """

    def __init__(self, owner: MavConnection, match: Callable[[Any], bool], maxlen: int):
        self._owner = owner
        self._match = match
        self._queue: collections.deque = collections.deque(maxlen=maxlen)
        self._ready = threading.Condition()

    def _offer(self, msg: Any) -> None:
        if self._match(msg):
            with self._ready:
                self._queue.append(msg)
                self._ready.notify()

    def get(self, timeout: float | None = None) -> Any | None:
        with self._ready:
            if not self._queue:
                self._ready.wait(timeout)
            return self._queue.popleft() if self._queue else None

    def close(self) -> None:
        self._owner._unsubscribe(self)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- connection
class MavConnection:
    """A MAVLink 2 link to one vehicle (see the module docstring).

    ``target`` is the vehicle's (system, component); ``tlog`` a path or an open
    :class:`TlogWriter` that records every message in and out; ``signing_key`` 32 bytes or
    64 hex digits. Use as a context manager, or call :meth:`open` / :meth:`close`.
    """

    def __init__(
        self,
        url: str | ConnectionUrl,
        *,
        target: tuple[int, int] = DEFAULT_TARGET,
        source_system: int = GCS_SYSTEM_ID,
        source_component: int = GCS_COMPONENT_ID,
        signing_key: str | bytes | None = None,
        tlog: str | Path | TlogWriter | None = None,
        heartbeat_interval: float = 1.0,
        baud: int | None = None,
    ):
        self.url = url if isinstance(url, ConnectionUrl) else ConnectionUrl.parse(url, baud)
        self.target = (int(target[0]), int(target[1]))
        self.source_system = int(source_system)
        self.source_component = int(source_component)
        self._signing_key = parse_signing_key(signing_key) if signing_key is not None else None
        self._tlog_arg = tlog
        self.tlog: TlogWriter | None = None
        self.heartbeat_interval = float(heartbeat_interval)
        self._m: Any = None
        self._lock = threading.RLock()
        self._subs: list[Subscription] = []
        self._subs_lock = threading.Lock()
        self._listeners: tuple[Callable[[Any], None], ...] = ()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._heartbeat = threading.Condition()
        self.last_heartbeat: Any | None = None
        self.last_heartbeat_time = 0.0
        self.round_trip = RoundTrip()  # measured by the protocols that run on this link
        self.received = 0
        self.sent = 0
        self.rejected = 0
        self.rejected_unsigned = 0
        self.rejected_bad_signature = 0
        self._target_rejected = {False: 0, True: 0}  # the target's rejected packets by signed
        self._target_accepted = 0  # messages from the target that passed the checks

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> MavConnection:
        """Open the link and start the reader/heartbeat thread."""
        if self._m is not None:
            return self
        try:
            m = mavlink2_connection(
                self.url, source_system=self.source_system, source_component=self.source_component
            )
        except (OSError, ValueError) as exc:
            raise ConnectionFailed(f"{self.url}: cannot open ({exc})") from None
        self._m = m
        encoder = m.mav
        encoder.send = self._locked_send  # every sender goes through the lock
        if self._signing_key is not None:
            m.setup_signing(self._signing_key, sign_outgoing=True)
        if self._tlog_arg is not None:
            self.tlog = (
                self._tlog_arg
                if isinstance(self._tlog_arg, TlogWriter)
                else TlogWriter(self._tlog_arg)
            )
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"mavlink {self.url}", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread, close the link and the tlog (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._m is not None:
            with contextlib.suppress(OSError):
                self._m.close()
            self._m = None
        if self.tlog is not None:
            self.tlog.close()
            self.tlog = None

    def __enter__(self) -> MavConnection:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._m is not None

    @property
    def local_port(self) -> int:
        """The port this side's socket is bound to (for ``udpin:HOST:0``, the one picked)."""
        if self._m is None:
            raise LinkError(f"{self.url}: the link is not open")
        sock = getattr(self._m, "listen", None) or getattr(self._m, "port", None)
        if not hasattr(sock, "getsockname"):
            raise LinkError(f"{self.url}: not a socket link")
        return int(sock.getsockname()[1])

    # ------------------------------------------------------------------ sending
    @property
    def mav(self) -> Any:
        """pymavlink's MAVLink encoder: ``conn.mav.<msg>_encode(...)`` / ``_send(...)``."""
        if self._m is None:
            raise LinkError(f"{self.url}: the link is not open")
        return self._m.mav

    def send(self, msg: Any) -> None:
        """Send one encoded message (thread-safe; recorded in the tlog)."""
        self.mav.send(msg)

    def _locked_send(self, msg: Any, force_mavlink1: bool = False) -> None:
        with self._lock:
            m = self._m
            if m is None:
                raise LinkError(f"{self.url}: the link is closed")
            type(m.mav).send(m.mav, msg, force_mavlink1=force_mavlink1)
            self.sent += 1
            if self.tlog is not None:
                self.tlog.write(msg.get_msgbuf())

    def send_raw(self, packet: bytes | bytearray) -> None:
        """Write one already packed MAVLink packet as it is (another MAVLink stack sharing
        this link, e.g. MAVSDK on a ``raw://`` connection); thread-safe and recorded in the
        tlog like every outgoing message."""
        with self._lock:
            m = self._m
            if m is None:
                raise LinkError(f"{self.url}: the link is closed")
            m.write(bytes(packet))
            self.sent += 1
            if self.tlog is not None:
                self.tlog.write(packet)

    def send_heartbeat(self) -> None:
        self.mav.heartbeat_send(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
        )

    # ------------------------------------------------------------------ receiving
    def subscribe(
        self,
        types: Iterable[str] | None = None,
        *,
        from_target: bool = True,
        maxlen: int = 100_000,
    ) -> Subscription:
        """A queue of incoming messages of ``types`` (all when None), by default only those
        sent by the target vehicle. Subscribe *before* sending the message a reply is
        expected to."""
        wanted = frozenset(types) if types is not None else None
        system, comp = self.target

        def match(msg: Any) -> bool:
            if wanted is not None and msg.get_type() not in wanted:
                return False
            return not from_target or (
                msg.get_srcSystem() == system and msg.get_srcComponent() == comp
            )

        sub = Subscription(self, match, maxlen)
        with self._subs_lock:
            self._subs.append(sub)
        return sub

    def add_listener(self, callback: Callable[[Any], None]) -> None:
        """Call ``callback(msg)`` on the reader thread for every valid incoming message, from
        any sender, before the subscriptions get it (keep it short: it delays the link)."""
        with self._subs_lock:
            self._listeners = (*self._listeners, callback)

    def remove_listener(self, callback: Callable[[Any], None]) -> None:
        with self._subs_lock:
            self._listeners = tuple(c for c in self._listeners if c is not callback)

    def _unsubscribe(self, sub: Subscription) -> None:
        with self._subs_lock:
            if sub in self._subs:
                self._subs.remove(sub)

    def recv_match(
        self, types: Iterable[str], timeout: float, condition: Callable[[Any], bool] | None = None
    ) -> Any | None:
        """The next message from the target of one of ``types`` (and meeting ``condition``)
        within ``timeout`` seconds, else None. Only messages arriving after the call count."""
        deadline = time.monotonic() + timeout
        with self.subscribe(types) as sub:
            while (left := deadline - time.monotonic()) > 0:
                msg = sub.get(left)
                if msg is not None and (condition is None or condition(msg)):
                    return msg
        return None

    def wait_heartbeat(self, timeout: float = 5.0) -> Any:
        """Wait for a HEARTBEAT from the target; raises :class:`NoHeartbeat`."""
        if self._m is None:
            self.open()
        deadline = time.monotonic() + timeout
        with self._heartbeat:
            while self.last_heartbeat is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    text = (
                        f"{self.url}: no heartbeat from system {self.target[0]} component "
                        f"{self.target[1]} within {timeout:g} s"
                    )
                    problem = self.signing_problem()
                    if problem:
                        raise SigningMismatch(f"{text}: {problem}")
                    raise NoHeartbeat(text)
                self._heartbeat.wait(left)
            return self.last_heartbeat

    def signing_problem(self) -> str | None:
        """What signing does to this link, if it keeps the vehicle and us apart: the
        vehicle's messages fail our check (another key, or unsigned), or it signs while we
        do not (it may then ignore what we send). None when nothing points to signing."""
        unsigned, bad = self._target_rejected[False], self._target_rejected[True]
        if self._target_accepted:
            unsigned = bad = 0  # the vehicle gets through: the rejected ones were not its own
        if bad:
            return (
                f"{bad} signed messages from the vehicle failed the signature check: "
                "it signs with another key"
            )
        if unsigned:
            return (
                f"{unsigned} unsigned messages from the vehicle were rejected: this link "
                "signs, the vehicle does not"
            )
        hb = self.last_heartbeat
        if self._signing_key is None and hb is not None and _signed(hb.get_msgbuf()):
            return (
                "the vehicle signs its messages and this link does not: it may ignore "
                "unsigned ones (give its signing key)"
            )
        return None

    def heartbeat_age(self) -> float:
        """Seconds since the target's last HEARTBEAT (inf if none yet)."""
        if self.last_heartbeat is None:
            return float("inf")
        return time.monotonic() - self.last_heartbeat_time

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        next_beat = 0.0
        m = self._m
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_beat and self.heartbeat_interval > 0:
                with contextlib.suppress(OSError, LinkError):
                    self.send_heartbeat()
                next_beat = now + self.heartbeat_interval
            wait = 0.1
            if self.heartbeat_interval > 0:
                wait = min(wait, max(0.0, next_beat - time.monotonic()))
            try:
                ready, _, _ = select.select([m.fd], [], [], wait)
            except (OSError, ValueError):
                if self._stop.is_set():
                    return
                time.sleep(wait)
                continue
            if not ready:
                continue
            got = 0
            while not self._stop.is_set():
                try:
                    with self._lock:
                        msgs = self._read(m)
                except (OSError, ValueError):
                    msgs = None
                if msgs is None:
                    break
                got += len(msgs)
                for msg in msgs:
                    self._dispatch(msg)
            if not got:
                time.sleep(0.01)  # readable yet nothing parsed (e.g. a closed TCP peer)

    @staticmethod
    def _read(m: Any) -> list | None:
        """The messages of the next datagram (UDP) or the next message, None when nothing
        more is waiting. A listening UDP link replies to every address it has heard from:
        an address is added only once a message from it passed the checks (pymavlink adds
        every sender, so a forged packet would redirect our replies)."""
        if not (isinstance(m, mavutil.mavudp) and m.udp_server):
            msg = m.recv_msg()
            return None if msg is None else [msg]
        try:
            data, addr = m.port.recvfrom(65535)
        except (BlockingIOError, InterruptedError):
            return None
        msgs = m.mav.parse_buffer(data) or []
        if any(msg.get_type() != "BAD_DATA" for msg in msgs):
            m.clients.add(addr)
            m.clients_last_alive[addr] = time.time()
            m.last_address = addr
        return msgs

    def _dispatch(self, msg: Any) -> None:
        if msg.get_type() == "BAD_DATA":
            if "signature" in str(getattr(msg, "reason", "")).lower():
                self._rejected(bytes(msg.data))
            return
        self.received += 1
        if self.tlog is not None:
            self.tlog.write(msg.get_msgbuf())
        from_target = (msg.get_srcSystem(), msg.get_srcComponent()) == self.target
        self._target_accepted += from_target
        if from_target and msg.get_type() == "HEARTBEAT":
            with self._heartbeat:
                self.last_heartbeat = msg
                self.last_heartbeat_time = time.monotonic()
                self._heartbeat.notify_all()
        for listener in self._listeners:
            listener(msg)
        with self._subs_lock:
            subs = list(self._subs)
        for sub in subs:
            sub._offer(msg)

    def _rejected(self, packet: bytes) -> None:
        """Count a packet that failed the signature check, by kind and by sender."""
        signed = _signed(packet)
        if packet[:1] == b"\xfd" and len(packet) > 6:
            source = (packet[5], packet[6])
        elif packet[:1] == b"\xfe" and len(packet) > 4:
            source = (packet[3], packet[4])
        else:
            source = None
        self.rejected += 1
        if signed:
            self.rejected_bad_signature += 1
        else:
            self.rejected_unsigned += 1
        if source == self.target:
            self._target_rejected[signed] += 1


def _signed(packet: bytes | bytearray) -> bool:
    """Whether a packet carries a signature (MAVLink 2, incompat flag 0x01), checked or not."""
    return len(packet) > 2 and packet[0] == 0xFD and bool(packet[2] & mavlink.MAVLINK_IFLAG_SIGNED)


def connect(
    url: str | ConnectionUrl,
    *,
    timeout: float = 5.0,
    **kwargs: Any,
) -> MavConnection:
    """Open a :class:`MavConnection` and wait for the vehicle's heartbeat.

    Closes the link again and raises :class:`NoHeartbeat` if the vehicle stays silent.
    """
    conn = MavConnection(url, **kwargs).open()
    try:
        conn.wait_heartbeat(timeout)
    except BaseException:
        conn.close()
        raise
    return conn
