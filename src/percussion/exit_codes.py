"""The exit codes of the ``percussion`` commands, defined once.

``percussion run`` exits with one of them; a sweep reads its cases' codes back
(:mod:`percussion.studies.runner`) and exits with the worst of them; ``calibrate`` and
``reproduce`` use the same values for the same meanings.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["ExitCode"]


class ExitCode(IntEnum):
    """What a command's exit status means."""

    OK = 0  #: converged (every case converged)
    INPUT = 2  #: bad input: a scenario, mesh, checkpoint, option or output folder refused; nothing ran
    NOT_CONVERGED = 3  #: solved but not converged: the results are written, marked ``converged: false``
    SOLVER = 4  #: the solver broke down (no result written; the last checkpoint is kept); in a sweep: a case failed
    INTERRUPTED = 130  #: interrupted (Ctrl-C); the checkpoint holds the last state saved
