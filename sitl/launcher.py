"""Start ``dcs-sitl`` as a child process (or a vehicle in a thread) for demos and tests.

Typical use, with a ground station listening on a free port::

    port = free_udp_port()
    with SitlProcess(["--connect", f"udpout:127.0.0.1:{port}", "--speedup", "10"]) as sitl:
        ...  # connect to udpin://127.0.0.1:{port}; sitl.pid, sitl.info["local"]

:class:`SitlProcess` runs ``sys.executable -m sitl ARGS``, waits until the child prints its
``dcs-sitl ready ...`` line (raising :class:`sitl.vehicle.SitlError` with the child's error
output if it exits or stays silent), and on exit terminates it by pid (SIGTERM, then SIGKILL
after ``stop_timeout``). The child gets ``--parent-pid`` of this process, so it stops by
itself if this process dies without stopping it (a crash, SIGKILL; see
:mod:`sitl.lifeline`), and shows as ``dcs-sitl`` in ``ps``. Its stdout and stderr are
drained by threads, so the child never blocks on a full pipe; the last lines of stderr are
kept in :attr:`SitlProcess.stderr_tail`.

:func:`start_vehicle` is the in-process alternative: a :class:`sitl.vehicle.Vehicle` running in
a thread (stop it with ``vehicle.stop()`` or a ``with`` block).
"""

from __future__ import annotations

import collections
import contextlib
import os
import queue
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Sequence

from sitl.__main__ import READY_PREFIX
from sitl.vehicle import SitlConfig, SitlError, Vehicle


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port on ``host`` that was free a moment ago (bind to port 0 and release it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def start_vehicle(config: SitlConfig | None = None, flow=None) -> Vehicle:
    """A :class:`Vehicle` running in a daemon thread (call ``stop()`` when done)."""
    return Vehicle(config, flow=flow).start()


class SitlProcess:
    """``dcs-sitl ARGS`` as a child process, ready once :meth:`start` returns.

    Parameters
    ----------
    args : command-line options of ``dcs-sitl``.
    ready_timeout : seconds to wait for the ready line.
    stop_timeout : seconds between SIGTERM and SIGKILL on stop.
    env : environment for the child (default: this process's).
    """

    def __init__(
        self,
        args: Sequence[str] = (),
        *,
        ready_timeout: float = 15.0,
        stop_timeout: float = 5.0,
        env: dict[str, str] | None = None,
    ):
        self.args = [str(a) for a in args]
        self.ready_timeout = ready_timeout
        self.stop_timeout = stop_timeout
        self.env = env
        self.info: dict[str, str] = {}
        self.stderr_tail: collections.deque[str] = collections.deque(maxlen=50)
        self.stdout_lines: collections.deque[str] = collections.deque(maxlen=200)
        self._proc: subprocess.Popen | None = None
        self._ready: queue.Queue[str | None] = queue.Queue()
        self._threads: list[threading.Thread] = []

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def returncode(self) -> int | None:
        return None if self._proc is None else self._proc.poll()

    @property
    def local_port(self) -> int:
        """The vehicle's own UDP port (from the ready line)."""
        return int(self.info["local"].rsplit(":", 1)[1])

    @property
    def gcs_url(self) -> str:
        """The URL a ground station on this host reaches a ``--connect udpin:`` vehicle at."""
        return f"udpout:127.0.0.1:{self.local_port}"

    def start(self) -> SitlProcess:
        """Start the child and wait for its ready line."""
        if self._proc is not None:
            raise RuntimeError("SITL process already started")
        env = dict(os.environ if self.env is None else self.env)
        env.setdefault("PYTHONUNBUFFERED", "1")
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "sitl", "--parent-pid", str(os.getpid()), *self.args],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        self._threads = [
            threading.Thread(target=self._drain_stdout, daemon=True),
            threading.Thread(target=self._drain_stderr, daemon=True),
        ]
        for t in self._threads:
            t.start()
        try:
            line = self._ready.get(timeout=self.ready_timeout)
        except queue.Empty:
            self.stop()
            raise SitlError(
                f"dcs-sitl gave no ready line within {self.ready_timeout:g} s" + self._stderr_hint()
            ) from None
        if line is None:
            self._wait_drained()
            code = self._proc.wait()
            raise SitlError(
                f"dcs-sitl exited with code {code} before it was ready" + self._stderr_hint()
            )
        self.info = dict(
            part.split("=", 1) for part in line[len(READY_PREFIX) :].split() if "=" in part
        )
        return self

    def _drain_stdout(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        ready_seen = False
        for line in self._proc.stdout:
            line = line.rstrip("\n")
            self.stdout_lines.append(line)
            if not ready_seen and line.startswith(READY_PREFIX):
                ready_seen = True
                self._ready.put(line)
        if not ready_seen:
            self._ready.put(None)

    def _drain_stderr(self) -> None:
        assert self._proc is not None and self._proc.stderr is not None
        for line in self._proc.stderr:
            self.stderr_tail.append(line.rstrip("\n"))

    def _wait_drained(self, timeout: float = 2.0) -> None:
        for t in self._threads:
            t.join(timeout)

    def _stderr_hint(self) -> str:
        tail = [line for line in self.stderr_tail if line.strip()]
        return f": {tail[-1]}" if tail else ""

    def stop(self) -> int | None:
        """Terminate the child by pid (SIGTERM, then SIGKILL); returns its exit code."""
        proc = self._proc
        if proc is None:
            return None
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(self.stop_timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(self.stop_timeout)
        self._wait_drained()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
        return proc.returncode

    def kill(self) -> None:
        """SIGKILL the child now and reap it (the last resort of a clean-up that hangs)."""
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(1.0)

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the child to exit by itself (e.g. with ``--duration``)."""
        assert self._proc is not None
        deadline = None if timeout is None else time.monotonic() + timeout
        code = self._proc.wait(timeout)
        self._wait_drained(2.0 if deadline is None else max(0.1, deadline - time.monotonic()))
        return code

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
