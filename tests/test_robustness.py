"""Nothing lost, nothing escapes: damaged logs, hostile study files, output folders, interrupts.

Each test here failed on the code before issue 20: a damaged log was audited on what was left,
a case name wrote outside ``--out``, bad numbers and files gave tracebacks, a second ``--case``
replaced the first one's summary, and Ctrl-C left a sweep's run "failed" and its workers running.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import LogDamaged, RecorderError, StudyError
from cosim.recorder import MANIFEST, load_log

from .conftest import ROOT, STUDIES

MSD = STUDIES / "msd_pd.toml"


def cosim(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True, cwd=ROOT, **kw
    )


# --- damaged logs ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def msd_run(tmp_path_factory, _private_fmu_cache):
    """msd_pd's pd case for 10 s, logged in 11 parts of 500 rows."""
    from cosim.runner import run_study
    from cosim.study import load_study

    out = tmp_path_factory.mktemp("msd") / "run"
    run_study(load_study(MSD, ["record.chunk_rows=500"]), out, ["pd"], progress=False, report=False)
    return out


def _swap(log: Path, a: str, b: str) -> None:
    (log / a).rename(log / "swap")
    (log / b).rename(log / a)
    (log / "swap").rename(log / b)


DAMAGE = {
    "last part deleted": (lambda log: (log / "part-00010.parquet").unlink(), "part-00010.parquet is missing"),
    "middle part deleted": (lambda log: (log / "part-00004.parquet").unlink(), "part-00004.parquet is missing"),
    "part truncated": (
        lambda log: os.truncate(log / "part-00003.parquet", 2000),
        r"part-00003.parquet \(t = 3 .. 3.998 s\) has changed or been truncated",
    ),
    "part doubled": (
        lambda log: shutil.copy(log / "part-00003.parquet", log / "part-00011.parquet"),
        "part-00011.parquet is not one the run wrote",
    ),
    "parts reordered": (
        lambda log: _swap(log, "part-00002.parquet", "part-00005.parquet"),
        "part-00002.parquet .* has changed",
    ),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_log_is_refused_naming_the_part(msd_run, tmp_path, damage):
    run = tmp_path / "run"
    shutil.copytree(msd_run, run)
    make, message = DAMAGE[damage]
    make(run / "pd" / "log")
    with pytest.raises(LogDamaged, match=message):
        load_log(run / "pd" / "log")


def test_without_its_manifest_a_doubled_or_reordered_part_still_shows_in_the_ticks(msd_run, tmp_path):
    for damage, message in (
        (lambda log: shutil.copy(log / "part-00003.parquet", log / "part-00011.parquet"), "doubled or out-of-order"),
        (
            lambda log: _swap(log, "part-00002.parquet", "part-00005.parquet"),
            "part-00003.parquet starts at tick 3000, not after",
        ),
    ):
        run = tmp_path / f"run{len(message)}"
        shutil.copytree(msd_run, run)
        (run / "pd" / "log" / MANIFEST).unlink()
        damage(run / "pd" / "log")
        with pytest.raises(LogDamaged, match=message):
            load_log(run / "pd" / "log")


def test_cosim_audit_exits_2_on_a_damaged_or_shortened_log_and_audits_an_intact_one(msd_run, tmp_path):
    intact = cosim("audit", msd_run)
    assert intact.returncode in (0, 1) and "plant_energy" in intact.stdout, intact.stderr
    run = tmp_path / "run"
    shutil.copytree(msd_run, run)
    (run / "pd" / "log" / "part-00010.parquet").unlink()
    (run / "pd" / "log" / MANIFEST).unlink()  # no manifest either: the summary's row count still tells
    done = cosim("audit", run)
    assert done.returncode == 2 and "holds 5000 rows, but" in done.stderr and "Traceback" not in done.stderr


def test_an_intact_log_reads_the_same_with_pandas_beside_its_manifest(msd_run):
    import pandas as pd

    frame = pd.read_parquet(msd_run / "pd" / "log")  # the manifest's "_" keeps it out of the dataset
    log = load_log(msd_run / "pd" / "log")
    assert log.complete and len(frame) == len(log) == 5001
    np.testing.assert_array_equal(frame["plant.x"].to_numpy(), log["plant.x"])


def test_a_failed_part_write_names_its_part_and_time_range(tmp_path, monkeypatch):
    import pyarrow.parquet as pq

    from cosim import Diagram, Master
    from cosim.library import Constant
    from cosim.recorder import Recorder

    d = Diagram()
    d.add(Constant("c", value=[1.0]))
    built = d.build()
    real = pq.write_table

    def write_table(table, where, *args, **kwargs):
        if ".part-00002" in str(where):
            raise OSError(28, "No space left on device")
        return real(table, where, *args, **kwargs)

    monkeypatch.setattr(pq, "write_table", write_table)
    with pytest.raises(RecorderError) as caught, Recorder(tmp_path / "log", built, chunk_rows=10) as recorder:
        Master(built, 1e-3).run(0.1, recorder=recorder)
    message = str(caught.value)
    assert "part-00002.parquet (t = 0.02 .. 0.029 s) failed: No space left on device" in message
    assert caught.value.time == pytest.approx(0.02)  # the part's, not the later tick the run had reached
    assert len(load_log(tmp_path / "log")) == 20  # the parts before it, verified


# --- hostile study files and arguments ------------------------------------------------------------


def _study_with(tmp_path: Path, old: str, new: str) -> Path:
    text = MSD.read_text()
    assert old in text
    path = tmp_path / "hostile.toml"
    path.write_text(text.replace(old, new).replace('fmu = "msd"', f'fmu = "{ROOT / "fmus" / "msd"}"'))
    return path


HOSTILE = {
    "a traversal case name": (
        ("[cases.pd]", '[cases."../../escaped"]'),
        (),
        r"cases.'../../escaped': a case name is letters, digits",
    ),
    "an absolute case name": (("[cases.pd]", '[cases."/tmp/abs"]'), (), r"cases.'/tmp/abs': a case name"),
    "a negative seed": (("seed = 0", "seed = -1"), (), r"study.seed: a whole number from 0 to 2\^63 - 1, got -1"),
    "a nan duration": (("duration = 10.0", "duration = nan"), (), r"study.duration: a finite number"),
    "steps that do not divide": ((), ("study.step=0.0007",), r"study.duration: duration 10.0 s is not a whole"),
    "decimation 0": ((), ("record.decimation=0",), r"record.decimation: must be >= 1, got 0"),
    "a misspelt block in --set": (
        (),
        ("blocks.controler.parameters.kp=3",),
        r"--set blocks.controler.parameters.kp=3: the study has no block 'controler'; did you mean 'controller'",
    ),
    "a 100 000 deep array": (
        ("[study]\n", "[study]\nx = " + "[" * 100_000 + "]" * 100_000 + "\n"),
        (),
        r"nested too deeply",
    ),
}


@pytest.mark.parametrize("case", list(HOSTILE))
def test_a_hostile_study_is_refused_naming_the_file_and_key(tmp_path, case):
    from cosim.study import load_study

    replace, settings, message = HOSTILE[case]
    path = _study_with(tmp_path, *replace) if replace else MSD
    with pytest.raises(StudyError, match=message):
        load_study(path, settings)


def test_errors_of_the_base_tables_are_not_blamed_on_a_case(tmp_path):
    from cosim.study import load_study

    path = _study_with(tmp_path, "[record]\n", "[record]\nsignals = 3\n")
    with pytest.raises(StudyError) as caught:
        load_study(path)
    assert "record.signals" in str(caught.value) and "(in cases." not in str(caught.value)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--case", ""], "no case named ''"),
        (["--out", "{file}"], "is a file, not a folder"),
        (["--out", "/proc/cosim-cannot"], "cannot create the folder"),
        (["--set", "study.duration=1e9"], "the logs would take about"),
        (["--set", "blocks.controller.type=cosim_hostile_module:Block"], "importing module 'cosim_hostile_module'"),
    ],
)
def test_bad_arguments_exit_2_with_a_message_and_no_traceback(tmp_path, arguments, message):
    (tmp_path / "afile").write_text("")
    (tmp_path / "cosim_hostile_module.py").write_text("raise ZeroDivisionError('at import')\n")
    args = [a.replace("{file}", str(tmp_path / "afile")) for a in arguments]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "out")]
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    done = cosim("run", MSD, "--quiet", *args, env=env)
    assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not (tmp_path / "out" / "p").exists() and not (tmp_path / "out" / "pd").exists()  # nothing ran


