"""The ``cosim`` command end to end: outputs, exit codes, faults and interrupts."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from cosim import load_log

from .conftest import ROOT, STUDIES


def cosim(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True, cwd=ROOT, **kw
    )


@pytest.mark.slow
def test_run_writes_summary_logs_and_report(tmp_path):
    done = cosim("run", STUDIES / "msd_pd.toml", "--out", tmp_path, "--set", "study.duration=3.0")
    assert done.returncode == 0, done.stderr
    assert "improvement = " in done.stdout
    # each case's verdicts with their figures, value and bound in joules
    lines = [line for line in done.stdout.splitlines() if line.startswith("  audit ")]
    assert len(lines) == 6 and all(" pass: " in line and " J <= " in line for line in lines), lines
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert {"status", "study", "error", "sim_time_s", "wall_time_s", "cases", "metrics", "audits"} <= set(summary)
    assert summary["status"] == "ok" and summary["error"] is None
    assert summary["sim_time_s"] == pytest.approx(6.0)
    assert set(summary["cases"]) == {"p", "pd"}
    assert summary["metrics"]["improvement"] > 1.0
    report = (tmp_path / "report.md").read_text()
    assert "![plant.x](plots/plant_x.svg)" in report and (tmp_path / "plots" / "plant_x.svg").stat().st_size > 1000
    log = load_log(tmp_path / "pd" / "log")
    assert log.t[-1] == pytest.approx(3.0) and log.metadata["case"] == "pd"
    assert log.metadata["blocks"]["plant"]["fmu_sha256"]


def test_profile_prints_where_a_tick_goes_and_keeps_it_in_the_summary(tmp_path):
    done = cosim(
        "run",
        STUDIES / "msd_pd.toml",
        "--out",
        tmp_path,
        "--case",
        "pd",
        "--profile",
        "--quiet",
        "--set",
        "study.duration=3.0",
    )
    assert done.returncode == 0, done.stderr
    assert "real-time factor" in done.stdout and "plant.update" in done.stdout and "master loop" in done.stdout
    profile = json.loads((tmp_path / "summary.json").read_text())["cases"]["pd"]["profile"]
    assert profile["ticks"] == 3001
    assert profile["parts"]["plant.update"]["calls"] == 3000  # the last tick computes outputs only
    assert profile["parts"]["controller.output"]["calls"] == 1501  # period 2


def test_one_case_only_and_unknown_case(tmp_path):
    done = cosim(
        "run", STUDIES / "msd_pd.toml", "--out", tmp_path, "--case", "pd", "--quiet", "--set", "study.duration=2.5"
    )
    assert done.returncode == 0, done.stderr
    assert list(json.loads((tmp_path / "summary.json").read_text())["cases"]) == ["pd"]
    done = cosim("run", STUDIES / "msd_pd.toml", "--out", tmp_path / "x", "--case", "pdd")
    assert done.returncode == 2 and "no case named 'pdd'; did you mean 'pd'" in done.stderr
    assert done.stdout == "" and not (tmp_path / "x").exists()  # nothing run, nothing written


def test_case_repeated_runs_each_named_case(tmp_path):
    done = cosim("run", STUDIES / "msd_pd.toml", "--out", tmp_path, "--case", "pd", "--case", "p", "--case", "pd",
                 "--quiet", "--set", "study.duration=2.5")  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert sorted(json.loads((tmp_path / "summary.json").read_text())["cases"]) == ["p", "pd"]
    assert (tmp_path / "p" / "log").is_dir() and (tmp_path / "pd" / "log").is_dir()


def test_version_names_the_package_python_and_fmpy():
    from importlib.metadata import version

    done = cosim("--version")
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"cosim {version('adaptive-cosim')} (Python ") and "FMPy " in done.stdout


def test_running_the_same_command_twice_keeps_both_runs_in_the_default_folders(tmp_path):
    """The README's first command works when run again: without --out the second run goes to
    results/<study>-2, and the first run's results are untouched."""
    command = [sys.executable, "-m", "cosim", "run", str(STUDIES / "msd_pd.toml"), "--quiet"]
    command += ["--case", "pd", "--set", "study.duration=2.5"]
    first = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    summary = (tmp_path / "results" / "msd_pd" / "summary.json").read_text()
    again = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "results" / "msd_pd" / "summary.json").read_text() == summary
    assert json.loads((tmp_path / "results" / "msd_pd-2" / "summary.json").read_text())["status"] == "ok"


def test_a_used_output_folder_is_refused_and_its_results_kept(tmp_path):
    first = cosim(
        "run", STUDIES / "msd_pd.toml", "--out", tmp_path, "--case", "pd", "--quiet", "--set", "study.duration=2.5"
    )
    assert first.returncode == 0, first.stderr
    summary = (tmp_path / "summary.json").read_text()
    again = cosim("run", STUDIES / "msd_pd.toml", "--out", tmp_path, "--set", "study.duration=2.5")
    assert again.returncode == 2 and f"{tmp_path / 'pd' / 'log'} already holds a log" in again.stderr
    assert again.stdout == "" and (tmp_path / "summary.json").read_text() == summary


def test_metric_window_after_the_end_is_rejected_before_running(tmp_path):
    done = cosim("run", STUDIES / "msd_pd.toml", "--out", tmp_path, "--quiet", "--set", "study.duration=1.0")
    assert done.returncode == 2
    assert "metrics.tracking_rms.start: 2.0 s is after the end of the run (1.0 s)" in done.stderr
    assert not (tmp_path / "p" / "log").exists()


