"""``python -m cosim`` is the ``cosim`` command."""

import sys

from .cli import main


def _forget_handled_interrupt() -> None:
    """Clear CPython's record of an unhandled Ctrl-C once ``main`` has handled it.

    A KeyboardInterrupt raised while C code evaluates Python source (a nested
    ``PyRun_*`` call, as some extension modules make while a run starts) marks
    the interpreter as ending by an unhandled Ctrl-C, even when the run catches
    it, writes its summary and returns 1. Under ``python -m`` (this command),
    ``Py_RunMain`` then kills the finished process with SIGINT: exit status -2
    instead of 1, about one Ctrl-C in 20 at a case's first tick. ``main``
    handles every interrupt, so the record is cleared (a private CPython
    variable: where it is absent, nothing is done).
    """
    try:
        import ctypes

        ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value = 0
    except (ImportError, ValueError, AttributeError):
        pass


code = main()
_forget_handled_interrupt()
sys.exit(code)
