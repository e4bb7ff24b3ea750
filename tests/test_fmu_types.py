"""Ports of every FMI variable type: integers, booleans, enumerations and Float32 beside Float64,
checked against FMPy's simulate_fmu on FMUs built for it (tests/fmus/typed, tests/fmus/widths)."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from cosim import Diagram, FmuBlock, Master
from cosim.block import Block, Port
from cosim.errors import DiagramError, InputError, RunError
from cosim.library import Constant, Sine

VERSIONS = [2, 3]
WIDTHS = ["Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Float32", "Boolean"]


def _run(diagram: Diagram, block: str, duration: float, h: float = 1e-3) -> dict[str, np.ndarray]:
    master = Master(diagram, h)
    rows: dict[str, list] = {"time": []}

    class Rows:
        decimation = 1

        def sample(self, k, t):
            rows["time"].append(t)
            for port in master.built.outputs[block].__dict__:
                if not port.startswith("_"):
                    rows.setdefault(port, []).append(master.built.outputs[block][port].copy())

    try:
        master.run(duration, recorder=Rows())
    finally:
        for b in master.built.blocks:
            b.close()
    return {k: np.squeeze(np.array(v)) for k, v in rows.items()}


@pytest.mark.parametrize("version", VERSIONS)
def test_integer_and_boolean_ports_have_their_types_and_match_fmpy(typed_fmu, version):
    """level = floor(1.7 t) + 2 while enabled (an Int32 output fed through from Int32 and Boolean
    inputs), above = 1.7 t > 3 (a Boolean): row by row as simulate_fmu has them. (FMPy's step is a
    difference of two times, ours a product, so x differs in its last bits; 1.7 t never reaches a
    whole number on the 1 ms grid, so the integer and boolean outputs agree exactly.)"""
    d = Diagram()
    plant = d.add(FmuBlock("plant", typed_fmu[version], parameters={"gain": 1.7, "limit": 3}))
    assert [(p.name, p.kind) for p in plant.inputs] == [("u", "Float64"), ("enable", "Boolean"), ("increment", "Int32")]
    assert [(p.name, p.kind) for p in plant.outputs] == [("x", "Float64"), ("level", "Int32"), ("above", "Boolean")]
    assert plant.ignored == []
    for name, value in (("u", 1.0), ("enable", 1.0), ("increment", 2.0)):
        d.add(Constant(name, value=value, unit="1" if name == "u" else ""))
        d.connect(f"{name}.y", f"plant.{name}")
    ours = _run(d, "plant", 2.0)
    theirs = simulate_fmu(
        str(typed_fmu[version]),
        start_values={"u": 1.0, "enable": True, "increment": 2, "gain": 1.7, "limit": 3},
        stop_time=2.0,
        step_size=1e-3,
        output_interval=1e-3,
        output=["x", "level", "above"],
    )
    assert np.allclose(ours["time"], theirs["time"], rtol=0, atol=1e-12)
    assert np.allclose(ours["x"], theirs["x"], rtol=1e-12, atol=0)
    assert np.array_equal(ours["level"], theirs["level"].astype(float))
    assert np.array_equal(ours["above"], theirs["above"].astype(float))
    assert (
        ours["level"][-1] == 5.0 and ours["above"][-1] == 1.0 and ours["above"][1700] == 0.0
    )  # 1.7 t > 3 after 1.76 s


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize(
    ("port", "source", "message"),
    [
        (
            "increment",
            Sine("bad", amplitude=1.0, frequency=1.0, unit=""),
            r"'increment' .* is Int32 .*whole numbers\), got \[0\.0062",
        ),
        (
            "enable",
            Constant("bad", value=0.5, unit=""),
            r"'enable' .* is Boolean \(0\.\.1, whole numbers\), got \[0\.5\]",
        ),
    ],
)
def test_a_value_a_typed_input_cannot_hold_stops_the_run_naming_port_and_time(
    typed_fmu, version, port, source, message
):
    d = Diagram()
    d.add(FmuBlock("plant", typed_fmu[version]))
    d.add(source)
    d.connect("bad.y", f"plant.{port}")
    for name in {"u", "enable", "increment"} - {port}:
        d.add(Constant(name, value=1.0, unit="1" if name == "u" else ""))
        d.connect(f"{name}.y", f"plant.{name}")
    with pytest.raises(RunError, match=message):
        _run(d, "plant", 0.1)


def test_every_fmi3_type_round_trips_at_its_limits_as_fmpy_has_it(widths_fmu):
    """Each output is its input plus one (a Boolean negated), inputs at the edge of their ranges
    (an Int64 up to 2^52, where float64 still counts in ones): the same values FMPy reads."""
    inputs = {
        "Int8": -128,
        "UInt8": 254,
        "Int16": -32768,
        "UInt16": 65534,
        "Int32": -(2**31),
        "UInt32": 2**32 - 2,
        "Int64": -(2**52),
        "UInt64": 2**52,
        "Float32": 0.1,
        "Boolean": 1,
    }
    d = Diagram()
    plant = d.add(FmuBlock("plant", widths_fmu))
    assert [p.kind for p in plant.outputs] == WIDTHS
    for kind, value in inputs.items():
        d.add(Constant(f"c_{kind.lower()}", value=float(value), unit=""))
        d.connect(f"c_{kind.lower()}.y", f"plant.in_{kind.lower()}")
    ours = _run(d, "plant", 0.01)
    theirs = simulate_fmu(
        str(widths_fmu),
        start_values={f"in_{k.lower()}": (bool(v) if k == "Boolean" else v) for k, v in inputs.items()},
        stop_time=0.01,
        step_size=1e-3,
        output_interval=1e-3,
        output=[f"out_{k.lower()}" for k in WIDTHS],
    )
    for kind in WIDTHS:
        name = f"out_{kind.lower()}"
        assert np.array_equal(ours[name], theirs[name].astype(float)), kind
    assert ours["out_uint8"][-1] == 255 and ours["out_int8"][-1] == -127 and ours["out_boolean"][-1] == 0.0
    assert ours["out_float32"][-1] == float(np.float32(0.1 + 1.0))  # computed in double, read as Float32


def test_an_input_outside_its_integer_range_is_refused(widths_fmu):
    d = Diagram()
    d.add(FmuBlock("plant", widths_fmu))
    d.add(Constant("big", value=256.0, unit=""))
    d.connect("big.y", "plant.in_uint8")
    d.add(Constant("zero", value=0.0, unit=""))
    for kind in WIDTHS:
        if kind != "UInt8":
            d.connect("zero.y", f"plant.in_{kind.lower()}")
    with pytest.raises(RunError, match=r"'in_uint8' .* is UInt8 \(0\.\.255, whole numbers\), got \[256\.0\]"):
        _run(d, "plant", 0.01)


@pytest.mark.parametrize("version", VERSIONS)
def test_typed_outputs_are_recorded_with_their_types(typed_fmu, version, tmp_path):
    from cosim.recorder import load_log
    from cosim.runner import run_study
    from cosim.study import load_study

    study = tmp_path / "typed.toml"
    study.write_text(
        f"""[study]
