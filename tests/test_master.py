"""Master timing, zero-order hold, evaluation order and build-time checks."""

from __future__ import annotations

import numpy as np
import pytest

from cosim import Diagram, Master
from cosim.block import Block, Port
from cosim.errors import DiagramError, RunError
from cosim.library import Constant, Gain, Sum

from .helpers import Clock, Probe, Raiser


def test_period_3_offset_1_fires_at_1_4_7():
    d = Diagram()
    clock = d.add(Clock("c", period=3, offset=1))
    master = Master(d, 0.01)
    master.run(0.3)
    ticks = [round(t / 0.01) for t in clock.fired]
    assert ticks == list(range(1, 31, 3))


def test_no_drift_after_a_million_ticks():
    t0, h, n = 0.1, 1e-4, 1_000_000
    d = Diagram()
    clock = d.add(Clock("c", period=3, offset=1))
    Master(d, h, t0=t0).run(n * h)
    expected = [t0 + k * h for k in range(1, n + 1, 3)]
    assert len(clock.fired) == len(expected) == 333_334
    assert clock.fired == expected  # exactly t0 + k*h, bit for bit
    accumulated = t0
    for _ in range(n - 2):
        accumulated += h
    assert accumulated != clock.fired[-1]  # summing steps would have drifted


def test_outputs_are_held_between_firings():
    d = Diagram()
    d.add(Clock("slow", period=5))
    probe = d.add(Probe("p", unit="s"))
    d.connect("slow.t", "p.u")
    Master(d, 0.1).run(1.0)
    seen = np.array(probe.seen).ravel()
    expected = np.repeat(np.arange(0, 1.0, 0.5), 5)
    assert np.allclose(seen[:10], expected)
    assert len(seen) == 11


def test_feedthrough_blocks_see_their_sources_in_the_same_tick():
    d = Diagram()
    last = d.add(Gain("g2", k=3.0))  # added first, must run last
    d.add(Gain("g1", k=2.0))
    d.add(Constant("c", value=1.5))
    d.connect("g1.y", "g2.u")
    d.connect("c.y", "g1.u")
    master = Master(d, 0.1)
    names = [b.name for b in master.built.blocks]
    assert names.index("c") < names.index("g1") < names.index("g2")
    master.run(0.0)
    assert master.built.outputs["g2"].y[0] == 9.0  # 1.5 * 2 * 3 within tick 0
    assert last.output_port("y").size == 1


def test_algebraic_loop_is_rejected_naming_the_blocks():
    d = Diagram()
    d.add(Sum("s", signs=[1, 1]))
    d.add(Gain("g", k=0.5))
    d.add(Constant("c", value=1.0))
    d.connect("c.y", "s.u0")
    d.connect("g.y", "s.u1")
    d.connect("s.y", "g.u")
    with pytest.raises(DiagramError, match=r"algebraic loop through feedthrough blocks: (s -> g -> s|g -> s -> g)"):
        d.build()


class Adder(Block):
    """y = u now; ``late`` is only read in update (a non-feedthrough input of a feedthrough block)."""

    def __init__(self, name, **kw):
        super().__init__(name, **kw)
        self.inputs = (Port("u"), Port("late", feedthrough=False))
        self.outputs = (Port("y"),)
        self.late_seen = []

    def output(self, t, u, y):
        y.y[0] = u.u[0] + 1.0

    def update(self, t, u):
        self.late_seen.append(float(u.late[0]))


def test_an_input_read_only_in_update_closes_no_algebraic_loop():
    """A -> g -> A.late is no loop: A's output does not read late; update sees this tick's value."""
    d = Diagram()
    a = d.add(Adder("a"))
    d.add(Gain("g", k=2.0))
    d.add(Constant("c", value=1.0))
    d.connect("c.y", "a.u")
    d.connect("a.y", "g.u")
    d.connect("g.y", "a.late")
    Master(d, 0.1).run(0.2)
    assert a.late_seen == [4.0, 4.0]  # 2 * (1 + 1), from the same tick (ticks 0 and 1 update)


class Integrator(Block):
    """A non-feedthrough block: a loop through it is fine."""

    feedthrough = False
    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def reset(self, ctx):
        self.x, self.dt = 1.0, ctx.dt

    def output(self, t, u, y):
        y.y[0] = self.x

    def update(self, t, u):
        self.x += self.dt * u.u[0]


