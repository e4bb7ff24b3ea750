"""The adaptive controller as blocks, at the paper's rates (section 4).

- :class:`JointReference` (2 kHz): the reference velocity and acceleration
  and the sliding variable, eqs. 2-3: ``qd_r = qd_d - Lambda q~``,
  ``qdd_r = qdd_d - Lambda (qd - qd_d)``, ``s = qd - qd_r``. A Cartesian
  reference (eqs. 19-32) can take its place.
- :class:`AdaptiveFeedforward` (200 Hz): the Table-1 recursion gives the
  feedforward ``Y a_hat`` and the adaptation rate ``-P Y^T s`` (eq. 7) in one
  O(n) pass; ``a_hat`` is integrated with second-order Adams-Bashforth, as on
  the real arm. ``a_hat(0) = 0`` by default. P follows eq. 40 along the
  desired trajectory. Only the base parameters (section 2.3,
  ``controllers.dynamics.parameters``) are adapted by default: the others are held at
  zero, their content carried by the base parameters they group into. A dead
  zone on s and parameter bounds, against drift, are available and off by
  default.
- :class:`SlidingPD` (2 kHz): ``tau = Y a_hat - K_D s`` (eq. 6), the P.D. part
  at the I/O rate on the held feedforward.

With ``adapt = false`` and ``a_hat = 0`` the three blocks are exactly the
P.D. ``Kp = K_D Lambda``, ``Kd = K_D``: the paper's two controllers "start
identical".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cached_property
from typing import Literal

import numpy as np

from cosim.block import Block, Port, RunContext, Signals
from cosim.errors import InputError
from cosim.fused import Kernel, call_detached, kernel_ints, memory_of, offset_in_memory

from ..dynamics.gains import AdaptationGains, BaseGains, eq40_gains
from ..dynamics.parameters import BaseParameters, checked_base
from ..dynamics.physical import MirrorMap
from ..dynamics.robot_files import find_robot, robot_file
from ..dynamics.slotine_li import ParameterLayout, SlotineLi, regressor, true_parameters
from ..dynamics.tree import TreeModel, from_robot
from ._checks import choice, vector_of
from .kernels import NativeKernels, native


def robot_friction(robot_model) -> np.ndarray | None:
    """(n, 3) true friction [Ds+, Ds-, Dv] from the robot file's [friction], if any."""
    table = robot_model.data.get("friction")
    if not table:
        return None
    return np.column_stack([table["coulomb_positive"], table["coulomb_negative"], table["viscous"]])


