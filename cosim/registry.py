"""Block types by name, so that a study can say ``type = "PID"``.

Types come from the engine's own library, from the ``adaptive_cosim.blocks``
entry-point group (how ``controllers`` and third-party packages register
theirs without the engine importing them), or from an import path
``"package.module:Class"`` written in the study.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterable
from functools import cache
from pathlib import Path

from .block import Block
from .errors import InputError, closest

GROUP = "adaptive_cosim.blocks"
AUDIT_GROUP = "adaptive_cosim.audits"


@cache
def _entry_points() -> dict:
    return _group(GROUP)


def _group(group: str) -> dict:
    """An entry-point group by name; importlib.metadata loaded only then (an engine type needs
    none, and its import is about 20 ms of a short run's start)."""
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=group)}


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


def _import_beside(module: str, folders: Iterable[Path]):
    """``module`` imported from the first of ``folders`` that holds it (``name.py`` or a package
    ``name/``), before the rest of ``sys.path``; None if none does.

    A module of that name imported earlier from elsewhere (another study's folder) is set aside
    first, so each study gets the module beside it.
    """
    top = module.split(".")[0]
    for folder in folders:
        folder = Path(folder).resolve()
        if not ((folder / f"{top}.py").is_file() or (folder / top / "__init__.py").is_file()):
            continue
        loaded = sys.modules.get(top)
        where = getattr(loaded, "__file__", None)
        if loaded is not None and (where is None or folder not in Path(where).resolve().parents):
            for name in [m for m in sys.modules if m == top or m.startswith(top + ".")]:
                del sys.modules[name]
        sys.path.insert(0, str(folder))
        try:
            return importlib.import_module(module)
        finally:
            sys.path.remove(str(folder))
    return None


def resolve(name: str, folders: Iterable[Path] = ()) -> type[Block]:
    """The block class for a type name or ``"module:Class"`` path.

    A ``module`` is looked for in ``folders`` first (a study's own folder and
    those of the files it extends), then on ``sys.path``: a block module beside
    its study needs no ``PYTHONPATH``.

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
            found = _import_beside(module, folders)
            cls = getattr(found if found is not None else importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            where = ", ".join(str(f) for f in folders)
            raise InputError(
                f"block type '{name}' could not be imported: {exc}"
                + (f" (looked in {where}, then sys.path)" if where else "")
            ) from exc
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
    found = _group(AUDIT_GROUP)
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
