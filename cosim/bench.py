"""Benchmark: the master's per-tick cost against FMPy on the same FMU, and the Figure-5 real-time factor.

``python -m cosim.bench [--json FILE] [--msd]`` measures, in one process:

- ``master_tick_us``: a whole master tick stepping the WAM plant FMU alone
  (a constant torque input, every output recorded, the NaN check), per
  communication step of 0.25 ms;
- ``fmpy_step_us``: ``fmpy.simulate_fmu`` on the same FMU file with the same
  communication step, recording every output, per step;
- ``ratio_vs_fmpy``: their ratio;
- ``libcosim_step_us``, ``master_fmi2_tick_us`` and ``ratio_vs_libcosim``: the
  same against libcosim (the Open Simulation Platform's C++ master, FMI 2.0
  only, so both run the plant's FMI 2.0 build), pinned to one core (its
  worker thread otherwise costs about a context switch per step here), its
  time-series observer on every output; skipped if libcosimpy is absent;
- ``fig5_real_time_factor``: simulated over wall time of the Figure-5
  study's two cases (P.D. and adaptive, the full plant at 4 kHz I/O), each
  case's master run with its recorder; ``fig5_study_wall_s`` is the whole
  study, audits and metrics included;
- ``fig5_profile_us_per_tick``: where a tick of the adaptive case goes
  (:class:`cosim.master.TickProfile`, which runs every block from Python);
  ``fig5_tick_python_loop_us``: the tick with every block called from
  Python (``fused=False``), beside ``fig5_tick_us`` in the fused C loop
  (:mod:`cosim.fused`, ``fig5_fused``), each the best of five runs;
- ``plant_step_us``, ``plant_step_reference_us`` and
  ``plant_step_ratio_vs_reference``: the WAM plant's bare ``doStep`` loop
  at its default integration (one fifth-order sub-step, two where a joint
  is within its Coulomb friction's smoothing; the current loop in closed
  form) and at the reference (5 RK4 sub-steps, the loop's lag integrated),
  each run from the same start, the ratio the median over nine pairs of
  each pair's ratio (``..._each``; ``..._best``: the best over the best);
  ``fig5_tick_over_plant_step``: the Figure-5 tick (the two cases' ticks
  alone, their set-up excluded) over the default's bare step with one
  sub-step at every step, timed over as many steps just before it, the
  median over five repeats (``fig5_tick_us`` and ``fig5_plant_step_us``:
  the best of each);
- ``plant_accuracy_*``: Figure 5 on the unquantized loop at the default
  integration against the reference at half its step: the largest relative
  metric difference, the motor angles' largest difference in resolver
  counts and both energy residuals (``fig5_energy_residual_J`` is the
  study's own);
- ``startup_ratio``: a whole ``cosim run`` process of a 0.01 s msd study
  over ``python -c "import numpy, fmpy"``, both fresh processes, the
  median over nine alternated pairs of each pair's ratio (each in
  ``startup_ratio_each``; ``startup_ratio_best``: the best run over the best
  peer, ``startup_run_s`` over ``startup_import_s``).

With ``--memory`` it also measures the peak RSS of the whole Figure-5 study
(``cosim run``, report included) at 10 s and 60 s: ``rss_ratio_60s_vs_10s``.
With ``--sweep`` it also runs an 8-run sweep (the payload sweep, 3 s
each) on 1 worker and a 2-process pool, once to warm up and then four times
in alternation, then on 1 worker and a 2-worker Dask ``LocalCluster`` the
same (the pool runs with no idle cluster beside it): best wall times, ``pool_speedup`` and ``dask_speedup``
(each attempt's in ``*_each``) and whether the tables agree. With ``--msd`` it also
times, on the mass-spring-damper FMU (FMI 2.0 and 3.0), FmuBlock's own path
against FMPy's ``setReal/doStep/getReal`` wrappers and ``simulate_fmu``.
Every time is the best of several repeats, and the start-up and tick ratios
are medians of paired repeats: this machine's timings vary by tens of per
cent from run to run.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from .block import RunContext
from .diagram import Diagram
from .fmu import FmuBlock
from .fmubuild import build_fmu, shipped_plants
from .library import Constant
from .master import Master

H = 1e-3
ROOT = Path(__file__).resolve().parent.parent


def _best(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def bench_fmublock(fmu: Path, ticks: int) -> tuple[float, float]:
    """Per-step seconds of FmuBlock's hot path and of a whole master tick."""
    d = Diagram()
    block = d.add(FmuBlock("plant", fmu))
    d.add(Constant("f", value=1.0, unit="N"))
    d.connect("f.y", "plant.F")
    master = Master(d, H)
    u, y = master.built.inputs["plant"], master.built.outputs["plant"]
    master.built.outputs["f"].y[0] = 1.0

    def loop():
        block.reset(RunContext(0.0, H, H, np.random.default_rng(0)))
        update, output = block.update, block.output
        for k in range(ticks):
            t = k * H
            update(t, u)
            output(t + H, u, y)

    per_step = _best(loop) / ticks
    whole = _best(lambda: master.run(ticks * H)) / ticks
    block.close()
    return per_step, whole


