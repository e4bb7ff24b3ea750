"""The reports' figures (cosim.plot): data where the axes say it is, every extreme kept, both renderers alike."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from cosim import plot

SVG = "{http://www.w3.org/2000/svg}"


def _svg(figure: plot.Plot) -> ET.Element:
    return ET.fromstring(plot.to_svg(figure).split("\n", 1)[1])  # past the XML declaration


def _points(d: str) -> list[list[tuple[float, float]]]:
    """An SVG path's segments (each M starts one), as (x, y) pixels."""
    segments = []
    for command, x, y in re.findall(r"([ML])(-?[\d.]+) (-?[\d.]+)", d):
        if command == "M":
            segments.append([])
        segments[-1].append((float(x), float(y)))
    return segments


def _line_paths(root: ET.Element) -> list[ET.Element]:
    frame = ("#000", "#b0b0b0")  # the axes' ticks and grid
    return [p for p in root.iter(f"{SVG}path") if p.get("stroke") not in frame and p.get("fill") == "none"]


def _box(root: ET.Element, index: int = 0) -> tuple[float, float, float, float]:
    rect = list(root.iter(f"{SVG}clipPath"))[index][0]
    return tuple(float(rect.get(k)) for k in ("x", "y", "width", "height"))


def _ticks(root: ET.Element, anchor: str) -> list[tuple[float, float, str]]:
    """Tick labels (x, y, text) of one kind: "middle" the x axis', "end" the y axis'."""
    texts = [t for t in root.iter(f"{SVG}text") if t.get("text-anchor") == anchor]
    return [(float(t.get("x")), float(t.get("y")), t.text) for t in texts]


@pytest.mark.parametrize("seed", range(5))
def test_a_line_is_drawn_where_the_tick_labels_say_its_values_are(seed):
    """Seeded random lines: each drawn point, read back through the labelled ticks of both axes (a
    linear fit of label value against pixel), is the data point within the 0.1 px rounding of both."""
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(-5, 5, 40)) * 10.0 ** rng.integers(-3, 4)
    y = rng.normal(size=40) * 10.0 ** rng.integers(-3, 4) + rng.normal() * 10.0 ** rng.integers(-2, 3)
    root = _svg(plot.Plot("random", [[plot.Axes(lines=[plot.Line(x, y)])]]))
    xt, yt = _ticks(root, "middle"), _ticks(root, "end")
    assert len(xt) >= 3 and len(yt) >= 3
    to_x = np.polyfit([p for p, _, _ in xt], [float(s) for _, _, s in xt], 1)
    to_y = np.polyfit([p for _, p, _ in yt], [float(s) for _, _, s in yt], 1)
    (drawn,) = _points(_line_paths(root)[0].get("d"))
    px, py = np.array(drawn).T
    assert np.allclose(np.polyval(to_x, px), x, atol=abs(to_x[0]) * 0.15)
    assert np.allclose(np.polyval(to_y, py), y, atol=abs(to_y[0]) * 0.15)
    left, top, width, height = _box(root)
    assert left <= px.min() < px.max() <= left + width and top <= py.min() < py.max() <= top + height


def test_a_million_point_series_keeps_its_one_spike_and_is_a_few_points_per_pixel():
    t = np.linspace(0.0, 600.0, 1_000_001)
    y = np.sin(t)
    y[777_777] = 50.0  # one sample in a million
    root = _svg(plot.Plot("", [[plot.Axes(lines=[plot.Line(t, y)])]]))
    (drawn,) = _points(_line_paths(root)[0].get("d"))
    left, top, width, height = _box(root)
    assert len(drawn) <= 4 * width
    spike = min(drawn, key=lambda p: p[1])
    assert spike[1] == pytest.approx(top + height * 0.05 / 1.1, abs=0.6)  # the top of the data, under the margin
    assert spike[0] == pytest.approx(left + width * (0.05 + t[777_777] / 600.0) / 1.1, abs=1.5)


