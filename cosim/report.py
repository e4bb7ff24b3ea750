"""The run report: a Markdown (or HTML) page with tables and PNG plots."""

from __future__ import annotations

import fnmatch
import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from .audits import AuditSpec, EnergyBalanceAudit, InterfaceAudit, PassivityAudit, Verdict, audit_spec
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6))
    drawn = False
    for case, log in logs.items():
        x, y = _element(log, pair[0]), _element(log, pair[1])
        if x is None or y is None:
            continue
        (xu, xf), (yu, yf) = _display(x[1], units), _display(y[1], units)
        ax.plot(xf * x[0], yf * y[0], label=case, linewidth=1)
        ax.set_xlabel(f"{pair[0]} ({xu})")
        ax.set_ylabel(f"{pair[1]} ({yu})")
        drawn = True
    if drawn:
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
        fig.tight_layout()
        fig.savefig(path, dpi=90)
    plt.close(fig)
    return drawn


def _plot(signal: str, logs: dict[str, Log], path: Path, units: dict[str, str] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = [log.layout[signal]["size"] for log in logs.values() if signal in log]
    n = min(max(sizes), MAX_ELEMENTS)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.8 + 1.4 * n), sharex=True, squeeze=False)
    unit = next(log.units[signal] for log in logs.values() if signal in log)
    unit, factor = _display(unit, units or {})
    for case, log in logs.items():
        if signal not in log:
            continue
        values = factor * log[signal].reshape(len(log), -1)
        for i in range(n):
            axes[i, 0].plot(*envelope(log.t, values[:, i]), label=case, linewidth=1)
    for i in range(n):
        axes[i, 0].set_ylabel(f"[{i}] ({unit})" if n > 1 else f"({unit})" if unit else "")
        axes[i, 0].grid(True, alpha=0.3)
    axes[0, 0].set_title(signal)
    axes[0, 0].legend(loc="best", fontsize="small")
    axes[-1, 0].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _audit_plot(case: str, name: str, verdict: Verdict, spec: AuditSpec, log: Log, path: Path) -> None:
    """Energy curves of one audit, the worst window shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .audits import running_integral

    fig, ax = plt.subplots(figsize=(8, 3.2))
    t = log.t
    kind = verdict.kind
    if isinstance(spec, EnergyBalanceAudit):
        E, W, D = (log[s].reshape(len(t), -1)[:, 0] for s in (spec.stored, spec.supplied, spec.dissipated))
        ax.plot(*envelope(t, E - E[0]), label="stored change")
        ax.plot(*envelope(t, W - W[0]), label="supplied")
        ax.plot(*envelope(t, D - D[0]), label="dissipated")
        ax.plot(*envelope(t, (E - E[0]) - (W - W[0]) + (D - D[0])), label="residual", color="k")
    elif isinstance(spec, PassivityAudit):
        detail = verdict.detail
        e, f = (log[detail[k]].reshape(len(t), -1) for k in ("effort", "flow"))
        ax.plot(
            *envelope(t, running_integral(t, float(spec.sign) * np.sum(e * f, axis=1))),
            label="energy supplied to the port",
        )
        ax.axhline(-detail.get("available_J", 0.0), color="r", linestyle="--", label="passivity bound")
    elif isinstance(spec, InterfaceAudit):
        from .audits import interface_energy

        injected, work = interface_energy(log, spec)
        ax.plot(*envelope(t, work), label="work through the hold")
        ax.plot(*envelope(t, injected), label="energy injected by the hold", color="k")
    elif kind == "storage" and "series" in verdict.detail:
        series = verdict.detail["series"]
        ax.plot(series["t"], series["V"], label="V (eq. 5)")
    else:
        plt.close(fig)
        return
    lo, hi = verdict.window
    ax.axvspan(
        lo,
        max(hi, lo + 1e-3 * (t[-1] - t[0])),
        color="r" if not verdict.passed else "orange",
        alpha=0.25,
        label="worst window",
    )
    ax.set_title(f"{case}: {name} ({'pass' if verdict.passed else 'FAIL'})")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("J")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _audit_section(result: StudyResult, logs: dict[str, Log], plots: Path) -> list[str]:
    if not result.audits:
        return []
    lines = [
        "",
        "## Audits",
        "",
        "| case | audit | kind | result | worst | tolerance | window (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    images = []
    for case, verdicts in result.audits.items():
        specs = logs[case].metadata.get("audits", {}) if case in logs else {}
        for name, v in verdicts.items():
            lo, hi = v.window
            lines.append(
                f"| {case} | {name} | {v.kind} | {'pass' if v.passed else '**FAIL**'} | "
                f"{_fmt(v.worst)} | {_fmt(v.tolerance)} | {lo:.4g} to {hi:.4g} |"
            )
            if case in logs and name in specs:
                path = plots / f"audit_{case}_{name}.png"
                _audit_plot(case, name, v, audit_spec(name, specs[name]), logs[case], path)
                if path.exists():
                    images.append(f"![{case} {name}]({path.relative_to(result.out_dir).as_posix()})")
    return lines + [""] + images


def write_report(study: Study, result: StudyResult) -> Path:
    """Write ``report.md`` (or ``report.html``) and its plots into the result's folder."""
    out = result.out_dir
    logs = {case: load_log(folder) for case, folder in result.logs.items()}
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    images = []
    for signal in _signals_to_plot(study, logs):
        path = plots / (signal.replace(".", "_").replace("/", "_") + ".png")
        _plot(signal, logs, path, dict(study.report_units))
        images.append((signal, path.relative_to(out).as_posix()))
    for pair in study.report_paths:
        path = plots / (
            "path_" + "_".join(p.replace(".", "_").replace("[", "").replace("]", "") for p in pair) + ".png"
        )
        if _path_plot(pair, logs, dict(study.report_units), path):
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
    lines += ["", "## Signals", ""] + [f"![{s}]({p})" for s, p in images]
    lines += _audit_section(result, logs, plots)
    lines += ["", "## Versions", "", "```", json.dumps(dict(result.versions), indent=1), "```", ""]
    text = "\n".join(lines)
    if study.report_format == "md":
        path = out / "report.md"
        path.write_text(text)
        return path
    body = "\n".join(
        f"<pre>{html.escape(line)}</pre>"
        if not line.startswith("![")
        else f'<img src="{html.escape(line.split("(", 1)[1][:-1])}">'
        for line in lines
    )
    path = out / "report.html"
    path.write_text(f"<!doctype html><meta charset=utf-8><title>{html.escape(study.name)}</title>\n{body}\n")
    return path
