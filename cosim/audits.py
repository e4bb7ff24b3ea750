"""Energy and passivity audits: pure functions of a recorded log.

Sign convention (once, for every bond): a bond pairs an effort signal e
(torque, force) with a flow signal f (angular or linear velocity) of the
same port. Its power ``P = e . f`` is the power *delivered into* the port's
receiving side: for a plant's motor torque and motor velocity, the power the
motors put into the plant. A passive port satisfies
``integral_0^t P dt >= -E(0)`` for all t: it can return at most the energy it
started with.

Audit kinds (each yields a :class:`Verdict` with its tolerance, the worst
value and the window where it happened):

- ``energy_balance``: ``E(t) - E(0) - (W(t) - W(0)) + (D(t) - D(0))`` from the
  plant's own stored, supplied and dissipated energy outputs; optionally the
  supplied work recomputed from a logged effort and the flow's integral
  (``position``: exact for a held effort logged at its hold rate) or the flow
  itself (trapezoidal, approximate).
- ``passivity``: the running supplied energy of a bond stays above minus the
  initial stored energy (above ``stored_minimum``, for a storage such as a
  gravitational potential that is not zero at its minimum); the worst window
  is the largest drawdown. With
  ``sign = -1`` the bond is audited from the other side (a controller element
  that delivers ``e . f`` receives ``-e . f``).
- ``interface``: the energy a zero-order-hold coupling injects: what the
  plant receives over each hold interval, ``e_k (x_{k+1} - x_k)`` with x the
  flow's integral (an angle), against what the sampled side accounts for,
  ``e_k f_k dt``. It needs the log at the hold's rate.
- ``storage``: a storage function provided by a package through the
  ``adaptive_cosim.audits`` entry points (e.g. the adaptive controller's V of
  eq. 5, in ``controllers``).
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numpy as np

from .errors import InputError, StudyError, closest
from .recorder import Log


@dataclass(frozen=True)
class Verdict:
    """The outcome of one audit."""

    name: str
    kind: str
    passed: bool
    tolerance: float
    worst: float
    window: tuple[float, float]
    detail: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form for ``summary.json``."""
        out = asdict(self)
        out["window"] = [float(self.window[0]), float(self.window[1])]
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Verdict:
        """The verdict :meth:`as_dict` wrote."""
        return cls(**{**data, "window": tuple(data["window"])})


# --- audit specs: one dataclass per kind, its keys and their defaults -------


@dataclass(frozen=True)
class AuditSpec:
    """One audit of a study: its kind's keys, with their defaults.

    ``given`` holds the keys the study wrote, in its order: :meth:`table`
    gives back exactly that table (what a log records and ``cosim audit``
    reads again), the defaults staying here.
    """

    kind: ClassVar[str]
    given: tuple[str, ...] = field(default=(), kw_only=True, compare=False, repr=False)

    def table(self) -> dict[str, Any]:
        """The audit as the study wrote it: ``kind`` and the given keys."""
        return {"kind": self.kind, **{k: getattr(self, k) for k in self.given}}

    def signals(self) -> list[str]:
        """The recorded signals the audit reads by name (a bond's are resolved on the diagram)."""
        return [getattr(self, k) for k in _SIGNAL_KEYS if isinstance(getattr(self, k, None), str)]


_SIGNAL_KEYS = ("stored", "supplied", "dissipated", "effort", "flow", "position")


@dataclass(frozen=True)
class EnergyBalanceAudit(AuditSpec):
    """``energy_balance``: stored-energy change against supplied work minus dissipation."""

    kind: ClassVar[str] = "energy_balance"
    stored: str
    supplied: str
    dissipated: str
    effort: str | None = None
    flow: str | None = None
    position: str | None = None
    tolerance: float = 1e-6
    recompute_tolerance: float = 1e-2


