"""The reports' figures: line plots described once, drawn as SVG by the engine or as PNG/PDF by matplotlib.

A :class:`Plot` is a grid of :class:`Axes` holding lines, shaded bands and
levels, with a title, labels and a legend above each axes. Its layout (every
axes' place, in inches) is computed here, once, for both renderers:

- :meth:`Plot.save` to ``.svg`` writes the SVG itself, with its own ticks.
  No matplotlib is imported: a short run's report is written in milliseconds
  (matplotlib's import and nine figures took about 1.5 s of a 2.3 s run of a
  0.01 s study, ``python -m cosim.bench``), and a sweep's figures no longer
  hold up its end;
- to ``.png`` or ``.pdf`` it draws the same figure through matplotlib.

Lines are thinned to the axes' width in pixels first (each pixel column's
minimum and maximum, :func:`envelope`): a spike is never averaged away.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# matplotlib's default cycle (tab10), so that an SVG and a PNG of a report colour their cases alike
CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")


def colour(index: int) -> str:
    """The index-th colour of the cycle (a case's, a curve's)."""
    return CYCLE[index % len(CYCLE)]


BLACK, RED, GREEN, ORANGE, GREY = "#000000", "#ff0000", "#008000", "#ffa500", "#999999"
DASHES = {"-": None, "--": (3.7, 1.6), ":": (1.0, 1.65), "-.": (6.4, 1.6, 1.0, 1.6)}  # matplotlib's, x width
PX = 90.0  # pixels per inch of an SVG (and the PNGs' dpi)
PT = PX / 72.0  # pixels per point: line widths are in points, as matplotlib's
LEGEND_COLUMNS = 3
LEGEND_ROW, TITLE_ROW = 0.2, 0.22  # inches
FONT = 12.5  # px: 10 pt at 90 dpi, as matplotlib's labels; legends a size smaller


def envelope(t: np.ndarray, y: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """A long series thinned for plotting: each bucket's minimum and maximum, in time order.

    Every extreme of ``y`` stays on the plot (a spike is not averaged away);
    a series of at most ``2 points`` samples is returned as it is.
    """
    n = len(t)
    if n <= 2 * points:
        return t, y
    size = n // points
    whole = (n // size) * size
    tb, yb = t[:whole].reshape(-1, size), y[:whole].reshape(-1, size)
    lo, hi = yb.argmin(axis=1), yb.argmax(axis=1)
    first, second, rows = np.minimum(lo, hi), np.maximum(lo, hi), np.arange(len(tb))
    t_out = np.column_stack([tb[rows, first], tb[rows, second]]).ravel()
    y_out = np.column_stack([yb[rows, first], yb[rows, second]]).ravel()
    return np.concatenate([t_out, t[whole:]]), np.concatenate([y_out, y[whole:]])


@dataclass
class Line:
    """A line through ``(x, y)``; a non-finite point breaks it."""

    x: np.ndarray
    y: np.ndarray
    label: str | None = None
    color: str = CYCLE[0]
    style: str = "-"
    width: float = 1.0
    markers: bool = False
    series: bool = True  # x is time (thinned to each pixel's extremes), else a path (every k-th point)


@dataclass
class Band:
    """A shaded band across the axes, from ``lo`` to ``hi`` of x (``along="x"``) or of y."""

    lo: float
    hi: float
    along: str
    color: str
    alpha: float
    label: str | None = None


@dataclass
class Level:
    """A horizontal line across the axes at ``y``."""

    y: float
    color: str
    style: str = "--"
    width: float = 1.0
    label: str | None = None


@dataclass
class Axes:
    """One axes: what it draws, its labels, a log y scale or equal units on both axes."""

    lines: list[Line] = field(default_factory=list)
    bands: list[Band] = field(default_factory=list)
    levels: list[Level] = field(default_factory=list)
    xlabel: str = ""
    ylabel: str = ""
    title: str = ""
    log: bool = False
    equal: bool = False
    legend: bool = True

    def legend_entries(self) -> list[tuple[str, object]]:
        """(label, the item drawn) in the order matplotlib lists them: lines, then levels, then bands."""
        items = [*self.lines, *self.levels, *self.bands]
        return [(item.label, item) for item in items if item.label] if self.legend else []

    def legend_height(self) -> float:
        """Inches its legend takes above it (rows of up to :data:`LEGEND_COLUMNS` entries)."""
        entries = len(self.legend_entries())
        return LEGEND_ROW * -(-entries // LEGEND_COLUMNS) + 0.05 if entries else 0.0

    def above(self) -> float:
        """Inches its title and legend take above it."""
        return self.legend_height() + (TITLE_ROW if self.title else 0.0)


@dataclass
class Box:
    """An axes' place on the figure, in inches from its top-left corner."""

    left: float
    top: float
    width: float
    height: float