def test_a_log_axis_is_labelled_in_decades_spaced_evenly():
    t = np.linspace(0, 1, 50)
    root = _svg(plot.Plot("", [[plot.Axes(lines=[plot.Line(t, 10.0 ** (-12 + 10 * t))], log=True)]]))
    ticks = _ticks(root, "end")
    powers = [int(text.split("e")[1]) for _, _, text in ticks]
    assert powers == sorted(powers) and powers[-1] - powers[0] >= 6
    spacing = np.diff([y for _, y, _ in ticks]) / np.diff(powers)
    assert np.allclose(spacing, spacing[0], atol=0.15)


def test_a_line_is_broken_where_it_is_not_finite():
    y = np.arange(10.0)
    y[4] = np.nan
    root = _svg(plot.Plot("", [[plot.Axes(lines=[plot.Line(np.arange(10.0), y, series=False)])]]))
    assert [len(s) for s in _points(_line_paths(root)[0].get("d"))] == [4, 5]


def test_equal_axes_draw_a_circle_round():
    a = np.linspace(0, 2 * math.pi, 400)
    circle = plot.Line(3.0 + 2.0 * np.cos(a), -1.0 + 2.0 * np.sin(a), series=False)
    root = _svg(plot.Plot("", [[plot.Axes(lines=[circle], equal=True)]], width=6.0, axis_height=3.0))
    px, py = np.array(_points(_line_paths(root)[0].get("d"))[0]).T
    assert np.ptp(px) == pytest.approx(np.ptp(py), abs=0.2)


def test_the_rows_of_a_column_share_their_time_axis_and_only_the_last_is_labelled():
    first = plot.Axes(lines=[plot.Line(np.array([0.0, 1.0]), np.array([0.0, 1.0]), "a")])
    second = plot.Axes(lines=[plot.Line(np.array([0.0, 4.0]), np.array([5.0, 6.0]))], xlabel="t (s)")
    root = _svg(plot.Plot("two rows", [[first], [second]]))
    (upper,), (lower,) = (_points(p.get("d")) for p in _line_paths(root))
    assert upper[0][0] == lower[0][0] and upper[1][0] < lower[1][0]  # one x scale: 1 s is a quarter of 4 s
    assert (upper[1][0] - upper[0][0]) * 4 == pytest.approx(lower[1][0] - lower[0][0], abs=0.3)
    labels = [t.text for t in root.iter(f"{SVG}text")]
    assert labels.count("t (s)") == 1 and "a" in labels  # the legend's entry


def test_png_and_pdf_draw_the_same_figure_through_matplotlib(tmp_path):
    """The same boxes: the PNG is 8 in at 90 dpi, as the SVG; a PDF is a PDF."""
    t = np.linspace(0, 1, 100)
    upper = plot.Axes(lines=[plot.Line(t, t**2, "x")])
    lower = plot.Axes(
        lines=[plot.Line(t, 1e-3 + t, "y")], levels=[plot.Level(0.5, plot.GREEN, label="bound")], log=True
    )
    figure = plot.Plot("t", [[upper], [lower]])
    figure.save(tmp_path / "f.png")
    figure.save(tmp_path / "f.pdf")
    figure.save(tmp_path / "f.svg")
    png = (tmp_path / "f.png").read_bytes()
    root = ET.parse(tmp_path / "f.svg").getroot()
    assert int.from_bytes(png[16:20], "big") == int(root.get("width")) == 720
    assert int.from_bytes(png[20:24], "big") == int(root.get("height"))
    assert (tmp_path / "f.pdf").read_bytes()[:5] == b"%PDF-"


def test_a_log_axis_within_one_decade_still_has_labelled_ticks_in_place():
    t = np.linspace(0, 1, 50)
    root = _svg(plot.Plot("", [[plot.Axes(lines=[plot.Line(t, 2.0 + 3.0 * t)], log=True)]]))
    ticks = _ticks(root, "end")
    values = np.array([float(text) for _, _, text in ticks])
    assert len(values) >= 3 and np.all(np.diff(values) > 0) and 2.0 <= values[0] and values[-1] <= 5.0
    pixels = np.array([y for _, y, _ in ticks])
    fit = np.polyfit(np.log10(values), pixels, 1)  # the labels sit where the log scale puts them
    assert np.allclose(np.polyval(fit, np.log10(values)), pixels, atol=0.1)
