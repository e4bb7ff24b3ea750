"""Energy and passivity audits: verdicts from a recorded log.

Sign convention (once, for every bond): a bond pairs an effort signal e
(torque, force) with a flow signal f (angular or linear velocity) of the
same port. Its power ``P = e . f`` is the power *delivered into* the port's
receiving side: for a plant's motor torque and motor velocity, the power the
motors put into the plant.

Every verdict compares one non-negative value with one bound in the same
unit (J): it passes when ``value <= bound``, with ``bound = tolerance x
scale`` and the scale stated (:class:`Check`). An audit may hold a second
check (the energy balance's recomputed work); the verdict passes when both
do. A study may declare an audit ``expect = "fail"`` with its ``reason``:
the run is then ``audit_failed`` when it passes, as any other audit that
does not give the verdict its study expects.

The integrals and extremes an audit needs are computed on line at the
master's rate by a monitor block (:mod:`cosim.monitors`) and recorded, so
the logging rate cannot change a verdict. Audit kinds:

- ``energy_balance``: ``E(t) - E(0) - (W(t) - W(0)) + (D(t) - D(0))`` from
  the plant's own stored, supplied and dissipated energy outputs, its
  largest magnitude against the energies' scale; optionally the supplied
  work recomputed from a logged effort and the flow's integral
  (``position``: exact for an effort held over each tick) or the flow itself
  (trapezoidal), whose gap to W is a second check.
- ``passivity``: the dissipation inequality of a port with its storage S
  (``stored``: a signal, or a list of signals that sum to it) over every
  window, ``int_t1^t2 P dt >= S(t2) - S(t1)``: the implied dissipation
  ``int P - (S - S(0))`` never falls. The value is its largest fall (what
  the port returned beyond what its storage released), against
  ``tolerance`` times the energies through the port. Without ``stored`` the
  element holds no energy (a damper). With ``sign = -1`` the bond is
  audited from the other side (a controller element that delivers ``e . f``
  receives ``-e . f``). A passive plant passes whatever drives it; a
  controller or element that injects energy fails on its own side.
- ``interface``: the energy a zero-order hold injects, what the plant
  received over each hold interval less what the sampled side books,
  ``e_k f_k h_k``, against what a correct hold of that period injects to
  first order in h, ``sum_k e_k (f_k+1 - f_k) h_k / 2``: the value is their
  difference, the bound ``tolerance`` times the first-order term's summed
  magnitude. The plant's received work is its own supplied-work output
  (``supplied``: then a hold that is late, long or extrapolating injects
  energy beyond a correct hold's and fails) or, when the plant has none for
  that port, ``e_k (x_k+1 - x_k)`` from the flow's integral (``position``:
  the work a correct hold delivers, so the check is then that x and f
  agree). The injected energy itself (which can cancel a plant's damping)
  is in the verdict's detail and the report.
- ``storage``: a storage function provided by a package through the
  ``adaptive_cosim.audits`` entry points (e.g. the adaptive controller's V of
  eq. 5, in ``controllers``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import typing
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numpy as np

from .errors import InputError, StudyError, closest
from .monitors import BALANCE, HOLD, POWER, AuditMonitor, Monitor, monitored_signal
from .recorder import Log


@dataclass(frozen=True)
class Check:
    """One comparison of an audit: ``value <= tolerance x scale``, value and scale in ``unit``."""

    what: str
    value: float
    tolerance: float
    scale: float
    unit: str = "J"

    @property
    def bound(self) -> float:
        """The largest value that passes (in ``unit``)."""
        return self.tolerance * self.scale

    @property
    def passed(self) -> bool:
        """Whether the value is within the bound (a NaN value fails)."""
        return bool(self.value <= self.bound)

    def describe(self) -> str:
        """``3.1e-07 J <= 6e-04 J (1e-06 x 600 J)``: both sides in one unit, the tolerance and its scale."""
        unit = f" {self.unit}" if self.unit else ""
        sign = "<=" if self.passed else ">"
        return (
            f"{_g(self.value)}{unit} {sign} {_g(self.bound)}{unit} ({_g(self.tolerance)} x {_g(self.scale)}{unit}"
            f" {self.what})"
        )


def _g(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else str(x)


@dataclass(frozen=True)
class Verdict:
    """The outcome of one audit: its checks, the window where its value arose, what the study expects.

    ``value``, ``bound``, ``tolerance``, ``scale`` and ``unit`` are those of
    the deciding check (the first that fails, else the first). ``ok`` is
    whether the verdict is the one the study expects.
    """

    name: str
    kind: str
    checks: tuple[Check, ...]
    window: tuple[float, float]
    expect: str = "pass"
    reason: str | None = None
    detail: dict[str, Any] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Every check within its bound."""
        return all(c.passed for c in self.checks)

    @property
    def ok(self) -> bool:
        """The verdict the study expects (``expect``)."""
        return self.passed == (self.expect == "pass")

    @property
    def deciding(self) -> Check:
        """The first failing check, else the first."""
        return next((c for c in self.checks if not c.passed), self.checks[0])

    value = property(lambda self: self.deciding.value, doc="The deciding check's value.")
    bound = property(lambda self: self.deciding.bound, doc="The deciding check's bound.")
    tolerance = property(lambda self: self.deciding.tolerance, doc="The deciding check's tolerance.")
    scale = property(lambda self: self.deciding.scale, doc="The deciding check's scale.")
    unit = property(lambda self: self.deciding.unit, doc="The deciding check's unit.")

    @property
    def result(self) -> str:
        """``pass``, ``FAIL``, ``fail (expected)`` or ``PASS (expected to fail)``."""
        if self.expect == "pass":
            return "pass" if self.passed else "FAIL"
        return "PASS (expected to fail)" if self.passed else "fail (expected)"

    def describe(self) -> str:
        """One line for the console, ``cosim audit`` and the report: the result and every check."""
        text = f"{self.name} {self.result}: " + "; ".join(c.describe() for c in self.checks)
        return text + (f" [expected to fail: {self.reason}]" if self.expect == "fail" else "")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form for ``summary.json``: the deciding check's figures flat, every check listed."""
        return {
            "name": self.name,
            "kind": self.kind,
            "passed": self.passed,
            "ok": self.ok,
            "expect": self.expect,
            "reason": self.reason,
            "value": self.value,
            "bound": self.bound,
            "tolerance": self.tolerance,
            "scale": self.scale,
            "unit": self.unit,
            "window": [float(self.window[0]), float(self.window[1])],
            "checks": [asdict(c) | {"bound": c.bound, "passed": c.passed} for c in self.checks],
            "detail": self.detail,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Verdict:
        """The verdict :meth:`as_dict` wrote.

        Raises
        ------
        ValueError
            For a verdict an earlier version wrote (a single ``worst`` value, no checks).
        """
        if "checks" not in data:
            raise ValueError(
                "a verdict written by an earlier version (no checks, one 'worst' value): run the study again, "
                "or recompute the verdicts from its logs with cosim audit"
            )
        checks = tuple(
            Check(**{k: c[k] for k in ("what", "value", "tolerance", "scale", "unit")}) for c in data["checks"]
        )
        return cls(
            name=data["name"],
            kind=data["kind"],
            checks=checks,
            window=tuple(data["window"]),
            expect=data.get("expect", "pass"),
            reason=data.get("reason"),
            detail=data.get("detail", {}),
        )


# --- audit specs: one dataclass per kind, its keys and their defaults -------


@dataclass(frozen=True)
class AuditSpec:
    """One audit of a study: its kind's keys, with their defaults.

    ``given`` holds the keys the study wrote, in its order: :meth:`table`
    gives back exactly that table (what a log records and ``cosim audit``
    reads again), the defaults staying here. ``expect`` is the verdict the
    study expects (``"pass"``, or ``"fail"`` with its ``reason``).
    """

    kind: ClassVar[str]
    expect: str = field(default="pass", kw_only=True)
    reason: str | None = field(default=None, kw_only=True)
    given: tuple[str, ...] = field(default=(), kw_only=True, compare=False, repr=False)

    def table(self) -> dict[str, Any]:
        """The audit as the study wrote it: ``kind`` and the given keys."""
        return {"kind": self.kind, **{k: getattr(self, k) for k in self.given}}

    def signals(self) -> list[str]:
        """The recorded signals the audit reads by name (a bond's are resolved on the diagram)."""
        return [getattr(self, k) for k in _SIGNAL_KEYS if isinstance(getattr(self, k, None), str)]


_SIGNAL_KEYS = ("stored", "supplied", "dissipated", "effort", "flow", "position")
_COMMON_KEYS = ("expect", "reason")
# Keys an earlier version had, with what replaced them.
_RETIRED = {
    "stored_minimum": "the audit now bounds every window by the storage's own change (the dissipation "
    "inequality), which needs no floor; remove it (a log that holds it: run the study again)",
}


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
    """``passivity``: the dissipation inequality of a port with its storage, over every window."""

    kind: ClassVar[str] = "passivity"
    bond: str | None = None
    effort: str | None = None
    flow: str | None = None
    stored: str | list[str] | None = None
    tolerance: float = 1e-4
    sign: float = 1.0

    def storages(self) -> list[str]:
        """The signals whose sum is the port's storage (none: an element that holds no energy)."""
        return [] if self.stored is None else [self.stored] if isinstance(self.stored, str) else list(self.stored)

    def signals(self) -> list[str]:
        """The recorded signals the audit reads by name (a bond's are resolved on the diagram)."""
        return [s for s in (self.effort, self.flow) if s is not None] + self.storages()

    def __post_init__(self) -> None:
        by_bond = self.bond is not None and self.effort is None and self.flow is None
        by_signals = self.bond is None and self.effort is not None and self.flow is not None
        if not (by_bond or by_signals):
            raise StudyError('give either bond = "block.effort_port" (a declared power port) or both effort and flow')
        if self.sign not in (1.0, -1.0):
            raise StudyError(f"sign: 1 (the port's receiving side) or -1 (the delivering side), got {self.sign!r}")


@dataclass(frozen=True)
class InterfaceAudit(AuditSpec):
    """``interface``: the energy a zero-order hold injects, against a correct hold's first-order term."""

    kind: ClassVar[str] = "interface"
    effort: str
    flow: str
    supplied: str | None = None
    position: str | None = None
    tolerance: float = 0.1

    def __post_init__(self) -> None:
        if (self.supplied is None) == (self.position is None):
            raise StudyError(
                'give one of supplied = "plant.W" (the plant\'s own received work: it sees a defective hold) '
                "or position (the flow's integral: the work a correct hold delivers)"
            )


@dataclass(frozen=True)
class StorageAudit(AuditSpec):
    """``storage``: a storage function from a package (entry point ``type``); it checks its own options."""

    kind: ClassVar[str] = "storage"
    type: str
    options: Mapping[str, Any] = field(default_factory=dict)

    def table(self) -> dict[str, Any]:
        """The audit as the study wrote it, the storage function's options included."""
        own = {k: getattr(self, k) for k in _COMMON_KEYS}
        return {
            "kind": self.kind,
            **{k: (self.type if k == "type" else own[k] if k in own else self.options[k]) for k in self.given},
        }


SPECS: dict[str, type[AuditSpec]] = {
    s.kind: s for s in (EnergyBalanceAudit, PassivityAudit, InterfaceAudit, StorageAudit)
}


def _accepts(hint: str, value: Any) -> bool:
    """Whether a TOML value fits a spec field's annotation (``str``, ``float``, ``list[str]``, ``... | None``)."""
    if "float" in hint:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if "list[str]" in hint and isinstance(value, list):
        return bool(value) and all(isinstance(v, str) for v in value)
    return isinstance(value, str)


def _expectation(where: str, table: Mapping[str, Any]) -> dict[str, Any]:
    """The ``expect`` and ``reason`` keys, checked: a failure is expected only with its reason."""
    expect, reason = table.get("expect", "pass"), table.get("reason")
    if expect not in ("pass", "fail"):
        raise StudyError(f'{where}.expect: "pass" or "fail", got {expect!r}')
    if reason is not None and not isinstance(reason, str):
        raise StudyError(f"{where}.reason: expected a sentence (a string), got {reason!r}")
    if expect == "fail" and not (reason or "").strip():
        raise StudyError(f'{where}.reason: required with expect = "fail": say why this audit fails')
    return {"expect": expect, "reason": reason}


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    """A spec class's field types (``typing.get_type_hints`` evaluates every annotation: 0.5 ms)."""
    return typing.get_type_hints(cls)


def audit_spec(name: str, table: Mapping[str, Any]) -> AuditSpec:
    """An audit's table (from a study or a log's metadata) as its kind's spec.

    Raises
    ------
    StudyError
        Naming ``audits.NAME.key``: an unknown kind, a missing, unknown or
        retired key, a value of the wrong type, an expected failure without
        its reason.
    """
    where = f"audits.{name}"
    if not re.fullmatch(r"[A-Za-z0-9_-]+", name):
        raise StudyError(f"{where}: an audit name is letters, digits, '_' and '-' (it names the audit's signals)")
    kind = table.get("kind")
    if kind not in SPECS:
        raise StudyError(f"{where}.kind: {kind!r}" + closest(str(kind), SPECS))
    cls = SPECS[kind]
    given = tuple(k for k in table if k != "kind")
    for key in given:
        if key in _RETIRED:
            raise StudyError(f"{where}.{key}: no longer a key: {_RETIRED[key]}")
    expectation = _expectation(where, table)
    if cls is StorageAudit:
        if not isinstance(table.get("type"), str):
            raise StudyError(f"{where}.type: required for a storage audit (the storage function's name)")
        options = {k: table[k] for k in given if k != "type" and k not in _COMMON_KEYS}
        return StorageAudit(type=table["type"], options=options, given=given, **expectation)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in ("given", *_COMMON_KEYS)}
    hints = _type_hints(cls)
    for key in given:
        if key in _COMMON_KEYS:
            continue
        if key not in fields:
            raise StudyError(f"{where}.{key}: unknown key" + closest(key, [*fields, *_COMMON_KEYS]))
        if not _accepts(str(hints[key]), table[key]):
            expected = "a number" if "float" in str(hints[key]) else "a signal name (a string)"
            if "list[str]" in str(hints[key]):
                expected = "a signal name or a list of them"
            raise StudyError(f"{where}.{key}: expected {expected}, got {table[key]!r}")
    for key, f in fields.items():
        if f.default is dataclasses.MISSING and key not in table:
            raise StudyError(f"{where}.{key}: required for a {kind} audit")
    try:
        values = {k: table[k] for k in given if k not in _COMMON_KEYS}
        return cls(**values, given=given, **expectation)
    except StudyError as exc:
        raise StudyError(f"{where}: {exc}") from None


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


