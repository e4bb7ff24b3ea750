"""Rigid-body dynamics of a DH RobotModel, through its tree (``controllers.dynamics.tree``).

Thin conveniences over the spatial closed forms and RNEA of
``controllers.dynamics.closed_forms`` for the quantities the plant is checked
against: the mass matrix, forward dynamics with the reflected rotors, and the
energies. They serve tests, audits and gain design; the control loop uses
the recursion of Table 1 (``controllers.dynamics.slotine_li``).
"""

from __future__ import annotations

import numpy as np

from . import closed_forms
from .robot import RobotModel
from .tree import from_robot


def rnea(model: RobotModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Joint torques ``H(q) qdd + C(q, qd) qd + G(q)`` of the links (no rotors)."""
    return closed_forms.rnea(from_robot(model), q, qd, qdd)


def mass_matrix(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """H(q) of the links (eq. 14)."""
    return closed_forms.mass_matrix(from_robot(model), q)


def forward_dynamics(
    model: RobotModel, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, rotors: bool = True
) -> np.ndarray:
    """Joint accelerations for joint torques ``tau`` (rigid transmission).

    With ``rotors`` the reflected rotor inertia ``j2mp^T Jm j2mp`` is added to H.
    """
    tree = from_robot(model)
    H = closed_forms.mass_matrix(tree, q)
    if rotors:
        H = H + closed_forms.rotor_inertia_matrix(tree)
    return np.linalg.solve(H, tau - closed_forms.rnea(tree, q, qd, np.zeros(model.dof)))


def potential_energy(model: RobotModel, q: np.ndarray) -> float:
    """Gravitational potential energy of the links (J), zero at height 0."""
    frames = model.frames(q)
    return float(
        -sum(
            link.mass * model.gravity @ (p + R @ link.com)
            for link, (R, p) in zip(model.links, frames[:-1], strict=True)
        )
    )


def kinetic_energy(model: RobotModel, q: np.ndarray, qd: np.ndarray, rotors: bool = True) -> float:
    """``1/2 qd^T H qd`` (J), with the rotors' share if ``rotors``."""
    H = mass_matrix(model, q) + (model.reflected_rotor_inertia() if rotors else 0.0)
    return float(0.5 * qd @ H @ qd)


def transmission_modes(model: RobotModel, q: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """Undamped natural frequencies (Hz) of the arm with cables, linearised at ``q``.

    The coordinates are joint angles q and motor angles theta_m; the cable
    stiffness K (motor side) couples ``theta_m - j2mp q``.
    """
    n = model.dof
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = mass_matrix(model, q)
    M[n:, n:] = np.diag(model.rotor_inertia)
    T = np.hstack([-model.j2mp, np.eye(n)])  # stretch = T @ [q; theta_m]
    K = T.T @ np.diag(stiffness) @ T
    eig = np.linalg.eigvals(np.linalg.solve(M, K))
    return np.sort(np.sqrt(np.abs(eig.real)))[n:] / (2 * np.pi)  # n rigid modes are zero
