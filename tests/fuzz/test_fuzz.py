"""The fuzz target in the test suite: the kept corpus and a fast sample of generated cases in
the default run (in this process, through ``main``), the full run (``tests/fuzz/run.py``,
10 000 cases in worker processes) as a ``slow`` test."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import fuzzer
import mutate
import pytest

#: Generated cases of the default run: a fixed sample (the same every run), a few seconds.
SAMPLE = 24
#: The targets of the flow and mission files.
FILE_TARGETS = ["nc", "npz", "qgc", "wpl"]


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    return fuzzer.Seeds(tmp_path_factory.mktemp("seeds"))


def _run(case: fuzzer.Case, where: Path) -> dict:
    files = {k: str(v) if isinstance(v, Path) else v for k, v in case.files.items()}
    return fuzzer.run_case(files, case.argv, where, case.names)


def test_the_corpus_replays_without_a_failure(seeds, tmp_path):
    """Every case a fuzz run found (kept in ``corpus/*.jsonl``, with what it found) and the
    hand-made ones: each ends in exit 0 or one error line."""
    entries = fuzzer.load_corpus()
    assert len(entries) >= 20
    for i, entry in enumerate(entries):
        result = _run(fuzzer.replay(seeds, entry), tmp_path / f"c{i}")
        assert result["kind"] in ("ok", "refused"), (entry, result["stderr"])


def test_a_sample_of_every_target(seeds, tmp_path):
    entries = fuzzer.generate(seeds, SAMPLE, seed=0, targets=["plan", "sidecar", "spec", "tlog"])
    assert {e["target"] for e in entries} == {"plan", "sidecar", "spec", "tlog"}
    kinds = []
    for i, case in enumerate(fuzzer.replay(seeds, e) for e in entries):
        result = _run(case, tmp_path / f"s{i}")
        assert result["kind"] in ("ok", "refused"), (case.recipe, result["stderr"])
        kinds.append(result["kind"])
    assert "refused" in kinds  # the sample reaches the readers' errors


def test_a_sample_of_the_file_targets(seeds, tmp_path):
    """Flow files (.npz, NetCDF) through modes, waypoints and plan; mission files (.plan,
    .waypoints) read, written back and read again: each handled, a refusal naming the file."""
    entries = fuzzer.generate(seeds, SAMPLE, seed=0, targets=FILE_TARGETS)
    assert {e["target"] for e in entries} == set(FILE_TARGETS)
    kinds = []
    for i, case in enumerate(fuzzer.replay(seeds, e) for e in entries):
        result = _run(case, tmp_path / f"f{i}")
        assert result["kind"] in ("ok", "refused"), (case.recipe, result["stderr"])
        kinds.append(result["kind"])
    assert {"ok", "refused"} <= set(kinds)


def test_the_round_trip_catches_a_changed_mission(seeds, tmp_path, monkeypatch):
    """The mission targets' round trip is a check that can fail: a writer that loses the
    last item is a RoundTripError (reported as a traceback), not a pass."""
    import dcs_gcs.mission

    def lossy(path, mission):
        mission = dcs_gcs.mission.Mission(mission.items[:-1], mission.home, mission.autopilot)
        return write(path, mission)

    write = dcs_gcs.mission.write_wpl
    case = fuzzer.wpl_case(seeds, {"seed": "px4.waypoints", "lines": [], "bytes": [],
                                   "autopilot": "px4"})  # fmt: skip
    assert _run(case, tmp_path / "good")["kind"] == "ok"
    monkeypatch.setattr(dcs_gcs.mission, "write_wpl", lossy)
    result = _run(case, tmp_path / "lossy")
    assert result["kind"] == "traceback" and "RoundTripError" in result["signature"]


def test_the_judge():
    """What counts as handled: exit 0 with warnings at most; exit 2/3/4 with one error line."""
    judge = fuzzer._judge
    assert judge(0, "", "plan") == "ok"
    assert judge(0, "dcs-gcs plan: warning: w\n", "plan") == "ok"
    assert judge(2, "dcs-gcs plan: error: spec.toml: planner.m ...\n", "plan") == "refused"
    assert judge(4, "CasADi - WARNING\ndcs-gcs plan: error: infeasible\n", "plan") == "noisy"
    assert judge(1, "Traceback (most recent call last):\n", "plan") == "noisy"
    assert judge(2, "dcs-gcs plan: error: a\ndcs-gcs plan: error: b\n", "plan") == "noisy"
    assert judge(0, "RuntimeWarning: overflow\n", "plan") == "noisy"
    progress = "[0/4] POD (1.2 s)\n[4/4] done (9.1 s)\n"
    assert judge(0, progress, "plan") == "ok"  # piped progress is output by design
    assert judge(2, progress + "dcs-gcs plan: error: x\n", "plan") == "refused"
    assert judge(2, "dcs-gcs modes: error: bad\n", "modes", ("flow.npz",)) == "unnamed"
    assert judge(2, "dcs-gcs modes: error: flow.npz: bad\n", "modes", ("flow.npz",)) == "refused"
    assert judge(4, "dcs-gcs plan: error: infeasible\n", "plan", ("flow.npz",)) == "refused"


def test_the_mutations_replay_exactly(seeds):
    """A recipe rebuilds its case byte for byte (the corpus depends on it)."""
    import random

    rng = random.Random(7)
    for name, target in fuzzer.TARGETS.items():
        for _ in range(3):
            recipe = target.recipe(rng, seeds)
            first, again = target.case(seeds, recipe), target.case(seeds, recipe)
            assert first.files == again.files and first.argv == again.argv, name
    tree = {"a": [1, {"b": 2}], "c": "x"}
    ops = [["dupkey", ["c"], 3], ["nest", ["a", 0], 3], ["set", ["a", 1, "b"], {"$": "nan"}]]
    assert mutate.to_json(mutate.apply_tree(tree, ops)) == '{"a":[[[[1]]],{"b":NaN}],"c":"x","c":3}'


def test_a_hang_and_a_crash_are_caught_by_the_pool(tmp_path):
    """The pool kills a worker whose case runs past the bound, and reports one that dies."""
    pool = fuzzer.Pool(1, tmp_path, bound=1.0, preload=False)
    outcomes = []
    try:
        cases = [
            fuzzer.Case("cli", {}, {}, ["--version"]),
            fuzzer.Case("cli", {}, {}, [fuzzer.SPIN]),
            fuzzer.Case("cli", {}, {}, [fuzzer.DIE]),
            fuzzer.Case("cli", {}, {}, ["--version"]),
        ]
        pool.run(cases, lambda case: case, outcomes.append)
    finally:
        pool.close()
    assert [o.kind for o in outcomes] == ["ok", "hang", "crash", "ok"]


@pytest.mark.slow
def test_the_full_fuzz_run():
    """``tests/fuzz/run.py``: 10 000 generated cases and the corpus, 0 failures (about an
    hour on two busy cores)."""
    started = time.monotonic()
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).parent / "run.py"), "--jobs", "2"],
        capture_output=True,
        text=True,
        timeout=4 * 3600,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )
    assert proc.returncode == 0, proc.stdout[-5000:]
    assert time.monotonic() - started < 4 * 3600
