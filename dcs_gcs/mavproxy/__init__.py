"""dcs-gcs inside MAVProxy: the ``dcs`` command (plan, show, upload, fly, record, reconstruct).

Load it at the MAVProxy prompt with ``module load dcs_gcs.mavproxy`` (MAVProxy imports the
name as a Python module once ``MAVProxy.modules.mavproxy_dcs_gcs.mavproxy`` is not found;
its ``init(mpstate)`` is below), or start MAVProxy with ``--load-module dcs_gcs.mavproxy``.
The module's name in ``module list`` / ``module unload`` is ``dcs_gcs.mavproxy`` too.

A session against the built-in vehicle::

    dcs-sitl --connect udpout:127.0.0.1:14550 --speedup 5
    mavproxy.py --master=udpin:127.0.0.1:14550
    module load dcs_gcs.mavproxy
    dcs plan missions/double_gyre.toml      # background thread; progress on the console
    dcs show                                # waypoints, order, D/E/F, mission items
    dcs upload                              # through MAVProxy's wp module; `wp list` shows it
    dcs record on                           # WIND_COV flow samples from the vehicle
    dcs fly                                 # arm, mission mode, MISSION_START
    ...                                     # "dcs: mission complete"
    dcs record off
    dcs reconstruct [OUTDIR]                # figures, samples and error summary

Planning and reconstruction run on worker threads and report from ``idle_task``; nothing
waits in MAVProxy's main loop. A sub-command that fails prints one line ``dcs SUB: error:
MESSAGE`` and the module stays loaded. The module never imports :mod:`dcs_gcs.link.connection`
(it would switch pymavlink's dialect under MAVProxy).
"""

from __future__ import annotations

from typing import Any


def init(mpstate: Any):
    """MAVProxy's module entry point."""
    from dcs_gcs.mavproxy.module import DcsModule

    return DcsModule(mpstate)
