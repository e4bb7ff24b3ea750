"""FmuBlock against closed-form solutions of the mass-spring-damper, on FMI 2.0 and 3.0."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from cosim import Diagram, FmuBlock, Master
from cosim.errors import FmuInitError, FmuStatusError, InputError, NonFiniteSignal
from cosim.library import Constant, Sine

VERSIONS = [2, 3]


def free_response(t, m, k, c, x0, v0, force):
    """Closed-form underdamped response to a constant force."""
    w0 = np.sqrt(k / m)
    zeta = c / (2 * np.sqrt(k * m))
    wd = w0 * np.sqrt(1 - zeta**2)
    xs = force / k
    a = x0 - xs
    b = (v0 + zeta * w0 * a) / wd
    decay = np.exp(-zeta * w0 * t)
    x = xs + decay * (a * np.cos(wd * t) + b * np.sin(wd * t))
    v = decay * ((b * wd - zeta * w0 * a) * np.cos(wd * t) - (a * wd + zeta * w0 * b) * np.sin(wd * t))
    return x, v


def run_plant(fmu, force_block, duration, h=1e-3, parameters=None, period=1):
    d = Diagram()
    plant = d.add(FmuBlock("plant", fmu, parameters=parameters or {}, period=period))
    d.add(force_block)
    d.connect(f"{force_block.name}.y", "plant.F")
    master = Master(d, h)
    trace = []

    class Sampler:
        decimation = 1

        def sample(self, k, t):
            trace.append((t, *master.built.outputs["plant"]._flat))

        def close(self):
            pass

    master.run(duration, recorder=Sampler())
    plant.close()
    return np.array(trace)


@pytest.mark.parametrize("version", VERSIONS)
def test_step_response_matches_closed_form(msd_fmu, version):
    params = {"m": 2.0, "k": 8.0, "c": 0.8, "x0": 0.1, "v0": -0.3}
    trace = run_plant(msd_fmu[version], Constant("f", value=1.5, unit="N"), 5.0, parameters=params)
    t, x, v = trace[:, 0], trace[:, 1], trace[:, 2]
    x_ref, v_ref = free_response(t, 2.0, 8.0, 0.8, 0.1, -0.3, 1.5)
    assert np.max(np.abs(x - x_ref)) < 1e-9
    assert np.max(np.abs(v - v_ref)) < 1e-9


@pytest.mark.parametrize("version", VERSIONS)
def test_sampled_input_matches_exact_zero_order_hold(msd_fmu, version):
    """A sine force held for each 4 ms step: the exact ZOH discretization is the answer."""
    m, k, c, h, period = 1.0, 4.0, 0.4, 1e-3, 4
    A = np.array([[0, 1], [-k / m, -c / m]])
    B = np.array([0, 1 / m])
    dt = period * h
    M = expm(np.block([[A, B[:, None]], [np.zeros((1, 3))]]) * dt)
    Ad, Bd = M[:2, :2], M[:2, 2]
    trace = run_plant(msd_fmu[version], Sine("f", amplitude=2.0, frequency=1.3, unit="N"), 2.0, h=h, period=period)
    state = np.zeros(2)
    for row in trace[::period]:
        assert np.allclose(row[1:3], state, atol=1e-10)
        state = Ad @ state + Bd * 2.0 * np.sin(2 * np.pi * 1.3 * row[0])


@pytest.mark.parametrize("version", VERSIONS)
def test_energy_balance_of_the_plant(msd_fmu, version):
    trace = run_plant(msd_fmu[version], Sine("f", amplitude=3.0, frequency=0.7, unit="N"), 4.0, parameters={"x0": 0.2})
    E, W, D = trace[:, 3], trace[:, 4], trace[:, 5]
    assert D[-1] > 0.01 and abs(W[-1]) > 0.01  # the balance is not trivially zero
    assert np.max(np.abs(E - E[0] - (W - D))) < 1e-10


@pytest.mark.parametrize("version", VERSIONS)
def test_ports_units_and_feedthrough_come_from_the_model_description(msd_fmu, version):
    with FmuBlock("plant", msd_fmu[version]) as block:
        assert [(p.name, p.unit) for p in block.inputs] == [("F", "N")]
        assert [p.name for p in block.outputs] == ["x", "v", "E", "W", "D"]
        assert block.outputs[1].unit == "m/s"
        assert block.feedthrough is False


def test_block_is_reusable_across_runs_with_identical_results(msd_fmu):
    d = Diagram()
    plant = d.add(FmuBlock("plant", msd_fmu[3], parameters={"x0": 0.3}))
    d.add(Sine("f", amplitude=1.0, frequency=2.0, unit="N"))
    d.connect("f.y", "plant.F")
    master = Master(d, 1e-3)
    master.run(1.0)
    first = master.built.memory.copy()
    master.run(1.0)
    assert np.array_equal(first, master.built.memory)
    plant.close()


def test_unknown_parameter_names_the_closest_variables(msd_fmu):
    with pytest.raises(InputError, match="no variable 'mass'|no variable 'mm'"):
        FmuBlock("plant", msd_fmu[2], parameters={"mm": 1.0})
    with pytest.raises(InputError, match="did you mean 'm'"):
        FmuBlock("plant", msd_fmu[2], parameters={"mm": 1.0})


def test_parameter_of_the_wrong_type_is_rejected(msd_fmu):
    with pytest.raises(InputError, match="'m' of FMU .* is Float64; got str"):
        FmuBlock("plant", msd_fmu[3], parameters={"m": "heavy"})


def test_output_cannot_be_set_as_a_parameter(msd_fmu):
    with pytest.raises(InputError, match="'x' .* cannot be set as a parameter"):
        FmuBlock("plant", msd_fmu[3], parameters={"x": 1.0})


def _faulty(fmu, **parameters):
    # As a non-feedthrough block the FMU is asked for outputs only after a
    # step, so each injected status is reported exactly once, by doStep.
    d = Diagram()
    block = d.add(FmuBlock("plant", fmu, parameters=parameters, feedthrough=False))
    d.add(Constant("u", value=1.0, unit="1"))
    d.connect("u.y", "plant.u")
    return block, Master(d, 1e-3)


@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_error_mid_run_raises_with_the_fmus_own_message(faulty_fmu, version):
    block, master = _faulty(faulty_fmu[version], error_time=0.05)
    with pytest.raises(FmuStatusError) as info:
        master.run(1.0)
    assert "returned Error from doStep" in str(info.value)
    assert "injected fault at t=0.05" in str(info.value)
    assert info.value.tick == 49 and info.value.time == pytest.approx(0.049)
    block.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_an_fmu_that_ends_the_simulation_ends_the_run_cleanly_as_fmpy_does(faulty_fmu, version):
    """FMI 2's fmi2Discard with fmi2Terminated and FMI 3's terminateSimulation: the run ends
    cleanly with the FMU's reason, and its rows are FMPy's, the last one (t = 0.05) included."""
    from fmpy import simulate_fmu

    block, master = _faulty(faulty_fmu[version], terminate_time=0.05, gain=2.0)
    rows = []

    class Rows:
        decimation = 10

        def sample(self, k, t):
            rows.append((t, float(master.built.outputs["plant"].y[0])))

    end = master.run(1.0, recorder=Rows())
    block.close()
    assert end.ended_by is not None and "the model ends the simulation at t=0.05" in end.ended_by
    assert end.t_end == pytest.approx(0.05) and end.ticks == 50
    reference = simulate_fmu(
        str(faulty_fmu[version]),
        start_values={"terminate_time": 0.05, "gain": 2.0, "u": 1.0},
        stop_time=1.0,
        step_size=1e-3,
        output_interval=1e-2,
        output=["y"],
    )
    assert [t for t, _ in rows] == pytest.approx(list(reference["time"]), abs=1e-12)
    assert np.array_equal([y for _, y in rows], reference["y"])  # y = 2 t, row by row


@pytest.mark.parametrize("version", VERSIONS)
def test_a_terminated_case_keeps_its_rows_and_metrics_and_says_why(faulty_fmu, version, tmp_path):
    from cosim.results import StudyResult
    from cosim.runner import run_study
    from cosim.study import load_study

    study = tmp_path / "ends.toml"
    study.write_text(
        f"""[study]
