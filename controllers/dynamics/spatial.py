"""Spatial vector algebra (the paper's appendix A, after Featherstone).

Motion vectors are ``[angular; linear]`` (eq. 41). Force vectors are stored
``[moment; force]`` (spatial_v2's order) rather than the paper's ``[force;
moment]``: the paper's transpose operator (eq. 44) exists so that ``F^T v``
is power, and with this order the ordinary transpose already is. Every
function is plain numpy on small arrays (the compiled pass,
:mod:`controllers.dynamics.compiled`, has its own tuple forms of them).

The spatial inertia of a link is linear in its 10 inertial parameters
``a = [Jxx, Jyy, Jzz, Jxy, Jxz, Jyz, px, py, pz, m]`` (eq. 11), where ``J`` is
the rotational inertia about the link frame's origin (tensor entries, not
negated products of inertia) and ``p = m r`` the first moment of mass.
"""

from __future__ import annotations

import numpy as np

PARAMETER_NAMES = ("Jxx", "Jyy", "Jzz", "Jxy", "Jxz", "Jyz", "px", "py", "pz", "m")


def skew(x: np.ndarray) -> np.ndarray:
    """``[x]x``: the matrix of the cross product with ``x``."""
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def crm(v: np.ndarray) -> np.ndarray:
    """Motion cross product ``v x`` (eq. 43)."""
    out = np.zeros((6, 6))
    w = skew(v[:3])
    out[:3, :3] = w
    out[3:, 3:] = w
    out[3:, :3] = skew(v[3:])
    return out


def crf(v: np.ndarray) -> np.ndarray:
    """Force cross product ``v x*`` = ``-crm(v)^T``."""
    return -crm(v).T


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The 3-vector cross product."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def cross_motion(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` for motion vectors, without forming a matrix."""
    out = np.empty(6)
    out[:3] = cross3(a[:3], b[:3])
    out[3:] = cross3(a[:3], b[3:]) + cross3(a[3:], b[:3])
    return out


def cross_force(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``v x* f`` for a motion vector ``v`` and a force vector ``f``."""
    out = np.empty(6)
    out[:3] = cross3(v[:3], f[:3]) + cross3(v[3:], f[3:])
    out[3:] = cross3(v[:3], f[3:])
    return out


def transform(E: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Motion transform to a frame rotated by ``E`` (coordinates: new = E old)
    whose origin is at ``r`` in the old frame (eq. 42)."""
    X = np.zeros((6, 6))
    X[:3, :3] = E
    X[3:, 3:] = E
    X[3:, :3] = -E @ skew(r)
    return X


def inertia_from_parameters(a: np.ndarray) -> np.ndarray:
    """Spatial inertia (6x6, about the frame origin) from the 10 parameters (eq. 11, 48)."""
    J = np.array([[a[0], a[3], a[4]], [a[3], a[1], a[5]], [a[4], a[5], a[2]]])
    h = skew(a[6:9])
    out = np.zeros((6, 6))
    out[:3, :3] = J
    out[:3, 3:] = h
    out[3:, :3] = -h
    out[3:, 3:] = a[9] * np.eye(3)
    return out


def parameters_of(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """The 10 parameters of a body from its mass, COM and inertia about the COM."""
    c = np.asarray(com, dtype=float)
    J = np.asarray(inertia_com, dtype=float) + mass * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2], *(mass * c), mass])


def placement_matrices() -> np.ndarray:
    """The 10 placement matrices ``R_i`` of eq. 11: ``I = sum_i R_i a_i``."""
    return np.array([inertia_from_parameters(e) for e in np.eye(10)])


def inertia_bilinear(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``d(x^T I y)/da``: the 10 coefficients of the bilinear form, for motion vectors x, y.

    This is ``[x^T R_i y]_i`` evaluated analytically, the paper's advice to
    avoid multiplying by the sparse placement matrices.
    """
    xw, xv, yw, yv = x[:3], x[3:], y[:3], y[3:]
    out = np.empty(10)
    out[0] = xw[0] * yw[0]
    out[1] = xw[1] * yw[1]
    out[2] = xw[2] * yw[2]
    out[3] = xw[0] * yw[1] + xw[1] * yw[0]
    out[4] = xw[0] * yw[2] + xw[2] * yw[0]
    out[5] = xw[1] * yw[2] + xw[2] * yw[1]
    out[6:9] = cross3(yv, xw) + cross3(xv, yw)
    out[9] = xv @ yv
    return out
