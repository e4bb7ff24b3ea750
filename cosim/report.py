"""The run report: a Markdown (or HTML) page with tables and PNG plots."""

from __future__ import annotations

import base64
import fnmatch
import html
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from . import plot
from .audits import AuditSpec, EnergyBalanceAudit, InterfaceAudit, PassivityAudit, Verdict, audit_spec
from .monitors import monitored_signal
from .recorder import Log, load_log
from .results import StudyResult
from .study import Study
from .units import conversion

MAX_PLOTS = 12
MAX_ELEMENTS = 8
# Angles are radians inside and degrees in plots (the project's convention: SI units in signals).
_DEGREES = {
    "rad": ("deg", 180.0 / 3.141592653589793),
    "rad/s": ("deg/s", 180.0 / 3.141592653589793),
    "rad/s2": ("deg/s2", 180.0 / 3.141592653589793),
}


# A plot is at most about 720 pixels wide: more points than this per line only cost drawing time.
MAX_LINE_POINTS = 2000


def envelope(t: np.ndarray, y: np.ndarray, points: int = MAX_LINE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """A long series thinned for plotting (:func:`cosim.plot.envelope`, at most ``2 points`` samples)."""
    return plot.envelope(t, y, points)


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return "n/a" if value is None else str(value)


def _signals_to_plot(study: Study, logs: dict[str, Log]) -> list[str]:
    recorded = list(
        dict.fromkeys(
            s for log in logs.values() for s in log.signals if log.layout[s].get("kind") != "String"
        )  # text is in the log, not in a plot
    )
    patterns = [p for c in study.cases for p in c.report_signals] or ["plant.*"]
    chosen = [s for s in recorded if any(fnmatch.fnmatchcase(s, p) for p in patterns)]
    return (chosen or recorded)[:MAX_PLOTS]


def _display(unit: str, units: dict[str, str]) -> tuple[str, float]:
    """The unit a signal is plotted in and the factor to it: radians in degrees unless told."""
    if unit in units:
        return units[unit], conversion(unit, units[unit])[0]  # checked to convert when the study was read
    return _DEGREES.get(unit, (unit, 1.0))


def _element(log: Log, ref: str) -> tuple[np.ndarray, str] | None:
    """``"block.port[i]"`` (or a scalar signal) from a log, with its unit; None if not recorded."""
    name, _, index = ref.partition("[")
    if name not in log:
        return None
    values = log[name].reshape(len(log), -1)
    return values[:, int(index.rstrip("]")) if index else 0], log.units[name]


def _path_plot(pair: tuple[str, str], logs: dict[str, Log], units: dict[str, str], path: Path) -> bool:
    """One element against another, every case on the same axes (e.g. a tip path in a plane)."""
    cases = [c for c, log in logs.items() if _element(log, pair[0]) is not None and _element(log, pair[1]) is not None]
    if not cases:
        return False
    ax = plot.Axes(equal=True)
    for c, case in enumerate(cases):
        x, y = _element(logs[case], pair[0]), _element(logs[case], pair[1])
        (xu, xf), (yu, yf) = _display(x[1], units), _display(y[1], units)
        ax.lines.append(plot.Line(xf * x[0], yf * y[0], case, plot.colour(c), series=False))
        ax.xlabel, ax.ylabel = f"{pair[0]} ({xu})", f"{pair[1]} ({yu})"
    plot.Plot(f"{pair[1]} against {pair[0]}", [[ax]], width=6.0, axis_height=5.0).save(path)
    return True


def _series(log: Log, signal: str) -> tuple[list[tuple[np.ndarray, np.ndarray]], str] | None:
    """A signal (``"a.x"``) or a difference of two (``"a.x - b.y"``) from a log, each element thinned
    for plotting (:func:`envelope`) as soon as it is read, so a long log's figures hold a few thousand
    points per line, not its rows; with its unit."""
    parts = [part.strip() for part in signal.split(" - ")]
    if any(part not in log or log.layout[part].get("kind") == "String" for part in parts):
        return None
    values = log[parts[0]].reshape(len(log), -1)
    if len(parts) == 2:
        values = values - log[parts[1]].reshape(len(log), -1)
    return [envelope(log.t, values[:, i]) for i in range(min(values.shape[1], MAX_ELEMENTS))], log.units[parts[0]]


def _limit_values(limit: tuple[float, ...] | str, logs: dict[str, Log], n: int) -> np.ndarray | None:
    """The +-limit per element: numbers as given, a value a block records in its metadata, or an FMU
    block's parameter as the run set it (its settings in the log's metadata, else the FMU's start value)."""
    if not isinstance(limit, str):
        values = np.asarray(limit, dtype=float)
        return np.resize(values, n) if values.size in (1, n) else None
    block, _, name = limit.partition(".")
    meta = next((log.metadata.get("blocks", {}).get(block) for log in logs.values()), None)
    if meta and isinstance(meta.get(name), list | int | float) and not isinstance(meta.get(name), bool):
        values = np.asarray(meta[name], dtype=float)  # a block that records it (a P.D.'s torque_limit)
        return np.resize(values, n) if values.size in (1, n) else None
    if not meta or "fmu" not in meta:
        return None
    from fmpy import read_model_description

    # the run opened (and validated) this FMU: its schemas need not load again
    starts = {v.name: v.start for v in read_model_description(meta["fmu"], validate=False).modelVariables}
    settings = meta.get("settings", {})
    out = []
    for i in range(n):
        key = f"{name}[{i + 1}]" if f"{name}[{i + 1}]" in starts or f"{name}[{i + 1}]" in settings else name
        value = settings.get(key, starts.get(key))
        if value is None:
            return None
        out.append(float(value))
    return np.asarray(out)


def _draw(
    title: str,
    lines: list[tuple[str, str]],
    logs: dict[str, Log],
    path: Path,
    units: dict[str, str],
    limit: tuple[float, ...] | str | None = None,
) -> bool:
    """Signals (``(signal, label)``) on shared axes, one row per element (1-based), every case its colour,
    every signal its line style, the +-limit dashed; False when no case recorded any of them."""
    found = {(case, signal): _series(log, signal) for case, log in logs.items() for signal, _ in lines}
    sizes = [len(v[0]) for v in found.values() if v is not None]
    if not sizes:
        return False
    n = min(max(sizes), MAX_ELEMENTS)
    bounds = None if limit is None else _limit_values(limit, logs, n)
    unit = next(v[1] for v in found.values() if v is not None)
    shown, factor = _display(unit, units)
    rows = [plot.Axes(ylabel=f"[{i + 1}] ({shown})" if n > 1 else f"({shown})" if shown else "") for i in range(n)]
    styles = ("-", "--", ":", "-.")
    for c, case in enumerate(logs):
        for s, (signal, label) in enumerate(lines):
            series = found[(case, signal)]
            if series is None:
                continue
            name = f"{case}: {label}" if len(lines) > 1 else f"case {case}"
            for i, (t, values) in enumerate(series[0][:n]):
                style = styles[s % len(styles)]
                rows[i].lines.append(plot.Line(t, factor * values, name if i == 0 else None, plot.colour(c), style))
    if bounds is not None:
        for i, ax in enumerate(rows):
            for sign in (1.0, -1.0):
                label = "limit" if i == 0 and sign > 0 else None
                ax.levels.append(plot.Level(sign * factor * bounds[i], plot.RED, "--", 0.8, label))
    rows[-1].xlabel = "t (s)"
    plot.Plot(title, [[ax] for ax in rows]).save(path)
    return True


def _audit_curves(name: str, verdict: Verdict, spec: AuditSpec, log: Log) -> tuple[list, list] | None:
    """The energies an audit weighs (upper axes) and the audited value along the run (lower axes).

    Each signal is read when it is drawn, one at a time: read together they held every column of
    every vector signal at once (13 MB more at 60 s).
    """
    t = log.t

    def change(signal: str | None) -> np.ndarray | None:
        if signal is None or signal not in log:
            return None
        x = log[signal].reshape(len(log), -1)[:, 0]
        return x - x[0]

    def monitor(port: str) -> np.ndarray | None:
        signal = monitored_signal(name, port)
        return log[signal].reshape(len(log), -1)[:, 0] if signal in log else None

    if isinstance(spec, EnergyBalanceAudit):
        upper = [
            (change(spec.stored), "stored change"),
            (change(spec.supplied), "supplied"),
            (change(spec.dissipated), "dissipated"),
        ]
        lower = [(monitor("residual"), "|residual E - W + D| (J)")]
    elif isinstance(spec, PassivityAudit):
        dissipation = monitor("dissipation")
        parts = [change(signal) for signal in spec.storages()]
        storage = None if not parts or any(p is None for p in parts) else sum(parts)
        upper = [(monitor("supplied"), "energy into the port"), (storage, "storage change")]
        upper.append((dissipation, "implied dissipation"))
        fall = None if dissipation is None else np.maximum.accumulate(dissipation) - dissipation
        lower = [(fall, "fall of the implied dissipation (J)")]
    elif isinstance(spec, InterfaceAudit):
        injected, first = monitor("injected"), monitor("first_order")
        upper = [(monitor("received"), "work through the hold"), (injected, "energy the hold injected")]
        departure = None if injected is None or first is None else np.abs(injected - first)
        lower = [(departure, "|injected - first-order term| (J)")]
    elif verdict.kind == "storage" and "series" in verdict.detail:
        series = verdict.detail["series"]
        V, ts = np.asarray(series["V"]), np.asarray(series["t"])
        # V's change and the balance's terms that make it up (controllers.audits), on the upper axes
        terms = [(ts, np.asarray(y), f"{k} (integral)") for k, y in series.items() if k not in ("t", "V", "residual")]
        lower = [(ts, np.asarray(series["residual"]), "|balance residual| (J)")] if "residual" in series else []
        return [(ts, V - V[0], "V - V(0) (eq. 5)"), *terms], lower
    else:
        return None
    return [(t, y, label) for y, label in upper if y is not None], [
        (t, y, label) for y, label in lower if y is not None
    ]


def _audit_plot(case: str, name: str, verdict: Verdict, spec: AuditSpec, log: Log, path: Path) -> bool:
    """An audit's energies, and below, on its own scale, the audited value with its bound and worst window."""
    curves = _audit_curves(name, verdict, spec, log)
    if curves is None or not curves[1]:
        return False
    rise = verdict.detail.get("largest_rise_window")
    top = plot.Axes(ylabel="J")
    bottom = plot.Axes(ylabel="J", xlabel="t (s)", log=True)
    top.lines = [plot.Line(t, y, label, plot.colour(i), width=1.5) for i, (t, y, label) in enumerate(curves[0])]
    if rise is not None and verdict.detail.get("largest_rise_J", 0.0) > 0:
        label = f"largest rise of V, {verdict.detail['largest_rise_J']:.3g} J"
        top.bands.append(plot.Band(*rise, "x", plot.GREY, 0.3, label))
    # The audited value on a log scale of its own, under its bound: a residual of 1e-7 J is seen
    # against a 6e-4 J bound, not lost on the energies' 600 J axis.
    bound = verdict.bound
    floor = max(bound, 1e-300) * 1e-9
    bottom.lines = [
        plot.Line(t, np.maximum(np.abs(y), floor), label, plot.BLACK, width=1.5) for t, y, label in curves[1]
    ]
    bottom.bands.append(plot.Band(floor, bound, "y", plot.GREEN, 0.12))
    bottom.levels.append(plot.Level(bound, plot.GREEN, "--", 1.0, f"bound {bound:.3g} J"))
    lo, hi = verdict.window
    if verdict.value > 0:
        width = max(hi - lo, 2e-3 * (log.t[-1] - log.t[0]))  # a single instant still shows
        centre = 0.5 * (lo + hi)
        colour = plot.ORANGE if verdict.passed else plot.RED
        bottom.bands.append(plot.Band(centre - width / 2, centre + width / 2, "x", colour, 0.3, "worst window"))
    plot.Plot(f"{case}: {name}: {verdict.result}", [[top], [bottom]], axis_height=1.9).save(path)
    return True


def _audit_section(result: StudyResult, logs: dict[str, Log], plots: Path, suffix: str = ".png") -> list[str]:
    if not result.audits:
        return []
    lines = [
        "",
        "## Audits",
        "",
        "Each audit passes when its value is within its bound (tolerance x scale), all in J.",
        "",
        "| case | audit | kind | result | value (J) | bound (J) | tolerance x scale | window (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    images = []
    for case, verdicts in result.audits.items():
        specs = logs[case].metadata.get("audits", {}) if case in logs else {}
        for name, v in verdicts.items():
            lo, hi = v.window
            result_text = v.result if v.ok else f"**{v.result}**"
            for i, check in enumerate(v.checks):
                lines.append(
                    f"| {case if i == 0 else ''} | {name if i == 0 else ''} | {v.kind if i == 0 else ''} | "
                    f"{result_text if i == 0 else ''} | {check.value:.4g} | {check.bound:.4g} | "
                    f"{check.tolerance:.3g} x {check.scale:.4g} {check.what} | {lo:.4g} to {hi:.4g} |"
                )
            if v.expect == "fail":
                lines.append(f"| | | | | | | expected to fail: {v.reason} | |")
            if case in logs and name in specs:
                path = plots / f"audit_{case}_{name}{suffix}"
                if _audit_plot(case, name, v, audit_spec(name, specs[name]), logs[case], path):
                    images.append(image_link(f"{case} {name}", path.relative_to(result.out_dir).as_posix()))
    return lines + [""] + images


def _wiring_section(logs: dict[str, Log]) -> list[str]:
    """The first case's diagram as a Mermaid flowchart (cosim.wiring), from what its log recorded."""
    from .wiring import mermaid

    for log in logs.values():
        wires, blocks = log.metadata.get("wires"), log.metadata.get("blocks", {})
        if wires:
            return ["", "## Wiring", "", "```mermaid", mermaid(wires, blocks), "```"]
    return []


def _file_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]+", "_", text).strip("_")


def image_link(alt: str, relative: str) -> str:
    """The Markdown of a plot: an image, or a link for a PDF (which a page does not show inline)."""
    return f"[{alt} (PDF)]({relative})" if relative.endswith(".pdf") else f"![{alt}]({relative})"


def write_report(study: Study, result: StudyResult) -> Path:
    """Write ``report.md`` (or a self-contained ``report.html``) and its plots into the result's folder."""
    out = result.out_dir
    logs = {case: load_log(folder) for case, folder in result.logs.items()}
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    suffix = f".{study.report_images}"
    units = dict(study.report_units)
    images = []
    for headline in study.report_plots:
        path = plots / ("plot_" + _file_name(headline.title) + suffix)
        if _draw(headline.title, list(zip(headline.signals, headline.labels, strict=True)), logs, path, units):
            images.append((f"{headline.title} ({', '.join(headline.signals)})", path.relative_to(out).as_posix()))
    for signal in _signals_to_plot(study, logs):
        path = plots / (_file_name(signal) + suffix)
        title = f"signal {signal}"
        if _draw(title, [(signal, signal)], logs, path, units, study.report_limits.get(signal)):
            images.append((signal, path.relative_to(out).as_posix()))
    for pair in study.report_paths:
        path = plots / ("path_" + "_".join(_file_name(p) for p in pair) + suffix)
        if _path_plot(pair, logs, units, path):
            images.append((f"{pair[1]} against {pair[0]}", path.relative_to(out).as_posix()))
    lines = [
        f"# {study.name}",
        "",
        study.description,
        "",
        f"- status: **{result.status}**" + (f": {result.error}" if result.error else ""),
        f"- study file: `{study.path}`",
        f"- simulated {result.sim_time_s:.6g} s in {result.wall_time_s:.3g} s of wall time",
        "",
    ]
    lines += ["## Cases", "", "| case | status | metric | value |", "|---|---|---|---|"]
    for name, case in result.cases.items():
        metrics = case.metrics or {"": None}
        for metric, value in metrics.items():
            lines.append(f"| {name} | {case.status} | {metric} | {_fmt(value)} |")
    ended = [(name, case) for name, case in result.cases.items() if case.ended_by is not None]
    if ended:
        lines.append("")
        lines += [f"- case {name} ended at t = {case.stopped_at_s:g} s: {case.ended_by}" for name, case in ended]
    if result.comparisons:
        lines += ["", "## Comparisons", "", "| comparison | definition | value |", "|---|---|---|"]
        for comp in study.comparisons:
            definition = f"{'.'.join(comp.left)} {comp.op} {'.'.join(comp.right)}"
            lines.append(f"| {comp.name} | {definition} | {_fmt(result.comparisons.get(comp.name))} |")
    lines += _wiring_section(logs)
    lines += ["", "## Signals", ""] + [image_link(s, p) for s, p in images]
    lines += _audit_section(result, logs, plots, suffix)
    lines += ["", "## Versions", "", "```", json.dumps(dict(result.versions), indent=1), "```", ""]
    if study.report_format == "md":
        path = out / "report.md"
        path.write_text("\n".join(lines))
        return path
    path = out / "report.html"
    path.write_text(markdown_to_html(lines, study.name, out))
    return path


# --- the HTML report: the Markdown above, as one self-contained page -------------

_STYLE = """body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0}th,td{border:1px solid #bbb;padding:.25em .6em;text-align:left}
th{background:#eee}td{font-variant-numeric:tabular-nums}figure{margin:1em 0}img{max-width:100%}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto}code{background:#f3f3f3}"""


def _inline(text: str) -> str:
    """``code`` and **bold** of one Markdown line, the rest escaped."""
    out = []
    for i, piece in enumerate(text.split("`")):
        if i % 2:
            out.append(f"<code>{html.escape(piece)}</code>")
        else:
            out.append(re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", html.escape(piece)))
    return "".join(out)


def _embedded(relative: str, out: Path) -> str:
    """A plot as a data URL, so that the page is one file."""
    data = (out / relative).read_bytes()
    kind = {"png": "image/png", "svg": "image/svg+xml"}.get(relative.rsplit(".", 1)[-1], "application/pdf")
    return f"data:{kind};base64,{base64.b64encode(data).decode('ascii')}"


def _table(rows: list[str]) -> str:
    cells = [[c.strip() for c in row.strip().strip("|").split("|")] for row in rows if not row.startswith("|---")]
    head = "".join(f"<th>{_inline(c)}</th>" for c in cells[0])
    body = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>" for row in cells[1:])
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def markdown_to_html(lines: list[str], title: str, out: Path) -> str:
    """The report's Markdown (headings, tables, lists, code blocks, images, paragraphs) as one HTML page,
    its plots embedded."""
    parts: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        image = re.fullmatch(r"!\[(.*)\]\((.+)\)", line)
        link = re.fullmatch(r"\[(.*)\]\((.+\.pdf)\)", line)
        if line.startswith("```"):
            end = lines.index("```", i + 1)
            kind = ' class="mermaid"' if line == "```mermaid" else ""  # drawn where a page loads Mermaid
            parts.append(f"<pre{kind}>" + html.escape("\n".join(lines[i + 1 : end])) + "</pre>")
            i = end
        elif line.startswith("|"):
            end = i
            while end < len(lines) and lines[end].startswith("|"):
                end += 1
            parts.append(_table(lines[i:end]))
            i = end - 1
        elif line.startswith("- "):
            end = i
            while end < len(lines) and lines[end].startswith("- "):
                end += 1
            parts.append("<ul>" + "".join(f"<li>{_inline(x[2:])}</li>" for x in lines[i:end]) + "</ul>")
            i = end - 1
        elif line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            parts.append(f"<h{level}>{_inline(line[level:].strip())}</h{level}>")
        elif image:
            alt, src = image.groups()
            parts.append(
                f'<figure><img src="{_embedded(src, out)}" alt="{html.escape(alt)}">'
                f"<figcaption>{html.escape(alt)}</figcaption></figure>"
            )
        elif link:
            parts.append(f'<p><a href="{html.escape(link.group(2))}">{html.escape(link.group(1))}</a></p>')
        elif line.strip():
            parts.append(f"<p>{_inline(line)}</p>")
        i += 1
    body = "\n".join(parts)
    return (
        f'<!doctype html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{_STYLE}</style></head>\n<body>\n{body}\n</body></html>\n"
    )