# --- output folders ------------------------------------------------------------------------------


def test_cases_run_one_by_one_into_one_folder_join_its_summary(tmp_path):
    out = tmp_path / "out"
    for case in ("pd", "p"):
        done = cosim("run", MSD, "--out", out, "--case", case, "--quiet", "--set", "study.duration=2.0")
        assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["cases"]) == ["p", "pd"] and summary["metrics"]["improvement"] > 1.0
    again = cosim("run", MSD, "--out", out, "--case", "pd", "--quiet", "--set", "study.duration=2.0")
    assert again.returncode == 2 and "--force" in again.stderr
    assert json.loads((out / "summary.json").read_text()) == summary  # refused: nothing touched
    forced = cosim("run", MSD, "--out", out, "--case", "pd", "--quiet", "--force", "--set", "study.duration=2.0")
    assert forced.returncode == 0 and "moved the earlier results" in forced.stderr
    assert json.loads((tmp_path / "out.old" / "summary.json").read_text()) == summary
    assert list(json.loads((out / "summary.json").read_text())["cases"]) == ["pd"]


def test_a_folder_of_another_study_is_refused(tmp_path):
    other = tmp_path / "other.toml"
    other.write_text(MSD.read_text().replace('name = "msd_pd"', 'name = "other"'))
    out = tmp_path / "out"
    assert cosim("run", MSD, "--out", out, "--case", "pd", "--quiet", "--set", "study.duration=2.5").returncode == 0
    done = cosim("run", other, "--out", out, "--case", "p", "--quiet", "--set", "study.duration=2.5")
    assert done.returncode == 2 and "holds the results of another study" in done.stderr


