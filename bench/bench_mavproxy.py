"""Benchmark of the ``dcs`` MAVProxy module: work on its threads and MAVProxy's responsiveness.

Baseline, in this process (best of two runs): the planner on a small spec and a
reconstruction from synthetic samples (a lawnmower path through the double gyre). Then the
same two jobs inside MAVProxy (``dcs plan``, ``dcs record`` + ``dcs reconstruct``) connected
to ``dcs-sitl`` at each ``--speedup`` (telemetry, and so MAVProxy's main-loop load, scales
with it), while the console is probed with ``dcs status`` every 0.2 s: its round-trip time
from stdin to the answer shows whether the main loop keeps running. Prints job times, their
ratio to the baseline, and the probe's median and maximum round trip, idle and during the
jobs.

    python bench/bench_mavproxy.py [--speedup 1 20]
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from dcs_gcs.flow import DoubleGyre, FlowSamples, Track
from dcs_gcs.mavproxy import work
from dcs_gcs.planner import plan_mission
from dcs_gcs.spec import MissionSpec
from sitl.launcher import SitlProcess, free_udp_port

ROOT = Path(__file__).resolve().parents[1]
SPEC = """\
name = "bench"
[planner]
m = 3
method = "qr"
c1 = 1
c2 = 1
ordering = "shuffle"
[trajectory]
nodes = 4
"""


def driver():
    """The MAVProxy driver of the tests (tests/mavproxy/conftest.py)."""
    path = ROOT / "tests" / "mavproxy" / "conftest.py"
    spec = importlib.util.spec_from_file_location("mavproxy_driver", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.MavProxy


def baseline(spec_path: Path, out: Path) -> tuple[float, float]:
    spec = MissionSpec.load(spec_path)
    t = time.perf_counter()
    plan_mission(spec)
    t_plan = time.perf_counter() - t
    flow = DoubleGyre()
    tt = np.arange(0.0, 6.0, 0.004)
    x = 0.1 + 1.8 * tt / 6.0
    y = 0.5 + 0.38 * np.sin(2 * np.pi * 2.5 * tt / 6.0)
    u, v = flow.velocity(x, y, tt)
    samples = FlowSamples(tt, x, y, np.asarray(u), np.asarray(v))
    t = time.perf_counter()
    work.reconstruct(spec, samples, Track(tt, x, y), out, {})
    return t_plan, time.perf_counter() - t


class Probe:
    """``dcs status`` every ``interval`` s; round-trip times, labelled by phase."""

    def __init__(self, mp, interval: float = 0.2):
        self.mp, self.interval = mp, interval
        self.phase = "idle"
        self.times: dict[str, list[float]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            phase = self.phase
            t = time.perf_counter()
            self.mp.run("dcs status", r"dcs status: link", 60)
            self.times.setdefault(phase, []).append(time.perf_counter() - t)
            self._stop.wait(self.interval)

    def __enter__(self) -> Probe:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(70)


def in_mavproxy(speedup: float, spec_path: Path, tmp: Path) -> dict:
    MavProxy = driver()
    port = free_udp_port()
    with SitlProcess(["--connect", f"udpout:127.0.0.1:{port}", "--speedup", str(speedup)]):
        mp = MavProxy([f"--master=udpin:127.0.0.1:{port}"], tmp)
        try:
            mp.wait_for(r"Detected vehicle", 15)
            mp.run("module load dcs_gcs.mavproxy", r"Loaded module dcs_gcs\.mavproxy", 15)
            with Probe(mp) as probe:
                time.sleep(2.0)
                probe.phase = "planning"
                m = mp.run(f"dcs plan {spec_path}", r"dcs plan: done in (\S+) s", 300)
                t_plan = float(m.group(1))
                probe.phase = "idle"
                mp.run("dcs record on", r"dcs record: recording")
                time.sleep(3.0)
                mp.run("dcs record off", r"dcs record: stopped")
                probe.phase = "reconstructing"
                m = mp.run(
                    f"dcs reconstruct {tmp / 'out'}", r"dcs reconstruct: done in (\S+) s", 300
                )
                t_recon = float(m.group(1))
                probe.phase = "idle"
                time.sleep(1.0)
        finally:
            mp.stop()
    return {"plan": t_plan, "reconstruct": t_recon, "probe": probe.times}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speedup", type=float, nargs="+", default=[1.0, 20.0])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        spec_path = tmp / "spec.toml"
        spec_path.write_text(SPEC)
        runs = [baseline(spec_path, tmp / "base") for _ in range(2)]
        t_plan, t_recon = min(r[0] for r in runs), min(r[1] for r in runs)
        print(
            f"baseline (this process, best of 2): plan {t_plan:.2f} s, reconstruct {t_recon:.2f} s"
        )
        for speedup in args.speedup:
            r = in_mavproxy(speedup, spec_path, tmp)
            print(
                f"MAVProxy, dcs-sitl --speedup {speedup:g}: plan {r['plan']:.2f} s "
                f"({r['plan'] / t_plan:.2f}x baseline), reconstruct {r['reconstruct']:.2f} s "
                f"({r['reconstruct'] / t_recon:.2f}x baseline)"
            )
            for phase, times in r["probe"].items():
                ms = [1000 * x for x in times]
                print(
                    f"  dcs status round trip while {phase}: median {statistics.median(ms):.0f} ms,"
                    f" max {max(ms):.0f} ms ({len(ms)} probes)"
                )


if __name__ == "__main__":
    main()
