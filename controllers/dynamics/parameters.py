"""Base (minimal) parameters of a kinematic tree: the rules of section 2.3 and a numerical cross-check.

The parameter vector ``a`` (``slotine_li.ParameterLayout``: 10 per link, one
per rotor, 3 friction per joint) has combinations that never affect the
torques. Two derivations of the base set are here.

**By the paper's rules** (:func:`rule_base`). Bodies are taken from the tip
towards the base. For body k, the last one left, a variation ``dI`` of its
inertia is unobservable or transferable exactly when its energy does not
depend on the joint's own coordinate and rate: with ``v_k = X_k(q_k) u +
d_k qd_k``,

- ``d_k^T dI d_k + M_kk = 0`` and ``d_k^T dI X_k(q) u + M_kj = 0`` for every
  velocity ``u`` of the parent joint j can give (the second condition of eq.
  17; ``M`` the rotors' constant inertia in joint space, eq. 4's rotor
  terms);
- ``u^T (X_k(q)^T dI X_k(q) - X_k(0)^T dI X_k(0)) u = 0`` over every parent
  velocity ``u`` the chain can reach (the first condition, eq. 18);
- ``d_k^T dI X_k(q) g = 0`` over every direction gravity can take in the
  parent's frame (the potential energy).

Such a ``dI`` is moved onto the parent with the spatial transformation of
appendix B, ``X_k(0)^T dI X_k(0)`` (the body frozen at ``q_k = 0``), and the
conditions are applied to the parent next. Where the parent can move
freely, the conditions leave the paper's combinations: ``Jxx - Jyy``, ``pz``
and ``m`` for a rotational joint, the six inertias for a translational one.
Near the base the velocities the parent can reach, the directions gravity
can take and the rotor terms are restricted, and the same conditions leave
more: "for a base rotating about the vertical axis, only the corresponding
rotational inertia will affect the dynamics". The sets are spans of motion
vectors, of their outer products and of gravity's direction in each body's
frame, built joint by joint from the geometry. A condition that holds for
every joint angle is a trigonometric polynomial of degree at most 2 in it
(a polynomial for a translational joint), so it is imposed at 5 (3) angles,
exactly. Taking each body in turn, the unobservable variations are exactly
those that satisfy every body's conditions, so the count is exact for any
chain or tree, not only for parallel and perpendicular axes (7N - 4B).
Friction (3 per joint) never mixes with the inertial terms: an inertial
combination with no effect on H has none on C either, and its gravity
torque cannot be a function of one joint's velocity.

**Numerically** (:func:`numerical_base`): QR with column pivoting of
regressors stacked at random states (Gautier's method).

Both take the geometry as written: on a URDF whose twists are rounded
(``1.5708`` for pi/2) the rounding's effects on the torques are real, and
kept; every rank decision is one stated rule (:func:`gap_rank`), and a set
is used only once its torques are verified (:func:`checked_base`).

``python -m controllers.tools.parameters ROBOT_FILE [--json]`` prints the base
parameters with their grouping, the rule-based count and the numerical
rank.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .slotine_li import ParameterLayout, regressors
from .spatial import placement_matrices
from .tree import PRISMATIC, TreeModel, joint_transform

# Paper-style short names of the 10 link parameters (eq. 11's order), for base names like ZZ2R.
SHORT_NAMES = ("XX", "YY", "ZZ", "XY", "XZ", "YZ", "MX", "MY", "MZ", "M")
SYMBOLS = ("Jxx", "Jyy", "Jzz", "Jxy", "Jxz", "Jyz", "px", "py", "pz", "m")
FRICTION_SYMBOLS = ("Ds+", "Ds-", "Dv")
# Which coordinate a transfer sets to zero first when a joint's axis is not a
# coordinate axis of its body's frame.
ELIMINATION_ORDER = (9, 8, 1, 0, 3, 4, 5, 6, 7, 2)
_DIAGONAL, _FIRST_MOMENT = (0, 1, 2), (6, 7, 8)
_PRODUCT = {frozenset((0, 1)): 3, frozenset((0, 2)): 4, frozenset((1, 2)): 5}
_PLACEMENT = placement_matrices()
# Joint angles at which a condition that is a trigonometric polynomial of
# degree <= 2 (revolute) or a polynomial of degree <= 2 (prismatic) is imposed.
_NODES = {0: 2 * np.pi * np.arange(5) / 5, PRISMATIC: np.array([0.0, 0.5, 1.0])}


@dataclass(frozen=True)
class BaseParameters:
    """A base parameter set: ``beta = mapping @ a`` and ``Y a = Y[:, independent] @ beta``.

    Attributes
    ----------
    names
        Full parameter names (``ParameterLayout.names``).
    independent
        Indices (into the full vector) of the base parameters: the
        recursion adapts these and holds the others at zero.
    mapping
        (r, p) matrix from the full vector to the base vector.
    symbols
        Short symbol per full parameter (``Jzz2``, ``m3``, ``Jm2``, ``Dv1``).
    base_names
        A name per base parameter (``ZZ2R`` when it groups others).
    """

    names: tuple[str, ...]
    independent: np.ndarray
    mapping: np.ndarray
    symbols: tuple[str, ...] = ()
    base_names: tuple[str, ...] = ()

    @property
    def count(self) -> int:
        """Number of base parameters."""
        return len(self.independent)

    def reduce(self, a: np.ndarray) -> np.ndarray:
        """The base vector of a full parameter vector."""
        return self.mapping @ a

    def place(self, beta: np.ndarray) -> np.ndarray:
        """A full-layout vector with ``beta`` at the base positions and zero elsewhere."""
        out = np.zeros(self.mapping.shape[1])
        out[self.independent] = beta
        return out

    def expressions(self, threshold: float = 1e-9) -> list[tuple[str, str]]:
        """``(name, expression)`` per base parameter, e.g. ``('ZZ2R', 'Jzz2 + Jyy3 + 0.3025 m3')``."""
        symbols = self.symbols or self.names
        out = []
        for i, (row, j) in enumerate(zip(self.mapping, self.independent, strict=True)):
            terms = [symbols[j]]
            for k in np.flatnonzero(np.abs(row) > threshold * max(1.0, np.abs(row).max())):
                if k != j:
                    c = row[k]
                    sign = "-" if c < 0 else "+"
                    coefficient = "" if f"{abs(c):.6g}" == "1" else f"{abs(c):.6g} "
                    terms.append(f"{sign} {coefficient}{symbols[k]}")
            name = self.base_names[i] if self.base_names else (symbols[j] + ("R" if len(terms) > 1 else ""))
            out.append((name, " ".join(terms)))
        return out


def parameter_symbols(model: TreeModel) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Short symbols of the full vector and the short name each would carry as a base parameter."""
    n, m = model.n, len(model.rotor_inertia)
    symbols = [f"{s}{k + 1}" for k in range(n) for s in SYMBOLS] + [f"Jm{i + 1}" for i in range(m)]
    symbols += [f"{s}{k + 1}" for k in range(n) for s in FRICTION_SYMBOLS]
    short = [f"{s}{k + 1}" for k in range(n) for s in SHORT_NAMES] + [f"Jm{i + 1}" for i in range(m)]
    short += [f"{s}{k + 1}" for k in range(n) for s in FRICTION_SYMBOLS]
    return tuple(symbols), tuple(short)


