"""The fused master (cosim/fused.py): the C tick loop gives the Python loop's results bit for bit.

Compiled blocks (numba kernels), plant FMUs stepped from C and Python
blocks called where the C loop returns, on random rates and offsets, on
the msd FMU and on Figure 5 itself; and what the loop reports (a kernel's
error, a non-finite signal, an FMU's error) as the Python loop does.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import carray, cfunc, njit

from cosim import Diagram, Master
from cosim.block import Block, Port
from cosim.errors import NonFiniteSignal, RunError
from cosim.fmu import FmuBlock
from cosim.fused import KERNEL_SIGNATURE, Kernel, call_detached, kernel_ints, memory_of, offset_in_memory
from cosim.library import Constant, Sum
from cosim.recorder import Recorder, load_log

from .conftest import ROOT


@njit(cache=True)
def _spring_output(t, memory, floats, ints):
    """``y = -k u + integral``; code 3 when ``|u|`` passes the limit."""
    u, y = ints[3], ints[4]
    if abs(memory[u]) > floats[1]:
        return 3
    memory[y] = -floats[0] * memory[u] + floats[2]
    return 0


@njit(cache=True)
def _spring_update(t, memory, floats, ints):
    floats[2] += floats[3] * memory[ints[3]]  # the integral of u, held over the firing interval
    return 0


@cfunc(KERNEL_SIGNATURE, cache=True)
def _spring_output_c(t, memory, floats, ints):
    i = carray(ints, (ints[2],))
    return _spring_output(t, carray(memory, (i[0],)), carray(floats, (i[1],)), i)


@cfunc(KERNEL_SIGNATURE, cache=True)
def _spring_update_c(t, memory, floats, ints):
    i = carray(ints, (ints[2],))
    return _spring_update(t, carray(memory, (i[0],)), carray(floats, (i[1],)), i)


class Spring(Block):
    """A compiled block as cosim/fused.py's docstring says to write one: state in its floats."""

    feedthrough = True
    inputs = (Port("u", 1, "m"),)
    outputs = (Port("y", 1, "N"),)
    output_cache = ("_memory",)

    def __init__(self, name, k, limit=1e9, defect=0.0, **kw):
        super().__init__(name, **kw)
        self._floats = np.array([k, limit, 0.0, 0.0])  # k, limit, the integral, the firing interval
        self.defect = defect  # added by the Python output only: a block whose two paths differ
        self._u = self._y = None

    def bind(self, u, y):
        self._memory, self._u, self._y = memory_of(y), u, y
        self._ints = kernel_ints(self._memory, self._floats, offset_in_memory(u.u, self._memory), 0)
        self._ints[4] = offset_in_memory(y.y, self._memory)

    def reset(self, ctx):
        self._floats[2:] = 0.0, ctx.dt

    def output(self, t, u, y):
        if y is not self._y:
            return call_detached(self.output, self, t, u, y)
        status = _spring_output(t, self._memory, self._floats, self._ints)
        if status:
            raise RuntimeError(f"spring limit at t={t}")
        self._memory[self._ints[4]] += self.defect

    def update(self, t, u):
        _spring_update(t, self._memory, self._floats, self._ints)

    def kernel(self):
        return Kernel(_spring_output_c.address, _spring_update_c.address, self._floats, self._ints)


class Wave(Block):
    """A Python source: a sine, with a NaN from ``nan_at`` on."""

    feedthrough = False
    outputs = (Port("y", 1, "N"),)

    def __init__(self, name, nan_at=np.inf, **kw):
        super().__init__(name, **kw)
        self.nan_at = nan_at

    def output(self, t, u, y):
        y.y[0] = np.nan if t >= self.nan_at - 1e-12 else 3.0 * np.sin(7.0 * t)


def _diagram(fmu, rng, defect=0.0, nan_at=np.inf, limit=1e9):
    """msd plant <- Sum(spring(plant.x), wave) at random periods and offsets."""
    periods = rng.choice([1, 2, 3, 5], size=4)
    offsets = [0] + [int(rng.integers(0, p)) for p in periods[1:]]  # an FMU starts at the run's start
    d = Diagram()
    d.add(FmuBlock("plant", fmu, period=int(periods[0]), offset=offsets[0]))
    d.add(Spring("spring", k=float(rng.uniform(5, 50)), limit=limit, defect=defect,
                 period=int(periods[1]), offset=offsets[1]))  # fmt: skip
    d.add(Wave("wave", nan_at=nan_at, period=int(periods[2]), offset=offsets[2]))
    d.add(Sum("sum", signs=(1.0, 1.0), unit="N", period=int(periods[3]), offset=offsets[3]))
    d.add(Constant("bias", value=0.25, unit="N"))
    d.connect("plant.x", "spring.u")
    d.connect("spring.y", "sum.u0")
    d.connect("wave.y", "sum.u1")
    d.connect("sum.y", "plant.F")
    return d.build()


def _run(built, folder, fused, duration=1.0, chunk_rows=97):
    """The run's end and its log (every signal, small chunks: the C loop flushes many times)."""
    with Recorder(folder, built, None, 1, chunk_rows=chunk_rows) as recorder:
        end = Master(built, 1e-3).run(duration, recorder, fused=fused)
    return end, load_log(folder).table()