def worst_drawdown(t: np.ndarray, x: np.ndarray) -> tuple[float, tuple[float, float]]:
    """The largest fall of x from an earlier maximum, and its window (start, end)."""
    peak = np.maximum.accumulate(x)
    fall = x - peak
    end = int(np.argmin(fall))
    start = int(np.flatnonzero(x[: end + 1] == peak[end])[-1]) if end > 0 else 0
    return float(fall[end]), (float(t[start]), float(t[end]))


def _monitored(log: Log, name: str, *ports: str) -> list[float]:
    """Audit ``name``'s on-line monitor figures at the run's end (its last row: the run's figures),
    read together from the log's last part, however long the run was."""
    signals = [monitored_signal(name, port) for port in ports]
    for signal in signals:
        if signal not in log:
            raise StudyError(
                f"audits.{name}: the log has no '{signal}' (the audit's on-line monitor): it was recorded "
                "by an earlier version; run the study again to audit it"
            )
    ends = log.last(signals)
    return [float(ends[signal][0]) for signal in signals]


def energy_balance(log: Log, name: str, spec: EnergyBalanceAudit) -> Verdict:
    """Stored-energy change against supplied work minus dissipation, from its monitor."""
    ports = ("worst", "scale", "worst_time", "residual") + (("work_gap",) if _recomputes(spec) else ())
    worst, scale, at, residual, *gap = _monitored(log, name, *ports)
    checks = [Check("of the energies' largest change", worst, float(spec.tolerance), max(scale, 1e-12))]
    detail: dict[str, Any] = {"residual_end_J": residual}
    if gap:
        what = "of it: W against the work recomputed from effort and " + _recomputes(spec)
        checks.append(Check(what, gap[0], float(spec.recompute_tolerance), checks[0].scale))
    return Verdict(name, "energy_balance", tuple(checks), (at, at), spec.expect, spec.reason, detail)


