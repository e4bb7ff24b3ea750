"""The run report: plots a reader can use, and an HTML page a browser shows with its tables and plots."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import StudyError
from cosim.recorder import load_log
from cosim.report import _limit_values
from cosim.runner import run_study
from cosim.study import load_study

from .conftest import STUDIES

# CI installs Chromium (.ci/run) and sets this, so there the browser test cannot be skipped.
BROWSER_REQUIRED = os.environ.get("COSIM_REQUIRE_BROWSER") == "1"
# After the page and its images load, the probe writes each image's decoded size into the DOM.
PROBE = (
    '<script>window.addEventListener("load", () => { for (const i of document.images) {'
    ' i.setAttribute("data-width", i.naturalWidth); i.setAttribute("data-height", i.naturalHeight); }'
    ' document.body.setAttribute("data-loaded", "yes"); });</script>'
)


class _Dom(HTMLParser):
    """What the browser's DOM holds: tables (rows of cells), images (attributes), headings, the body's marks."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[list[list[str]]] = []
        self.images: list[dict[str, str]] = []
        self.headings: list[str] = []
        self.body: dict[str, str] = {}
        self.pre = 0
        self._cell: list[str] | None = None
        self._heading: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        attrs = {k: v or "" for k, v in attrs}
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "img":
            self.images.append(attrs)
        elif tag in ("h1", "h2"):
            self._heading = []
        elif tag == "body":
            self.body = attrs
        elif tag == "pre":
            self.pre += 1

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag in ("h1", "h2") and self._heading is not None:
            self.headings.append("".join(self._heading).strip())
            self._heading = None

    def handle_data(self, data):
        for sink in (self._cell, self._heading):
            if sink is not None:
                sink.append(data)


def _browser() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if found is None:
        if BROWSER_REQUIRED:
            pytest.fail("no Chromium: .ci/run installs it (apt-get install chromium)")
        pytest.skip("no Chromium on this machine (apt-get install chromium)")
    return found


