"""A vector field drawn in the terminal: coloured half-block cells, arrow glyphs, overlays.

Each terminal cell shows two pixels stacked vertically (an upper half block with the top
pixel as foreground and the bottom pixel as background), so pixels are roughly square and
the domain keeps its aspect ratio. Arrows show the flow direction on a sparse lattice;
paths (trajectories, tracks) and labelled markers (waypoints, start, goal, vehicle) are
drawn over the map in domain coordinates.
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

    def __init__(self, *, name: str | None = None, id: str | None = None, classes: str = ""):
        super().__init__(name=name, id=id, classes=classes)
        self.bounds: Bounds | None = None
        self.label = ""
        self.caption = ""
        self.scalar_range: tuple[float, float] = (0.0, 1.0)
        self.markers: list[Marker] = []
        self.paths: list[Polyline] = []
        self._data: tuple[np.ndarray, ...] | None = None
        self._strips: list[Strip] | None = None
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
    ) -> None:
        """Show ``scalar`` (ny, nx) on axes ``x`` (nx,), ``y`` (ny,); arrows from ``u``, ``v``."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        scalar = np.asarray(scalar, dtype=float)
        finite = scalar[np.isfinite(scalar)]
        lo = float(finite.min()) if vmin is None and finite.size else (vmin or 0.0)
        hi = float(finite.max()) if vmax is None and finite.size else (vmax or 1.0)
        self.scalar_range = (lo, hi if hi > lo else lo + 1e-12)
        self.bounds = bounds or Bounds(float(x[0]), float(x[-1]), float(y[0]), float(y[-1]))
        self.label = label
        arrows = None if u is None or v is None else (np.asarray(u), np.asarray(v))
        self._data = (x, y, scalar, *(arrows or ()))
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
        self._data = None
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
    def map_size(self, size: Size | None = None) -> tuple[int, int, int]:
        """Map width and height in cells and the left padding, for widget ``size``."""
        size = size or self.size
        w, h = size.width, max(size.height - 1, 0)
        if self.bounds is None or w <= 0 or h <= 0:
            return 0, 0, 0
        aspect = self.bounds.width / self.bounds.height
        width = min(w, max(1, round(2 * h * aspect)))
        height = min(h, max(1, round(width / (2 * aspect))))
        return width, height, (w - width) // 2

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
        self._overlay_glyphs(glyphs, width, height)
        strips, chars = [], []
        blank = Segment(" " * pad) if pad else None
        for row in range(height):
            segments = [blank] if blank else []
            line = []
            for col in range(width):
                if (col, row) in glyphs:
                    text, style = glyphs[(col, row)]
                    bg = style.bgcolor or _color(avg[row, col])
                    segments.append(Segment(text, Style.combine([Style(bgcolor=bg), style])))
                    line.append(text)
                else:
                    style = Style(color=_color(top[row, col]), bgcolor=_color(bottom[row, col]))
                    segments.append(Segment("▀", style))
                    line.append(" ")
            strips.append(Strip(segments).simplify())
            chars.append("".join(line))
        strips.append(self._legend(total_w))
        self._strips, self._chars = strips, chars
        return strips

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
        for path in self.paths:
            xy = np.asarray(path.xy, dtype=float).reshape(-1, 2)
            if len(xy) > _MAX_VERTICES:  # long tracks: every k-th vertex and the last
                xy = np.vstack([xy[:: len(xy) // _MAX_VERTICES + 1], xy[-1:]])
            style = Style.parse(path.style)
            for k in range(len(xy)):
                seg = xy[k : k + 2]
                n = 1 if len(seg) < 2 else 2 + int(np.hypot(*(seg[1] - seg[0])) * width * 2)
                pts = seg if n == 1 else seg[0] + np.linspace(0, 1, n)[:, None] * (seg[1] - seg[0])
                for px, py in pts:
                    cell = self.cell_of(px, py)
                    if cell is not None:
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

    def _legend(self, total_w: int) -> Strip:
        """`` label lo ▮▮▮ hi  caption``: the ramp shrinks, then the caption goes, to fit."""
        lo, hi = self.scalar_range
        head, tail, caption = f" {self.label} {lo:.3g} ", f" {hi:.3g}", f"  {self.caption}"
        room = total_w - len(head) - len(tail)
        if room - len(caption) < 4:
            caption = ""
        n = max(2, min(12, room - len(caption)))
        ramp = [
            Segment("█", Style(color=_color(c.astype(int))))
            for c in _lut()[np.linspace(0, 255, n).astype(int)]
        ]
        return Strip([Segment(head), *ramp, Segment(tail + caption)]).crop(0, total_w)


def _color(rgb) -> str:
    return f"#{int(rgb[0]):02x}{int(rgb[1]):02x}{int(rgb[2]):02x}"
