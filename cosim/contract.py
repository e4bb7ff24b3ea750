"""The block contract, checked: ``output`` computes outputs and changes no state.

A block's ``output(t, u, y)`` may be called again with the same inputs and
must then write the same outputs and leave the block as it found it; state
changes belong in ``update``. The one exception is declared: a block lists in
``output_cache`` the attributes that ``output`` fills for this firing's
``update`` to use (values computed from the inputs and the state, never the
state itself), and the check ignores those.

:func:`output_violations` checks one firing; ``Master.run(...,
check_contract=N)`` checks the first N firings of every block of a run
(``cosim run --check-contract``: all of them) and stops it at the first
violation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .block import Block, Signals


def _snapshot(value: Any) -> Any:
    """What a later comparison needs of an attribute: arrays copied, containers walked, objects by identity."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, list | tuple):
        return type(value)(_snapshot(v) for v in value)
    if isinstance(value, dict):
        return {k: _snapshot(v) for k, v in value.items()}
    if value is None or isinstance(value, bool | int | float | complex | str | bytes | np.generic):
        return value
    return ("object", id(value))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (
            isinstance(a, np.ndarray)
            and isinstance(b, np.ndarray)
            and a.shape == b.shape
            and a.dtype == b.dtype
            and bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
        )
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True  # NaN equals NaN here: unchanged
    return type(a) is type(b) and a == b


def state_of(block: Block) -> dict[str, Any]:
    """A snapshot of the block's own attributes, its declared ``output_cache`` left out."""
    cache = set(getattr(block, "output_cache", ()))
    return {k: _snapshot(v) for k, v in vars(block).items() if k not in cache}


def _outputs(y: Signals) -> dict[str, np.ndarray]:
    return {name: np.array(y[name], copy=True) for name in y}


def output_violations(block: Block, t: float, u: Signals, y: Signals) -> list[str]:
    """What one firing's ``output`` breaks of the contract: call it twice on the same inputs.

    Returns
    -------
    list of str
        Empty when the two calls wrote the same outputs and the block's
        attributes (but its ``output_cache``) are as before; otherwise one
        line per changed attribute or differing output. The outputs are left
        as the second call wrote them (the same as the first's when the
        block keeps the contract).
    """
    before = state_of(block)
    block.output(t, u, y)
    first = _outputs(y)
    block.output(t, u, y)
    second = _outputs(y)
    after = state_of(block)
    problems = [
        f"output changed {block.name}.{name}" + ("" if name in after else " (removed)")
        for name in before
        if name not in after or not _same(before[name], after[name])
    ]
    problems += [f"output set {block.name}.{name} (not in output_cache)" for name in after if name not in before]
    problems += [
        f"a second output call wrote another {block.name}.{name}"
        for name in first
        if not _same(first[name], second[name])
    ]
    return problems
