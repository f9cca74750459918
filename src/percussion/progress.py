"""What a run shows while it solves, on **stderr** (stdout carries only the result line).

Each outer iteration of each start sends a record (``solver.continuation``): its start,
stage, ``q``, iteration, ``J``, relative change, KKT residual, conic iterations, route.
:class:`Progress` shows them one of two ways:

- ``live`` (stderr is a terminal): one line, redrawn in place by ``rich``: the elapsed
  time, the start that reported last with its stage ``k/n``, ``q``, iteration, ``J`` and
  KKT residual, and every other start's stage ``k/n``; the line is removed when the run
  ends (the result line follows on stdout);
- ``log`` (``--progress``, or stderr not a terminal with ``--progress``): one line per
  outer iteration, ``percussion: [start] stage k/n q=... it ... J=... dJ/J=... KKT=...
  conic it ... t=...s [flags]``.

``n`` is the number of stages of that start's path (:func:`stage_counts`: the
continuation has ``len(q_path)``, ``direct`` and ``homotopy`` one, ``convex`` two); a
start it does not know (``restart``) shows ``stage k``.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress", "stage_counts", "log_line", "live_line"]


def stage_counts(q_path) -> dict[str, int]:
    """Stages of each start's path for the continuation ``q_path`` (as
    :func:`percussion.solver.start_state` sets them up)."""
    import numpy as np

    from .scenario.settings import STARTS
    from .solver import SolverState, start_state

    blank = SolverState(U=np.zeros(0), beta=np.zeros(0), q_path=())
    return {name: len(start_state(name, blank, tuple(q_path)).q_path) for name in STARTS}


def _stage(rec: dict, counts: dict[str, int]) -> str:
    if "move" in rec:  # a local solve of the non-local moves (solver.moves): its index
        return f"1/1 move {rec['move'] + 1}"
    n = counts.get(rec["start"])
    return f"{rec['stage'] + 1}/{n}" if n else f"{rec['stage'] + 1}"


def _flags(rec: dict) -> list[str]:
    from .solver.damage import DamageStatus
    from .solver.interior_point import IPMStatus
    from .solver.velocity import VelocityRoute

    route = rec["velocity_route"]
    flags = [] if route in (VelocityRoute.INTERIOR_POINT, VelocityRoute.CLARABEL) else [route]
    if rec["velocity_status"] == IPMStatus.ALMOST_SOLVED:
        flags.append("almost solved")
    if rec["damage_status"] == DamageStatus.LIMIT:
        flags.append("damage step at its limit")
    return flags


def log_line(rec: dict, counts: dict[str, int]) -> str:
    """One outer iteration as a log line."""
    change = rec["relative_change"]
    change = "     -   " if change is None else f"{change:9.2e}"
    flags = _flags(rec)
    return (
        f"percussion: [{rec['start']}] stage {_stage(rec, counts)} q={rec['q']:<5g} it {rec['iteration']:3d}  "
        f"J={rec['objective']:.6e}  dJ/J={change}  KKT={rec['kkt']:.1e}  conic it {rec['conic_iterations']:3d}  "
        f"t={rec['time_s']:6.1f}s" + (f"  [{', '.join(flags)}]" if flags else "")
    )


def live_line(latest: dict, last: dict[str, dict], counts: dict[str, int], elapsed: float) -> str:
    """The live line: elapsed time, the latest record in full, the other starts' stages."""
    head = (
        f"{elapsed:6.1f} s  {latest['start']} stage {_stage(latest, counts)} q={latest['q']:g} "
        f"it {latest['iteration']}  J={latest['objective']:.6e}  KKT={latest['kkt']:.1e}"
    )
    others = [f"{name} {_stage(rec, counts)}" for name, rec in last.items() if name != latest["start"]]
    return head + ("  |  " + ", ".join(others) if others else "")


class Progress:
    """A ``progress`` callback for :func:`percussion.solve` (``mode`` ``"live"`` or
    ``"log"``, module docstring); :meth:`close` ends the live line."""

    def __init__(self, q_path, mode: str, stream: TextIO | None = None):
        if mode not in ("live", "log"):
            raise ValueError(f"mode must be 'live' or 'log', got {mode!r}")
        self.mode = mode
        self.stream = sys.stderr if stream is None else stream
        self.counts = stage_counts(q_path)
        self.last: dict[str, dict] = {}
        self.t0 = time.perf_counter()
        self._live = None

    def __call__(self, rec: dict) -> None:
        self.last[rec["start"]] = rec
        if self.mode == "log":
            print(log_line(rec, self.counts), file=self.stream, flush=True)
            return
        from rich.text import Text

        text = Text(live_line(rec, self.last, self.counts, time.perf_counter() - self.t0), no_wrap=True,
                    overflow="ellipsis")
        if self._live is None:
            from rich.console import Console
            from rich.live import Live

            console = Console(file=self.stream, force_terminal=True, highlight=False)
            self._live = Live(text, console=console, auto_refresh=False, transient=True, redirect_stdout=False,
                              redirect_stderr=False)
            self._live.start()
        self._live.update(text, refresh=True)

    def close(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
