"""Fast exchange scoring: the search criterion of a set with one location replaced, for every
candidate at once, by low-rank updates of the fixed part instead of one factorisation each.

With ``F`` the kept locations (``p = 2|F|`` rows ``Phi_F``, tail rows ``Yt_F``) and a candidate
``c`` (rows ``R_c``, ``Yt_c``), two exact identities cover the usual cases:

* ``p + 2 <= r`` (rows do not exceed the modes; the default ``r = 2m`` is ``p + 2 = r``):
  in row space, ``K = Phi_L Phi_L^T`` is ``K_F`` bordered by ``c``. With ``E_c = R_c Phi_F^T
  K_F^-1``, the projected rows ``R~ = R_c - E_c Phi_F`` and ``Z~ = Yt_c - E_c Yt_F`` and the
  2 x 2 Schur complement ``S = R~ R~^T``::

      ||pinv(Phi_L) Yt_L||^2 = <K_F^-1, Yt_F Yt_F^T> + <S^-1, Z~ Z~^T>
      trace(K^-1)            = trace(K_F^-1) + <S^-1, E_c E_c^T + I>
      unseen energy          = ||(I - P_F) S_r||^2 - <S^-1, (R~ S_r)(R~ S_r)^T>

* ``p >= r - 1`` (rows reach the modes): in mode space, ``M = M_F + R_c^T R_c`` by Woodbury.
  With ``A = M_F`` (when ``p = r - 1``, ``M_F + w q q^T`` for its null direction ``q``, taken
  back out by a third update column: ``U = [R_c^T, q]``, ``C = diag(1, 1, -1)``),
  ``G = A^-1 Phi_F^T Yt_F``, ``g = A^-1 U``, ``D = C^-1 + U^T g`` and ``z = [Yt_c; 0] - U^T G``::

      ||M^-1 Phi_L^T Yt_L||^2 = ||G||^2 + 2 <D^-1, z (g^T G)^T> + <D^-1 g^T g D^-1, z z^T>
      trace(M^-1)             = trace(A^-1) - <D^-1, g^T g>

Each costs O(n r (k + m)) for all candidates, against O(n r^2 k) for batched factorisations.
They hold when the fixed part and the candidate's new directions are well conditioned; the
other candidates are left to the generic criterion (``ok`` false), and a fixed part that is
itself ill conditioned to it entirely (``None``).
"""

from __future__ import annotations

import numpy as np

from dcs_gcs.reconstruct.static import RCOND

#: Eigenvalue ratio below which a Gram matrix counts as ill conditioned here (the generic
#: criterion then decides, with its pseudo-inverse cut-off).
CONDITION = 1e-10
#: Squared row norm (relative to the largest) below which a row counts as exactly zero.
ZERO_ROW = 1e-20
#: Eigenvalue ratio of a candidate's new directions below which they count as unseen: the
#: square of the pseudo-inverse cut-off ``RCOND`` of the exact scoring.
UNSEEN = RCOND**2


def _pair_gram(A: np.ndarray, B: np.ndarray, n: int, cand: np.ndarray):
    """2 x 2 cross Gram ``[a_u.b_u, a_u.b_v; a_v.b_u, a_v.b_v]`` of each candidate's rows."""
    au, av, bu, bv = A[cand], A[n + cand], B[cand], B[n + cand]
    return (
        np.einsum("ij,ij->i", au, bu),
        np.einsum("ij,ij->i", au, bv),
        np.einsum("ij,ij->i", av, bu),
        np.einsum("ij,ij->i", av, bv),
    )


def _inverse_eig(K: np.ndarray) -> np.ndarray | None:
    w, V = np.linalg.eigh(K)
    if w[0] <= CONDITION * max(w[-1], np.finfo(float).tiny):
        return None
    return (V / w) @ V.T