class JointReference(NativeKernels, Block):
    """Eqs. 2-3: reference velocity, reference acceleration and sliding variable.

    With an anti-alias filter (``anti_alias`` > 0 or ``anti_alias_average``
    > 0) it also gives what the 200 Hz adaptation loop should sample: the
    same quantities with the measured velocity error ``qd - qd_d`` low-passed
    (LP, run at this block's rate): ``qd_f = qd_d + LP(qd - qd_d)``,
    ``qdd_r_f = qdd_d - Lambda LP(qd - qd_d)`` and ``s_f = LP(qd - qd_d) +
    Lambda (q - q_d)``. The known desired motion passes exactly; what the
    filter removes is the part of the measurement a 200 Hz sampler would
    alias: quantization noise of the differentiated resolvers and the P.D.
    loop's own lightly damped modes (../shared/control-notes.md). Filtering
    ``s`` itself would put the filter's lag on the desired motion too. LP is
    ``anti_alias_order`` first-order stages at ``anti_alias`` rad/s, after the
    mean of the last ``anti_alias_average`` samples: averaging over one
    period of the sampler that follows (10 samples at 2 kHz for 200 Hz) puts
    zeros at its rate and every multiple of it, so nothing near them
    aliases to low frequency.

    Parameters
    ----------
    n
        Number of joints.
    lambda_
        Diagonal of Lambda (1/s), one per joint or one for all.
    anti_alias
        Corner (rad/s) of the first-order stages; 0: none.
    anti_alias_order
        Number of first-order stages (1 or 2).
    anti_alias_average
        Number of this block's samples averaged (a moving mean); 0 or 1: none.
    """

    # this firing's filter values, committed by update, in the kernel's floats; the signal memory
    output_cache = ("_next_stages", "_latest", "_floats", "_memory")

    def __init__(
        self,
        name: str,
        *,
        n: int = 4,
        lambda_: float | Sequence[float] = 50.0,
        anti_alias: float = 0.0,
        anti_alias_order: int = 1,
        anti_alias_average: int = 0,
        **kw,
    ):
        super().__init__(name, **kw)
        self.lam = vector_of(lambda_, n, f"{name}.lambda_")
        if np.any(self.lam <= 0):
            raise InputError(f"{name}.lambda_ must be positive")
        if not anti_alias >= 0:
            raise InputError(f"{name}.anti_alias must be >= 0 (rad/s; 0: off), got {anti_alias!r}")
        if anti_alias_order not in (1, 2):
            raise InputError(f"{name}.anti_alias_order must be 1 or 2, got {anti_alias_order!r}")
        if not (isinstance(anti_alias_average, int) and anti_alias_average >= 0):
            raise InputError(
                f"{name}.anti_alias_average must be a whole number of samples >= 0, got {anti_alias_average!r}"
            )
        self.anti_alias, self.order = float(anti_alias), int(anti_alias_order) if anti_alias > 0 else 0
        self.window = max(int(anti_alias_average), 1)
        self.filtered = self.anti_alias > 0 or self.window > 1
        self.inputs = (
            Port("q", n, "rad"),
            Port("qd", n, "rad/s"),
            Port("q_d", n, "rad"),
            Port("qd_d", n, "rad/s"),
            Port("qdd_d", n, "rad/s2"),
        )
        outputs = (
            Port("qd_r", n, "rad/s"),
            Port("qdd_r", n, "rad/s2"),
            Port("s", n, "rad/s"),
            Port("e", n, "rad", description="q_d - q"),
        )
        if self.filtered:
            outputs += (
                Port("qd_f", n, "rad/s", description="qd_d + LP(qd - qd_d)"),
                Port("qdd_r_f", n, "rad/s2", description="qdd_d - Lambda LP(qd - qd_d)"),
                Port("s_f", n, "rad/s", description="LP(qd - qd_d) + Lambda (q - q_d)"),
            )
        self.outputs = outputs
        self.n = n
        self._decay = 1.0
        self._u = self._y = None
        order, window = self.order, self.window
        # The kernel's floats (controllers.blocks.native): the decay, the window's slot, Lambda, the low
        # pass's committed stages, what output computes for update to commit, the last samples (for the
        # mean), this sample, and 3 n unused values (the filtered outputs' places when off).
        self._floats = floats = np.zeros(2 + n + 2 * order * n + window * n + 4 * n)
        views, a = [], 2 + n
        for rows in (order, order, window, 1):
            views.append(floats[a : a + rows * n].reshape(rows, n))
            a += rows * n
        floats[0], floats[2 : 2 + n] = self._decay, self.lam
        self._slot = floats[1:2]
        self._stages, self._next_stages, self._history, latest = views
        self._latest = latest[0]

    def bind(self, u: Signals, y: Signals) -> None:
        self._memory, self._u, self._y = memory_of(y), u, y
        memory, floats, n, order, window = self._memory, self._floats, self.n, self.order, self.window
        names = ["q", "qd", "q_d", "qd_d", "qdd_d"]
        ports = [offset_in_memory(u[p], memory) for p in names]
        ports += [offset_in_memory(y[p], memory) for p in ("e", "qd_r", "qdd_r", "s")]
        ports += [offset_in_memory(y[p], memory) if self.filtered else -1 for p in ("qd_f", "qdd_r_f", "s_f")]
        self._ints = kernel_ints(memory, floats, n, order, window, int(self.filtered), *ports)

    def reset(self, ctx: RunContext) -> None:
        self._decay = float(np.exp(-self.anti_alias * ctx.dt))
        self._floats[:2] = self._decay, 0.0
        self._floats[2 + self.n :] = 0.0
        native()  # compiled before the first firing

    def output(self, t: float, u: Signals, y: Signals) -> None:
        if y is not self._y:  # called outside its diagram
            return call_detached(self.output, self, t, u, y)
        native().reference_output(t, self._memory, self._floats, self._ints)

    def update(self, t: float, u: Signals) -> None:
        if u is not self._u:
            return call_detached(self.update, self, t, u)
        native().reference_update(t, self._memory, self._floats, self._ints)  # the stages, the window

    def kernel(self) -> Kernel:
        """The compiled output and update for the fused master (:mod:`cosim.fused`)."""
        module = native()
        return Kernel(module.reference_output_c.address, module.reference_update_c.address, self._floats, self._ints)

    def metadata(self) -> dict:
        """Adds Lambda: the storage audit forms the true s = (qd - qd_d) + Lambda (q - q_d) with it."""
        return {**super().metadata(), "lambda": self.lam.tolist()}


