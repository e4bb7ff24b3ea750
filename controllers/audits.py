"""The adaptive controller's storage function as an audit (registered under
``adaptive_cosim.audits`` as ``SlotineLiStorage``): V of eq. 5 along the
run, and the balance that says why it moves.

From the log alone, with the true s of the motion, ``s = (qd - qd_d) +
Lambda (q - q_d)`` (the plant's ground-truth q, qd, qdd, the trajectory and
the reference's Lambda), ``V = 1/2 s^T H(q) s + 1/2 a~^T P^-1 a~`` (eq. 5;
true parameters from the robot file, friction as the plant was set, reduced
to the base parameters when the controller adapted those; H with rotors).
Its change is the sum of these powers (J/s), each integrated along the run:

- ``kd``: ``-s^T K_D s``, the P.D.'s dissipation (eq. 34);
- ``friction``: ``-s^T (F(qd) - F(qd_r))``, the model's friction at the
  motion against at the reference (eq. 4's friction terms; <= 0 but for
  the smoothing);
- ``plant``: ``s^T (tau_J - tau_cmd)``, what the plant did with the joint
  torque commanded: ``tau_J`` is the torque the rigid model needs for the
  motion the plant made (inverse dynamics of q, qd, qdd), so this holds the
  current loop, ripple, saturation, cables and the plant's friction beyond
  the model. When the plant's applied motor torques are logged
  (``plant.tau_m``) it is split in two: ``actuator``, those torques
  referred to the joints against the command (saturation, current loop,
  ripple), and ``transmission``, the model's torque for the motion against
  them (cables, the rotors behind them, friction beyond the model);
- ``measurement``: ``s^T (tau_seen - (Y a_hat - K_D s))``, eq. 6 at the
  signals the loop read (the adaptive block's and the P.D.'s inputs, found
  from the wiring the log records) against eq. 6 at the true ones: the
  resolvers, the filters, the motor-side angles a cable stretches away from;
- ``controller``: ``s^T (tau_cmd - tau_seen)``, how the command departs from
  eq. 6 at those signals: the 200 Hz feedforward's hold, torque limits (and
  any active term);
- ``adaptation``: ``Delta 1/2 a~^T P^-1 a~ + int s^T Y a~``, how the
  estimates depart from eq. 35 (zero for eq. 7 at the true s: dead zone,
  projection, the filtered, sampled s and the integrator).

``V(t) - V(0)`` is their sum: the kinetic part's balance is an identity of
the model (``d/dt 1/2 s^T H s = s^T (H s' + C s)``), so its residual is the
integration's error, the first check (``tolerance`` of the energies'
scale). ``rise_tolerance`` (the proof's claim for the ideal loop: V never
rises by more than that fraction of V(0)) and ``balance_tolerance`` (the
adaptation term against the parameter energy's change) are further checks
when given. The detail gives each term's integral over the run and over
V's largest rise: what made V rise.

A log of ``physically_consistent`` adaptation is refused: that law's storage
holds the Bregman divergence of its barrier potential in place of eq. 5's
parameter term (controllers.dynamics.physical).

The robot, the adaptation gains, Lambda and K_D are read from the blocks'
metadata in the log: what the loop ran with. The audit's keys are checked on
the built diagram before the run (``check_slotine_li_storage``, which cosim
calls as the audit's ``check``). The balance is taken over every logged row,
so it wants the log at the P.D.'s rate.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.audits import Check, Verdict, worst_drawdown
from cosim.errors import StudyError, closest
from cosim.recorder import Log

from .blocks.adaptive import robot_friction
from .dynamics.parameters import checked_base
from .dynamics.robot_files import find_robot
from .dynamics.slotine_li import true_parameters
from .dynamics.tree import from_robot

if TYPE_CHECKING:  # imported where used: the compiled recursion brings numba
    from .dynamics.compiled import CompiledSlotineLi

# Facts the blocks record and the audit reads from there, never from a copy in the study.
_FROM_BLOCKS = {"kd": "the K_D block's recorded 'kd' (key pd)", "robot": "the adaptive block's recorded robot"}


@dataclass(frozen=True)
class SlotineLiStorageOptions:
    """The audit's keys (beside ``kind`` and ``type``) and their defaults.

    The block keys name the blocks whose signals and metadata the audit
    reads; ``tolerance`` bounds the balance's residual relative to the
    energies' scale; ``rise_tolerance`` (off by default) bounds V's largest
    rise relative to V(0); ``balance_tolerance`` (off by default) bounds the
    adaptation's departure from eq. 35 relative to the parameter energy's
    largest change.
    """

    adaptive: str = "adaptive"
    reference: str = "reference"
    plant: str = "plant"
    pd: str = "pd"
    trajectory: str = "trajectory"
    tolerance: float = 1e-2
    rise_tolerance: float | None = None
    balance_tolerance: float | None = None

    @classmethod
    def of(cls, name: str, spec: Mapping[str, Any]) -> SlotineLiStorageOptions:
        """The options of the audit's table ``spec``.

        Raises
        ------
        StudyError
            Naming ``audits.NAME.key``: an unknown key (``kd`` and ``robot``
            are read from the blocks, not copied into the audit) or a value
            of the wrong type.
        """
        known = {f.name: f for f in fields(cls)}
        options = {}
        for key, value in spec.items():
            if key in ("kind", "type"):
                continue
            if key in _FROM_BLOCKS:
                raise StudyError(
                    f"audits.{name}.{key}: not an audit key: the audit reads {_FROM_BLOCKS[key]}; remove it"
                )
            if key not in known:
                raise StudyError(f"audits.{name}.{key}: unknown key" + closest(key, known))
            number = key in ("tolerance", "rise_tolerance", "balance_tolerance")
            if number != (isinstance(value, int | float) and not isinstance(value, bool)):
                raise StudyError(f"audits.{name}.{key}: expected {'a number' if number else 'a block name'}")
            options[key] = value
        return cls(**options)

    def signals(self) -> tuple[str, ...]:
        """The recorded signals the audit reads."""
        return (
            f"{self.adaptive}.a_hat",
            f"{self.pd}.tau",
            f"{self.plant}.q",
            f"{self.plant}.qd",
            f"{self.plant}.qdd",
            f"{self.trajectory}.q_d",
            f"{self.trajectory}.qd_d",
            f"{self.trajectory}.qdd_d",
        )


def _friction_from_plant(log: Log, plant: str, robot_model, n: int) -> np.ndarray:
    """[Ds+, Ds-, Dv] per joint as the plant FMU was set (robot-file values otherwise)."""
    settings = log.metadata.get("blocks", {}).get(plant, {}).get("settings", {})
    defaults = robot_friction(robot_model)
    out = np.zeros((n, 3)) if defaults is None else defaults.copy()
    for column, variable in enumerate(("coulomb_positive", "coulomb_negative", "joint_viscous")):
        for i in range(n):
            out[i, column] = settings.get(f"{variable}[{i + 1}]", out[i, column])
    return out


def _parameter_energy(meta: dict, P: np.ndarray):
    """``a~ -> 1/2 a~^T P^-1 a~`` for the controller's gains: diagonal, or a matrix over the base indices."""
    if "P_matrix" in meta:
        idx = np.array(meta["base_indices"])
        inverse = np.linalg.pinv(np.array(meta["P_matrix"]), hermitian=True)
        return lambda a_err: 0.5 * a_err[idx] @ inverse @ a_err[idx]
    adapted = P > 0
    return lambda a_err: 0.5 * np.sum(a_err[adapted] ** 2 / P[adapted])


