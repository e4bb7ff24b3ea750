"""Sweeps: grid and random expansion, runs in their own folders, resumption, failures, pool and Dask."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from cosim.block import Block, Port
from cosim.errors import StudyError
from cosim.sweep import load_sweep, run_sweep

from .conftest import ROOT, STUDIES


def _study(tmp_path, sweep: str, name: str = "sweep.toml", extra: str = "") -> str:
    path = tmp_path / name
    path.write_text(f'[study]\nextends = "{STUDIES / "msd_pd.toml"}"\nduration = 3.0\n{extra}\n{sweep}\n')
    return str(path)


GRID = """
[sweep.grid]
"plant.parameters.m" = [0.5, 1.0, 2.0]
"blocks.controller.parameters.kp" = [200.0, 400.0]
"""


def test_grid_is_every_combination_in_order(tmp_path):
    sweep = load_sweep(_study(tmp_path, GRID))
    assert sweep.keys == ("plant.parameters.m", "blocks.controller.parameters.kp")
    assert [dict(r.settings) for r in sweep.runs] == [
        {"plant.parameters.m": m, "blocks.controller.parameters.kp": kp}
        for m in (0.5, 1.0, 2.0)
        for kp in (200.0, 400.0)
    ]
    assert len({r.run_id for r in sweep.runs}) == 6
    assert load_sweep(_study(tmp_path, GRID)).runs == sweep.runs  # the same ids each time


def test_random_samples_are_seeded_drawn_from_their_ranges_and_crossed_with_the_grid(tmp_path):
    text = """