def test_a_killed_process_extraction_folder_is_removed_by_the_next_one(tmp_path):
    import tempfile

    from cosim.fmu import files

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = Path(tempfile.gettempdir()) / f"{files.EXTRACTION_PREFIX}{dead.pid}-msd-test"
    stale.mkdir(exist_ok=True)
    mine = Path(tempfile.gettempdir()) / f"{files.EXTRACTION_PREFIX}{os.getpid()}-msd-test"
    mine.mkdir(exist_ok=True)
    files._SWEPT = False
    try:
        assert files.remove_stale_extractions() >= 1
        assert not stale.exists() and mine.exists()  # a live process's folder stays
    finally:
        shutil.rmtree(mine, ignore_errors=True)


# --- interrupts -----------------------------------------------------------------------------------


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (Linux /proc): a pool's server and its workers."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents[int(stat.parent.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def _alive(pids: set[int]) -> set[int]:
    return {pid for pid in pids if Path(f"/proc/{pid}").exists() and "Z" not in _state(pid)}


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"


def _interrupt_after(args: list, delay: float, env=None, children: set | None = None) -> subprocess.CompletedProcess:
    """Run ``cosim ARGS`` and send it SIGINT after ``delay`` s (as a terminal's Ctrl-C would); its
    descendants at that moment are added to ``children``."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    time.sleep(delay)
    if children is not None:
        children |= _descendants(proc.pid)
    proc.send_signal(signal.SIGINT)  # to the parent alone: its workers must stop with it
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(args, proc.returncode, out, err)


def test_a_ctrl_c_inside_a_finalizer_is_delivered_not_lost(monkeypatch):
    """CPython prints and drops a KeyboardInterrupt raised in a finalizer (a weakref callback that
    ran as the signal came): the cosim command delivers it again, so the run stops."""
    import signal as signals

    from cosim.cli import _deliver_interrupts_from_finalizers

    monkeypatch.setattr(sys, "unraisablehook", sys.unraisablehook)  # restored afterwards
    previous = signals.signal(signals.SIGINT, signals.default_int_handler)
    try:
        _deliver_interrupts_from_finalizers()

        class Finalized:
            def __del__(self):
                raise KeyboardInterrupt

        with pytest.raises(KeyboardInterrupt):
            Finalized()  # dropped at once: its __del__ runs, the interrupt is raised again here
            for _ in range(1000):  # within a few ms
                time.sleep(0.001)
    finally:
        signals.signal(signals.SIGINT, previous)


@pytest.mark.slow
def test_ctrl_c_at_random_moments_of_cosim_run_always_leaves_a_summary_and_verified_logs(tmp_path):
    rng = np.random.default_rng(20)
    statuses = set()
    # 60 s of the msd study run in about 3.5 s here (the start-up about 0.5 s): the moments fall in
    # the imports, the runs and their bookkeeping
    for attempt, delay in enumerate(rng.uniform(0.5, 4.0, size=5)):
        out = tmp_path / f"out{attempt}"
        done = _interrupt_after(["run", MSD, "--out", out, "--quiet", "--set", "study.duration=60.0"], delay)
        summary = json.loads((out / "summary.json").read_text())
        statuses.add(summary["status"])
        assert done.returncode == (0 if summary["status"] == "ok" else 1), done.stderr
        assert summary["status"] in ("ok", "interrupted") and "Traceback" not in done.stderr
        for name, case in summary["cases"].items():
            if case.get("rows"):
                assert len(load_log(out / case["log"])) == case["rows"], (attempt, name)
    assert "interrupted" in statuses


SWEEP = '\n[sweep.grid]\n"plant.parameters.m" = [0.5, 1.0, 1.5, 2.0, 2.5]\n'


def _sweep_study(tmp_path: Path) -> Path:
    """Five msd runs long enough (about 20 s on 2 workers here) that an interrupt after 6 s finds
    the pool's server and both workers busy (at 30 s each the sweep had ended by then)."""
    path = tmp_path / "sweep.toml"
    text = MSD.read_text().replace("duration = 10.0", "duration = 90.0")
    path.write_text(text.replace('fmu = "msd"', f'fmu = "{ROOT / "fmus" / "msd"}"') + SWEEP)
    return path


