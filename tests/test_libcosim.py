"""A second master as the oracle: libcosim (the Open Simulation Platform's C++ co-simulation master,
through libcosimpy) runs the same FMI 2.0 FMU files with the same fixed step as our master.

libcosim steps every FMU, then moves each connected output to its input (a Jacobi scheme), and its
observer samples an FMU's outputs before that transfer. So the two masters agree on every state
and on every value an FMU receives; an output that feeds through from an input is sampled by
libcosim before that input's new value reaches it, one row later than ours (FMPy's simulate_fmu
samples the same way).
"""

from __future__ import annotations

import numpy as np

from cosim import Diagram, FmuBlock, Master
from cosim.library import Constant, Gain

H = 1e-3
N = 1000  # steps of 1 ms
# libcosim counts time in integer nanoseconds: its step of 1e6 ns reaches the FMU as 1e6 * 1e-9 s,
# a rounding of 1e-3 s's last bit, so the states differ by a few ulps of their size.
ULPS = 1e-15


def _references(fmu) -> dict[str, int]:
    from fmpy import read_model_description

    return {v.name: v.valueReference for v in read_model_description(str(fmu)).modelVariables}


def _libcosim_run(fmus: dict, connections, initial, observed) -> dict[tuple[str, str], np.ndarray]:
    """Run the FMUs in libcosim for N steps of H; the time series of each observed (instance, variable)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    index = {
        name: execution.add_local_slave(CosimLocalSlave(fmu_path=str(f), instance_name=name))
        for name, f in fmus.items()
    }
    vr = {name: _references(f) for name, f in fmus.items()}
    for (src, out), (dst, inp) in connections:
        execution.connect_real_variables(index[src], vr[src][out], index[dst], vr[dst][inp])
    for (name, variable), value in initial.items():
        execution.real_initial_value(index[name], vr[name][variable], value)
    observer = CosimObserver.create_time_series()
    execution.add_observer(observer=observer)
    for name, variable in observed:
        observer.start_time_series(index[name], vr[name][variable], CosimVariableType.REAL)
    execution.simulate_until(target_time=int(round(N * H * 1e9)))
    out = {}
    for name, variable in observed:
        times, _, values = observer.time_series_real_samples(index[name], vr[name][variable], 0, N + 1)
        out[(name, variable)] = np.array(values)
        out["time"] = np.array(times) * 1e-9
    return out


def _our_run(diagram: Diagram, observed) -> dict[tuple[str, str], np.ndarray]:
    master = Master(diagram, H)
    rows = []

    class Rows:
        decimation = 1

        def sample(self, k, t):
            rows.append([t] + [float(master.built.outputs[b][v][0]) for b, v in observed])

    try:
        master.run(N * H, recorder=Rows())
    finally:
        for block in master.built.blocks:
            block.close()
    table = np.array(rows)
    return {"time": table[:, 0], **{key: table[:, i + 1] for i, key in enumerate(observed)}}


def test_a_single_plant_steps_as_libcosim_steps_it(msd_fmu):
    """The mass-spring-damper under a constant force: position and velocity as libcosim has them."""
    observed = [("plant", "x"), ("plant", "v")]
    theirs = _libcosim_run({"plant": msd_fmu[2]}, [], {("plant", "F"): 1.5, ("plant", "c"): 0.3}, observed)
    d = Diagram()
    d.add(FmuBlock("plant", msd_fmu[2], parameters={"c": 0.3}))
    d.add(Constant("force", value=1.5, unit="N"))
    d.connect("force.y", "plant.F")
    ours = _our_run(d, observed)
    rows = len(theirs["time"])
    assert rows >= N and np.allclose(ours["time"][:rows], theirs["time"], rtol=0, atol=1e-12)
    for key in observed:
        scale = np.abs(theirs[key]).max()
        assert scale > 0.1 and np.max(np.abs(ours[key][:rows] - theirs[key])) <= ULPS * scale * 10


def test_a_two_fmu_chain_through_a_feedthrough_output_agrees_with_libcosim(msd_fmu, faulty_fmu):
    """msd.x -> faulty.u, whose ``direct = gain u`` feeds through and ``y`` integrates gain u:
    the integral (what faulty received over each step) agrees with libcosim row by row; the direct
    output agrees one row later, where libcosim samples it before the transfer."""
    observed = [("a", "x"), ("b", "direct"), ("b", "y")]
    theirs = _libcosim_run(
        {"a": msd_fmu[2], "b": faulty_fmu[2]},
        [(("a", "x"), ("b", "u"))],
        {("a", "F"): 1.5, ("b", "gain"): 3.0},
        observed,
    )
    d = Diagram()
    d.add(FmuBlock("a", msd_fmu[2]))
    b = d.add(FmuBlock("b", faulty_fmu[2], parameters={"gain": 3.0}))
    assert b.feedthrough  # from the model structure
    d.add(Constant("force", value=1.5, unit="N"))
    d.add(Gain("units", k=1.0, unit_in="m", unit_out="1"))  # x is in m, u in 1: the same number
    d.connect("force.y", "a.F")
    d.connect("a.x", "units.u")
    d.connect("units.y", "b.u")
    ours = _our_run(d, observed)
    rows = len(theirs["time"])
    scale = np.abs(theirs[("b", "y")]).max()
    assert scale > 1e-3
    for key in (("a", "x"), ("b", "y")):
        assert np.max(np.abs(ours[key][:rows] - theirs[key])) <= 10 * ULPS * np.abs(theirs[key]).max()
    direct_scale = np.abs(theirs[("b", "direct")]).max()
    late = np.abs(ours[("b", "direct")][: rows - 1] - theirs[("b", "direct")][1:])
    assert np.max(late) <= 10 * ULPS * direct_scale  # libcosim's row k is ours at k - 1
    assert np.allclose(ours[("b", "direct")], 3.0 * ours[("a", "x")], rtol=0, atol=1e-15)  # ours: same tick
