"""Model-exchange FMUs as plants: CVode inside the block, FMI's event loop, against FMPy and exact solutions.

The oracles are ``fmpy.simulate_fmu`` on the same FMU (its own CVode loop, with events recorded
off so both have one row per step), the bouncing ball's closed-form flight, and the stiff chain's
exact zero-order-hold solution (a matrix exponential). Both solvers are tolerance-limited: they
agree to what their tolerances allow, not to the last bit.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.linalg import expm

from cosim import Diagram, FmuBlock, Master
from cosim.block import Block, Port
from cosim.errors import InputError, RunError
from cosim.library import Constant

VERSIONS = [2, 3]
H = 1e-3
G, E, V_MIN = 9.81, 0.7, 0.1
TIGHT = {"relative_tolerance": 1e-10}


def _run(diagram: Diagram, block: str, duration: float, observed) -> tuple[dict[str, np.ndarray], object]:
    master = Master(diagram, H)
    rows: list[list[float]] = []

    class Rows:
        decimation = 1

        def sample(self, k, t):
            rows.append([t] + [float(master.built.outputs[block][name][0]) for name in observed])

    try:
        end = master.run(duration, recorder=Rows())
    finally:
        for b in master.built.blocks:
            b.close()
    table = np.array(rows)
    return {"time": table[:, 0], **{name: table[:, i + 1] for i, name in enumerate(observed)}}, end


def _ball(fmu, duration=3.0, lift=None, **kwargs):
    d = Diagram()
    d.add(FmuBlock("ball", fmu, **kwargs))
    d.add(lift or Constant("lift", value=0.0))
    d.connect("lift.y", "ball.lift")
    return _run(d, "ball", duration, ("h", "v", "bounces", "resting"))


def _analytic_ball(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Height and velocity of the ball dropped from 1 m: flights between bounces, resting after."""
    h, v = 1.0 - 0.5 * G * t**2, -G * t
    bounce, speed = np.sqrt(2.0 / G), E * G * np.sqrt(2.0 / G)
    while True:
        after = t >= bounce
        if speed < V_MIN:
            h[after], v[after] = 0.0, 0.0
            return h, v
        s = t[after] - bounce
        h[after], v[after] = speed * s - 0.5 * G * s**2, speed - G * s
        bounce, speed = bounce + 2.0 * speed / G, E * speed


@pytest.mark.parametrize("version", VERSIONS)
def test_the_bouncing_ball_matches_fmpy_simulate_fmu(ball_fmu, version):
    ours, end = _ball(ball_fmu[version], solver=TIGHT)
    fmpy = simulate_fmu(
        str(ball_fmu[version]),
        stop_time=3.0,
        output_interval=H,
        relative_tolerance=1e-10,
        output=["h", "v", "bounces", "resting"],
        record_events=False,
    )
    assert end.ended_by is None and len(fmpy) == len(ours["time"])
    np.testing.assert_array_equal(ours["time"], fmpy["time"])
    np.testing.assert_array_equal(ours["bounces"], fmpy["bounces"])  # every event in the same step
    np.testing.assert_array_equal(ours["resting"], fmpy["resting"])
    assert ours["bounces"][-1] == 11  # the twelfth bounce would be under v_min: the ball rests
    # Measured: 3.9e-10 m and 2.3e-8 m/s (v jumps at a bounce, so an event located to the
    # solvers' tolerance shows in v first).
    assert np.abs(ours["h"] - fmpy["h"]).max() < 4e-9
    assert np.abs(ours["v"] - fmpy["v"]).max() < 2e-7


def test_the_ball_follows_its_closed_form_flight_and_the_error_falls_with_the_tolerance(ball_fmu):
    errors = []
    for tolerance in (1e-6, 1e-8, 1e-10):
        ours, _ = _ball(ball_fmu[3], solver={"relative_tolerance": tolerance})
        h, v = _analytic_ball(ours["time"])
        errors.append(np.abs(ours["h"] - h).max())
        assert np.abs(ours["v"] - v).max() < 1e3 * tolerance  # the velocity after each located bounce
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-8


