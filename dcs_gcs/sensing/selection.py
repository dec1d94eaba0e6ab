"""One interface to every waypoint-selection method, and its result.

The methods are a registry (:data:`REGISTRY`, name -> :class:`Method`), each a function
``(problem, trials, rng, progress) -> Choice``; :class:`WaypointSelector` looks its method
up there (a new method is one entry; ``dcs_gcs.spec.METHODS`` lists the names a mission file
may give).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from dcs_gcs.errors import DcsError
from dcs_gcs.flow import Snapshots
from dcs_gcs.pod import POD
from dcs_gcs.progress import ProgressFn
from dcs_gcs.sensing.certificate import Certificate, certify
from dcs_gcs.sensing.cs import select_cs
from dcs_gcs.sensing.mask import KeepOut
from dcs_gcs.sensing.optimal import select_optimal
from dcs_gcs.sensing.problem import SensingProblem
from dcs_gcs.sensing.qr import select_qr
from dcs_gcs.sensing.random_sets import select_random


class Choice(NamedTuple):
    """What a method chose: location ``indices`` (m,), the expected error of each trial
    (randomised methods; ``optimal``: of each local optimum; ``qr``: of the pivoted set and
    its guard), and the locations drawn at random to fill the set."""

    indices: np.ndarray
    trial_errors: np.ndarray | None = None
    fills: int = 0


Choose = Callable[[SensingProblem, int, np.random.Generator, ProgressFn | None], Choice]


@dataclass(frozen=True)
class Method:
    """A selection method: ``choose(problem, trials, rng, progress)``; ``randomised``
    methods draw ``trials`` random trials (seeded by ``rng``) and keep the best."""

    choose: Choose
    randomised: bool = False


def _optimal(problem: SensingProblem, trials: int, rng, progress) -> Choice:
    return Choice(*select_optimal(problem, progress))


def _qr(problem: SensingProblem, trials: int, rng, progress) -> Choice:
    return Choice(*select_qr(problem, progress))


def _cs(problem: SensingProblem, trials: int, rng, progress) -> Choice:
    return Choice(*select_cs(problem, trials, rng, progress))


def _random(problem: SensingProblem, trials: int, rng, progress) -> Choice:
    return Choice(*select_random(problem, trials, rng, progress))


#: Selection methods by name, in the order the help lists them; the first is the default.
REGISTRY: dict[str, Method] = {
    "optimal": Method(_optimal),
    "qr": Method(_qr),
    "cs": Method(_cs, randomised=True),
    "random": Method(_random, randomised=True),
}
METHODS = tuple(REGISTRY)
DEFAULT_METHOD = METHODS[0]


@dataclass(frozen=True)
class Selection:
    """Chosen waypoints and how well they reconstruct the flow.

    Attributes
    ----------
    method : selection method.
    indices : (m,) location indices into ``snapshots.points`` (the candidates).
    points : (m, 2) waypoint coordinates ``(x, y)`` in domain units.
    modes : POD modes ``r`` used.
    error : full-field relative L2 reconstruction error over all snapshots, relative to
        ``||X - mean||_F``, with one seeded noise realisation when ``noise > 0``
        (see :mod:`dcs_gcs.sensing.problem`).
    expected_error : its expectation over the noise (equal to ``error`` without noise).
    pod_floor : truncation error of the ``r`` modes; no linear reconstruction does better.
    noise : measurement noise sigma.
    trials : trials drawn (``optimal``: the local optima its restarts found; ``qr``: 2, the
        pivoted set and its guard).
    trial_errors : (trials,) expected error of each trial (randomised methods) or of each
        restart's local optimum (``optimal``), else None.
    seconds : wall time of the selection and its scoring (plus the POD if fitted here).
    seed : seed of the trials and of the scoring noise.
    n_candidates : candidate locations allowed by the keep-out mask.
    fills : locations ``cs`` had to draw at random because ``s`` named too few.
    certificate : the set's gap to the convex relaxation's bound on log det
        (:class:`~dcs_gcs.sensing.certificate.Certificate`), or None when ``2m < r`` (no
        bound) or not asked for.
    """

    method: str
    indices: np.ndarray
    points: np.ndarray
    modes: int
    error: float
    expected_error: float
    pod_floor: float
    noise: float
    trials: int
    trial_errors: np.ndarray | None
    seconds: float
    seed: int
    n_candidates: int
    fills: int = 0
    certificate: Certificate | None = None

    @property
    def m(self) -> int:
        return int(self.indices.size)

    @property
    def ratio(self) -> float:
        """``error / pod_floor`` (inf when the floor is zero and the error is not)."""
        if self.pod_floor > 0:
            return self.error / self.pod_floor
        return 1.0 if self.error == 0 else float("inf")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``waypoints`` [[x, y], ...], ``indices``, ``modes``, ``error``, ..."""
        return {
            "method": self.method,
            "m": self.m,
            "waypoints": self.points.tolist(),
            "indices": self.indices.tolist(),
            "modes": self.modes,
            "error": self.error,
            "expected_error": self.expected_error,
            "pod_floor": self.pod_floor,
            "noise": self.noise,
            "trials": self.trials,
            "trial_errors": None if self.trial_errors is None else self.trial_errors.tolist(),
            "seconds": self.seconds,
            "seed": self.seed,
            "n_candidates": self.n_candidates,
            "fills": self.fills,
            "certificate": None if self.certificate is None else self.certificate.to_dict(),
        }