def sinusoid_gains(model: TreeModel, trajectory: Mapping, gamma: float, friction_eps: float, where: str) -> np.ndarray:
    """Eq. 40 along one cycle of ``centre + amplitude sin(2 pi t / cycle)`` per joint (200 samples).

    Raises
    ------
    InputError
        Naming ``where`` for a key other than centre, amplitude and cycle.
    """
    unknown = set(trajectory) - {"centre", "amplitude", "cycle"}
    if unknown:
        raise InputError(f"{where}: unknown keys {sorted(unknown)} (expected centre, amplitude, cycle)")
    n = model.n
    centre = vector_of(trajectory.get("centre", 0.0), n, "gain_trajectory.centre")
    amplitude = vector_of(trajectory.get("amplitude", np.pi / 4), n, "gain_trajectory.amplitude")
    omega = 2 * np.pi / float(trajectory.get("cycle", 1.0))
    times = np.linspace(0.0, 2 * np.pi / omega, 200, endpoint=False)
    return eq40_gains(
        model,
        lambda t: centre + amplitude * np.sin(omega * t),
        lambda t: amplitude * omega * np.cos(omega * t),
        lambda t: -amplitude * omega**2 * np.sin(omega * t),
        times,
        gamma,
        friction_eps=friction_eps,
    )


# What blocks derive from a robot model, per model: find_robot shares one model per version of a
# robot file, so a study's cases and a sweep worker's runs compute the base set (verified on 42
# regressors) and eq. 40's gains (200 regressors) once, not the 0.1 s of each adaptive block's set-up.
_DERIVED: dict[int, tuple[object, dict]] = {}


def _derived_from(robot_model) -> dict:
    """The memo of what is derived from this robot model (a new file version: a new model, a new memo)."""
    entry = _DERIVED.get(id(robot_model))
    if entry is None or entry[0] is not robot_model:  # an id can be reused once a model is gone
        entry = _DERIVED[id(robot_model)] = (robot_model, {})
    return entry[1]


def _base_set(derived: dict, model: TreeModel) -> BaseParameters:
    """The robot's base set, verified by its torques (the rules', else QR's on geometry the rules
    misread), kept in the robot model's memo ``derived`` (:func:`_derived_from`) and shared
    read-only between blocks."""
    if "base" not in derived:
        base = checked_base(model)[0]
        base.independent.setflags(write=False)
        base.mapping.setflags(write=False)
        derived["base"] = base
    return derived["base"]


Implementation = Literal["compiled", "numpy"]
RegressorOn = Literal["actual", "desired"]
Projection = Literal["none", "nonnegative"]
Initial = Literal["zero", "robot_file"]
Parametrization = Literal["base", "full"]


