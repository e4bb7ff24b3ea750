"""Parameter sweeps: many runs of one study, on a process pool or a Dask cluster.

A study's ``[sweep]`` table lists settings to vary, with the same dotted keys
as ``cosim run --set`` (so any study setting: plant parameters, block
parameters, a case's overrides):

.. code-block:: toml

    [sweep.grid]                       # every combination
    "plant.parameters.payload_mass" = [0.0, 1.0, 2.0, 3.0]

    [sweep.random]                     # seeded samples (combined with every grid point)
    samples = 4
    seed = 1
    uniform = { "plant.parameters.cable_stiffness" = [2e3, 8e3] }
    choice = { "blocks.adaptive.parameters.gamma" = [30.0, 100.0] }

Each run is the study with its settings applied, run in its own folder
``runs/<id>``; ``id`` is a hash of the study file, the run's resolved
settings and its plants (their C sources, or the FMU file), so re-running a
sweep skips every run whose folder already holds a finished result with the
same hash (an interrupted sweep completes only the missing runs). A failing
run is recorded as failed, with its reason, and the others go on; Ctrl-C stops
the sweep (the pool's workers at once), and the run it stopped is not done:
the next sweep runs it again, without --retry-failed. The sweep
writes ``sweep.csv`` and ``sweep.parquet`` (one row per run: its settings,
status and every case's metrics and comparisons) and ``sweep.md``, a report
plotting each metric against each swept setting.

Runs execute in this process (``workers = 1``), on a local process pool, or
on a Dask distributed cluster (``scheduler`` = its address). Every run is
the same deterministic computation wherever it executes, so the tables agree
bit for bit.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CosimError, InputError, StudyError
from .results import SweepRow

logger = logging.getLogger("cosim.sweep")

DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice")
TABLE_NAME = "sweep"


@dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep: its position, its settings and its identity."""

    index: int
    settings: tuple[tuple[str, Any], ...]  # (dotted key, value), in the sweep's key order
    run_id: str

    def setting_texts(self) -> list[str]:
        """The settings as ``--set`` strings (values in TOML)."""
        return [f"{key}={toml_value(value)}" for key, value in self.settings]


@dataclass
class Sweep:
    """A study's sweep: the study file, the swept keys and the runs."""

    study_path: Path
    keys: tuple[str, ...]
    runs: list[SweepPoint] = field(default_factory=list)
    plot_metrics: tuple[str, ...] = ()
    cases: tuple[str, ...] = ()  # the cases each run runs (all when empty)
    images: str = "svg"  # the sweep report's figures (the study's report.images)


def toml_value(value: Any) -> str:
    """``value`` written as TOML (numbers keep every digit, so the run sees exactly this value)."""
    from .tomlw import inline

    try:
        return inline(value)
    except TypeError:
        raise StudyError(f"sweep: cannot write {value!r} as a setting") from None


def _check_key(key: str, where: str) -> None:
    parts = key.split(".")
    if len(parts) < 2 or not all(parts):
        raise StudyError(f"{where}: '{key}' is not a dotted setting like plant.parameters.payload_mass")


def _grid(table: dict, where: str) -> list[dict[str, Any]]:
    for key, values in table.items():
        _check_key(key, f"{where}.grid")
        if not isinstance(values, list) or not values:
            raise StudyError(f"{where}.grid.{key}: expected a non-empty list of values")
    keys = list(table)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(table[k] for k in keys))]


def _draw(kind: str, key: str, spec: Any, rng: np.random.Generator, where: str) -> Any:
    if kind == "choice":
        if not isinstance(spec, list) or not spec:
            raise StudyError(f"{where}.choice.{key}: expected a non-empty list")
        return spec[int(rng.integers(len(spec)))]
    if not (isinstance(spec, list) and len(spec) == 2 and all(isinstance(x, int | float) for x in spec)):
        raise StudyError(f"{where}.{kind}.{key}: expected [low, high] (normal: [mean, sd]), got {spec!r}")
    a, b = float(spec[0]), float(spec[1])
    if kind == "uniform":
        if not a < b:
            raise StudyError(f"{where}.uniform.{key}: low must be below high, got {spec!r}")
        return float(rng.uniform(a, b))
    if kind == "loguniform":
        if not 0 < a < b:
            raise StudyError(f"{where}.loguniform.{key}: expected 0 < low < high, got {spec!r}")
        return float(math.exp(rng.uniform(math.log(a), math.log(b))))
    if not b >= 0:
        raise StudyError(f"{where}.normal.{key}: the standard deviation must be >= 0, got {b!r}")
    return float(rng.normal(a, b))


