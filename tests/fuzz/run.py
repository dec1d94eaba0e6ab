"""The full fuzz run: ``python tests/fuzz/run.py [--cases 10000] [--jobs 1] [--seed 0]``.

Generates the cases (and replays the corpus, ``tests/fuzz/corpus/*.jsonl``), runs each through
``dcs-gcs`` in worker processes and prints the outcomes per target, the signatures of the
failures and the time; exits 1 if any case failed (a traceback, noisy stderr, a crash or a
hang of more than ``--bound`` seconds). ``--save FILE`` appends the failing cases' recipes to a
corpus file, so that what was found is replayed by every later run.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import fuzzer  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=10_000, help="generated cases (10000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the generator (0)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (1)")
    parser.add_argument("--bound", type=float, default=fuzzer.BOUND, help="seconds per case")
    parser.add_argument("--target", action="append", choices=sorted(fuzzer.TARGETS))
    parser.add_argument("--no-corpus", action="store_true", help="generated cases only")
    parser.add_argument("--save", metavar="FILE", help="append failing recipes to FILE")
    parser.add_argument("--show", type=int, default=3, help="stderr of the first N failures")
    parser.add_argument("--refusals", type=int, default=0, help="the N most frequent errors")
    args = parser.parse_args(argv)

    def progress(done: int, total: int, outcome: fuzzer.Outcome) -> None:
        if outcome.failed:
            print(f"[{done}/{total}] {outcome.case.target}: {outcome.signature}", flush=True)
            print(f"    {fuzzer.corpus_entry(outcome.case, '')[:400]}", flush=True)
        elif done % 250 == 0:
            print(f"[{done}/{total}]", flush=True)

    report = fuzzer.fuzz(
        args.cases,
        seed=args.seed,
        jobs=args.jobs,
        targets=args.target,
        corpus=not args.no_corpus,
        bound=args.bound,
        progress=progress,
    )
    for outcome in report.failures[: args.show]:
        print(f"--- {outcome.case.target} {outcome.case.argv}\n{outcome.stderr}")
    if args.refusals:
        print(report.refusals(args.refusals))
    print(report.table())
    if args.save and report.failures:
        with open(args.save, "a") as f:
            for outcome in report.failures:
                f.write(fuzzer.corpus_entry(outcome.case, outcome.signature) + "\n")
    return 1 if report.failures else 0


if __name__ == "__main__":
    sys.exit(main())