def test_a_time_event_between_steps_happens_at_its_time(ball_fmu):
    ours, _ = _ball(ball_fmu[2], duration=0.4, parameters={"push_time": 0.2005}, solver=TIGHT)
    t, v = ours["time"], ours["v"]
    pushed = t > 0.2005
    assert np.abs(v[~pushed] + G * t[~pushed]).max() < 1e-12
    assert np.abs(v[pushed] - (2.0 - G * t[pushed])).max() < 1e-12  # exactly push_dv, at push_time


class Switch(Block):
    """1 until ``at``, then ``after``: a held input that changes once."""

    outputs = (Port("y", 1),)

    def __init__(self, name: str, at: float, after: float):
        super().__init__(name)
        self.at, self.after = at, after

    def output(self, t, u, y):
        y["y"][0] = 0.0 if t < self.at - 1e-12 else self.after


def test_an_input_change_is_an_input_event_the_ball_reacts_to(ball_fmu):
    # Lifted at 12 m/s2 (more than g) from t = 2.9 s, the resting ball rises: an event at the input change.
    ours, _ = _ball(ball_fmu[3], duration=3.2, lift=Switch("lift", 2.9, 12.0), solver=TIGHT)
    t = ours["time"]
    later = t > 2.9
    assert ours["resting"][np.flatnonzero(later)[0] - 1] == 1 and not ours["resting"][later].any()
    expected = 0.5 * (12.0 - G) * (t[later] - 2.9) ** 2
    assert np.abs(ours["h"][later] - expected).max() < 1e-9


def test_an_fmu_that_ends_the_simulation_in_an_event_ends_the_run_cleanly(ball_fmu):
    ours, end = _ball(ball_fmu[3], parameters={"max_bounces": 3})
    third = np.sqrt(2.0 / G) * (1.0 + 2.0 * E + 2.0 * E**2)  # the third bounce's time
    assert end.ended_by is not None and "after 3 bounces" in end.ended_by
    assert end.t_end <= third < end.t_end + H  # the run keeps every row up to the step it ended in
    assert ours["time"][-1] == end.t_end


def test_a_chattering_model_stops_the_run_with_a_clear_message(ball_fmu):
    # With no resting speed the bounces pile up before t = 2.56 s (a Zeno ball).
    with pytest.raises(RunError, match=r"more than 1000 events between t=2\.5\d* s .*chattering"):
        _ball(ball_fmu[3], parameters={"v_min": 0.0})


def _stiff(fmu, u: Block, interface: str, solver=None):
    d = Diagram()
    d.add(FmuBlock("p", fmu, interface=interface, solver=solver))
    d.add(u)
    d.connect(f"{u.name}.y", "p.u")
    return _run(d, "p", 1.0, ("x_fast", "x_slow"))[0]


def _exact_zoh(u: np.ndarray, k_fast=1e4, k_slow=1.0) -> np.ndarray:
    """x(t_k) of the chain with u held over each step, from the matrix exponential."""
    a = np.array([[-k_fast, 0.0], [k_slow, -k_slow]])
    b = np.array([k_fast, 0.0])
    ad = expm(a * H)
    bd = np.linalg.solve(a, (ad - np.eye(2)) @ b)
    x, out = np.zeros(2), [np.zeros(2)]
    for uk in u[:-1]:
        x = ad @ x + bd * uk
        out.append(x)
    return np.array(out)


class Staircase(Block):
    """A sine sampled at every tick: an input that changes every step."""

    outputs = (Port("y", 1),)

    def output(self, t, u, y):
        y["y"][0] = np.sin(2 * np.pi * 3.0 * t)