def test_bad_study_is_exit_code_2(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text((STUDIES / "msd_pd.toml").read_text().replace("duration =", "duraton ="))
    done = cosim("run", study, "--out", tmp_path / "out")
    assert done.returncode == 2
    assert "study.duraton: unknown key; did you mean 'duration'" in done.stderr


def _faulty_study(tmp_path, fmu, duration=1.0, chunk_rows=100, **parameters):
    params = ", ".join(f"{k} = {v}" for k, v in parameters.items())
    path = tmp_path / "faulty.toml"
    path.write_text(f"""
[study]
duration = {duration}
step = 0.001
[plant]
fmu = "{fmu}"
parameters = {{ {params} }}
[blocks.u]
type = "Constant"
parameters = {{ value = 1.0 }}
[wires]
"plant.u" = "u.y"
[record]
chunk_rows = {chunk_rows}
""")
    return path


@pytest.mark.parametrize(
    "fault, message",
    [
        ("nan_time", r"signal plant.y became nan at t=0.25 s \(tick 250\)"),
        ("error_time", r"FMU plant returned Error from doStep at t=0.249 s"),
    ],
)
def test_fault_mid_run_is_exit_1_with_the_log_kept(tmp_path, faulty_fmu, fault, message):
    import re

    study = _faulty_study(tmp_path, faulty_fmu[3], **{fault: 0.25})
    done = cosim("run", study, "--out", tmp_path / "out", "--quiet")
    assert done.returncode == 1, done.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and re.search(message, summary["error"])
    assert summary["cases"]["default"]["status"] == "failed"
    log = load_log(tmp_path / "out" / "default" / "log")
    last = 250 if fault == "nan_time" else 249
    assert log.tick[-1] == last and len(log) == last + 1


def _wait_for_parts(folder, timeout=60):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if len(list(folder.glob("part-*.parquet"))) >= 2:
            return
        time.sleep(0.1)
    raise AssertionError("the run wrote no log parts in time")


def test_ctrl_c_stops_cleanly_with_the_log_flushed(tmp_path, faulty_fmu):
    study = _faulty_study(tmp_path, faulty_fmu[3], duration=3600.0, chunk_rows=500)
    # A shell's background job inherits SIGINT ignored; the child must see Ctrl-C as a terminal user would.
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", "run", str(study), "--out", str(tmp_path / "out"), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    _wait_for_parts(tmp_path / "out" / "default" / "log")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "interrupted" and "interrupted by the user" in summary["error"]
    log = load_log(tmp_path / "out" / "default" / "log")
    assert len(log) >= 1000  # two full chunks at least, plus the partial one flushed on Ctrl-C
    assert list(log.tick) == list(range(len(log)))  # nothing lost before the interrupt


def test_a_killed_run_keeps_its_finished_chunks(tmp_path, faulty_fmu):
    study = _faulty_study(tmp_path, faulty_fmu[2], duration=3600.0, chunk_rows=500)
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", "run", str(study), "--out", str(tmp_path / "out"), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    _wait_for_parts(tmp_path / "out" / "default" / "log")
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    log = load_log(tmp_path / "out" / "default" / "log")
    assert len(log) >= 1000 and len(log) % 500 == 0
    assert list(log.tick) == list(range(len(log)))


def test_fmu_info_build_and_validate(tmp_path, msd_fmu):
    done = cosim("fmu", "info", msd_fmu[2], "--json")
    assert done.returncode == 0, done.stderr
    info = json.loads(done.stdout)
    assert info["fmi_version"] == "2.0"
    assert [(p["name"], p["unit"]) for p in info["inputs"]] == [("F", "N")]
    assert {p["name"] for p in info["parameters"]} == {"m", "k", "c", "x0", "v0"}
    assert info["feedthrough"] is False and info["feedthrough_rule"] == (
        "every output lists its dependencies, and none is an input"
    )
    text = cosim("fmu", "info", msd_fmu[3]).stdout
    assert "F                size 1   [N]" in text
    assert "direct feedthrough: no (every output lists its dependencies, and none is an input)" in text
    done = cosim("fmu", "build", "msd", "--out", tmp_path, "--fmi-version", "2")
    assert done.returncode == 0, done.stderr
    built = tmp_path / "msd_fmi2.fmu"
    assert cosim("fmu", "validate", built).stdout.strip().endswith("valid")


def test_a_closed_pipe_ends_cosim_quietly(msd_fmu):
    """``cosim fmu info X | true``: the reader is gone before the first line; no traceback reaches the user."""
    command = f"{sys.executable} -m cosim fmu info {msd_fmu[3]} | true"
    done = subprocess.run(command, shell=True, capture_output=True, text=True, cwd=ROOT)
    assert done.stderr == "", done.stderr


def test_a_ctrl_c_once_the_command_has_finished_does_not_kill_the_exit():
    """After main() returns, its outcome is written: a Ctrl-C in the process's last moments is ignored
    (it used to end a finished run with exit status -2 instead of 0)."""
    code = (
        "import os, signal, sys, time\n"
        "from cosim.cli import main\n"
        "sys.argv = ['cosim', 'blocks', '--json']\n"
        "status = main()\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "time.sleep(0.2)\n"
        "print('exited with', status, file=sys.stderr)\n"
        "sys.exit(status)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0 and "exited with 0" in done.stderr, (done.returncode, done.stderr[-500:])