def bench_fmpy_wrappers(fmu: Path, version: int, ticks: int) -> float:
    """Per-step seconds of FMPy's high-level set/doStep/get."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(fmu))
    unzip = extract(str(fmu))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    vr_in, vr_out = [vrs["F"]], [vrs[n] for n in ("x", "v", "E", "W", "D")]
    cls = FMU2Slave if version == 2 else FMU3Slave
    slave = cls(
        guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench"
    )
    slave.instantiate()
    set_, get_ = (slave.setReal, slave.getReal) if version == 2 else (slave.setFloat64, slave.getFloat64)

    def loop():
        slave.reset()
        if version == 2:
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
        else:
            slave.enterInitializationMode(startTime=0.0)
        slave.exitInitializationMode()
        for k in range(ticks):
            set_(vr_in, [1.0])
            slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            get_(vr_out)

    per_step = _best(loop) / ticks
    slave.terminate()
    slave.freeInstance()
    return per_step


def bench_simulate_fmu(fmu: Path, ticks: int) -> float:
    """Per-step seconds of ``fmpy.simulate_fmu`` over the same steps."""
    from fmpy import simulate_fmu

    def run():
        simulate_fmu(
            str(fmu),
            stop_time=ticks * H,
            step_size=H,
            output_interval=H,
            start_values={"F": 1.0},
            output=["x", "v", "E", "W", "D"],
        )

    return _best(run, repeats=3) / ticks


WAM_STEP = 2.5e-4


def _held_wam(fmu: Path, parameters: dict, torque: list[float]):
    """The WAM plant FMU with those parameters and a constant motor torque command: built, and its block."""
    d = Diagram()
    block = d.add(FmuBlock("plant", fmu, parameters=parameters))
    d.add(Constant("hold", value=torque, unit="N.m"))
    d.connect("hold.y", "plant.tau_cmd")
    return d.build(), block


def wam_master_run(fmu: Path, ticks: int):
    """A callable running the master over ``ticks`` WAM steps, every output recorded; and a closer."""
    import tempfile

    from .recorder import Recorder

    built, block = _held_wam(fmu, {}, [0.0] * 4)

    def run():
        with tempfile.TemporaryDirectory() as folder:
            with Recorder(Path(folder) / "log", built, ["plant.*"], 1) as recorder:
                Master(built, WAM_STEP).run(ticks * WAM_STEP, recorder)

    return run, block.close


def wam_fmpy_run(fmu: Path, ticks: int):
    """A callable running ``fmpy.simulate_fmu`` on the same FMU and step, recording every output; and a closer."""
    import shutil

    from fmpy import extract, read_model_description, simulate_fmu

    md = read_model_description(str(fmu))
    unzipped = extract(str(fmu))  # once, as FmuBlock does: the unzip is not part of a step

    def run():
        simulate_fmu(
            unzipped, stop_time=ticks * WAM_STEP, step_size=WAM_STEP, output_interval=WAM_STEP, model_description=md
        )

    return run, lambda: shutil.rmtree(unzipped, ignore_errors=True)


def wam_libcosim_run(fmu: Path, ticks: int):
    """A callable running libcosim over the same WAM steps, every output observed, pinned to one core."""
    import os

    from fmpy import read_model_description
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    outputs = [v.valueReference for v in read_model_description(str(fmu)).modelVariables if v.causality == "output"]

    def run():
        cores = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {min(cores)})  # libcosim's threads start below and inherit it
        try:
            execution = CosimExecution.from_step_size(step_size=int(round(WAM_STEP * 1e9)))
            index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="plant"))
            observer = CosimObserver.create_time_series(buffer_size=ticks + 1)
            execution.add_observer(observer=observer)
            for reference in outputs:
                observer.start_time_series(index, reference, CosimVariableType.REAL)
            execution.simulate_until(target_time=int(round(ticks * WAM_STEP * 1e9)))
        finally:
            os.sched_setaffinity(0, cores)

    return run, lambda: None


def _alternate(pairs, ticks: int, repeats: int) -> list[float]:
    """Best per-step seconds of each ``(run, close)``, timed in alternation.

    Alternating puts every peer through the same slow and fast spells of a
    shared machine, so their ratios are steadier than any one time.
    """
    best = [np.inf] * len(pairs)
    try:
        for _ in range(repeats):
            for i, (fn, _) in enumerate(pairs):
                start = time.perf_counter()
                fn()
                best[i] = min(best[i], time.perf_counter() - start)
    finally:
        for _, close in pairs:
            close()
    return [b / ticks for b in best]


# The WAM plant's first integration, before its current loop was solved in closed form and before
# the fifth-order sub-step: the loop's lag integrated with everything else by 5 RK4 sub-steps per
# 0.25 ms, as many at every step (the reference of plant_step_ratio).
REFERENCE_INTEGRATION = {
    "internal_step": 5e-5,
    "internal_order": 4.0,
    "friction_substep_band": 0.0,
    "current_loop_exact": 0.0,
}
FIG5_START = {"q0": [0.0, 0.6, 0.0, 1.6], "start_in_equilibrium": 1.0}


def plant_step_run(fmu: Path, parameters: dict, ticks: int):
    """A callable running the plant FMU's bare ``doStep`` loop over ``ticks`` steps, and a closer.

    The call is FmuBlock's own (one ctypes call on preallocated arguments), a
    command held, nothing set, read or recorded: the plant's own cost per step.
    Each run resets the plant to the same start and returns the loop's own
    seconds: the default integration's cost depends on the motion (a step in
    the friction band takes two sub-steps), so every run times the same steps.
    """
    built, block = _held_wam(fmu, {**FIG5_START, **parameters}, [0.2, -0.3, 0.1, 0.05])

    def run() -> float:
        Master(built, WAM_STEP).run(WAM_STEP)  # reset, initialised and stepped once; left open
        step, component, tail, t, dt = block._step_fn, block._comp, block._step_tail, block._t, block._dt
        t.value += WAM_STEP
        start = time.perf_counter()
        for _ in range(ticks):
            if step(component, t, dt, *tail):
                raise SystemExit(f"error: the plant's doStep failed at t={t.value:g} s")
            t.value += WAM_STEP
        return time.perf_counter() - start

    return run, block.close


def bench_plant_step(fmu: Path, ticks: int, pairs: int = 9) -> dict:
    """The plant's bare step at its default integration and at the reference one, in pairs.

    ``plant_step_ratio_vs_reference`` is the median over ``pairs`` of each pair's ratio (each in
    ``..._each``; which of the two runs first alternates), so that both sides of a ratio see the
    same moments of the host, whose speed swings by up to 2x within seconds here;
    ``..._best`` is the best default over the best reference, the estimator before 2026-12-24.
    """
    import statistics

    default_run, close_default = plant_step_run(fmu, {}, ticks)
    reference_run, close_reference = plant_step_run(fmu, REFERENCE_INTEGRATION, ticks)
    defaults, references = [], []
    try:
        for pair in range(pairs):
            if pair % 2:
                references.append(reference_run())
                defaults.append(default_run())
            else:
                defaults.append(default_run())
                references.append(reference_run())
    finally:
        close_default()
        close_reference()
    each = [d / r for d, r in zip(defaults, references, strict=True)]
    return {
        "plant_step_us": min(defaults) / ticks * 1e6,
        "plant_step_reference_us": min(references) / ticks * 1e6,
        "plant_step_ratio_vs_reference": statistics.median(each),
        "plant_step_ratio_vs_reference_best": min(defaults) / min(references),
        "plant_step_ratio_vs_reference_each": each,
    }


def bench_plant_accuracy() -> dict:
    """Figure 5 (pd and adaptive, 10 s) at the plant's default integration against the reference's
    at half its step (2.5e-5 s), on the smooth loop: the resolvers unquantized, since the quantized
    loop's metrics move by per cents when q0 moves by 1e-12 rad (fmus/wam4/robot.toml).

    Returns the largest relative difference of any metric (the energy residual aside), the largest
    difference of the motor angles over the run in resolver counts, and the energy residuals.
    """
    import tempfile
    import tomllib

    from .recorder import load_log
    from .runner import run_study
    from .study import load_study

    counts = tomllib.loads((shipped_plants() / "wam4" / "robot.toml").read_text())["sensor"]["resolver_counts"]
    fine = {**REFERENCE_INTEGRATION, "internal_step": REFERENCE_INTEGRATION["internal_step"] / 2}
    runs = {}
    with tempfile.TemporaryDirectory() as out:
        for label, parameters in (("default", {}), ("reference", fine)):
            settings = ["plant.parameters.quantize=0", *(f"plant.parameters.{k}={v}" for k, v in parameters.items())]
            study = load_study(ROOT / "studies" / "fig5_joint_sine.toml", settings)
            result = run_study(study, Path(out) / label, cases=["pd", "adaptive"], progress=False, report=False)
            if result.error is not None:
                raise SystemExit(f"error: the Figure-5 accuracy run ({label}) failed: {result.error}")
            runs[label] = {
                case: (dict(c.metrics), load_log(Path(out) / label / c.log)["plant.theta_m"])
                for case, c in result.cases.items()
            }
    metric_rel, angle = 0.0, 0.0
    for case, (metrics, theta) in runs["default"].items():
        ref_metrics, ref_theta = runs["reference"][case]
        for key, value in metrics.items():
            if key != "energy_residual":
                a, b = np.ravel(np.asarray(value, float)), np.ravel(np.asarray(ref_metrics[key], float))
                metric_rel = max(metric_rel, float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))))
        angle = max(angle, float(np.max(np.abs(theta - ref_theta))))
    return {
        "plant_accuracy_metric_rel": metric_rel,
        "plant_accuracy_counts": angle / (2 * np.pi / counts),
        "plant_accuracy_energy_residual_J": max(abs(m["energy_residual"]) for m, _ in runs["default"].values()),
        "plant_accuracy_energy_residual_reference_J": max(
            abs(m["energy_residual"]) for m, _ in runs["reference"].values()
        ),
    }


def bench_wam(fmu: Path, ticks: int, repeats: int = 7) -> tuple[float, float]:
    """Best per-step seconds of the master and of simulate_fmu, timed in alternation."""
    master, fmpy_step = _alternate([wam_master_run(fmu, ticks), wam_fmpy_run(fmu, ticks)], ticks, repeats)
    return master, fmpy_step


def bench_wam_libcosim(ticks: int, repeats: int = 5) -> dict | None:
    """The master and libcosim on the WAM's FMI 2.0 build, in alternation; None without libcosimpy."""
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        return None
    fmu = build_fmu(shipped_plants() / "wam4", 2)
    master, peer = _alternate([wam_master_run(fmu, ticks), wam_libcosim_run(fmu, ticks)], ticks, repeats)
    return {"master_fmi2_tick_us": master * 1e6, "libcosim_step_us": peer * 1e6, "ratio_vs_libcosim": master / peer}


