"""The Slotine-Li adaptive controller, computed recursively in O(n) (Table 1).

One upward pass propagates, in each body's own frame, the spatial velocity
``v`` (eq. 8), the reference velocity ``w`` (eq. 9), the reference
acceleration ``wd`` (eq. 10, gravity as the base acceleration
``wd_0 = -g_0``) and the spatial sliding velocity ``e = v - w``, propagated
from the ``s`` given (``e_k = X e_p + d_k s_k``, the same when ``s = qd -
qd_r``, and the s a dead zone has shaped when not). One downward
pass sums the link forces

    f_k = I_k wd_k + 1/2 (v_k x* I_k w_k + w_k x* I_k v_k + I_k (w_k x v_k)),

which make ``sum d^T F = H(q) qdd_r + C(q, qd) qd_r + G(q)`` with the C of
eq. 12 (``dH/dt = C + C^T``); the cross product in the last term acts on
``w x v`` before the placement, as the tests against Pinocchio confirm.
Forces are summed at branch points. The adaptation rate of body k's
parameters is ``-P e_k^T f_k^i``, evaluated as bilinear forms of the
inertia (``spatial.inertia_bilinear``), so the regressor Y is never formed:

    e^T f(I) = e^T I (wd + 1/2 w x v) - 1/2 (v x e)^T I w - 1/2 (w x e)^T I v.

Beyond the rigid links, the adapted model has the rotors reflected through
the transmission (``rotor_map``, the WAM's j2mp with its 2-3 differential:
``sum_i Jm_i g_i (g_i . qdd_r)``, one parameter per rotor) and, per joint,
Coulomb friction with separate coefficients for positive and negative
``qd_r`` plus viscous friction (``D_s sgn(qd_r) + D_v qd_r``; three
parameters per joint). The parameter vector is laid out as
``[links (n x 10) | rotors (m) | friction (n x 3)]``.

This module is the readable numpy reference (:func:`recursion`;
:class:`SlotineLi` packs a model into its arrays once). The controller runs
the same pass compiled, from :mod:`controllers.dynamics.compiled`; the tests hold the
two to the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .spatial import (
    PARAMETER_NAMES,
    crf,
    cross_force,
    cross_motion,
    inertia_bilinear,
    inertia_from_parameters,
    placement_matrices,
)
from .tree import REVOLUTE, TreeModel, joint_transform

FRICTION_NAMES = ("Ds_pos", "Ds_neg", "Dv")
_PLACEMENT = placement_matrices()


@dataclass(frozen=True)
class ParameterLayout:
    """Where each adapted parameter sits in the parameter vector."""

    n: int
    rotors: int

    @property
    def size(self) -> int:
        """Total number of parameters."""
        return 10 * self.n + self.rotors + 3 * self.n

    def split(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views ``(links (n, 10), rotors (m,), friction (n, 3))`` of a parameter vector."""
        links = a[: 10 * self.n].reshape(self.n, 10)
        rotors = a[10 * self.n : 10 * self.n + self.rotors]
        friction = a[10 * self.n + self.rotors :].reshape(self.n, 3)
        return links, rotors, friction

    def names(self) -> list[str]:
        """A name per parameter, e.g. ``link2.Jzz``, ``rotor3.J``, ``joint1.Dv``."""
        out = [f"link{k + 1}.{p}" for k in range(self.n) for p in PARAMETER_NAMES]
        out += [f"rotor{i + 1}.J" for i in range(self.rotors)]
        out += [f"joint{k + 1}.{p}" for k in range(self.n) for p in FRICTION_NAMES]
        return out


def true_parameters(model: TreeModel, friction: np.ndarray | None = None) -> np.ndarray:
    """The model's true parameter vector (friction ``(n, 3)`` if known, else zero)."""
    layout = ParameterLayout(model.n, len(model.rotor_inertia))
    a = np.zeros(layout.size)
    links, rotors, fric = layout.split(a)
    links[:] = model.parameters
    rotors[:] = model.rotor_inertia
    if friction is not None:
        fric[:] = friction
    return a


def friction_basis(qd_r: float, eps: float) -> tuple[float, float]:
    """``(positive part, negative part)`` of sgn(qd_r), smoothed by tanh over ``eps`` if > 0."""
    sign = np.tanh(qd_r / eps) if eps > 0.0 else np.sign(qd_r) * 1.0
    return max(sign, 0.0), min(sign, 0.0)


