"""The adaptive controller blocks, the Lyapunov function on the ideal plant, and Figure 5."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controllers.blocks.adaptive import AdaptiveFeedforward, JointReference, SlidingPD
from controllers.blocks.trajectories import JointSine
from controllers.dynamics.closed_forms import mass_matrix, rotor_inertia_matrix
from controllers.dynamics.gains import eq40_gains
from controllers.dynamics.parameters import rule_base
from controllers.dynamics.robot_files import find_robot
from controllers.dynamics.slotine_li import regressor, true_parameters
from controllers.dynamics.tree import from_robot
from cosim.block import RunContext
from cosim.library import LowPass

from .conftest import STUDIES

TEST_STUDIES = Path(__file__).parent / "studies"


@pytest.mark.slow
@pytest.mark.parametrize("parametrization", ["base", "full"])
def test_lyapunov_function_does_not_increase_on_the_rigid_ideal_plant(cosim_run, parametrization: str):
    """V = 1/2 (s^T H s + a~^T P^-1 a~) of eq. 5 from the log, true parameters from the robot file
    (their base combinations when the base set is adapted)."""
    result = cosim_run(
        TEST_STUDIES / "lyapunov_rigid.toml",
        settings=[f"blocks.adaptive.parameters.parametrization={parametrization!r}"],
    )
    result.assert_ok()
    log = result.log()
    meta = log.metadata["blocks"]["adaptive"]
    assert meta["parametrization"] == parametrization
    P = np.array(meta["P"])
    tree = from_robot(find_robot("wam4"))
    R = rotor_inertia_matrix(tree)
    a_true = true_parameters(tree)
    if parametrization == "base":
        base = rule_base(tree)
        a_true = base.place(base.reduce(a_true))
    a_hat, q, s = log["adaptive.a_hat"], log["plant.q"], log["reference.s"]
    adapted = P > 0
    if "P_matrix" in meta:  # the full set's gains projected on the base parameters: M P M^T
        idx, P_inv = base.independent, np.linalg.inv(np.array(meta["P_matrix"]))
        assert np.array_equal(idx, meta["base_indices"])
        parameter_term = [0.5 * (a_hat[k] - a_true)[idx] @ P_inv @ (a_hat[k] - a_true)[idx] for k in range(len(log))]
    else:
        parameter_term = [0.5 * np.sum((a_hat[k] - a_true)[adapted] ** 2 / P[adapted]) for k in range(len(log))]
    V = np.array([0.5 * s[k] @ (mass_matrix(tree, q[k]) + R) @ s[k] + parameter_term[k] for k in range(len(log))])
    # base: 25 inertial + 12 friction, all excited; full: the 45 of 56 the trajectory excites
    assert adapted.sum() == (37 if parametrization == "base" else 45)
    # Discrete-time tolerance: 1e-6 of V(0) per 1 ms sample (measured: V never rose, max step -3e-6).
    assert np.max(np.diff(V)) < 1e-6 * V[0]
    assert V[-1] < 0.95 * V[0]
    early, late = (np.sqrt(np.mean(s[m] ** 2)) for m in (log.t < 0.2, log.t > 1.8))
    assert late < 0.25 * early  # s tends to zero


@pytest.mark.slow
def test_fig5_end_to_end_short(cosim_run):
    result = cosim_run(STUDIES / "fig5_joint_sine.toml", settings=["study.duration=3.0"])
    result.assert_ok()
    comparisons = result.comparisons
    for name in ("improvement_after_1s", "transient_max_error_ratio", "rms_torque_ratio"):
        assert len(comparisons[name]) == 4
    assert min(comparisons["improvement_after_1s"]) > 4.0  # 10-25 over 10 s; less in 3 s
    assert all(0.7 < r < 1.3 for r in comparisons["rms_torque_ratio"])
    pd, adaptive = (result.cases[c].metrics for c in ("pd", "adaptive"))
    assert len(pd["rms_error_after_1s_deg"]) == 4 and len(adaptive["rms_torque"]) == 4
    work = float(result.log("adaptive")["plant.W_in"][-1])
    assert abs(adaptive["energy_residual"]) < 2e-7 * work  # measured 1.1e-7 of 187 J
    meta = result.log("adaptive").metadata["blocks"]["adaptive"]
    assert meta["parametrization"] == "base" and meta["adapted"] == 37  # 25 inertial + 12 friction


@pytest.mark.slow
def test_fig5_energy_residual_is_the_plants_fourth_order_truncation(cosim_run):
    """E - E0 - W + D of the plant on Figure 5 is its RK4 error: halving the internal step divides it by about
    16 (measured 17). The paper's 4096-count resolvers make the torques noisier than 16-bit ones did, and the
    residual grew with them (2e-5 J in 3 s); a modelling error in the energy bookkeeping would not converge."""
    settings = ["study.duration=3.0"]
    coarse = cosim_run(STUDIES / "fig5_joint_sine.toml", case="adaptive", settings=settings)
    fine = cosim_run(
        STUDIES / "fig5_joint_sine.toml", case="adaptive", settings=[*settings, "plant.parameters.internal_step=2.5e-5"]
    )
    residuals = [abs(r.cases["adaptive"].metrics["energy_residual"]) for r in (coarse, fine)]
    assert residuals[1] < residuals[0] / 8, residuals


def test_reference_velocity_and_sliding_variable():
    from cosim.block import Signals

    block = JointReference("r", n=2, lambda_=[10.0, 20.0])

    u = Signals(
        {
            "q": np.array([1.0, 2.0]),
            "qd": np.array([0.5, -0.5]),
            "q_d": np.array([1.1, 1.8]),
            "qd_d": np.array([0.4, -0.2]),
            "qdd_d": np.array([3.0, -1.0]),
        }
    )
    y = Signals({name: np.zeros(2) for name in ("qd_r", "qdd_r", "s", "e")})
    block.output(0.0, u, y)
    assert np.allclose(y.e, [0.1, -0.2])
    assert np.allclose(y.qd_r, [0.4 + 10 * 0.1, -0.2 + 20 * -0.2])  # eq. 2
    assert np.allclose(y.qdd_r, [3.0 - 10 * 0.1, -1.0 - 20 * -0.3])  # its derivative
    assert np.allclose(y.s, u.qd - y.qd_r)  # eq. 3


def test_anti_aliased_outputs_pass_the_desired_motion_and_null_the_sampler_rate():
    """The period mean: a velocity error oscillating at the 200 Hz sampler's rate (or a multiple) averages
    to exactly zero, a constant one passes; qd_d and qdd_d pass untouched; the unfiltered outputs are eq. 2-3."""
    from cosim.block import Signals

    lam = np.array([10.0, 20.0])
    block = JointReference("r", n=2, lambda_=lam, anti_alias_average=10, period=2)
    block.reset(RunContext(0.0, 2.5e-4, 5e-4, np.random.default_rng(0)))
    names = ("qd_r", "qdd_r", "s", "e", "qd_f", "qdd_r_f", "s_f")
    y = Signals({name: np.zeros(2) for name in names})
    q_d, qd_d, qdd_d = np.array([1.0, 2.0]), np.array([0.4, -0.2]), np.array([3.0, -1.0])
    offset = np.array([0.05, -0.02])
    for k in range(40):
        t = 5e-4 * k
        ripple = 0.3 * np.array([np.sin(2 * np.pi * 200 * t + 0.3), np.cos(2 * np.pi * 400 * t)])
        u = Signals({"q": q_d - 0.01, "qd": qd_d + offset + ripple, "q_d": q_d, "qd_d": qd_d, "qdd_d": qdd_d})
        block.output(t, u, y)
        block.update(t, u)
    assert np.allclose(y.qd_f, qd_d + offset, atol=1e-12)
    assert np.allclose(y.qdd_r_f, qdd_d - lam * offset, atol=1e-12)
    assert np.allclose(y.s_f, offset - lam * 0.01, atol=1e-12)  # q - q_d = -0.01: s_f = LP(qd~) + lam q~
    assert np.allclose(y.s, u.qd - y.qd_r) and not np.allclose(y.s, y.s_f)  # the P.D. still sees it all


def test_projection_keeps_friction_and_rotor_estimates_nonnegative():
    """A sliding variable that pushes the friction estimates negative: clipped at 0 with the projection,
    negative without; the other estimates take the same steps either way on the first step."""
    from cosim.block import Signals

    trajectory = {"centre": [0.0, 0.6, 0.0, 1.6]}
    free = AdaptiveFeedforward("f", gain_trajectory=trajectory, gamma=50.0)
    held = AdaptiveFeedforward("h", gain_trajectory=trajectory, gamma=50.0, projection="nonnegative")
    assert len(held.nonnegative) == 15  # rotors 2-3-4 (rotor 1 is grouped into link1.Jyy) and 12 friction
    q, qd_r, qdd_r = np.array([0.1, 0.6, -0.2, 1.5]), 0.8 * np.ones(4), np.zeros(4)
    s = 0.3 * np.ones(4)  # qd above qd_r > 0: the rate of Ds+ and Dv is -P s (...) < 0
    estimates = []
    for block in (free, held):
        block.reset(RunContext(0.0, 2.5e-4, 5e-3, np.random.default_rng(0)))
        y = Signals({"tau_ff": np.zeros(4), "a_hat": np.zeros(block.a_hat.size)})
        u = Signals({"q": q, "qd": qd_r + s, "qd_r": qd_r, "qdd_r": qdd_r, "s": s})
        for _ in range(5):
            block.output(0.0, u, y)
            block.update(0.0, u)
        estimates.append(block.a_hat.copy())
    friction = slice(-12, None)
    assert np.min(estimates[0][friction]) < 0 and np.min(estimates[1][friction]) == 0.0
    assert np.all(estimates[1][held.nonnegative] >= 0.0)
    with pytest.raises(Exception, match="projection"):
        AdaptiveFeedforward("x", projection="box")


def test_sliding_pd_is_the_pd_with_kp_equal_kd_lambda():
    from cosim.block import Signals

    kd, lam = np.array([10.0, 3.0]), np.array([90.0, 200.0])
    e, ed = np.array([0.01, -0.02]), np.array([0.1, 0.3])  # q_d - q and qd_d - qd
    s = -(ed + lam * e)
    y = Signals({"tau": np.zeros(2)})
    SlidingPD("pd", kd=kd).output(0.0, Signals({"s": s, "tau_ff": np.zeros(2)}), y)
    assert np.allclose(y.tau, (kd * lam) * e + kd * ed)


def test_adams_bashforth_integrates_the_adaptation():
    block = AdaptiveFeedforward("a", robot="wam4", gain_trajectory={"centre": [0.0, 0.6, 0.0, 1.6]})
    block.reset(RunContext(0.0, 2.5e-4, 5e-3, np.random.default_rng(0)))
    rates = [np.full(block.a_hat.size, 1.0), np.full(block.a_hat.size, 3.0)]
    for rate in rates:
        block.rate[:] = rate
        block.update(0.0, None)
    # Euler, then a_1 + dt (3/2 r_1 - 1/2 r_0)
    assert np.allclose(block.a_hat, 5e-3 * 1.0 + 5e-3 * (1.5 * 3.0 - 0.5 * 1.0))


def test_eq40_gains_normalise_each_column_and_skip_unexcited_ones():
    tree = from_robot(find_robot("wam4"))
    c, A, w = np.array([0.0, 0.6, 0.0, 1.6]), np.pi / 4, 2 * np.pi
    times = np.linspace(0, 1, 100, endpoint=False)
    P = eq40_gains(
        tree,
        lambda t: c + A * np.sin(w * t),
        lambda t: A * w * np.cos(w * t) * np.ones(4),
        lambda t: -A * w * w * np.sin(w * t) * np.ones(4),
        times,
        gamma=2.0,
    )
    total = sum(
        np.sum(
            regressor(
                tree,
                c + A * np.sin(w * t),
                *(A * w * np.cos(w * t) * np.ones((2, 4))),
                -A * w * w * np.sin(w * t) * np.ones(4),
            )
            ** 2,
            axis=0,
        )
        * 0.01
        for t in times
    )
    excited = total > 1e-14 * total.max()
    assert np.allclose(P[excited] * total[excited], 2.0)
    assert np.all(P[~excited] == 0) and (~excited).sum() > 0  # e.g. link 1's mass: its axis is vertical


def test_joint_sine_ramp_is_smooth_and_consistent():
    sine = JointSine("s", centre=[0.0, 0.6, 0.0, 1.6], amplitude=0.5, cycle=1.0, ramp=0.5)
    from cosim.block import Signals

    y = Signals({"q_d": np.zeros(4), "qd_d": np.zeros(4), "qdd_d": np.zeros(4)})
    h = 1e-5
    for t in (0.0, 0.2, 0.49, 0.7):
        values = []
        for tt in (t - h, t, t + h):
            sine.output(tt, None, y)
            values.append((y.q_d.copy(), y.qd_d.copy(), y.qdd_d.copy()))
        (qm, vm, _), (q0, v0, a0), (qp, vp, _) = values
        assert np.allclose((qp - qm) / (2 * h), v0, atol=1e-5)
        assert np.allclose((vp - vm) / (2 * h), a0, atol=1e-3)
    sine.output(0.0, None, y)
    assert np.allclose(y.qd_d, 0.0) and np.allclose(y.q_d, [0.0, 0.6, 0.0, 1.6])  # starts at rest


def test_low_pass_has_its_corner_where_it_says():
    block = LowPass("f", cutoff=10.0, order=1)
    block.reset(RunContext(0.0, 1e-4, 1e-4, np.random.default_rng(0)))
    from cosim.block import Signals

    u, y = Signals({"u": np.zeros(1)}), Signals({"y": np.zeros(1)})
    block.output(0.0, u, y)
    u.u[0] = 1.0
    for _ in range(int(1 / (2 * np.pi * 10) / 1e-4)):  # one time constant
        block.update(0.0, u)
    block.output(0.0, u, y)
    assert y.y[0] == pytest.approx(1 - np.exp(-1), rel=1e-3)


def _bounded(log) -> tuple[bool, str]:
    """No burst: every 10 s window's RMS error within 1.5 times the [10 s, 20 s) window's and under 0.01 deg,
    and the largest parameter norm of the second half within 1.25 times that of [T/6, T/2)."""
    t, e = log.t, np.degrees(log["reference.e"])
    norm = np.linalg.norm(log["adaptive.a_hat"], axis=1)

    def rms(a, b):
        m = (t >= a) & (t < b)
        return np.sqrt(np.mean(e[m] ** 2, axis=0))

    reference = rms(10, 20)
    for start in np.arange(10.0, t[-1] - 9.999, 10.0):
        window = rms(start, start + 10)
        if np.any(window > 1.5 * reference) or np.any(window > 0.01):
            return False, f"RMS error {np.round(window, 4)} deg in [{start:g}, {start + 10:g}) s"
    end = t[-1]
    early, late = np.max(norm[(t >= end / 6) & (t < end / 2)]), np.max(norm[t >= end / 2])
    if late > 1.25 * early:
        return False, f"parameter norm {early:.3g} -> {late:.3g}"
    return True, "bounded"


@pytest.mark.slow
def test_fig5_adaptive_stays_bounded_for_120_seconds(cosim_run):
    """The long-run drift of ../shared/control-notes.md: 10 s would hide it (studies/fig5_long.toml runs 600 s)."""
    result = cosim_run(
        STUDIES / "fig5_joint_sine.toml", case="adaptive", settings=["study.duration=120.0", "record.decimation=40"]
    )
    result.assert_ok()
    bounded, reason = _bounded(result.log("adaptive"))
    assert bounded, reason


@pytest.mark.slow
def test_the_boundedness_check_trips_on_a_law_that_drifts(cosim_run):
    """The same check on a law that bursts early (eq. 40 on the base regressor at gamma 3000, without dead
    zone or projection: its estimates run away within seconds)."""
    result = cosim_run(
        STUDIES / "fig5_joint_sine.toml",
        case="adaptive",
        settings=[
            "study.duration=30.0",
            "record.decimation=40",
            "blocks.adaptive.parameters.base_gains='eq40'",
            "blocks.adaptive.parameters.gamma=3000.0",
            "blocks.adaptive.parameters.dead_zone=0.0",
            "blocks.adaptive.parameters.projection='none'",
        ],
    )
    bounded, reason = _bounded(result.log("adaptive"))
    assert not bounded, reason


def _drive(block: AdaptiveFeedforward, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Feed the block the same random states for ``steps`` adaptation steps; torques and final a_hat."""
    from cosim.block import Signals

    rng = np.random.default_rng(seed)
    block.reset(RunContext(0.0, 2.5e-4, 5e-3, np.random.default_rng(0)))
    y = Signals({"tau_ff": np.zeros(4), "a_hat": np.zeros(block.a_hat.size)})
    torques = []
    for _ in range(steps):
        q, qd, qd_r, qdd_r = rng.uniform(-1.5, 1.5, 4), *rng.normal(0.0, 2.0, (3, 4))
        u = Signals({"q": q, "qd": qd, "qd_r": qd_r, "qdd_r": qdd_r, "s": qd - qd_r})
        block.output(0.0, u, y)
        block.update(0.0, u)
        torques.append(y.tau_ff.copy())
    return np.array(torques), block.a_hat


