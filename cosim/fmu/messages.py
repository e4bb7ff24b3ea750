"""The FMU's log messages: FMI 2's variadic logger routed to its block, statuses by name."""

from __future__ import annotations

import ctypes
import logging
from collections import deque

log = logging.getLogger("cosim.fmu")

MAX_LOGGED_WARNINGS = 20  # per run; a warning on every tick must not flood the terminal
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


def _fmi2_dispatch(env, instance_name, status, category, message) -> None:
    """Every FMI 2 message, formatted by FMPy's native proxy: to the log its block's callbacks name."""
    if env:
        log = ctypes.cast(env, ctypes.POINTER(ctypes.py_object)).contents.value
        log.receive(status, category, message)


_FMI2_LOGGER = None  # the one C function for FMPy's proxy, which keeps a single static logger per process


class Fmi2Callbacks:
    """One FMI 2 block's callback functions, owned by the block for its instance's life.

    FMI 2 loggers are variadic: FMPy's native proxy (``addLoggerProxy``)
    formats each message and calls one Python function, the same for every
    instance (the proxy keeps a single static logger). That function finds the
    message's log from the ``componentEnvironment`` pointer the FMU passes
    back, which here points at this block's :class:`MessageLog`: no registry
    of instances anywhere.
    """

    def __init__(self, log: MessageLog):
        global _FMI2_LOGGER
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        if _FMI2_LOGGER is None:
            _FMI2_LOGGER = fmi2CallbackLoggerTYPE(_fmi2_dispatch)
        self._log = ctypes.py_object(log)  # kept alive with the callbacks: the FMU holds its address
        self.functions = fmi2CallbackFunctions()
        self.functions.logger = _FMI2_LOGGER
        self.functions.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.functions.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.functions.componentEnvironment = ctypes.addressof(self._log)
        addLoggerProxy(ctypes.byref(self.functions))


class MessageLog:
    """The last messages of one FMU instance; warnings and errors also go to the ``cosim.fmu`` logger.

    A warning on every tick is counted, and only the first ``MAX_LOGGED_WARNINGS`` are printed.
    """

    def __init__(self, name: str, keep: int = 100):
        self.name = name
        self.lines: deque[str] = deque(maxlen=keep)
        self.warnings_logged = 0

    def clear(self) -> None:
        self.lines.clear()
        self.warnings_logged = 0

    def receive(self, status: int, category: bytes | None, message: bytes | None) -> None:
        """One message from the FMU's logger callback."""
        text = (message or b"").decode("utf-8", "replace")
        self.lines.append(f"[{status_name(status)}] {text}")
        if status == 1:
            self.warnings_logged += 1
            if self.warnings_logged <= MAX_LOGGED_WARNINGS:
                log.warning("FMU %s: %s", self.name, text)
            if self.warnings_logged == MAX_LOGGED_WARNINGS:
                log.warning("FMU %s: further warnings this run are counted, not printed", self.name)
        elif status >= 2:
            log.error("FMU %s: %s", self.name, text)
        else:
            log.debug("FMU %s: %s", self.name, text)

    def tail(self) -> str:
        """The last 20 messages, to append to an error (empty if there are none)."""
        if not self.lines:
            return ""
        return "\nFMU log:\n  " + "\n  ".join(list(self.lines)[-20:])


def status_name(status: int) -> str:
    """An FMI status by name (``Discard``), or its number if it is not one."""
    return _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