# --------------------------------------------------------------------------- rank decisions

# A base set is used only if, at random states it was not derived from, its torques are the full
# parameters' to this (relative) and its columns are independent: round-off is 1e-15..1e-12, a wrong
# regrouping is of order one or larger.
TORQUE_MISMATCH_TOLERANCE = 1e-9

# Every rank decision (the spans of the rules, their conditions, the regressor) is cut by one stated
# rule. Relative to the largest value, round-off sits at 1e-16..1e-13 and the geometry's effects above:
# on a URDF whose twists are rounded (pi/2 written 1.5708: 3.7e-6 off) the rounding's first-order
# effects sit near 1e-6 and its second-order ones near 1e-11, each a cluster separated from the next by
# orders of magnitude. A cut may drop only values below DROP, the tolerance every base set's torques
# are verified to, so nothing it drops can show in the torques. Of the cuts allowed, it takes the first
# from the top that is a gap of at least GAP (the values kept are GAP times the first one dropped),
# else the widest. Values below machine epsilon count as epsilon, so an exact zero does not outweigh a
# real gap above it.
#
# Where an effect of the geometry itself falls near DROP (the second-order effects of a twist 1e-4 off,
# the first-order ones of a twist 1e-8 off), the rules' conditions and the regressor, which weigh it
# differently, can cut on opposite sides of it: the rules' set then fails its check (its columns are
# not independent) and checked_base uses the numerical one. Measured on 200 seeded DH chains per
# rounding: none at pi/2 + 3.7e-6 (1.5708), 1e-3 or 1e-2; 3 at 7.3e-6 (3.1416), 4 at 1e-4.
DROP = TORQUE_MISMATCH_TOLERANCE
GAP = 1e3