class WaypointSelector:
    """Estimator choosing ``m`` waypoint locations by ``method``.

    Parameters
    ----------
    m
        Number of waypoints.
    method
        ``optimal`` (default: greedy log-det + exchanges on the true error, see
        :mod:`~dcs_gcs.sensing.optimal`), ``qr`` (block QR pivoting,
        :mod:`~dcs_gcs.sensing.qr`), ``cs`` (the paper's L1 reading,
        :mod:`~dcs_gcs.sensing.cs`), ``random`` (best of ``trials`` random sets).
    modes
        POD modes ``r`` (``None``: ``2m`` capped by rank and noise, see
        :class:`~dcs_gcs.sensing.SensingProblem`).
    trials
        Trials of the randomised methods (``cs``, ``random``).
    noise
        Measurement noise sigma used in scoring.
    seed
        Seed of the trials and of the scoring noise; equal seeds give equal results.
    keep_out
        Keep-out mask: ``(n,)`` booleans over candidates (True = kept out) or rectangles
        ``[xmin, xmax, ymin, ymax]``.
    certify
        Solve the convex relaxation (cvxpy) and report the set's gap to its bound
        (:mod:`~dcs_gcs.sensing.certificate`); once per problem and ``m``.

    Attributes (after :meth:`fit`)
    ------------------------------
    selection_ : :class:`Selection`.
    problem_ : the :class:`SensingProblem` (POD, modes, scoring) it was chosen on.
    """

    def __init__(
        self,
        m: int,
        method: str = DEFAULT_METHOD,
        *,
        modes: int | None = None,
        trials: int = 20,
        noise: float = 0.0,
        seed: int = 0,
        keep_out: KeepOut = None,
        certify: bool = True,
    ):
        if method not in REGISTRY:
            raise DcsError(f"unknown selection method {method!r} (choose {', '.join(REGISTRY)})")
        if isinstance(trials, bool) or int(trials) != trials or trials < 1:
            raise DcsError(f"trials must be an integer >= 1, got {trials!r}")
        self.m = m
        self.method = method
        self.modes = modes
        self.trials = int(trials)
        self.noise = noise
        self.seed = seed
        self.keep_out = keep_out
        self.certify = certify

    def fit(
        self,
        snapshots: Snapshots,
        pod: POD | None = None,
        progress: ProgressFn | None = None,
    ) -> WaypointSelector:
        """Choose waypoints among the valid cells of ``snapshots`` (``pod``: its POD)."""
        start = time.perf_counter()
        problem = SensingProblem(
            snapshots,
            self.m,
            pod=pod,
            modes=self.modes,
            noise=self.noise,
            keep_out=self.keep_out,
            seed=self.seed,
        )
        rng = np.random.default_rng([int(self.seed), 0xC5])
        method = REGISTRY[self.method]
        indices, trial_errors, fills = method.choose(problem, self.trials, rng, progress)
        indices = np.asarray(indices, dtype=int)
        error, expected = problem.evaluate(indices)
        self.problem_ = problem
        self.selection_ = Selection(
            method=self.method,
            indices=indices,
            points=snapshots.points[indices].copy(),
            modes=problem.r,
            error=error,
            expected_error=expected,
            pod_floor=problem.pod_floor,
            noise=problem.noise,
            trials=(
                len(trial_errors)
                if trial_errors is not None
                else (self.trials if method.randomised else 1)
            ),
            trial_errors=trial_errors,
            seconds=time.perf_counter() - start,
            seed=int(self.seed),
            n_candidates=int(problem.allowed.sum()),
            fills=fills,
            certificate=certify(problem, indices) if self.certify else None,
        )
        return self


def select_waypoints(
    snapshots: Snapshots,
    m: int,
    method: str = DEFAULT_METHOD,
    *,
    pod: POD | None = None,
    modes: int | None = None,
    trials: int = 20,
    noise: float = 0.0,
    seed: int = 0,
    mask: KeepOut = None,
    progress: ProgressFn | None = None,
    certify: bool = True,
) -> Selection:
    """Choose ``m`` waypoint locations; see :class:`WaypointSelector` for the parameters.

    ``mask`` is the keep-out mask (``(n,)`` booleans, True = kept out, or rectangles
    ``[xmin, xmax, ymin, ymax]``); ``pod`` a POD already fitted to ``snapshots.matrix()``.
    Raises :class:`~dcs_gcs.errors.DcsError` naming a bad argument.
    """
    selector = WaypointSelector(
        m,
        method,
        modes=modes,
        trials=trials,
        noise=noise,
        seed=seed,
        keep_out=mask,
        certify=certify,
    )
    return selector.fit(snapshots, pod=pod, progress=progress).selection_