def inertia_product(tree):
    """``(q, v, a) -> (H(q) + R) v``, the inertia (rotors included) times v, by one compiled pass.

    Table 1 with ``qd = qd_r = 0``, ``qdd_r = v`` and no gravity leaves only
    the inertial term ``Y(q, 0, 0, v) a = (H + R) v``, the friction terms
    vanishing with the reference velocity: no mass matrix is formed.
    """
    from .dynamics.compiled import CompiledSlotineLi

    pass_ = CompiledSlotineLi(replace(tree, gravity=np.zeros(3)))
    zero, no_gain = np.zeros(tree.n), np.zeros(pass_.layout.size)

    def product(q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        return pass_.tick(q, zero, zero, v, zero, a, no_gain)[0]

    return product


def check_slotine_li_storage(
    name: str, spec: Mapping[str, Any], blocks: dict[str, dict], recorded
) -> SlotineLiStorageOptions:
    """The audit's keys against the blocks' metadata and the recorded signals (before the run, and on a log);
    the options it found.

    Raises
    ------
    StudyError
        Naming the key: an unknown key (``kd`` and ``robot`` are read from the
        blocks, not copied into the audit), a block that is not there or left
        no gains, a physically consistent law, a signal not recorded.
    """
    options = SlotineLiStorageOptions.of(name, spec)
    for key in ("adaptive", "reference", "plant", "pd", "trajectory"):
        block = getattr(options, key)
        if block not in blocks:
            raise StudyError(f"audits.{name}.{key}: no block '{block}'" + closest(block, blocks))
    meta = blocks[options.adaptive]
    if "P" not in meta or "robot" not in meta:
        raise StudyError(f"audits.{name}.adaptive: block '{options.adaptive}' left no adaptation gains in the metadata")
    if meta.get("physically_consistent"):
        raise StudyError(
            f"audits.{name}: block '{options.adaptive}' adapted with physically_consistent = true, whose "
            "storage holds the Bregman divergence of its barrier potential, not eq. 5's "
            "1/2 a~^T P^-1 a~; this audit does not compute it"
        )
    if "kd" not in blocks[options.pd]:
        raise StudyError(f"audits.{name}.pd: block '{options.pd}' records no K_D ('kd'): name the sliding P.D. block")
    if "lambda" not in blocks[options.reference]:
        raise StudyError(
            f"audits.{name}.reference: block '{options.reference}' records no Lambda ('lambda'): name the joint "
            "reference block (a log older than the recorded Lambda: run the study again)"
        )
    for signal in options.signals():
        if signal not in recorded:
            raise StudyError(f"audits.{name}: signal '{signal}' is not recorded" + closest(signal, list(recorded)))
    return options


def slotine_li_storage(log: Log, name: str, spec: Mapping[str, Any]) -> Verdict:
    """The V audit of eq. 5 with the balances of eqs. 34 and 35.

    The robot, the adaptation gains and K_D are the ones the blocks recorded
    in the log's metadata: what the loop ran with, whatever ``--set`` or a
    sweep changed.
    """
    blocks = log.metadata.get("blocks", {})
    if "kd" in spec and "kd" not in blocks.get(spec.get("pd", "pd"), {}):
        raise StudyError(
            f"audits.{name}: this log is older than the blocks' recorded K_D (its audit carried a copy "
            "of kd); run the study again to audit it"
        )
    options = check_slotine_li_storage(name, spec, blocks, log.signals)
    meta = blocks[options.adaptive]
    robot_model = find_robot(meta.get("robot_file", meta["robot"]))
    tree = from_robot(robot_model)
    P = np.array(meta["P"])
    friction = _friction_from_plant(log, options.plant, robot_model, tree.n)
    a_true = true_parameters(tree, friction)
    if meta.get("parametrization", "full") == "base":  # the estimates' targets are the base parameters
        base = checked_base(tree)[0]  # the set the controller adapted (controllers.blocks.adaptive)
        a_true = base.place(base.reduce(a_true))
    kd = np.asarray(blocks[options.pd]["kd"], dtype=float)
    lam = np.asarray(blocks[options.reference]["lambda"], dtype=float)
    if kd.size != tree.n or lam.size != tree.n:
        raise StudyError(f"audits.{name}: K_D and Lambda need {tree.n} values each for this robot")
    j2mt = getattr(robot_model, "j2mt", None)
    terms = _storage_terms(log, options, tree, a_true, P, meta, kd, lam, None if j2mt is None else np.asarray(j2mt))
    return _storage_verdict(name, log.t, terms, options)


def _storage_terms(log: Log, options, tree, a_true, P, meta, kd, lam, j2mt) -> dict[str, np.ndarray]:
    """Per logged row: V's two parts, and each term of the balance integrated from the start (J).

    The torques held over each hold (the P.D.'s command, logged when it is
    set) are integrated as held, ``tau_k . (s_k + s_k+1) h / 2``; the model's
    torque for the motion made likewise when the plant applies the command at
    once (rigid, no current loop: its outputs at a sample are the left limits
    of a torque constant over the hold), trapezoidally when the plant's own
    dynamics make it continuous.

    The log is read part by part and each row reduced at once to the powers
    the balance integrates (one number per term and row, the products
    ``s_k . tau_k`` and the hold's cross products ``s_k+1 . tau_k`` or
    ``s_k . tau_k+1``), so memory grows by a few numbers per row, not by the
    rows of every signal.
    """
    from .dynamics.compiled import CompiledSlotineLi

    model = CompiledSlotineLi(tree, friction_eps=float(meta.get("friction_eps", 0.05)))
    inertia = inertia_product(tree)
    friction_only = np.where(_friction_entries(model), a_true, 0.0)
    zero, no_gain = np.zeros(tree.n), np.zeros(P.size)
    adapted, parameter_energy = P > 0, _parameter_energy(meta, P)

    def Y(qk, qdk, v, acc, a) -> np.ndarray:
        return model.tick(qk, qdk, v, acc, zero, a, no_gain)[0].copy()

    plant, trajectory = options.plant, options.trajectory
    motion = [f"{plant}.q", f"{plant}.qd", f"{plant}.qdd", f"{trajectory}.q_d", f"{trajectory}.qd_d"]
    motion += [f"{trajectory}.qdd_d", f"{options.adaptive}.a_hat", f"{options.pd}.tau"]
    applied = f"{plant}.tau_m" if f"{plant}.tau_m" in log and j2mt is not None else None
    seen_by = _law_inputs(log, options)
    at_once = _applies_at_once(log, plant)
    t, n = log.t, len(log)
    power = {name: np.zeros(n) for name in ("kinetic", "parameter", "kd", "friction", "law", "Ya_tilde")}
    # per torque x: s_k . x_k, and the hold's cross product with the neighbouring row
    torques = ["command", "joint"] + (["applied"] if applied else []) + (["seen"] if seen_by else [])
    for name in torques:
        power[name], power[name + "_cross"] = np.zeros(n), np.zeros(n)
    previous = None  # the last row's s and torques: a hold spans two parts at their boundary

    def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # row by row
        return np.einsum("ki,ki->k", a, b)

    for first, chunk in log.chunks([*motion, *([applied] if applied else []), *(seen_by or [])]):
        q, qd, qdd, q_d, qd_d, qdd_d, a_hat, tau_cmd = (chunk[name] for name in motion)
        rows = slice(first, first + len(q))
        e, ed = q - q_d, qd - qd_d
        s = ed + lam * e  # the true sliding variable
        qd_r, sigma = qd_d - lam * e, qdd_d - lam * ed  # and exactly its reference velocity's derivative
        tau_law, Ya_tilde, friction = np.empty_like(s), np.empty_like(s), np.empty_like(s)
        now = {"command": tau_cmd, "joint": np.empty_like(s)}
        if applied:  # the applied motor torques referred to the joints: tau = j2mt^-1 tau_m
            now["applied"] = np.linalg.solve(j2mt, chunk[applied].T).T
        if seen_by:
            q_in, qd_in, qd_r_in, qdd_r_in, s_in = (chunk[source] for source in seen_by)
            now["seen"] = np.empty_like(s)
        for j in range(len(q)):  # the recursion, row by row; everything else on the part at once
            tau_model = Y(q[j], qd[j], qd_r[j], sigma[j], a_true)  # Y(q, qd, qd_r, qd_r') a
            tau_law[j] = Y(q[j], qd[j], qd_r[j], sigma[j], a_hat[j]) - kd * s[j]  # eq. 6 at the true signals
            Ya_tilde[j] = tau_law[j] + kd * s[j] - tau_model
            now["joint"][j] = Y(q[j], qd[j], qd[j], qdd[j], a_true)  # the model's torque for the motion made
            friction[j] = Y(q[j], qd[j], qd[j], zero, friction_only) - Y(q[j], qd[j], qd_r[j], zero, friction_only)
            power["kinetic"][first + j] = 0.5 * s[j] @ inertia(q[j], s[j], a_true)
            power["parameter"][first + j] = parameter_energy(np.where(adapted, a_hat[j] - a_true, 0.0))
            if seen_by:  # eq. 6 at the signals the loop read
                now["seen"][j] = Y(q_in[j], qd_in[j], qd_r_in[j], qdd_r_in[j], a_hat[j]) - kd * s_in[j]

        power["kd"][rows] = -dot(s, kd * s)
        power["friction"][rows] = -dot(s, friction)
        power["law"][rows] = dot(s, tau_law)
        power["Ya_tilde"][rows] = dot(s, Ya_tilde)
        # the row before each row (the last part's last row, or the first row itself at the start)
        s_before = np.vstack([previous[0] if previous else s[:1], s[:-1]])
        for name, torque in now.items():
            before = np.vstack([previous[1][name] if previous else torque[:1], torque[:-1]])
            power[name][rows] = dot(s, torque)
            # the command is held from the row before; at once, the torque of the row after was held
            power[name + "_cross"][rows] = dot(s, before) if name == "command" else dot(s_before, torque)
        previous = (s[-1:], {name: torque[-1:] for name, torque in now.items()})
    h = np.diff(t)

    def smooth(p: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * h)])

    def held(name: str) -> np.ndarray:  # the torque held over each interval: 0.5 (s_k + s_k+1) . tau
        own = power[name][:-1] if name == "command" else power[name][1:]
        return np.concatenate([[0.0], np.cumsum(0.5 * (own + power[name + "_cross"][1:]) * h)])

    def delivered(name: str) -> np.ndarray:  # a torque the plant produces, by its nature
        return held(name) if at_once else smooth(power[name])

    if at_once and applied:
        # Only the applied torque is constant over a hold; what the model's torque for the motion
        # made has beyond it (the plant's friction beyond the model's) is continuous and goes
        # trapezoidally: integrated as held, it drifted by 1.1e-5 J/s on Figure 5's rigid plant.
        joint = held("applied") + smooth(power["joint"] - power["applied"])
    else:
        joint = delivered("joint")
    command = held("command")
    out = {
        "kinetic": power["kinetic"],
        "parameter": power["parameter"],
        "kd": smooth(power["kd"]),
        "friction": smooth(power["friction"]),
        "plant": joint - command,
        "controller": command - smooth(power["law"]),
        "Ya_tilde": smooth(power["Ya_tilde"]),
    }
    if applied:
        # the plant's part in two: the motor torques it applied (after saturation, current loop and
        # ripple) against the command; and the model's torque for the motion made against those
        # (cables, the rotors behind them, friction beyond the model)
        at_joints = delivered("applied")
        out |= {"actuator": at_joints - command, "transmission": joint - at_joints}
        del out["plant"]
    if seen_by:  # the controller's part split: what it saw, and what it did with it
        out["measurement"] = smooth(power["seen"]) - smooth(power["law"])
        out["controller"] = command - smooth(power["seen"])
    return out


