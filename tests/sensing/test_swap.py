"""The low-rank exchange scoring equals the batched criterion in every regime."""

import numpy as np
import pytest

from dcs_gcs.sensing import SensingProblem
from dcs_gcs.sensing.optimal import greedy_logdet
from dcs_gcs.sensing.swap import swap_parts


@pytest.mark.parametrize(
    ("flow", "m", "modes", "noise"),
    [
        ("small_gyre", 3, None, 0.0),  # rows = modes after the swap (square)
        ("small_gyre", 2, 5, 0.0),  # fewer rows than modes (fat)
        ("small_gyre", 4, 7, 0.0),  # rows = modes + 1 (one unseen direction in the kept part)
        ("small_gyre", 5, 3, 0.01),  # more rows than modes, with noise
        ("multi", 4, None, 0.0),
        ("multi", 6, 9, 0.005),
    ],
)
def test_fast_exchange_equals_the_generic_criterion(request, flow, m, modes, noise):
    snaps, pod = request.getfixturevalue(flow)
    problem = SensingProblem(snaps, m, pod=pod, modes=modes, noise=noise)
    locs = greedy_logdet(problem, m)
    candidates = np.setdiff1d(np.arange(problem.n), locs)
    for j in range(m):
        fast = problem.swap_errors(locs, j, candidates)
        generic = problem._swap_generic(np.delete(locs, j), candidates)
        np.testing.assert_allclose(fast, generic, rtol=1e-5)  # generic: eigh rounding


def test_updates_cover_walls_and_report_ill_conditioned_candidates(small_gyre):
    snaps, pod = small_gyre
    problem = SensingProblem(snaps, 3, pod=pod)
    locs = greedy_logdet(problem, 3)
    keep_rows = problem.rows(locs[1:])
    wall = np.flatnonzero(snaps.points[:, 1] == 0.0)  # v = 0 on the wall: one zero row
    parts = swap_parts(problem.Phi, problem._Ytail, problem._s_r, problem.n, keep_rows, wall)
    assert parts is not None and parts[3].all()
    _, unseen, _, _ = parts
    assert (unseen > 0).all()  # one row cannot fill the two missing directions
    # a fixed part that sees nothing twice is refused, not scored wrongly
    twice = np.concatenate([keep_rows, keep_rows])
    assert swap_parts(problem.Phi, problem._Ytail, problem._s_r, problem.n, twice, wall) is None
