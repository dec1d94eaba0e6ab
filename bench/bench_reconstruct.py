"""Benchmark: the temporal model chosen by the data against the harmonic model, end to end.

Run: ``python bench/bench_reconstruct.py [--quick]``. For three flows (the double gyre, the
multi-gyre and the quasi-periodic flow with land) both models are fitted to the same snapshots
and POD, the planner plans the default mission with each (E from that model), and the field is
reconstructed from samples along each plan every 0.01 flow time with 1 % noise (the measured
error is the RMS over five seeded noise draws: E and the prediction are expectations). The current
model is the harmonic model as the planner used it before: its default size (target floor
1e-2), the ridge estimate weighing the noise only, and E its noise part only (as printed by
the planner then); the data's own is :func:`~dcs_gcs.reconstruct.fit_temporal_model` with E and
the estimate as they are now
(``sigma = 0.01 * velocity RMS``, seeded). Errors are computed independently: the true field is
the flow's own ``velocity`` on the grid at the reference times, the error
``||X_hat - X||_F / ||X - mean||_F`` over the whole record (and the sampled window).

Printed per flow and model: the model, its fit time, the plan's E, the measured error, the
report's predicted error, their ratios, the POD floor of the modes used and the error's ratio
to it; then the goals (double gyre <= 0.006; multi-gyre and quasi-periodic <= 3x the POD
floor; E and the prediction within 1.5x of the measured error) and E's cost in CasADi: value,
gradient and Hessian, automatic differentiation against the hand-derived derivatives.
``--quick`` plans with one search ordering and one shuffle (faster, other paths).
"""

from __future__ import annotations

import argparse
import os
import time

import casadi as ca
import numpy as np

from dcs_gcs.analysis import Reference
from dcs_gcs.flow import load_flow
from dcs_gcs.planner import build_reference, plan_mission
from dcs_gcs.reconstruct import HarmonicModel, KalmanReconstructor, reconstruct_batch
from dcs_gcs.reconstruct.temporal import SAMPLE_DT
from dcs_gcs.spec import MissionSpec

FLOWS = ("double-gyre", "multi-gyre", "quasi-periodic")
#: Noise draws the measured error is the RMS of (the prediction is an expectation).
DRAWS = 5


def true_field(flow, snaps) -> np.ndarray:
    """The flow's own velocity on the grid at the reference times, as snapshot rows."""
    x, y = np.meshgrid(snaps.x, snaps.y)
    px, py = x.ravel()[snaps.cells], y.ravel()[snaps.cells]
    out = np.empty((2 * px.size, snaps.t.size))
    for k, t in enumerate(snaps.t):
        u, v = flow.velocity(px, py, t)
        out[: px.size, k] = u
        out[px.size :, k] = v
    return out


def relative(Xh: np.ndarray, X: np.ndarray, cols=slice(None)) -> float:
    Xc = X[:, cols]
    return float(np.linalg.norm(Xh[:, cols] - Xc) / np.linalg.norm(Xc - Xc.mean(axis=1)[:, None]))


def run_flow(name: str, quick: bool) -> list[dict]:
    spec = MissionSpec()
    spec.flow.source = name
    if quick:
        spec.planner.c2, spec.planner.candidates = 1, 1
    t0 = time.perf_counter()
    new = build_reference(spec)
    t_new = time.perf_counter() - t0
    flow, snaps, pod = new.flow, new.snapshots, new.pod
    t0 = time.perf_counter()
    old_model = HarmonicModel().fit(pod, snaps, period=flow.period)
    t_old = time.perf_counter() - t0
    floor = old_model.floor_
    old_model.residual_variance_[:] = 0.0  # the noise only, as before
    old_model._build_splines(snaps)
    old = Reference(flow, snaps, pod, old_model, new.sigma)
    X = true_field(load_flow(name), snaps)
    rows = []
    for label, ctx, fit_s in (("harmonic (current)", old, t_old), ("data's own", new, t_new)):
        t0 = time.perf_counter()
        if ctx is old:
            old_model.floor_ = 0.0  # E as it was: the noise part only
        plan = plan_mission(spec, context=ctx)
        if ctx is old:
            old_model.floor_ = floor
        t_plan = time.perf_counter() - t0
        t, pos, _ = plan.trajectory.sample(SAMPLE_DT)
        x, y = pos[:, 0], pos[:, 1]
        u0, v0 = flow.velocity(x, y, t)
        sigma = ctx.sigma
        m = ctx.model
        inside = (snaps.t >= t[0]) & (snaps.t <= t[-1])
        errors, window = [], []
        for seed in range(DRAWS):  # the prediction is an expectation: several noise draws
            rng = np.random.default_rng(seed)
            u = u0 + sigma * rng.standard_normal(t.size)
            v = v0 + sigma * rng.standard_normal(t.size)
            est = reconstruct_batch(m, t, x, y, u, v, sigma=sigma, ridge=True)
            Xh = est.field(snaps.t)
            errors.append(relative(Xh, X))
            window.append(relative(Xh, X, inside))
            if seed == 0:
                rep = est.report(snaps)
                kf = KalmanReconstructor(m, sigma).update(t, x, y, u, v).estimate
        err = float(np.sqrt(np.mean(np.square(errors))))
        rows.append(
            {
                "flow": name,
                "model": label,
                "describe": m.describe(),
                "r": m.r_,
                "p": m.n_params_,
                "fit_s": fit_s,
                "plan_s": t_plan,
                "E": plan.costs["E"],
                "error": err,
                "window_error": float(np.sqrt(np.mean(np.square(window)))),
                "first_draw": errors[0],
                "kalman": relative(kf.field(snaps.t), X),
                "predicted": rep.predicted,
                "floor": m.floor_,
                "pod_floor": pod.truncation_error(m.r_),
                "span": (float(t[0]), float(t[-1])),
                "warnings": [w["code"] for w in plan.warnings],
                "model_obj": m,
                "sigma": sigma,
                "path": (t, x, y),
            }
        )
    return rows


