"""E of the trajectory cost as a CasADi function with exact, cheap first and second derivatives.

E couples every node of a path, so its Hessian is dense. CasADi's AD of the expression (a
``p x p`` solve of an information matrix summed over the nodes) costs about ``3N`` gradients
per Hessian (370 ms at N = 61 nodes and p = 26 unknowns), at every IPOPT iteration. E's
structure gives the same Hessian from a few dense products. With rows ``h_j`` (node ``i``,
component u or v) of the measurement matrix, weights ``s_j = w_i / nu_j`` (trapezoid weight over
the effective noise variance), ``M = sum_j s_j h_j h_j^T + P``, ``K = M^-1``, ``B = K Q K`` and
``f = tr(Q K)``::

    df   = -tr(B dM)
    d2f  = 2 tr(B dM_1 K dM_2) - tr(B d2M)

Every ``dM`` is a sum of ``L^T diag(c) R`` terms with ``L, R`` among the row matrix ``H`` and
its derivatives ``H_t, H_x, H_y`` (each row depends on its own node only, through the modes'
splines and the columns' cosines and sines), so ``tr(B dM_1 K dM_2)`` is a sum of
``c_1^T ((L B R'^T) o (R K L'^T)) c_2`` (``o`` the elementwise product): Gram matrices of the
stacked rows under ``B`` and ``K``, elementwise products, and sums over the u and v rows. The
second term is node-diagonal plus the coupling of the trapezoid weights to the neighbouring
times. ``E = sqrt(f / e + floor^2)`` follows by the chain rule.

:func:`expected_error_function` returns ``E(z)``, ``z = [t; x; y]`` (3N), as CasADi callbacks
evaluated with numpy (BLAS): E, its gradient (the callback's Jacobian) and its Hessian (the
gradient's Jacobian), so ``casadi.hessian(E(z), z)`` evaluates the formulas above (measured:
a few ms where AD took 370 ms). Positions are clamped to the domain; derivatives across the
boundary are the clamp's (zero). The expression of
:meth:`~dcs_gcs.reconstruct.temporal.TemporalModel.expected_error_expr` with
``fast_derivatives = False`` is the reference these derivatives are tested against.
"""

from __future__ import annotations

import numpy as np

from dcs_gcs.reconstruct.spline import Spline2D

#: Derivative orders of the splines: value, x, y, xx, xy, yy.
ORDERS = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))


def trapezoid_matrix(N: int) -> np.ndarray:
    """``T`` (N, N) with ``w = T t`` the trapezoid weights of nodes ``t``."""
    T = np.zeros((N, N))
    for i in range(N - 1):
        T[i, i] -= 0.5
        T[i, i + 1] += 0.5
        T[i + 1, i] -= 0.5
        T[i + 1, i + 1] += 0.5
    return T


