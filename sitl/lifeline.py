"""A SITL child that never outlives its parent, and that ``ps`` shows as ``dcs-sitl``.

:func:`watch_parent` calls ``on_exit`` as soon as the process ``pid`` ends, however it ends
(SIGKILL included): on Linux it waits on a pidfd (``os.pidfd_open``, readable when the
process terminates: an event, no polling); elsewhere, or if the pidfd cannot be opened, a
thread checks every :data:`POLL_INTERVAL` seconds whether this process was re-parented or
``pid`` is gone. :class:`sitl.launcher.SitlProcess` passes its own pid as ``--parent-pid``.

Why not ``PR_SET_PDEATHSIG``: Linux sends that signal when the *thread* that forked the
child ends, not the process, and the TUI starts its SITL from a worker thread that ends as
soon as the child is ready; the signal would stop the vehicle mid-flight.

:func:`set_process_name` sets the process title (``/proc/PID/cmdline``, what ``ps aux``
and ``pgrep -f`` read) with :mod:`setproctitle`, and the kernel's short name
(``/proc/PID/comm``, what plain ``ps``, ``top`` and ``pgrep`` read) to exactly ``dcs-sitl``.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
from collections.abc import Callable, Sequence

#: Seconds between checks when no pidfd is available.
POLL_INTERVAL = 0.2
#: The name the process shows under.
PROCESS_NAME = "dcs-sitl"


def set_process_name(argv: Sequence[str] = ()) -> None:
    """Show this process as ``dcs-sitl ARGV...`` (no-op if :mod:`setproctitle` is missing)."""
    try:
        import setproctitle
    except ImportError:  # pragma: no cover - a declared dependency
        return
    setproctitle.setproctitle(" ".join([PROCESS_NAME, *argv]))
    setproctitle.setthreadtitle(PROCESS_NAME)  # the main thread's name is the process's comm


def parent_alive(pid: int) -> bool:
    """Whether process ``pid`` still exists."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True


def watch_parent(pid: int, on_exit: Callable[[], None]) -> threading.Thread | None:
    """Call ``on_exit()`` once, from a daemon thread, when process ``pid`` ends.

    If ``pid`` is already gone, ``on_exit`` runs at once and None is returned. When ``pid``
    is this process's parent, being re-parented also counts as its end (a reused pid
    cannot hide it).
    """
    was_parent = os.getppid() == pid

    def gone() -> bool:
        return (was_parent and os.getppid() != pid) or not parent_alive(pid)

    if gone():
        on_exit()
        return None
    fd = None
    with contextlib.suppress(AttributeError, OSError):  # no pidfd here, or pid just ended
        fd = os.pidfd_open(pid)

    def wait() -> None:
        if fd is not None:
            poller = select.poll()
            poller.register(fd, select.POLLIN)
            while not poller.poll(None):
                pass
            os.close(fd)
        else:
            pause = threading.Event()
            while not gone():
                pause.wait(POLL_INTERVAL)
        on_exit()

    thread = threading.Thread(target=wait, name="parent watch", daemon=True)
    thread.start()
    return thread
