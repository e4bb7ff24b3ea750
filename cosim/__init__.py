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
    "StudyError",
    "load_log",
    "open_fmu",
]
__version__ = "0.1.0"