def _differing(a, b) -> list[str]:
    """The columns whose values differ in any bit (NaN payloads and the sign of zero included)."""
    assert a.column_names == b.column_names and a.num_rows == b.num_rows

    def bits(table, name):
        values = table[name].to_numpy()
        return values.view(np.int64) if values.dtype == np.float64 else values

    return [name for name in a.column_names if not np.array_equal(bits(a, name), bits(b, name))]


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("version", [2, 3])
def test_the_fused_loop_is_the_python_loop_bit_for_bit_on_random_rates(msd_fmu, tmp_path, seed, version):
    built = _diagram(msd_fmu[version], np.random.default_rng(seed))
    python_end, python_log = _run(built, tmp_path / "python", fused=False)
    fused_end, fused_log = _run(built, tmp_path / "fused", fused=True)
    assert not python_end.fused and fused_end.fused
    assert python_end.ticks == fused_end.ticks == 1000
    assert _differing(python_log, fused_log) == []
    assert np.ptp(fused_log["plant.x"].to_numpy()) > 1e-3  # the plant moved: a real comparison


def test_the_comparison_sees_a_block_whose_two_paths_differ_by_one_bit(msd_fmu, tmp_path):
    """The check above can fail: a compiled output one ulp from its Python output is seen."""
    built = _diagram(msd_fmu[3], np.random.default_rng(0), defect=2.0**-40)
    _, python_log = _run(built, tmp_path / "python", fused=False)
    _, fused_log = _run(built, tmp_path / "fused", fused=True)
    assert "spring.y" in _differing(python_log, fused_log)


def test_auto_fuses_only_where_python_is_called_rarely(msd_fmu, tmp_path):
    d = Diagram()
    d.add(FmuBlock("plant", msd_fmu[3]))
    d.add(Wave("wave"))
    d.connect("wave.y", "plant.F")
    assert not Master(d.build(), 1e-3).run(0.1).fused  # a Python block at every tick
    d = Diagram()
    d.add(FmuBlock("plant", msd_fmu[3]))
    d.add(Spring("spring", k=20.0))
    d.add(Constant("bias", value=0.25, unit="N"))
    d.connect("plant.x", "spring.u")
    d.connect("spring.y", "plant.F")
    assert Master(d.build(), 1e-3).run(0.1).fused  # compiled blocks and the FMU only


def test_a_kernel_error_names_the_block_and_the_tick(msd_fmu, tmp_path):
    built = _diagram(msd_fmu[3], np.random.default_rng(2), limit=1e-4)
    with pytest.raises(RunError) as python_error:
        _run(built, tmp_path / "python", fused=False)
    with pytest.raises(RunError) as fused_error:
        _run(built, tmp_path / "fused", fused=True)
    assert "block 'spring' (Spring): its compiled output returned 3" in str(fused_error.value)
    assert fused_error.value.tick == python_error.value.tick > 0


def test_a_non_finite_signal_stops_both_loops_at_the_same_tick_with_the_same_log(msd_fmu, tmp_path):
    built = _diagram(msd_fmu[3], np.random.default_rng(3), nan_at=0.4)
    errors, logs = [], []
    for fused in (False, True):
        with pytest.raises(NonFiniteSignal) as error:
            _run(built, tmp_path / str(fused), fused=fused)
        errors.append(error.value)
        logs.append(load_log(tmp_path / str(fused)).table())
    assert str(errors[0]) == str(errors[1]) and errors[0].tick == errors[1].tick
    assert "wave.y" in str(errors[1])
    assert _differing(*logs) == [] and logs[1]["tick"].to_numpy()[-1] == errors[1].tick


def test_an_fmu_error_in_the_fused_loop_is_the_python_loops(faulty_fmu):
    messages = []
    for fused in (False, True):
        d = Diagram()
        block = d.add(FmuBlock("plant", faulty_fmu[3], parameters={"error_time": 0.05}, feedthrough=False))
        d.add(Constant("u", value=1.0, unit="1"))
        d.connect("u.y", "plant.u")
        with pytest.raises(RunError) as error:
            Master(d, 1e-3).run(1.0, fused=fused)
        messages.append((str(error.value), error.value.tick))
        block.close()
    assert messages[0] == messages[1] and messages[1][1] == 49


@pytest.mark.slow
def test_figure5_fused_is_figure5_in_python_bit_for_bit(tmp_path):
    """The study the fused loop is for: every signal of both cases, the audits' monitors included."""
    from cosim.runner import run_study
    from cosim.study import load_study

    study = load_study(ROOT / "studies" / "fig5_joint_sine.toml", ["study.duration=1.5"])
    results = {}
    for name, fused in (("python", False), ("fused", None)):
        results[name] = run_study(study, tmp_path / name, ["pd", "adaptive"], False, False, fused=fused)
        results[name].assert_ok()
    for case in ("pd", "adaptive"):
        assert results["fused"].case(case).fused and not results["python"].case(case).fused
        python_log, fused_log = (load_log(tmp_path / name / case / "log").table() for name in ("python", "fused"))
        assert _differing(python_log, fused_log) == []
        assert results["python"].case(case).metrics == results["fused"].case(case).metrics