def test_base_set_with_projected_gains_is_the_full_set_law():
    """The full set acts only through beta = M a, so adapting beta with M P M^T gives its torques."""
    trajectory = {"centre": [0.0, 0.6, 0.0, 1.6]}
    full = AdaptiveFeedforward("f", gain_trajectory=trajectory, gamma=50.0, parametrization="full")
    base = AdaptiveFeedforward("b", gain_trajectory=trajectory, gamma=50.0)
    assert base.adapted_count == 37 and full.adapted_count == 45  # 25 inertial + 12 friction
    tau_full, a_full = _drive(full, 200, 1)
    tau_base, a_base = _drive(base, 200, 1)
    assert np.max(np.abs(tau_full - tau_base)) < 1e-9 * np.max(np.abs(tau_full))
    assert np.allclose(base.base.reduce(a_full), a_base[base.base.independent], rtol=1e-9, atol=1e-12)
    assert np.all(a_base[np.setdiff1d(np.arange(a_base.size), base.base.independent)] == 0.0)
    # The other two rules adapt the same 37 parameters, with different (diagonal) gains.
    for rule in ("diagonal", "eq40"):
        other = AdaptiveFeedforward("o", gain_trajectory=trajectory, base_gains=rule)
        assert other.gains.matrix is None and np.array_equal(np.flatnonzero(other.gains.P), base.base.independent)
    diagonal = AdaptiveFeedforward("d", gain_trajectory=trajectory, base_gains="diagonal", gamma=50.0)
    assert np.allclose(diagonal.gains.P[base.base.independent], np.diag(base.gains.matrix))


