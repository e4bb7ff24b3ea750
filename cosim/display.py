"""How a log, a study and a run's result show in a notebook (``_repr_html_``): small HTML tables."""

from __future__ import annotations

import html
from typing import Any


def _table(head: list[str], rows: list[list[Any]]) -> str:
    cells = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_text(c))}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{cells}</tr></thead><tbody>{body}</tbody></table>"


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_text(v) for v in value) + "]"
    return "" if value is None else str(value)


def log_html(log) -> str:
    """A log: its rows and time span, then each signal's size, unit and type."""
    span = f"{len(log)} rows, t = {log.t[0]:.6g} .. {log.t[-1]:.6g} s" if len(log) else "no rows"
    rows = [[name, info.get("size", 1), info.get("unit", ""), info.get("kind", "Float64")]
            for name, info in log.layout.items()]  # fmt: skip
    case = log.metadata.get("case")
    title = f"log of case {html.escape(str(case))}" if case else "log"
    return (
        f"<div><strong>{title}</strong>: {html.escape(span)}"
        + _table(["signal", "size", "unit", "type"], rows)
        + "</div>"
    )


def study_html(study) -> str:
    """A study: its name and description, each case's run and blocks, its comparisons."""
    rows = [
        [case.name, case.duration, case.step, ", ".join(f"{b.name} ({b.type})" for b in case.blocks),
         len(case.metrics), ", ".join(case.audits)]
        for case in study.cases
    ]  # fmt: skip
    parts = [
        f"<div><strong>study {html.escape(study.name)}</strong> ({html.escape(str(study.path))})",
        f"<p>{html.escape(study.description)}</p>" if study.description else "",
        _table(["case", "duration (s)", "step (s)", "blocks", "metrics", "audits"], rows),
    ]
    if study.comparisons:
        parts.append(_table(["comparison", "definition"], [
            [c.name, f"{'.'.join(c.left)} {c.op} {'.'.join(c.right)}"] for c in study.comparisons]))  # fmt: skip
    return "".join(parts) + "</div>"


def result_html(result) -> str:
    """A run's result: its status, each case's metrics, the comparisons and the audits' verdicts."""
    metric_rows = [[name, case.status, metric, value] for name, case in result.cases.items()
                   for metric, value in (case.metrics or {"": None}).items()]  # fmt: skip
    parts = [
        f"<div><strong>result of {html.escape(result.study)}</strong>: {html.escape(result.status)}"
        + (f" ({html.escape(result.error)})" if result.error else "")
        + f", {result.sim_time_s:.6g} s simulated in {result.wall_time_s:.3g} s, in {html.escape(str(result.out_dir))}",
        _table(["case", "status", "metric", "value"], metric_rows),
    ]
    if result.comparisons:
        parts.append(_table(["comparison", "value"], [[k, v] for k, v in result.comparisons.items()]))
    audits = [[case, name, v.result, v.value, v.bound] for case, verdicts in result.audits.items()
              for name, v in verdicts.items()]  # fmt: skip
    if audits:
        parts.append(_table(["case", "audit", "result", "value (J)", "bound (J)"], audits))
    return "".join(parts) + "</div>"
