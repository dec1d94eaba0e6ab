"""``dcs-gcs tui``: registered with its options (the app itself is tested in tests/tui); a
signal ends it and its planner."""

from __future__ import annotations

import contextlib
import os
import pty
import select
import shutil
import signal
import sys
import time
from pathlib import Path

from dcs_gcs.cli import build_parser
from dcs_gcs.cli.tui_cmd import run


def test_tui_command_parses_its_options():
    args = build_parser().parse_args(["tui", "--spec", "m.toml", "--flow", "f.npz"])
    assert args.func is run and args.spec == "m.toml" and args.flow == "f.npz"
    args = build_parser().parse_args(["tui"])
    assert args.spec is None and args.flow is None and not args.yes and args.via == "pymavlink"
    args = build_parser().parse_args(["tui", "--yes", "--via", "mavsdk"])
    assert args.yes and args.via == "mavsdk"


def _read(fd: int, timeout: float) -> bytes:
    ready, _, _ = select.select([fd], [], [], timeout)
    if not ready:
        return b""
    try:
        return os.read(fd, 65536)
    except OSError:  # the terminal closed
        return b""


def _wait_for(fd: int, text: bytes, timeout: float = 60) -> None:
    screen, deadline = b"", time.monotonic() + timeout
    while text not in screen:
        assert time.monotonic() < deadline, f"{text!r} never appeared on the screen"
        screen += _read(fd, 0.5)


def test_sigterm_ends_the_tui_and_its_planner(processes):
    """In a real terminal (a pty): plan (view 2, key p), and once the planner child runs,
    SIGTERM: the app exits with 130 and the child is gone."""
    script = shutil.which("dcs-gcs", path=str(Path(sys.executable).parent))
    assert script
    pid, fd = pty.fork()
    if pid == 0:  # the child: the TUI on the pty
        os.execv(script, [script, "tui"])
    planner: list[int] = []
    try:
        _wait_for(fd, b"Flow")
        os.write(fd, b"2")  # the plan view: its footer offers Cancel
        _wait_for(fd, b"Cancel")
        os.write(fd, b"\x1b")  # out of any field
        # A terminal sends Alt+p as ESC p: the key must come after the ESC timeout.
        until = time.monotonic() + 0.5
        while time.monotonic() < until:
            _read(fd, until - time.monotonic())
        os.write(fd, b"p")  # plan
        deadline = time.monotonic() + 60
        while not planner and time.monotonic() < deadline:
            _read(fd, 0.2)
            planner = [
                c
                for c in processes(parent=pid)
                if b"resource_tracker" not in Path(f"/proc/{c}/cmdline").read_bytes()
            ]
        assert planner, "the planner child did not start"
        os.kill(pid, signal.SIGTERM)
        deadline, status = time.monotonic() + 30, None
        while status is None and time.monotonic() < deadline:
            _read(fd, 0.2)
            done, code = os.waitpid(pid, os.WNOHANG)
            status = code if done else None
        assert status is not None, "the TUI did not exit after SIGTERM"
        assert os.waitstatus_to_exitcode(status) == 130
        assert not [c for c in planner if Path(f"/proc/{c}").exists()]
    finally:
        for p in (pid, *planner):
            with contextlib.suppress(ProcessLookupError, ChildProcessError):
                os.kill(p, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)
        os.close(fd)
