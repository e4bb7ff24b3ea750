"""The Table-1 recursion and the closed forms, on seeded random trees and on the WAM."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.dynamics.closed_forms import coriolis_matrix, gravity_vector, mass_matrix, rnea, rotor_inertia_matrix
from controllers.dynamics.robot_files import find_robot
from controllers.dynamics.slotine_li import SlotineLi, regressor, regressors, true_parameters
from controllers.dynamics.spatial import crf, crm, inertia_bilinear, inertia_from_parameters, placement_matrices
from controllers.dynamics.tree import from_robot, random_tree

pin = pytest.importorskip("pinocchio")


def trees():
    rng = np.random.default_rng(2026)
    yield from_robot(find_robot("wam4"))
    for n, branching in ((3, False), (6, True), (9, True), (7, False)):
        yield random_tree(n, rng, branching=branching, rotors=2)


TREES = list(trees())
IDS = [t.name + ("-branched" if any(t.parent[k] != k - 1 for k in range(t.n)) else "") for t in TREES]


def states(tree, count=4, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.normal(size=(4, tree.n)) for _ in range(count)]


def links_only(tree):
    """The true parameters with rotors and friction zeroed (Pinocchio has neither)."""
    a = true_parameters(tree)
    a[10 * tree.n :] = 0.0
    return a


@pytest.mark.parametrize("tree", TREES, ids=IDS)
def test_recursion_equals_closed_forms_and_pinocchio(tree):
    from controllers.dynamics.pinocchio_model import tree_to_pinocchio

    pm, pd = tree_to_pinocchio(tree)
    controller = SlotineLi(tree)
    a = links_only(tree)
    for q, qd, qd_r, qdd_r in states(tree):
        tau, _ = controller.tick(q, qd, qd_r, qdd_r, np.zeros(tree.n), a, np.zeros(a.size))
        closed = mass_matrix(tree, q) @ qdd_r + coriolis_matrix(tree, q, qd) @ qd_r + gravity_vector(tree, q)
        oracle = (
            pin.crba(pm, pd, q) @ qdd_r
            + pin.computeCoriolisMatrix(pm, pd, q, qd) @ qd_r
            + pin.computeGeneralizedGravity(pm, pd, q)
        )
        scale = np.max(np.abs(oracle))
        assert np.max(np.abs(tau - oracle)) < 1e-9 * scale
        assert np.max(np.abs(closed - oracle)) < 1e-9 * scale
        assert np.max(np.abs(rnea(tree, q, qd, qdd_r) - pin.rnea(pm, pd, q, qd, qdd_r))) < 1e-9 * scale


@pytest.mark.parametrize("tree", TREES, ids=IDS)
def test_dH_dt_is_C_plus_C_transpose(tree):
    for q, qd, _, _ in states(tree, 2, seed=1):
        h = 1e-6
        dH = (mass_matrix(tree, q + h * qd) - mass_matrix(tree, q - h * qd)) / (2 * h)
        C = coriolis_matrix(tree, q, qd)
        assert np.max(np.abs(dH - (C + C.T))) < 1e-6 * max(1.0, np.max(np.abs(dH)))


@pytest.mark.parametrize("tree", TREES, ids=IDS)
def test_christoffel_symmetry_C_q_v_w_equals_C_q_w_v(tree):
    for q, v, w, _ in states(tree, 2, seed=2):
        left = coriolis_matrix(tree, q, v) @ w
        right = coriolis_matrix(tree, q, w) @ v
        assert np.max(np.abs(left - right)) < 1e-10 * max(1.0, np.max(np.abs(left)))
        C = coriolis_matrix(tree, q, v)
        N = (mass_matrix(tree, q + 1e-6 * v) - mass_matrix(tree, q - 1e-6 * v)) / 2e-6 - 2 * C
        assert np.max(np.abs(N + N.T)) < 1e-5 * max(1.0, np.max(np.abs(N)))  # dH/dt - 2C skew


@pytest.mark.parametrize("tree", TREES, ids=IDS)
def test_regressor_times_parameters_is_the_torque(tree):
    rng = np.random.default_rng(3)
    friction = rng.uniform(0.1, 1.0, (tree.n, 3))
    a = true_parameters(tree, friction)
    controller = SlotineLi(tree, friction_eps=0.05)
    for q, qd, qd_r, qdd_r in states(tree, 3, seed=3):
        Y = regressor(tree, q, qd, qd_r, qdd_r, friction_eps=0.05)
        tau, _ = controller.tick(q, qd, qd_r, qdd_r, np.zeros(tree.n), a, np.zeros(a.size))
        links = mass_matrix(tree, q) @ qdd_r + coriolis_matrix(tree, q, qd) @ qd_r + gravity_vector(tree, q)
        rotors = rotor_inertia_matrix(tree) @ qdd_r
        sign = np.tanh(qd_r / 0.05)
        fric = friction[:, 0] * np.maximum(sign, 0) + friction[:, 1] * np.minimum(sign, 0) + friction[:, 2] * qd_r
        expected = links + rotors + fric
        assert np.max(np.abs(Y @ a - expected)) < 1e-9 * np.max(np.abs(expected))
        assert np.max(np.abs(tau - expected)) < 1e-9 * np.max(np.abs(expected))


@pytest.mark.parametrize("tree", TREES, ids=IDS)
def test_adaptation_rate_is_minus_P_Y_transpose_s_and_KD_enters(tree):
    """For the s given, which a dead zone or a filter may have made other than qd - qd_r."""
    rng = np.random.default_rng(4)
    a = true_parameters(tree, rng.uniform(0.1, 1.0, (tree.n, 3)))
    kd = rng.uniform(1.0, 5.0, tree.n)
    P = rng.uniform(0.5, 2.0, a.size)
    controller = SlotineLi(tree, kd=kd, friction_eps=0.02)
    for q, qd, qd_r, qdd_r in states(tree, 3, seed=5):
        Y = regressor(tree, q, qd, qd_r, qdd_r, friction_eps=0.02)
        for s in (qd - qd_r, rng.normal(size=tree.n)):
            tau, rate = controller.tick(q, qd, qd_r, qdd_r, s, a, P)
            assert np.allclose(rate, -P * (Y.T @ s), rtol=1e-9, atol=1e-12 * np.max(np.abs(Y.T @ s)))
            assert np.allclose(tau, Y @ a - kd * s, rtol=1e-9, atol=1e-9)


def test_spatial_algebra_identities():
    rng = np.random.default_rng(6)
    a, (x, y, v, f) = rng.normal(size=10), rng.normal(size=(4, 6))
    inertia = inertia_from_parameters(a)
    assert np.allclose(np.tensordot(a, placement_matrices(), 1), inertia)  # eq. 11
    assert np.isclose(x @ inertia @ y, inertia_bilinear(x, y) @ a)
    assert np.allclose(crf(v), -crm(v).T)
    assert np.isclose((crm(v) @ x) @ f, -(x @ (crf(v) @ f)))  # power is frame-invariant


def compiled_cases():
    rng = np.random.default_rng(2027)
    yield from_robot(find_robot("wam4")), 0.05
    for n, branching, prismatic, rotors, eps in (
        (1, False, 0.0, 0, 0.0),
        (5, True, 0.5, 2, 0.01),
        (12, True, 0.3, 3, 0.0),
        (8, False, 1.0, 0, 0.2),
    ):
        yield random_tree(n, rng, prismatic=prismatic, branching=branching, rotors=rotors), eps


@pytest.mark.parametrize("tree,eps", list(compiled_cases()), ids=lambda c: getattr(c, "name", str(c)))
def test_compiled_tick_equals_the_numpy_reference(tree, eps):
    """The numba pass gives the reference's torque and rates: trees, prismatic joints, rotors, friction, K_D."""
    from controllers.dynamics.compiled import CompiledSlotineLi

    rng = np.random.default_rng(tree.n)
    kd = rng.uniform(0.0, 5.0, tree.n)
    reference, compiled = SlotineLi(tree, kd=kd, friction_eps=eps), CompiledSlotineLi(tree, kd=kd, friction_eps=eps)
    a = true_parameters(tree, rng.normal(size=(tree.n, 3)))
    a += rng.normal(0.0, 0.1, a.size)  # estimates away from the truth, as in a run
    P = rng.uniform(0.1, 3.0, a.size)
    for q, qd, qd_r, qdd_r in states(tree, 3, seed=5):
        s = qd - qd_r + rng.normal(0.0, 0.5, tree.n)  # the s given, not qd - qd_r
        tau, rate = (x.copy() for x in reference.tick(q, qd, qd_r, qdd_r, s, a, P))
        tau_c, rate_c = compiled.tick(q, qd, qd_r, qdd_r, s, a, P)
        assert np.max(np.abs(tau_c - tau)) < 1e-12 * max(1.0, np.max(np.abs(tau)))
        assert np.max(np.abs(rate_c - rate)) < 1e-12 * max(1.0, np.max(np.abs(rate)))


