"""The adaptive controller's storage function as an audit (registered under
``adaptive_cosim.audits`` as ``SlotineLiStorage``).

From the log alone: V of eq. 5, ``V = 1/2 s^T H(q) s + 1/2 a~^T P^-1 a~``,
with the true parameters from the robot file (friction as the plant was
set, from the log's metadata; reduced to the base parameters when the
controller adapted those) and H from the model (rotors included); its
change against ``-int s^T K_D s`` (eq. 34 without external input); and the
adaptation balance of eq. 35, ``int -s^T Y a~ dt = Delta 1/2 a~^T P^-1 a~``,
which checks the adaptation law and its integrator (Y a~ is evaluated by the
same recursion, with a~ in place of the estimates).

A log of ``physically_consistent`` adaptation is refused: that law's storage
holds the Bregman divergence of its barrier potential in place of eq. 5's
parameter term (controllers.dynamics.physical).

The robot, the adaptation gains and K_D are read from the blocks' metadata in
the log (the adaptive block's ``robot`` and ``P``, the sliding P.D.'s ``kd``,
block ``pd`` unless the audit names another): what the loop ran with. The
audit's keys are checked on the built diagram before the run
(``check_slotine_li_storage``, which cosim calls as the audit's ``check``).

The verdict passes when V never rises by more than ``tolerance`` times V(0)
over any window (the worst window is the largest rise). On a plant with
unmodeled dynamics V need not be monotone: the verdict then says how far.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from cosim.audits import Verdict, running_integral, worst_drawdown
from cosim.errors import StudyError, closest
from cosim.recorder import Log

from .blocks.adaptive import robot_friction
from .dynamics.compiled import CompiledSlotineLi
from .dynamics.parameters import rule_base
from .dynamics.robot_files import find_robot
from .dynamics.slotine_li import true_parameters
from .dynamics.tree import from_robot

# Facts the blocks record and the audit reads from there, never from a copy in the study.
_FROM_BLOCKS = {"kd": "the K_D block's recorded 'kd' (key pd)", "robot": "the adaptive block's recorded robot"}


@dataclass(frozen=True)
class SlotineLiStorageOptions:
    """The audit's keys (beside ``kind`` and ``type``) and their defaults.

    The four block keys name the blocks whose signals and metadata the audit
    reads; ``tolerance`` bounds V's largest rise relative to V(0);
    ``balance_tolerance`` (off by default) bounds eq. 35's residual; V is
    evaluated at about ``samples`` instants.
    """

    adaptive: str = "adaptive"
    reference: str = "reference"
    plant: str = "plant"
    pd: str = "pd"
    tolerance: float = 1e-3
    balance_tolerance: float | None = None
    samples: int = 2000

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
            number = key in ("tolerance", "balance_tolerance", "samples")
            if number != (isinstance(value, int | float) and not isinstance(value, bool)):
                raise StudyError(f"audits.{name}.{key}: expected {'a number' if number else 'a block name'}")
            options[key] = value
        return cls(**options)

    def signals(self) -> tuple[str, ...]:
        """The recorded signals the audit reads."""
        return (
            f"{self.adaptive}.a_hat",
            f"{self.reference}.s",
            f"{self.reference}.qd_r",
            f"{self.reference}.qdd_r",
            f"{self.plant}.q",
            f"{self.plant}.qd",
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
    for key in ("adaptive", "reference", "plant", "pd"):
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
    adaptive, reference, plant, pd = options.adaptive, options.reference, options.plant, options.pd
    meta = blocks[adaptive]
    robot_model = find_robot(meta.get("robot_file", meta["robot"]))
    tree = from_robot(robot_model)
    P = np.array(meta["P"])
    a_true = true_parameters(tree, _friction_from_plant(log, plant, robot_model, tree.n))
    if meta.get("parametrization", "full") == "base":  # the estimates' targets are the base parameters
        base = rule_base(tree)
        a_true = base.place(base.reduce(a_true))
    kd = np.asarray(blocks[pd]["kd"], dtype=float)
    if kd.size != tree.n:
        raise StudyError(f"audits.{name}.pd: block '{pd}' has {kd.size} gains for a {tree.n}-joint robot")
    stride = max(1, int(np.ceil(len(log) / int(options.samples))))  # V at most ~2000 times
    pick = slice(None, None, stride)
    t = log.t[pick]
    a_hat, s = log[f"{adaptive}.a_hat"][pick], log[f"{reference}.s"][pick]
    q, qd = log[f"{plant}.q"][pick], log[f"{plant}.qd"][pick]
    qd_r, qdd_r = log[f"{reference}.qd_r"][pick], log[f"{reference}.qdd_r"][pick]
    adapted = P > 0
    parameter_energy = _parameter_energy(meta, P)
    controller = CompiledSlotineLi(tree, friction_eps=float(meta.get("friction_eps", 0.05)))
    inertia = inertia_product(tree)
    zero, no_gain = np.zeros(tree.n), np.zeros(P.size)
    kinetic = np.empty(len(t))
    parameter = np.empty(len(t))
    coupling = np.empty(len(t))  # s^T Y a~
    for k in range(len(t)):
        a_err = a_hat[k] - a_true
        kinetic[k] = 0.5 * s[k] @ inertia(q[k], s[k], a_true)
        parameter[k] = parameter_energy(a_err)
        Ya = controller.tick(q[k], qd[k], qd_r[k], qdd_r[k], zero, np.where(adapted, a_err, 0.0), no_gain)[0]
        coupling[k] = s[k] @ Ya
    V = kinetic + parameter
    rise, window = worst_drawdown(t, -V)  # the largest rise of V is the largest fall of -V
    tol = float(options.tolerance)
    dissipated = running_integral(t, np.einsum("ki,i,ki->k", s, kd, s))
    eq34 = (V - V[0]) + dissipated  # zero on the ideal plant
    eq35 = running_integral(t, -coupling) - (parameter - parameter[0])
    scale35 = max(np.max(np.abs(parameter - parameter[0])), 1e-12)
    detail = {
        "V0": float(V[0]),
        "V_end": float(V[-1]),
        "largest_rise_relative": float(-rise / max(V[0], 1e-12)),
        "eq34_residual_relative": float(np.max(np.abs(eq34)) / max(V[0], 1e-12)),
        "eq35_residual_relative": float(np.max(np.abs(eq35)) / scale35),
        "adapted": int(adapted.sum()),
        "stride": stride,
        "series": {"t": t[:: max(1, len(t) // 400)].tolist(), "V": V[:: max(1, len(t) // 400)].tolist()},
    }
    passed = -rise <= tol * V[0]
    if options.balance_tolerance is not None:
        passed = passed and detail["eq35_residual_relative"] <= float(options.balance_tolerance)
    return Verdict(name, "storage", bool(passed), tol, float(max(-rise, 0.0)), window, detail)


slotine_li_storage.check = check_slotine_li_storage  # what cosim runs on the built diagram, before the run
