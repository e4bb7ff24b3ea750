"""Physically consistent parameter estimates: pseudo-inertias kept positive definite.

A body's 10 parameters (``Jxx .. Jyz`` about the frame origin, ``p = m c``,
``m``; eq. 11) belong to some mass distribution exactly when its
pseudo-inertia

    J(a) = [[1/2 tr(J) 1 - J, p], [p^T, m]]     (4 x 4, linear in a)

is positive semidefinite (Wensing, Kim and Slotine, "Linear matrix
inequalities for physically consistent inertial parameter identification",
2017): it is the second moment ``int [r; 1][r; 1]^T dm``. The rotors'
inertias and the friction coefficients are consistent when they are
non-negative.

:class:`MirrorMap` keeps adaptive estimates inside that set by mirror
descent (in the spirit of Lee, Wensing and Park, "Natural adaptive
control", 2018, whose Bregman divergence is that of ``-log det J``). With
the potential, per body,

    psi(a) = 1/2 a^T P^-1 a - mu log det J(a)

(and ``1/2 a^2 / P - mu log a`` for a rotor or friction coefficient), the
adaptation law ``d/dt grad psi(a_hat) = -Y^T s`` is the paper's eq. 7 far
from the boundary (``a_hat = P theta`` for ``theta = int -Y^T s``) and bends
away from it near it: ``grad psi`` maps the interior of the consistent set
onto all of R^10, so every ``theta`` has exactly one consistent ``a_hat``.
``V = 1/2 s^T H s + D_psi(a || a_hat)``, with ``D_psi`` the Bregman
divergence of psi, takes the place of eq. 5's ``1/2 a~^T P^-1 a~`` and
obeys the same ``dV/dt <= -s^T K_D s``. The integrator integrates theta
(Adams-Bashforth, as eq. 7); :meth:`MirrorMap.estimates` solves
``grad psi(a) = theta`` by Newton's method, warm-started, with a line search
that never leaves the set.

At ``theta = 0`` the estimate is psi's minimiser, a small body of size
``sqrt(mu P)``: the law cannot start exactly at ``a_hat = 0``, which is on
the set's boundary (a massless body).
"""

from __future__ import annotations

import numpy as np

# The 10 basis matrices J(e_i) of the pseudo-inertia, for the parameter order of spatial.PARAMETER_NAMES.
_BASIS = np.zeros((10, 4, 4))
for _axis in range(3):  # Jxx, Jyy, Jzz: 1/2 tr(J) 1 - J on the diagonal
    _BASIS[_axis, :3, :3] = 0.5 * np.eye(3)
    _BASIS[_axis, _axis, _axis] -= 1.0
for _index, (_i, _j) in zip((3, 4, 5), ((0, 1), (0, 2), (1, 2)), strict=True):  # Jxy, Jxz, Jyz
    _BASIS[_index, _i, _j] = _BASIS[_index, _j, _i] = -1.0
for _axis in range(3):  # px, py, pz
    _BASIS[6 + _axis, _axis, 3] = _BASIS[6 + _axis, 3, _axis] = 1.0
_BASIS[9, 3, 3] = 1.0  # m


def pseudo_inertia(a: np.ndarray) -> np.ndarray:
    """``J(a)`` (4 x 4) of one body's 10 parameters; several bodies ``(k, 10)`` give ``(k, 4, 4)``."""
    return np.tensordot(np.asarray(a, dtype=float), _BASIS, axes=(-1, 0))


def smallest_eigenvalues(links: np.ndarray) -> np.ndarray:
    """Per body, the smallest eigenvalue of the pseudo-inertia: positive when the body is realisable."""
    return np.linalg.eigvalsh(pseudo_inertia(links))[..., 0]


def _cholesky_or_none(J: np.ndarray) -> np.ndarray | None:
    try:
        return np.linalg.cholesky(J)
    except np.linalg.LinAlgError:
        return None


