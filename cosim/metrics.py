"""Metrics: pure functions of a recorded log, and comparisons across cases."""

from __future__ import annotations

import numpy as np

from .errors import StudyError
from .recorder import Log
from .study import Comparison, MetricSpec

_REDUCERS = {
    "rms": lambda x: np.sqrt(np.mean(x * x, axis=0)),
    "max_abs": lambda x: np.max(np.abs(x), axis=0),
    "mean": lambda x: np.mean(x, axis=0),
    "final": lambda x: x[-1],
    "change": lambda x: x[-1] - x[0],
    "min": lambda x: np.min(x, axis=0),
    "max": lambda x: np.max(x, axis=0),
}


def _plain(value: np.ndarray) -> float | list:
    """A float, or (nested) lists of floats: per element, and per window of an ``every`` metric."""
    value = np.asarray(value, dtype=float)
    return float(value) if value.ndim == 0 else value.tolist()


def compute_metric(spec: MetricSpec, log: Log) -> float | list[float]:
    """Evaluate one metric on a log.

    The metric is of ``signal + sum(plus) - sum(minus)`` over the rows with
    ``start <= t <= stop``, times ``scale``; a vector signal gives one value
    per element, or one value of its Euclidean norm per row with ``norm``.
    With ``every``, the window from ``start`` is cut into windows of that
    length (a last partial window is dropped) and the result is a list, one
    value per window, e.g. per lap of a cyclic task. ``fraction`` is the
    share of rows above ``above`` (from the first such row with
    ``from_first``: e.g. contact kept after first touch). ``elements``
    keeps only those elements of a vector signal (before ``norm``).
    ``steady_distance`` is the longest distance covered, in one stretch of
    consecutive rows, with the speed (the signal: use ``norm`` for a
    velocity vector) within ``band`` of ``target`` (e.g. a box pushed at
    0.75 m/s, +-10 %).

    Raises
    ------
    StudyError
        If a signal was not recorded, the sizes differ or the window is empty.
    """
    for name in (spec.signal, *spec.plus, *spec.minus):
        if name not in log:
            raise StudyError(f"metrics.{spec.name}: signal '{name}' was not recorded")
    x = log[spec.signal].copy()
    for sign, names in ((1.0, spec.plus), (-1.0, spec.minus)):
        for name in names:
            other = log[name]
            if other.shape != x.shape:
                raise StudyError(f"metrics.{spec.name}: '{spec.signal}' and '{name}' differ in size")
            x += sign * other
    mask = np.ones(len(log), dtype=bool)
    if spec.start is not None:
        mask &= log.t >= spec.start - 1e-12
    if spec.stop is not None:
        mask &= log.t <= spec.stop + 1e-12
    if not mask.any():
        raise StudyError(f"metrics.{spec.name}: no recorded rows between start and stop")
    if spec.elements is not None:
        x = _elements(spec, x)
    if spec.norm:
        x = np.linalg.norm(x.reshape(len(x), -1), axis=1)
    if spec.kind == "fraction":
        return _fraction(spec, x, mask)
    if spec.kind == "steady_distance":
        return _steady_distance(spec, log.t[mask], x[mask])
    if spec.every is None:
        return _plain(spec.scale * _REDUCERS[spec.kind](x[mask]))
    return _windows(spec, log.t, x, mask)