[sweep.grid]
"plant.parameters.m" = [1.0, 2.0]
[sweep.random]
samples = {samples}
seed = {seed}
uniform = {{ "plant.parameters.k" = [2.0, 6.0] }}
loguniform = {{ "plant.parameters.c" = [0.01, 1.0] }}
choice = {{ "blocks.controller.parameters.kd" = [10.0, 20.0, 40.0] }}
"""
    sweep = load_sweep(_study(tmp_path, text.format(samples=5, seed=3)))
    assert len(sweep.runs) == 10
    values = [dict(r.settings) for r in sweep.runs]
    assert all(2.0 <= v["plant.parameters.k"] <= 6.0 and 0.01 <= v["plant.parameters.c"] <= 1.0 for v in values)
    assert {v["blocks.controller.parameters.kd"] for v in values} <= {10.0, 20.0, 40.0}
    draws = [(v["plant.parameters.k"], v["plant.parameters.c"]) for v in values]
    assert draws[:5] == draws[5:]  # the same samples at every grid point
    again = load_sweep(_study(tmp_path, text.format(samples=5, seed=3), "again.toml"))
    assert [dict(r.settings) for r in again.runs] == values  # seeded: reproducible
    other = load_sweep(_study(tmp_path, text.format(samples=5, seed=4), "other.toml"))
    assert [dict(r.settings) for r in other.runs] != values
    more = load_sweep(_study(tmp_path, text.format(samples=8, seed=3), "more.toml"))
    assert [dict(r.settings) for r in more.runs][:5] == values[:5]  # more samples keep the first ones


@pytest.mark.parametrize(
    "text,message",
    [
        ('[sweep.grid]\n"m" = [1.0]', "is not a dotted setting"),
        ('[sweep.grid]\n"plant.parameters.m" = []', "non-empty list"),
        ('[sweep.random]\nsamples = 0\nuniform = { "plant.parameters.m" = [1.0, 2.0] }', "samples"),
        ('[sweep.random]\nsamples = 2\nuniform = { "plant.parameters.m" = [2.0, 1.0] }', "low must be below high"),
        ('[sweep.random]\nsamples = 2\nbeta = { "plant.parameters.m" = [2.0, 1.0] }', "unknown keys ['beta']"),
        (
            '[sweep.grid]\n"plant.parameters.m" = [1.0]\n[sweep.random]\nsamples = 1\n'
            'uniform = { "plant.parameters.m" = [1.0, 2.0] }',
            "both in the grid and drawn at random",
        ),
        ('[sweep]\ncases = ["nope"]\n[sweep.grid]\n"plant.parameters.m" = [1.0]', "no case named 'nope'"),
        ('[sweep.grid]\n"study.step" = [0.001, "fast"]', "run 1"),
        ("", "no [sweep.grid] or [sweep.random]"),
    ],
)
def test_bad_sweeps_are_named_before_anything_runs(tmp_path, text, message):
    with pytest.raises(StudyError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_sweep(_study(tmp_path, text))


def _metrics(out):
    from cosim.sweep import load_table

    return load_table(out).drop(columns=["wall_time_s"])


def test_each_run_has_its_folder_a_failure_is_recorded_and_a_rerun_resumes(tmp_path):
    path = _study(tmp_path, '[sweep.grid]\n"plant.parameters.m" = [0.5, -1.0, 2.0]')
    sweep = load_sweep(path)
    result = run_sweep(sweep, tmp_path / "out")
    assert (result.ran, result.skipped, result.failed) == (3, 0, 1)
    table = _metrics(tmp_path / "out")
    assert list(table["status"]) == ["ok", "failed", "ok"]
    assert "parameter m must be > 0, got -1" in table["error"][1]  # the FMU's own reason
    assert table["pd.tracking_rms"][0] > 0 and np.isnan(table["pd.tracking_rms"][1])
    for run in sweep.runs:  # a folder per run, with its logs
        assert (tmp_path / "out" / "runs" / run.run_id / "sweep_run.json").is_file()
    assert (tmp_path / "out" / "runs" / sweep.runs[0].run_id / "pd" / "log").is_dir()
    csv = pd.read_csv(tmp_path / "out" / "sweep.csv")
    assert list(csv["plant.parameters.m"]) == [0.5, -1.0, 2.0]
    assert (tmp_path / "out" / "sweep.md").read_text().count("![") >= 3  # metric against m, per case
    again = run_sweep(load_sweep(path), tmp_path / "out")
    assert (again.ran, again.skipped) == (0, 3)  # nothing changed: nothing re-run
    pd.testing.assert_frame_equal(_metrics(tmp_path / "out"), table)
    retried = run_sweep(load_sweep(path), tmp_path / "out", retry_failed=True)
    assert (retried.ran, retried.skipped) == (1, 2)


@pytest.mark.slow
def test_an_interrupted_sweep_completes_only_the_missing_runs(tmp_path):
    path = _study(tmp_path, GRID)
    sweep = load_sweep(path)

    def stop_after_two(done, total, failed):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, tmp_path / "out", progress=stop_after_two)
    assert len(pd.read_parquet(tmp_path / "out" / "sweep.parquet")) == 2  # the table kept what finished
    result = run_sweep(load_sweep(path), tmp_path / "out")
    assert (result.ran, result.skipped) == (4, 2)
    assert list(_metrics(tmp_path / "out")["index"]) == list(range(6))
    # a changed setting is a new run; the unchanged ones are kept
    changed = run_sweep(load_sweep(_study(tmp_path, GRID.replace("2.0]", "3.0]"))), tmp_path / "out")
    assert (changed.ran, changed.skipped) == (2, 4)


@pytest.mark.slow
def test_one_worker_a_process_pool_and_a_dask_cluster_give_identical_tables(tmp_path, caplog):
    """The same table everywhere; Dask's default workers run under its trim threshold, which the
    sweep names once, with the setting that leaves it out."""
    from distributed import LocalCluster

    path = _study(tmp_path, GRID)
    run_sweep(load_sweep(path), tmp_path / "one")
    run_sweep(load_sweep(path), tmp_path / "pool", workers=2)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with caplog.at_level("WARNING", logger="cosim.sweep"):
            result = run_sweep(load_sweep(path), tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert result.ran == 6 and result.failed == 0
    warnings = [r.getMessage() for r in caplog.records if r.name == "cosim.sweep"]
    assert len(warnings) == 1 and "2 of the Dask workers run with MALLOC_TRIM_THRESHOLD_ set" in warnings[0]
    assert "dask_worker_settings()" in warnings[0]
    one = _metrics(tmp_path / "one")
    pd.testing.assert_frame_equal(_metrics(tmp_path / "pool"), one)  # bit for bit: exact comparison
    pd.testing.assert_frame_equal(_metrics(tmp_path / "dask"), one, check_exact=True)
    assert (one["status"] == "ok").all() and one["improvement"].min() > 1.0


@pytest.mark.slow
def test_dask_workers_started_under_the_sweep_config_run_without_the_trim_threshold(tmp_path, caplog, monkeypatch):
    """dask_worker_settings() leaves MALLOC_TRIM_THRESHOLD_ out of the workers' environment (and nothing
    else: one BLAS thread stays), even after an earlier cluster put it into this process's, and the
    sweep has nothing to warn of."""
    from distributed import Client, LocalCluster

    from cosim.sweep import dask_worker_settings, worker_environment

    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")  # as an earlier LocalCluster's nanny leaves it

    def environment() -> dict:
        import os

        return {name: os.environ.get(name) for name in ("MALLOC_TRIM_THRESHOLD_", "OPENBLAS_NUM_THREADS")}

    options = {"threads_per_worker": 1, "processes": True, "dashboard_address": None}
    with dask_worker_settings():
        cluster = LocalCluster(n_workers=2, env=worker_environment(), **options)
    with cluster, Client(cluster) as client:
        seen = client.run(environment)
        with caplog.at_level("WARNING", logger="cosim.sweep"):
            path = _study(tmp_path, '[sweep.grid]\n"plant.parameters.m" = [0.5, 1.0]')
            result = run_sweep(load_sweep(path), tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert len(seen) == 2
    assert all(env == {"MALLOC_TRIM_THRESHOLD_": None, "OPENBLAS_NUM_THREADS": "1"} for env in seen.values())
    assert result.ran == 2 and result.failed == 0
    assert not [r for r in caplog.records if r.name == "cosim.sweep"]


def test_cosim_sweep_cli_writes_the_table_and_names_bad_input(tmp_path):
    path = _study(tmp_path, '[sweep.grid]\n"plant.parameters.m" = [0.5, 1.0]')
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "sweep", path, "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    assert "2 runs done" in done.stdout and "2/2 runs finished" in done.stderr
    assert len(pd.read_csv(tmp_path / "out" / "sweep.csv")) == 2
    bad = subprocess.run(
        [sys.executable, "-m", "cosim", "sweep", str(STUDIES / "msd_pd.toml")], capture_output=True, text=True, cwd=ROOT
    )
    assert bad.returncode == 2 and "no [sweep.grid] or [sweep.random]" in bad.stderr
    record = json.loads(next((tmp_path / "out" / "runs").glob("*/sweep_run.json")).read_text())
    assert record["status"] == "ok" and any(s.startswith("plant.parameters.m=") for s in record["settings"])


def test_a_run_id_changes_with_its_plant_sources_or_fmu_file_and_only_then(tmp_path):
    import shutil

    from cosim.fmubuild import build_fmu

    shutil.copytree(ROOT / "fmus" / "msd", tmp_path / "fmus" / "msd_copy")
    path = _study(tmp_path, GRID, extra='[plant]\nfmu = "msd_copy"')
    ids = [r.run_id for r in load_sweep(path).runs]
    assert [r.run_id for r in load_sweep(path).runs] == ids
    source = tmp_path / "fmus" / "msd_copy" / "sources" / "msd.c"
    source.write_text(source.read_text() + "\n/* edited */\n")
    edited = [r.run_id for r in load_sweep(path).runs]
    assert not set(edited) & set(ids)  # every run of the edited plant is new

    fmu = build_fmu(tmp_path / "fmus" / "msd_copy", out_dir=tmp_path / "built")
    by_file = _study(tmp_path, GRID, "by_file.toml", extra=f'[plant]\nfmu = "{fmu}"')
    file_ids = [r.run_id for r in load_sweep(by_file).runs]
    fmu.write_bytes(fmu.read_bytes() + b"\0")  # another FMU file under the same name
    assert not set(r.run_id for r in load_sweep(by_file).runs) & set(file_ids)


def test_an_unreachable_dask_scheduler_is_named_and_nothing_is_lost(tmp_path, monkeypatch):
    from cosim import sweep as sweep_module
    from cosim.errors import InputError

    monkeypatch.setattr(sweep_module, "DASK_CONNECT_TIMEOUT_S", 1)
    path = _study(tmp_path, '[sweep.grid]\n"plant.parameters.m" = [0.5, 1.0]')
    run_sweep(load_sweep(path), tmp_path / "out", workers=1)
    table = (tmp_path / "out" / "sweep.csv").read_text()
    more = _study(tmp_path, '[sweep.grid]\n"plant.parameters.m" = [0.5, 1.0, 2.0]', "more.toml")  # one run to do
    for address in ("tcp://127.0.0.1:1", "not-a-scheduler://x"):
        with pytest.raises(InputError, match=r"--scheduler .*: cannot reach a Dask scheduler there"):
            run_sweep(load_sweep(more), tmp_path / "out", scheduler=address)
    assert (tmp_path / "out" / "sweep.csv").read_text() == table


class BlasProbe(Block):
    """A block that records its process's BLAS thread setting in the log's metadata."""

    outputs = (Port("y"),)

    def metadata(self) -> dict:
        import os

        # loaded by the worker server (cosim.warm): the I/O kernels, and the recursion's machine code
        compiled = sys.modules.get("controllers.dynamics.compiled")
        warm = "controllers.blocks.native" in sys.modules and bool(compiled and compiled.slotine_li_tick.signatures)
        return {**super().metadata(), "blas": _blas_threads(), "pid": os.getpid(), "warm": warm}


def _blas_threads() -> int:
    """The threads numpy's OpenBLAS runs with in this process (what it read when it loaded)."""
    import ctypes

    import numpy  # noqa: F401 - loads OpenBLAS

    paths = {line.split()[-1] for line in open("/proc/self/maps") if "openblas" in line.lower()}
    for path in paths:
        library = ctypes.CDLL(path)
        for name in ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_", "openblas_get_num_threads"):
            if hasattr(library, name):
                return int(getattr(library, name)())
    pytest.skip("numpy's BLAS is not OpenBLAS here")