def test_base_set_from_the_robot_file_gives_the_true_torques():
    full = AdaptiveFeedforward("f", initial="robot_file", adapt=False, parametrization="full")
    base = AdaptiveFeedforward("b", initial="robot_file", adapt=False)
    assert np.count_nonzero(base.initial) <= 37
    tau_full, _ = _drive(full, 5, 2)
    tau_base, _ = _drive(base, 5, 2)
    assert np.max(np.abs(tau_full - tau_base)) < 1e-9 * np.max(np.abs(tau_full))


@pytest.mark.parametrize("setting", [{"parametrization": "minimal"}, {"base_gains": "fast"}])
def test_bad_parametrization_settings_are_named(setting):
    from cosim.errors import InputError

    with pytest.raises(InputError, match=next(iter(setting))):
        AdaptiveFeedforward("a", **setting)


def test_estimates_are_held_while_a_torque_is_clipped():
    from cosim.block import Signals

    block = AdaptiveFeedforward("a", gain_trajectory={"centre": [0.0, 0.6, 0.0, 1.6]}, freeze_when_saturated=True)
    assert block.input_port("saturated").feedthrough is False
    block.reset(RunContext(0.0, 2.5e-4, 5e-3, np.random.default_rng(0)))
    q, qd, qd_r, qdd_r = np.array([0.1, 0.6, -0.2, 1.5]), np.ones(4), 0.5 * np.ones(4), np.ones(4)
    y = Signals({"tau_ff": np.zeros(4), "a_hat": np.zeros(block.a_hat.size)})
    for saturated, moves in ((np.array([0.0, 1.0, 0.0, 0.0]), False), (np.zeros(4), True)):
        u = Signals({"q": q, "qd": qd, "qd_r": qd_r, "qdd_r": qdd_r, "s": qd - qd_r, "saturated": saturated})
        before = block.a_hat.copy()
        block.output(0.0, u, y)
        block.update(0.0, u)
        assert (not np.array_equal(before, block.a_hat)) == moves
    assert block.frozen_steps == 1


