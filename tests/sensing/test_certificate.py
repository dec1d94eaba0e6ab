"""The convex relaxation's bound on log det, and every selection's gap to it."""

import itertools

import numpy as np
import pytest

from dcs_gcs.sensing import SensingProblem, select_waypoints
from dcs_gcs.sensing.certificate import certify, logdet, relaxation_bound
from dcs_gcs.sensing.optimal import greedy_logdet


def test_bound_exceeds_every_set_by_brute_force(small_gyre):
    snaps, pod = small_gyre
    # keep 14 candidates: all pairs are few enough to enumerate
    keep = np.zeros(snaps.n_locations, bool)
    keep[np.linspace(0, snaps.n_locations - 1, 14).astype(int)] = True
    problem = SensingProblem(snaps, 2, pod=pod, modes=4, keep_out=~keep)
    bound, status, z = relaxation_bound(problem)
    assert status == "optimal"
    pairs = itertools.combinations(np.flatnonzero(keep), 2)
    best = max(logdet(problem, np.array(p)) for p in pairs)
    assert best <= bound + 1e-6 * abs(bound)
    # the relaxed design is feasible: in the box, summing to m, only on allowed locations
    assert np.all(z >= -1e-9) and np.all(z <= 1 + 1e-9)
    assert z.sum() == pytest.approx(2, abs=1e-6) and np.all(z[~keep] == 0)


def test_every_selection_reports_its_gap(multi):
    snaps, pod = multi
    for method in ("optimal", "qr", "random"):
        sel = select_waypoints(snaps, 3, method, pod=pod, trials=5)
        cert = sel.certificate
        assert cert.gap >= -1e-6 and cert.gap == pytest.approx(cert.bound - cert.logdet)
        assert cert.efficiency == pytest.approx(np.exp(-max(cert.gap, 0) / sel.modes))
        assert sel.to_dict()["certificate"]["gap"] == cert.gap
    # the bound belongs to the problem, not the set: one solve serves every method
    opt = select_waypoints(snaps, 3, "optimal", pod=pod)
    rnd = select_waypoints(snaps, 3, "random", pod=pod, trials=5)
    assert opt.certificate.bound == rnd.certificate.bound
    # the greedy D-optimal set is closer to the bound than a random set (the exchanges
    # then trade log det for the reconstruction error they minimise)
    problem = SensingProblem(snaps, 3, pod=pod)
    greedy = certify(problem, greedy_logdet(problem, 3))
    assert greedy.gap < rnd.certificate.gap


def test_no_bound_with_fewer_rows_than_modes(small_gyre):
    snaps, pod = small_gyre
    problem = SensingProblem(snaps, 1, pod=pod, modes=4)  # 2 rows, 4 modes
    assert certify(problem, np.array([5])) is None
    assert select_waypoints(snaps, 1, pod=pod, modes=4).certificate is None
    assert select_waypoints(snaps, 2, pod=pod, certify=False).certificate is None