def bench_fig5(fmu: Path, repeats: int = 5) -> dict:
    """Real-time factor of the Figure-5 study's P.D. and adaptive cases, and a profile of an adaptive tick.

    The plant FMU's bare step (``fmu``, one sub-step at every step) is timed over as many steps as a
    case has, just before each repeat of the cases' ticks, so that both sides of a repeat's ratio see
    the same moments of the host (whose speed swings by up to 2x within seconds here);
    ``fig5_tick_over_plant_step`` is the median
    of the ``repeats`` ratios (each in ``..._each``; ``..._best``, the best tick over the best bare
    step, the estimator before 2026-12-24, which pairs moments seconds apart).
    """
    import statistics
    import tempfile

    from .runner import run_study
    from .study import load_study

    study = load_study(ROOT / "studies" / "fig5_joint_sine.toml")
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        result = run_study(study, Path(out) / "run", cases=["pd", "adaptive"], progress=False, report=False)
        wall = time.perf_counter() - start
        if result.error is not None:
            raise SystemExit(f"error: the Figure-5 study failed: {result.error}")
        cases = result.cases
        # Five repeats, each the plant's bare step over as many ticks as a case has (the same span of
        # the host's swings) just before the two cases' ticks, fused and then every block from Python.
        case_ticks = round(max(c.sim_time_s for c in cases.values()) / WAM_STEP)
        best = {"fused": {}, "python": {}}
        # The bare step with one sub-step at every step, the least the default integration's step
        # costs: the held command's loop spends 17 % of its first 5 s in the friction band, which
        # takes two sub-steps, against 1.8 % of Figure 5's own steps (fmus/wam4/robot.toml).
        bare, close = plant_step_run(fmu, {"friction_substep_band": 0.0}, case_ticks)
        bare_each, ratio_each = [], []
        for repeat in range(repeats):
            bare_each.append(bare() / case_ticks)
            for mode, fused in (("fused", None), ("python", False)):
                again = run_study(study, Path(out) / f"{mode}{repeat}", ["pd", "adaptive"], False, False, fused=fused)
                for name, case in again.cases.items():
                    best[mode][name] = min(best[mode].get(name, float("inf")), case.loop_time_s)
                if mode == "fused":
                    tick = sum(c.loop_time_s for c in again.cases.values()) / (len(again.cases) * case_ticks)
                    ratio_each.append(tick / bare_each[-1])
        close()
        profiled = run_study(
            study, Path(out) / "profile", cases=["adaptive"], progress=False, report=False, profile=True
        )
    simulated = sum(c.sim_time_s for c in cases.values())
    master_wall = sum(c.wall_time_s for c in cases.values())
    best_tick = sum(best["fused"].values()) / (simulated / WAM_STEP)  # the ticks alone: no set-up, no reduction
    python_wall = sum(best["python"].values())
    return {
        "fig5_fused": all(c.fused for c in cases.values()),
        "fig5_tick_python_loop_us": python_wall / (simulated / WAM_STEP) * 1e6,
        "fig5_real_time_factor": simulated / master_wall,
        "fig5_simulated_s": simulated,
        "fig5_master_wall_s": master_wall,
        "fig5_study_wall_s": wall,
        "fig5_tick_us": best_tick * 1e6,
        "fig5_plant_step_us": min(bare_each) * 1e6,
        "fig5_tick_over_plant_step": statistics.median(ratio_each),
        "fig5_tick_over_plant_step_best": best_tick / min(bare_each),
        "fig5_tick_over_plant_step_each": ratio_each,
        "fig5_energy_residual_J": max(abs(c.metrics["energy_residual"]) for c in cases.values()),
        "fig5_profile_us_per_tick": dict(profiled.cases["adaptive"].profile),
    }


