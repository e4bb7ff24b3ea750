"""Benchmark: FmuBlock's per-tick cost against FMPy on the same FMU, same run.

``python -m cosim.bench [--ticks N] [--json FILE]`` builds the
mass-spring-damper FMU (FMI 2.0 and 3.0) and times, per communication step:

- ``fmublock``: FmuBlock's set inputs + doStep + get outputs (its per-tick path);
- ``fmpy_wrappers``: FMPy's high-level ``setReal/doStep/getReal`` (FMI 3:
  ``setFloat64/doStep/getFloat64``) with Python lists;
- ``simulate_fmu``: FMPy's ``simulate_fmu`` for the same number of steps,
  divided by the steps (it also records every output);
- ``master``: a whole master tick with the FMU and a constant source.

Speed is reported as ratios against the peers measured in this process.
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
from .fmubuild import build_fmu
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
    slave = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="bench")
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
        simulate_fmu(str(fmu), stop_time=ticks * H, step_size=H, output_interval=H,
                     start_values={"F": 1.0}, output=["x", "v", "E", "W", "D"])

    return _best(run, repeats=3) / ticks


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark and print a table of per-step costs and ratios."""
    p = argparse.ArgumentParser(prog="python -m cosim.bench", description=__doc__.split("\n")[0])
    p.add_argument("--ticks", type=int, default=20_000)
    p.add_argument("--json", help="also write the figures to this file")
    args = p.parse_args(argv)
    results = {}
    for version in (2, 3):
        fmu = build_fmu(ROOT / "fmus" / "msd", version)
        block, master = bench_fmublock(fmu, args.ticks)
        wrappers = bench_fmpy_wrappers(fmu, version, args.ticks)
        simulate = bench_simulate_fmu(fmu, args.ticks)
        results[f"fmi{version}"] = {
            "fmublock_us": block * 1e6, "fmpy_wrappers_us": wrappers * 1e6,
            "simulate_fmu_us": simulate * 1e6, "master_tick_us": master * 1e6,
            "ratio_wrappers_vs_fmublock": wrappers / block,
            "ratio_simulate_fmu_vs_fmublock": simulate / block,
        }
    print(f"per communication step on the msd FMU ({args.ticks} steps, best of 5):")
    print(f"{'':6}{'FmuBlock':>12}{'FMPy wrappers':>16}{'simulate_fmu':>15}{'master tick':>14}"
          f"{'wrappers/FmuBlock':>20}{'simulate/FmuBlock':>19}")
    for name, r in results.items():
        print(f"{name:6}{r['fmublock_us']:10.2f}us{r['fmpy_wrappers_us']:14.2f}us"
              f"{r['simulate_fmu_us']:13.2f}us{r['master_tick_us']:12.2f}us"
              f"{r['ratio_wrappers_vs_fmublock']:19.2f}x{r['ratio_simulate_fmu_vs_fmublock']:18.2f}x")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return results


if __name__ == "__main__":
    main()