def recursion(
    parent,
    joint_type,
    X_before,
    X_after,
    axes,
    base_acc,
    rotor_map,
    q,
    qd,
    qd_r,
    qdd_r,
    s,
    a_links,
    a_rotors,
    a_friction,
    kd,
    friction_eps,
    P_links,
    P_rotors,
    P_friction,
    tau,
    rate_links,
    rate_rotors,
    rate_friction,
    Xup,
    v,
    w,
    wd,
    F,
    e,
):
    """One Table-1 pass: ``tau = Y a - K_D s`` and ``rate = -P Y^T s``, in O(n).

    All arguments are arrays (outputs and workspace preallocated); see
    :class:`SlotineLi` for their shapes.
    """
    n = q.shape[0]
    for k in range(n):  # upward: eqs. 8-10, in body k's frame
        X = X_after[k] @ joint_transform(joint_type[k], q[k]) @ X_before[k]
        Xup[k] = X
        d = axes[k]
        p = parent[k]
        if p >= 0:
            v[k] = X @ v[p] + d * qd[k]
            w[k] = X @ w[p] + d * qd_r[k]
            wd[k] = X @ wd[p] + d * qdd_r[k] + cross_motion(v[k], d * qd_r[k])
            e[k] = X @ e[p] + d * s[k]
        else:
            v[k] = d * qd[k]
            w[k] = d * qd_r[k]
            wd[k] = X @ base_acc + d * qdd_r[k] + cross_motion(v[k], d * qd_r[k])
            e[k] = d * s[k]
    for k in range(n):
        F[k] = 0.0
    for k in range(n - 1, -1, -1):  # downward: link forces, torques, adaptation
        inertia = inertia_from_parameters(a_links[k])
        Iw = inertia @ w[k]
        Iv = inertia @ v[k]
        wxv = cross_motion(w[k], v[k])
        f = inertia @ wd[k] + 0.5 * (cross_force(v[k], Iw) + cross_force(w[k], Iv) + inertia @ wxv)
        F[k] += f
        tau[k] = axes[k] @ F[k]
        rate = (
            inertia_bilinear(e[k], wd[k] + 0.5 * wxv)
            - 0.5 * inertia_bilinear(cross_motion(v[k], e[k]), w[k])
            - 0.5 * inertia_bilinear(cross_motion(w[k], e[k]), v[k])
        )
        rate_links[k] = -P_links[k] * rate
        p = parent[k]
        if p >= 0:
            F[p] += np.ascontiguousarray(Xup[k].T) @ F[k]
    for i in range(rotor_map.shape[0]):  # rotors through the transmission
        g = rotor_map[i]
        acc = g @ qdd_r
        tau += a_rotors[i] * acc * g
        rate_rotors[i] = -P_rotors[i] * (g @ s) * acc
    for k in range(n):  # friction at the reference velocity, and -K_D s
        pos, neg = friction_basis(qd_r[k], friction_eps)
        tau[k] += a_friction[k, 0] * pos + a_friction[k, 1] * neg + a_friction[k, 2] * qd_r[k] - kd[k] * s[k]
        rate_friction[k, 0] = -P_friction[k, 0] * s[k] * pos
        rate_friction[k, 1] = -P_friction[k, 1] * s[k] * neg
        rate_friction[k, 2] = -P_friction[k, 2] * s[k] * qd_r[k]


class SlotineLi:
    """The recursion bound to a model, with its workspace.

    Parameters
    ----------
    model
        The tree (geometry only is used; its true parameters are not).
    kd
        Diagonal of K_D (zero when the P.D. term is applied elsewhere).
    friction_eps
        Smoothing velocity of sgn(qd_r) (rad/s); 0 for the exact sign.
    """

    def __init__(self, model: TreeModel, kd: np.ndarray | None = None, friction_eps: float = 0.0):
        self.model = model
        n, m = model.n, len(model.rotor_inertia)
        self.layout = ParameterLayout(n, m)
        self.kd = np.zeros(n) if kd is None else np.asarray(kd, dtype=float)
        self.friction_eps = float(friction_eps)
        self._geometry = (
            model.parent.astype(np.int64),
            model.joint_type.astype(np.int64),
            np.ascontiguousarray(model.X_before),
            np.ascontiguousarray(model.X_after),
            np.ascontiguousarray(model.axes),
            model.base_acceleration,
            np.ascontiguousarray(model.rotor_map, dtype=float),
        )
        self.tau = np.zeros(n)
        self.rate = np.zeros(self.layout.size)
        self._workspace = (
            np.zeros((n, 6, 6)),
            np.zeros((n, 6)),
            np.zeros((n, 6)),
            np.zeros((n, 6)),
            np.zeros((n, 6)),
            np.zeros((n, 6)),
        )

    def tick(self, q, qd, qd_r, qdd_r, s, a_hat, P) -> tuple[np.ndarray, np.ndarray]:
        """Torque ``Y a_hat - K_D s`` and adaptation rate ``-P Y^T s`` (P diagonal, as a vector).

        Returns views of preallocated arrays, overwritten by the next call.
        """
        links, rotors, friction = self.layout.split(np.asarray(a_hat, dtype=float))
        P_links, P_rotors, P_friction = self.layout.split(np.asarray(P, dtype=float))
        rate_links, rate_rotors, rate_friction = self.layout.split(self.rate)
        recursion(
            *self._geometry,
            np.asarray(q, float),
            np.asarray(qd, float),
            np.asarray(qd_r, float),
            np.asarray(qdd_r, float),
            np.asarray(s, float),
            links,
            rotors,
            friction,
            self.kd,
            self.friction_eps,
            P_links,
            P_rotors,
            P_friction,
            self.tau,
            rate_links,
            rate_rotors,
            rate_friction,
            *self._workspace,
        )
        return self.tau, self.rate


