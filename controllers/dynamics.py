"""Rigid-body dynamics of a RobotModel: RNEA, mass matrix, forward dynamics, energy.

Classical recursive Newton-Euler in each link's own DH frame, the same
convention as the plant's C code, so that both can be checked against
Pinocchio. These routines serve tests, audits and gain design; the control
loop uses the recursion of Table 1 (``controllers.slotine_li``).
"""

from __future__ import annotations

import numpy as np

from .robot import RobotModel, dh_transform

_Z = np.array([0.0, 0.0, 1.0])


def rnea(model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
         gravity: bool = True) -> np.ndarray:
    """Joint torques ``H(q) qdd + C(q, qd) qd + G(q)`` of the links (no rotors).

    Gravity enters as an upward acceleration of the base, so one pass gives
    all three terms.
    """
    n = model.dof
    w, wd = np.zeros(3), np.zeros(3)
    a = -model.gravity.copy() if gravity else np.zeros(3)
    rotations, offsets, forces, moments = [], [], [], []
    for i, link in enumerate(model.links):
        R, p = dh_transform(link.alpha, link.a, link.d, q[i] + link.theta_offset)
        z = R.T @ _Z                       # joint axis in frame i
        r = R.T @ p                        # o_{i-1} -> o_i in frame i
        w_prev = R.T @ w
        w = w_prev + z * qd[i]
        wd = R.T @ wd + z * qdd[i] + np.cross(w_prev, z * qd[i])
        a = R.T @ a + np.cross(wd, r) + np.cross(w, np.cross(w, r))
        a_c = a + np.cross(wd, link.com) + np.cross(w, np.cross(w, link.com))
        forces.append(link.mass * a_c)
        moments.append(link.inertia @ wd + np.cross(w, link.inertia @ w))
        rotations.append(R)
        offsets.append(r)
    tau = np.zeros(n)
    f, m = np.zeros(3), np.zeros(3)        # wrench of link i+1 on link i, about o_i
    for i in reversed(range(n)):
        link = model.links[i]
        if i + 1 < n:
            Rn = rotations[i + 1]
            f_next, m_next = Rn @ f, Rn @ m
            r_next = Rn @ offsets[i + 1]   # o_i -> o_{i+1} in frame i
        else:
            f_next = m_next = r_next = np.zeros(3)
        f = forces[i] + f_next
        m = moments[i] + np.cross(link.com, forces[i]) + m_next + np.cross(r_next, f_next)
        z = rotations[i].T @ _Z
        tau[i] = z @ (m + np.cross(offsets[i], f))  # moment about the joint axis at o_{i-1}
    return tau


def mass_matrix(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """H(q) of the links, column by column from RNEA (O(n^2) passes; for tests)."""
    n = model.dof
    zero = np.zeros(n)
    return np.column_stack([rnea(model, q, zero, e, gravity=False) for e in np.eye(n)])


def forward_dynamics(model: RobotModel, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                     rotors: bool = True) -> np.ndarray:
    """Joint accelerations for joint torques ``tau`` (rigid transmission).

    With ``rotors`` the reflected rotor inertia ``j2mp^T Jm j2mp`` is added to H.
    """
    H = mass_matrix(model, q)
    if rotors:
        H = H + model.reflected_rotor_inertia()
    bias = rnea(model, q, qd, np.zeros(model.dof))
    return np.linalg.solve(H, tau - bias)


def potential_energy(model: RobotModel, q: np.ndarray) -> float:
    """Gravitational potential energy of the links (J), zero at height 0."""
    frames = model.frames(q)
    return float(-sum(link.mass * model.gravity @ (p + R @ link.com)
                      for link, (R, p) in zip(model.links, frames[:-1], strict=True)))


def kinetic_energy(model: RobotModel, q: np.ndarray, qd: np.ndarray, rotors: bool = True) -> float:
    """``1/2 qd^T H qd`` (J), with the rotors' share if ``rotors``."""
    H = mass_matrix(model, q) + (model.reflected_rotor_inertia() if rotors else 0.0)
    return float(0.5 * qd @ H @ qd)