@dataclass(frozen=True)
class PassivityAudit(AuditSpec):
    """``passivity``: a bond's running supplied energy against minus its available storage."""

    kind: ClassVar[str] = "passivity"
    bond: str | None = None
    effort: str | None = None
    flow: str | None = None
    stored: str | None = None
    stored_minimum: float = 0.0
    tolerance: float = 1e-3
    sign: float = 1.0

    def __post_init__(self) -> None:
        by_bond = self.bond is not None and self.effort is None and self.flow is None
        by_signals = self.bond is None and self.effort is not None and self.flow is not None
        if not (by_bond or by_signals):
            raise StudyError('give either bond = "block.effort_port" (a declared power port) or both effort and flow')


@dataclass(frozen=True)
class InterfaceAudit(AuditSpec):
    """``interface``: the energy a zero-order-hold coupling injects."""

    kind: ClassVar[str] = "interface"
    effort: str
    flow: str
    position: str
    tolerance: float = 1e-2


@dataclass(frozen=True)
class StorageAudit(AuditSpec):
    """``storage``: a storage function from a package (entry point ``type``); it checks its own options."""

    kind: ClassVar[str] = "storage"
    type: str
    options: Mapping[str, Any] = field(default_factory=dict)

    def table(self) -> dict[str, Any]:
        """The audit as the study wrote it, the storage function's options included."""
        return {"kind": self.kind, **{k: (self.type if k == "type" else self.options[k]) for k in self.given}}


SPECS: dict[str, type[AuditSpec]] = {
    s.kind: s for s in (EnergyBalanceAudit, PassivityAudit, InterfaceAudit, StorageAudit)
}


def _accepts(hint: str, value: Any) -> bool:
    """Whether a TOML value fits a spec field's annotation (``str``, ``float``, ``... | None``)."""
    if "float" in hint:
        return isinstance(value, int | float) and not isinstance(value, bool)
    return isinstance(value, str)


def audit_spec(name: str, table: Mapping[str, Any]) -> AuditSpec:
    """An audit's table (from a study or a log's metadata) as its kind's spec.

    Raises
    ------
    StudyError
        Naming ``audits.NAME.key``: an unknown kind, a missing or unknown
        key, a value of the wrong type.
    """
    where = f"audits.{name}"
    kind = table.get("kind")
    if kind not in SPECS:
        raise StudyError(f"{where}.kind: {kind!r}" + closest(str(kind), SPECS))
    cls = SPECS[kind]
    given = tuple(k for k in table if k != "kind")
    if cls is StorageAudit:
        if not isinstance(table.get("type"), str):
            raise StudyError(f"{where}.type: required for a storage audit (the storage function's name)")
        options = {k: table[k] for k in given if k != "type"}
        return StorageAudit(type=table["type"], options=options, given=given)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "given"}
    hints = typing.get_type_hints(cls)
    for key in given:
        if key not in fields:
            raise StudyError(f"{where}.{key}: unknown key" + closest(key, fields))
        if not _accepts(str(hints[key]), table[key]):
            expected = "a number" if "float" in str(hints[key]) else "a signal name (a string)"
            raise StudyError(f"{where}.{key}: expected {expected}, got {table[key]!r}")
    for key, f in fields.items():
        if f.default is dataclasses.MISSING and key not in table:
            raise StudyError(f"{where}.{key}: required for a {kind} audit")
    try:
        return cls(**{k: table[k] for k in given}, given=given)
    except StudyError as exc:
        raise StudyError(f"{where}: {exc}") from None


def _signal(log: Log, name: str, audit: str) -> np.ndarray:
    if name not in log:
        raise StudyError(f"audits.{audit}: signal '{name}' was not recorded")
    return log[name].reshape(len(log), -1)


def bond_signals(name: str, bond: str, bonds: dict) -> tuple[str, str]:
    """The (effort, flow) signals of a declared power bond (``block.effort_port``).

    Raises
    ------
    StudyError
        Naming ``audits.NAME.bond`` and the closest declared bonds.
    """
    if bond not in bonds:
        raise StudyError(f"audits.{name}.bond: '{bond}' is not a declared power port" + closest(bond, bonds))
    return bonds[bond]["effort"], bonds[bond]["flow"]