@pytest.mark.slow
def test_pool_workers_run_with_one_blas_thread_and_the_parent_environment_is_left_alone(tmp_path, monkeypatch):
    """Each worker's BLAS runs one thread (the count is set before numpy loads there, never in this
    process), and the workers start warm: the block types' compiled kernels already loaded."""
    import os

    from cosim.recorder import load_log

    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)
    probe = '[blocks.probe]\ntype = "tests.test_sweep:BlasProbe"\n'
    path = _study(tmp_path, '[sweep.grid]\n"plant.parameters.m" = [0.5, 1.0, 2.0]', extra=probe)
    before, during = dict(os.environ), []
    result = run_sweep(
        load_sweep(path), tmp_path / "pool", workers=2, progress=lambda *_: during.append(dict(os.environ))
    )
    assert result.failed == 0 and dict(os.environ) == before and all(env == before for env in during)
    probes = [load_log(log).metadata["blocks"]["probe"] for log in (tmp_path / "pool" / "runs").glob("*/pd/log")]
    assert len(probes) == 3 and all(p["blas"] == 1 and p["pid"] != os.getpid() and p["warm"] for p in probes)
    assert _blas_threads() == (os.cpu_count() or 1)  # this process: OpenBLAS's own default, left alone


def test_the_sweep_report_draws_its_figures_in_the_studys_image_format(tmp_path):
    """SVG by default; ``report.images = "pdf"``: PDFs, linked (a page shows no PDF inline)."""
    from cosim.sweep import write_report

    path = _study(tmp_path, '[sweep.grid]\n"plant.parameters.m" = [0.5, 2.0]', extra='[report]\nimages = "pdf"\n')
    result = run_sweep(load_sweep(path), tmp_path / "out")
    assert sorted({p.suffix for p in (tmp_path / "out" / "plots").iterdir()}) == [".pdf"]
    text = (tmp_path / "out" / "sweep.md").read_text()
    assert "](plots/tracking_rms_vs_plant_parameters_m.pdf)" in text and "![" not in text
    assert (tmp_path / "out" / "plots" / "tracking_rms_vs_plant_parameters_m.pdf").read_bytes()[:5] == b"%PDF-"
    default = load_sweep(_study(tmp_path, '[sweep.grid]\n"plant.parameters.m" = [0.5, 2.0]', "svg.toml"))
    (tmp_path / "svg").mkdir()
    write_report(default, result.rows, tmp_path / "svg")
    assert (
        "![tracking_rms against plant.parameters.m](plots/tracking_rms_vs_plant_parameters_m.svg)"
        in (tmp_path / "svg" / "sweep.md").read_text()
    )


def test_the_worker_server_warms_a_first_run_without_a_thread_or_pandas():
    """cosim.warm loads what a worker's first run would load (FMPy's XML parser, the C loop, the
    shipped plants' specs, the shipped robots' base sets, a first Parquet table) and starts no
    thread, since the server forks afterwards, and never imports pandas (0.4 s)."""
    probe = """
import sys, threading
import cosim.warm
from cosim.fmubuild import _SPECS, shipped_plants
from controllers.blocks.adaptive import _derived_from
from controllers.dynamics.robot_files import find_robot
assert threading.active_count() == 1, threading.enumerate()
assert "pandas" not in sys.modules
assert "lxml.etree" in sys.modules
assert (shipped_plants() / "wam4").resolve() in {p.resolve() for p in _SPECS}
assert "base" in _derived_from(find_robot("wam4"))
print("warm")
"""
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "warm", done.stderr[-2000:]