def _recomputes(spec: EnergyBalanceAudit) -> str | None:
    """How the audit recomputes the supplied work: ``"position"``, ``"flow"`` or not at all."""
    if spec.effort is None:
        return None
    return "position" if spec.position is not None else "flow" if spec.flow is not None else None


def passivity(log: Log, name: str, spec: PassivityAudit) -> Verdict:
    """The largest fall of a port's implied dissipation, from its monitor."""
    ports = ("drawdown", "scale", "window_start", "window_end", "supplied", "dissipation")
    fall, scale, start, end, supplied, dissipation = _monitored(log, name, *ports)
    effort, flow = spec.effort, spec.flow
    if spec.bond is not None:  # a power port a block declared: the log's metadata has its signals
        effort, flow = bond_signals(name, spec.bond, log.metadata.get("bonds", {}))
    detail = {"effort": effort, "flow": flow, "supplied_end_J": supplied, "dissipation_end_J": dissipation}
    what = "through the port" if spec.stored is None else "through the port or its storage"
    check = Check(what, fall, float(spec.tolerance), max(scale, 1e-12))
    return Verdict(name, "passivity", (check,), (start, end), spec.expect, spec.reason, detail)


def interface(log: Log, name: str, spec: InterfaceAudit) -> Verdict:
    """The hold's injected energy against a correct hold's first-order term, from its monitor."""
    ports = ("injected", "first_order", "first_order_abs", "received", "departure", "departure_time")
    injected, first, magnitude, work, departure, at = _monitored(log, name, *ports)  # at: when it peaked
    check = Check("of a correct hold's first-order injection", departure, float(spec.tolerance), max(magnitude, 1e-12))
    detail = {
        "injected_J": injected,
        "first_order_J": first,
        "work_J": work,
        "injected_relative_to_work": abs(injected) / max(abs(work), 1e-12),
    }
    return Verdict(name, "interface", (check,), (at, at), spec.expect, spec.reason, detail)