@pytest.mark.parametrize("implementation", ["compiled", "numpy"])
@pytest.mark.parametrize("parametrization", ["base", "full"])
def test_dead_zone_stops_every_adaptation_rate_inside_it(implementation, parametrization):
    """Inside the dead zone no parameter moves: the link rates come from the s given, not from qd - qd_r."""
    from cosim.block import Signals

    block = AdaptiveFeedforward(
        "a",
        gain_trajectory={"centre": [0.0, 0.6, 0.0, 1.6]},
        gamma=50.0,
        dead_zone=0.05,
        implementation=implementation,
        parametrization=parametrization,
    )
    block.reset(RunContext(0.0, 2.5e-4, 5e-3, np.random.default_rng(0)))
    rng = np.random.default_rng(11)
    y = Signals({"tau_ff": np.zeros(4), "a_hat": np.zeros(block.a_hat.size)})
    q, qd_r, qdd_r = rng.uniform(-1.0, 1.0, 4), rng.normal(size=4), rng.normal(size=4)
    for s, moves in ((rng.uniform(-0.04, 0.04, 4), False), (np.array([0.0, 0.0, 0.2, 0.0]), True)):
        u = Signals({"q": q, "qd": qd_r + s, "qd_r": qd_r, "qdd_r": qdd_r, "s": s})
        block.output(0.0, u, y)
        assert np.any(block.rate != 0.0) == moves, (s, np.abs(block.rate).max())
        before = block.a_hat.copy()
        block.update(0.0, u)
        assert (not np.array_equal(before, block.a_hat)) == moves