def regressor(model: TreeModel, q, qd, qd_r, qdd_r, friction_eps: float = 0.0) -> np.ndarray:
    """Y of eq. 4 with ``Y a = H qdd_r + C qd_r + G + friction + rotors``, shape (n, p).

    The same upward pass as the recursion; each body's force of eq. 12 is
    formed for the 10 placement matrices at once (``f = A a_k``, A of shape
    (6, 10)) and carried down to every joint it loads: O(n^2) in all, for
    eq. 40, the base-parameter cross-check and tests.
    """
    n = model.n
    layout = ParameterLayout(n, len(model.rotor_inertia))
    q, qd, qd_r, qdd_r = (np.asarray(x, dtype=float) for x in (q, qd, qd_r, qdd_r))
    axes, Y = model.axes, np.zeros((n, layout.size))
    Xup, v, w, wd = np.empty((n, 6, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    for k in range(n):
        X = model.X_after[k] @ joint_transform(int(model.joint_type[k]), q[k]) @ model.X_before[k]
        d, p = axes[k], int(model.parent[k])
        Xup[k] = X
        v[k] = (X @ v[p] if p >= 0 else 0.0) + d * qd[k]
        w[k] = (X @ w[p] if p >= 0 else 0.0) + d * qd_r[k]
        wd[k] = (X @ wd[p] if p >= 0 else X @ model.base_acceleration) + d * qdd_r[k] + cross_motion(v[k], d * qd_r[k])
    for k in range(n):
        Iw, Iv = _PLACEMENT @ w[k], _PLACEMENT @ v[k]  # (10, 6): R_i w, R_i v
        A = (_PLACEMENT @ (wd[k] + 0.5 * cross_motion(w[k], v[k]))).T + 0.5 * (crf(v[k]) @ Iw.T + crf(w[k]) @ Iv.T)
        j = k
        while j >= 0:  # the force loads joint k and its ancestors
            Y[j, 10 * k : 10 * k + 10] = axes[j] @ A
            A = Xup[j].T @ A
            j = int(model.parent[j])
    for i, g in enumerate(model.rotor_map):
        Y[:, 10 * n + i] = g * (g @ qdd_r)
    _, _, friction = layout.split(np.arange(layout.size))
    for k in range(n):
        pos, neg = friction_basis(qd_r[k], friction_eps)
        Y[k, friction[k]] = pos, neg, qd_r[k]
    return Y


def regressors(model: TreeModel, q, qd, qd_r, qdd_r, friction_eps: float = 0.0) -> np.ndarray:
    """:func:`regressor` at many states at once: rows of ``q, qd, qd_r, qdd_r`` (shape (m, n)) give
    the regressors' stack, shape (m, n, p).

    The same passes with every sample along a leading axis, for eq. 40's integral along a trajectory
    (200 samples) and the base parameters' check: one pass in numpy instead of one Python pass per
    sample (a tenth of the time on the WAM for 200). One state's goes through :func:`regressor`, a third
    of this one's cost for a single sample (the desired-compensation block forms one per firing).
    The arithmetic is regressor's, in another order of summation: the two agree to round-off
    (``tests/test_slotine_li.py``).
    """
    n = model.n
    layout = ParameterLayout(n, len(model.rotor_inertia))
    q, qd, qd_r, qdd_r = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qd_r, qdd_r))
    m = q.shape[0]
    axes, Y = model.axes, np.zeros((m, n, layout.size))
    Xup, v, w, wd = np.empty((m, n, 6, 6)), np.empty((m, n, 6)), np.empty((m, n, 6)), np.empty((m, n, 6))
    for k in range(n):
        X = model.X_after[k] @ _joint_transforms(int(model.joint_type[k]), q[:, k]) @ model.X_before[k]
        d, p = axes[k], int(model.parent[k])
        Xup[:, k] = X
        v[:, k] = (_apply(X, v[:, p]) if p >= 0 else 0.0) + d * qd[:, k, None]
        w[:, k] = (_apply(X, w[:, p]) if p >= 0 else 0.0) + d * qd_r[:, k, None]
        carried = _apply(X, wd[:, p]) if p >= 0 else X @ model.base_acceleration
        wd[:, k] = carried + d * qdd_r[:, k, None] + _cross_motions(v[:, k], d * qd_r[:, k, None])
    for k in range(n):
        Iw = np.einsum("pij,mj->mpi", _PLACEMENT, w[:, k])  # (m, 10, 6): R_i w, R_i v
        Iv = np.einsum("pij,mj->mpi", _PLACEMENT, v[:, k])
        drive = wd[:, k] + 0.5 * _cross_motions(w[:, k], v[:, k])
        A = np.einsum("pij,mj->mip", _PLACEMENT, drive)  # (m, 6, 10)
        A = A + 0.5 * (_cross_forces(v[:, k]) @ Iw.transpose(0, 2, 1) + _cross_forces(w[:, k]) @ Iv.transpose(0, 2, 1))
        j = k
        while j >= 0:  # the force loads joint k and its ancestors
            Y[:, j, 10 * k : 10 * k + 10] = np.einsum("i,mip->mp", axes[j], A)
            A = Xup[:, j].transpose(0, 2, 1) @ A
            j = int(model.parent[j])
    for i, g in enumerate(model.rotor_map):
        Y[:, :, 10 * n + i] = (qdd_r @ g)[:, None] * g
    _, _, friction = layout.split(np.arange(layout.size))
    sign = np.tanh(qd_r / friction_eps) if friction_eps > 0.0 else np.sign(qd_r) * 1.0
    for k in range(n):
        Y[:, k, friction[k]] = np.stack([np.maximum(sign[:, k], 0.0), np.minimum(sign[:, k], 0.0), qd_r[:, k]], axis=1)
    return Y