def _open(browser: str, page: Path, tmp_path: Path) -> tuple[_Dom, Path]:
    """The page as a headless Chromium loads it (its DOM after load, probed), and its screenshot."""
    probed = tmp_path / "probed.html"
    probed.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    common = [browser, "--headless=new", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=10000"]
    dom = subprocess.run([*common, "--dump-dom", probed.as_uri()], capture_output=True, text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    shot = tmp_path / "report.png"
    done = subprocess.run(
        [*common, f"--screenshot={shot}", "--window-size=1200,3000", probed.as_uri()], capture_output=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-2000:]
    parsed = _Dom()
    parsed.feed(dom.stdout)
    return parsed, shot


@pytest.fixture(scope="module")
def msd_html(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("msd_html")
    settings = ["study.duration=3.0", "report.format=html"]
    run = run_study(load_study(STUDIES / "msd_pd.toml", settings), out, progress=False)
    assert run.error is None and run.report_error is None, (run.error, run.report_error)
    return out


def test_the_html_report_is_one_page_a_browser_shows_with_its_tables_and_plots(msd_html, tmp_path):
    """Opened in headless Chromium: the cases, comparisons and audits are HTML tables (not Markdown in
    <pre>), every plot is embedded (no file beside the page is needed) and decodes to an image."""
    page = msd_html / "report.html"
    alone = tmp_path / "alone" / "report.html"  # the page without its plots folder
    alone.parent.mkdir()
    shutil.copy(page, alone)
    dom, shot = _open(_browser(), alone, tmp_path)
    assert dom.body.get("data-loaded") == "yes"
    assert {"Cases", "Comparisons", "Audits", "Signals"} <= set(dom.headings)
    header = {tuple(t[0]): t for t in dom.tables}
    cases = header[("case", "status", "metric", "value")]
    assert {row[0] for row in cases[1:]} == {"p", "pd"}
    audits = next(t for t in dom.tables if t[0][:4] == ["case", "audit", "kind", "result"])
    assert [row[1] for row in audits[1:] if row[1]] == ["plant_energy", "plant_passivity", "force_interface"] * 2
    assert all(row[3] == "pass" for row in audits[1:] if row[3])
    # the versions block and the wiring's Mermaid text only: no table or list is left preformatted
    assert dom.pre == 2 and "flowchart LR" in page.read_text()
    plots = [img for img in dom.images]
    assert len(plots) >= 3 + 6  # the signals and one per audit
    assert all(img["src"].startswith("data:image/svg+xml;base64,") for img in plots)
    assert all(int(img["data-width"]) > 100 and int(img["data-height"]) > 100 for img in plots), plots
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 10_000


def test_plots_on_request_as_png_drawn_by_matplotlib_embedded_in_the_page(tmp_path):
    """``images = "png"``: the same figures through matplotlib, 90 dpi, 8 inches wide."""
    settings = ["study.duration=3.0", "report.format=html", 'report.images="png"']
    run = run_study(load_study(STUDIES / "msd_pd.toml", settings), tmp_path, ["pd"], progress=False)
    assert run.error is None and run.report_error is None, (run.error, run.report_error)
    assert sorted(p.suffix for p in (tmp_path / "plots").iterdir()) == [".png"] * 6
    png = (tmp_path / "plots" / "plant_x.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and int.from_bytes(png[16:20], "big") == 720
    assert "data:image/png;base64," in (tmp_path / "report.html").read_text()


def test_headline_plots_limits_and_labels_are_checked_with_the_study(tmp_path):
    base = (STUDIES / "msd_pd.toml").read_text()
    cases = [
        ('[[report.plots]]\nsignals = ["controller.e", "plant.x - reference.y"]\nlabels = ["one"]\n', "labels"),
        ('[[report.plots]]\nsignals = ["plant.x - reference.y - controller.e"]\n', "the difference of two"),
        ('[[report.plots]]\nsignals = ["plant.xx"]\n', "report.plots\\[0\\].signals: no signal 'plant.xx'"),
        ('limits = { "controller.u" = -3.0 }\n', "positive number"),
        ('limits = { "controller.uu" = 3.0 }\n', 'report.limits."controller.uu": no such signal'),
        ('images = "gif"\n', "report.images: expected one of png, svg, pdf"),
    ]
    for extra, message in cases:
        path = tmp_path / "study.toml"
        text = base.replace("[report]\n", "[report]\n" + extra) if not extra.startswith("[[") else base + "\n" + extra
        path.write_text(text)
        try:  # refused when the study is read, or before its first case runs
            error = run_study(load_study(path), tmp_path / "out", progress=False).exception
        except StudyError as exc:
            error = exc
        assert isinstance(error, StudyError) and re.search(message, str(error)), (extra, error)
        assert not (tmp_path / "out" / "p").exists()  # nothing ran


def test_a_limit_named_by_an_fmu_parameter_reads_what_the_run_set_or_the_fmus_start(tmp_path):
    settings = ["study.duration=1.5", "plant.parameters.torque_limit=[1.0, 2.0, 3.0, 4.0]"]
    run = run_study(load_study(STUDIES / "wam_pd_sine.toml", settings), tmp_path / "set", progress=False)
    assert run.error is None, run.error
    logs = {"default": load_log(run.logs["default"])}
    assert np.array_equal(_limit_values("plant.torque_limit", logs, 4), [1.0, 2.0, 3.0, 4.0])
    run = run_study(load_study(STUDIES / "wam_pd_sine.toml", settings[:1]), tmp_path / "start", progress=False)
    logs = {"default": load_log(run.logs["default"])}
    from fmpy import read_model_description

    variables = read_model_description(logs["default"].metadata["blocks"]["plant"]["fmu"]).modelVariables
    starts = {v.name: float(v.start) for v in variables if v.name.startswith("torque_limit[")}
    expected = [starts[f"torque_limit[{i}]"] for i in range(1, 5)]
    assert np.array_equal(_limit_values("plant.torque_limit", logs, 4), expected)
    assert np.array_equal(_limit_values((2.5,), logs, 4), [2.5] * 4)