def bench_startup(pairs: int = 9) -> dict:
    """A whole ``cosim run`` process of a 0.01 s msd study over ``python -c "import numpy, fmpy"``.

    Both run as fresh processes, in ``pairs`` alternated pairs (a run, then the peer), after one
    warm-up run of each (the FMU built and cached, the bytecode compiled). ``startup_ratio`` is the
    median of the pairs' ratios: this machine's speed swings by half within seconds, and a pair's two
    processes, back to back, see nearly the same speed, where the best of each can come from moments
    far apart (``startup_ratio_best``, the best run over the best peer, for comparison; it was the
    key's estimator before 2026-12-24). ``PYTHONDONTWRITEBYTECODE`` is cleared for them: an installed
    package has its bytecode, and a process that compiles every module of the engine again (about
    0.2 s here) measures the machine's setting, not the start-up.
    """
    import os
    import statistics
    import subprocess
    import sys
    import tempfile

    peer = [sys.executable, "-c", "import numpy, fmpy"]
    study = ["run", str(ROOT / "studies" / "msd_pd.toml"), "--set", "study.duration=0.01"]
    study += ["--set", "metrics.tracking_rms.start=0.0"]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    with tempfile.TemporaryDirectory() as out:
        runs = iter(range(1_000_000))

        def timed(command: list[str]) -> float:
            start = time.perf_counter()
            subprocess.run(command, check=True, capture_output=True, env=env)
            return time.perf_counter() - start

        def run() -> list[str]:  # each run its own result folder
            return [sys.executable, "-m", "cosim", *study, "--out", str(Path(out) / f"run{next(runs)}")]

        timed(run()), timed(peer)
        measured = [(timed(run()), timed(peer)) for _ in range(pairs)]
    best_run, best_peer = min(r for r, _ in measured), min(p for _, p in measured)
    ratios = [r / p for r, p in measured]
    return {
        "startup_run_s": best_run,
        "startup_import_s": best_peer,
        "startup_ratio": statistics.median(ratios),
        "startup_ratio_best": best_run / best_peer,
        "startup_ratio_each": ratios,
    }