KINDS = {"energy_balance": energy_balance, "passivity": passivity, "interface": interface}
# The kinds whose figures an on-line monitor computes (monitors_for); a storage audit reads the log.
MONITORED = (EnergyBalanceAudit, PassivityAudit, InterfaceAudit)


def monitors_for(
    specs: Mapping[str, AuditSpec], ports: Mapping[str, Any], bonds: Mapping[str, dict], rates: Mapping[str, tuple]
) -> AuditMonitor | None:
    """The on-line monitor block of a case's energy audits (None when it has none).

    Parameters
    ----------
    specs
        The case's audits.
    ports
        ``"block.port"`` -> :class:`~cosim.block.Port` of every output.
    bonds
        The declared power bonds (``cosim.recorder.declared_bonds``).
    rates
        Block name -> ``(period, offset, continuous_outputs)``: an interface
        monitor fires with its effort's block, the others every master tick;
        a power is integrated as held or continuous as its effort's block says.
    """
    monitors = []
    for name, spec in specs.items():
        if isinstance(spec, EnergyBalanceAudit):
            how = _recomputes(spec)
            signals = {"E": spec.stored, "W": spec.supplied, "D": spec.dissipated}
            if how is not None:
                signals |= {"e": spec.effort, "g": getattr(spec, how)}  # g: the flow, or its integral
            size = ports[spec.effort].size if how else 0
            recompute = {None: 0, "flow": 1, "position": 2}[how]
            monitors.append(Monitor(name, BALANCE, size, signals, recompute=recompute))
        elif isinstance(spec, PassivityAudit):
            effort, flow = (spec.effort, spec.flow) if spec.bond is None else bond_signals(name, spec.bond, bonds)
            signals = {"e": effort, "f": flow} | {f"S{i}": name for i, name in enumerate(spec.storages())}
            held = not rates[effort.split(".")[0]][2]  # a discrete block's output, held over each tick
            monitors.append(Monitor(name, POWER, ports[effort].size, signals, sign=float(spec.sign), held=held))
        elif isinstance(spec, InterfaceAudit):
            period, offset, _ = rates[spec.effort.split(".")[0]]
            through = spec.supplied if spec.supplied is not None else spec.position
            signals = {"e": spec.effort, "f": spec.flow, "through": through}
            size = ports[spec.effort].size
            hold = Monitor(name, HOLD, size, signals, from_work=spec.supplied is not None, period=period, offset=offset)
            monitors.append(hold)
    return AuditMonitor(monitors) if monitors else None