def test_the_compiled_integration_step_is_numpys_bit_for_bit():
    """With the compiled recursion the dead zone and the Adams-Bashforth step (with its Euler
    restart after a held step and the nonnegative clip) are compiled kernels; the estimates they
    integrate equal the numpy form's (the block's without its kernels) to the bit, firing after
    firing."""
    from cosim.block import Signals

    blocks = [
        AdaptiveFeedforward(
            "a",
            gain_trajectory={"centre": [0.0, 0.6, 0.0, 1.6]},
            gamma=200.0,
            dead_zone=0.01,
            projection="nonnegative",
            freeze_when_saturated=True,
        )
        for _ in range(2)
    ]
    for block in blocks:
        block.reset(RunContext(0.0, 2.5e-4, 5e-3, np.random.default_rng(0)))
    assert blocks[0]._native is not None
    blocks[1]._native = None  # the numpy form of the same arithmetic, on the same recursion
    rng = np.random.default_rng(5)
    y = Signals({"tau_ff": np.zeros(4), "a_hat": np.zeros(blocks[0].a_hat.size)})
    clipped = blocks[0].nonnegative
    for firing in range(40):
        q, qd_r, qdd_r, s = rng.uniform(-1, 1, 4), rng.normal(size=4), rng.normal(size=4), rng.normal(size=4) * 0.1
        saturated = np.array([1.0, 0, 0, 0]) if firing == 20 else np.zeros(4)  # held: Euler again after
        u = Signals({"q": q, "qd": qd_r + s, "qd_r": qd_r, "qdd_r": qdd_r, "s": s, "saturated": saturated})
        for block in blocks:
            block.output(0.0, u, y)
            block.update(0.0, u)
        assert np.array_equal(blocks[0].a_hat, blocks[1].a_hat), firing
    assert np.any(blocks[0].a_hat != 0.0) and np.any(blocks[0].a_hat[clipped] == 0.0)  # it moved, and clipped
    assert blocks[0].frozen_steps == blocks[1].frozen_steps == 1