def test_loop_through_a_stateful_block_runs_and_is_exact():
    d = Diagram()
    d.add(Integrator("i"))
    d.add(Gain("g", k=-1.0))
    d.connect("i.y", "g.u")
    d.connect("g.y", "i.u")
    master = Master(d, 0.01)
    master.run(1.0)
    assert master.built.outputs["i"].y[0] == pytest.approx(0.99**100, rel=1e-12)


def test_unconnected_inputs_are_listed():
    d = Diagram()
    d.add(Sum("s", signs=[1, -1]))
    with pytest.raises(DiagramError, match="unconnected inputs: s.u0, s.u1"):
        d.build()


def test_size_and_unit_mismatches_name_the_wire():
    d = Diagram()
    d.add(Constant("c", value=[1.0, 2.0], unit="m"))
    d.add(Gain("g", size=1))
    d.connect("c.y", "g.u")
    with pytest.raises(DiagramError, match=r"wire c.y -> g.u: size 2 does not match size 1"):
        d.build()
    d = Diagram()
    d.add(Constant("c", value=1.0, unit="m"))
    d.add(Gain("g", unit_in="rad"))
    d.connect("c.y", "g.u")
    with pytest.raises(DiagramError, match="wire c.y -> g.u: unit 'm' does not match 'rad'"):
        d.build()


def test_misspelt_names_get_suggestions():
    d = Diagram()
    d.add(Constant("source", value=1.0))
    d.add(Gain("g"))
    d.connect("sourse.y", "g.u")
    with pytest.raises(DiagramError, match="no block named 'sourse'; did you mean 'source'"):
        d.build()
    d = Diagram()
    d.add(Constant("source", value=1.0))
    d.add(Gain("g"))
    d.connect("source.yy", "g.u")
    with pytest.raises(DiagramError, match="block 'source' has no output 'yy'; did you mean 'y'"):
        d.build()


def test_an_input_cannot_be_connected_twice_and_names_must_be_unique():
    d = Diagram()
    d.add(Constant("a"))
    d.connect("a.y", "g.u")
    with pytest.raises(DiagramError, match="input g.u is connected twice"):
        d.connect("a.y", "g.u")
    with pytest.raises(DiagramError, match="two blocks are named 'a'"):
        d.add(Constant("a"))


def test_inputs_are_read_only_views():
    class Vandal(Block):
        inputs = (Port("u"),)

        def output(self, t, u, y):
            u.u[0] = 99.0

    d = Diagram()
    d.add(Constant("c", value=1.0))
    d.add(Vandal("v"))
    d.connect("c.y", "v.u")
    with pytest.raises(RunError, match="read-only"):
        Master(d, 0.1).run(0.1)


def test_a_block_exception_becomes_a_run_error_with_the_tick():
    d = Diagram()
    d.add(Raiser("r", at=0.5))
    with pytest.raises(RunError, match=r"RuntimeError at t=0.5 s \(tick 5\): boom") as info:
        Master(d, 0.1).run(1.0)
    assert info.value.tick == 5


def test_duration_must_be_a_whole_number_of_steps():
    d = Diagram()
    d.add(Constant("c"))
    with pytest.raises(Exception, match="not a whole number of steps"):
        Master(d, 0.001).run(0.0105)


def test_block_parameters_cannot_shadow_the_firing_schedule():
    from cosim.library import Sine

    d = Diagram()
    sine = d.add(Sine("s", amplitude=[1.0, 2.0], frequency=1.0, mean=[0.5, 0.5], period=2, offset=1))
    master = Master(d, 0.25)
    master.run(0.25)  # ticks 0 and 1: fires at tick 1 only
    assert (sine.period, sine.offset) == (2, 1)
    assert np.allclose(master.built.outputs["s"].y, [1.5, 2.5])


@pytest.mark.parametrize("tabulated", [True, False], ids=["phase-table", "block-by-block"])
def test_mixed_periods_and_offsets_fire_exactly_as_the_rule_says(tabulated, monkeypatch):
    """The precomputed schedule (or its fallback) fires a block at k >= offset, (k - offset) % period == 0."""
    from cosim.master import Schedule

    if not tabulated:
        monkeypatch.setattr(Schedule, "MAX_PHASES", 1)
    d = Diagram()
    specs = [(1, 0), (2, 1), (3, 4), (5, 0), (7, 9), (4, 13)]
    clocks = [d.add(Clock(f"c{i}", period=p, offset=o)) for i, (p, o) in enumerate(specs)]
    Master(d, 0.01).run(1.0)
    for clock, (period, offset) in zip(clocks, specs, strict=True):
        ticks = [round(t / 0.01) for t in clock.fired]
        assert ticks == [k for k in range(101) if k >= offset and (k - offset) % period == 0]


