"""Block types by name, so that a study can say ``type = "PID"``.

Types come from the engine's own library, from the ``adaptive_cosim.blocks``
entry-point group (how ``controllers`` and third-party packages register
theirs without the engine importing them), or from an import path
``"package.module:Class"`` written in the study.
"""

from __future__ import annotations

import importlib
from functools import cache
from importlib.metadata import entry_points

from .block import Block
from .errors import InputError, closest

GROUP = "adaptive_cosim.blocks"
AUDIT_GROUP = "adaptive_cosim.audits"


@cache
def _entry_points() -> dict:
    return {ep.name: ep for ep in entry_points(group=GROUP)}


def _builtin() -> dict[str, type[Block]]:
    from . import library
    from .fmu import FmuBlock

    types: dict[str, type[Block]] = {"FMU": FmuBlock}
    for name in ("Constant", "Step", "Sine", "Gain", "Sum", "PID", "LowPass"):
        types[name] = getattr(library, name)
    return types


def block_modules() -> list[str]:
    """The modules that registered block types live in (what a worker process may import ahead)."""
    return sorted({ep.module for ep in _entry_points().values()})


def available() -> list[str]:
    """Every registered type name."""
    return sorted({*_builtin(), *_entry_points()})


def resolve(name: str) -> type[Block]:
    """The block class for a type name or ``"module:Class"`` path.

    Raises
    ------
    InputError
        For an unknown name (with the closest registered names) or an import
        path that does not lead to a Block subclass.
    """
    builtin = _builtin()
    if name in builtin:
        return builtin[name]
    if name in _entry_points():
        cls = _entry_points()[name].load()
    elif ":" in name:
        module, _, attr = name.partition(":")
        try:
            cls = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise InputError(f"block type '{name}' could not be imported: {exc}") from exc
        except Exception as exc:  # noqa: BLE001 - the user's module failed while importing: say so, no traceback
            raise InputError(
                f"block type '{name}': importing module '{module}' raised {type(exc).__name__}: {exc}"
            ) from exc
    else:
        raise InputError(f"unknown block type '{name}'" + closest(name, available()))
    if not (isinstance(cls, type) and issubclass(cls, Block)):
        raise InputError(f"block type '{name}' is not a cosim Block subclass")
    return cls


def resolve_audit(name: str):
    """A storage-function audit by entry-point name (group ``adaptive_cosim.audits``) or
    ``"module:function"``; it is called as ``audit(log, name, spec) -> Verdict``.

    Raises
    ------
    InputError
        For an unknown name, with the registered names.
    """
    found = {ep.name: ep for ep in entry_points(group=AUDIT_GROUP)}
    if name in found:
        return found[name].load()
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise InputError(f"audit type '{name}' could not be imported: {exc}") from exc
        except Exception as exc:  # noqa: BLE001 - the user's module failed while importing: say so, no traceback
            raise InputError(
                f"audit type '{name}': importing module '{module}' raised {type(exc).__name__}: {exc}"
            ) from exc
    raise InputError(f"unknown audit type '{name}'" + closest(name, found))
