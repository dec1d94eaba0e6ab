"""Benchmark: moving-sample reconstruction (batch LS vs Kalman) and the cost of the E term.

Run: ``python bench/bench_reconstruct.py``. On the default double gyre (50 x 25 grid,
2001 snapshots over two periods), samples along realistic paths with 1 % noise
(``sigma = 0.01 * velocity RMS``): seconds, errors, model floor, ratio to the floor; then
``expected_error`` numpy vs CasADi (value, gradient, Hessian), with numpy finite differences
as the gradient baseline.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from dcs_gcs.flow import DoubleGyre, sample
from dcs_gcs.pod import POD
from dcs_gcs.reconstruct.harmonic import HarmonicModel
from dcs_gcs.reconstruct.moving import KalmanReconstructor, reconstruct_batch


def best_of(fn, *args, repeat: int = 5, **kwargs) -> float:
    """Best wall time of ``repeat`` calls ``fn(*args, **kwargs)``."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(*args, **kwargs)
        times.append(time.perf_counter() - t0)
    return min(times)


def live(model, sigma, samples):
    """The Kalman filter fed one sample at a time, as in flight."""
    kf = KalmanReconstructor(model, sigma)
    for sample_ in zip(*samples, strict=True):
        kf.update(*sample_)
    return kf


def paths(duration: float, dt: float):
    t = np.arange(0.0, duration + 1e-9, dt)
    s = t / duration
    yield "line", t, 0.1 + 1.8 * s, 0.1 + 0.8 * s
    yield "lawnmower", t, 0.1 + 1.8 * s, 0.5 + 0.38 * np.sin(2 * np.pi * 2.5 * s)