def peak_rss_mb(command: list[str]) -> tuple[float, int]:
    """Peak resident memory (MB) of a command run as a child of a fresh watcher process of its own
    (getrusage's RUSAGE_CHILDREN keeps the largest child it has waited for), and its exit status."""
    import subprocess
    import sys

    watcher = (
        "import resource, subprocess, sys; done = subprocess.run(sys.argv[1:], capture_output=True); "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, done.returncode)"
    )
    done = subprocess.run([sys.executable, "-c", watcher, *command], check=True, capture_output=True, text=True)
    kib, status = done.stdout.split()[-2:]
    return int(kib) / 1024, int(status)  # ru_maxrss is in KiB on Linux


def bench_memory(durations: tuple[float, float] = (10.0, 60.0)) -> dict:
    """Peak RSS of the whole Figure-5 study (``cosim run``: every case, metrics, audits, report) at two
    durations; ``rss_ratio_60s_vs_10s`` their ratio."""
    import sys
    import tempfile

    peaks, statuses = {}, {}
    with tempfile.TemporaryDirectory() as out:
        for duration in durations:
            run = [sys.executable, "-m", "cosim", "run", str(ROOT / "studies" / "fig5_joint_sine.toml")]
            run += ["--set", f"study.duration={duration:g}", "--out", str(Path(out) / f"d{duration:g}"), "--quiet"]
            peaks[duration], statuses[duration] = peak_rss_mb(run)
            if statuses[duration] not in (0, 3):  # 3: it ran to the end, an audit gave an unexpected verdict
                raise SystemExit(f"error: the Figure-5 study at {duration:g} s exited with {statuses[duration]}")
    short, long = durations
    return {
        f"rss_fig5_{short:g}s_mb": peaks[short],
        f"rss_fig5_{long:g}s_mb": peaks[long],
        f"rss_ratio_{long:g}s_vs_{short:g}s": peaks[long] / peaks[short],
        f"rss_fig5_{long:g}s_exit": statuses[long],
    }


