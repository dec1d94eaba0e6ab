"""A vector field drawn in the terminal: coloured half-block cells, arrow glyphs, overlays.

Each terminal cell shows two pixels stacked vertically (an upper half block with the top
pixel as foreground and the bottom pixel as background), so pixels are roughly square and
the domain keeps its aspect ratio. Arrows show the flow direction on a sparse lattice;
paths (trajectories, tracks) and labelled markers (waypoints, start, goal, vehicle) are
drawn over the map in domain coordinates.

Axes: tick labels in domain units on a gutter left of the map (y) and a row below it (x);
with a length scale (metres per domain unit) the x ticks are also given in metres, on a
second row when the map leaves one free, else as the scale in the legend. Domains in metres
(scale 1) get metre ticks (``km`` above 1000 m). Ticks are matplotlib's ``MaxNLocator``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from rich.segment import Segment
from rich.style import Style
from textual.geometry import Size
from textual.strip import Strip
from textual.widget import Widget

from dcs_gcs.flow import Bounds

#: Arrow glyphs by direction, counter-clockwise from east in 45-degree steps.
ARROWS = "→↗↑↖←↙↓↘"
_NAN_RGB = (58, 58, 58)
#: Polylines with more vertices are thinned before drawing.
_MAX_VERTICES = 500
#: Cells per x tick label and rows per y tick label, at most.
_X_TICK_CELLS = 9
_Y_TICK_ROWS = 3


@dataclass(frozen=True)
class Marker:
    """A label at a domain point (``text`` may be several cells wide)."""

    x: float
    y: float
    text: str
    style: str = "bold white on red"


@dataclass(frozen=True)
class Polyline:
    """A polyline ``xy`` (k, 2) in domain units, drawn with ``glyph``."""

    xy: np.ndarray
    glyph: str = "•"
    style: str = "bold white"


@cache
def _lut() -> np.ndarray:
    """Viridis as a (256, 3) uint8 table."""
    from matplotlib import colormaps

    return (colormaps["viridis"](np.linspace(0, 1, 256))[:, :3] * 255).round().astype(np.uint8)


def _bilinear(x: np.ndarray, y: np.ndarray, field: np.ndarray, px: np.ndarray, py: np.ndarray):
    """``field`` (ny, nx) on ascending axes ``x``, ``y`` at points ``px`` (W,), ``py`` (H,).

    Returns (H, W); NaN cells spread NaN to the pixels that touch them.
    """
    fx = np.interp(px, x, np.arange(x.size))
    fy = np.interp(py, y, np.arange(y.size))
    ix = np.clip(np.floor(fx).astype(int), 0, max(x.size - 2, 0))
    iy = np.clip(np.floor(fy).astype(int), 0, max(y.size - 2, 0))
    wx = (fx - ix)[None, :]
    wy = (fy - iy)[:, None]
    jx = np.minimum(ix + 1, x.size - 1)
    jy = np.minimum(iy + 1, y.size - 1)
    f00 = field[np.ix_(iy, ix)]
    f01 = field[np.ix_(iy, jx)]
    f10 = field[np.ix_(jy, ix)]
    f11 = field[np.ix_(jy, jx)]
    return (f00 * (1 - wx) + f01 * wx) * (1 - wy) + (f10 * (1 - wx) + f11 * wx) * wy


class FieldMap(Widget, can_focus=True):
    """A coloured map of a scalar over the domain, with flow arrows and overlays.

    Give it gridded data with :meth:`set_field` (scalar, and optionally ``u``, ``v`` for
    arrows, each (ny, nx) on ascending axes) and overlays with :meth:`set_overlays`. The
    last line is a legend: the scalar's name, its colour ramp and range, and ``caption``.
    """

    def __init__(
        self, *, axes: bool = True, name: str | None = None, id: str | None = None, classes=""
    ):
        super().__init__(name=name, id=id, classes=classes)
        self.axes = axes
        self.length_scale: float | None = None
        self.bounds: Bounds | None = None
        self.label = ""
        self.caption = ""
        self.scalar_range: tuple[float, float] = (0.0, 1.0)
        self.markers: list[Marker] = []
        self.paths: list[Polyline] = []
        self._data: tuple[np.ndarray, ...] | None = None
        self._strips: list[Strip] | None = None
        self._base: tuple | None = None  # (layout, top, bottom, avg, arrow glyphs)
        self._gutter_width: tuple = (None, 0)
        self._chars: list[str] = []
        self._layout = (0, 0, 0)  # map width, map height (cells), left pad

    # ------------------------------------------------------------------ data
    def set_field(
        self,
        x: np.ndarray,
        y: np.ndarray,
        scalar: np.ndarray,
        u: np.ndarray | None = None,
        v: np.ndarray | None = None,
        *,
        label: str = "",
        vmin: float | None = None,
        vmax: float | None = None,
        bounds: Bounds | None = None,
        length_scale: float | None = None,
    ) -> None:
        """Show ``scalar`` (ny, nx) on axes ``x`` (nx,), ``y`` (ny,); arrows from ``u``, ``v``;
        ``length_scale`` metres per domain unit (None: ticks in domain units only)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        scalar = np.asarray(scalar, dtype=float)
        finite = scalar[np.isfinite(scalar)]
        lo = float(finite.min()) if vmin is None and finite.size else (vmin or 0.0)
        hi = float(finite.max()) if vmax is None and finite.size else (vmax or 1.0)
        self.scalar_range = (lo, hi if hi > lo else lo + 1e-12)
        self.bounds = bounds or Bounds(float(x[0]), float(x[-1]), float(y[0]), float(y[-1]))
        self.label = label
        self.length_scale = length_scale
        arrows = None if u is None or v is None else (np.asarray(u), np.asarray(v))
        self._data = (x, y, scalar, *(arrows or ()))
        self._base = None
        self._invalidate()

    def set_overlays(
        self, markers: list[Marker] | None = None, paths: list[Polyline] | None = None
    ) -> None:
        """Replace the overlays (markers are drawn above paths, later ones on top)."""
        self.markers = list(markers or [])
        self.paths = list(paths or [])
        self._invalidate()

    def set_caption(self, caption: str) -> None:
        self.caption = caption
        self._invalidate()

    def clear(self) -> None:
        self._data = self._base = None
        self.bounds = None
        self.markers, self.paths = [], []
        self._invalidate()

    @property
    def has_field(self) -> bool:
        return self._data is not None

    def _invalidate(self) -> None:
        self._strips = None
        self.refresh()

    # ------------------------------------------------------------------ geometry
    def _gutter(self) -> int:
        """Width of the y tick labels' gutter (0 without axes): the widest label of any
        tick density the map may use."""
        if not self.axes or self.bounds is None:
            return 0
        key = (self.bounds, self.length_scale)
        if self._gutter_width[0] != key:
            b = self.bounds
            labels = [self._tick_label(v) for n in (2, 4, 8) for v in _ticks(b.ymin, b.ymax, n)]
            self._gutter_width = (key, max(map(len, labels), default=0) + 1)
        return self._gutter_width[1]

    def _axis_rows(self) -> int:
        return 1 if self.axes else 0

    def map_size(self, size: Size | None = None) -> tuple[int, int, int]:
        """Map width and height in cells and its left offset, for widget ``size``."""
        size = size or self.size
        gutter = self._gutter()
        w, h = size.width - gutter, max(size.height - 1 - self._axis_rows(), 0)
        if self.bounds is None or w <= 0 or h <= 0:
            return 0, 0, 0
        aspect = self.bounds.width / self.bounds.height
        width = min(w, max(1, round(2 * h * aspect)))
        height = min(h, max(1, round(width / (2 * aspect))))
        return width, height, gutter + (w - width) // 2

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """(column, row) of domain point (x, y) within the map, or None if outside it."""
        width, height, _ = self._layout if self._strips is not None else self.map_size()
        b = self.bounds
        if b is None or width == 0 or not b.contains(x, y, tol=1e-9):
            return None
        col = min(int((x - b.xmin) / b.width * width), width - 1)
        row = min(int((b.ymax - y) / b.height * height), height - 1)
        return col, row

    def text_lines(self) -> list[str]:
        """The map's characters, one string per row (legend excluded), for tests and logs."""
        self._build()
        return list(self._chars)

    # ------------------------------------------------------------------ rendering
    def on_resize(self) -> None:
        self._invalidate()

    def render_line(self, y: int) -> Strip:
        strips = self._build()
        return strips[y] if y < len(strips) else Strip.blank(self.size.width)

    def _build(self) -> list[Strip]:
        if self._strips is not None:
            return self._strips
        width, height, pad = self._layout = self.map_size()
        total_w = self.size.width
        if self._data is None or width == 0:
            self._chars = []
            message = "no field loaded" if self._data is None else ""
            self._strips = [Strip([Segment(message.center(total_w), Style(dim=True))])]
            return self._strips
        cells, avg, arrow_glyphs = self._base_layer(width, height)
        glyphs = dict(arrow_glyphs)
        self._overlay_glyphs(glyphs, width, height)
        y_labels = self._y_labels(height)
        gutter = self._gutter()
        strips, chars = [], []
        for row in range(height):
            label = y_labels.get(row, "")
            segments = [Segment(f"{label:>{gutter - 1}} ".rjust(pad) if gutter else " " * pad)]
            line = []
            for col in range(width):
                if (col, row) in glyphs:
                    text, style = glyphs[(col, row)]
                    bg = style.bgcolor or avg[row][col]
                    segments.append(Segment(text, Style.combine([Style(bgcolor=bg), style])))
                    line.append(text)
                else:
                    segments.append(Segment("▀", cells[row][col]))
                    line.append(" ")
            strips.append(Strip(segments).simplify())
            chars.append("".join(line))
        scale_note = ""
        if self.axes:
            rows = self._x_axis(width, pad, total_w)
            spare = self.size.height - 1 - height - len(rows)
            if len(rows) > 1 and spare < 1:
                rows, scale_note = rows[:1], f"  1 = {_metres(self.length_scale)}"
            strips += [Strip([Segment(r, Style(dim=True))]) for r in rows]
        strips.append(self._legend(total_w, scale_note))
        self._strips, self._chars = strips, chars
        return strips

    def _base_layer(self, width: int, height: int):
        """The field's cell styles (upper and lower pixel), mean cell colours and arrow
        glyphs at this map size (kept until the field or the size changes: overlays change
        far more often)."""
        if self._base is not None and self._base[0] == (width, height):
            return self._base[1:]
        b = self.bounds
        x, y, scalar, *arrows = self._data
        px = b.xmin + (np.arange(width) + 0.5) / width * b.width
        py = b.ymax - (np.arange(2 * height) + 0.5) / (2 * height) * b.height
        pix = _bilinear(x, y, scalar, px, py)
        lo, hi = self.scalar_range
        idx = np.clip(((pix - lo) / (hi - lo) * 255).round(), 0, 255)
        rgb = _lut()[np.nan_to_num(idx).astype(int)].astype(int)
        rgb[~np.isfinite(pix)] = _NAN_RGB
        top, bottom = rgb[0::2], rgb[1::2]
        avg = (top + bottom) // 2
        glyphs: dict[tuple[int, int], tuple[str, Style]] = {}
        if arrows:
            self._arrow_glyphs(glyphs, x, y, arrows, width, height, avg)
        cells = [
            [Style(color=_color(t), bgcolor=_color(b)) for t, b in zip(trow, brow, strict=True)]
            for trow, brow in zip(top, bottom, strict=True)
        ]
        colours = [[_color(c) for c in row] for row in avg]
        self._base = ((width, height), cells, colours, glyphs)
        return self._base[1:]

    # ------------------------------------------------------------------ axes
    def _metric(self) -> bool:
        """Domain units are metres."""
        return self.length_scale == 1.0

    def _tick_label(self, value: float) -> str:
        return _metres(value) if self._metric() else f"{value:g}"

    def _y_labels(self, height: int) -> dict[int, str]:
        """Row -> y tick label."""
        b = self.bounds
        if not self.axes or height < 2:
            return {}
        out = {}
        for v in _ticks(b.ymin, b.ymax, max(2, height // _Y_TICK_ROWS)):
            row = min(int((b.ymax - v) / b.height * height), height - 1)
            out.setdefault(row, self._tick_label(v))
        return out

    def _x_axis(self, width: int, pad: int, total_w: int) -> list[str]:
        """The x tick row in domain units, and one in metres when a length scale is set
        (the domain row's labels are metres already when the domain is)."""
        b = self.bounds
        ticks = _ticks(b.xmin, b.xmax, max(2, width // _X_TICK_CELLS))
        cols = [pad + min(int((v - b.xmin) / b.width * width), width - 1) for v in ticks]
        rows = [_label_row(cols, [self._tick_label(v) for v in ticks], total_w)]
        if self.length_scale is not None and not self._metric():
            metres = [_metres(v * self.length_scale) for v in ticks]
            rows.append(_label_row(cols, metres, total_w))
        return rows

    def _arrow_glyphs(self, glyphs, x, y, arrows, width, height, avg) -> None:
        b = self.bounds
        u, v = arrows
        cols = np.arange(2, width, 4)
        rows = np.arange(1, height, 2)
        if cols.size == 0 or rows.size == 0:
            return
        cx = b.xmin + (cols + 0.5) / width * b.width
        cy = b.ymax - (rows + 0.5) / height * b.height
        au = _bilinear(x, y, u, cx, cy)
        av = _bilinear(x, y, v, cx, cy)
        speed = np.hypot(au, av)
        top = np.nanmax(speed) if np.isfinite(speed).any() else 0.0
        sector = np.round(np.arctan2(av, au) / (np.pi / 4)).astype(int) % 8
        for i, row in enumerate(rows):
            for j, col in enumerate(cols):
                s = speed[i, j]
                if not np.isfinite(s):
                    continue
                glyph = ARROWS[sector[i, j]] if s > 0.1 * top else "·"
                lum = avg[row, col] @ np.array([0.299, 0.587, 0.114])
                fg = "black" if lum > 140 else "white"
                glyphs[(int(col), int(row))] = (glyph, Style(color=fg))

    def _overlay_glyphs(self, glyphs, width, height) -> None:
        b = self.bounds
        for path in self.paths:
            xy = np.asarray(path.xy, dtype=float).reshape(-1, 2)
            if len(xy) > _MAX_VERTICES:  # long tracks: every k-th vertex and the last
                xy = np.vstack([xy[:: len(xy) // _MAX_VERTICES + 1], xy[-1:]])
            pts = _densify(xy, 2 * width / b.width)
            inside = (
                (pts[:, 0] >= b.xmin - 1e-9)
                & (pts[:, 0] <= b.xmax + 1e-9)
                & (pts[:, 1] >= b.ymin - 1e-9)
                & (pts[:, 1] <= b.ymax + 1e-9)
            )
            pts = pts[inside]
            cols = np.minimum(((pts[:, 0] - b.xmin) / b.width * width).astype(int), width - 1)
            rows = np.minimum(((b.ymax - pts[:, 1]) / b.height * height).astype(int), height - 1)
            style = Style.parse(path.style)
            for cell in set(zip(cols.tolist(), rows.tolist(), strict=True)):
                glyphs[cell] = (path.glyph, style)
        for marker in self.markers:
            cell = self.cell_of(marker.x, marker.y)
            if cell is None:
                continue
            col, row = cell
            style = Style.parse(marker.style)
            col = max(0, min(col, width - len(marker.text)))
            for k, ch in enumerate(marker.text):
                if col + k < width:
                    glyphs[(col + k, row)] = (ch, style)

    def _legend(self, total_w: int, note: str = "") -> Strip:
        """`` label lo ▮▮▮ hi  caption``: the ramp shrinks, then the caption goes, to fit;
        ``note`` (the length scale) goes after the caption."""
        lo, hi = self.scalar_range
        head, tail = f" {self.label} {lo:.3g} ", f" {hi:.3g}"
        caption = f"  {self.caption}" if self.caption else ""
        caption += note
        room = total_w - len(head) - len(tail)
        if room - len(caption) < 4:
            caption = ""
        n = max(2, min(12, room - len(caption)))
        ramp = [
            Segment("█", Style(color=_color(c.astype(int))))
            for c in _lut()[np.linspace(0, 255, n).astype(int)]
        ]
        return Strip([Segment(head), *ramp, Segment(tail + caption)]).crop(0, total_w)


def _densify(xy: np.ndarray, per_unit: float) -> np.ndarray:
    """The vertices of polyline ``xy`` (k, 2) and points between them, ``per_unit`` per
    domain unit of each segment's length (at least its two ends)."""
    if len(xy) < 2:
        return xy
    seg = np.diff(xy, axis=0)
    counts = 2 + (np.hypot(seg[:, 0], seg[:, 1]) * per_unit).astype(int)
    which = np.repeat(np.arange(len(seg)), counts)
    starts = np.cumsum(counts) - counts
    frac = (np.arange(counts.sum()) - starts[which]) / (counts[which] - 1)
    return xy[which] + frac[:, None] * seg[which]


def _ticks(lo: float, hi: float, n: int) -> list[float]:
    """At most about ``n`` round tick values within [lo, hi]."""
    from matplotlib.ticker import MaxNLocator

    span = hi - lo
    values = MaxNLocator(nbins=n, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
    return [float(v) + 0.0 for v in values if lo - 1e-9 * span <= v <= hi + 1e-9 * span]


def _metres(value: float) -> str:
    """``50 m``, ``1.5 km``."""
    if abs(value) >= 1000:
        return f"{value / 1000:g} km"
    return f"{value:.3g} m"


def _label_row(cols: list[int], labels: list[str], total_w: int) -> str:
    """``labels`` centred at ``cols`` on one row, each kept only if it does not touch the
    previous one or run off the row."""
    row = [" "] * total_w
    end = -1
    for col, text in zip(cols, labels, strict=True):
        start = max(0, min(col - len(text) // 2, total_w - len(text)))
        if start <= end + 1:
            continue
        row[start : start + len(text)] = text
        end = start + len(text) - 1
    return "".join(row)


def _color(rgb) -> str:
    return f"#{int(rgb[0]):02x}{int(rgb[1]):02x}{int(rgb[2]):02x}"