def swap_parts(
    Phi: np.ndarray,
    Ytail: np.ndarray,
    s_r: np.ndarray,
    n: int,
    keep_rows: np.ndarray,
    cand: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """``(excess, unseen, noise_trace, ok)`` per candidate for the set ``keep + {c}``.

    ``excess`` is ``||A - C_r||^2`` without the unseen part, ``unseen`` the energy of modes the
    set cannot see, ``noise_trace`` ``trace(M^+)``; ``ok`` marks the candidates for which the
    update is valid. ``None`` when the fixed part itself does not allow an update.
    """
    r = Phi.shape[1]
    norms = np.einsum("ij,ij->i", Phi, Phi)
    # Rows where every mode vanishes (no flow through a wall) inform nothing: drop them.
    keep_rows = keep_rows[norms[keep_rows] > ZERO_ROW * norms.max()]
    p = keep_rows.size
    PhiF, YtF = Phi[keep_rows], Ytail[keep_rows]
    if p + 2 > r:
        return _woodbury(Phi, Ytail, n, PhiF, YtF, cand)
    if p:
        Kinv = _inverse_eig(PhiF @ PhiF.T)
        if Kinv is None:
            return None
        E = (Phi @ PhiF.T) @ Kinv
        Rp, Zp = Phi - E @ PhiF, Ytail - E @ YtF
        c0 = float(np.einsum("ij,ij->", Kinv, YtF @ YtF.T))
        t0 = float(np.trace(Kinv))
        unseen_F = np.eye(r) - PhiF.T @ Kinv @ PhiF
    else:
        E, Rp, Zp = np.zeros((Phi.shape[0], 0)), Phi, Ytail
        c0 = t0 = 0.0
        unseen_F = np.eye(r)
    a, b, _, d = _pair_gram(Rp, Rp, n, cand)
    tr = a + d
    lam_min = 0.5 * tr - np.sqrt(0.25 * (a - d) ** 2 + b * b)
    scale = norms.max()
    full = lam_min > CONDITION * scale
    # New directions below the pseudo-inverse cut-off count as none, as in the generic criterion.
    single = ~full & (lam_min <= UNSEEN * scale) & (tr > CONDITION * scale)
    blind = tr <= UNSEEN * scale  # nothing new: the set is the kept part alone
    ok = full | single | blind
    # S^+ = [[ia, ib], [ib, idd]]: the inverse, S / trace^2 when S has rank one, 0 when none.
    det = np.where(full, a * d - b * b, 1.0)
    tr2 = np.where(single, tr * tr, 1.0)
    ia = np.where(full, d / det, a / tr2)
    ib = np.where(full, -b / det, b / tr2)
    idd = np.where(full, a / det, d / tr2)
    ia, ib, idd = (np.where(full | single, x, 0.0) for x in (ia, ib, idd))
    za, zb, _, zd = _pair_gram(Zp, Zp, n, cand)
    excess = c0 + ia * za + 2 * ib * zb + idd * zd
    ea, eb, _, ed = _pair_gram(E, E, n, cand)
    noise = t0 + ia * (ea + 1) + 2 * ib * eb + idd * (ed + 1)
    Rs = Rp * s_r
    sa, sb, _, sd = _pair_gram(Rs, Rs, n, cand)
    unseen_all = float(np.sum((unseen_F * s_r) ** 2))
    unseen = np.maximum(unseen_all - (ia * sa + 2 * ib * sb + idd * sd), 0.0)
    if p + 2 == r:
        unseen = np.where(full, 0.0, unseen)  # square and invertible: every mode seen
    return excess, unseen, noise, ok


def _woodbury(Phi, Ytail, n, PhiF, YtF, cand):
    """``p >= r - 1``: ``M = A + U C U^T`` with ``A = M_F`` (or ``M_F + w q q^T`` when one mode
    direction ``q`` is unseen, ``C = diag(1, 1, -1)`` removing it again), ``U = [R_c^T, q]``."""
    r = Phi.shape[1]
    A = PhiF.T @ PhiF
    w, V = np.linalg.eigh(A)
    q = None
    if PhiF.shape[0] < r or w[0] <= CONDITION * w[-1]:
        if r < 2 or w[1] <= CONDITION * w[-1]:  # one mode, unseen: nothing to update
            return None
        q = V[:, 0] * np.sqrt(w[-1])  # the update column: A = M_F + q q^T
        A = A + np.outer(q, q)
    Ainv = _inverse_eig(A)
    if Ainv is None:
        return None
    N = cand.size
    G = Ainv @ (PhiF.T @ YtF)
    Gm = Phi @ Ainv
    Ut = np.stack([Phi[cand], Phi[n + cand]], axis=1)  # (N, 2, r) = U^T without q
    gT = np.stack([Gm[cand], Gm[n + cand]], axis=1)  # U^T A^-1
    z = np.stack([Ytail[cand], Ytail[n + cand]], axis=1) - Ut @ G
    C = np.ones(2)
    ok = np.ones(N, dtype=bool)
    if q is not None:
        seen = np.einsum("nij,j->ni", Ut, q) / np.sqrt(w[-1])
        ok = np.sum(seen**2, axis=1) > CONDITION * w[-1]
        Ut = np.concatenate([Ut, np.broadcast_to(q, (N, 1, r))], axis=1)
        gT = np.concatenate([gT, np.broadcast_to(q @ Ainv, (N, 1, r))], axis=1)
        z = np.concatenate([z, np.broadcast_to(-(q @ G), (N, 1, G.shape[1]))], axis=1)
        C = np.array([1.0, 1.0, -1.0])
    D = gT @ Ut.transpose(0, 2, 1) + np.diag(C)  # C^-1 + U^T A^-1 U
    D[~ok] = np.eye(C.size)  # keep singular ones solvable; they go to the generic criterion
    Dinv = np.linalg.inv(D)
    J = gT @ G  # (N, q, kt)
    gg = gT @ gT.transpose(0, 2, 1)
    cross = np.einsum("nij,nij->n", Dinv, z @ J.transpose(0, 2, 1))
    W = Dinv @ gg @ Dinv
    quad = np.einsum("nij,nij->n", W, z @ z.transpose(0, 2, 1))
    excess = float(np.sum(G * G)) + 2 * cross + quad
    noise = float(np.trace(Ainv)) - np.einsum("nij,nij->n", Dinv, gg)
    return np.maximum(excess, 0.0), np.zeros(N), noise, ok
