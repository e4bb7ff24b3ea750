"""Cartesian reference velocity and acceleration for the adaptive controller (section 3, eqs. 19-32).

The joint controller only needs ``qd_r`` and ``qdd_r`` (eqs. 6-7). Here they
come from a Cartesian goal: the Cartesian reference of eq. 19 (position) and
eq. 28 or Euler parameters (orientation) is mapped to the joints through the
Jacobian, so inverse kinematics is never solved for positions.

- Non-redundant arms: eqs. 20-21 inverted (the pseudo-inverse is the
  inverse).
- Redundant arms: eqs. 23-27, ``J+`` and its exact derivative (eq. 24) with
  the null-space motion ``Psi = -lambda grad f``, ``f = 1/2 |q - q_c|^2`` by
  default (``q_c = 0`` is the paper's), or a given gradient.
- The nonlinear filter of eq. 29, in the form of eq. 32: ``J = R Q`` (eq. 30,
  R lower triangular, Q with orthonormal rows) and ``J+ = Q^T R^-1`` (eq. 31)
  substituted directly, so the pseudo-inverse is never formed.
- Near a singularity the inverse is damped (damped least squares):
  ``J+ = J^T (J J^T + mu^2)^-1`` with ``mu^2 = mu_max^2 (1 - (sigma/sigma_0)^2)``
  once the smallest singular value sigma falls below ``sigma_0``; it is
  exact elsewhere and never NaN.
- Eq. 22 recovers the desired joint trajectory implied by the reference.

:class:`CartesianReference` is the 200 Hz block; :class:`CartesianSquare`
is the Figure 6 trajectory.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg

from cosim.block import Block, Port, RunContext, Signals
from cosim.errors import InputError, RunError

from ..dynamics.kinematics import Chain, TipState, chain_of, tip_pose, tip_state
from ..dynamics.robot_files import find_robot
from ._checks import choice, vector_of

# --------------------------------------------------------------------------- references (eqs. 19, 28)


def position_reference(x_d, xd_d, xdd_d, x, xd, lam) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 19: ``xd_r = xd_d - Lambda (x - x_d)``, ``xdd_r = xdd_d - Lambda (xd - xd_d)``."""
    return xd_d - lam * (x - x_d), xdd_d - lam * (xd - xd_d)