def test_compiled_rejects_a_wrong_kd():
    from controllers.dynamics.compiled import CompiledSlotineLi

    with pytest.raises(ValueError, match="kd must have 4 entries"):
        CompiledSlotineLi(from_robot(find_robot("wam4")), kd=np.ones(3))


def test_dh_robot_energies_match_the_tree():
    from controllers.dynamics.arm_dynamics import kinetic_energy, potential_energy
    from controllers.dynamics.pinocchio_model import to_pinocchio

    wam = find_robot("wam4")
    pm, pd = to_pinocchio(wam)
    q, qd = np.random.default_rng(8).normal(size=(2, 4))
    pin.computeAllTerms(pm, pd, q, qd)
    assert np.isclose(potential_energy(wam, q), pin.computePotentialEnergy(pm, pd, q), rtol=1e-12)
    assert np.isclose(kinetic_energy(wam, q, qd, rotors=False), pin.computeKineticEnergy(pm, pd, q, qd), rtol=1e-12)


@pytest.mark.parametrize("which", ["wam4", "chain7", "chain16"])
def test_tick_equals_pinocchio_rnea_and_regressor_routes(which):
    """The benchmark's peers compute the same things: 1/4 [Y(v+v_r) - Y(v-v_r)] + Y(0, a_r), Y a and Y^T s."""
    from controllers.tools.bench import Case

    tree = (
        from_robot(find_robot("wam4"))
        if which == "wam4"
        else random_tree(int(which[5:]), np.random.default_rng(3), prismatic=0.0, branching=False)
    )
    case = Case(tree, seed=4)
    assert case.check() < 1e-9
    tau, rate = case.links_only()
    tau_y, rate_y = case.regressor()
    assert np.max(np.abs(tau_y - tau)) < 1e-9 * np.max(np.abs(tau))
    if which != "wam4":  # same body frames: the rates compare entry by entry
        assert np.max(np.abs(rate_y - rate)) < 1e-9 * np.max(np.abs(rate))


