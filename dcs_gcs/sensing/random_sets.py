"""Baseline: the best of ``trials`` sets of locations drawn uniformly at random."""

from __future__ import annotations

import numpy as np

from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.sensing.problem import ABS_TOLERANCE, SensingProblem, first_best


def select_random(
    problem: SensingProblem,
    trials: int,
    rng: np.random.Generator,
    progress: ProgressFn | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Best of ``trials`` uniform draws of ``m`` distinct allowed locations.

    Returns the chosen set and every trial's search error (expected relative error).
    """
    report(progress, 0, trials, "random sets")
    allowed = np.flatnonzero(problem.allowed)
    sets = np.array([rng.choice(allowed, problem.m, replace=False) for _ in range(trials)])
    errors = problem.search_errors(sets)
    report(progress, trials, trials, "random sets")
    return sets[first_best(errors, atol=ABS_TOLERANCE)], errors