def gap_rank(values: np.ndarray, drop: float = DROP, scale: float = 0.0) -> int:
    """How many of ``values`` are signal (the rule above), relative to the largest value or ``scale``
    if larger; all of them when none is below ``drop``."""
    return _cut(values, drop, scale)[0]


def _cut(values: np.ndarray, drop: float = DROP, scale: float = 0.0) -> tuple[int, float]:
    """:func:`gap_rank` and the level of its cut (the geometric mean of the values either side), so a
    related spectrum (the base columns' within the full regressor's) is cut at the same level."""
    s = np.sort(np.abs(np.ravel(values)))[::-1]
    top = max(float(s[0]) if s.size else 0.0, scale)
    if top == 0.0:
        return 0, 0.0
    r = np.maximum(np.concatenate([[top], s]) / top, np.finfo(float).eps)  # r[k]: the k-th value (1-based)
    cuts = np.flatnonzero(r[1:] <= drop) + 1  # a cut at k keeps k - 1 values
    if cuts.size == 0:
        return int(s.size), 0.0
    ratios = r[cuts - 1] / r[cuts]
    wide = np.flatnonzero(ratios >= GAP)
    k = int(cuts[wide[0] if wide.size else np.argmax(ratios)])
    return k - 1, top * float(np.sqrt(r[k - 1] * r[k]))


# --------------------------------------------------------------------------- the rules


def _basis(vectors: list[np.ndarray], size: int) -> np.ndarray:
    """Orthogonal rows spanning ``vectors`` (each flattened to ``size``), weighted by how far the vectors
    reach along each; (0, size) if none.

    The vectors are of unit scale (motion axes, gravity's direction, their products). A direction is in
    the span when its singular value is signal (:func:`gap_rank`) relative to one, and its row is
    weighted by that singular value (relative to the largest, or to one if that is smaller). On a
    rounded geometry a direction the exact one cannot reach is reached by the rounding alone (4e-6 of
    a velocity); weighted so, a condition built on it weighs what it weighs in the torques, and the
    conditions' rank is decided on the torques' scale, as the regressor's is.
    """
    if not vectors:
        return np.zeros((0, size))
    A = np.array([np.ravel(v) for v in vectors])
    _, sv, Vt = np.linalg.svd(A, full_matrices=False)
    rank = gap_rank(sv, scale=1.0)
    return (sv[:rank] / max(1.0, sv[0]))[:, None] * Vt[:rank]


def _joint_transforms(model: TreeModel, k: int) -> list[np.ndarray]:
    """``X_k(q)`` (parent to body k) at the nodes that make a degree-2 condition hold for all q."""
    return [
        model.X_after[k] @ joint_transform(int(model.joint_type[k]), q) @ model.X_before[k]
        for q in _NODES[int(model.joint_type[k])]
    ]


