"""No orphaned sweep workers: a process that imports this gets SIGTERM when its parent ends.

A sweep's pool forks its workers from a server process (multiprocessing's
"forkserver"). When the sweep is killed (SIGKILL: no handler of ours runs),
neither the server nor the workers notice: they would sit on the machine for
good. Linux's ``PR_SET_PDEATHSIG`` has the kernel signal a process when its
parent ends, so the sweep's death ends the server, whose death ends the
workers. The server imports this module as its preload; each worker calls
:func:`die_with_parent` when it starts. Elsewhere than Linux it does nothing.
"""

from __future__ import annotations

import ctypes
import signal
import sys

_PR_SET_PDEATHSIG = 1


def die_with_parent() -> bool:
    """Ask the kernel for SIGTERM when this process's parent ends; whether it was set."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        return ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM)) == 0
    except (OSError, AttributeError):
        return False


die_with_parent()  # on import: the forkserver preloads this module
