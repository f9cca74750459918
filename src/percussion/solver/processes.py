"""Worker processes of the solver: how they are started and how they end with their parent.

The solver is numpy-bound Python, so its parallel work (the starts) runs in processes,
forked where the platform allows it (the problem is then shared, not pickled).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import signal
import sys

__all__ = ["die_with_parent", "fork_context"]


def die_with_parent() -> None:
    """Ask the kernel to kill this process when its parent dies (Linux ``prctl``
    ``PR_SET_PDEATHSIG``): a parent killed with SIGKILL cannot terminate its workers, and
    without this they would compute on, holding the parent's pipes, until their next event."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # the callers' own parent checks remain


def fork_context():
    """The ``fork`` multiprocessing context where there is one, else ``spawn``."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")