duration = 1.0
step = 0.001
[plant]
fmu = "{(Path(__file__).parent / "fmus" / "faulty").as_posix()}"
fmi_version = {version}
feedthrough = false
parameters = {{ terminate_time = 0.25, gain = 2.0 }}
[blocks.u]
type = "Constant"
parameters = {{ value = 1.0, unit = "1" }}
[wires]
"plant.u" = "u.y"
[metrics.y_final]
kind = "final"
signal = "plant.y"
"""
    )
    result = run_study(load_study(study), tmp_path / "out", progress=False)
    case = result.cases["default"]
    assert result.status == "ok" and case.status == "terminated" and case.stopped_at_s == pytest.approx(0.25)
    assert "terminate_time" in case.ended_by
    assert case.metrics["y_final"] == pytest.approx(0.5, abs=1e-12)  # y = 2 t at the FMU's last step
    again = StudyResult.read(tmp_path / "out").cases["default"]
    assert again.status == "terminated" and again.ended_by == case.ended_by


@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_warning_is_logged_and_the_run_goes_on(faulty_fmu, version, caplog):
    block, master = _faulty(faulty_fmu[version], warning_time=0.9)
    with caplog.at_level(logging.WARNING, logger="cosim.fmu"):
        master.run(1.0)
    assert block.warnings == 101  # steps ending at t = 0.900, 0.901, ..., 1.000
    shown = [r for r in caplog.records if "injected warning" in r.getMessage()]
    assert len(shown) == 20  # then one note that the rest are counted, not printed
    assert any("further warnings" in r.getMessage() for r in caplog.records)
    block.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_each_fmu_instances_messages_reach_its_own_block(faulty_fmu, version):
    """Two instances of one FMU, one warning from t = 0.9 s: its block's log holds the warnings, the
    other's none (FMI 2 messages come back through each block's own callbacks)."""
    d = Diagram()
    noisy = d.add(FmuBlock("noisy", faulty_fmu[version], parameters={"warning_time": 0.9}, feedthrough=False))
    quiet = d.add(FmuBlock("quiet", faulty_fmu[version], feedthrough=False))
    d.add(Constant("u", value=1.0, unit="1"))
    d.connect("u.y", "noisy.u")
    d.connect("u.y", "quiet.u")
    Master(d, 1e-3).run(1.0)
    assert noisy.warnings == 101 and quiet.warnings == 0
    assert any("injected warning" in line for line in noisy.fmu_log.lines)
    assert not any("injected warning" in line for line in quiet.fmu_log.lines)
    noisy.close()
    quiet.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_non_finite_output_stops_the_run_naming_block_port_and_time(faulty_fmu, version):
    block, master = _faulty(faulty_fmu[version], nan_time=0.25)
    with pytest.raises(NonFiniteSignal, match=r"plant\.y became nan at t=0\.25 s \(tick 250\)"):
        master.run(1.0)
    block.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_rejected_parameter_at_initialization_is_bad_input(faulty_fmu, version):
    block, master = _faulty(faulty_fmu[version], gain=-1.0)
    with pytest.raises(FmuInitError, match="gain must be >= 0, got -1"):
        master.run(1.0)
    block.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_log_messages_reach_the_block_whose_fmu_sent_them(faulty_fmu, version):
    d = Diagram()
    quiet = d.add(FmuBlock("quiet", faulty_fmu[version]))
    loud = d.add(FmuBlock("loud", faulty_fmu[version], parameters={"error_time": 0.01}))
    d.add(Constant("u", value=1.0, unit="1"))
    d.connect("u.y", "quiet.u")
    d.connect("u.y", "loud.u")
    with pytest.raises(FmuStatusError, match="FMU loud returned Error"):
        Master(d, 1e-3).run(0.1)
    assert any("injected fault" in m for m in loud.messages)
    assert not quiet.messages
    quiet.close()
    loud.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_direct_feedthrough_output_sees_the_input_of_the_same_tick(faulty_fmu, version):
    d = Diagram()
    plant = d.add(FmuBlock("plant", faulty_fmu[version], parameters={"gain": 3.0}))
    d.add(Sine("u", amplitude=1.0, frequency=2.0, unit="1"))
    d.connect("u.y", "plant.u")
    master = Master(d, 1e-3)
    assert plant.feedthrough is True  # read from the model structure
    names = [b.name for b in master.built.blocks]
    assert names.index("u") < names.index("plant")
    master.run(0.1)
    out = master.built.outputs["plant"]
    assert out.direct[0] == pytest.approx(3.0 * np.sin(2 * np.pi * 2.0 * 0.1), abs=1e-12)
    # the integral still sees each held input once: y = gain * sum(u_k) h
    t = np.arange(100) * 1e-3
    assert out.y[0] == pytest.approx(3.0 * np.sum(np.sin(2 * np.pi * 2.0 * t)) * 1e-3, abs=1e-12)
    plant.close()


def _edited(fmu: Path, out: Path, edit) -> Path:
    """A copy of ``fmu`` whose modelDescription.xml is ``edit(text)``: another exporter's FMU."""
    import zipfile

    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            target.writestr(item, data)
    return out


