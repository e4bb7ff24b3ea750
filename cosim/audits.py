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

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .errors import InputError, StudyError
from .recorder import Log


@dataclass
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
    from .errors import closest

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


def energy_balance(log: Log, name: str, spec: dict) -> Verdict:
    """Stored-energy change against supplied work minus dissipation."""
    t = log.t
    E, W, D = (_signal(log, spec[k], name)[:, 0] for k in ("stored", "supplied", "dissipated"))
    residual = (E - E[0]) - (W - W[0]) + (D - D[0])
    scale = max(np.max(np.abs(W - W[0])), np.max(np.abs(D - D[0])), np.max(np.abs(E - E[0])), 1e-12)
    k = int(np.argmax(np.abs(residual)))
    tol = float(spec.get("tolerance", 1e-6))
    detail = {"relative": float(abs(residual[k]) / scale), "scale_J": float(scale)}
    passed = abs(residual[k]) <= tol * scale
    if "effort" in spec and ("flow" in spec or "position" in spec):
        e = _signal(log, spec["effort"], name)
        if "position" in spec:  # exact for a held effort: sum e_k (x_{k+1} - x_k)
            x = _signal(log, spec["position"], name)
            recomputed = np.concatenate([[0.0], np.cumsum(np.sum(e[:-1] * np.diff(x, axis=0), axis=1))])
        else:
            recomputed = running_integral(t, np.sum(e * _signal(log, spec["flow"], name), axis=1))
        gap = np.max(np.abs(recomputed - (W - W[0]))) / scale
        detail["recomputed_work_relative_gap"] = float(gap)
        passed = passed and gap <= float(spec.get("recompute_tolerance", 1e-2))
    window = (float(t[max(k - 1, 0)]), float(t[k]))
    return Verdict(name, "energy_balance", bool(passed), tol, float(residual[k]), window, detail)


def passivity(log: Log, name: str, spec: dict) -> Verdict:
    """Running supplied energy of a bond against minus the initial storage."""
    t = log.t
    effort, flow = spec.get("effort"), spec.get("flow")
    if "bond" in spec:  # a power port a block declared: the log's metadata has its signals
        effort, flow = bond_signals(name, spec["bond"], log.metadata.get("bonds", {}))
    e, f = _signal(log, effort, name), _signal(log, flow, name)
    sign = float(spec.get("sign", 1.0))  # -1: audit the side that delivers e . f
    supplied = running_integral(t, sign * np.sum(e * f, axis=1))
    # What the port can give back: its initial storage above the storage's minimum.
    initial = float(_signal(log, spec["stored"], name)[0, 0]) if "stored" in spec else 0.0
    available = initial - float(spec.get("stored_minimum", 0.0)) if "stored" in spec else 0.0
    floor = -max(available, 0.0)
    scale = max(np.max(np.abs(supplied)), abs(initial), 1e-12)
    tol = float(spec.get("tolerance", 1e-3))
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


def interface_energy(log: Log, spec: dict, name: str = "interface") -> tuple[np.ndarray, np.ndarray]:
    """Cumulative energy injected by a hold, and cumulative work received, per log row."""
    e = _signal(log, spec["effort"], name)
    x = _signal(log, spec["position"], name)  # the flow's integral, e.g. motor angle
    f = _signal(log, spec["flow"], name)
    received = np.sum(e[:-1] * np.diff(x, axis=0), axis=1)  # what the plant gets
    accounted = np.sum(e[:-1] * f[:-1], axis=1) * np.diff(log.t)  # what the sampled side books
    return (np.concatenate([[0.0], np.cumsum(received - accounted)]), np.concatenate([[0.0], np.cumsum(received)]))


def interface(log: Log, name: str, spec: dict) -> Verdict:
    """Energy injected by a zero-order-hold coupling, accumulated over the run."""
    t = log.t
    injected, work = interface_energy(log, spec, name)
    scale = max(np.max(np.abs(work)), 1e-12)
    k = int(np.argmax(np.abs(injected)))
    tol = float(spec.get("tolerance", 1e-2))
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


def check_audits(specs: dict[str, dict], blocks: dict[str, dict], recorded: list[str], bonds: dict) -> None:
    """Resolve every key of a case's audits against its built diagram, before anything runs.

    Parameters
    ----------
    specs
        The case's audit tables by name.
    blocks
        Each block's :meth:`~cosim.block.Block.metadata`, as the log will record it.
    recorded
        The signals the case records.
    bonds
        The declared power bonds (``cosim.recorder.declared_bonds``).

    Raises
    ------
    StudyError
        Naming the audit and key: a ``bond`` no block declares, a signal not
        recorded, an unknown storage type, or what the storage type's own
        ``check`` finds (its keys, its blocks, their recorded gains).
    """
    from . import registry

    for name, spec in specs.items():
        if "bond" in spec:
            for role, signal in zip(("effort", "flow"), bond_signals(name, spec["bond"], bonds), strict=True):
                if signal not in recorded:
                    raise StudyError(f"audits.{name}.bond: its {role} '{signal}' is not a recorded signal")
        if spec.get("kind") == "storage":
            try:
                storage = registry.resolve_audit(spec["type"])
            except InputError as exc:
                raise StudyError(f"audits.{name}.type: {exc}") from None
            check = getattr(storage, "check", None)
            if check is not None:
                check(name, spec, blocks, recorded)


def run_audits(log: Log, specs: dict[str, dict]) -> dict[str, Verdict]:
    """Every audit of a case on its log."""
    from . import registry

    verdicts = {}
    for name, spec in specs.items():
        kind = spec.get("kind")
        if kind in KINDS:
            verdicts[name] = KINDS[kind](log, name, spec)
        elif kind == "storage":
            storage = registry.resolve_audit(spec["type"])
            verdicts[name] = storage(log, name, spec)
        else:
            raise StudyError(f"audits.{name}.kind: '{kind}' is not one of {sorted([*KINDS, 'storage'])}")
    return verdicts