class _Body:
    """``argmin 1/2 a^T W a - mu log det J(a) - theta^T a`` for one body, by damped Newton steps."""

    def __init__(self, weights: np.ndarray, mu: float):
        self.W, self.mu = weights, mu
        self.a = np.zeros(10)
        self.a[[0, 1, 2, 9]] = 1.0  # J(a) = 1/2 I3 (+) 1: a feasible start
        self.a = self.solve(np.zeros(10))

    def _terms(self, a: np.ndarray, theta: np.ndarray):
        J = pseudo_inertia(a)
        L = _cholesky_or_none(J)
        if L is None:
            return None
        inverse = np.linalg.inv(J)
        log_det = 2.0 * np.sum(np.log(np.diag(L)))
        value = 0.5 * a @ (self.W * a) - self.mu * log_det - theta @ a
        projected = np.einsum("ij,kji->k", inverse, _BASIS)  # tr(J^-1 E_k)
        gradient = self.W * a - self.mu * projected - theta
        products = np.einsum("ij,kjl->kil", inverse, _BASIS)  # J^-1 E_k
        hessian = np.diag(self.W) + self.mu * np.einsum("kij,lji->kl", products, products)
        return value, gradient, hessian

    def solve(self, theta: np.ndarray, iterations: int = 50) -> np.ndarray:
        """Newton's method from the last solution, until the Newton decrement (twice the objective's
        remaining error) is at round-off of the objective."""
        a = self.a.copy()
        terms = self._terms(a, theta)
        for _ in range(iterations):
            value, gradient, hessian = terms
            step = -np.linalg.solve(hessian, gradient)
            decrement = -gradient @ step
            if decrement <= 1e-15 * (abs(value) + self.mu):
                break
            t = 1.0
            for _halving in range(30):  # stay in the set and decrease psi
                trial = self._terms(a + t * step, theta)
                if trial is not None and trial[0] <= value - 0.25 * t * decrement:
                    break
                t *= 0.5
            else:
                break  # no descent left: at round-off
            a, terms = a + t * step, trial
        return a


class MirrorMap:
    """Consistent estimates ``a_hat`` from the integrated unit-gain rate ``theta`` (see the module docstring).

    Parameters
    ----------
    P
        The diagonal gains of the full layout ``[links (n x 10) | rotors (m) | friction (n x 3)]``
        (eq. 40). A link parameter with no gain (not excited by the gain trajectory) still moves
        to keep its body consistent; its weight is the largest gain of its kind (inertias, first
        moments, mass) in that body, or over all bodies.
    n, rotors
        Joint and rotor counts.
    mu
        The barrier's weight (in the units of V, joules): how far from the boundary it acts.
    """

    def __init__(self, P: np.ndarray, n: int, rotors: int, mu: float):
        if not mu > 0:
            raise ValueError(f"the barrier weight mu must be > 0, got {mu!r}")
        self.n, self.rotors, self.mu = n, rotors, float(mu)
        self.P = np.asarray(P, dtype=float)
        links = self.P[: 10 * n].reshape(n, 10)
        kinds = (slice(0, 6), slice(6, 9), slice(9, 10))
        fallback = [links[:, kind].max() for kind in kinds]
        self.bodies = []
        for k in range(n):
            gains = links[k].copy()
            for kind, other in zip(kinds, fallback, strict=True):
                largest = gains[kind].max() if gains[kind].max() > 0 else other
                gains[kind] = np.where(gains[kind] > 0, gains[kind], largest)
            if np.any(gains <= 0):
                raise ValueError(f"body {k + 1}: no gain to weigh its parameters by")
            self.bodies.append(_Body(1.0 / gains, self.mu))
        self.scalar_gain = self.P[10 * n :]

    def estimates(self, theta: np.ndarray) -> np.ndarray:
        """``a_hat`` with ``grad psi(a_hat) = theta``: every body realisable, rotors and friction >= 0."""
        theta = np.asarray(theta, dtype=float)
        out = np.empty_like(theta)
        n = self.n
        for k, body in enumerate(self.bodies):
            body.a = body.solve(theta[10 * k : 10 * k + 10])
            out[10 * k : 10 * k + 10] = body.a
        gain, t = self.scalar_gain, theta[10 * n :]
        # 1/2 a^2 / P - mu log a: a / P - mu / a = theta, the positive root (0 where the gain is 0).
        pt = gain * t
        out[10 * n :] = np.where(gain > 0, 0.5 * (pt + np.sqrt(pt * pt + 4.0 * self.mu * gain)), 0.0)
        return out
