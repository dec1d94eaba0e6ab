"""MAVProxy as a child process, driven through its stdin, for the ``dcs`` module tests.

MAVProxy reads commands from stdin unless ``--non-interactive`` (which ignores stdin), so
the tests run it interactively with pipes: :meth:`MavProxy.send` writes a command line,
:meth:`MavProxy.wait_for` waits for a regular expression in its output. Every process is
stopped by its pid in the fixtures' teardown (stdin closed, then SIGTERM, then SIGKILL).
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sitl.launcher import SitlProcess

HERE = Path(__file__).parent

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
#: MAVProxy's default modules but ftp, terrain and adsb: against a vehicle without MAVFTP
#: (dcs-sitl) the ftp module's retries stall the main loop for seconds, longer than the
#: mission protocol's 1.5 s item timeout on a busy machine.
MODULES = "log,signing,wp,rally,fence,param,relay,tuneopt,arm,mode,misc,cmdlong,battery,output"


class MavProxy:
    """``mavproxy.py ARGS`` with its output collected line by line."""

    def __init__(self, args: list[str], cwd: Path):
        if not MAVPROXY.exists():
            pytest.skip(f"MAVProxy is not installed ({MAVPROXY} missing)")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env.pop("MAVLINK20", None)  # as a user starts it (pymavlink sets it once it saw MAVLink 2)
        self.proc = subprocess.Popen(
            [sys.executable, str(MAVPROXY), "--no-state", f"--default-modules={MODULES}", *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=cwd,
            env=env,
        )
        self.lines: list[str] = []
        self.times: list[float] = []  # seconds since start, per line
        self._t0 = time.monotonic()
        self.last_index = -1  # output line of the last wait_for match
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self.times.append(time.monotonic() - self._t0)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def send(self, command: str) -> int:
        """Write one command line; returns the output position to search from."""
        with self._cond:
            mark = len(self.lines)
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return mark

    def wait_for(self, pattern: str, timeout: float = 10.0, start: int = 0) -> re.Match:
        """The first match of ``pattern`` in an output line from index ``start`` on (its
        index is kept in :attr:`last_index`)."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        i = start
        with self._cond:
            while True:
                while i < len(self.lines):
                    m = rx.search(self.lines[i])
                    if m:
                        self.last_index = i
                        return m
                    i += 1
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    tail = "\n".join(self.transcript()[-40:])
                    raise AssertionError(f"no {pattern!r} within {timeout} s; output:\n{tail}")
                self._cond.wait(min(left, 0.2))

    def run(self, command: str, pattern: str, timeout: float = 10.0) -> re.Match:
        """Send ``command`` and wait for ``pattern`` in what it prints."""
        return self.wait_for(pattern, timeout, self.send(command))

    def transcript(self) -> list[str]:
        """Output lines with their times, for failure messages."""
        with self._cond:
            return [f"{t:7.2f} {line}" for t, line in zip(self.times, self.lines, strict=True)]

    def output(self, start: int = 0) -> list[str]:
        with self._cond:
            return list(self.lines[start:])

    def stop(self) -> None:
        proc = self.proc
        if proc.poll() is None:
            with contextlib.suppress(OSError):
                proc.stdin.close()  # EOF at the prompt ends MAVProxy cleanly
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.terminate()
                try:
                    proc.wait(5)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(5)
        self._reader.join(2)
        if proc.stdout is not None:
            proc.stdout.close()


@pytest.fixture
def mavproxy_factory(tmp_path):
    """``start(args) -> MavProxy`` in ``tmp_path``; all are stopped afterwards."""
    started: list[MavProxy] = []

    def start(args: list[str]) -> MavProxy:
        mp = MavProxy(args, tmp_path)
        started.append(mp)
        return mp

    yield start
    for mp in started:
        mp.stop()


@pytest.fixture
def sitl_factory():
    """``start(args) -> SitlProcess`` (started); all are stopped by pid afterwards."""
    started: list[SitlProcess] = []

    def start(args: list[str]) -> SitlProcess:
        sitl = SitlProcess(args)
        started.append(sitl)
        return sitl.start()

    yield start
    for sitl in started:
        sitl.stop()


def _make_plan():
    spec = importlib.util.spec_from_file_location(
        "mission_fixtures", HERE.parent / "mission" / "conftest.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.make_plan


#: ``make_plan(autopilot=..., hold_time=...)``: synthetic plans (tests/mission/conftest.py).
make_plan = _make_plan()


@pytest.fixture
def plan_factory():
    return make_plan


@pytest.fixture
def plan_json(tmp_path) -> Path:
    """A saved synthetic plan (three sensing waypoints; no planner run)."""
    path = tmp_path / "synthetic-plan.json"
    make_plan().save(path)
    return path