def _random(table: dict, where: str) -> list[dict[str, Any]]:
    unknown = set(table) - {"samples", "seed", *DISTRIBUTIONS}
    if unknown:
        raise StudyError(
            f"{where}.random: unknown keys {sorted(unknown)} (expected samples, seed and "
            f"distributions {', '.join(DISTRIBUTIONS)})"
        )
    samples, seed = table.get("samples"), table.get("seed", 0)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise StudyError(f"{where}.random.samples: expected a whole number >= 1, got {samples!r}")
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise StudyError(f"{where}.random.seed: expected an integer, got {seed!r}")
    draws = [(kind, key, spec) for kind in DISTRIBUTIONS for key, spec in table.get(kind, {}).items()]
    if not draws:
        raise StudyError(f"{where}.random: no distribution given (uniform, loguniform, normal or choice)")
    for _, key, _ in draws:
        _check_key(key, f"{where}.random")
    rng = np.random.default_rng(seed)  # one stream, drawn sample by sample: more samples keep the first ones
    return [{key: _draw(kind, key, spec, rng, f"{where}.random") for kind, key, spec in draws} for _ in range(samples)]


def run_identity(path: Path, settings: Iterable[str], cases: Iterable[str] = (), study=None) -> str:
    """The run's id: a hash of the study as the run resolves it and of the plants it runs.

    That is every table of the study and the files it extends, with the
    run's settings applied and the ``[sweep]`` table left out, written
    canonically; the cases it runs; and what each FMU is (its plant's
    sources, or the FMU file's bytes: :func:`cosim.runner.fmu_content_ids`).
    Editing the sweep (adding points, changing others) therefore leaves the
    ids of unchanged runs as they were, and editing a plant's C sources
    makes every run that uses it new. ``study`` is the run's study if the
    caller has it loaded already.
    """
    from .runner import fmu_content_ids
    from .study import apply_setting, load_study, parse_setting, read_chain

    settings = list(settings)
    data = read_chain(path)[0]
    for text in settings:
        keys, value = parse_setting(text)
        apply_setting(data, keys, value, text)
    data.pop("sweep", None)
    plants = fmu_content_ids(study or load_study(path, settings), list(cases) or None)
    text = json.dumps({"study": data, "cases": list(cases), "fmus": plants}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_sweep(path: Path | str, base_settings: Iterable[str] = ()) -> Sweep:
    """Expand a study's ``[sweep]`` table into runs, checking each run's study.

    Raises
    ------
    StudyError
        If the study has no ``[sweep]``, a key or distribution is malformed,
        or a run's settings make an invalid study (named with the run).
    """
    from .study import load_study, read_chain

    path = Path(path)
    base = load_study(path, base_settings)  # the study itself is valid
    data = read_chain(path)[0]
    where = f"{path}: sweep"
    table = data.get("sweep")
    if not isinstance(table, dict) or not ({"grid", "random"} & set(table)):
        raise StudyError(f"{path}: no [sweep.grid] or [sweep.random] table to sweep over")
    unknown = set(table) - {"grid", "random", "metrics", "cases"}
    if unknown:
        raise StudyError(f"{where}: unknown keys {sorted(unknown)} (expected grid, random, metrics, cases)")
    cases = tuple(table.get("cases", ()))
    for name in cases:
        base.case(name)  # raises naming the missing case
    points = _grid(table["grid"], where) if "grid" in table else [{}]
    samples = _random(table["random"], where) if "random" in table else [{}]
    keys = tuple(dict.fromkeys([*points[0], *samples[0]]))
    clash = set(points[0]) & set(samples[0])
    if clash:
        raise StudyError(f"{where}: {sorted(clash)} both in the grid and drawn at random")
    sweep = Sweep(
        study_path=path.resolve(),
        keys=keys,
        plot_metrics=tuple(table.get("metrics", ())),
        cases=cases,
        images=base.report_images,
    )
    for index, (point, sample) in enumerate(itertools.product(points, samples)):
        values = {**point, **sample}
        settings = tuple((k, values[k]) for k in keys)
        run = SweepPoint(index, settings, "")
        texts = [*base_settings, *run.setting_texts()]
        try:
            study = load_study(path, texts)
        except StudyError as exc:
            raise StudyError(f"{where}: run {index} ({', '.join(run.setting_texts())}): {exc}") from None
        sweep.runs.append(SweepPoint(index, settings, run_identity(path, texts, cases, study)))
        if index == 0:
            _build_first_run(study, cases, f"{where}: run 0 ({', '.join(run.setting_texts())})")
    return sweep


def _build_first_run(study, cases: tuple[str, ...], where: str) -> None:
    """Build the first run's cases (every run has the same keys): a misspelt parameter, a bad wire or
    signal is refused here, before any run, rather than failing every run one by one."""
    from .runner import FmuFiles, build_case

    fmus = FmuFiles(study)
    try:
        for case in study.selected(cases or None):
            blocks, _ = build_case(study, case, fmus)
            for block in blocks:
                block.close()
    except InputError as exc:
        raise StudyError(f"{where}: {exc}") from None
    finally:
        fmus.close()


# --- running ---------------------------------------------------------------


def run_one(study_path: str, settings: list[str], folder: str, run_id: str, cases: list[str] | None = None) -> SweepRow:
    """Run one sweep point into ``folder`` and return its row (never raises for a failed run).

    Module-level and argument-only, so that a process pool or a Dask worker
    can call it.
    """
    import shutil

    from .runner import run_study
    from .study import load_study

    start = time.perf_counter()
    out = Path(folder)
    if out.exists():  # an interrupted or failed attempt: stale by definition
        shutil.rmtree(out)
    try:
        study = load_study(study_path, settings)
        row = SweepRow.of(run_id, run_study(study, out, cases or None, progress=False, report=False))
    except Exception as exc:  # noqa: BLE001 - a sweep records any run's failure and goes on
        row = SweepRow(run_id, "failed", f"{type(exc).__name__}: {exc}")
    if row.status == "interrupted":
        # Not done, not failed: no sweep_run.json, so the next sweep runs it again; and the sweep stops.
        raise KeyboardInterrupt(f"run {run_id} interrupted")
    row = replace(row, wall_time_s=time.perf_counter() - start)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep_run.json").write_text(json.dumps({**row.to_json(), "settings": settings}, indent=2) + "\n")
    return row


def finished_row(folder: Path, run_id: str) -> SweepRow | None:
    """The row a previous sweep left in ``folder`` for this run, if it finished."""
    record = folder / "sweep_run.json"
    if not record.is_file():
        return None
    try:
        data = json.loads(record.read_text())
    except json.JSONDecodeError:
        return None
    finished = ("ok", "audit_failed", "failed")
    if not isinstance(data, dict) or data.get("run_id") != run_id or data.get("status") not in finished:
        return None
    return SweepRow.from_json(data, resumed=True)


Progress = Callable[[int, int, int], None]


def run_sweep(
    sweep: Sweep,
    out_dir: Path | str,
    workers: int = 1,
    scheduler: str | None = None,
    base_settings: Iterable[str] = (),
    retry_failed: bool = False,
    progress: Progress | None = None,
) -> SweepResult:
    """Run every missing run of ``sweep`` and write the table and the report.

    Parameters
    ----------
    workers
        1: in this process, one run after the other; more: a local process
        pool of that size (ignored with ``scheduler``).
    scheduler
        Address of a Dask distributed scheduler (``tcp://host:8786``); its
        workers need this package installed and the study's files.
    retry_failed
        Re-run runs that failed before (by default a failed run is finished).
    progress
        Called as ``progress(done, total, failed)`` after each run.
    """
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    base_settings = list(base_settings)
    rows: dict[int, SweepRow] = {}
    pending = []
    for run in sweep.runs:
        previous = finished_row(out / "runs" / run.run_id, run.run_id)
        if previous is not None and not (retry_failed and previous.status == "failed"):
            rows[run.index] = previous
        else:
            pending.append(run)
    skipped = len(rows)
    total = len(sweep.runs)

    def finish(run: SweepPoint, row: SweepRow) -> None:
        rows[run.index] = row
        write_table(sweep, rows, out)
        if progress is not None:
            progress(len(rows), total, sum(r.status != "ok" for r in rows.values()))

    def args(run: SweepPoint) -> tuple:
        return (
            str(sweep.study_path),
            [*base_settings, *run.setting_texts()],
            str(out / "runs" / run.run_id),
            run.run_id,
            list(sweep.cases),
        )

    start = time.perf_counter()
    if progress is not None:
        progress(len(rows), total, sum(r.status != "ok" for r in rows.values()))
    if scheduler:
        _run_on_dask(pending, args, finish, scheduler)
    elif workers > 1 and len(pending) > 1:
        _run_on_pool(pending, args, finish, workers)
    else:
        for run in pending:
            finish(run, run_one(*args(run)))
    wall = time.perf_counter() - start
    write_table(sweep, rows, out)
    report = write_report(sweep, rows, out)
    return SweepResult(out, rows, skipped=skipped, ran=len(pending), wall_time_s=wall, report=report)


def _run_on_pool(pending: list[SweepPoint], args, finish, workers: int) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # Workers fork from a fresh, single-threaded server process ("forkserver"; "spawn" where there is
    # none), never from this process with its threads and FMUs. The server preloads cosim.orphans (it
    # ends when this process does, even by SIGKILL) and cosim.warm (the engine and the block types,
    # their compiled kernels loaded): it stays up while this process lives, so a later sweep's workers
    # fork warm.
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    if context.get_start_method() == "forkserver":
        _start_worker_server(context)
    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=worker_start, initargs=(worker_environment(),)
    )
    futures = {pool.submit(run_one, *args(run)): run for run in pending}
    try:
        for future in as_completed(futures):
            finish(futures[future], future.result())
    except BaseException:
        # Ctrl-C (or a failure here): the workers stop now, mid-run; their runs are not done and the next
        # sweep runs them again. Waiting for them, as the pool's own shutdown does, would run on for minutes.
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=10)
        raise
    pool.shutdown(wait=True)


BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _start_worker_server(context) -> None:
    """Start the pool's forkserver (if this process has none yet) with one BLAS thread and warm.

    numpy reads the BLAS thread count when it loads, which in the server is
    at its preload: the variables go into this process's environment only
    while the server is spawned, which copies it, and are put back at once.
    """
    import os
    from multiprocessing import forkserver

    context.set_forkserver_preload(["cosim.orphans", "cosim.warm"])
    added = worker_environment()
    os.environ.update(added)
    try:
        forkserver.ensure_running()
    finally:
        for name in added:
            del os.environ[name]


def worker_environment() -> dict[str, str]:
    """What a sweep worker's environment adds: one BLAS thread (unless the user chose a count).

    The runs' matrices are tiny, and idle BLAS threads spin on the cores the
    other workers need. For the pool's workers (:func:`worker_start`) and for
    a Dask ``LocalCluster(env=worker_environment())``.
    """
    import os

    return {name: "1" for name in BLAS_THREAD_VARIABLES if name not in os.environ}


def worker_start(environment: dict[str, str]) -> None:
    """A pool worker's first act: its environment set, then the engine imported (BLAS reads the
    thread count when numpy loads, so the variables must come first). A worker forked from the
    warm server (:func:`_start_worker_server`) has all of it already."""
    import importlib
    import os

    os.environ.update(environment)
    from .orphans import die_with_parent

    die_with_parent()  # the pool's server is this worker's parent: it ends with the sweep (cosim.orphans)
    from .registry import block_modules

    for module in ("numpy", "pyarrow", "pyarrow.parquet", "cosim.runner", "cosim.sweep", *block_modules()):
        importlib.import_module(module)