def triplet_error(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """``1/2 (n x n_d + o x o_d + a x a_d)`` of eq. 28 (columns of R are n, o, a)."""
    return 0.5 * np.cross(R.T, R_d.T).sum(axis=0)


def triplet_error_rate(R, R_d, w, w_d) -> np.ndarray:
    """Time derivative of :func:`triplet_error` for angular velocities w (actual) and w_d."""
    Rdot, Rd_dot = np.cross(w, R.T), np.cross(w_d, R_d.T)  # rows: d/dt of n, o, a
    return 0.5 * (np.cross(Rdot, R_d.T) + np.cross(R.T, Rd_dot)).sum(axis=0)


def quaternion_of(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[eta, eps]`` of a rotation matrix, with eta >= 0."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    quat = np.array([w, x, y, z])
    return quat if w >= 0 else -quat


def orientation_reference(R, R_d, w, w_d, wd_d, lam: float, kind: str = "triplet") -> tuple[np.ndarray, np.ndarray]:
    """Reference angular velocity and acceleration.

    ``"triplet"``: eq. 28, ``w_r = w_d + lambda e`` with the triplet error e.
    ``"quaternion"``: Euler parameters (Yuan 1988) of ``R_e = R_d R^T``,
    ``w_r = R_e^T w_d + lambda eps_e``: with ``w = w_r`` the error obeys
    ``d eps_e/dt = -lambda/2 eta_e eps_e``, free of representation
    singularities.
    """
    if kind == "triplet":
        return w_d + lam * triplet_error(R, R_d), wd_d + lam * triplet_error_rate(R, R_d, w, w_d)
    if kind != "quaternion":
        raise InputError(f"orientation must be 'triplet' or 'quaternion', got {kind!r}")
    R_e = R_d @ R.T
    eta, eps = (q := quaternion_of(R_e))[0], q[1:]
    w_e = w_d - R_e @ w  # angular velocity of R_e
    eps_dot = 0.5 * (eta * w_e + np.cross(w_e, eps))
    Re_dot = np.cross(w_e, R_e.T).T  # [w_e]x R_e
    w_r = R_e.T @ w_d + lam * eps
    wd_r = Re_dot.T @ w_d + R_e.T @ wd_d + lam * eps_dot
    return w_r, wd_r


# --------------------------------------------------------------------------- inversion (eqs. 23-27, 29-32)


def row_qr(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 30: ``J = R Q``, R (m, m) lower triangular, Q (m, n) with orthonormal rows."""
    Qt, Rt = np.linalg.qr(J.T)  # J^T = Qt Rt  ->  J = Rt^T Qt^T
    return Rt.T, Qt.T


def damping(R: np.ndarray, threshold: float, mu_max: float) -> tuple[float, float]:
    """``(sigma_min, mu^2)``: the smallest singular value of J (= of R) and the damping it calls for."""
    sigma = float(np.linalg.svd(R, compute_uv=False)[-1])
    if sigma >= threshold:
        return sigma, 0.0
    return sigma, mu_max**2 * (1.0 - (sigma / threshold) ** 2)


def pinv_apply(R: np.ndarray, Q: np.ndarray, x: np.ndarray, mu2: float = 0.0) -> np.ndarray:
    """Eq. 31 applied to x without forming J+: ``Q^T R^-1 x`` (damped: ``Q^T R^T (R R^T + mu^2)^-1 x``)."""
    if mu2 == 0.0:
        return Q.T @ scipy.linalg.solve_triangular(R, x, lower=True)
    return Q.T @ (R.T @ np.linalg.solve(R @ R.T + mu2 * np.eye(len(R)), x))


def pseudo_inverse(J: np.ndarray) -> np.ndarray:
    """Eq. 23: ``J+ = J^T (J J^T)^-1`` (full row rank)."""
    return J.T @ np.linalg.inv(J @ J.T)


def pseudo_inverse_rate(J: np.ndarray, Jdot: np.ndarray) -> np.ndarray:
    """Eq. 24: ``dJ+/dt = -J+ Jdot J+ + (1 - J+ J) Jdot^T (J J^T)^-1``."""
    Jp = pseudo_inverse(J)
    return -Jp @ Jdot @ Jp + (np.eye(J.shape[1]) - Jp @ J) @ Jdot.T @ np.linalg.inv(J @ J.T)


def exact_reference(J, Jdot, xd_r, xdd_r, psi, psi_dot) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. 25-26, N = 1 - J+ J.

    ``qd_r = J+ xd_r + N Psi`` and
    ``qdd_r = J+ (xdd_r - Jdot qd_r) + N [Psi' + Jdot^T J+^T (qd_r - Psi)]``.
    """
    Jp = pseudo_inverse(J)
    N = np.eye(J.shape[1]) - Jp @ J
    qd_r = Jp @ xd_r + N @ psi
    qdd_r = Jp @ (xdd_r - Jdot @ qd_r) + N @ (psi_dot + Jdot.T @ Jp.T @ (qd_r - psi))
    return qd_r, qdd_r


def filter_input(R, Q, Jdot, qd_r, xd_r, xdd_r, psi, psi_dot, lam: float, mu2: float = 0.0) -> np.ndarray:
    """The right side of eq. 29 in the form of eq. 32: ``q* + Q^T (R^-1 x* - Q q*)``.

    With ``x* = xdd_r + lambda xd_r - Jdot qd_r`` and ``q* = Psi' + lambda Psi``;
    then ``qdd_r = (this) - lambda qd_r``.
    """
    x_star = xdd_r + lam * xd_r - Jdot @ qd_r
    q_star = psi_dot + lam * psi
    if mu2 == 0.0:
        return q_star + Q.T @ (scipy.linalg.solve_triangular(R, x_star, lower=True) - Q @ q_star)
    # damped: J+ (x* - J q*) + q*, with J q* = R Q q*
    return q_star + pinv_apply(R, Q, x_star - R @ (Q @ q_star), mu2)


def decay_step(
    state: np.ndarray, forcing: np.ndarray, lam: float, dt: float, forcing_rate: np.ndarray | float = 0.0
) -> np.ndarray:
    """One exact step of ``x' = -lambda x + f(t)`` with ``f = forcing + forcing_rate (t - t_k)`` over the step.

    With ``forcing_rate = 0`` the forcing is held (zero-order hold).
    """
    decay = np.exp(-lam * dt)
    held = (1.0 - decay) / lam
    return decay * state + held * forcing + (dt - held) / lam * forcing_rate


# --------------------------------------------------------------------------- blocks


@dataclass(frozen=True)
class CartesianFiring:
    """What one firing of :class:`CartesianReference` computed: the outputs' ingredients (the tip,
    ``J`` and its row factors ``R, Q`` of eq. 30, the task references) and what ``update`` commits
    (the filter's starting state and forcing, eq. 22's ``q_d`` and the measured ``q``)."""

    tip: TipState
    J: np.ndarray
    R: np.ndarray
    Q: np.ndarray
    xd_r: np.ndarray
    orientation_error: np.ndarray
    sigma: float
    qd_r: np.ndarray
    qdd_r: np.ndarray
    filtered: bool
    filter_state: np.ndarray
    forcing: np.ndarray | None
    q_d: np.ndarray
    q: np.ndarray


Task = Literal["position", "pose"]
Mode = Literal["filter", "exact"]
Orientation = Literal["triplet", "quaternion"]
FilterHold = Literal["zero", "first"]
# ``(tip, xd_r, xdd_r) -> (xd_r, xdd_r)``: a change of the task references before the joint mapping.
TaskConstraint = Callable[[TipState, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


class CartesianReference(Block):
    """Joint reference velocity and acceleration from a Cartesian goal (section 3), at 200 Hz.

    Parameters
    ----------
    robot
        Plant name or robot-file path (kinematics, tool frame, joint limits).
    chain
        Instead of a robot file, a :class:`~controllers.dynamics.kinematics.Chain`
        (from Python; no joint limits then).
    task
        ``"position"`` (3-D tip position) or ``"pose"`` (position and
        orientation: ``x_d`` carries the rotation row by row after the position).
    lambda_
        Lambda of eq. 19 (1/s): one value, or one per task coordinate. With ``task = "pose"``
        the orientation error takes one gain, the mean of the orientation coordinates' values.
    filter_lambda
        The filter constant lambda of eqs. 29 and 22 (1/s).
    null_space_gain
        lambda of eq. 27 (1/s); 0 gives the mere pseudo-inverse.
    null_space_centre
        ``q_c`` of ``f = 1/2 |q - q_c|^2`` (the paper: 0).
    gradient
        Instead of f, a ``"module:function"`` giving ``grad f(q)``.
    mode
        ``"filter"`` (eq. 29 by eq. 32, default) or ``"exact"`` (eqs. 25-26).
    orientation
        ``"triplet"`` (eq. 28) or ``"quaternion"``.
    singular_threshold, max_damping
        sigma_0 and mu_max of the damped inverse.
    cartesian_kd
        If given (one value or one per task coordinate), ``tau_cart = -J^T K_D
        (xd - xd_r)``, the optional Cartesian P.D. torque; else zero.
    stop_at_joint_limits
        Stop the run with a message naming the joint when q leaves the
        robot file's limits.
    filter_hold
        How eqs. 29 and 22 are integrated between firings (exactly, for the
        forcing's shape): ``"zero"`` holds the forcing; ``"first"`` carries it
        at the rate of its last two values, second order in the step.
    """

    plant_data = ("robot",)  # see Block.plant_data
    output_cache = ("_firing",)  # this firing's results, committed by update (cosim.contract)

    feedthrough = True

    def __init__(
        self,
        name: str,
        *,
        robot: str = "wam4",
        chain: Chain | None = None,
        task: Task = "position",
        lambda_: float | Sequence[float] = 20.0,
        filter_lambda: float = 50.0,
        null_space_gain: float = 5.0,
        null_space_centre: Sequence[float] | None = None,
        gradient: str | None = None,
        mode: Mode = "filter",
        orientation: Orientation = "triplet",
        singular_threshold: float = 0.02,
        max_damping: float = 0.05,
        cartesian_kd: float | Sequence[float] | None = None,
        stop_at_joint_limits: bool = True,
        filter_hold: FilterHold = "zero",
        **kw,
    ):
        super().__init__(name, **kw)
        robot_model = None if chain is not None else find_robot(robot)
        self.chain: Chain = chain if chain is not None else chain_of(robot_model)
        n = self.chain.tree.n
        choice(task, Task, f"{name}.task")
        choice(mode, Mode, f"{name}.mode")
        choice(orientation, Orientation, f"{name}.orientation")
        choice(filter_hold, FilterHold, f"{name}.filter_hold")
        self.filter_hold = filter_hold
        m = 3 if task == "position" else 6
        if m > n:
            raise InputError(f"{name}: a {task} task needs {m} joints, robot '{robot}' has {n}")
        self.task, self.mode, self.orientation, self.m = task, mode, orientation, m
        self.lam = vector_of(lambda_, m, f"{name}.lambda_")
        if np.any(self.lam <= 0) or filter_lambda <= 0 or null_space_gain < 0:
            raise InputError(f"{name}: lambda_ and filter_lambda must be > 0, null_space_gain >= 0")
        self.filter_lambda, self.null_gain = float(filter_lambda), float(null_space_gain)
        self.centre = vector_of(0.0 if null_space_centre is None else null_space_centre, n, f"{name}.null_space_centre")
        self.gradient = _load_gradient(gradient, name) if gradient else None
        if singular_threshold <= 0 or max_damping < 0:
            raise InputError(f"{name}: singular_threshold must be > 0 and max_damping >= 0")
        self.threshold, self.mu_max = float(singular_threshold), float(max_damping)
        self.kd_cart = None if cartesian_kd is None else vector_of(cartesian_kd, m, f"{name}.cartesian_kd")
        self.limits = None
        if stop_at_joint_limits and robot_model is not None:
            self.limits = (
                np.array([link.q_min for link in robot_model.links]),
                np.array([link.q_max for link in robot_model.links]),
            )
        size_x = 3 if task == "position" else 12
        self.inputs = (
            Port("q", n, "rad"),
            Port("qd", n, "rad/s"),
            Port("x_d", size_x, "m"),
            Port("xd_d", m, "m/s"),
            Port("xdd_d", m, "m/s2"),
        )
        self.outputs = (
            Port("qd_r", n, "rad/s"),
            Port("qdd_r", n, "rad/s2"),
            Port("x", 3, "m", description="tool position"),
            Port("x_err", 3, "m", description="x - x_d"),
            Port("orientation_err", 3, "", description="eq. 28 or quaternion error (pose task)"),
            Port("q_d", n, "rad", description="the desired joint trajectory of eq. 22"),
            Port("sigma_min", 1, "m", description="smallest singular value of the task Jacobian"),
            Port("tau_cart", n, "N.m", description="-J^T K_D (xd - xd_r), if cartesian_kd"),
            Port("t_r", 1, "s", description="time the references were computed"),
        )

    def reset(self, ctx: RunContext) -> None:
        self.dt = ctx.dt
        self.qd_r = None  # the filter's state, set from eq. 25 on the first firing
        self.q_d = None
        self._previous_forcing = None
        self._previous_qd_forcing = None
        self._firing: CartesianFiring | None = None

    def _psi(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 27: ``Psi = -lambda grad f`` and its rate (grad f = q - q_c by default)."""
        if self.gradient is None:
            return -self.null_gain * (q - self.centre), -self.null_gain * qd
        g = np.asarray(self.gradient(q), dtype=float)
        h = 1e-6  # a user gradient's rate by a central difference along qd
        rate = (np.asarray(self.gradient(q + h * qd)) - np.asarray(self.gradient(q - h * qd))) / (2 * h)
        return -self.null_gain * g, -self.null_gain * rate

    def task_references(self, tip, u: Signals) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Task-space ``xd_r``, ``xdd_r`` (eqs. 19, 28) and the orientation error."""
        x_d = u.x_d
        xd = tip.velocity[: self.m] if self.task == "position" else tip.velocity
        xd_r, xdd_r = position_reference(x_d[:3], u.xd_d[:3], u.xdd_d[:3], tip.position, xd[:3], self.lam[:3])
        if self.task == "position":
            return xd_r, xdd_r, np.zeros(3)
        R_d = x_d[3:12].reshape(3, 3)
        w_r, wd_r = orientation_reference(
            tip.rotation, R_d, tip.velocity[3:], u.xd_d[3:], u.xdd_d[3:], float(np.mean(self.lam[3:])), self.orientation
        )
        error = (
            triplet_error(tip.rotation, R_d)
            if self.orientation == "triplet"
            else quaternion_of(R_d @ tip.rotation.T)[1:]
        )
        return np.concatenate([xd_r, w_r]), np.concatenate([xdd_r, wd_r]), error

    def firing(self, t: float, u: Signals, constrain: TaskConstraint | None = None) -> CartesianFiring:
        """Everything one firing computes, from the inputs and the state, changing neither.

        ``constrain(tip, xd_r, xdd_r)`` may change the task references before
        they are mapped to the joints (the impedance block's eq. 38).
        """
        q, qd = u.q, u.qd
        self._check_limits(t, q)
        tip = tip_state(self.chain, q, qd)
        J, Jdot = tip.jacobian[: self.m], tip.jacobian_rate[: self.m]
        if self.task == "pose":
            J, Jdot = tip.jacobian, tip.jacobian_rate
        xd_r, xdd_r, orientation_error = self.task_references(tip, u)
        if constrain is not None:
            xd_r, xdd_r = constrain(tip, xd_r, xdd_r)
        psi, psi_dot = self._psi(q, qd)
        R, Q = row_qr(J)
        sigma, mu2 = damping(R, self.threshold, self.mu_max)
        filtered = not (self.mode == "exact" and mu2 == 0.0)
        forcing = None
        if not filtered:
            qd_r, qdd_r = exact_reference(J, Jdot, xd_r, xdd_r, psi, psi_dot)
            state = qd_r
        else:  # eq. 29 (also the exact mode's fallback while damped)
            state = self.qd_r
            if state is None:  # start the filter on eq. 25: no transient of its own
                state = pinv_apply(R, Q, xd_r, mu2) + psi - pinv_apply(R, Q, J @ psi, mu2)
            forcing = filter_input(R, Q, Jdot, state, xd_r, xdd_r, psi, psi_dot, self.filter_lambda, mu2)
            qd_r, qdd_r = state, forcing - self.filter_lambda * state
        q_d = q.copy() if self.q_d is None else self.q_d
        return CartesianFiring(
            tip, J, R, Q, xd_r, orientation_error, sigma, qd_r, qdd_r, filtered, state, forcing, q_d, q.copy()
        )

    def write_outputs(self, t: float, firing: CartesianFiring, u: Signals, y: Signals) -> None:
        """The block's outputs from a firing's results."""
        f = firing
        y.qd_r[:], y.qdd_r[:] = f.qd_r, f.qdd_r
        y.x[:] = f.tip.position
        y.x_err[:] = f.tip.position - u.x_d[:3]
        y.orientation_err[:] = f.orientation_error
        y.q_d[:] = f.q_d
        y.sigma_min[:] = f.sigma
        y.tau_cart[:] = 0.0 if self.kd_cart is None else -f.J.T @ (self.kd_cart * (f.J @ u.qd - f.xd_r))
        y.t_r[:] = t

    def output(self, t: float, u: Signals, y: Signals) -> None:
        self._firing = self.firing(t, u)
        self.write_outputs(t, self._firing, u, y)

    def commit(self, firing: CartesianFiring) -> None:
        """The state after a firing: eq. 29's filter and eq. 22's desired joint path over the step."""
        f, lam = firing, self.filter_lambda
        if f.filtered:  # eq. 29 over the step, the forcing held or carried at its last rate
            ramp = self.filter_hold == "first" and self._previous_forcing is not None
            rate = (f.forcing - self._previous_forcing) / self.dt if ramp else 0.0
            self.qd_r = decay_step(f.filter_state, f.forcing, lam, self.dt, rate)
            self._previous_forcing = f.forcing.copy()
        else:
            self.qd_r = f.filter_state  # the exact reference, where a later filtered firing starts
            self._previous_forcing = None
        forcing = self.qd_r + lam * f.q  # eq. 22
        ramp = self.filter_hold == "first" and self._previous_qd_forcing is not None
        rate = (forcing - self._previous_qd_forcing) / self.dt if ramp else 0.0
        self.q_d = decay_step(f.q_d, forcing, lam, self.dt, rate)
        self._previous_qd_forcing = forcing

    def update(self, t: float, u: Signals) -> None:
        self.commit(self._firing)

    def _check_limits(self, t: float, q: np.ndarray) -> None:
        if self.limits is None:
            return
        low, high = self.limits
        outside = np.flatnonzero((q < low) | (q > high))
        if outside.size:
            j = int(outside[0])
            raise RunError(
                f"{self.name}: joint {j + 1} at {q[j]:.4f} rad left its limits "
                f"[{low[j]:g}, {high[j]:g}] at t = {t:.4f} s; the Cartesian goal is not reachable "
                "from here (move it, or set stop_at_joint_limits = false)"
            )

    def metadata(self) -> dict:
        """Adds the inversion settings."""
        return {
            **super().metadata(),
            "task": self.task,
            "mode": self.mode,
            "filter_lambda": self.filter_lambda,
            "null_space_gain": self.null_gain,
            "orientation": self.orientation,
        }


def _load_gradient(spec: str, name: str) -> Callable[[np.ndarray], np.ndarray]:
    import importlib

    module, _, attr = spec.partition(":")
    try:
        fn = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as exc:
        raise InputError(f"{name}.gradient: cannot load {spec!r} ('module:function'): {exc}") from None
    if not callable(fn):
        raise InputError(f"{name}.gradient: {spec!r} is not callable")
    return fn


def min_jerk(tau: np.ndarray | float) -> tuple:
    """``s, ds, dds`` of the rest-to-rest quintic ``10 t^3 - 15 t^4 + 6 t^5`` on [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return (
        10 * tau**3 - 15 * tau**4 + 6 * tau**5,
        30 * tau**2 - 60 * tau**3 + 30 * tau**4,
        60 * tau - 180 * tau**2 + 120 * tau**3,
    )


def _ramp(u: float, blend: float, jerk_time: float, v: float) -> tuple[float, float, float]:
    """``s, ds, dds`` of a ramp from rest to speed v over ``blend`` seconds, u seconds in.

    The acceleration rises linearly to its plateau ``v / (blend - jerk_time)``
    over ``jerk_time``, holds, and falls back to zero over ``jerk_time`` (an
    S-curve; ``jerk_time = 0`` is a constant acceleration). The profile is
    symmetric about ``blend / 2``, so the ramp covers ``v blend / 2`` whatever
    ``jerk_time`` is.
    """
    a = v / (blend - jerk_time)
    if jerk_time > 0.0 and u < jerk_time:
        jerk = a / jerk_time
        return jerk * u**3 / 6.0, 0.5 * jerk * u * u, jerk * u
    if u <= blend - jerk_time:
        w = u - jerk_time
        return a * jerk_time**2 / 6.0 + 0.5 * a * jerk_time * w + 0.5 * a * w * w, a * (0.5 * jerk_time + w), a
    w, jerk = blend - u, a / jerk_time
    return 0.5 * v * blend - v * w + jerk * w**3 / 6.0, v - 0.5 * jerk * w * w, jerk * w


def trapezoid(
    t: float, T: float, blend: float, jerk_time: float = 0.0, brake: float | None = None
) -> tuple[float, float, float]:
    """``s, ds/dt, d2s/dt2`` of a rest-to-rest trapezoidal profile from 0 to 1 over T (s).

    Accelerate for ``blend`` seconds, cruise, decelerate for ``brake``
    seconds (``blend`` if not given): the cruise speed is
    ``1 / (T - (blend + brake) / 2)``. With ``jerk_time``, the acceleration's
    steps are ramps of that length (jerk-limited corners), so a load held by
    a stiff, lightly damped contact is not rung by them.
    """
    brake = blend if brake is None else brake
    v, t = 1.0 / (T - 0.5 * (blend + brake)), min(max(t, 0.0), T)
    if t < blend:
        return _ramp(t, blend, jerk_time, v)
    if t <= T - brake:
        return 0.5 * v * blend + v * (t - blend), v, 0.0
    s, ds, dds = _ramp(T - t, brake, jerk_time, v)
    return 1.0 - s, ds, -dds


def _blend_pair(blend: float | Sequence[float], times: np.ndarray, name: str) -> tuple[float, float]:
    """``(accelerate, brake)`` times of a trapezoidal segment, checked to fit the shortest segment."""
    pair = np.atleast_1d(np.asarray(blend, dtype=float))
    if pair.shape not in ((1,), (2,)):
        raise InputError(f"{name}.blend: one time or [accelerate, brake], got {blend!r}")
    accelerate, brake = float(pair[0]), float(pair[-1])
    if min(accelerate, brake) <= 0 or accelerate + brake > times.min() + 1e-12:
        raise InputError(f"{name}.blend must be > 0, the two ramps together at most the shortest segment")
    return accelerate, brake


class CartesianSquare(Block):
    """Figure 6's trajectory: a square in a vertical plane, side after side, rest to rest at each corner.

    Each side is a minimum-jerk (quintic) segment of ``side_time``, so
    velocity and acceleration are continuous and zero at the corners. The
    tool first moves from where the arm starts (its position at ``q0``) to the
    first corner over ``approach`` seconds, then runs ``laps`` laps and holds.

    Parameters
    ----------
    robot, q0
        The arm and the plant's initial joint angles (for the start point).
    centre
        The square's centre (m, base frame).
    side, side_time
        Side length (m) and time per side (s).
    horizontal, vertical
        The square's axes in the base frame (the corners go +horizontal,
        +vertical, -horizontal, -vertical from the first one, at centre -
        side/2 (horizontal + vertical)).
    """

    plant_data = ("robot",)  # see Block.plant_data

    def __init__(
        self,
        name: str,
        *,
        robot: str = "wam4",
        q0: Sequence[float] | None = None,
        centre: Sequence[float] = (0.6, 0.0, 0.0),
        side: float = 1.0,
        side_time: float = 0.4,
        horizontal: Sequence[float] = (0.0, 1.0, 0.0),
        vertical: Sequence[float] = (0.0, 0.0, 1.0),
        approach: float = 1.0,
        laps: int = 10,
        **kw,
    ):
        super().__init__(name, **kw)
        chain = chain_of(find_robot(robot))
        n = chain.tree.n
        if side <= 0 or side_time <= 0 or approach <= 0 or laps < 1:
            raise InputError(f"{name}: side, side_time and approach must be > 0 and laps >= 1")
        h, v = vector_of(horizontal, 3, f"{name}.horizontal"), vector_of(vertical, 3, f"{name}.vertical")
        if abs(h @ v) > 1e-9 * np.linalg.norm(h) * np.linalg.norm(v) or not (h.any() and v.any()):
            raise InputError(f"{name}: horizontal and vertical must be non-zero and perpendicular")
        h, v = h / np.linalg.norm(h), v / np.linalg.norm(v)
        c = vector_of(centre, 3, f"{name}.centre")
        corner0 = c - 0.5 * side * (h + v)
        self.corners = np.array([corner0, corner0 + side * h, corner0 + side * (h + v), corner0 + side * v])
        q_start = np.zeros(n) if q0 is None else vector_of(q0, n, f"{name}.q0")
        self.start = tip_pose(chain, q_start)[0]
        self.side_time, self.approach, self.laps = float(side_time), float(approach), int(laps)
        self.outputs = (
            Port("x_d", 3, "m"),
            Port("xd_d", 3, "m/s"),
            Port("xdd_d", 3, "m/s2"),
            Port("lap", 1, "", description="lap number (0 during the approach)"),
        )

    @property
    def lap_time(self) -> float:
        """Time of one lap (s)."""
        return 4 * self.side_time

    def output(self, t: float, u: Signals, y: Signals) -> None:
        if t < self.approach:
            a, b, duration, tau, lap = self.start, self.corners[0], self.approach, t / self.approach, 0
        else:
            k = int((t - self.approach) // self.side_time)
            if k >= 4 * self.laps:
                a = b = self.corners[0]
                duration, tau, lap = self.side_time, 1.0, self.laps
            else:
                a, b = self.corners[k % 4], self.corners[(k + 1) % 4]
                duration, tau = self.side_time, (t - self.approach - k * self.side_time) / self.side_time
                lap = k // 4 + 1
        s, ds, dds = min_jerk(tau)
        y.x_d[:] = a + s * (b - a)
        y.xd_d[:] = ds / duration * (b - a)
        y.xdd_d[:] = dds / duration**2 * (b - a)
        y.lap[:] = lap


class TipPosition(Block):
    """The tool position from joint angles (forward kinematics), and its error from a desired position.

    For metrics and plots at a higher rate than the 200 Hz reference:
    ``x_err = x - x_d`` (the paper's x~).
    """

    plant_data = ("robot",)  # see Block.plant_data

    feedthrough = True

    def __init__(self, name: str, *, robot: str = "wam4", **kw):
        super().__init__(name, **kw)
        self.chain = chain_of(find_robot(robot))
        n = self.chain.tree.n
        self.inputs = (Port("q", n, "rad"), Port("x_d", 3, "m"))
        self.outputs = (Port("x", 3, "m"), Port("x_err", 3, "m", description="x - x_d"))

    def output(self, t: float, u: Signals, y: Signals) -> None:
        y.x[:] = tip_pose(self.chain, u.q)[0]
        np.subtract(y.x, u.x_d, out=y.x_err)


class CartesianWaypoints(Block):
    """A tool path through waypoints, rest to rest at each, minimum-jerk segments.

    The path starts where the arm's tool is at ``q0`` and holds the last
    point at the end.

    Parameters
    ----------
    robot, q0
        The arm and the plant's initial joint angles (for the start point).
    points
        Waypoints (m, base frame), one per segment.
    durations
        Time of each segment (s).
    blend
        If set (s), segments are trapezoidal: constant acceleration for this
        long, cruise, constant deceleration (a pushed box slides off a
        minimum-jerk stop faster than friction brakes it); else minimum jerk.
        A pair ``[accelerate, brake]`` gives the two ramps their own times.
    jerk_time
        With ``blend``: the acceleration's rise and fall time (s, at most half
        of ``blend``): each step of acceleration becomes a linear ramp. A
        pushed box rests on a contact that rings at about 10 Hz with 8 %
        damping: a step of acceleration lets it overshoot and part.
    """

    plant_data = ("robot",)  # see Block.plant_data

    def __init__(
        self,
        name: str,
        *,
        robot: str = "wam4",
        q0: Sequence[float] | None = None,
        points: Sequence[Sequence[float]] = (),
        durations: Sequence[float] = (),
        blend: float | Sequence[float] | None = None,
        jerk_time: float = 0.0,
        **kw,
    ):
        super().__init__(name, **kw)
        chain = chain_of(find_robot(robot))
        n = chain.tree.n
        pts = np.asarray(points, dtype=float)
        times = np.asarray(durations, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
            raise InputError(f"{name}.points must be a non-empty list of [x, y, z] points")
        if times.shape != (len(pts),) or np.any(times <= 0):
            raise InputError(f"{name}.durations must give one positive time per point ({len(pts)})")
        self.blend = None if blend is None else _blend_pair(blend, times, name)
        if jerk_time and (self.blend is None or not 0 < jerk_time <= 0.5 * min(self.blend)):
            raise InputError(f"{name}.jerk_time needs blend and must be > 0 and at most half of it")
        self.jerk_time = float(jerk_time)
        start = tip_pose(chain, np.zeros(n) if q0 is None else vector_of(q0, n, f"{name}.q0"))[0]
        self.points = np.vstack([start, pts])
        self.durations = times
        self.starts = np.concatenate([[0.0], np.cumsum(times)])
        self.outputs = (
            Port("x_d", 3, "m"),
            Port("xd_d", 3, "m/s"),
            Port("xdd_d", 3, "m/s2"),
            Port("segment", 1, "", description="index of the segment being run (1-based; 0 at the end)"),
        )

    def output(self, t: float, u: Signals, y: Signals) -> None:
        k = int(np.searchsorted(self.starts, t, side="right")) - 1
        if k >= len(self.durations):
            y.x_d[:], y.xd_d[:], y.xdd_d[:], y.segment[:] = self.points[-1], 0.0, 0.0, 0.0
            return
        a, b, T = self.points[k], self.points[k + 1], self.durations[k]
        if self.blend is None:
            s, ds, dds = min_jerk((t - self.starts[k]) / T)
            ds, dds = ds / T, dds / T**2
        else:
            s, ds, dds = trapezoid(t - self.starts[k], T, self.blend[0], self.jerk_time, self.blend[1])
        y.x_d[:] = a + s * (b - a)
        y.xd_d[:] = ds * (b - a)
        y.xdd_d[:] = dds * (b - a)
        y.segment[:] = k + 1