def _set_attribute(xml: str, element: str, name: str, value: str) -> str:
    """``element``'s attribute ``name`` set to ``value`` (replaced or added), in the first such element."""
    import re

    opening = re.search(rf"<{element}\b[^>]*", xml)
    tag = opening.group(0)
    closing = "/" if tag.endswith("/") else ""  # <CoSimulation ... /> in FMI 3
    tag = re.sub(rf'\s{name}="[^"]*"', "", tag.removesuffix("/")).rstrip() + f' {name}="{value}"' + closing
    return xml[: opening.start()] + tag + xml[opening.end() :]


@pytest.mark.parametrize("version", VERSIONS)
def test_outputs_without_dependencies_depend_on_every_input_as_fmi_says(faulty_fmu, version, tmp_path):
    """An exporter that leaves out ``dependencies`` (FMI 2.0 2.2.8, FMI 3.0 2.4.8: then the output
    depends on every input): the direct output sees the input of its own tick, where FMPy, which
    samples after each step before the next input, shows the same value one row later."""
    import re

    from fmpy import simulate_fmu

    fmu = _edited(faulty_fmu[version], tmp_path / "nodeps.fmu", lambda xml: re.sub(r' dependencies="[^"]*"', "", xml))
    d = Diagram()
    plant = d.add(FmuBlock("plant", fmu, parameters={"gain": 3.0}))
    d.add(Sine("u", amplitude=1.0, frequency=2.0, unit="1"))
    d.connect("u.y", "plant.u")
    assert plant.feedthrough is True
    assert "without 'dependencies' depend on every input (the FMI default)" in plant.feedthrough_rule.rule
    master = Master(d, 1e-3)
    rows = []

    class Rows:
        decimation = 1

        def sample(self, k, t):
            out = master.built.outputs["plant"]
            rows.append((t, float(out.direct[0]), float(out.y[0])))

    master.run(0.2, recorder=Rows())
    plant.close()
    t, direct, y = np.array(rows).T
    assert np.allclose(direct, 3.0 * np.sin(2 * np.pi * 2.0 * t), rtol=0, atol=1e-14)  # the same tick's input
    table = np.array([(x, np.sin(2 * np.pi * 2.0 * x)) for x in t], dtype=[("time", float), ("u", float)])
    reference = simulate_fmu(
        str(fmu), start_values={"gain": 3.0}, input=table, stop_time=0.2, step_size=1e-3, output=["direct", "y"]
    )
    assert np.allclose(direct[:-1], reference["direct"][1:], rtol=0, atol=1e-14)
    assert np.allclose(y, reference["y"], rtol=0, atol=1e-14)