def check_metric_window(spec: MetricSpec, start_time: float, t_end: float) -> None:
    """The metric's window against the run's, before anything runs.

    Raises
    ------
    StudyError
        If ``start`` is after the run ends, ``stop`` before it starts, ``start`` after ``stop``, or an
        ``every`` metric's window holds no whole window of that length.
    """
    first = start_time if spec.start is None else max(spec.start, start_time)
    last = t_end if spec.stop is None else min(spec.stop, t_end)
    if spec.start is not None and spec.start > t_end:
        raise StudyError(f"metrics.{spec.name}.start: {spec.start} s is after the end of the run ({t_end} s)")
    if spec.stop is not None and spec.stop < start_time:
        raise StudyError(f"metrics.{spec.name}.stop: {spec.stop:g} s is before the run starts ({start_time:g} s)")
    if last < first:
        raise StudyError(f"metrics.{spec.name}: start {first:g} s is after stop {last:g} s: no rows to measure")
    if spec.every is not None and (last - first) / spec.every + 1e-9 < 1:
        raise StudyError(
            f"metrics.{spec.name}.every: the window from {first:g} s to {last:g} s is shorter than "
            f"every = {spec.every:g} s"
        )


def _fraction(spec: MetricSpec, x: np.ndarray, mask: np.ndarray) -> float | list[float]:
    """Share of rows (per element) with ``x > above``; with ``from_first``, from the first such row on."""
    above = x[mask] > spec.above
    if not spec.from_first:
        return _plain(np.mean(above, axis=0))
    flat = above.reshape(len(above), -1)
    out = []
    for column in flat.T:
        hits = np.flatnonzero(column)
        out.append(float(np.mean(column[hits[0] :])) if hits.size else 0.0)
    return out[0] if x.ndim == 1 else out


def _elements(spec: MetricSpec, x: np.ndarray) -> np.ndarray:
    """The ``elements`` of a vector signal's rows (a 1-d result for one element)."""
    width = 1 if x.ndim == 1 else int(np.prod(x.shape[1:]))
    if max(spec.elements) >= width:
        raise StudyError(
            f"metrics.{spec.name}.elements: '{spec.signal}' has {width} element(s), asked for {max(spec.elements)}"
        )
    flat = x.reshape(len(x), width)[:, list(spec.elements)]
    return flat[:, 0] if len(spec.elements) == 1 else flat


def _steady_distance(spec: MetricSpec, t: np.ndarray, speed: np.ndarray) -> float:
    """The longest distance (trapezoidal rule) over consecutive rows with ``|speed - target| <= band target``."""
    if speed.ndim != 1:
        raise StudyError(f"metrics.{spec.name}: steady_distance needs a scalar speed (use norm or one element)")
    steady = np.abs(speed - spec.target) <= spec.band * spec.target
    both = steady[1:] & steady[:-1]  # an interval counts when it starts and ends in the band
    step = 0.5 * (speed[1:] + speed[:-1]) * np.diff(t) * both
    best = run = 0.0
    for covered, inside in zip(step, both, strict=True):
        run = run + covered if inside else 0.0
        best = max(best, run)
    return spec.scale * best


def _windows(spec: MetricSpec, t: np.ndarray, x: np.ndarray, mask: np.ndarray) -> list:
    """The metric over consecutive windows of ``spec.every`` seconds within the mask."""
    first, last = t[mask][0], t[mask][-1]
    count = int(np.floor((last - first) / spec.every + 1e-9))
    if count < 1:
        raise StudyError(
            f"metrics.{spec.name}: the window from {first:g} s to {last:g} s is shorter than every = {spec.every:g} s"
        )
    out = []
    for i in range(count):
        a, b = first + i * spec.every, first + (i + 1) * spec.every
        rows = mask & (t >= a - 1e-12) & (t < b - 1e-12)
        out.append(_plain(spec.scale * _REDUCERS[spec.kind](x[rows])))
    return out


def compare(comparison: Comparison, metrics: dict[str, dict]) -> float | list[float] | None:
    """Evaluate ``case.metric op case.metric``; None if a case has no value."""
    try:
        left = np.asarray(metrics[comparison.left[0]][comparison.left[1]], dtype=float)
        right = np.asarray(metrics[comparison.right[0]][comparison.right[1]], dtype=float)
    except KeyError:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        value = left / right if comparison.op == "/" else left - right
    out = _plain(value)
    return out if np.all(np.isfinite(value)) or not isinstance(out, float) else None