duration = 2.0
step = 0.001
[plant]
fmu = "{typed_fmu[version].as_posix()}"
parameters = {{ gain = 1.7, limit = 3 }}
[blocks.one]
type = "Constant"
parameters = {{ value = 1.0, unit = "1" }}
[blocks.on]
type = "Constant"
parameters = {{ value = 1.0 }}
[wires]
"plant.u" = "one.y"
"plant.enable" = "on.y"
"plant.increment" = "on.y"
[metrics.above_share]
kind = "mean"
signal = "plant.above"
"""
    )
    result = run_study(load_study(study), tmp_path / "out", progress=False)
    result.assert_ok()
    log = load_log(result.logs["default"])
    assert log["plant.level"].dtype == np.int32 and log["plant.above"].dtype == np.bool_
    assert log["plant.level"][-1] == 4 and log["plant.above"].sum() == np.sum(log["plant.x"] > 3.0)
    assert log.layout["plant.level"]["kind"] == "Int32" and "kind" not in log.layout["plant.x"]
    assert result.cases["default"].metrics["above_share"] == pytest.approx(np.mean(log["plant.x"] > 3.0))


def _arrays_run(fmu, parameters=None) -> dict[str, np.ndarray]:
    d = Diagram()
    d.add(FmuBlock("plant", fmu, parameters=parameters or {}))
    d.add(Sine("u", amplitude=[1.0, 2.0, 0.5], frequency=[1.0, 2.0, 3.0], mean=[1.0, 0.0, 2.0], unit="1"))
    d.connect("u.y", "plant.u")
    return _run(d, "plant", 1.0)


def test_fmi3_arrays_sized_by_a_structural_parameter_are_sized_ports(arrays_fmu):
    """u and y are FMI 3 arrays of n = 3 (a structural parameter), count an Int32 array of 2: they
    are ports of those sizes, and every value equals the FMI 2.0 build's scalars u[1]..u[3]."""
    three, two = FmuBlock("plant", arrays_fmu[3]), FmuBlock("plant", arrays_fmu[2])
    for block in (three, two):
        assert [(p.name, p.size, p.kind) for p in block.outputs] == [
            ("y", 3, "Float64"),
            ("total", 1, "Float64"),
            ("count", 2, "Int32"),
        ]
        assert [(p.name, p.size) for p in block.inputs] == [("u", 3)]
        block.close()
    gains = {"gains": [0.5, 1.5, 4.0]}
    arrays, scalars = _arrays_run(arrays_fmu[3], gains), _arrays_run(arrays_fmu[2], gains)
    for port in ("y", "total", "count"):
        assert np.array_equal(arrays[port], scalars[port]), port
    t = arrays["time"]
    assert np.allclose(arrays["y"][:, 0], 0.5 * (t + (1 - np.cos(2 * np.pi * t)) / (2 * np.pi)), atol=1e-3)  # ZOH of u
    assert arrays["count"][-1, 0] == np.floor(arrays["y"][-1, 0]) and arrays["count"][-1, 1] == np.floor(
        arrays["y"][-1, 2]
    )