@pytest.mark.parametrize("version", VERSIONS)
def test_a_stiff_plant_matches_its_exact_solution_and_fmpy_with_an_input_that_changes_every_step(stiff_fmu, version):
    fmu = stiff_fmu[version]
    ours = _stiff(fmu, Staircase("u"), "model_exchange", TIGHT)
    u = np.sin(2 * np.pi * 3.0 * ours["time"])
    exact = _exact_zoh(u)
    # FMPy gets the same staircase as an input table with a step at every tick.
    steps = np.repeat(ours["time"], 2)[1:]
    table = np.array(list(zip(steps, np.repeat(u, 2)[:-1], strict=True)), dtype=[("time", float), ("u", float)])
    fmpy = simulate_fmu(
        str(fmu), fmi_type="ModelExchange", stop_time=1.0, output_interval=H, input=table,
        relative_tolerance=1e-10, record_events=False,
    )  # fmt: skip
    for name, column in (("x_fast", 0), ("x_slow", 1)):
        assert np.abs(ours[name] - exact[:, column]).max() < 2e-9
        assert np.abs(ours[name] - fmpy[name]).max() < 2e-9
    # The same FMU's co-simulation build (RK4 at 1e-5 s) agrees with both.
    cs = _stiff(fmu, Staircase("u"), "co_simulation")
    assert np.abs(cs["x_fast"] - exact[:, 0]).max() < 1e-8


def test_the_same_block_runs_twice_with_the_same_result(stiff_fmu):
    d = Diagram()
    d.add(FmuBlock("p", stiff_fmu[3], interface="model_exchange"))
    d.add(Staircase("u"))
    d.connect("u.y", "p.u")
    master = Master(d, H)
    finals = []
    try:
        for _ in range(2):
            master.run(0.3)
            finals.append(master.built.outputs["p"]["x_slow"].copy())
    finally:
        for b in master.built.blocks:
            b.close()
    np.testing.assert_array_equal(finals[0], finals[1])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"interface": "co_simulation"}, r"'co_simulation' is not offered by FMU .* \(it offers: model_exchange\)"),
        ({"solver": {"tolerance": 1e-6}}, r"solver\.tolerance: unknown key \(known: relative_tolerance, max_step\)"),
        ({"solver": {"max_step": -1.0}}, r"solver\.max_step: expected a positive number"),
    ],
)  # fmt: skip
def test_a_bad_interface_or_solver_setting_is_refused(ball_fmu, kwargs, message):
    with pytest.raises(InputError, match=message):
        FmuBlock("ball", ball_fmu[3], **kwargs)


def test_a_solver_on_a_co_simulation_block_is_refused(stiff_fmu):
    with pytest.raises(InputError, match="solver: only a model-exchange FMU block has one"):
        FmuBlock("p", stiff_fmu[3], solver=TIGHT)
    assert FmuBlock("p", stiff_fmu[3]).interface == "co_simulation"  # the default where both are offered


def test_a_study_runs_a_model_exchange_plant_and_records_the_solver(ball_fmu, tmp_path):
    import json

    from cosim.recorder import load_log

    study = tmp_path / "ball.toml"
    body = f"""[study]
duration = 2.0
step = 0.001
[plant]
fmu = "{ball_fmu[3].as_posix()}"
interface = "model_exchange"
solver = {{ relative_tolerance = 1e-9 }}
parameters = {{ max_bounces = 2 }}
[blocks.lift]
type = "Constant"
parameters = {{ value = 0.0, unit = "m/s2" }}
[wires]
"plant.lift" = "lift.y"
"""
    study.write_text(body)
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(study), "--out", str(tmp_path / "out"), "--quiet"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    case = summary["cases"]["default"]
    assert case["status"] == "terminated" and "after 2 bounces" in case["ended_by"]
    log = load_log(tmp_path / "out" / "default" / "log")
    plant = log.metadata["blocks"]["plant"]
    assert log["plant.bounces"][-1] == 1  # the last row is the step before the one the FMU ended in
    assert plant["interface"] == "model_exchange" and plant["solver"]["relative_tolerance"] == 1e-9
    study.write_text(body.replace("relative_tolerance = 1e-9", "relative_tol = 1e-9"))
    done = subprocess.run(
        [sys.executable, "-m", "cosim", "run", str(study), "--out", str(tmp_path / "out2"), "--quiet"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and "plant: solver.relative_tol: unknown key" in done.stderr