@pytest.mark.parametrize("version", VERSIONS)
def test_an_empty_dependencies_list_means_no_feedthrough(faulty_fmu, version, tmp_path):
    import re

    emptied = _edited(
        faulty_fmu[version],
        tmp_path / "empty.fmu",
        lambda xml: re.sub(r' dependencies="[^"]*"', ' dependencies=""', xml),
    )
    fmu = emptied
    block = FmuBlock("plant", fmu)
    assert block.feedthrough is False and "none is an input" in block.feedthrough_rule.rule
    block.close()
    forced = FmuBlock("plant", faulty_fmu[version], feedthrough=False)
    assert forced.feedthrough is False and forced.feedthrough_rule.rule.startswith("set by the study")
    forced.close()


@pytest.mark.parametrize("version", VERSIONS)
def test_an_fmu_instantiable_once_per_process_gets_one_instance_at_a_time(faulty_fmu, version, tmp_path):
    from cosim.block import RunContext
    from cosim.errors import FmuLoadError

    fmu = _edited(
        faulty_fmu[version],
        tmp_path / "once.fmu",
        lambda xml: _set_attribute(xml, "CoSimulation", "canBeInstantiatedOnlyOncePerProcess", "true"),
    )
    ctx = RunContext(0.0, 1e-3, 1e-3, np.random.default_rng(0))
    first, second = FmuBlock("first", fmu), FmuBlock("second", fmu)
    first.reset(ctx)
    with pytest.raises(FmuLoadError, match="only once per process.*'first' holds its instance.*'second'"):
        second.reset(ctx)
    first.close()
    second.reset(ctx)  # the first instance is freed: now the second may have one
    second.close()