def check_audits(
    specs: Mapping[str, AuditSpec], blocks: dict[str, dict], recorded: list[str], bonds: dict, signals: list[str]
) -> None:
    """Resolve every key of a case's audits against its built diagram, before anything runs.

    Parameters
    ----------
    specs
        The case's audits by name.
    blocks
        Each block's :meth:`~cosim.block.Block.metadata`, as the log will record it.
    recorded
        The signals the case records (what a storage audit reads).
    bonds
        The declared power bonds (``cosim.recorder.declared_bonds``).
    signals
        Every output of the diagram (what a monitor reads, recorded or not).

    Raises
    ------
    StudyError
        Naming the audit and key: a signal no block outputs, a ``bond`` no block
        declares, an unknown storage type, or what the storage type's own
        ``check`` finds (its keys, its blocks, their recorded gains).
    """
    from . import registry

    for name, spec in specs.items():
        for signal in spec.signals():
            if signal not in signals:
                raise StudyError(f"audits.{name}: '{signal}' is not an output of any block" + closest(signal, signals))
        if isinstance(spec, PassivityAudit) and spec.bond is not None:
            for role, signal in zip(("effort", "flow"), bond_signals(name, spec.bond, bonds), strict=True):
                if signal not in signals:
                    raise StudyError(f"audits.{name}.bond: its {role} '{signal}' is not an output of any block")
        if isinstance(spec, StorageAudit):
            try:
                storage = registry.resolve_audit(spec.type)
            except InputError as exc:
                raise StudyError(f"audits.{name}.type: {exc}") from None
            check = getattr(storage, "check", None)
            if check is not None:
                check(name, spec.options | {"type": spec.type}, blocks, recorded)


def run_audits(log: Log, specs: Mapping[str, AuditSpec | Mapping[str, Any]]) -> dict[str, Verdict]:
    """Every audit of a case on its log (specs, or the tables a log's metadata holds).

    A storage function is called with the audit's table, whose keys it owns
    (``expect`` and ``reason`` are cosim's: the verdict gets them here).
    """
    from . import registry

    verdicts = {}
    for name, spec in specs.items():
        spec = spec if isinstance(spec, AuditSpec) else audit_spec(name, spec)
        if isinstance(spec, StorageAudit):
            verdict = registry.resolve_audit(spec.type)(
                log, name, {"kind": spec.kind, "type": spec.type} | spec.options
            )
            verdicts[name] = dataclasses.replace(verdict, expect=spec.expect, reason=spec.reason)
        else:
            verdicts[name] = KINDS[spec.kind](log, name, spec)
    return verdicts