def test_fmi3_arrays_agree_with_fmpy(arrays_fmu):
    """Array parameters and outputs through FMPy's simulate_fmu, the input held at its start value."""
    d = Diagram()
    d.add(FmuBlock("plant", arrays_fmu[3], parameters={"gains": [0.5, 1.5, 4.0]}))
    d.add(Constant("u", value=[1.0, -2.0, 0.25], unit="1"))
    d.connect("u.y", "plant.u")
    ours = _run(d, "plant", 0.5)
    theirs = simulate_fmu(
        str(arrays_fmu[3]),
        start_values={"gains": [0.5, 1.5, 4.0], "u": [1.0, -2.0, 0.25]},
        stop_time=0.5,
        step_size=1e-3,
        output_interval=1e-3,
        output=["y", "total", "count"],
    )
    assert np.allclose(ours["y"], np.asarray(theirs["y"]).reshape(ours["y"].shape), rtol=1e-12, atol=0)
    assert np.allclose(ours["total"], theirs["total"], rtol=1e-12, atol=0)
    assert np.array_equal(ours["count"], np.asarray(theirs["count"]).reshape(ours["count"].shape).astype(float))


@pytest.mark.parametrize(
    ("parameters", "message"),
    [
        ({"gains": [1.0, 2.0]}, r"parameter 'gains' of FMU arrays.fmu is an array of 3: give a list of 3 values"),
        ({"n": 4}, r"'n' of FMU arrays.fmu is a variable of causality structuralParameter"),
    ],
)
def test_a_wrong_array_or_a_structural_parameter_setting_is_refused(arrays_fmu, parameters, message, tmp_path):
    import shutil

    fmu = shutil.copy(arrays_fmu[3], tmp_path / "arrays.fmu")
    with pytest.raises(InputError, match=message):
        FmuBlock("plant", fmu, parameters=parameters)