SWEEP_STUDY = """[study]
extends = "{base}"
duration = 3.0
[sweep]
cases = ["pd", "adaptive"]
[sweep.grid]
"plant.parameters.payload_mass" = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
"""


def bench_sweep(workers: int = 2, repeats: int = 4) -> dict:
    """An 8-run sweep (the payload sweep, 3 s each) on 1 worker, a local pool and a Dask LocalCluster.

    1 worker and the pool run once untimed (the pool's server starts and warms,
    about 1.5 s once per process; the Dask workers import the engine on their
    first run) and then ``repeats`` times in alternation, then, with the
    cluster up, 1 worker and Dask the same; each keeps its best wall time (this
    machine's speed drifts by a third from one minute to the next: a best of
    two was often one slow minute against a fast one). The pool runs with no
    cluster beside it, as ``cosim sweep --workers`` does: an idle
    LocalCluster's heartbeats and memory monitors take about an eighth of a
    core (4.9 % in the scheduler's process, 3.4-3.5 % in each worker,
    measured), which the pool's two busy workers would pay for and a single
    worker, with a core to spare, would not. Returns the times, the speed-ups
    over 1 worker (with each attempt's, over the 1-worker run just before it)
    and whether the tables' metrics are identical.
    """
    import tempfile

    import pandas as pd

    from .sweep import dask_worker_settings, load_sweep, run_sweep, worker_environment

    best: dict[str, float] = {}
    each: dict[str, list[float]] = {"pool": [], "dask": []}
    tables = {}
    with tempfile.TemporaryDirectory() as folder:
        study = Path(folder) / "sweep8.toml"
        study.write_text(SWEEP_STUDY.format(base=ROOT / "studies" / "payload_sweep.toml"))

        def alternate(label: str, options: dict) -> None:
            """Once untimed, then ``repeats`` times: the sweep on 1 worker, then on ``label``'s workers."""
            for attempt in range(-1, repeats):
                walls = {}
                for name, chosen in (("one", {}), (label, options)):
                    target = Path(folder) / f"{name}-{label}{attempt}"
                    result = run_sweep(load_sweep(study), target, **chosen)
                    if result.failed or result.ran != 8:
                        raise SystemExit(
                            f"error: the benchmark sweep on '{name}' ran {result.ran} runs, {result.failed} failed"
                        )
                    walls[name] = result.wall_time_s
                    tables[name] = pd.read_parquet(target / "sweep.parquet").drop(columns=["wall_time_s"])
                if attempt < 0:
                    continue
                best[f"one_beside_{label}"] = min(best.get(f"one_beside_{label}", float("inf")), walls["one"])
                best[label] = min(best.get(label, float("inf")), walls[label])
                each[label].append(walls["one"] / walls[label])

        alternate("pool", {"workers": workers})
        # Its workers start with one BLAS thread each, as cosim sweep's own pool does, and without
        # Dask's trim threshold (cosim.sweep.dask_worker_settings), as the README says to start them.
        from distributed import LocalCluster

        cluster_options = {"threads_per_worker": 1, "processes": True, "dashboard_address": None}
        with dask_worker_settings():
            cluster = LocalCluster(n_workers=workers, env=worker_environment(), **cluster_options)
        with cluster:
            alternate("dask", {"scheduler": cluster.scheduler_address})
    out = {
        "sweep_one_wall_s": min(best["one_beside_pool"], best["one_beside_dask"]),
        "sweep_pool_wall_s": best["pool"],
        "sweep_dask_wall_s": best["dask"],
        "pool_speedup": best["one_beside_pool"] / best["pool"],
        "dask_speedup": best["one_beside_dask"] / best["dask"],
    }
    out["pool_speedup_each"], out["dask_speedup_each"] = each["pool"], each["dask"]
    out["sweep_tables_identical"] = bool(tables["one"].equals(tables["pool"]) and tables["one"].equals(tables["dask"]))
    return out