@dataclass
class _Reach:
    """What body k can do, in its own frame, over every state of the joints up to k."""

    velocities: np.ndarray  # rows spanning its spatial velocities (U)
    outer: np.ndarray  # rows spanning sym(u u'^T), u, u' at one state (W), flattened 6x6
    gravity: np.ndarray  # rows spanning gravity as a base acceleration [0; -g] in its frame
    axis_at_zero: dict  # ancestor joint j -> its motion axis at q = 0, in this frame
    axis_variation: dict  # ancestor joint j -> rows spanning how that axis moves with q


def reachable_sets(model: TreeModel) -> list[_Reach]:
    """The velocity, outer-product and gravity spans of every body, built joint by joint."""
    sets: list[_Reach] = []
    axes = model.axes
    for k in range(model.n):
        Xs, p, d = _joint_transforms(model, k), int(model.parent[k]), axes[k]
        X0 = Xs[0]
        if p < 0:
            g0 = model.base_acceleration
            velocities, outer = _basis([d], 6), _basis([np.outer(d, d)], 36)
            gravity = _basis([X @ g0 for X in Xs], 6)
            at_zero, variation = {}, {}
        else:
            up = sets[p]
            velocities = _basis([X @ u for X in Xs for u in up.velocities] + [d], 6)
            w_parent = [w.reshape(6, 6) for w in up.outer]
            cross = [np.outer(X @ u, d) for X in Xs for u in up.velocities]
            outer = _basis(
                [X @ w @ X.T for X in Xs for w in w_parent] + [c + c.T for c in cross] + [np.outer(d, d)], 36
            )
            gravity = _basis([X @ g for X in Xs for g in up.gravity], 6)
            at_zero = {j: X0 @ w0 for j, w0 in up.axis_at_zero.items()}
            variation = {
                j: _basis(
                    [X @ v for X in Xs for v in up.axis_variation[j]] + [(X - X0) @ up.axis_at_zero[j] for X in Xs[1:]],
                    6,
                )
                for j in up.axis_at_zero
            }
        at_zero[k], variation[k] = d.copy(), np.zeros((0, 6))
        sets.append(_Reach(velocities, outer, gravity, at_zero, variation))
    return sets


def _parameters_of_inertia(M: np.ndarray) -> np.ndarray:
    """The 10 parameters of a spatial inertia matrix (inverse of ``inertia_from_parameters``)."""
    return np.array([M[0, 0], M[1, 1], M[2, 2], M[0, 1], M[0, 2], M[1, 2], M[2, 4], M[0, 5], M[1, 3], M[3, 3]])


def transfer_matrix(X: np.ndarray) -> np.ndarray:
    """(10, 10): parameters of ``X^T I X`` from those of I (appendix B's transformation)."""
    return np.column_stack([_parameters_of_inertia(X.T @ R @ X) for R in _PLACEMENT])


def unobservable_conditions(model: TreeModel, k: int, reach: list[_Reach]) -> tuple[np.ndarray, dict]:
    """Body k's conditions (eqs. 17-18 with the parent's restricted motion) as rows over its 10 parameters.

    Returns
    -------
    rows
        (c, 10): each row ``r`` is a condition ``r @ phi_k (+ a rotor term) = 0``.
    rotor_terms
        ``{row index: (i, j)}``: the row's condition also has ``+ M_ij``, the
        rotors' joint-space inertia between joints i and j.
    """
    Xs, p, d = _joint_transforms(model, k), int(model.parent[k]), model.axes[k]
    X0 = Xs[0]
    dR = np.array([d @ R for R in _PLACEMENT])  # (10, 6): d^T R_i
    rows, rotor_terms = [dR @ d], {0: (k, k)}  # d^T dI d + M_kk = 0
    up = reach[p] if p >= 0 else None
    for j in up.axis_at_zero if up else {}:  # cross terms with each ancestor's rate
        rows += [dR @ (X @ v) for X in Xs for v in up.axis_variation[j]]
        rows += [dR @ ((X - X0) @ up.axis_at_zero[j]) for X in Xs[1:]]
        rotor_terms[len(rows)] = (k, j)
        rows.append(dR @ (X0 @ up.axis_at_zero[j]))
    if up is not None:  # eq. 18 over the reachable velocities
        for X in Xs[1:]:
            change = np.array([(X.T @ R @ X - X0.T @ R @ X0).ravel() for R in _PLACEMENT])
            rows += [change @ w for w in up.outer]
    gravity = up.gravity if up is not None else _basis([model.base_acceleration], 6)
    rows += [dR @ (X @ g) for X in Xs for g in gravity]  # potential energy
    return np.array(rows), rotor_terms