def _implementation(name: Implementation) -> type:
    """The recursion's class: the compiled one is imported (with numba) only when a run needs it."""
    if name == "numpy":
        return SlotineLi
    from ..dynamics.compiled import CompiledSlotineLi

    return CompiledSlotineLi


class AdaptiveFeedforward(Block):
    """Feedforward ``Y a_hat`` and adaptation (eq. 7) by the Table-1 recursion.

    Parameters
    ----------
    robot
        Plant name or robot-file path: the kinematics, the transmission and the
        rotors come from it; its inertial parameters are never used.
    adapt
        Integrate eq. 7 (false: ``a_hat`` stays at its initial value).
    gamma
        Overall adaptation gain of eq. 40.
    gain_trajectory
        ``{centre, amplitude, cycle}`` of the sinusoid along which eq. 40 is
        integrated (one cycle).
    friction_eps
        Smoothing velocity (rad/s) of sgn(qd_r) in the friction terms; the
        paper notes smoothing "may still be desirable to avoid abrupt
        switchings of the torque command".
    dead_zone
        A soft threshold (rad/s) on each component of the ``s`` the adaptation
        law sees: ``sign(s_i) max(|s_i| - dead_zone, 0)``. Adaptation stops while
        every ``|s_i|`` is below it, and larger components are shrunk by it (no
        jump at the threshold). The torque's ``-K_D s`` (``SlidingPD``) is not affected.
    projection
        ``"none"`` (the paper's law) or ``"nonnegative"``: the friction
        coefficients and the rotor inertias that are parameters of their own
        (not grouped into a base combination) are kept >= 0, as physics has
        them, by clipping after each step. Their gains form a diagonal block
        of P (no base combination shares them), so the clip is the projection
        in eq. 5's metric and cannot raise V's parameter term. It removes the
        drift of opposite-signed Coulomb estimates (a near-constant torque
        offset traded against the gravity parameters) that measured as the
        long-run burst of Figure 5.
    physically_consistent
        Keep every body's estimate realisable (positive-definite
        pseudo-inertia) and the rotor and friction estimates positive, by the
        mirror descent of :mod:`controllers.dynamics.physical`: the integrator
        integrates ``theta = int -Y^T s dt`` and ``a_hat`` is the point where
        the barrier potential's gradient is theta (the paper's ``a_hat = P
        theta`` away from the boundary). Needs ``parametrization = "full"``
        (consistency is a property of each body's 10 parameters, not of their
        base combinations) and starts from psi's minimiser, a small feasible
        body per link, since ``a_hat = 0`` is on the boundary.
    barrier
        The barrier's weight mu (J) with ``physically_consistent``.
    initial
        ``"zero"`` (the paper: no parameter knowledge) or ``"robot_file"``: the robot
        file's parameters, for tests and audits only.
    initial_friction
        With ``initial = "robot_file"``: ``"robot_file"`` or ``"zero"`` friction
        estimates (for a plant run without friction).
    freeze_when_saturated
        Adds an input ``saturated`` (wire it to ``SlidingPD.saturated``): while
        any joint's torque is clipped, the estimates are held. Adapting on a
        torque the arm never received winds the estimates up.
    parametrization
        ``"base"`` (default): adapt the base parameters only, in their places
        of the full layout (``a_hat`` keeps the full layout; the other entries
        stay zero); ``"full"``: every parameter the trajectory excites.
    base_gains
        The base parameters' gains from eq. 40 (see
        :meth:`controllers.dynamics.gains.AdaptationGains.of`): ``"projected"``
        (default), ``"diagonal"`` or ``"eq40"``.
    implementation
        ``"compiled"`` (default): the numba pass of :mod:`controllers.dynamics.compiled`;
        ``"numpy"``: the readable reference of :mod:`controllers.dynamics.slotine_li`.
        Both give the same numbers.
    regressor_on
        ``"actual"`` (default, the paper's): ``Y(q, qd, qd_r, qdd_r)``.
        ``"desired"``: ``Y(q_d, qd_d, qd_d, qdd_d)`` (Sadegh and Horowitz's
        desired compensation), with inputs ``q_d, qd_d, qdd_d``: the
        feedforward then holds no measured velocity (eq. 2's ``-Lambda H qd~``
        and the Coriolis terms on ``qd``); the rate is ``-P Y_d^T s``, the
        regressor formed analytically (O(n^2)) at the adaptation rate.
    """

    plant_data = ("robot",)  # see Block.plant_data
    # This firing's adaptation rate, which update integrates, and its s through the dead zone: per
    # firing, not state (cosim.contract).
    output_cache = ("rate", "_zoned")

    feedthrough = True

    def __init__(
        self,
        name: str,
        *,
        robot: str = "wam4",
        adapt: bool = True,
        gamma: float = 1.0,
        gain_trajectory: dict | None = None,
        friction_eps: float = 0.05,
        dead_zone: float = 0.0,
        initial: Initial = "zero",
        parametrization: Parametrization = "base",
        base_gains: BaseGains = "projected",
        freeze_when_saturated: bool = False,
        initial_friction: Literal["robot_file", "zero"] = "robot_file",
        implementation: Implementation = "compiled",
        regressor_on: RegressorOn = "actual",
        projection: Projection = "none",
        physically_consistent: bool = False,
        barrier: float = 1e-3,
        **kw,
    ):
        super().__init__(name, **kw)
        choice(implementation, Implementation, f"{name}.implementation")
        self.regressor_on = choice(regressor_on, RegressorOn, f"{name}.regressor_on")
        choice(projection, Projection, f"{name}.projection")
        choice(initial, Initial, f"{name}.initial")
        choice(parametrization, Parametrization, f"{name}.parametrization")
        choice(base_gains, BaseGains, f"{name}.base_gains")
        choice(initial_friction, Literal["robot_file", "zero"], f"{name}.initial_friction")
        robot_model = find_robot(robot)
        self.robot = robot  # as given: the storage audit loads the same model from the log's metadata
        model = from_robot(robot_model)
        self.parametrization = parametrization
        derived = _derived_from(robot_model)
        self.base: BaseParameters | None = _base_set(derived, model) if parametrization == "base" else None
        self.initial = None
        if initial == "robot_file":
            friction = robot_friction(robot_model) if initial_friction == "robot_file" else None
            self.initial = true_parameters(model, friction)
            if self.base is not None:  # the same torques, from the base parameters alone
                self.initial = self.base.place(self.base.reduce(self.initial))
        self.model = model
        self.implementation, self.friction_eps = implementation, float(friction_eps)
        self.layout = ParameterLayout(model.n, len(model.rotor_inertia))
        n, p = model.n, self.layout.size
        self.adapt = bool(adapt)
        self.dead_zone = float(dead_zone)
        if gamma < 0 or self.dead_zone < 0:
            raise InputError(f"{name}: gamma and dead_zone must be >= 0")
        P_full = np.zeros(p)
        if adapt:
            key = ("eq40", repr(sorted((gain_trajectory or {}).items())), float(gamma), float(friction_eps))
            if key not in derived:
                gains = sinusoid_gains(model, gain_trajectory or {}, gamma, friction_eps, f"{name}.gain_trajectory")
                gains.setflags(write=False)
                derived[key] = gains
            P_full = derived[key]
        self.gains = AdaptationGains.of(P_full, self.base, base_gains)
        self.nonnegative = self._nonnegative_indices() if projection == "nonnegative" else None
        self.mirror = None
        if physically_consistent:
            self.mirror = self._mirror(name, parametrization, initial, projection, regressor_on, barrier)
        self.inputs = (
            Port("q", n, "rad"),
            Port("qd", n, "rad/s"),
            Port("qd_r", n, "rad/s"),
            Port("qdd_r", n, "rad/s2"),
            Port("s", n, "rad/s"),
        )
        if regressor_on == "desired":
            self.inputs += (Port("q_d", n, "rad"), Port("qd_d", n, "rad/s"), Port("qdd_d", n, "rad/s2"))
        self.freeze_when_saturated = bool(freeze_when_saturated)
        if self.freeze_when_saturated:
            self.inputs += (Port("saturated", n, "", description="SlidingPD.saturated", feedthrough=False),)
        self.frozen_steps = 0
        self.outputs = (Port("tau_ff", n, "N.m"), Port("a_hat", p, "", description="parameter estimates"))

    def _mirror(
        self, name: str, parametrization: str, initial: str, projection: str, regressor_on: str, barrier: float
    ) -> MirrorMap:
        """The mirror map of ``physically_consistent``, after checking the settings it needs."""
        if parametrization != "full":
            raise InputError(
                f"{name}.physically_consistent needs parametrization = 'full': consistency is a "
                "property of each body's 10 parameters, not of their base combinations"
            )
        if initial != "zero" or projection != "none" or regressor_on != "actual":
            raise InputError(
                f"{name}.physically_consistent keeps the estimates consistent itself: it takes "
                "initial = 'zero', projection = 'none' and regressor_on = 'actual'"
            )
        if not barrier > 0:
            raise InputError(f"{name}.barrier must be > 0 (J), got {barrier!r}")
        return MirrorMap(self.gains.P, self.model.n, len(self.model.rotor_inertia), barrier)

    def _nonnegative_indices(self) -> np.ndarray:
        """Friction coefficients and rotor inertias, where each is a parameter of its own."""
        n = self.model.n
        own = np.arange(10 * n, self.layout.size)  # rotors, then friction
        if self.base is None:
            return own
        mapping, independent = self.base.mapping, list(self.base.independent)
        alone = [i for i in own if i in independent and np.count_nonzero(mapping[independent.index(i)]) == 1]
        return np.array(alone, dtype=int)

    @property
    def adapted_count(self) -> int:
        """How many parameters have a non-zero adaptation gain."""
        return int(np.count_nonzero(self.gains.P))

    @classmethod
    def warm(cls) -> None:
        """Loads the compiled recursion and the integration's kernels (numba's cache), ahead of a
        sweep's runs: a pass on a 2-link tree and a step on two parameters load their machine code
        for the argument types every run uses (a first call does); and derives the shipped robots'
        base sets (14 ms for the WAM), which a run of a robot file unchanged since then reuses."""
        from cosim.fmubuild import shipped_plants

        from ..dynamics.tree import random_tree

        _implementation("compiled")(random_tree(2, np.random.default_rng(0), rotors=1))
        kernels, two = native(), np.zeros(2)
        kernels.dead_zone(two, 0.0, two.copy())
        kernels.adams_bashforth(two, two.copy(), two.copy(), 0.0, True, np.zeros(0, dtype=np.int64))
        for robot in sorted(shipped_plants().glob("*/robot.toml")):  # their base sets, which a first run derives
            robot_model = find_robot(robot.parent.name)
            _base_set(_derived_from(robot_model), from_robot(robot_model))

    @cached_property
    def controller(self):
        """The recursion of Table 1 (compiled, or numpy's), built when a run first needs it."""
        return _implementation(self.implementation)(self.model, friction_eps=self.friction_eps)

    def reset(self, ctx: RunContext) -> None:
        _ = self.controller  # built before the first firing: output leaves the block as it was
        # With the compiled recursion the dead zone and the integration step are compiled too (the
        # same operations as the numpy form below them, so the same bits); the readable reference
        # (implementation = "numpy") keeps numpy's.
        self._native = native() if self.implementation == "compiled" else None
        self._zoned = np.zeros(self.model.n)
        self._clipped = np.zeros(0, dtype=np.int64) if self.nonnegative is None else self.nonnegative
        self.dt = ctx.dt
        size = self.layout.size
        self.a_hat = np.zeros(size) if self.initial is None else self.initial.copy()
        if self.mirror is not None:  # the integrator integrates theta; a_hat follows from it
            self.theta = np.zeros(size)
            self.a_hat = self.mirror.estimates(self.theta)
            self._all = np.ones(size)
        self.previous_rate = None
        self.rate = np.zeros_like(self.a_hat)
        self.frozen_steps = 0

    def output(self, t: float, u: Signals, y: Signals) -> None:
        s = u.s
        if self.dead_zone > 0 and self._native is not None:
            self._native.dead_zone(s, self.dead_zone, self._zoned)
            s = self._zoned
        elif self.dead_zone > 0:
            s = np.sign(s) * np.maximum(np.abs(s) - self.dead_zone, 0.0)
        if self.regressor_on == "desired":  # Y(q_d, qd_d, qd_d, qdd_d) formed, then the gains
            Y = regressor(self.model, u.q_d, u.qd_d, u.qd_d, u.qdd_d, self.friction_eps)
            tau = Y @ self.a_hat
            self.gains.rate_of_unit(-(Y.T @ s), self.rate)
        elif self.mirror is not None:  # the unit-gain rate -Y^T s, the rate of theta
            tau, rate = self.controller.tick(u.q, u.qd, u.qd_r, u.qdd_r, s, self.a_hat, self._all)
            self.rate[:] = rate
        else:  # the recursion weighs -Y^T s by the gains (or by 1, the matrix applied after)
            tau, rate = self.controller.tick(u.q, u.qd, u.qd_r, u.qdd_r, s, self.a_hat, self.gains.weights)
            self.gains.rate(rate, self.rate)
        y.tau_ff[:] = tau
        y.a_hat[:] = self.a_hat

    def update(self, t: float, u: Signals) -> None:
        if not self.adapt:
            return
        if self.freeze_when_saturated and np.any(u.saturated):
            self.frozen_steps += 1
            self.previous_rate = None  # restart Adams-Bashforth with Euler afterwards
            return
        if self._native is not None and self.mirror is None:
            first = self.previous_rate is None
            if first:
                self.previous_rate = np.empty_like(self.rate)
            self._native.adams_bashforth(self.a_hat, self.rate, self.previous_rate, self.dt, first, self._clipped)
            return
        integrated = self.a_hat if self.mirror is None else self.theta
        if self.previous_rate is None:  # first step: Euler
            integrated += self.dt * self.rate
            self.previous_rate = self.rate.copy()
        else:  # second-order Adams-Bashforth
            integrated += self.dt * (1.5 * self.rate - 0.5 * self.previous_rate)
            self.previous_rate[:] = self.rate
        if self.mirror is not None:
            self.a_hat[:] = self.mirror.estimates(self.theta)
        if self.nonnegative is not None:
            self.a_hat[self.nonnegative] = np.maximum(self.a_hat[self.nonnegative], 0.0)

    def finish(self) -> None:
        """Logs how often saturation held the estimates."""
        if self.frozen_steps:
            import logging

            logging.getLogger(__name__).info(
                "%s: estimates held on %d saturated adaptation steps", self.name, self.frozen_steps
            )

    def metadata(self) -> dict:
        """Adds the parameter names, the gains, how many are adapted and the base set's grouping."""
        meta = {
            **super().metadata(),
            "parameters": self.layout.names(),
            "adapted": self.adapted_count,
            "P": self.gains.P.tolist(),
            "friction_eps": self.friction_eps,
            "parametrization": self.parametrization,
            "physically_consistent": self.mirror is not None,
            "robot": str(self.robot),
            "robot_file": str(robot_file(self.robot)),
        }
        if self.mirror is not None:
            meta["barrier"] = self.mirror.mu
        if self.base is not None:
            meta["base_parameters"] = dict(self.base.expressions())
        if self.gains.matrix is not None:
            meta["P_matrix"] = self.gains.matrix.tolist()
            meta["base_indices"] = self.gains.indices.tolist()
        return meta