def main() -> None:
    flow = DoubleGyre()
    t0 = time.perf_counter()
    snaps = sample(flow)
    pod = POD(12).fit(snaps)
    t_pod = time.perf_counter() - t0
    t0 = time.perf_counter()
    models = {
        "default (target 1e-2)": HarmonicModel().fit(pod, snaps, period=flow.period),
        "target 1e-3": HarmonicModel(target_floor=1e-3).fit(pod, snaps, period=flow.period),
    }
    t_fit = (time.perf_counter() - t0) / 2
    t0 = time.perf_counter()
    HarmonicModel().fit(pod, snaps)
    t_fit_est = time.perf_counter() - t0
    print(f"double gyre {snaps.shape[1]}x{snaps.shape[0]} grid, {snaps.t.size} snapshots")
    print(
        f"sample + POD(12): {t_pod:.2f} s; model fit {t_fit:.2f} s (period given), "
        f"{t_fit_est:.2f} s (period estimated)"
    )
    for name, m in models.items():
        print(f"  {name}: {m.describe()}")

    rng = np.random.default_rng(0)
    print(
        "\nreconstruction, 1 % noise; errors relative to the fluctuation, over all 2001 snapshots"
    )
    header = (
        f"{'model':22s} {'path':10s} {'D':>4s} {'dt':>5s} {'N':>5s} {'floor':>8s} "
        f"{'batch':>8s} {'x floor':>7s} {'kalman':>8s} {'x floor':>7s} {'E':>8s} "
        f"{'batch s':>8s} {'kf 1-by-1 s':>11s} {'kf/batch':>8s}"
    )
    print(header)
    for name, m in models.items():
        sigma = 0.01 * m.velocity_rms_
        for duration in (6.0, 20.0):
            for dt in (0.01, 0.1):
                for pname, t, x, y in paths(duration, dt):
                    u, v = flow.velocity(x, y, t)
                    u = u + sigma * rng.standard_normal(t.size)
                    v = v + sigma * rng.standard_normal(t.size)
                    tb = best_of(reconstruct_batch, m, t, x, y, u, v, sigma=sigma, repeat=3)
                    batch = reconstruct_batch(m, t, x, y, u, v, sigma=sigma)

                    tk = best_of(live, m, sigma, (t, x, y, u, v), repeat=1)
                    kf = live(m, sigma, (t, x, y, u, v)).estimate
                    rb, rk = batch.report(snaps), kf.report(snaps)
                    E = m.expected_error(t, x, y, sigma, sample_dt=dt)
                    print(
                        f"{name:22s} {pname:10s} {duration:4.0f} {dt:5.2f} {t.size:5d} "
                        f"{rb.floor:8.2e} {rb.error:8.2e} {rb.ratio:7.2f} {rk.error:8.2e} "
                        f"{rk.ratio:7.2f} {E:8.2e} {tb:8.4f} {tk:11.4f} {tk / tb:8.0f}"
                    )

    print("\nexpected_error E: numpy vs CasADi MX (default model, 1 % noise)")
    m = models["default (target 1e-2)"]
    sigma = 0.01 * m.velocity_rms_
    print(
        f"{'nodes':>6s} {'numpy E':>9s} {'numpy FD grad':>13s} {'casadi E':>9s} "
        f"{'casadi grad':>11s} {'FD/AD':>6s} {'hess build':>10s} {'hess eval':>9s} {'|dE| rel':>9s}"
    )
    for N in (60, 100, 200):
        t, x, y = next(iter(paths(6.0, 6.0 / (N - 1))))[1:]
        t_np = best_of(m.expected_error, t, x, y, sigma)
        t_fd = 6 * N * t_np  # central differences in t, x, y
        T, X, Y = ca.MX.sym("t", N), ca.MX.sym("x", N), ca.MX.sym("y", N)
        z = ca.vertcat(T, X, Y)
        e = m.expected_error_expr(T, X, Y, sigma)
        fE = ca.Function("E", [z], [e])
        fG = ca.Function("G", [z], [ca.gradient(e, z)])
        t0 = time.perf_counter()
        fH = ca.Function("H", [z], [ca.jacobian(ca.gradient(e, z), z)])
        t_hb = time.perf_counter() - t0
        z0 = np.r_[t, x, y]
        t_e = best_of(fE, z0)
        t_g = best_of(fG, z0)
        t_h = best_of(fH, z0, repeat=3)
        ref = m.expected_error(t, x, y, sigma)
        diff = abs(float(fE(z0)) - ref) / ref
        print(
            f"{N:6d} {t_np * 1e3:7.2f}ms {t_fd * 1e3:11.1f}ms {t_e * 1e3:7.2f}ms "
            f"{t_g * 1e3:9.2f}ms {t_fd / t_g:6.0f} {t_hb:9.2f}s {t_h * 1e3:7.1f}ms {diff:9.1e}"
        )

    print(
        "\nIPOPT with exact Hessian on E (min E + 0.05 |path - line|^2 over node positions): "
        "nlpsol's default Hessian (symmetric colouring) vs hess_lag = jacobian(gradient(L))"
    )
    for N in (60, 100, 200):
        t = np.linspace(0.0, 6.0, N)
        xs, ys = ca.MX.sym("x", N), ca.MX.sym("y", N)
        w = ca.vertcat(xs, ys)
        f = m.expected_error_expr(t, xs, ys, sigma)
        f = f + 0.05 * ca.sumsqr(xs - np.linspace(0.1, 1.9, N)) + 0.05 * ca.sumsqr(ys - 0.5)
        x0 = np.r_[np.linspace(0.1, 1.9, N), np.full(N, 0.5)]
        bounds = {"lbx": np.zeros(2 * N), "ubx": np.r_[np.full(N, 2.0), np.ones(N)]}
        row = []
        for custom in (False, True):
            opts = {"ipopt.sb": "yes", "ipopt.print_level": 0, "print_time": 0}
            if custom:
                sf, lam = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", 0)
                hess = ca.triu(ca.jacobian(ca.gradient(sf * f, w), w))
                opts["hess_lag"] = ca.Function(
                    "nlp_hess_l",
                    [w, ca.MX.sym("p", 0), sf, lam],
                    [hess],
                    ["x", "p", "lam_f", "lam_g"],
                    ["triu_hess_gamma_x_x"],
                )
            t0 = time.perf_counter()
            solver = ca.nlpsol("S", "ipopt", {"x": w, "f": f}, opts)
            t_build = time.perf_counter() - t0
            t0 = time.perf_counter()
            solver(x0=x0, **bounds)
            t_solve = time.perf_counter() - t0
            it = solver.stats()["iter_count"]
            row.append(f"build {t_build:6.2f}s solve {t_solve:5.2f}s ({it} it)")
        print(f"  N={N:3d}  default: {row[0]}   hess_lag: {row[1]}")


if __name__ == "__main__":
    main()