class ExpectedError:
    """E, its gradient and Hessian for N nodes ``z = [t; x; y]`` (numpy; see the module
    docstring). The last point's results are kept: IPOPT asks for all three at one point."""

    def __init__(self, model, N: int, sigma: float, sample_dt: float):
        self.model, self.N = model, int(N)
        self.sigma, self.sample_dt = float(sigma), float(sample_dt)
        r = model.r_
        sp = model._spline
        idx = np.r_[np.arange(2 * r), 2 * r + 2, 2 * r + 3]  # phi_u, phi_v, s2_u, s2_v
        self._spline = Spline2D(sp.tx, sp.ty, sp.coef[:, :, idx], sp.kx, sp.ky)
        self._T = trapezoid_matrix(self.N)
        self._P = np.diag(model.prior_precision_)
        self._kappa = max(self.sample_dt, 2.0 * model.residual_time_)
        self._last: tuple[bytes, tuple] | None = None

    def __call__(self, z: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """``(E, gradient (3N,), Hessian (3N, 3N))`` at ``z``."""
        z = np.asarray(z, dtype=float).ravel()
        key = z.tobytes()
        if self._last is None or self._last[0] != key:
            self._last = (key, self._evaluate(z))
        return self._last[1]

    def _rows(self, z: np.ndarray):
        """Rows and weights: ``H`` (2N, p) and its derivatives, ``q = 1 / nu`` (2N,) and its
        derivatives, by key (``"h"``, ``"t"``, ``"x"``, ..., ``"tx"``, ...)."""
        m, N = self.model, self.N
        r, b = m.r_, m.bounds_
        t, x, y = z[:N], z[N : 2 * N], z[2 * N :]
        xc, yc = np.clip(x, b.xmin, b.xmax), np.clip(y, b.ymin, b.ymax)
        in_x = ((x >= b.xmin) & (x <= b.xmax)).astype(float)
        in_y = ((y >= b.ymin) & (y <= b.ymax)).astype(float)
        masks = (1.0, in_x, in_y, in_x, in_x * in_y, in_y)
        values = self._spline.derivatives(xc, yc, ORDERS)
        d = [v * np.asarray(mk).reshape(-1, 1) for v, mk in zip(values, masks, strict=True)]
        omega = m.omegas_
        phase = np.outer(t, omega)
        C, S = np.cos(phase), np.sin(phase)
        Sre, Sim = m.shapes_.real, m.shapes_.imag
        H = {k: [] for k in ("h", "t", "x", "y", "tt", "tx", "ty", "xx", "xy", "yy")}
        q = {k: [] for k in ("q", "x", "y", "xx", "xy", "yy")}
        kappa, s0 = self._kappa, self.sigma**2 * self.sample_dt
        for c in (0, 1):  # u rows, then v rows
            ab = [(dk[:, c * r : (c + 1) * r] @ Sre, dk[:, c * r : (c + 1) * r] @ Sim) for dk in d]
            trig = [a * C - b * S for a, b in ab]  # d(h)/d(x, y) of each order, at t
            dtrig = [-omega * (a * S + b * C) for a, b in ab]  # and their t derivatives
            h = trig[0]
            for key, val in (
                ("h", h),
                ("t", dtrig[0]),
                ("x", trig[1]),
                ("y", trig[2]),
                ("tt", -(omega**2) * h),
                ("tx", dtrig[1]),
                ("ty", dtrig[2]),
                ("xx", trig[3]),
                ("xy", trig[4]),
                ("yy", trig[5]),
            ):
                H[key].append(val)
            s2 = [dk[:, 2 * r + c] for dk in d]
            pos = (s2[0] > 0).astype(float)
            qq = 1.0 / (s0 + kappa * np.maximum(s2[0], 0.0))
            q["q"].append(qq)
            q["x"].append(-kappa * pos * s2[1] * qq**2)
            q["y"].append(-kappa * pos * s2[2] * qq**2)
            for key, (i, j, k) in {"xx": (1, 1, 3), "xy": (1, 2, 4), "yy": (2, 2, 5)}.items():
                q[key].append(pos * (2 * kappa**2 * s2[i] * s2[j] * qq**3 - kappa * s2[k] * qq**2))
        return {k: np.vstack(v) for k, v in H.items()}, {k: np.concatenate(v) for k, v in q.items()}

    def _evaluate(self, z: np.ndarray):
        m, N = self.model, self.N
        H, q = self._rows(z)
        T = self._T
        w = T @ z[:N]
        w2 = np.concatenate([w, w])
        s = w2 * q["q"]
        Hh = H["h"]
        A = (Hh * s[:, None]).T @ Hh + self._P
        K = np.linalg.inv(A)
        K = (K + K.T) / 2
        Q = m.metric_
        B = K @ Q @ K
        f = float(np.sum(Q * K))
        e = m.fluctuation_energy_
        E = float(np.sqrt(f / e + m.floor_**2))

        def fold(v):  # (2N, ...) -> (N, ...): u rows plus v rows
            return v[:N] + v[N:]

        def fold2(G):
            return G[:N, :N] + G[:N, N:] + G[N:, :N] + G[N:, N:]

        Gm = Hh @ B  # rows B h_j
        beta = np.einsum("ij,ij->i", Hh, Gm)
        rho = {a: np.einsum("ij,ij->i", H[a], Gm) for a in "txy"}
        gt = -(T.T @ fold(q["q"] * beta) + fold(2 * s * rho["t"]))
        gx = -fold(w2 * q["x"] * beta + 2 * s * rho["x"])
        gy = -fold(w2 * q["y"] * beta + 2 * s * rho["y"])
        gf = np.concatenate([gt, gx, gy])
        names = ("h", "t", "x", "y")
        X = np.vstack([H[k] for k in names])  # (8N, p)
        GB = X @ B @ X.T
        GK = X @ K @ X.T
        n2 = 2 * N

        def blk(G, a, bb):
            i, j = names.index(a), names.index(bb)
            return G[i * n2 : (i + 1) * n2, j * n2 : (j + 1) * n2]

        hh_b, hh_k = blk(GB, "h", "h"), blk(GK, "h", "h")
        G00 = hh_b * hh_k
        G0 = {a: hh_b * blk(GK, "h", a) + blk(GB, "h", a) * hh_k for a in "txy"}
        cvec = {"t": q["q"], "x": w2 * q["x"], "y": w2 * q["y"]}
        HB = {a: H[a] @ B for a in "txy"}
        Hf = np.zeros((3 * N, 3 * N))
        for i, mu in enumerate("txy"):
            for j, nu in enumerate("txy"):
                if j < i:  # symmetric: the lower blocks are the upper ones transposed
                    Hf[i * N : (i + 1) * N, j * N : (j + 1) * N] = Hf[
                        j * N : (j + 1) * N, i * N : (i + 1) * N
                    ].T
                    continue
                cm, cn = cvec[mu], cvec[nu]
                Gmn = (
                    blk(GB, mu, "h") * blk(GK, "h", nu)
                    + blk(GB, mu, nu) * hh_k
                    + hh_b * blk(GK, mu, nu)
                    + blk(GB, "h", nu) * blk(GK, mu, "h")
                )
                a = fold2(np.outer(cm, cn) * G00)
                bb = fold2(np.outer(cm, s) * G0[nu])
                c = fold2(np.outer(s, cn) * G0[mu].T)
                if mu == "t":
                    a, bb = T.T @ a, T.T @ bb
                if nu == "t":
                    a, c = a @ T, c @ T
                blockv = 2 * (a + bb + c + fold2(np.outer(s, s) * Gmn))
                second = H[_pair(mu, nu)]
                diag = fold(2 * s * np.einsum("ij,ij->i", second, Gm))
                diag += fold(2 * s * np.einsum("ij,ij->i", HB[mu], H[nu]))
                blockv -= np.diag(diag)
                left = np.diag(fold(cm * rho[nu]))
                right = np.diag(fold(rho[mu] * cn))
                blockv -= 2 * ((T.T @ left) if mu == "t" else left)
                blockv -= 2 * ((right @ T) if nu == "t" else right)
                if mu != "t" and nu != "t":
                    blockv -= np.diag(fold(beta * w2 * q[_pair(mu, nu)]))
                elif mu != "t":
                    blockv -= np.diag(fold(beta * q[mu])) @ T
                elif nu != "t":
                    blockv -= T.T @ np.diag(fold(beta * q[nu]))
                Hf[i * N : (i + 1) * N, j * N : (j + 1) * N] = blockv
        Hf = (Hf + Hf.T) / 2
        gE = gf / (2 * e * E)
        HE = Hf / (2 * e * E) - np.outer(gf, gf) / (4 * e**2 * E**3)
        return E, gE, HE


def _pair(a: str, b: str) -> str:
    """The key of the second derivative in ``a`` and ``b`` (``"tx"``, ``"xx"``, ...)."""
    return "".join(sorted(a + b, key="txy".index))


def expected_error_function(model, N: int, sigma: float, sample_dt: float):
    """``E(z)``: a CasADi ``Function`` of ``z = [t; x; y]`` (3N) whose Jacobian and
    Jacobian of the Jacobian are the numpy gradient and Hessian of :class:`ExpectedError`.
    Built once per model, N, sigma and sample interval (kept on the model)."""
    cache = model._casadi_cache.setdefault("fast_E", {})
    key = (int(N), float(sigma), float(sample_dt))
    if key not in cache:
        cache[key] = _callbacks(ExpectedError(model, N, sigma, sample_dt))
    return cache[key][0]


def _callbacks(ev: ExpectedError):
    """The three callbacks (kept together: CasADi holds only weak references to them)."""
    import casadi as ca

    n = 3 * ev.N

    class Hess(ca.Callback):
        def __init__(self, name):
            ca.Callback.__init__(self)
            self.construct(name, {})

        def get_n_in(self):
            return 3

        def get_n_out(self):
            return 2

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(*[(n, 1), (1, 1), (1, n)][i])

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(*[(n, n), (n, 1)][i])

        def eval(self, arg):
            return [ev(np.array(arg[0]))[2], np.zeros((n, 1))]

    class Grad(ca.Callback):
        def __init__(self, name):
            ca.Callback.__init__(self)
            self.construct(name, {})

        def get_n_in(self):
            return 2

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(*[(n, 1), (1, 1)][i])

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(1, n)

        def eval(self, arg):
            return [ev(np.array(arg[0]))[1].reshape(1, n)]

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            self._hess = Hess(name)
            return self._hess

    class Value(ca.Callback):
        def __init__(self, name):
            ca.Callback.__init__(self)
            self.construct(name, {})

        def get_n_in(self):
            return 1

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(n, 1)

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(1, 1)

        def eval(self, arg):
            return [ev(np.array(arg[0]))[0]]

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            self._grad = Grad(name)
            return self._grad

    value = Value(f"expected_error_{ev.N}")
    return value, ev