# Dask's nanny starts each worker with MALLOC_TRIM_THRESHOLD_=65536 (its pre-spawn-environ). Setting
# it turns off glibc's dynamic mmap threshold (mallopt(3)), so every array of 128 KiB or more is
# mapped and unmapped, its pages faulted in afresh: a run of the payload sweep took 0.34-0.39 s
# under it against 0.29-0.31 s without it (best of six runs, three processes each, alternated).
TRIM_VARIABLE = "MALLOC_TRIM_THRESHOLD_"


def dask_worker_config() -> dict[str, None]:
    """The Dask configuration for a cluster that runs sweeps: Dask's ``MALLOC_TRIM_THRESHOLD_``
    left out of the workers' environment (it slows the runs by 10-20 %).

    For a cluster made in this process, :func:`dask_worker_settings` applies it.
    For ``dask worker`` on other hosts, put it in a Dask YAML file
    (``~/.config/dask/cosim.yaml``)::

        distributed:
          nanny:
            pre-spawn-environ:
              MALLOC_TRIM_THRESHOLD_: null
    """
    return {f"distributed.nanny.pre-spawn-environ.{TRIM_VARIABLE}": None}


@contextmanager
def dask_worker_settings() -> Iterator[None]:
    """While a ``LocalCluster`` (or a ``Nanny``) is made, have its workers start as sweeps want them:
    ``with dask_worker_settings(): cluster = LocalCluster(env=worker_environment())``.

    Besides :func:`dask_worker_config`, the variable is taken out of this
    process's environment meanwhile: a nanny puts its pre-spawn environment into
    the environment of the process it runs in, for good, so after an earlier
    cluster every worker would inherit the threshold from there.
    """
    import os

    import dask

    saved = os.environ.pop(TRIM_VARIABLE, None)
    try:
        with dask.config.set(dask_worker_config()):
            yield
    finally:
        if saved is not None:
            os.environ[TRIM_VARIABLE] = saved