@dataclass
class Plot:
    """A figure: ``grid`` (rows of axes; each column's rows share x), its title and size in inches.

    ``left`` is the margin for each column's y labels.
    """

    title: str
    grid: list[list[Axes]]
    width: float = 8.0
    axis_height: float = 1.3
    left: float = 0.95

    def layout(self) -> tuple[float, list[list[Box]]]:
        """The figure's height and each axes' box: margins fixed in inches, titles and legends above."""
        cols = max(len(row) for row in self.grid)
        above = [max(ax.above() for ax in row) for row in self.grid]
        right, bottom, gap = 0.2, 0.5, 0.15  # gap: between rows, and between a column and the next's labels
        column = (self.width - cols * self.left - right - (cols - 1) * gap) / cols
        top = (0.35 if self.title else 0.1) + above[0]
        y, boxes = top, []
        for r, row in enumerate(self.grid):
            if r:
                y += gap + above[r]
            boxes.append([Box(self.left + c * (column + self.left + gap), y, column, self.axis_height)
                          for c in range(len(row))])  # fmt: skip
            y += self.axis_height
        return y + bottom, boxes

    def save(self, path: Path) -> None:
        """Write the figure: SVG by the engine, any other suffix matplotlib draws (PNG at 90 dpi)."""
        path = Path(path)
        if path.suffix == ".svg":
            path.write_text(to_svg(self))
        else:
            _save_matplotlib(self, path)


# --- axes scales: limits and ticks ---------------------------------------------------------


def _finite(values: list[np.ndarray], log: bool) -> np.ndarray:
    joined = np.concatenate([np.asarray(v, dtype=float).ravel() for v in values]) if values else np.zeros(0)
    joined = joined[np.isfinite(joined)]
    return joined[joined > 0] if log else joined


def _limits(values: np.ndarray, log: bool, margin: float = 0.05) -> tuple[float, float]:
    """The axis' range: the data's with a margin of ``margin`` each side (in decades on a log axis)."""
    if values.size == 0:
        return (1.0, 10.0) if log else (0.0, 1.0)
    lo, hi = float(values.min()), float(values.max())
    if log:
        lo, hi = math.log10(lo), math.log10(hi)
    if hi - lo <= 1e-12 * max(abs(lo), abs(hi), 1e-300):  # a constant: an interval around it
        pad = 0.5 if log else (0.1 * abs(lo) or 1.0)
        lo, hi = lo - pad, hi + pad
    pad = margin * (hi - lo)
    lo, hi = lo - pad, hi + pad
    return (10.0**lo, 10.0**hi) if log else (lo, hi)


def _nice_step(span: float, most: int) -> float:
    """The smallest step of 1, 2, 2.5 or 5 times a power of ten giving at most ``most`` intervals."""
    raw = span / most
    power = 10.0 ** math.floor(math.log10(raw))
    return next(m * power for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * power >= raw * (1 - 1e-9))


