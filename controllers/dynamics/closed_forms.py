"""The closed forms of eqs. 14-16 (H, the C of eq. 12, G) and a spatial RNEA.

Everything in the base frame: joint axes ``d_i``, body velocities ``v_k``
and inertias ``I_k`` all expressed at the base, sums over the bodies ``k``
that both joints move (for a chain, ``k >= max(i, j)``). O(n^3): these exist
to test the recursion and to design gains, not for the control loop.
"""

from __future__ import annotations

import numpy as np

from .spatial import cross_force, cross_motion, inertia_from_parameters
from .tree import TreeModel, joint_transform


def _base_frame(model: TreeModel, q: np.ndarray, qd: np.ndarray, parameters: np.ndarray):
    """Axes, body velocities and inertias in the base frame; the ancestor sets."""
    n = model.n
    X0 = np.zeros((n, 6, 6))  # base -> body k
    for k in range(n):
        Xup = model.X_after[k] @ joint_transform(int(model.joint_type[k]), q[k]) @ model.X_before[k]
        p = model.parent[k]
        X0[k] = Xup @ X0[p] if p >= 0 else Xup
    d = np.array([np.linalg.solve(X0[k], model.axes[k]) for k in range(n)])
    inertia = np.array([X0[k].T @ inertia_from_parameters(parameters[k]) @ X0[k] for k in range(n)])
    ancestors = [set(model.ancestors(k)) for k in range(n)]
    v = np.array([sum(d[j] * qd[j] for j in ancestors[k]) for k in range(n)])
    return d, v, inertia, ancestors


def mass_matrix(model: TreeModel, q, parameters=None) -> np.ndarray:
    """Eq. 14: ``h_ij = d_i^T sum_k I_k d_j`` (links only; no rotors)."""
    parameters = model.parameters if parameters is None else parameters
    d, _, inertia, anc = _base_frame(model, q, np.zeros(model.n), parameters)
    n = model.n
    H = np.zeros((n, n))
    for k in range(n):
        for i in anc[k]:
            for j in anc[k]:
                H[i, j] += d[i] @ inertia[k] @ d[j]
    return H


def coriolis_matrix(model: TreeModel, q, qd, parameters=None) -> np.ndarray:
    """Eq. 15, the C of eq. 12 (``dH/dt = C + C^T``)::

    c_ij = d_i^T sum_k [ I_k (v_j x d_j) + 1/2 (v_k x* I_k d_j + d_j x* I_k v_k + I_k (d_j x v_k)) ]
    """
    parameters = model.parameters if parameters is None else parameters
    d, v, inertia, anc = _base_frame(model, q, qd, parameters)
    n = model.n
    C = np.zeros((n, n))
    for k in range(n):
        Ik = inertia[k]
        for j in anc[k]:
            column = Ik @ cross_motion(v[j], d[j]) + 0.5 * (
                cross_force(v[k], Ik @ d[j]) + cross_force(d[j], Ik @ v[k]) + Ik @ cross_motion(d[j], v[k])
            )
            for i in anc[k]:
                C[i, j] += d[i] @ column
    return C


def gravity_vector(model: TreeModel, q, parameters=None) -> np.ndarray:
    """Eq. 16: ``G_i = -d_i^T sum_k I_k g_0`` with ``g_0 = [0; g]``."""
    parameters = model.parameters if parameters is None else parameters
    d, _, inertia, anc = _base_frame(model, q, np.zeros(model.n), parameters)
    g0 = np.concatenate([np.zeros(3), model.gravity])
    G = np.zeros(model.n)
    for k in range(model.n):
        for i in anc[k]:
            G[i] -= d[i] @ inertia[k] @ g0
    return G


def rnea(model: TreeModel, q, qd, qdd, parameters=None) -> np.ndarray:
    """Spatial recursive Newton-Euler: ``H qdd + C qd + G`` of the links."""
    parameters = model.parameters if parameters is None else parameters
    n = model.n
    Xup, v, a, f = np.zeros((n, 6, 6)), np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
    axes = model.axes
    for k in range(n):
        Xup[k] = model.X_after[k] @ joint_transform(int(model.joint_type[k]), q[k]) @ model.X_before[k]
        p = model.parent[k]
        vp, ap = (v[p], a[p]) if p >= 0 else (np.zeros(6), model.base_acceleration)
        v[k] = Xup[k] @ vp + axes[k] * qd[k]
        a[k] = Xup[k] @ ap + axes[k] * qdd[k] + cross_motion(v[k], axes[k] * qd[k])
        inertia = inertia_from_parameters(parameters[k])
        f[k] = inertia @ a[k] + cross_force(v[k], inertia @ v[k])
    tau = np.zeros(n)
    for k in range(n - 1, -1, -1):
        tau[k] = axes[k] @ f[k]
        if model.parent[k] >= 0:
            f[model.parent[k]] += Xup[k].T @ f[k]
    return tau


def rotor_inertia_matrix(model: TreeModel, rotor_inertia=None) -> np.ndarray:
    """``rotor_map^T diag(Jm) rotor_map``: the rotors seen at the joints."""
    Jm = model.rotor_inertia if rotor_inertia is None else rotor_inertia
    return model.rotor_map.T @ np.diag(Jm) @ model.rotor_map