def _trim_threshold() -> str | None:
    """A worker's ``MALLOC_TRIM_THRESHOLD_`` (run there by ``Client.run``)."""
    import os

    return os.environ.get(TRIM_VARIABLE)


def _warn_of_trimming_workers(client) -> None:
    """Log once per sweep which workers run under a trim threshold, and how to start them without."""
    trimming = sorted(address for address, value in client.run(_trim_threshold).items() if value is not None)
    if trimming:
        logger.warning(
            "%d of the Dask workers run with %s set (Dask's default: %s): each run costs 10-20 %% more there; "
            "start them under cosim.sweep.dask_worker_settings() (dask_worker_config() shows the YAML for "
            "dask worker)",
            len(trimming),
            TRIM_VARIABLE,
            ", ".join(trimming),
        )


DASK_CONNECT_TIMEOUT_S = 20


def _run_on_dask(pending: list[SweepPoint], args, finish, scheduler: str) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise CosimError("--scheduler needs Dask's 'distributed' package: pip install distributed") from None
    try:
        client = Client(scheduler, set_as_default=False, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({exc})") from None
    with client:
        _warn_of_trimming_workers(client)
        futures = {
            client.submit(run_one, *args(run), pure=False, key=f"cosim-run-{run.run_id}-{time.time_ns()}"): run
            for run in pending
        }
        try:
            for future in as_completed(futures, loop=client.loop):
                finish(futures[future], future.result())
        except BaseException:
            client.cancel(list(futures))
            raise


@dataclass
class SweepResult:
    """What :func:`run_sweep` did."""

    out_dir: Path
    rows: dict[int, SweepRow]  # by the run's index
    skipped: int
    ran: int
    wall_time_s: float
    report: Path | None = None

    @property
    def failed(self) -> int:
        """How many runs failed."""
        return sum(r.status != "ok" for r in self.rows.values())


# --- the table and the report ---------------------------------------------


def _flat(prefix: str, value: Any) -> dict[str, Any]:
    if isinstance(value, list):
        return {f"{prefix}[{i}]": v for i, v in enumerate(value)}
    return {prefix: value}


def table_rows(sweep: Sweep, rows: dict[int, SweepRow]) -> list[dict[str, Any]]:
    """One flat dict per run, in sweep order: settings, status, metrics as ``case.metric[i]``, comparisons."""
    out = []
    for run in sweep.runs:
        row = rows.get(run.index)
        if row is None:
            continue
        flat: dict[str, Any] = {
            "index": run.index,
            "run_id": run.run_id,
            "status": row.status,
            "error": row.error or "",
        }
        flat.update({key: (json.dumps(v) if isinstance(v, list) else v) for key, v in run.settings})
        for case, metrics in row.metrics.items():
            for name, value in metrics.items():
                flat.update(_flat(f"{case}.{name}", value))
        for name, value in row.comparisons.items():
            flat.update(_flat(name, value))
        flat["wall_time_s"] = row.wall_time_s
        out.append(flat)
    return out


def write_table(sweep: Sweep, rows: dict[int, SweepRow], out: Path) -> None:
    """``sweep.csv`` and ``sweep.parquet``, rewritten whole (through a temporary file) after every run."""
    import csv

    import pyarrow as pa
    import pyarrow.parquet as pq

    flat = table_rows(sweep, rows)
    columns = list(dict.fromkeys(k for row in flat for k in row))
    tmp = out / f".{TABLE_NAME}.csv.tmp"
    with tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for row in flat:
            writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    tmp.replace(out / f"{TABLE_NAME}.csv")
    arrays = {}
    for col in columns:
        values = [row.get(col) for row in flat]
        if all(v is None or (isinstance(v, int | float) and not isinstance(v, bool)) for v in values):
            arrays[col] = pa.array([float("nan") if v is None else float(v) for v in values], pa.float64())
        else:
            arrays[col] = pa.array(["" if v is None else str(v) for v in values], pa.string())
    tmp = out / f".{TABLE_NAME}.parquet.tmp"
    pq.write_table(pa.table(arrays), tmp)
    tmp.replace(out / f"{TABLE_NAME}.parquet")


def load_table(out: Path | str):
    """The sweep table as a pandas DataFrame (from ``sweep.parquet``)."""
    import pandas as pd

    return pd.read_parquet(Path(out) / f"{TABLE_NAME}.parquet")


def write_report(sweep: Sweep, rows: dict[int, SweepRow], out: Path) -> Path:
    """``sweep.md``: each metric against each numeric swept setting, one line per case.

    Figures as in the run report (:mod:`cosim.plot`), in the study's ``report.images`` format.
    """
    from . import plot
    from .report import image_link

    # A run whose audits were not as expected still ran: its metrics are plotted, and it is listed.
    done = ("ok", "audit_failed")
    ok = [(run, rows[run.index]) for run in sweep.runs if run.index in rows and rows[run.index].status in done]
    failed = [(run, rows[run.index]) for run in sweep.runs if run.index in rows and rows[run.index].status not in done]
    unexpected = [(run, row) for run, row in ok if row.status == "audit_failed"]
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    lines = [
        f"# Sweep of {sweep.study_path.name}",
        "",
        f"{len(sweep.runs)} runs over {', '.join(f'`{k}`' for k in sweep.keys)}: "
        f"{len(ok) - len(unexpected)} ok, {len(unexpected)} with audits not as expected, {len(failed)} failed, "
        f"{len(sweep.runs) - len(ok) - len(failed)} not run.",
        "",
        f"Table: `{TABLE_NAME}.csv`, `{TABLE_NAME}.parquet`.",
        "",
    ]
    if failed:
        lines += ["## Failed runs", ""]
        lines += [f"- run {run.index} ({', '.join(run.setting_texts())}): {row.error}" for run, row in failed]
        lines.append("")
    if unexpected:
        lines += ["## Runs whose audits were not as expected", ""]
        for run, row in unexpected:
            cases = ", ".join(c for c, passed in row.audits_ok.items() if passed is False)
            lines.append(f"- run {run.index} ({', '.join(run.setting_texts())}): case(s) {cases}")
        lines.append("")
    numeric = [k for k in sweep.keys if all(isinstance(dict(run.settings)[k], int | float) for run, _ in ok) and ok]
    cases = list(dict.fromkeys(c for _, row in ok for c in row.metrics))
    metric_names = list(dict.fromkeys(m for _, row in ok for ms in row.metrics.values() for m in ms))
    if sweep.plot_metrics:
        metric_names = [m for m in metric_names if m in sweep.plot_metrics]
    for key in numeric:
        lines += [f"## Against `{key}`", ""]
        for name in metric_names:
            series = {}
            for case in cases:
                points = sorted(
                    (dict(run.settings)[key], row.metrics.get(case, {}).get(name))
                    for run, row in ok
                    if name in row.metrics.get(case, {})
                )
                if points:
                    series[case] = points
            if not series:
                continue
            width = max(np.size(v) for pts in series.values() for _, v in pts)
            grid = [[]]
            for j in range(width):
                ax = plot.Axes(xlabel=key.split(".")[-1], title=name + (f"[{j}]" if width > 1 else ""), legend=j == 0)
                for c, (case, pts) in enumerate(series.items()):
                    xs = np.array([x for x, _ in pts], dtype=float)
                    ys = np.array([np.atleast_1d(v)[j] if np.size(v) > j else np.nan for _, v in pts], dtype=float)
                    ax.lines.append(plot.Line(xs, ys, case, plot.colour(c), markers=True, series=False))
                shown = np.concatenate([line.y[np.isfinite(line.y)] for line in ax.lines])
                # errors that span decades: a linear axis hides the small ones
                ax.log = bool(shown.size and shown.min() > 0 and shown.max() > 100 * shown.min())
                grid[0].append(ax)
            file = plots / f"{name}_vs_{key.replace('.', '_')}.{sweep.images}"
            plot.Plot("", grid, width=3.2 * width + 1, axis_height=2.0, left=0.75).save(file)
            lines += [image_link(f"{name} against {key}", f"plots/{file.name}"), ""]
    report = out / f"{TABLE_NAME}.md"
    report.write_text("\n".join(lines) + "\n")
    return report
