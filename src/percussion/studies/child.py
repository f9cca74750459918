"""``python -m percussion.studies.child PARENT_PID run ...``: ``percussion run`` as the
child process of one sweep case (:mod:`.runner`), killed by the kernel when the thread
that started it dies (Linux ``PR_SET_PDEATHSIG``; elsewhere nothing), so that a lost
Dask worker leaves no case computing on. ``PARENT_PID`` is the worker's process id: a
worker gone before the request took effect ends the child at once."""

from __future__ import annotations

import ctypes
import os
import signal
import sys


def _die_with_parent(parent: int) -> None:
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:
        os._exit(1)


def main(argv: list[str]) -> int:
    _die_with_parent(int(argv[0]))
    from ..cli import main as cli_main

    return cli_main(argv[1:])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
