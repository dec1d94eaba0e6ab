"""The library calls the ``dcs`` command runs on its worker threads: planning and
reconstruction. Nothing here knows MAVProxy; both take a ``progress`` callback.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dcs_gcs.errors import DcsError, make_directory
from dcs_gcs.link.samples import FlowSamples, Track
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.spec import MissionSpec

#: POD modes kept for the reconstruction model (as the TUI's Flow view).
RECONSTRUCTION_MODES = 10
#: Files :func:`reconstruct` writes into its output directory.
OUTPUT_FILES = {
    "figure": "dcs-reconstruction.png",
    "error_figure": "dcs-error.png",
    "samples": "dcs-samples.npz",
    "summary": "dcs-reconstruction.json",
}


def plan(spec: MissionSpec, *, progress: ProgressFn | None = None):
    """Run the planner on ``spec``; returns ``(plan, mission)`` (the mission as
    :func:`dcs_gcs.mission.plan_to_mission` makes it for the CLI's upload)."""
    try:
        from dcs_gcs.planner import plan_mission
    except ImportError as exc:
        raise DcsError(f"the planner is not available ({exc})") from None
    from dcs_gcs.mission import plan_to_mission

    result = plan_mission(spec, progress=progress)
    return result, plan_to_mission(result)


@dataclass
class Reference:
    """A reference flow's snapshots and the harmonic model fitted to them (the slow part,
    kept between reconstructions of the same flow)."""

    key: tuple
    snapshots: Any
    model: Any


@dataclass
class ReconstructionResult:
    """What :func:`reconstruct` produced: the report, the files written, the model's
    description."""

    report: Any
    files: dict[str, str] = field(default_factory=dict)
    sigma: float = 0.0

    def summary(self) -> dict[str, Any]:
        out = self.report.summary()
        out["sigma"] = self.sigma
        out["files"] = dict(self.files)
        return out


def reference_for(spec: MissionSpec, cache: dict, progress: ProgressFn | None) -> Reference:
    """The spec's flow sampled on its grid, with a fitted harmonic model (cached by flow)."""
    from dcs_gcs.flow import load_flow, sample
    from dcs_gcs.pod import POD
    from dcs_gcs.reconstruct import HarmonicModel

    params = spec.flow.double_gyre_params()
    key = (spec.flow.source, tuple(sorted(params.items())))
    if key in cache:
        return cache[key]
    report(progress, 0, 5, "loading the reference flow")
    try:
        flow = load_flow(spec.flow.source, **params)
    except (OSError, ValueError) as exc:  # FlowDataError (a DcsError) passes through
        raise DcsError(f"{spec.flow.source}: {exc}") from None
    snapshots = sample(flow)
    report(progress, 1, 5, "POD of the reference")
    pod = POD(n_modes=RECONSTRUCTION_MODES, method="randomized").fit(snapshots.matrix(copy=False))
    report(progress, 2, 5, "fitting the harmonic model")
    model = HarmonicModel().fit(pod, snapshots, period=flow.period)
    cache.clear()  # one reference at a time: they are large
    cache[key] = Reference(key, snapshots, model)
    return cache[key]


def reconstruct(
    spec: MissionSpec,
    samples: FlowSamples,
    track: Track,
    outdir: str | Path,
    cache: dict,
    *,
    progress: ProgressFn | None = None,
) -> ReconstructionResult:
    """Reconstruct the whole field from ``samples`` and compare it with the spec's flow.

    The estimate is the harmonic model's MAP (ridge) fit for measurement noise ``sigma`` =
    ``spec.planner.noise`` if set, else 1 % of the reference's velocity RMS (the package's
    convention). Writes the figures, the samples and a JSON summary (:data:`OUTPUT_FILES`)
    into ``outdir``.
    """
    from dcs_gcs.reconstruct import reconstruct_batch
    from dcs_gcs.viz.reconstruction import error_figure, reconstruction_figure

    out = make_directory(outdir)
    ref = reference_for(spec, cache, progress)
    model = ref.model
    sigma = spec.planner.noise if spec.planner.noise > 0 else 0.01 * model.velocity_rms_
    report(progress, 3, 5, f"estimating from {len(samples)} samples")
    s = samples
    estimate = reconstruct_batch(model, s.t, s.x, s.y, s.u, s.v, sigma=sigma, ridge=True)
    rep = estimate.report(ref.snapshots)
    report(progress, 4, 5, "writing figures")
    files = {name: str(out / fname) for name, fname in OUTPUT_FILES.items()}
    middle = float(np.mean(estimate.t_span))
    trk = (track.t, track.x, track.y)
    try:
        reconstruction_figure(ref.snapshots, estimate, middle, track=trk, path=files["figure"])
        error_figure(rep, path=files["error_figure"])
        np.savez(
            files["samples"],
            t=s.t,
            x=s.x,
            y=s.y,
            u=s.u,
            v=s.v,
            track_t=track.t,
            track_x=track.x,
            track_y=track.y,
        )
        result = ReconstructionResult(rep, files, float(sigma))
        Path(files["summary"]).write_text(json.dumps(result.summary(), indent=1) + "\n")
    except OSError as exc:
        raise DcsError(f"{out}: cannot write the results ({exc.strerror or exc})") from None
    report(progress, 5, 5, "done")
    return result