def test_an_instantiation_failure_of_a_tool_coupling_fmu_says_the_tool_is_needed(faulty_fmu, tmp_path):
    import re

    from cosim.block import RunContext
    from cosim.errors import FmuLoadError

    def edit(xml: str) -> str:  # a GUID the binary does not know makes fmi2Instantiate fail
        xml = re.sub(r'guid="[^"]*"', 'guid="{00000000-0000-0000-0000-000000000000}"', xml, count=1)
        return _set_attribute(xml, "CoSimulation", "needsExecutionTool", "true")

    block = FmuBlock("plant", _edited(faulty_fmu[2], tmp_path / "tool.fmu", edit))
    with pytest.raises(FmuLoadError, match="needsExecutionTool"):
        block.reset(RunContext(0.0, 1e-3, 1e-3, np.random.default_rng(0)))
    block.close()


def _typed_parameters(xml: str) -> str:
    """FMI 3: an enumeration type and parameters of other types, as a Modelica tool exports them,
    and a declared range on ``gain``."""
    types = (
        "<TypeDefinitions>"
        '<EnumerationType name="Mode"><Item name="off" value="0"/><Item name="on" value="1"/>'
        '<Item name="hold" value="3"/></EnumerationType></TypeDefinitions>'
    )
    variables = (
        '<UInt8 name="level" valueReference="101" causality="parameter" variability="fixed" start="1"/>'
        '<Int16 name="offset" valueReference="102" causality="parameter" variability="fixed" start="0"/>'
        '<Enumeration name="mode" valueReference="103" declaredType="Mode" causality="parameter" '
        'variability="fixed" start="1"/>'
        '<Float32 name="scale" valueReference="104" causality="parameter" variability="fixed" start="1"/>'
    )
    xml = xml.replace("</UnitDefinitions>", "</UnitDefinitions>" + types, 1).replace(
        "</ModelVariables>", variables + "</ModelVariables>", 1
    )
    return xml.replace('name="gain" ', 'name="gain" min="0" max="10" ', 1)


@pytest.mark.parametrize(
    ("parameters", "message"),
    [
        ({"level": 300}, r"'level' .* is UInt8, which holds 0\.\.255; got 300"),
        ({"level": -1}, r"is UInt8, which holds 0\.\.255; got -1"),
        ({"offset": 40000}, r"is Int16, which holds -32768\.\.32767; got 40000"),
        ({"mode": 2}, r"'mode' .* is an enumeration of 0 \(off\), 1 \(on\), 3 \(hold\); got 2"),
        ({"scale": 1e39}, r"is Float32, which holds magnitudes up to 3\.403e\+38"),
        ({"gain": 20.0}, r"'gain' .* must lie in its declared range 0\.\.10 \(min\.\.max\); got 20\.0"),
        ({"level": 2.5}, r"'level' .* is UInt8; got float 2\.5"),
    ],
)
def test_start_values_out_of_their_types_range_are_refused_before_running(faulty_fmu, tmp_path, parameters, message):
    """A UInt8 set to 300 would wrap to 44 in the FMU; each out-of-range value is refused at load."""
    fmu = _edited(faulty_fmu[3], tmp_path / "typed.fmu", _typed_parameters)
    with pytest.raises(InputError, match=message):
        FmuBlock("plant", fmu, parameters=parameters)
    FmuBlock("plant", fmu, parameters={"level": 255, "offset": -32768, "mode": 3, "gain": 10.0}).close()