def _table(out: Path):
    import pandas as pd

    table = pd.read_parquet(out / "sweep.parquet")
    return table.drop(columns=[c for c in table.columns if "wall_time" in c]).sort_values("index")


@pytest.mark.slow
@pytest.mark.parametrize("workers", ["1", "2"])
def test_an_interrupted_sweep_stops_at_once_and_resumes_to_the_uninterrupted_table(tmp_path, workers):
    study = _sweep_study(tmp_path)
    whole = cosim("sweep", study, "--out", tmp_path / "whole", "--workers", workers, "--quiet")
    assert whole.returncode == 0, whole.stderr
    start, children = time.perf_counter(), set()
    args = ["sweep", study, "--out", tmp_path / "cut", "--workers", workers, "--quiet"]
    done = _interrupt_after(args, 6.0, children=children)
    assert done.returncode == 1 and "interrupted" in done.stderr and time.perf_counter() - start < 20
    assert len(children) >= (3 if workers == "2" else 0)  # the pool's server and two workers were running
    deadline = time.time() + 10
    while _alive(children) and time.time() < deadline:
        time.sleep(0.1)
    assert not _alive(children)  # no worker runs on
    resumed = cosim("sweep", study, "--out", tmp_path / "cut", "--workers", workers, "--quiet")
    assert resumed.returncode == 0, resumed.stderr  # the run it stopped is not "failed": no --retry-failed
    import pandas as pd

    pd.testing.assert_frame_equal(_table(tmp_path / "cut"), _table(tmp_path / "whole"), check_exact=True)


def test_a_bad_wire_in_the_second_case_is_refused_before_the_first_runs(tmp_path):
    path = _study_with(
        tmp_path,
        '[cases.pd]\ndescription = "proportional-derivative"',
        '[cases.pd]\n[cases.pd.wires]\n"plant.F" = "controler.u"',
    )
    done = cosim("run", path, "--out", tmp_path / "out", "--quiet")
    assert done.returncode == 2 and "controler" in done.stderr, done.stderr
    assert not (tmp_path / "out" / "p" / "log").exists()  # the first case did not run


