"""What a figure's marks mean: axis labels with units, land and keep-out areas, panel letters
and legends placed off the data.

Positions and times are drawn in domain units, as the product prints them. :class:`Units`
labels them from the geo frame's scales (:class:`~dcs_gcs.geo.GeoFrame`): a domain in metres
(``length_scale`` 1, as loaded flow files are) gets metre ticks (km above 20 km), another
domain keeps domain-unit ticks and says the unit's length (``x (domain units, 1 = 100 m)``);
flow time likewise in seconds (hours, days for long records), or in flow-time units with a
second axis in seconds. Velocities are converted to m/s through the frame's speed scale, and
say "domain units" without a frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from dcs_gcs.geo import GeoFrame

#: Grey of land and missing data, and the label the legends give it.
LAND_COLOR = "0.78"
LAND_LABEL = "land / no data"
KEEP_OUT_LABEL = "keep-out"
#: Width (inches) a legend entry below the axes takes: entries per row of a figure's width.
LEGEND_ENTRY_INCHES = 1.9
#: Lengths above this many metres are labelled in km.
KM_ABOVE = 20e3
#: Time spans (s) above which seconds are shown as hours, and as days.
HOURS_ABOVE, DAYS_ABOVE = 3 * 3600.0, 3 * 86400.0


@dataclass(frozen=True)
class Units:
    """How a figure labels domain lengths, flow times and velocities.

    ``length_scale`` metres per domain unit and ``time_scale`` seconds per flow-time unit
    (those of a geo frame), or None without one: then every quantity says "domain units".
    """

    length_scale: float | None = None
    time_scale: float | None = None

    @classmethod
    def of(cls, geo: GeoFrame | None = None, flow: Any = None) -> Units:
        """The units of ``geo``, else of the flow's own frame (a file with geography), else
        domain units."""
        frame = geo if geo is not None else getattr(flow, "frame", None)
        if frame is None:
            return cls()
        return cls(float(frame.length_scale), float(frame.time_scale))

    @property
    def metric(self) -> bool:
        """Domain lengths are metres."""
        return self.length_scale == 1.0

    @property
    def seconds(self) -> bool:
        """Flow time is seconds."""
        return self.time_scale == 1.0

    @property
    def speed_factor(self) -> float:
        """m/s per domain velocity unit (1 without a frame: values stay in domain units)."""
        if self.length_scale is None or self.time_scale is None:
            return 1.0
        return self.length_scale / self.time_scale

    @property
    def velocity(self) -> str:
        """The unit velocities are drawn in, after :attr:`speed_factor`."""
        return "domain units" if self.length_scale is None else "m/s"

    @property
    def energy(self) -> tuple[str, float | None]:
        """The domain's unit of the energy F (the squared speed relative to the flow
        integrated over time) and the factor to m\N{SUPERSCRIPT TWO}/s (None without a frame)."""
        domain = "domain units\N{SUPERSCRIPT TWO} / flow-time unit"
        if self.length_scale is None or self.time_scale is None:
            return domain, None
        if self.metric and self.seconds:
            return "m\N{SUPERSCRIPT TWO}/s", 1.0
        return domain, self.length_scale**2 / self.time_scale

    def when(self, t: float, span: float | None = None) -> str:
        """``t = 2.45`` (flow-time units, with the seconds when a frame gives them) or, when
        flow time is seconds, ``t = 12 h``; in the unit that suits ``span`` (default ``t``)."""
        return f"t = {self._times(t, span=span)}"

    def interval(self, a: float, b: float) -> str:
        """``t = 0 to 4.9 (0 to 49 s)``, ``t = 0 to 33.4 h``."""
        return f"t = {self._times(a, b, span=abs(b - a) or abs(b))}"

    def duration(self, d: float) -> str:
        """A duration: ``4.74 (47.4 s)``, ``33.4 h``, ``4.74`` without a frame."""
        return self._times(d, span=d)

    def _times(self, *values: float, span: float | None) -> str:
        """``values`` joined by "to", in flow-time units and, through the frame, in the
        unit of time (s, h, d) that suits ``span``."""
        reach = abs(span) if span is not None else max(abs(v) for v in values)

        def joined(factor: float) -> str:
            return " to ".join(f"{v / factor:.4g}" for v in values)

        if self.seconds:
            unit, factor = _time_unit(reach)
            return f"{joined(factor)} {unit}"
        if self.time_scale is None:
            return joined(1.0)
        unit, factor = _time_unit(reach * self.time_scale)
        return f"{joined(1.0)} ({joined(factor / self.time_scale)} {unit})"

    # ------------------------------------------------------------------ axes
    def label_map(self, ax, x: str = "x", y: str = "y") -> None:
        """Label a map's axes (after its limits are set): metres (km) for a metric domain,
        else domain units with their length in metres when a frame gives it (a label, not a
        second axis on every map: maps are many, and each such axis costs a layout pass)."""
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        if self.metric:
            unit, factor = _length_unit(max(abs(x1 - x0), abs(y1 - y0)))  # one unit for both
            for axis, name in ((ax.xaxis, x), (ax.yaxis, y)):
                _scale_ticks(axis, factor)
                axis.set_label_text(f"{name} ({unit})")
            return
        scale = ""
        if self.length_scale is not None:
            unit, factor = _length_unit(self.length_scale)
            scale = f", 1 = {self.length_scale / factor:.4g} {unit}"
        ax.set_xlabel(f"{x} (domain units{scale})")
        ax.set_ylabel(f"{y} (domain units{scale})")

    def label_time(self, ax, span: float, axis: str = "x", name: str = "flow time") -> None:
        """Label ``axis`` ("x" or "y") as flow time over ``span`` flow-time units: in
        seconds (hours, days) when flow time is seconds, else in flow-time units with a
        second axis in seconds (on top, or on the right) when a frame gives the scale."""
        target = ax.xaxis if axis == "x" else ax.yaxis
        if self.seconds:
            unit, factor = _time_unit(abs(span))
            _scale_ticks(target, factor)
            target.set_label_text(f"{name} ({unit})")
            return
        target.set_label_text(f"{name} (flow-time units)")
        if self.time_scale is not None:
            unit, factor = _time_unit(abs(span) * self.time_scale)
            second_axis(ax, axis, self.time_scale / factor, f"{name} ({unit})")


def second_axis(ax, axis: str, factor: float, label: str):
    """A second ``axis`` ("x": on top, "y": on the right) showing the values times
    ``factor``, labelled ``label``; returns it."""
    functions = (lambda v: v * factor, lambda v: v / factor)
    if axis == "x":
        other = ax.secondary_xaxis("top", functions=functions)
        other.set_xlabel(label, fontsize="small")
    else:
        other = ax.secondary_yaxis("right", functions=functions)
        other.set_ylabel(label, fontsize="small")
    other.tick_params(labelsize="small")
    return other


def _length_unit(metres: float) -> tuple[str, float]:
    """``("km", 1000)`` for spans above :data:`KM_ABOVE`, else ``("m", 1)``."""
    return ("km", 1000.0) if metres > KM_ABOVE else ("m", 1.0)


def _time_unit(seconds: float) -> tuple[str, float]:
    """``("d", 86400)``, ``("h", 3600)`` or ``("s", 1)`` for a span of ``seconds``."""
    if seconds > DAYS_ABOVE:
        return "d", 86400.0
    if seconds > HOURS_ABOVE:
        return "h", 3600.0
    return "s", 1.0


def _scale_ticks(axis, factor: float) -> None:
    """Ticks of ``axis`` at round values of ``value / factor``, labelled so (the data stay
    as they are)."""
    if factor == 1.0:
        return
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    class Scaled(MaxNLocator):
        def tick_values(self, vmin, vmax):
            return super().tick_values(vmin / factor, vmax / factor) * factor

    axis.set_major_locator(Scaled(nbins="auto", steps=[1, 2, 2.5, 5, 10]))
    axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v / factor:g}"))


# ---------------------------------------------------------------------- areas
def draw_land(ax, source: Any, *, label: str = LAND_LABEL):
    """The masked (invalid) cells of a gridded flow or snapshots as grey areas, the same
    rectangles the planner and the geofence keep out of; returns the artist (None when the
    source has no mask or no masked cell)."""
    from dcs_gcs.flow import masked_boxes

    if getattr(source, "valid", None) is None:
        return None
    boxes = masked_boxes(source)
    if not len(boxes):
        return None
    return _boxes(ax, boxes, label=label, facecolor=LAND_COLOR, edgecolor="none", zorder=2)


def draw_keep_out(ax, boxes: Sequence[Sequence[float]], *, label: str = KEEP_OUT_LABEL):
    """Keep-out rectangles ``[xmin, xmax, ymin, ymax]`` hatched; returns the artist (None
    for no box)."""
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
    if not len(boxes):
        return None
    return _boxes(
        ax, boxes, label=label, facecolor="none", edgecolor="0.25", hatch="//", lw=0.8, zorder=3
    )


def draw_margin(ax, boxes: np.ndarray, margin: float, *, label: str):
    """The outline of the area within ``margin`` (domain units) of ``boxes`` ``(K, 4)``: what
    the planned path keeps clear of, dashed; returns the artist (None without a margin or
    a box)."""
    import shapely
    from matplotlib.collections import LineCollection

    boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
    if not (margin > 0 and len(boxes)):
        return None
    area = shapely.union_all(
        [shapely.box(x0, y0, x1, y1).buffer(margin) for x0, x1, y0, y1 in boxes]
    )
    rings = [
        np.asarray(ring.coords)
        for polygon in getattr(area, "geoms", [area])
        for ring in (polygon.exterior, *polygon.interiors)
    ]
    artist = LineCollection(rings, colors="0.25", linestyles="--", linewidths=0.8, label=label)
    artist.set_zorder(3)
    ax.add_collection(artist, autolim=False)
    return artist


def _boxes(ax, boxes: np.ndarray, *, label: str, **style):
    from matplotlib.collections import PolyCollection

    corners = [[(x0, y0), (x1, y0), (x1, y1), (x0, y1)] for x0, x1, y0, y1 in boxes]
    artist = PolyCollection(corners, label=label, **style)
    ax.add_collection(artist, autolim=False)
    return artist


# ---------------------------------------------------------------------- panels and legends
def letter_titles(axes: Sequence, titles: Sequence[str], **kwargs) -> None:
    """Title each of ``axes`` ``(a) title``, ``(b) ...`` in order."""
    for i, (ax, title) in enumerate(zip(axes, titles, strict=True)):
        ax.set_title(f"({chr(ord('a') + i)}) {title}", **kwargs)


def legend_below(fig, axes: Sequence | None = None, *, ncols: int | None = None, **kwargs):
    """One legend for the labelled artists of ``axes`` (default: all of the figure's),
    outside the axes below them (constrained layout makes room), in as many rows as the
    figure's width needs; repeated labels once."""
    handles: dict[str, Any] = {}
    for ax in axes if axes is not None else fig.axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, handle)
    if not handles:
        return None
    width = fig.figure.get_size_inches()[0]  # a subfigure spans its figure's width here
    ncols = ncols or max(1, min(len(handles), int(width / LEGEND_ENTRY_INCHES)))
    return fig.legend(
        list(handles.values()),
        list(handles),
        loc="outside lower center",
        ncols=ncols,
        fontsize="small",
        frameon=False,
        **kwargs,
    )