def running_integral(t: np.ndarray, power: np.ndarray) -> np.ndarray:
    """Trapezoidal cumulative integral, starting at 0."""
    out = np.zeros_like(power, dtype=float)
    out[1:] = np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))
    return out


def worst_drawdown(t: np.ndarray, x: np.ndarray) -> tuple[float, tuple[float, float]]:
    """The largest fall of x from an earlier maximum, and its window (start, end)."""
    peak = np.maximum.accumulate(x)
    fall = x - peak
    end = int(np.argmin(fall))
    start = int(np.flatnonzero(x[: end + 1] == peak[end])[-1]) if end > 0 else 0
    return float(fall[end]), (float(t[start]), float(t[end]))


def energy_balance(log: Log, name: str, spec: EnergyBalanceAudit) -> Verdict:
    """Stored-energy change against supplied work minus dissipation."""
    t = log.t
    E, W, D = (_signal(log, s, name)[:, 0] for s in (spec.stored, spec.supplied, spec.dissipated))
    residual = (E - E[0]) - (W - W[0]) + (D - D[0])
    scale = max(np.max(np.abs(W - W[0])), np.max(np.abs(D - D[0])), np.max(np.abs(E - E[0])), 1e-12)
    k = int(np.argmax(np.abs(residual)))
    tol = float(spec.tolerance)
    detail = {"relative": float(abs(residual[k]) / scale), "scale_J": float(scale)}
    passed = abs(residual[k]) <= tol * scale
    if spec.effort is not None and (spec.flow is not None or spec.position is not None):
        e = _signal(log, spec.effort, name)
        if spec.position is not None:  # exact for a held effort: sum e_k (x_{k+1} - x_k)
            x = _signal(log, spec.position, name)
            recomputed = np.concatenate([[0.0], np.cumsum(np.sum(e[:-1] * np.diff(x, axis=0), axis=1))])
        else:
            recomputed = running_integral(t, np.sum(e * _signal(log, spec.flow, name), axis=1))
        gap = np.max(np.abs(recomputed - (W - W[0]))) / scale
        detail["recomputed_work_relative_gap"] = float(gap)
        passed = passed and gap <= float(spec.recompute_tolerance)
    window = (float(t[max(k - 1, 0)]), float(t[k]))
    return Verdict(name, "energy_balance", bool(passed), tol, float(residual[k]), window, detail)


def passivity(log: Log, name: str, spec: PassivityAudit) -> Verdict:
    """Running supplied energy of a bond against minus the initial storage."""
    t = log.t
    effort, flow = spec.effort, spec.flow
    if spec.bond is not None:  # a power port a block declared: the log's metadata has its signals
        effort, flow = bond_signals(name, spec.bond, log.metadata.get("bonds", {}))
    e, f = _signal(log, effort, name), _signal(log, flow, name)
    sign = float(spec.sign)  # -1: audit the side that delivers e . f
    supplied = running_integral(t, sign * np.sum(e * f, axis=1))
    # What the port can give back: its initial storage above the storage's minimum.
    initial = float(_signal(log, spec.stored, name)[0, 0]) if spec.stored is not None else 0.0
    available = initial - float(spec.stored_minimum) if spec.stored is not None else 0.0
    floor = -max(available, 0.0)
    scale = max(np.max(np.abs(supplied)), abs(initial), 1e-12)
    tol = float(spec.tolerance)
    fall, window = worst_drawdown(t, supplied)
    lowest = float(np.min(supplied))
    passed = lowest >= floor - tol * scale
    return Verdict(
        name,
        "passivity",
        bool(passed),
        tol,
        lowest,
        window,
        {
            "effort": effort,
            "flow": flow,
            "initial_storage_J": initial,
            "available_J": -floor,
            "largest_drawdown_J": fall,
            "scale_J": float(scale),
        },
    )