def _live(norms: np.ndarray) -> np.ndarray:
    """The columns that are not zero to machine precision. A column small by round-off (1e-12 of the
    largest) may stay: no column is scaled up (:func:`_column_scale`), so its singular value stays at
    its size, and :func:`gap_rank` cuts it."""
    return norms > np.finfo(float).eps * norms.max() if norms.size else norms > 0.0


def _null_space(C: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """``(Z, scale)``: orthonormal columns Z with ``{x : C x = 0} = {Z c / scale}``.

    The columns of C larger than one are equilibrated first: rotor inertias
    enter through squared gear ratios, orders of magnitude above link
    parameters. Nothing is scaled up: the rows come from unit vectors and
    transforms of a unit-scale geometry, and a column that is small (Jzz of
    a body whose axis is 1e-4 from its y: cos^2 = 1e-8) holds its round-off
    at 1e-16 only unscaled. A singular value that is round-off is cut by
    :func:`gap_rank`.
    """
    if C.size == 0:
        return np.eye(size), np.ones(size)
    norms = np.linalg.norm(C, axis=0)
    C[:, ~_live(norms)] = 0.0
    scale = np.maximum(norms, 1.0)
    _, sv, Vt = np.linalg.svd(C / scale, full_matrices=True)
    return Vt[gap_rank(sv) :].T, scale


# A coordinate the paper's order prefers is set to zero only if the null space reaches it by this much
# (a row of Z, of norm <= 1, outside the rows already chosen). On an exact geometry the paper's
# choices are reached by order one; on a rounded one (axes 4e-6 from perpendicular) a coordinate the
# exact geometry would regroup may be reached by the rounding alone, and zeroing it would take
# coefficients of 1/residual (1e20 measured on the xArm 7 with the first version's 1e-6). Coordinates
# still missing are taken by largest residual. 0.3 leaves every shipped robot's grouping as it was and
# gives the xArm 7 the WAM's kind of groupings (coefficients are lengths and squared lengths).
REACH = 0.3


def _choose_dependent(Z: np.ndarray, order: list[int]) -> list[int]:
    """Coordinates to set to zero: in ``order``, each one the null space can still zero by ``REACH``,
    then the best reached of the rest until there are as many as the null space's dimension."""
    chosen: list[int] = []
    basis = np.zeros((0, Z.shape[1]))

    def residual(i: int) -> np.ndarray:
        return Z[i] - basis.T @ (basis @ Z[i])

    for i in order:
        if len(chosen) == Z.shape[1]:
            break
        norm = np.linalg.norm(residual(i))
        if norm > REACH:
            chosen.append(i)
            basis = np.vstack([basis, residual(i) / norm])
    while len(chosen) < Z.shape[1]:
        rest = [i for i in order if i not in chosen]
        i = max(rest, key=lambda j: np.linalg.norm(residual(j)))
        chosen.append(i)
        basis = np.vstack([basis, residual(i) / np.linalg.norm(residual(i))])
    return chosen


def rule_base(model: TreeModel) -> BaseParameters:
    """The base parameters by the rules of section 2.3, bodies taken from the tip (see the module doc).

    Every rank decision (the reachable spans, the conditions' null space) is :func:`gap_rank`'s, and a
    regrouping the paper's order prefers is taken only where the geometry allows it by ``REACH``: on a
    rounded geometry the set is that of the geometry as written, with bounded coefficients.
    """
    n, m = model.n, len(model.rotor_inertia)
    inertial = 10 * n + m
    reach = reachable_sets(model)
    effective = [np.eye(10, inertial, 10 * k) for k in range(n)]  # body k's parameters after transfers

    def rotor_inertia(i: int, j: int) -> np.ndarray:
        row = np.zeros(inertial)
        row[10 * n :] = model.rotor_map[:, i] * model.rotor_map[:, j]  # M_ij = sum_r G_ri G_rj Jm_r
        return row

    conditions = []
    for k in reversed(range(n)):
        rows, rotor_terms = unobservable_conditions(model, k, reach)
        block = rows @ effective[k]
        for r, (i, j) in rotor_terms.items():
            block[r] += rotor_inertia(i, j)
        conditions.append(block)
        ancestors = set(model.ancestors(k))
        conditions += [rotor_inertia(k, j)[None] for j in range(k) if j not in ancestors]  # no cross terms
        p = int(model.parent[k])
        if p >= 0:  # what body k may shed is carried by its parent
            X0 = model.X_after[k] @ joint_transform(int(model.joint_type[k]), 0.0) @ model.X_before[k]
            effective[p] = effective[p] + transfer_matrix(X0) @ effective[k]
    Z, scale = _null_space(np.vstack(conditions), inertial)
    order = list(range(10 * n, inertial)) + [
        10 * k + i for k in reversed(range(n)) for i in elimination_order(model, k)
    ]
    dependent = np.array(_choose_dependent(Z, order), dtype=int)
    independent = np.array(sorted(set(range(inertial)) - set(dependent.tolist())), dtype=int)
    # a_I - N_I N_D^-1 a_D with N = Z / scale, in coordinates scaled to match
    K = Z[independent] @ np.linalg.inv(Z[dependent]) if dependent.size else np.zeros((independent.size, 0))
    K = K * scale[dependent][None, :] / scale[independent][:, None]
    return _grouped(model, independent, dependent, K)


def elimination_order(model: TreeModel, k: int) -> list[int]:
    """Body k's coordinates in the order a transfer across joint k sets them to zero.

    Section 2.3's choice, about the joint axis c with a, b the other two
    axes in cyclic order: across a rotational joint ``m``, ``p_c`` and ``J_bb``
    (leaving ``J_aa - J_bb``: for c = z, ``Jxx - Jyy``, ``pz`` and ``m``), across
    a translational one the six inertias. Any coordinates the base region
    frees go after them.
    """
    d = model.axes[k]
    axis = d[:3] if model.joint_type[k] != PRISMATIC else d[3:]
    c = int(np.argmax(np.abs(axis)))
    if abs(abs(axis[c]) - 1.0) > 1e-12:
        return list(ELIMINATION_ORDER)
    a, b = (c + 1) % 3, (c + 2) % 3
    if model.joint_type[k] == PRISMATIC:
        first = [b, a, _PRODUCT[frozenset((a, b))], _PRODUCT[frozenset((a, c))], _PRODUCT[frozenset((b, c))], c]
    else:
        first = [9, _FIRST_MOMENT[c], b]
    return first + [
        i for i in (a, b, c, 3, 4, 5, _FIRST_MOMENT[a], _FIRST_MOMENT[b], _FIRST_MOMENT[c], 9) if i not in first
    ]


def _grouped(model: TreeModel, independent: np.ndarray, dependent: np.ndarray, K: np.ndarray) -> BaseParameters:
    """``beta = a_I - K a_D`` (inertial), friction appended unchanged."""
    layout = ParameterLayout(model.n, len(model.rotor_inertia))
    inertial = 10 * model.n + layout.rotors
    p = layout.size
    r = len(independent)
    mapping = np.zeros((r + 3 * model.n, p))
    mapping[np.arange(r), independent] = 1.0
    if dependent.size:
        mapping[:r, dependent] = -K
    mapping[np.abs(mapping) < 1e-12] = 0.0
    friction = np.arange(inertial, p)
    mapping[r:, friction] = np.eye(3 * model.n)
    columns = np.concatenate([independent, friction])
    symbols, short = parameter_symbols(model)
    grouped = [np.count_nonzero(row) > 1 for row in mapping]
    names = tuple(short[j] + ("R" if g else "") for j, g in zip(columns, grouped, strict=True))
    return BaseParameters(tuple(layout.names()), columns, mapping, symbols, names)


# --------------------------------------------------------------------------- the numerical cross-check


def stacked_regressor(
    model: TreeModel, samples: int, rng: np.random.Generator, friction_eps: float = 0.05
) -> np.ndarray:
    """Regressors at random states, stacked: shape (samples * n, p)."""
    n = model.n
    states = [(rng.uniform(-np.pi, np.pi, n), *rng.normal(0.0, 2.0, (3, n))) for _ in range(samples)]
    q, qd, qd_r, qdd_r = (np.array(column) for column in zip(*states, strict=True))
    return regressors(model, q, qd, qd_r, qdd_r, friction_eps).reshape(samples * n, -1)


def _default_samples(model: TreeModel) -> int:
    return max(10, int(np.ceil(3 * ParameterLayout(model.n, len(model.rotor_inertia)).size / model.n)))


def _column_scale(norms: np.ndarray, model: TreeModel) -> np.ndarray:
    """Divisors that bring the regressor's columns larger than the largest link column down to it.

    Rotor inertias enter through squared gear ratios, orders of magnitude above link parameters: their
    columns are equilibrated. Nothing is scaled up: a column that is small because the geometry makes it
    so (Jzz of a body whose axis is 1e-4 from its y enters by cos^2 = 1e-8) keeps its size, so the rank
    decision sees its effect as the torques do, and its round-off is not made to look real. The
    conditions of the rules are equilibrated the same way (:func:`_null_space`).
    """
    reference = float(np.max(norms[: 10 * model.n])) if model.n and norms[: 10 * model.n].any() else 1.0
    return np.maximum(norms, reference)


def numerical_base(
    model: TreeModel,
    samples: int | None = None,
    seed: int = 0,
    stacked: np.ndarray | None = None,
) -> BaseParameters:
    """The base parameters by QR with column pivoting of stacked regressors.

    The rank is :func:`gap_rank`'s over the singular values of the regressor with its columns
    equilibrated (:func:`_column_scale`); columns that are zero (a parameter that never enters) are
    left out.

    Parameters
    ----------
    samples
        Random states (default: enough rows for three times the parameters).
    stacked
        Regressors already stacked (:func:`stacked_regressor`); then samples
        and seed are not used.
    """
    layout = ParameterLayout(model.n, len(model.rotor_inertia))
    p = layout.size
    W = (
        stacked
        if stacked is not None
        else stacked_regressor(model, samples or _default_samples(model), np.random.default_rng(seed))
    )
    norms = np.linalg.norm(W, axis=0)
    live = np.flatnonzero(_live(norms))
    scale = _column_scale(norms, model)[live]
    rank = gap_rank(np.linalg.svd(W[:, live] / scale, compute_uv=False))
    _, R, order = scipy.linalg.qr(W[:, live] / scale, mode="economic", pivoting=True)
    K = scipy.linalg.solve_triangular(R[:rank, :rank], R[:rank, rank:])  # in scaled columns
    independent, dependent = live[order[:rank]], live[order[rank:]]
    mapping = np.zeros((rank, p))
    mapping[np.arange(rank), independent] = 1.0
    # beta_i (scaled) = a_i s_i + sum_j K_ij a_j s_j  ->  divide by s_i
    mapping[:, dependent] = K * scale[order[rank:]][None, :] / scale[order[:rank]][:, None]
    order = np.argsort(independent)
    symbols, _ = parameter_symbols(model)
    return BaseParameters(tuple(layout.names()), independent[order], mapping[order], symbols)


def cross_check(model: TreeModel, base: BaseParameters, samples: int | None = None, seed: int = 1) -> dict:
    """A base set against stacked regressors at random states it was not derived from.

    The columns are equilibrated as for the rank (:func:`_column_scale`), and the random parameters
    scaled to match, so that every column weighs in the mismatch as it does in the rank decision.

    Returns
    -------
    dict
        ``numerical_rank`` of the full regressor (:func:`gap_rank`); ``base_rank`` of the base
        columns, cut at the level the full regressor's spectrum is cut; ``torque_mismatch``:
        ``max |Y a - Y_base (mapping a)|`` over a random ``a``, relative to ``max |Y a|``;
        ``column_space_residual``: the largest part of a full column outside the base columns' span,
        relative to the column (0 when the spans agree).
    """
    W = stacked_regressor(model, samples or _default_samples(model), np.random.default_rng(seed))
    norms = np.linalg.norm(W, axis=0)
    scale = _column_scale(norms, model)
    a = np.random.default_rng(seed + 1).normal(size=W.shape[1]) / scale
    full, reduced = W @ a, W[:, base.independent] @ base.reduce(a)
    live = _live(norms)
    rank, level = _cut(np.linalg.svd(W[:, live] / scale[live], compute_uv=False))
    U, sv, _ = np.linalg.svd(W[:, base.independent] / scale[base.independent], full_matrices=False)
    base_rank = int(np.sum(sv > level))
    U = U[:, :base_rank]
    outside = W[:, live] - U @ (U.T @ W[:, live])
    return {
        "numerical_rank": rank,  # numerical_base's count: the same rule on the same matrix
        "base_rank": base_rank,
        "torque_mismatch": float(np.max(np.abs(full - reduced)) / np.max(np.abs(full))),
        "column_space_residual": float(np.max(np.linalg.norm(outside, axis=0) / norms[live])),
    }


# --------------------------------------------------------------------------- CLI


def _reproduces(base: BaseParameters, check: dict) -> bool:
    return check["torque_mismatch"] <= TORQUE_MISMATCH_TOLERANCE and check["base_rank"] == base.count


def checked_base(model: TreeModel) -> tuple[BaseParameters, dict]:
    """The base set a controller adapts: the rules' (section 2.3) when it is verified, else the numerical one.

    Every set is verified before use (:func:`cross_check`): its torques against the full parameters' at
    random states, and the rank of its columns. On rounded URDF geometry the rules can group by axes
    that are only nearly parallel or perpendicular; their set then fails and QR's is used.

    Returns
    -------
    base, check
        The set, and its check with ``source`` (``"rules"`` or ``"numerical"``) and, when the rules'
        set failed, ``rules_torque_mismatch`` and ``rules_rank``.

    Raises
    ------
    ValueError
        When neither set reproduces the torques.
    """
    rules = rule_base(model)
    check = cross_check(model, rules)
    if _reproduces(rules, check):
        return rules, check | {"source": "rules"}
    numerical = numerical_base(model)
    again = cross_check(model, numerical)
    if not _reproduces(numerical, again):
        raise ValueError(
            f"{model.name}: no base parameter set reproduces the torques (rules: {check['torque_mismatch']:.3g}, "
            f'numerical: {again["torque_mismatch"]:.3g}); adapt the full set (parametrization = "full")'
        )
    failed = {"rules_torque_mismatch": check["torque_mismatch"], "rules_rank": check["base_rank"]}
    return numerical, again | {"source": "numerical", "rules_count": rules.count} | failed


def summary(tree: TreeModel) -> dict:
    """The CLI's result: the base parameters used, where they came from, their check and grouping."""
    base, check = checked_base(tree)
    friction = 3 * tree.n
    return {
        "robot": tree.name,
        "count": base.count,
        "inertial": base.count - friction,
        "friction": friction,
        "source": check["source"],
        "numerical_rank": check["numerical_rank"],
        "torque_mismatch": check["torque_mismatch"],
        "column_space_residual": check["column_space_residual"],
        **{k: check[k] for k in ("rules_count", "rules_torque_mismatch", "rules_rank") if k in check},
        "parameters": [{"name": n, "expression": e} for n, e in base.expressions()],
    }
