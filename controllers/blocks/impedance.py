"""Adaptive impedance control in contact (section 3.3, eqs. 38-39), from joint positions and velocities only.

Along the surface normal n the Cartesian reference velocity is set to zero
(eq. 38), and the joint references' component along n as well (J qd_r has
none): the tool is not asked to track where the surface stops it, and the
adaptive controller's ``-K_D s`` damps motion along n. A spring
``F = -K ((x - x_0) . n) n`` (eq. 39), and optionally a damper ``-B (xd . n) n``,
presses the tool towards ``x_0`` (the desired path, placed inside the
surface): the contact force settles near ``K`` times the depth of ``x_0``
below the surface. Its joint torque ``tau_imp = J^T F`` is added to the
controller's. No force is measured.

Contact friction can be adapted like joint friction (``adapt_contact_friction``).

The normal is given a priori (``normal = [nx, ny, nz]``) or estimated on
line from the tracking error and the velocity. Eq. 38 applies only in
contact (in free space the tool tracks x_d in full): with a known normal,
once the tracking error along it exceeds ``contact_threshold`` (the surface
holds the tool off x_d), until it falls below half of it. Estimated (``normal = "estimated"``): sliding on the
surface, the tool's velocity lies along it, so the part of the error
``x - x_d`` across the velocity is what the surface keeps the tool from
removing; once it exceeds ``contact_threshold`` the tool is taken to be in
contact, its direction (low-pass filtered) is n, and eq. 38 applies until
that part falls below half the threshold.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cosim.block import Block, Port, RunContext, Signals
from cosim.errors import InputError

from .cartesian import CartesianFiring, CartesianReference, pinv_apply


@dataclass(frozen=True)
class ImpedanceFiring:
    """One firing's results: the Cartesian reference's, the contact and normal it found (committed by
    ``update``) and the contact-friction regressor the adaptation uses."""

    cartesian: CartesianFiring
    contact: bool
    n_hat: np.ndarray | None
    friction_regressor: np.ndarray


class ImpedanceReference(Block):
    """A :class:`~controllers.blocks.cartesian.CartesianReference` with eqs. 38-39 along a surface normal.

    The Cartesian reference is a part of this block (``self.reference``), not
    its base: this block changes its task references through the reference's
    ``constrain`` hook and works with the factors its firing returns.

    Parameters
    ----------
    normal
        ``"estimated"`` or a fixed normal ``[nx, ny, nz]`` (pointing out of the surface).
    stiffness
        K of eq. 39 (N/m).
    damping
        B, an optional damper along n (N.s/m); the adaptive controller damps too.
    contact_threshold
        The tracking error (m) that signals contact: along the known normal, or (estimated
        normal) across the tool's measured velocity; contact ends below half of it.
    normal_bandwidth
        Low pass of the normal estimate (1/s).
    min_speed
        Below this tool speed (m/s) the normal is the error's direction itself.
    adapt_contact_friction, friction_gain, friction_velocity
        Adaptive compensation of contact friction "in the same manner as for
        joint friction": a coefficient mu_hat times the force eq. 39 presses
        with, along the tangential reference velocity (sign smoothed over
        ``friction_velocity``, m/s), adapted by ``mu_hat' = -P y^T s`` with
        ``P = friction_gain``; adds an input ``s``.
    **kw
        Everything :class:`~controllers.blocks.cartesian.CartesianReference` takes (position task only).
    """

    plant_data = ("robot",)  # see Block.plant_data
    composes = CartesianReference  # its parameters come through **kw (the runner checks them)
    output_cache = ("_firing",)  # this firing's results, committed by update (cosim.contract)
    feedthrough = True

    def __init__(
        self,
        name: str,
        *,
        normal: str | Sequence[float] = "estimated",
        stiffness: float = 400.0,
        damping: float = 0.0,
        contact_threshold: float = 0.005,
        normal_bandwidth: float = 20.0,
        min_speed: float = 0.05,
        adapt_contact_friction: bool = False,
        friction_gain: float = 1.0,
        friction_velocity: float = 0.02,
        period: int = 1,
        offset: int = 0,
        **kw,
    ):
        super().__init__(name, period=period, offset=offset)
        self.reference = CartesianReference(name, period=period, offset=offset, **kw)
        if self.reference.task != "position":
            raise InputError(f"{name}: impedance control takes a position task")
        if isinstance(normal, str):
            if normal != "estimated":
                raise InputError(f"{name}.normal must be 'estimated' or a vector [nx, ny, nz], got {normal!r}")
            self.fixed_normal = None
        else:
            n = np.asarray(normal, dtype=float)
            if n.shape != (3,) or not np.linalg.norm(n) > 0:
                raise InputError(f"{name}.normal must be 'estimated' or a non-zero vector of 3 numbers")
            self.fixed_normal = n / np.linalg.norm(n)
        if stiffness < 0 or damping < 0 or contact_threshold <= 0 or normal_bandwidth <= 0:
            raise InputError(f"{name}: stiffness and damping must be >= 0, contact_threshold and normal_bandwidth > 0")
        self.stiffness, self.damper = float(stiffness), float(damping)
        self.threshold_contact, self.normal_bandwidth = float(contact_threshold), float(normal_bandwidth)
        self.min_speed = float(min_speed)
        if friction_gain < 0 or friction_velocity <= 0:
            raise InputError(f"{name}: friction_gain must be >= 0 and friction_velocity > 0")
        self.adapt_friction = bool(adapt_contact_friction)
        self.friction_gain, self.friction_velocity = float(friction_gain), float(friction_velocity)
        n_joints = self.chain.tree.n
        self.inputs = self.reference.inputs
        self.outputs = self.reference.outputs + (
            Port("tau_imp", n_joints, "N.m", description="J^T F of eq. 39"),
            Port("normal", 3, "1", description="the surface normal used (zero when free)"),
            Port("in_contact", 1, "1", description="1 while eq. 38 applies"),
            Port(
                "spring_force", 1, "N", description="K ((x - x_0) . n): how hard eq. 39 presses the tool on the surface"
            ),
            Port("tangential_err", 3, "m", description="(1 - n n^T) (x - x_d)"),
            Port("mu_hat", 1, "1", description="adapted contact friction coefficient"),
        )
        if self.adapt_friction:  # s is read by update only: wiring it back closes no loop
            self.inputs += (
                Port(
                    "s",
                    n_joints,
                    "rad/s",
                    description="sliding variable, for the friction adaptation",
                    feedthrough=False,
                ),
            )

    @property
    def chain(self):
        """The arm's kinematic chain (the Cartesian reference's)."""
        return self.reference.chain

    def reset(self, ctx: RunContext) -> None:
        self.reference.reset(ctx)
        self.dt = ctx.dt
        self.n_hat = None if self.fixed_normal is None else self.fixed_normal.copy()
        self.contact = False
        self.mu_hat = 0.0
        self._firing: ImpedanceFiring | None = None

    def _estimated_contact(self, error: np.ndarray, velocity: np.ndarray) -> tuple[bool, np.ndarray | None]:
        """The contact and the normal after this firing, from the error across the tool's velocity.

        Sliding on the surface the tool moves along it, so the part of the
        error across its velocity is along the normal: its size says contact,
        its direction the normal. At first contact (or nearly at rest) the
        error's own direction starts the estimate; below ``min_speed`` an
        estimate is held rather than updated.
        """
        speed = np.linalg.norm(velocity)
        moving = speed > self.min_speed
        across = error - (error @ velocity) / speed**2 * velocity if moving else error.copy()
        size = np.linalg.norm(across)
        if self.contact and size < 0.5 * self.threshold_contact:
            return False, None
        if size > self.threshold_contact:
            direction = across / size
            if self.n_hat is None:
                return True, direction
            if moving:  # low pass, renormalised
                w = 1.0 - np.exp(-self.normal_bandwidth * self.dt)
                n_hat = (1.0 - w) * self.n_hat + w * direction
                return True, n_hat / np.linalg.norm(n_hat)
            return True, self.n_hat
        return self.contact, self.n_hat

    def _contact_after(self, error: np.ndarray, velocity: np.ndarray) -> tuple[bool, np.ndarray | None]:
        """The contact and the normal after this firing (the state is committed by update)."""
        if self.fixed_normal is None:
            return self._estimated_contact(error, velocity)
        along = error @ self.fixed_normal  # the surface holds the tool off x_d along the known normal
        return bool(along > (0.5 if self.contact else 1.0) * self.threshold_contact), self.n_hat

    def output(self, t: float, u: Signals, y: Signals) -> None:
        found: dict = {}

        def eq38(tip, xd_r: np.ndarray, xdd_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """Eq. 38: the task references' components along n set to zero while in contact."""
            contact, n = self._contact_after(tip.position - u.x_d[:3], tip.velocity[:3])
            found.update(contact=contact, n_hat=n)
            if contact:
                xd_r = xd_r - (xd_r @ n) * n
                xdd_r = xdd_r - (xdd_r @ n) * n
            return xd_r, xdd_r

        cartesian = self.reference.firing(t, u, eq38)
        self.reference.write_outputs(t, cartesian, u, y)
        regressor = self._impedance_outputs(cartesian, found["contact"], found["n_hat"], u, y)
        self._firing = ImpedanceFiring(cartesian, found["contact"], found["n_hat"], regressor)

    def _impedance_outputs(
        self, firing: CartesianFiring, contact: bool, n: np.ndarray | None, u: Signals, y: Signals
    ) -> np.ndarray:
        """Eq. 39's spring (and damper) along n, as joint torques; returns the friction regressor."""
        tip, J = firing.tip, firing.J
        error = tip.position - u.x_d[:3]
        if not contact:
            y.tau_imp[:], y.normal[:], y.in_contact[:], y.spring_force[:] = 0.0, 0.0, 0.0, 0.0
            y.tangential_err[:] = error
            y.mu_hat[:] = self.mu_hat
            return np.zeros(self.chain.tree.n)
        # Eq. 38 on the joint references too: eq. 29's filter follows xd_r only
        # after its transient and between samples, and a residual along n
        # would ask for motion the surface blocks.
        along = pinv_apply(firing.R, firing.Q, n)  # J+ n, from the firing's factors of J
        y.qd_r[:] -= along * (n @ (J @ y.qd_r))
        y.qdd_r[:] -= along * (n @ (J @ y.qdd_r + tip.jacobian_rate[:3] @ y.qd_r))
        depth = error @ n  # (x - x_0) . n, x_0 = x_d
        force = -(self.stiffness * depth + self.damper * (tip.velocity[:3] @ n)) * n
        pressing = max(self.stiffness * depth, 0.0)
        # Contact friction opposes the sliding; its compensation pushes along the
        # tangential reference velocity with mu_hat times the force eq. 39 presses
        # with (a smoothed sign, as for joint friction).
        xd_r = u.xd_d[:3] - self.reference.lam[:3] * error
        along = xd_r - (xd_r @ n) * n
        speed = np.linalg.norm(along)
        direction = along / speed * np.tanh(speed / self.friction_velocity) if speed > 0 else np.zeros(3)
        regressor = J.T @ (pressing * direction)
        y.tau_imp[:] = J.T @ force + self.mu_hat * regressor
        y.normal[:], y.in_contact[:], y.spring_force[:] = n, 1.0, self.stiffness * depth
        y.tangential_err[:] = error - depth * n
        y.mu_hat[:] = self.mu_hat
        return regressor

    def update(self, t: float, u: Signals) -> None:
        firing = self._firing
        self.reference.commit(firing.cartesian)
        self.contact, self.n_hat = firing.contact, firing.n_hat
        if self.adapt_friction:  # like joint friction (eq. 7): mu_hat' = -P y^T s
            self.mu_hat -= self.dt * self.friction_gain * (firing.friction_regressor @ u.s)

    def metadata(self) -> dict:
        """The Cartesian reference's settings and the impedance's."""
        return {
            **self.reference.metadata(),
            "type": type(self).__name__,
            "stiffness": self.stiffness,
            "damping": self.damper,
            "normal": "estimated" if self.fixed_normal is None else self.fixed_normal.tolist(),
        }
