"""The FMU's log messages: FMI 2's variadic logger routed to its block, statuses by name."""

from __future__ import annotations

import ctypes
import logging
import weakref
from collections import deque
from typing import Any

log = logging.getLogger("cosim.fmu")

MAX_LOGGED_WARNINGS = 20  # per run; a warning on every tick must not flood the terminal
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")

# FMI 2 loggers are variadic and go through FMPy's native formatting proxy,
# which is installed once per callback struct; one dispatcher routes every
# message to its block by instance name.
BLOCKS_BY_INSTANCE: weakref.WeakValueDictionary[str, Any] = weakref.WeakValueDictionary()


def _fmi2_dispatch(env, instance_name, status, category, message) -> None:
    name = instance_name.decode("utf-8", "replace") if instance_name else ""
    block = BLOCKS_BY_INSTANCE.get(name)
    if block is not None:
        block.fmu_log.receive(status, category, message)


_FMI2_CALLBACKS = None


def fmi2_callbacks():
    """FMI 2 callbacks whose logger routes each message to its block (``BLOCKS_BY_INSTANCE``)."""
    global _FMI2_CALLBACKS
    if _FMI2_CALLBACKS is None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(_fmi2_dispatch)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(callbacks))
        _FMI2_CALLBACKS = callbacks
    return _FMI2_CALLBACKS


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