def test_sliding_pd_reports_saturation_and_sliding_variable_extrapolates():
    from controllers.blocks.adaptive import SlidingVariable
    from cosim.block import Signals
    from cosim.errors import InputError

    pd = SlidingPD("pd", kd=[10.0, 10.0], torque_limit=[5.0, 50.0])
    y = Signals({"tau": np.zeros(2), "saturated": np.zeros(2)})
    pd.output(0.0, Signals({"s": np.array([1.0, 1.0]), "tau_ff": np.zeros(2)}), y)
    assert np.array_equal(y.tau, [-5.0, -10.0]) and np.array_equal(y.saturated, [1.0, 0.0])
    with pytest.raises(InputError, match="kd has 2 values and torque_limit 4"):
        SlidingPD("pd", kd=[10.0, 10.0], torque_limit=[5.0, 50.0, 5.0, 5.0])
    u = Signals(
        {
            "qd": np.array([1.0, 2.0]),
            "qd_r": np.array([0.5, 0.5]),
            "qdd_r": np.array([10.0, -10.0]),
            "t_r": np.array([0.1]),
        }
    )
    for extrapolate, expected in ((False, [0.5, 1.5]), (True, [0.5 - 10.0 * 0.002, 1.5 + 10.0 * 0.002])):
        ys = Signals({"s": np.zeros(2)})
        SlidingVariable("s", n=2, extrapolate=extrapolate).output(0.102, u, ys)
        assert np.allclose(ys.s, expected)