def _apply(X: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Each sample's (6, 6) transform times its 6-vector: (m, 6, 6) and (m, 6) to (m, 6)."""
    return np.einsum("mij,mj->mi", X, x)


def _joint_transforms(joint_type: int, q: np.ndarray) -> np.ndarray:
    """:func:`joint_transform` at each of the angles (or offsets) ``q``: shape (m, 6, 6)."""
    X = np.zeros((len(q), 6, 6))
    if joint_type == REVOLUTE:
        c, s = np.cos(q), np.sin(q)
        for block in (slice(0, 3), slice(3, 6)):
            E = X[:, block, block]
            E[:, 0, 0], E[:, 0, 1], E[:, 1, 0], E[:, 1, 1], E[:, 2, 2] = c, s, -s, c, 1.0
        return X
    X[:, range(6), range(6)] = 1.0
    X[:, 3, 1], X[:, 4, 0] = q, -q  # -E skew(r) with E = 1, r = (0, 0, q)
    return X


def _cross_motions(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` for each sample's motion vectors: (m, 6) each."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, :3] = np.cross(a[:, :3], b[:, :3])
    out[:, 3:] = np.cross(a[:, :3], b[:, 3:]) + np.cross(a[:, 3:], b[:, :3])
    return out


def _cross_forces(v: np.ndarray) -> np.ndarray:
    """Each sample's ``crf(v) = -crm(v)^T``: (m, 6) to (m, 6, 6)."""
    m = len(v)
    w, u = _skews(v[:, :3]), _skews(v[:, 3:])
    crm = np.zeros((m, 6, 6))
    crm[:, :3, :3] = w
    crm[:, 3:, 3:] = w
    crm[:, 3:, :3] = u
    return -crm.transpose(0, 2, 1)


def _skews(x: np.ndarray) -> np.ndarray:
    """Each row's ``[x]x``: (m, 3) to (m, 3, 3)."""
    out = np.zeros((len(x), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -x[:, 2], x[:, 1], -x[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = x[:, 2], -x[:, 1], x[:, 0]
    return out