def test_a_feedthrough_fmu_with_a_scaled_input_keeps_the_block_contract(faulty_fmu):
    """Its inputs pass through a staging buffer in output (the port map's gain): a cache, not state."""
    d = Diagram()
    plant = d.add(FmuBlock("plant", faulty_fmu[3], ports={"u2": {"variable": "u", "gain": 2.0}}))
    d.add(Sine("u", amplitude=1.0, frequency=2.0, unit="1"))
    d.connect("u.y", "plant.u2")
    master = Master(d, 1e-3)
    master.run(0.05, check_contract=100)
    assert master.built.outputs["plant"].direct[0] == pytest.approx(0.5 * np.sin(2 * np.pi * 2.0 * 0.05), abs=1e-12)
    plant.close()


def test_loop_through_a_feedthrough_fmu_is_an_algebraic_loop(faulty_fmu):
    from cosim.errors import DiagramError
    from cosim.library import Gain

    d = Diagram()
    d.add(FmuBlock("plant", faulty_fmu[3]))
    d.add(Gain("g", k=0.5, unit_in="1", unit_out="1"))
    d.connect("plant.direct", "g.u")
    d.connect("g.y", "plant.u")
    with pytest.raises(DiagramError, match="algebraic loop through feedthrough blocks: .*plant.*g|g.*plant"):
        d.build()


def _pushed(msd_fmu, version, ports, force, input_name, output_name):
    d = Diagram()
    d.add(FmuBlock("plant", msd_fmu[version], parameters={"m": 1.0, "k": 4.0, "c": 0.4}, ports=ports))
    d.add(Constant("f", value=force, unit="N"))
    d.connect("f.y", f"plant.{input_name}")
    built = d.build()
    rows = []

    class Sink:
        def sample(self, k, t):
            rows.append(built.memory[built.slices[f"plant.{output_name}"]].copy())

        decimation = 1

        def flush(self):
            pass

        def close(self):
            pass

    Master(built, 1e-3).run(0.5, recorder=Sink())
    return np.array(rows)[:, 0], d


@pytest.mark.parametrize("version", [2, 3])
def test_mapped_ports_take_the_studys_names_units_and_signs(msd_fmu, version):
    """A study's names for an FMU's variables: study value = gain x unit factor x FMU value, both ways."""
    plain, _ = _pushed(msd_fmu, version, None, 2.0, "F", "x")
    ports = {"push": {"variable": "F", "gain": -1.0}, "position": {"variable": "x", "unit": "mm"}}
    mapped, d = _pushed(msd_fmu, version, ports, -2.0, "push", "position")
    assert np.max(np.abs(mapped - 1000.0 * plain)) < 1e-12 * np.max(np.abs(1000.0 * plain))
    block = d.blocks["plant"] if isinstance(d.blocks, dict) else next(b for b in d.blocks if b.name == "plant")
    assert [p.name for p in block.inputs] == ["push"]
    units = {p.name: p.unit for p in block.outputs}
    assert units["position"] == "mm" and units["v"] == "m/s" and "x" not in units
    push = block.inputs[0]
    assert push.role == "effort" and push.pair == "v"  # the power bond follows the rename


@pytest.mark.parametrize(
    "ports,message",
    [
        ({"push": "Force"}, "has no input or output 'Force'; valid names: D, E, F"),
        ({"position": {"variable": "x", "unit": "kg"}}, "'x' is in 'm', which does not convert to 'kg'"),
        ({"a": "x", "b": "x"}, "'x' is already mapped"),
        ({"v": "x"}, r"\['v'\] already name other ports"),
        ({"push": {"variable": "F", "gain": 0.0}}, "finite non-zero number"),
        ({"push": {"variable": "F", "scale": 2.0}}, r"unknown keys \['scale'\]"),
    ],
)
def test_bad_port_maps_are_named(msd_fmu, ports, message):
    with pytest.raises(InputError, match=message):
        FmuBlock("plant", msd_fmu[3], ports=ports)
