"""adaptive-cosim's co-simulation engine.

FMU plants stepped through FMPy beside Python blocks on a fixed-step
multi-rate master, every signal recorded, studies defined in TOML files.
The engine knows nothing about robots: ``controllers`` builds on it, never
the other way round.
"""

from .block import Block, Port, RunContext, Signals
from .diagram import BuiltDiagram, Diagram
from .errors import (
    CosimError,
    DiagramError,
    FmuLoadError,
    FmuStatusError,
    InputError,
    NonFiniteSignal,
    RunError,
    StudyError,
)
from .fmu import FmuBlock, open_fmu
from .master import Master
from .recorder import Log, Recorder, load_log

__all__ = [
    "Block",
    "BuiltDiagram",
    "CosimError",
    "Diagram",
    "DiagramError",
    "FmuBlock",
    "FmuLoadError",
    "FmuStatusError",
    "InputError",
    "Log",
    "Master",
    "NonFiniteSignal",
    "Port",
    "Recorder",
    "RunContext",
    "RunError",
    "Signals",
    "Study",
    "StudyError",
    "StudyResult",
    "load_log",
    "load_study",
    "open_fmu",
    "run",
]
__version__ = "0.1.0"

# Imported when first used: ``import cosim`` (and every block module) stays light.
_LAZY = {
    "Study": ("study", "Study"),
    "load_study": ("study", "load_study"),
    "StudyResult": ("results", "StudyResult"),
    "run": ("runner", "run"),
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attribute = _LAZY[name]
        value = getattr(importlib.import_module(f".{module}", __name__), attribute)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