def test_the_tick_profile_counts_every_firing_and_the_whole_run():
    from cosim.master import TickProfile, profile_table

    d = Diagram()
    d.add(Clock("fast", period=1))
    d.add(Clock("slow", period=4, offset=2))
    profile = TickProfile()
    Master(d, 0.01).run(1.0, profile=profile)
    figures = profile.as_dict()
    assert figures["ticks"] == 101
    assert figures["parts"]["fast.output"]["calls"] == 101
    assert figures["parts"]["slow.output"]["calls"] == len(range(2, 101, 4))
    assert "fast.update" not in figures["parts"]  # the base class's no-op is never called
    assert 0 < sum(p["us_per_tick"] for p in figures["parts"].values()) < figures["total_us_per_tick"]
    assert "slow.output" in profile_table(figures)


def test_a_constant_source_is_computed_once_and_holds_its_value(tmp_path):
    from cosim import Recorder, load_log
    from cosim.master import TickProfile

    d = Diagram()
    d.add(Constant("c", value=[2.5, -1.0], unit="m", offset=3))
    d.add(Gain("g", k=2.0, size=2, unit_in="m", unit_out="m"))
    d.connect("c.y", "g.u")
    built = d.build()
    profile = TickProfile()
    with Recorder(tmp_path / "log", built) as recorder:
        Master(built, 0.01).run(0.2, recorder=recorder, profile=profile)
    assert profile.calls["c.output"] == 1
    log = load_log(tmp_path / "log")
    assert np.all(log["c.y"][:3] == 0.0) and np.all(log["c.y"][3:] == [2.5, -1.0])  # from its offset on
    assert np.all(log["g.y"][3:] == [5.0, -2.0])


def test_a_block_whose_finish_fails_is_logged_and_the_run_kept(caplog):
    """finish() errors are reported, not swallowed, and do not turn a good run into a failed one."""
    from cosim.library import Constant

    class BadFinish(Constant):
        def finish(self) -> None:
            raise OSError("device gone")

    d = Diagram()
    d.add(BadFinish("c"))
    with caplog.at_level("WARNING", logger="cosim.master"):
        result = Master(d.build(), 0.1).run(0.3)
    assert result.ticks == 3
    assert "block c: finish failed: OSError: device gone" in caplog.text


def test_finite_signals_whose_sum_overflows_are_not_taken_for_a_nan():
    """The NaN check sums the memory; two values near the largest float overflow that sum, not the run."""
    from cosim.library import Constant

    d = Diagram()
    d.add(Constant("big", value=[1e308, 1e308]))
    master = Master(d, 1e-3)
    master.run(0.01)
    assert np.all(master.built.outputs["big"]["y"] == 1e308)


class SlowStart(Constant):
    """A constant whose reset takes 0.2 s, as a block loading compiled kernels does."""

    def reset(self, ctx) -> None:
        import time

        time.sleep(0.2)
        super().reset(ctx)


def test_the_loop_time_is_the_ticks_alone():
    """RunEnd.loop_s (a case's loop_time_s, the benchmark's tick) leaves the blocks' resets out."""
    import time

    d = Diagram()
    d.add(SlowStart("c", value=1.0))
    start = time.perf_counter()
    end = Master(d, 1e-3).run(0.1)
    whole = time.perf_counter() - start
    assert whole > 0.2 and 0.0 < end.loop_s < whole - 0.19


class _Draws(Block):
    """Draws three numbers from its run's generator at each reset."""

    outputs = (Port("y"),)

    def reset(self, ctx) -> None:
        self.drawn = ctx.rng.random(3)


def test_each_block_draws_from_its_own_stream_of_the_study_seed_and_its_name():
    """``ctx.rng`` is ``default_rng([seed, crc32(name)])``, made at its first use: adding a block or
    renaming another leaves a block's numbers as they were, and another seed changes them."""
    import zlib

    def drawn(seed: int, names: list[str]) -> dict[str, np.ndarray]:
        d = Diagram()
        blocks = [d.add(_Draws(name)) for name in names]
        Master(d, 0.1, seed=seed).run(0.1)
        return {b.name: b.drawn for b in blocks}

    alone, with_others = drawn(7, ["a"]), drawn(7, ["z", "a", "b"])
    assert np.array_equal(alone["a"], with_others["a"])
    assert np.array_equal(alone["a"], np.random.default_rng([7, zlib.crc32(b"a")]).random(3))
    assert not np.array_equal(with_others["a"], with_others["b"]) and not np.array_equal(
        alone["a"], drawn(8, ["a"])["a"]
    )