def test_initial_friction_can_be_zero():
    with_friction = AdaptiveFeedforward("a", initial="robot_file", adapt=False, parametrization="full")
    without = AdaptiveFeedforward(
        "b", initial="robot_file", adapt=False, parametrization="full", initial_friction="zero"
    )
    friction = slice(-12, None)
    assert np.any(with_friction.initial[friction] != 0) and np.all(without.initial[friction] == 0)
    assert np.array_equal(with_friction.initial[:-12], without.initial[:-12])


def test_desired_compensation_uses_the_desired_trajectory_only():
    """regressor_on = "desired": tau = Y(q_d, qd_d, qd_d, qdd_d) a_hat, rate = -P Y_d^T s; no measured q or qd."""
    from cosim.block import Signals
    from cosim.errors import InputError

    block = AdaptiveFeedforward(
        "a",
        initial="robot_file",
        parametrization="full",
        regressor_on="desired",
        gain_trajectory={"centre": [0.0, 0.6, 0.0, 1.6]},
        gamma=10.0,
    )
    assert [p.name for p in block.inputs][-3:] == ["q_d", "qd_d", "qdd_d"]
    block.reset(RunContext(0.0, 2.5e-4, 5e-3, np.random.default_rng(0)))
    rng = np.random.default_rng(4)
    q_d, qd_d, qdd_d, s = rng.normal(size=(4, 4))
    y = Signals({"tau_ff": np.zeros(4), "a_hat": np.zeros(block.a_hat.size)})
    outputs = []
    for q, qd in (rng.normal(size=(2, 4)), rng.normal(size=(2, 4))):  # measured state changes, nothing else
        u = Signals(
            {
                "q": q,
                "qd": qd,
                "qd_r": rng.normal(size=4),
                "qdd_r": rng.normal(size=4),
                "s": s,
                "q_d": q_d,
                "qd_d": qd_d,
                "qdd_d": qdd_d,
            }
        )
        block.output(0.0, u, y)
        outputs.append((y.tau_ff.copy(), block.rate.copy()))
    assert np.array_equal(outputs[0][0], outputs[1][0]) and np.array_equal(outputs[0][1], outputs[1][1])
    Y = regressor(block.model, q_d, qd_d, qd_d, qdd_d, block.controller.friction_eps)
    assert np.allclose(outputs[0][0], Y @ block.initial, rtol=1e-12, atol=1e-12)
    assert np.allclose(outputs[0][1], -block.gains.P * (Y.T @ s), rtol=1e-12, atol=1e-14)
    with pytest.raises(InputError, match="regressor_on"):
        AdaptiveFeedforward("b", regressor_on="filtered")


def _consistency(result):
    from controllers.dynamics.physical import smallest_eigenvalues

    log = result.log("adaptive")
    a_hat = log["adaptive.a_hat"]
    links = a_hat[:, :40].reshape(len(a_hat), 4, 10)
    return smallest_eigenvalues(links), a_hat[:, 40:], log


