"""What a sweep shows while it runs, on stderr: one live line (``rich``) on a terminal,
or one log line per finished case (``--progress``, and off a terminal), or nothing.

The live display: one line of the cases done (of them reused from earlier sweeps),
running, failed, the elapsed time and an estimate of the time left (the mean wall time
of the cases this sweep ran, times the cases left, over the number of Dask worker
threads), cut to the terminal's width; under it the last finished case, its name first,
wrapped rather than cut."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["SweepDisplay", "duration"]


def duration(seconds: float) -> str:
    """``42 s``, ``3 min 05 s``, ``2 h 07 min``."""
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


class SweepDisplay:
    """``mode``: ``"live"``, ``"log"`` or None (nothing). ``total`` cases, ``reused`` of
    them done before this sweep started."""

    def __init__(self, mode: str | None, total: int, reused: int, stream: TextIO | None = None):
        self.mode, self.total, self.reused = mode, total, reused
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()
        self.done = reused
        self.failed = 0
        self.running = 0
        self.slots = 1
        self.walls: list[float] = []
        self.last = ""
        self._t_event = self.t0
        self._live = None
        if mode == "live":
            from rich.console import Console
            from rich.live import Live

            console = Console(file=self.stream, soft_wrap=False)
            self._live = Live(self, console=console, refresh_per_second=2, transient=True)
            self._live.start()

    def estimate(self) -> float | None:
        """Seconds left, or None before the first case this sweep ran has finished: the
        mean wall time of the cases run, times the cases left, over the worker threads,
        counted down from the last finished case."""
        left = self.total - self.done - self.failed
        if not self.walls or left <= 0:
            return None if left > 0 else 0.0
        base = sum(self.walls) / len(self.walls) * left / max(1, min(self.slots, left))
        return max(base - (time.perf_counter() - self._t_event), 0.0)

    def line(self) -> str:
        """The display as one line of text: :meth:`counts` and the last finished case."""
        return self.counts() + (f"  |  last: {self.last}" if self.last else "")

    def counts(self) -> str:
        """The first line of the live display: the counts and the times."""
        elapsed = time.perf_counter() - self.t0
        est = self.estimate()
        left = "" if est is None else f", about {duration(est)} left"
        reused = f" ({self.reused} from before)" if self.reused else ""
        return (f"sweep: {self.done}/{self.total} done{reused}, {self.running} running, {self.failed} failed, "
                f"{duration(elapsed)}{left}")

    def __rich__(self):
        from rich.console import Group
        from rich.text import Text

        head = Text(self.counts(), no_wrap=True, overflow="ellipsis")
        if not self.last:
            return head
        return Group(head, Text(f"last: {self.last}", overflow="fold"))

    def update(self, running: int, slots: int) -> None:
        self.running, self.slots = running, max(1, slots)

    def finished(self, record: dict, row: dict | None) -> None:
        """A case of this sweep ended (``record``: its ``case.json``; ``row``: its table row)."""
        self._t_event = time.perf_counter()
        self.running = max(0, self.running - 1)
        ok = record.get("status") in ("converged", "not converged")
        if ok:
            self.done += 1
        else:
            self.failed += 1
        if record.get("wall_time_s") is not None:
            self.walls.append(float(record["wall_time_s"]))
        if ok and row is not None:
            what = (f"{record['status']}, {row.get('n_fragments')} piece(s), {row.get('regime')}, "
                    f"J = {row.get('objective'):.6e}")
        else:
            what = f"FAILED: {record.get('message')}"
        wall = f", {record['wall_time_s']:.1f} s" if record.get("wall_time_s") is not None else ""
        self.last = f"{record['name']}: {what}{wall}"
        if self.mode == "log":
            n = self.done + self.failed
            est = self.estimate()
            left = "" if est is None else f", about {duration(est)} left"
            print(f"percussion: sweep [{n}/{self.total}] {self.last} "
                  f"({duration(time.perf_counter() - self.t0)} elapsed{left})", file=self.stream, flush=True)
        elif self._live is not None:
            self._live.refresh()

    def close(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None