def interface_energy(log: Log, spec: InterfaceAudit, name: str = "interface") -> tuple[np.ndarray, np.ndarray]:
    """Cumulative energy injected by a hold, and cumulative work received, per log row."""
    e = _signal(log, spec.effort, name)
    x = _signal(log, spec.position, name)  # the flow's integral, e.g. motor angle
    f = _signal(log, spec.flow, name)
    received = np.sum(e[:-1] * np.diff(x, axis=0), axis=1)  # what the plant gets
    accounted = np.sum(e[:-1] * f[:-1], axis=1) * np.diff(log.t)  # what the sampled side books
    return (np.concatenate([[0.0], np.cumsum(received - accounted)]), np.concatenate([[0.0], np.cumsum(received)]))


def interface(log: Log, name: str, spec: InterfaceAudit) -> Verdict:
    """Energy injected by a zero-order-hold coupling, accumulated over the run."""
    t = log.t
    injected, work = interface_energy(log, spec, name)
    scale = max(np.max(np.abs(work)), 1e-12)
    k = int(np.argmax(np.abs(injected)))
    tol = float(spec.tolerance)
    return Verdict(
        name,
        "interface",
        bool(abs(injected[k]) <= tol * scale),
        tol,
        float(injected[k]),
        (float(t[0]), float(t[k])),
        {"relative": float(abs(injected[k]) / scale), "final_J": float(injected[-1]), "work_J": float(work[-1])},
    )


KINDS = {"energy_balance": energy_balance, "passivity": passivity, "interface": interface}


def check_audits(specs: Mapping[str, AuditSpec], blocks: dict[str, dict], recorded: list[str], bonds: dict) -> None:
    """Resolve every key of a case's audits against its built diagram, before anything runs.

    Parameters
    ----------
    specs
        The case's audits by name.
    blocks
        Each block's :meth:`~cosim.block.Block.metadata`, as the log will record it.
    recorded
        The signals the case records.
    bonds
        The declared power bonds (``cosim.recorder.declared_bonds``).

    Raises
    ------
    StudyError
        Naming the audit and key: a signal not recorded, a ``bond`` no block
        declares, an unknown storage type, or what the storage type's own
        ``check`` finds (its keys, its blocks, their recorded gains).
    """
    from . import registry

    for name, spec in specs.items():
        for signal in spec.signals():
            if signal not in recorded:
                raise StudyError(f"audits.{name}: '{signal}' is not a recorded signal" + closest(signal, recorded))
        if isinstance(spec, PassivityAudit) and spec.bond is not None:
            for role, signal in zip(("effort", "flow"), bond_signals(name, spec.bond, bonds), strict=True):
                if signal not in recorded:
                    raise StudyError(f"audits.{name}.bond: its {role} '{signal}' is not a recorded signal")
        if isinstance(spec, StorageAudit):
            try:
                storage = registry.resolve_audit(spec.type)
            except InputError as exc:
                raise StudyError(f"audits.{name}.type: {exc}") from None
            check = getattr(storage, "check", None)
            if check is not None:
                check(name, spec.table(), blocks, recorded)


def run_audits(log: Log, specs: Mapping[str, AuditSpec | Mapping[str, Any]]) -> dict[str, Verdict]:
    """Every audit of a case on its log (specs, or the tables a log's metadata holds).

    A storage function is called with the audit's table, whose keys it owns.
    """
    from . import registry

    verdicts = {}
    for name, spec in specs.items():
        spec = spec if isinstance(spec, AuditSpec) else audit_spec(name, spec)
        if isinstance(spec, StorageAudit):
            verdicts[name] = registry.resolve_audit(spec.type)(log, name, spec.table())
        else:
            verdicts[name] = KINDS[spec.kind](log, name, spec)
    return verdicts