def _tick_text(values: list[float], step: float) -> list[str]:
    """Labels as plain numbers with the decimals the step needs; powers of ten beyond 1e5 or below 1e-3."""
    biggest = max(abs(v) for v in values) or 1.0
    if biggest >= 1e5 or biggest < 1e-3:
        digits = max(0, int(math.floor(math.log10(biggest)) - math.floor(math.log10(step))))
        return [f"{v:.{min(digits, 6)}e}" if v else "0" for v in values]
    decimals = max(0, -int(math.floor(math.log10(step) + 1e-9)))
    decimals += round(step / 10.0 ** math.floor(math.log10(step) + 1e-9), 6) == 2.5  # 2.5, 0.25...
    return [f"{v:.{decimals}f}" if abs(v) > step * 1e-9 else f"{0:.{decimals}f}" for v in values]


def ticks(lo: float, hi: float, log: bool, most: int = 6) -> tuple[list[float], list[str]]:
    """Tick positions in ``[lo, hi]`` and their labels: nice numbers, or powers of ten ("1e-10")."""
    if log:
        first, last = math.ceil(math.log10(lo) - 1e-9), math.floor(math.log10(hi) + 1e-9)
        if last < first:  # no power of ten inside: nice numbers, on the log scale
            return ticks(lo, hi, False, most)
        every = max(1, math.ceil((last - first + 1) / most))
        powers = list(range(first, last + 1, every))
        return [10.0**p for p in powers], [f"1e{p:+03d}".replace("+", "") for p in powers]
    step = _nice_step(hi - lo, most)
    values = [k * step for k in range(math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9) + 1)]
    return values, _tick_text(values, step)


def _ranges(ax: Axes) -> tuple[tuple[float, float], tuple[float, float]]:
    """The axes' x and y limits from everything it draws (bands along an axis widen only that one)."""
    xs = [line.x for line in ax.lines] + [np.array([b.lo, b.hi]) for b in ax.bands if b.along == "x"]
    ys = [line.y for line in ax.lines] + [np.array([b.lo, b.hi]) for b in ax.bands if b.along == "y"]
    ys += [np.array([level.y]) for level in ax.levels]
    return _limits(_finite(xs, False), False, 0.05 if ax.lines else 0.0), _limits(_finite(ys, ax.log), ax.log)


def _shared_ranges(plot: Plot, boxes: list[list[Box]]) -> list[list[tuple[tuple, tuple]]]:
    """Each axes' (x, y) limits; the rows of a column share their x, an equal-units axes widens one range."""
    ranges = [[_ranges(ax) for ax in row] for row in plot.grid]
    for c in range(max(len(row) for row in plot.grid)):
        column = [r[c] for r in ranges if c < len(r)]
        lo, hi = min(x[0] for x, _ in column), max(x[1] for x, _ in column)
        for r in ranges:
            if c < len(r):
                r[c] = ((lo, hi), r[c][1])
    for r, row in enumerate(plot.grid):
        for c, ax in enumerate(row):
            if ax.equal:  # one unit is as long on both axes ("datalim": the data's range grows, not the box)
                (x0, x1), (y0, y1) = ranges[r][c]
                box = boxes[r][c]
                per_inch = max((x1 - x0) / box.width, (y1 - y0) / box.height)
                xc, yc = (x0 + x1) / 2, (y0 + y1) / 2
                half_x, half_y = per_inch * box.width / 2, per_inch * box.height / 2
                ranges[r][c] = ((xc - half_x, xc + half_x), (yc - half_y, yc + half_y))
    return ranges


# --- SVG --------------------------------------------------------------------------------------


def _text(x: float, y: float, text: str, size: float = FONT, anchor: str = "start", extra: str = "") -> str:
    return (f'<text x="{x:.1f}" y="{y:.1f}" font-size="{size:g}" text-anchor="{anchor}"{extra}>'
            f"{html.escape(text)}</text>")  # fmt: skip