def bench_msd(ticks: int) -> dict:
    """FmuBlock against FMPy's wrappers and simulate_fmu on the mass-spring-damper FMU."""
    results = {}
    for version in (2, 3):
        fmu = build_fmu(shipped_plants() / "msd", version)
        block, master = bench_fmublock(fmu, ticks)
        wrappers = bench_fmpy_wrappers(fmu, version, ticks)
        simulate = bench_simulate_fmu(fmu, ticks)
        results[f"fmi{version}"] = {
            "fmublock_us": block * 1e6,
            "fmpy_wrappers_us": wrappers * 1e6,
            "simulate_fmu_us": simulate * 1e6,
            "master_tick_us": master * 1e6,
            "ratio_wrappers_vs_fmublock": wrappers / block,
            "ratio_simulate_fmu_vs_fmublock": simulate / block,
        }
    return results


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark and print its figures."""
    from .master import profile_table

    p = argparse.ArgumentParser(prog="python -m cosim.bench", description=__doc__.split("\n")[0])
    p.add_argument("--ticks", type=int, default=20_000, help="WAM steps per timed run (default 20000 = 5 s)")
    p.add_argument("--json", help="also write the figures to this file")
    p.add_argument("--msd", action="store_true", help="also time FmuBlock against FMPy's wrappers on the msd FMU")
    p.add_argument(
        "--memory", action="store_true", help="also measure the Figure-5 study's peak RSS at 10 s and 60 s (~2 min)"
    )
    p.add_argument(
        "--sweep",
        action="store_true",
        help="also time an 8-run sweep on 1 worker, 2 pool workers and a 2-worker Dask LocalCluster",
    )
    args = p.parse_args(argv)
    fmu = build_fmu(shipped_plants() / "wam4", 3)
    master, fmpy_step = bench_wam(fmu, args.ticks)
    results = {"master_tick_us": master * 1e6, "fmpy_step_us": fmpy_step * 1e6, "ratio_vs_fmpy": master / fmpy_step}
    results.update(bench_fig5(fmu))
    print(
        f"WAM plant FMU alone, per 0.25 ms step (best of 7 x {args.ticks} steps, alternating; every output recorded):"
    )
    print(f"  master tick          {results['master_tick_us']:8.2f} us")
    print(f"  fmpy.simulate_fmu    {results['fmpy_step_us']:8.2f} us")
    print(f"  ratio_vs_fmpy        {results['ratio_vs_fmpy']:8.3f}")
    versus_libcosim = bench_wam_libcosim(args.ticks)
    if versus_libcosim is None:
        print("  libcosim             not installed (pip install libcosimpy): no peer row")
    else:
        results.update(versus_libcosim)
        print("The same on the FMI 2.0 build against libcosim (pinned to one core; every output observed):")
        print(f"  master tick          {results['master_fmi2_tick_us']:8.2f} us")
        print(f"  libcosim             {results['libcosim_step_us']:8.2f} us")
        print(f"  ratio_vs_libcosim    {results['ratio_vs_libcosim']:8.3f}")
    print(
        f"Figure 5 (pd + adaptive, {results['fig5_simulated_s']:g} s simulated): master runs "
        f"{results['fig5_master_wall_s']:.2f} s, whole study {results['fig5_study_wall_s']:.2f} s; "
        f"fig5_real_time_factor = {results['fig5_real_time_factor']:.2f}"
    )
    print(
        f"Figure-5 tick: fused loop {results['fig5_tick_us']:.2f} us (fused: {results['fig5_fused']}), every block "
        f"from Python {results['fig5_tick_python_loop_us']:.2f} us"
    )
    print("Where an adaptive-case tick goes in the Python loop (the profile times each call from Python):")
    print(profile_table(results["fig5_profile_us_per_tick"]))
    results.update(bench_plant_step(fmu, args.ticks))
    print(
        f"The plant's bare doStep per 0.25 ms (9 pairs of {args.ticks} steps from the same start; bests): default "
        f"integration {results['plant_step_us']:.2f} us, the 5-sub-step RK4 reference "
        f"{results['plant_step_reference_us']:.2f} us; plant_step_ratio_vs_reference = "
        f"{results['plant_step_ratio_vs_reference']:.3f} (median of the pairs: "
        f"{', '.join(f'{x:.3f}' for x in results['plant_step_ratio_vs_reference_each'])}; best over best "
        f"{results['plant_step_ratio_vs_reference_best']:.3f})"
    )
    print(
        f"Figure-5 tick {results['fig5_tick_us']:.2f} us over the bare step timed beside it "
        f"{results['fig5_plant_step_us']:.2f} us (bests); fig5_tick_over_plant_step = "
        f"{results['fig5_tick_over_plant_step']:.2f} (median of the repeats: "
        f"{', '.join(f'{x:.2f}' for x in results['fig5_tick_over_plant_step_each'])}; best over best "
        f"{results['fig5_tick_over_plant_step_best']:.2f})"
    )
    results.update(bench_plant_accuracy())
    print(
        "Accuracy of the default integration, Figure 5 unquantized against the reference at half its step: "
        f"metrics within {results['plant_accuracy_metric_rel']:.1e} (relative), motor angles within "
        f"{results['plant_accuracy_counts']:.4f} resolver counts; energy residual "
        f"{results['plant_accuracy_energy_residual_J']:.1e} J (reference "
        f"{results['plant_accuracy_energy_residual_reference_J']:.1e} J); the study's own (quantized) "
        f"{results['fig5_energy_residual_J']:.1e} J"
    )
    results.update(bench_startup())
    print(
        f"Start-up: cosim run of a 0.01 s msd study {results['startup_run_s']:.2f} s, python -c 'import numpy, "
        f"fmpy' {results['startup_import_s']:.2f} s (whole processes, best of 9); startup_ratio = "
        f"{results['startup_ratio']:.2f} (median of the pairs: "
        f"{', '.join(f'{x:.2f}' for x in results['startup_ratio_each'])}; best over best "
        f"{results['startup_ratio_best']:.2f})"
    )
    if args.memory:
        results.update(bench_memory())
        print(
            f"Peak RSS of the whole Figure-5 study: {results['rss_fig5_10s_mb']:.0f} MB at 10 s, "
            f"{results['rss_fig5_60s_mb']:.0f} MB at 60 s; rss_ratio_60s_vs_10s = {results['rss_ratio_60s_vs_10s']:.3f}"
        )
    if args.msd:
        results["msd"] = bench_msd(20_000)
        print(f"{'msd':6}{'FmuBlock':>12}{'FMPy wrappers':>16}{'simulate_fmu':>15}{'master tick':>14}")
        for name, r in results["msd"].items():
            print(
                f"{name:6}{r['fmublock_us']:10.2f}us{r['fmpy_wrappers_us']:14.2f}us"
                f"{r['simulate_fmu_us']:13.2f}us{r['master_tick_us']:12.2f}us"
            )
    if args.sweep:
        results.update(bench_sweep())
        print(
            f"8-run sweep: 1 worker {results['sweep_one_wall_s']:.1f} s, 2-process pool "
            f"{results['sweep_pool_wall_s']:.1f} s (x{results['pool_speedup']:.2f}), Dask LocalCluster "
            f"{results['sweep_dask_wall_s']:.1f} s (x{results['dask_speedup']:.2f}); tables identical: "
            f"{results['sweep_tables_identical']}; each attempt over the 1-worker run before it: pool "
            f"{', '.join(f'{x:.2f}' for x in results['pool_speedup_each'])}, Dask "
            f"{', '.join(f'{x:.2f}' for x in results['dask_speedup_each'])}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return results


if __name__ == "__main__":
    main()