class SlidingVariable(Block):
    """``s = qd - qd_r`` at the I/O rate from a reference computed at a lower rate (eq. 3).

    With ``extrapolate``, the reference ``qd_r`` held since ``t_r`` is carried
    forward by its own derivative, ``qd_r + qdd_r (t - t_r)``, so the P.D.
        torque has no staircase at the reference rate. Off by default (held, as
    on the paper's I/O processor): measured on the Figure 6 study, it lowered
    the P.D.'s error by a quarter but doubled the adaptive controller's.
    """

    feedthrough = True

    def __init__(self, name: str, *, n: int = 4, extrapolate: bool = False, **kw):
        super().__init__(name, **kw)
        self.extrapolate = bool(extrapolate)
        self.inputs = (
            Port("qd", n, "rad/s"),
            Port("qd_r", n, "rad/s"),
            Port("qdd_r", n, "rad/s2"),
            Port("t_r", 1, "s", description="when qd_r and qdd_r were computed"),
        )
        self.outputs = (Port("s", n, "rad/s"),)

    def output(self, t: float, u: Signals, y: Signals) -> None:
        np.subtract(u.qd, u.qd_r, out=y.s)
        if self.extrapolate:
            y.s -= u.qdd_r * (t - u.t_r[0])


class SlidingPD(NativeKernels, Block):
    """``tau = tau_ff - K_D s`` (eq. 6), saturated per joint if a limit is given."""

    output_cache = ("_memory",)  # the signal memory its outputs are written into, not state

    def __init__(self, name: str, *, kd: Sequence[float], torque_limit: Sequence[float] | None = None, **kw):
        super().__init__(name, **kw)
        self.kd = np.asarray(kd, dtype=float)
        n = self.kd.size
        if np.any(self.kd < 0):
            raise InputError(f"{name}.kd must be non-negative")
        if torque_limit is not None and np.size(torque_limit) not in (1, n):
            raise InputError(
                f"{name}: kd has {n} values and torque_limit {np.size(torque_limit)}; give one of each per joint"
            )
        self.limit = None if torque_limit is None else vector_of(torque_limit, n, f"{name}.torque_limit")
        self.inputs = (Port("s", n, "rad/s"), Port("tau_ff", n, "N.m"))
        self.outputs = (
            Port("tau", n, "N.m", role="effort"),
            Port("saturated", n, "", description="1 where the limit clipped the torque, else 0"),
        )
        self.n = n
        limit = np.zeros(n) if self.limit is None else self.limit
        self._floats = np.concatenate([self.kd, limit])  # the kernel's floats (controllers.blocks.native)
        self._y = None

    def bind(self, u: Signals, y: Signals) -> None:
        self._memory, self._y = memory_of(y), y
        memory = self._memory
        ports = [offset_in_memory(view, memory) for view in (u.s, u.tau_ff, y.tau, y.saturated)]
        self._ints = kernel_ints(memory, self._floats, self.n, int(self.limit is not None), *ports)

    def reset(self, ctx: RunContext) -> None:
        native()  # compiled before the first firing

    def metadata(self) -> dict:
        """Adds K_D and the torque limit: the storage audit reads the gain the loop ran with from here."""
        return {
            **super().metadata(),
            "kd": self.kd.tolist(),
            "torque_limit": None if self.limit is None else self.limit.tolist(),
        }

    def output(self, t: float, u: Signals, y: Signals) -> None:
        if y is not self._y:  # called outside its diagram
            return call_detached(self.output, self, t, u, y)
        native().sliding_pd_output(t, self._memory, self._floats, self._ints)

    def kernel(self) -> Kernel:
        """The compiled output for the fused master (:mod:`cosim.fused`)."""
        return Kernel(output=native().sliding_pd_output_c.address, floats=self._floats, ints=self._ints)