def _dash(style: str, width: float) -> str:
    pattern = DASHES.get(style)
    return "" if pattern is None else f' stroke-dasharray="{" ".join(f"{p * width * PT:.2f}" for p in pattern)}"'


def _path(xs: np.ndarray, ys: np.ndarray) -> str:
    """An SVG path through the points, broken where one is not finite."""
    good = np.isfinite(xs) & np.isfinite(ys)
    parts, pen = [], False
    for x, y, ok in zip(xs.tolist(), ys.tolist(), good.tolist(), strict=True):
        if ok:
            parts.append(f"{'L' if pen else 'M'}{x:.1f} {y:.1f}")
        pen = ok
    return "".join(parts)


def _thinned(line: Line, pixels: int) -> tuple[np.ndarray, np.ndarray]:
    """A line's points for an axes ``pixels`` wide: a series' extremes per pixel, a path's every k-th point."""
    x, y = np.asarray(line.x, dtype=float), np.asarray(line.y, dtype=float)
    if line.series:
        return envelope(x, y, pixels)
    every = max(1, len(x) // (8 * pixels))
    return x[::every], y[::every]


class _Scale:
    """Data to pixels on one axis."""

    def __init__(self, lo: float, hi: float, start: float, end: float, log: bool) -> None:
        self.log = log
        self.lo, self.hi = (math.log10(lo), math.log10(hi)) if log else (lo, hi)
        self.start, self.end = start, end

    def __call__(self, values):
        v = np.asarray(values, dtype=float)
        if self.log:
            with np.errstate(divide="ignore", invalid="ignore"):
                v = np.where(v > 0, np.log10(np.where(v > 0, v, 1.0)), np.nan)
        return self.start + (v - self.lo) / (self.hi - self.lo) * (self.end - self.start)


def _legend_svg(entries: list[tuple[str, object]], right: float, bottom: float) -> list[str]:
    """Entries in rows of up to three, right-aligned, the last row just above ``bottom`` (px)."""
    out = []
    size = FONT * 0.83
    widths = [30 + 0.58 * size * len(label) for label, _ in entries]
    columns = min(len(entries), LEGEND_COLUMNS)
    column = [max(widths[i::columns]) for i in range(columns)]
    rows = -(-len(entries) // columns)
    for k, (label, item) in enumerate(entries):
        row, col = divmod(k, columns)
        x = right - sum(column[col:]) + 6
        y = bottom - (rows - row - 0.5) * LEGEND_ROW * PX - 2
        if isinstance(item, Band):
            out.append(f'<rect x="{x:.1f}" y="{y - 4:.1f}" width="16" height="8" fill="{item.color}"'
                       f' fill-opacity="{item.alpha:g}"/>')  # fmt: skip
        else:
            width = getattr(item, "width", 1.0)
            out.append(f'<line x1="{x:.1f}" y1="{y:.1f}" x2="{x + 16:.1f}" y2="{y:.1f}" stroke="{item.color}"'
                       f' stroke-width="{width * PT:.2f}"{_dash(item.style, width)}/>')  # fmt: skip
        out.append(_text(x + 21, y, label, size, extra=' dominant-baseline="central"'))
    return out


def _axes_svg(ax: Axes, box: Box, limits: tuple, key: str, bottom_row: bool) -> list[str]:
    """One axes: bands, grid, lines and levels clipped to its box; ticks, labels, title, legend."""
    x0, y0, w, h = box.left * PX, box.top * PX, box.width * PX, box.height * PX
    sx = _Scale(*limits[0], x0, x0 + w, False)
    sy = _Scale(*limits[1], y0 + h, y0, ax.log)
    out = [f'<clipPath id="{key}"><rect x="{x0:.1f}" y="{y0:.1f}" width="{w:.1f}" height="{h:.1f}"/></clipPath>']
    body = []
    for band in ax.bands:
        lo, hi = (sx if band.along == "x" else sy)([band.lo, band.hi])
        rect = (lo, y0, hi - lo, h) if band.along == "x" else (x0, hi, w, lo - hi)
        size = f'width="{max(rect[2], 0.5):.1f}" height="{max(rect[3], 0.5):.1f}"'
        body.append(
            f'<rect x="{rect[0]:.1f}" y="{rect[1]:.1f}" {size} fill="{band.color}" fill-opacity="{band.alpha:g}"/>'
        )
    xt, xl = ticks(*limits[0], False)
    yt, yl = ticks(*limits[1], ax.log)
    grid = [f"M{x:.1f} {y0:.1f}V{y0 + h:.1f}" for x in sx(xt).tolist()]
    grid += [f"M{x0:.1f} {y:.1f}H{x0 + w:.1f}" for y in sy(yt).tolist()]
    body.append(f'<path d="{"".join(grid)}" stroke="#b0b0b0" stroke-opacity="0.3" stroke-width="0.8" fill="none"/>')
    for line in ax.lines:
        xs, ys = _thinned(line, max(int(w), 2))
        px, py = sx(xs), sy(ys)
        body.append(f'<path d="{_path(px, py)}" stroke="{line.color}" stroke-width="{line.width * PT:.2f}" fill="none"'
                    f' stroke-linejoin="round"{_dash(line.style, line.width)}/>')  # fmt: skip
        if line.markers:
            dots = "".join(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="3"/>' for x, y in zip(px, py, strict=True)
                           if math.isfinite(x) and math.isfinite(y))  # fmt: skip
            body.append(f'<g fill="{line.color}">{dots}</g>')
    for level in ax.levels:
        y = float(sy([level.y])[0])
        body.append(f'<line x1="{x0:.1f}" y1="{y:.1f}" x2="{x0 + w:.1f}" y2="{y:.1f}" stroke="{level.color}"'
                    f' stroke-width="{level.width * PT:.2f}"{_dash(level.style, level.width)}/>')  # fmt: skip
    out.append(f'<g clip-path="url(#{key})">{"".join(body)}</g>')
    out.append(f'<rect x="{x0:.1f}" y="{y0:.1f}" width="{w:.1f}" height="{h:.1f}" fill="none" stroke="#000"'
               ' stroke-width="0.8"/>')  # fmt: skip
    marks = [f"M{x:.1f} {y0 + h:.1f}v3.5" for x in sx(xt).tolist()]
    marks += [f"M{x0:.1f} {y:.1f}h-3.5" for y in sy(yt).tolist()]
    out.append(f'<path d="{"".join(marks)}" stroke="#000" stroke-width="0.8"/>')
    small = FONT * 0.95
    if bottom_row:
        below = y0 + h + 5 + small
        out += [_text(x, below, label, small, "middle") for x, label in zip(sx(xt).tolist(), xl, strict=True)]
        if ax.xlabel:
            out.append(_text(x0 + w / 2, y0 + h + 10 + 2.2 * small, ax.xlabel, FONT, "middle"))
    centred = ' dominant-baseline="central"'
    out += [_text(x0 - 6, y, label, small, "end", centred) for y, label in zip(sy(yt).tolist(), yl, strict=True)]
    if ax.ylabel:
        width = max((len(label) for label in yl), default=0) * 0.58 * small
        x = x0 - 12 - width - 0.4 * FONT
        turn = f' transform="rotate(-90 {x:.1f} {y0 + h / 2:.1f})"'
        out.append(_text(x, y0 + h / 2, ax.ylabel, FONT, "middle", turn))
    entries = ax.legend_entries()
    if ax.title:
        out.append(_text(x0, y0 - ax.legend_height() * PX - 5, ax.title, FONT))
    if entries:
        out += _legend_svg(entries, x0 + w, y0)
    return out


def to_svg(plot: Plot) -> str:
    """The figure as a standalone SVG document (sizes in pixels at :data:`PX` per inch)."""
    height, boxes = plot.layout()
    ranges = _shared_ranges(plot, boxes)
    width_px, height_px = plot.width * PX, height * PX
    out = [
        '<?xml version="1.0" encoding="utf-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width_px:.0f}" height="{height_px:.0f}" '
        f'viewBox="0 0 {width_px:.0f} {height_px:.0f}" font-family="DejaVu Sans, Arial, sans-serif">',
        f'<rect width="{width_px:.0f}" height="{height_px:.0f}" fill="#fff"/>',
    ]
    if plot.title:
        out.append(_text(plot.left * PX, 0.08 * PX + FONT, plot.title, FONT))
    for r, row in enumerate(plot.grid):
        for c, ax in enumerate(row):
            out += _axes_svg(ax, boxes[r][c], ranges[r][c], f"a{r}_{c}", r == len(plot.grid) - 1)
    return "\n".join([*out, "</svg>", ""])


# --- matplotlib -------------------------------------------------------------------------------


def _save_matplotlib(plot: Plot, path: Path, dpi: float = PX) -> None:
    """The same figure through matplotlib: the same boxes, limits and legends (no pyplot, no layout pass)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FixedFormatter, FixedLocator, NullLocator

    height, boxes = plot.layout()
    ranges = _shared_ranges(plot, boxes)
    fig = Figure(figsize=(plot.width, height))
    if plot.title:
        fig.text(plot.left / plot.width, 1 - 0.08 / height, plot.title, ha="left", va="top", fontsize="medium")
    for r, row in enumerate(plot.grid):
        for c, ax in enumerate(row):
            box = boxes[r][c]
            rect = (box.left / plot.width, 1 - (box.top + box.height) / height, box.width / plot.width,
                    box.height / height)  # fmt: skip
            mpl = fig.add_axes(rect)
            for band in ax.bands:
                span = mpl.axvspan if band.along == "x" else mpl.axhspan
                span(band.lo, band.hi, color=band.color, alpha=band.alpha, label=band.label, linewidth=0)
            for line in ax.lines:
                mpl.plot(line.x, line.y, color=line.color, linestyle=line.style, linewidth=line.width,
                         marker="o" if line.markers else None, label=line.label)  # fmt: skip
            for level in ax.levels:
                mpl.axhline(level.y, color=level.color, linestyle=level.style, linewidth=level.width,
                            label=level.label)  # fmt: skip
            if ax.log:
                mpl.set_yscale("log")
                mpl.yaxis.set_minor_locator(NullLocator())
            (x0, x1), (y0, y1) = ranges[r][c]
            mpl.set_xlim(x0, x1)
            mpl.set_ylim(y0, y1)
            # the SVG's ticks: plain labels (matplotlib's log labels are mathtext, 0.5 s to set up)
            for axis, (lo, hi), log in ((mpl.xaxis, (x0, x1), False), (mpl.yaxis, (y0, y1), ax.log)):
                where, labels = ticks(lo, hi, log)
                axis.set_major_locator(FixedLocator(where))
                axis.set_major_formatter(FixedFormatter(labels))
            if r < len(plot.grid) - 1:
                mpl.tick_params(labelbottom=False)
            else:
                mpl.set_xlabel(ax.xlabel)
            mpl.set_ylabel(ax.ylabel)
            mpl.grid(True, alpha=0.3)
            entries = ax.legend_entries()
            if ax.title:
                above = box.top - ax.legend_height() - 0.05
                fig.text(rect[0], 1 - above / height, ax.title, ha="left", va="bottom")
            if entries:
                handles, labels = mpl.get_legend_handles_labels()
                mpl.legend(handles, labels, loc="lower right", bbox_to_anchor=(1.0, 1.0),
                           ncol=min(len(handles), LEGEND_COLUMNS), fontsize="small", frameon=False,
                           borderaxespad=0.1)  # fmt: skip
    fig.savefig(path, dpi=dpi)
