"""The library calls the ``dcs`` command runs on its worker threads: planning, re-timing a
plan for an off-schedule start, and reconstruction. Nothing here knows MAVProxy; each takes a
``progress`` callback. The science is :mod:`dcs_gcs.analysis`'s (the flow's reference, the
noise rule, the estimate); this module keeps the reference between reconstructions (and
re-timings) and writes the files.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dcs_gcs import jsonfile
from dcs_gcs.errors import DcsError, make_directory
from dcs_gcs.flow import FlowSamples, Track
from dcs_gcs.progress import ProgressFn, report
from dcs_gcs.spec import MissionSpec

if TYPE_CHECKING:
    from dcs_gcs.plan import Plan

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
class ReconstructionResult:
    """What :func:`reconstruct` produced: the report, the files written, the model's
    description."""

    report: Any
    files: dict[str, str] = field(default_factory=dict)
    sigma: float = 0.0
    noise_source: str = ""
    screen: Any = None  #: the samples' times (:class:`dcs_gcs.analysis.SampleScreen`)

    def summary(self) -> dict[str, Any]:
        out = self.report.summary()
        out["sigma"] = self.sigma
        out["noise_source"] = self.noise_source
        out["files"] = dict(self.files)
        out["times"] = None if self.screen is None else self.screen.to_dict()
        screened = [] if self.screen is None else [w.to_dict() for w in self.screen.warnings()]
        out["warnings"] = screened + list(out.get("warnings", []))
        return out


def reference_for(spec: MissionSpec, cache: dict, progress: ProgressFn | None):
    """The :class:`~dcs_gcs.analysis.Reference` of the spec's flow, kept in ``cache`` (one
    at a time: they are large) by :func:`~dcs_gcs.analysis.reference_key`."""
    from dcs_gcs.analysis import Reference, reference_flow, reference_key

    key = reference_key(spec.flow.source, spec.flow.load_params())
    if key in cache:
        return cache[key]
    report(progress, 0, 5, "loading the reference flow")
    flow = reference_flow(spec)
    reference = Reference.fit(
        flow, progress=lambda done, _, label: report(progress, done, 5, label)
    )
    cache.clear()
    cache[key] = reference
    return reference


def retime(plan, t0: float, cache: dict, *, progress: ProgressFn | None = None):
    """``plan`` re-timed to ``t0`` (:func:`dcs_gcs.retime.retime_plan`) on the kept reference
    of its flow (with the spec's noise); returns ``(plan, mission)``."""
    from dcs_gcs.analysis import noise_sigma
    from dcs_gcs.mission import plan_to_mission
    from dcs_gcs.retime import retime_plan

    spec = plan.spec
    ref = reference_for(spec, cache, progress)
    ref = dataclasses.replace(ref, sigma=noise_sigma(ref.model, spec.planner.noise)[0])
    new = retime_plan(plan, t0, reference=ref, progress=progress)
    return new, plan_to_mission(new)


def reconstruct(
    spec: MissionSpec,
    samples: FlowSamples,
    track: Track,
    outdir: str | Path,
    cache: dict,
    *,
    noise: float = 0.0,
    progress: ProgressFn | None = None,
    window: tuple[float, float] | None = None,
    held: int = 0,
    plan: Plan | None = None,
) -> ReconstructionResult:
    """Reconstruct the whole field from ``samples`` and compare it with the spec's flow.

    The estimate is the reference's MAP (ridge) fit for the noise of
    :func:`~dcs_gcs.analysis.noise_sigma`: ``noise`` (the sensor's reported noise, domain
    velocity units) if positive, else ``spec.planner.noise``, else 1 % of the reference's
    RMS velocity. The samples are screened (:func:`dcs_gcs.analysis.screen_samples`: outside
    the plan's flow-time ``window`` flagged, outside a finite flow record left out; ``held``
    samples the recorder left out). Writes the figures (with ``plan``'s waypoints when
    given), the samples and a JSON summary (:data:`OUTPUT_FILES`) into ``outdir``.
    """
    from dcs_gcs.analysis import noise_sigma, screen_samples
    from dcs_gcs.viz.axes import Units
    from dcs_gcs.viz.reconstruction import error_figure, reconstruction_figure

    ref = reference_for(spec, cache, progress)
    if window is None:
        window = (float(samples.t.min()), float(samples.t.max()))
    tolerance = spec.mission.start_tolerance / spec.geo.time_scale
    samples, screen = screen_samples(samples, window, ref.flow, held=held, tolerance=tolerance)
    if not len(samples):
        why = "; ".join(w.message for w in screen.warnings())
        raise DcsError(f"no samples left to reconstruct from: {why}")
    sigma, source = noise_sigma(ref.model, spec.planner.noise, noise)
    report(progress, 3, 5, f"estimating from {len(samples)} samples")
    s = samples
    estimate = ref.estimate(s, sigma)
    rep = estimate.report(ref.snapshots)
    report(progress, 4, 5, "writing figures")
    out = make_directory(outdir)  # only now: a reconstruction that fails leaves no folder
    files = {name: str(out / fname) for name, fname in OUTPUT_FILES.items()}
    middle = float(np.mean(estimate.t_span))
    trk = (track.t, track.x, track.y)
    try:
        units = Units.of(spec.geo)
        reconstruction_figure(
            ref.snapshots,
            estimate,
            middle,
            track=trk,
            path=files["figure"],
            report=rep,
            plan=plan,
            units=units,
        )
        error_figure(rep, path=files["error_figure"], units=units)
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
        result = ReconstructionResult(rep, files, float(sigma), source, screen)
        Path(files["summary"]).write_text(jsonfile.dumps(result.summary(), indent=1) + "\n")
    except OSError as exc:
        raise DcsError(f"{out}: cannot write the results ({exc.strerror or exc})") from None
    report(progress, 5, 5, "done")
    return result