def _law_inputs(log: Log, options) -> list[str] | None:
    """The signals the loop's eq. 6 read (the adaptive block's q, qd, qd_r, qdd_r and the P.D.'s s,
    found from the wiring the log records), or None without the wiring or those signals."""
    wires = log.metadata.get("wires", {})
    inputs = [f"{options.adaptive}.{p}" for p in ("q", "qd", "qd_r", "qdd_r")] + [f"{options.pd}.s"]
    sources = [wires.get(endpoint) for endpoint in inputs]
    if any(source is None or source not in log for source in sources):
        return None
    return sources


def _applies_at_once(log: Log, plant: str) -> bool:
    """Whether the plant applies the torque command at once (rigid, no current loop), as it was set."""
    settings = log.metadata.get("blocks", {}).get(plant, {}).get("settings", {})
    return settings.get("rigid", 0.0) == 1.0 and settings.get("current_loop_bandwidth", 1.0) == 0.0


def _friction_entries(model: CompiledSlotineLi) -> np.ndarray:
    """Which entries of the parameter vector are friction (``jointi.Ds_pos``, ``Ds_neg``, ``Dv``)."""
    return np.array([name.rsplit(".", 1)[-1] in ("Ds_pos", "Ds_neg", "Dv") for name in model.layout.names()])