def derivative_costs(row: dict) -> str:
    """E's value, gradient and Hessian for 61 nodes: AD of the expression vs the derivatives."""
    m, sigma = row["model_obj"], row["sigma"]
    N = 61
    t, x, y = row["path"]
    idx = np.linspace(0, t.size - 1, N).astype(int)
    z0 = np.r_[t[idx], x[idx], y[idx]]
    z = ca.MX.sym("z", 3 * N)
    out = []
    if not hasattr(m, "fast_derivatives"):
        return ""
    for fast in (False, True):
        m.fast_derivatives = fast
        e = m.expected_error_expr(z[:N], z[N : 2 * N], z[2 * N :], sigma)
        h, g = ca.hessian(e, z)
        fH = ca.Function("H", [z], [e, g, h])
        best = min(_timed(fH, z0) for _ in range(3))
        out.append(best)
    m.fast_derivatives = True
    return (
        f"Hessian of E (N = {N}, p = {m.n_params_}): AD {1e3 * out[0]:.1f} ms, "
        f"derived {1e3 * out[1]:.1f} ms ({out[0] / out[1]:.1f}x)"
    )


def _timed(fn, arg) -> float:
    t0 = time.perf_counter()
    fn(arg)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one search ordering, one shuffle")
    parser.add_argument("--flows", nargs="*", default=list(FLOWS), help="flows to run")
    args = parser.parse_args()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{os.cpu_count()} CPU(s), load average {load:.2f} at start")
    rows = []
    for name in args.flows:
        print(f"\n{name}: planning with each model ...", flush=True)
        flow_rows = run_flow(name, args.quick)
        rows += flow_rows
        for r in flow_rows:
            a, b = r["span"]
            print(f"  {r['model']}: {r['describe']}")
            print(
                f"    fit {r['fit_s']:.2f} s, plan {r['plan_s']:.1f} s, path [{a:.3g}, {b:.3g}]; "
                f"error {r['error']:.4f} (RMS of {DRAWS} draws, the first {r['first_draw']:.4f}"
                f"; window {r['window_error']:.4f}; Kalman, first draw {r['kalman']:.4f})"
                f"; E {r['E']:.4f} ({r['E'] / r['error']:.2f}x), predicted {r['predicted']:.4f} "
                f"({r['predicted'] / r['error']:.2f}x); model floor {r['floor']:.3g}, POD floor "
                f"of r = {r['r']} {r['pod_floor']:.3g} (error {r['error'] / r['pod_floor']:.2f}x)"
            )
            if r["warnings"]:
                print(f"    warnings: {', '.join(r['warnings'])}")
        print("    " + derivative_costs(flow_rows[1]))
    print("\ngoals (the data's own model, 1 % noise, independent error):")
    for r in rows:
        if r["model"] != "data's own":
            continue
        old = next(o for o in rows if o["flow"] == r["flow"] and o is not r)
        if r["flow"] == "double-gyre":
            goal = f"error {r['error']:.4f} <= 0.006: {'met' if r['error'] <= 0.006 else 'MISSED'}"
        else:
            ratio = r["error"] / r["pod_floor"]
            goal = f"error {ratio:.2f}x the POD floor <= 3: {'met' if ratio <= 3 else 'MISSED'}"
        e_ok = 1 / 1.5 <= r["E"] / r["error"] <= 1.5
        p_ok = 1 / 1.5 <= r["predicted"] / r["error"] <= 1.5
        print(
            f"  {r['flow']}: {goal} (current model {old['error']:.4f}); E/error "
            f"{r['E'] / r['error']:.2f} {'met' if e_ok else 'MISSED'}, predicted/error "
            f"{r['predicted'] / r['error']:.2f} {'met' if p_ok else 'MISSED'}"
        )


if __name__ == "__main__":
    main()