@pytest.mark.parametrize("seed", range(6))
def test_the_regressors_of_many_states_at_once_are_each_states_regressor(seed):
    """On seeded random trees (branches, prismatic joints, rotors) and the WAM, with and without friction
    smoothing: the stacked regressors equal each state's own to round-off, and give the torques of the
    true parameters, as eq. 4 says."""
    rng = np.random.default_rng(seed)
    models = [random_tree(int(rng.integers(1, 8)), rng, rotors=int(rng.integers(0, 3)))]
    models += [from_robot(find_robot("wam4"))] if seed == 0 else []
    for model in models:
        m, n = 9, model.n
        q, qd, qd_r, qdd_r = rng.uniform(-np.pi, np.pi, (m, n)), *rng.normal(0.0, 2.0, (3, m, n))
        for eps in (0.0, 0.05):
            stacked = regressors(model, q, qd, qd_r, qdd_r, eps)
            each = np.array([regressor(model, q[i], qd[i], qd_r[i], qdd_r[i], eps) for i in range(m)])
            assert stacked.shape == each.shape == (m, n, each.shape[2])
            assert np.max(np.abs(stacked - each)) <= 1e-13 * max(1.0, np.max(np.abs(each)))
        # eq. 4 at qd_r = qd: Y a = H qdd + C qd + G of the links, plus the rotors' inertia
        moving = regressors(model, q, qd, qd, qdd_r)
        torque = [rnea(model, q[i], qd[i], qdd_r[i]) + rotor_inertia_matrix(model) @ qdd_r[i] for i in range(m)]
        assert np.allclose(moving @ true_parameters(model), np.array(torque), rtol=1e-10, atol=1e-10)
