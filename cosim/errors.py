"""The engine's error hierarchy.

Two families decide the CLI's exit code: :class:`InputError` (bad input,
rejected before anything ran: exit 2) and :class:`RunError` (the run started
and failed: an FMU error, a non-finite signal, an interrupt: exit 1).
"""

from __future__ import annotations

from collections.abc import Iterable


class CosimError(Exception):
    """Base class of every error the engine raises on purpose."""

    exit_code = 1


class InputError(CosimError):
    """A study, FMU or diagram was rejected before running."""

    exit_code = 2


class StudyError(InputError):
    """A study file is invalid (unknown key, wrong type, bad reference)."""


class FmuLoadError(InputError):
    """An FMU file is missing, malformed, unsafe or unusable here."""


class BuildError(InputError):
    """A plant FMU could not be built from its sources."""


class DiagramError(InputError):
    """Blocks and wires do not form a valid diagram."""


class RunError(CosimError):
    """A run started and then failed.

    Parameters
    ----------
    message
        What went wrong.
    tick, time
        Where the run stopped (None if before the first tick).
    """

    exit_code = 1

    def __init__(self, message: str, tick: int | None = None, time: float | None = None):
        super().__init__(message)
        self.tick = tick
        self.time = time


class FmuStatusError(RunError):
    """An FMU call returned Discard, Error or Fatal."""


class NonFiniteSignal(RunError):
    """A signal became NaN or infinite."""


class Interrupted(RunError):
    """The user stopped the run (Ctrl-C)."""


class RecorderError(RunError):
    """Writing a log part failed (disk full, folder removed): the part and its time range named."""


class LogDamaged(InputError):
    """A log folder's parts are missing, added, changed, truncated, doubled or out of order."""


def closest(name: str, candidates: Iterable[str], n: int = 3) -> str:
    """Return a hint naming the valid names closest to a misspelt one.

    Parameters
    ----------
    name
        The name that was not found.
    candidates
        The valid names.
    n
        How many suggestions at most.

    Returns
    -------
    str
        ``"; did you mean 'a' or 'b'?"``, or the list of valid names when none
        is close, or ``""`` when there are no candidates.
    """
    candidates = sorted(set(candidates))
    if not candidates:
        return ""
    folded = {c.lower(): c for c in candidates}
    import difflib  # only when a name is wrong

    near = [folded[m] for m in difflib.get_close_matches(name.lower(), list(folded), n=n, cutoff=0.6)]
    if near:
        return "; did you mean " + " or ".join(f"'{c}'" for c in near) + "?"
    shown = ", ".join(candidates[:12]) + (", ..." if len(candidates) > 12 else "")
    return f"; valid names: {shown}"


class FmuInitError(InputError):
    """An FMU rejected its parameters or start values at initialization."""