def _storage_verdict(name: str, t: np.ndarray, terms: dict[str, np.ndarray], options) -> Verdict:
    """The balance's checks and the detail that explains V's course."""
    V = terms["kinetic"] + terms["parameter"]
    plant = ("actuator", "transmission") if "actuator" in terms else ("plant",)
    powers = ("kd", "friction", *plant, "controller") + (("measurement",) if "measurement" in terms else ())
    integral = {k: terms[k] for k in (*powers, "Ya_tilde")}
    adaptation = (terms["parameter"] - terms["parameter"][0]) + integral["Ya_tilde"]
    kinetic_change = terms["kinetic"] - terms["kinetic"][0]
    residual = kinetic_change - sum(integral[k] for k in (*powers, "Ya_tilde"))
    scale = max(V[0], *(float(np.max(np.abs(integral[k]))) for k in powers), float(np.max(np.abs(kinetic_change))))
    k = int(np.argmax(np.abs(residual)))
    checks = [Check("of the balance's energies", float(abs(residual[k])), float(options.tolerance), scale)]
    rise, window = worst_drawdown(t, -V)  # the largest rise of V is the largest fall of -V
    if options.rise_tolerance is not None:
        checks.append(Check("of V(0)", float(max(0.0, -rise)), float(options.rise_tolerance), float(max(V[0], 1e-12))))
    parameter_scale = max(float(np.max(np.abs(terms["parameter"] - terms["parameter"][0]))), 1e-12)
    if options.balance_tolerance is not None:
        value = float(np.max(np.abs(adaptation)))
        checks.append(
            Check("of the parameter energy's change (eq. 35)", value, float(options.balance_tolerance), parameter_scale)
        )
    lo, hi = (int(np.searchsorted(t, x)) for x in window)
    thin = max(1, len(t) // 400)
    detail = {
        "V0": float(V[0]),
        "V_end": float(V[-1]),
        "largest_rise_J": float(max(0.0, -rise)),
        "largest_rise_window": [float(window[0]), float(window[1])],
        "residual_J": float(residual[k]),
        "terms_J": {k: float(integral[k][-1]) for k in powers} | {"adaptation": float(adaptation[-1])},
        "terms_over_largest_rise_J": {k: float(integral[k][hi] - integral[k][lo]) for k in powers}
        | {"adaptation": float(adaptation[hi] - adaptation[lo])},
        # the balances of the ideal loop, for comparison: eq. 34 (V - V(0) = -int s^T K_D s) and eq. 35
        "eq34_residual_relative": float(np.max(np.abs(V - V[0] - integral["kd"])) / max(V[0], 1e-12)),
        "eq35_residual_relative": float(np.max(np.abs(adaptation)) / parameter_scale),
        "series": {"t": t[::thin].tolist(), "V": V[::thin].tolist()}
        | {k: integral[k][::thin].tolist() for k in powers}
        | {"adaptation": adaptation[::thin].tolist(), "residual": residual[::thin].tolist()},
    }
    # where the deciding value arose: V's largest rise when that check fails, else the residual's peak
    rise_failed = options.rise_tolerance is not None and not checks[1].passed
    where = (float(window[0]), float(window[1])) if rise_failed else (float(t[k]), float(t[k]))
    return Verdict(name, "storage", tuple(checks), where, detail=detail)


slotine_li_storage.check = check_slotine_li_storage  # what cosim runs on the built diagram, before the run