def test_the_built_fmus_refuse_a_value_reference_of_another_type_or_a_wrong_value_count(
    typed_fmu, arrays_fmu, tmp_path
):
    """Every accessor checks each reference's type (and, FMI 3, that nValues counts an array's values)."""
    from fmpy import extract, instantiate_fmu, read_model_description
    from fmpy.fmi1 import FMICallException

    md = read_model_description(str(typed_fmu[2]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = instantiate_fmu(extract(str(typed_fmu[2]), str(tmp_path / "typed")), md)
    try:
        assert fmu.getInteger([vr["level"]]) == [0]
        with pytest.raises(FMICallException):
            fmu.getInteger([vr["x"]])  # a Real
        with pytest.raises(FMICallException):
            fmu.setReal([vr["enable"]], [1.0])  # a Boolean
    finally:
        fmu.freeInstance()
    md = read_model_description(str(arrays_fmu[3]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = instantiate_fmu(extract(str(arrays_fmu[3]), str(tmp_path / "arrays")), md)
    try:
        assert fmu.getFloat64([vr["y"]], nValues=3) == [0.0, 0.0, 0.0]
        with pytest.raises(FMICallException):
            fmu.getFloat64([vr["y"]], nValues=2)  # the array holds 3
        with pytest.raises(FMICallException):
            fmu.getFloat64([vr["y"] + 1])  # y's second element has no reference of its own
    finally:
        fmu.freeInstance()


class Commands(Block):
    """Text that changes at t = 5 ms: a block that wants a String port."""

    outputs = (Port("y", 1, kind="String"),)

    def output(self, t, u, y):
        y["y"][0] = "run" if t < 0.005 - 1e-12 else "stop-now"


def _fmpy_mode(fmu, version: int, prefix: str, command: str) -> str:
    """What FMPy itself reads from the FMU's String output after setting the same text."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(fmu))
    common = dict(unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="oracle")
    slave = FMU2Slave(guid=md.guid, **common) if version == 2 else FMU3Slave(guid=md.guid, **common)
    slave.instantiate()
    slave.setString([vr["prefix"]], [prefix])
    if version == 2:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
    else:
        slave.enterInitializationMode(startTime=0.0)
    slave.exitInitializationMode()
    slave.setString([vr["command"]], [command])
    mode = slave.getString([vr["mode"]])[0]
    slave.terminate()
    slave.freeInstance()
    return mode.decode() if isinstance(mode, bytes) else mode


@pytest.mark.parametrize("version", VERSIONS)
def test_string_ports_carry_text_into_and_out_of_an_fmu_and_into_the_log(text_fmu, version, tmp_path):
    from cosim.recorder import Recorder, load_log

    d = Diagram()
    d.add(FmuBlock("p", text_fmu[version], parameters={"prefix": "cmd="}))
    d.add(Commands("c"))
    d.connect("c.y", "p.command")
    master = Master(d, 1e-3)
    assert master.built.ports["p.mode"].kind == "String" and "p.mode" not in master.built.slices
    with Recorder(tmp_path / "log", master.built, chunk_rows=4) as recorder:  # text across part files
        master.run(0.01, recorder=recorder)
    log = load_log(tmp_path / "log")
    assert log.layout["p.mode"]["kind"] == "String"
    expected = [_fmpy_mode(text_fmu[version], version, "cmd=", c) for c in ("run", "stop-now")]
    assert expected == ["cmd=run", "cmd=stop-now"]
    assert list(log["p.mode"]) == [expected[0]] * 5 + [expected[1]] * 6  # feedthrough: the same tick
    np.testing.assert_array_equal(log["p.length"], [len(m) for m in log["p.mode"]])


def test_text_is_wired_only_to_text_and_string_settings_are_checked(text_fmu):
    d = Diagram()
    d.add(FmuBlock("p", text_fmu[3]))
    d.add(Constant("c", value=1.0))
    d.connect("c.y", "p.command")
    with pytest.raises(DiagramError, match=r"a Float64 output cannot feed a String input"):
        d.build()
    with pytest.raises(InputError, match=r"'prefix' of FMU text\S*\.fmu is String; got int 3"):
        FmuBlock("p", text_fmu[3], parameters={"prefix": 3})


def test_a_metric_on_text_is_refused_before_the_run(text_fmu, tmp_path):
    from cosim.errors import StudyError
    from cosim.runner import run_study
    from cosim.study import load_study

    study = tmp_path / "text.toml"
    study.write_text(
        f"""[study]
duration = 0.01
step = 0.001
[plant]
fmu = "{text_fmu[3].as_posix()}"
start = {{ command = "go" }}
[blocks.c]
type = "tests.test_fmu_types:Commands"
[wires]
"plant.command" = "c.y"
[metrics.m]
kind = "final"
signal = "plant.mode"
"""
    )
    result = run_study(load_study(study), tmp_path / "out", progress=False)
    assert isinstance(result.exception, StudyError) and not (tmp_path / "out" / "default" / "log").exists()
    assert "metrics.m.signal: 'plant.mode' is text (a String port)" in result.error
