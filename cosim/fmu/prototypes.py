"""FMPy's FMU classes with their C function prototypes worked out once per class, not per instance.

FMPy sets each FMI function's ``argtypes`` and ``restype`` from its Python
wrapper's type hints every time an FMU is loaded: ``inspect`` over every
member and a signature per function, about 3 ms an instance here, paid by
every case of a study and every run of a sweep. The hints belong to the class,
so :func:`fmpy_class` gives subclasses that let FMPy do it for their first
instance and then give later instances the same prototypes, function by
function, from that instance's table (``tests/test_fmu_prototypes.py`` checks
them against FMPy's own).
"""

from __future__ import annotations

from functools import cache
from typing import Any


class _PrototypesOnce:
    """Mixin before an FMPy FMU class: its ``_loadFunctions`` runs once per class."""

    _prototypes: dict[str, tuple[Any, Any, Any]] | None = None

    def _loadFunctions(self) -> None:  # noqa: N802 - FMPy's name
        table = type(self)._prototypes
        if table is None:
            super()._loadFunctions()
            type(self)._prototypes = {
                name: (function.argnames, function.argtypes, function.restype)
                for name, function in self._functions.items()
            }
            return
        for name, (argnames, argtypes, restype) in table.items():
            function = getattr(self.dll, name)  # FMI 2 and 3 export the functions under these names
            function.argnames, function.argtypes, function.restype = argnames, argtypes, restype
            self._functions[name] = function


@cache
def fmpy_class(version: int, model_exchange: bool) -> type:
    """FMPy's ``FMU2Slave``, ``FMU2Model``, ``FMU3Slave`` or ``FMU3Model``, loading its prototypes once.

    The subclass keeps FMPy's class name, which FMPy reads to choose the FMI
    version's function prefix.
    """
    if version == 2:
        from fmpy.fmi2 import FMU2Model, FMU2Slave

        base = FMU2Model if model_exchange else FMU2Slave
    elif version == 3:
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        base = FMU3Model if model_exchange else FMU3Slave
    else:
        raise ValueError(f"FMI version {version}: 2 or 3")
    return type(base.__name__, (_PrototypesOnce, base), {"__module__": __name__, "_prototypes": None})