def test_cosim_audit_refuses_a_run_whose_case_log_is_gone(msd_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(msd_run, run)
    shutil.rmtree(run / "pd" / "log")
    (run / "pd" / "log").mkdir()
    done = cosim("audit", run)
    assert done.returncode == 2 and "case 'pd' recorded 5001 rows, but its log is gone" in done.stderr


def test_a_misspelt_sweep_key_is_refused_before_any_run(tmp_path):
    from cosim.sweep import load_sweep

    path = tmp_path / "sweep.toml"
    path.write_text(MSD.read_text() + '\n[sweep.grid]\n"plant.parameters.mm" = [0.5, 1.0]\n')
    message = r"sweep: run 0 \(plant.parameters.mm=0.5\): .*no variable 'mm'; did you mean 'm'"
    with pytest.raises(StudyError, match=message):
        load_sweep(path)


@pytest.mark.slow
def test_a_killed_pool_sweep_leaves_no_worker_and_resumes_to_the_uninterrupted_table(tmp_path):
    study = _sweep_study(tmp_path)
    args = ["sweep", study, "--workers", "2", "--quiet"]
    assert cosim(*args, "--out", tmp_path / "whole").returncode == 0
    proc = subprocess.Popen([sys.executable, "-m", "cosim", *map(str, args), "--out", str(tmp_path / "cut")], cwd=ROOT)
    time.sleep(6.0)
    children = _descendants(proc.pid)
    proc.kill()  # SIGKILL: no handler runs in the sweep's process
    proc.wait(timeout=30)
    assert len(children) >= 3
    deadline = time.time() + 15
    while _alive(children) and time.time() < deadline:
        time.sleep(0.1)
    assert not _alive(children)  # the server and the workers ended with it
    resumed = cosim(*args, "--out", tmp_path / "cut")
    assert resumed.returncode == 0, resumed.stderr
    import pandas as pd

    pd.testing.assert_frame_equal(_table(tmp_path / "cut"), _table(tmp_path / "whole"), check_exact=True)


class _CtrlCOnClose:
    """A block that sends this process a Ctrl-C when the run closes it (after its case ran)."""

    @staticmethod
    def block_class():
        from cosim.library import Constant

        class CtrlCOnClose(Constant):
            def close(self):
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)  # the handler runs here, in the middle of the closing
                super().close()

        return CtrlCOnClose


CtrlCOnClose = _CtrlCOnClose.block_class()


def test_a_ctrl_c_while_the_runs_are_closed_still_leaves_their_summary(tmp_path):
    """The first case is done and the Ctrl-C comes as its blocks close: the study stops there, its
    summary written with that case complete (a Ctrl-C there used to escape before any summary)."""
    from cosim.runner import run_study
    from cosim.study import load_study

    text = MSD.read_text().replace("duration = 10.0", "duration = 2.5")
    text += '\n[blocks.bell]\ntype = "tests.test_robustness:CtrlCOnClose"\nparameters = { value = 0.0 }\n'
    study = tmp_path / "study.toml"
    study.write_text(text.replace('fmu = "msd"', f'fmu = "{ROOT / "fmus" / "msd"}"'))
    try:
        result = run_study(load_study(study), tmp_path / "out", progress=False, report=False)
    except KeyboardInterrupt:
        pytest.fail("the Ctrl-C escaped run_study: no summary was written")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == result.status == "interrupted"
    assert "after case p ran (its results are complete)" in summary["error"]
    assert {name: case["status"] for name, case in summary["cases"].items()} == {"p": "ok"}
    assert len(load_log(tmp_path / "out" / "p" / "log")) == summary["cases"]["p"]["rows"] == 1251


def test_a_ctrl_c_while_the_study_is_summed_up_is_noted_in_its_summary(tmp_path, monkeypatch):
    """Every case ran; the Ctrl-C comes as the FMU files are released, before the summary is written."""
    from cosim import runner
    from cosim.study import load_study

    close = runner.FmuFiles.close

    def interrupted_close(self):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
        close(self)

    monkeypatch.setattr(runner.FmuFiles, "close", interrupted_close)
    study = load_study(MSD, ["study.duration=2.5"])
    try:
        result = runner.run_study(study, tmp_path / "out", progress=False, report=False)
    except KeyboardInterrupt:
        pytest.fail("the Ctrl-C escaped run_study: no summary was written")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == result.status == "interrupted"
    assert "after the runs (their results are complete)" in summary["error"]
    assert {name: case["status"] for name, case in summary["cases"].items()} == {"p": "ok", "pd": "ok"}