@pytest.mark.slow
def test_physically_consistent_adaptation_keeps_every_body_realisable(cosim_run):
    """Figure 5 with the mirror-descent law (controllers.dynamics.physical), from
    psi's minimiser (a small feasible body:
    a_hat = 0 is a massless body, on the boundary): every pseudo-inertia positive definite, rotors and
    friction positive, at every logged sample. The paper's law on the same run, from a_hat = 0, leaves the
    set, so the check can fail; and both track."""
    common = [
        "study.duration=5.0",
        "record.decimation=20",
        "blocks.adaptive.parameters.parametrization='full'",
        "blocks.adaptive.parameters.projection='none'",
        "blocks.adaptive.parameters.dead_zone=0.0",
    ]
    consistent = cosim_run(
        STUDIES / "fig5_joint_sine.toml",
        case="adaptive",
        settings=[
            *common,
            "blocks.adaptive.parameters.physically_consistent=true",
            "cases.adaptive.audits.lyapunov.enabled=false",
        ],
    )  # eq. 5's V: refused
    plain = cosim_run(STUDIES / "fig5_joint_sine.toml", case="adaptive", settings=common)
    consistent.assert_ok()
    plain.assert_ok()
    eigenvalues, others, log = _consistency(consistent)
    assert log.metadata["blocks"]["adaptive"]["physically_consistent"] is True
    assert np.min(eigenvalues) > 0 and np.min(others) > 0
    assert np.min(_consistency(plain)[0]) < 0
    for result in (consistent, plain):
        assert max(result.cases["adaptive"].metrics["rms_error_after_1s_deg"]) < 0.02  # P.D.: 0.06-0.14 deg
    from controllers.audits import slotine_li_storage
    from cosim.errors import StudyError

    with pytest.raises(StudyError, match="Bregman"):  # eq. 5's V is not this law's storage: refused, not wrong
        slotine_li_storage(log, "lyapunov", {"kind": "storage", "type": "SlotineLiStorage"})


def test_physically_consistent_settings_are_checked():
    from cosim.errors import InputError

    with pytest.raises(InputError, match="parametrization = 'full'"):
        AdaptiveFeedforward("a", physically_consistent=True)
    with pytest.raises(InputError, match="projection"):
        AdaptiveFeedforward("a", physically_consistent=True, parametrization="full", projection="nonnegative")
    with pytest.raises(InputError, match="barrier"):
        AdaptiveFeedforward("a", physically_consistent=True, parametrization="full", barrier=0.0)


def test_every_option_of_the_adaptive_block_is_used_by_a_study_or_a_test():
    """An option nobody runs is an option nobody has checked: each is set in a study file or a test."""
    import re

    from cosim.runner import accepted_parameters

    from .conftest import ROOT

    texts = [p.read_text() for p in [*ROOT.glob("studies/*.toml"), *ROOT.glob("tests/studies/*.toml")]]
    texts += [p.read_text() for p in ROOT.glob("tests/test_*.py")]
    unused = [
        name
        for name in accepted_parameters(AdaptiveFeedforward)
        if not any(re.search(rf"\b{name}\s*=", text) for text in texts)
    ]
    assert unused == [], f"options no study or test sets: {unused}"


def test_adaptive_blocks_of_one_robot_file_version_share_its_base_set_and_gains(tmp_path):
    """The base set and eq. 40's gains are derived once per robot-file version: blocks with the same gain
    settings share them (read-only), other settings get their own, equal to a fresh computation, and an
    edited robot file is derived again."""
    import shutil

    from controllers.blocks.adaptive import sinusoid_gains
    from controllers.dynamics.gains import AdaptationGains
    from controllers.dynamics.parameters import checked_base
    from controllers.dynamics.robot_files import robot_file

    robot = tmp_path / "robot.toml"
    shutil.copyfile(robot_file("wam4"), robot)
    trajectory = {"centre": [0.0, 0.6, 0.0, 1.6], "amplitude": 0.5, "cycle": 1.0}

    def block(name: str, gamma: float) -> AdaptiveFeedforward:
        return AdaptiveFeedforward(name, robot=str(robot), gain_trajectory=trajectory, gamma=gamma)

    first, second, other = block("a", 10.0), block("b", 10.0), block("c", 20.0)
    assert second.base is first.base and not first.base.mapping.flags.writeable
    assert np.array_equal(second.gains.P, first.gains.P)
    fresh = sinusoid_gains(from_robot(find_robot(str(robot))), trajectory, 20.0, 0.05, "c.gain_trajectory")
    assert np.array_equal(other.gains.P, AdaptationGains.of(fresh, other.base, "projected").P)
    # Y holds the kinematics alone: another link length (after the base pitch joint) changes the gains
    text = robot.read_text()
    pitch = text.index('name = "base pitch"')
    robot.write_text(text[:pitch] + text[pitch:].replace("a = 0.0", "a = 0.1", 1))
    edited = block("d", 10.0)
    assert edited.base is not first.base and not np.array_equal(edited.gains.P, first.gains.P)
    assert np.array_equal(edited.base.mapping, checked_base(from_robot(find_robot(str(robot))))[0].mapping)
