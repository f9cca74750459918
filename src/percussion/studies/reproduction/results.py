"""What the report is built from: the plan of the studies and their finished cases.

:class:`Plan` says which cases the reproduction runs (the bars' mesh and speeds, the
mesh-objectivity sizes, the ring's and the slab's element sizes); :data:`FULL` and
:data:`QUICK` are the two of ``percussion reproduce``. :class:`Results` holds, for every
planned case, a :class:`Case`: its ``summary.json`` as a dict (None when it failed) and
its folder (None for a hand-written fixture). The report (:mod:`.report`) and the claims
(:mod:`.claims_table`) read only these, so they can be tested on fixture summaries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..claims import HEAVY_VELOCITIES, LIGHT_VELOCITIES

__all__ = ["Plan", "FULL", "QUICK", "Case", "Results", "SETS", "BARS", "SCENARIOS"]

SETS = ("printed", "calibrated")
BARS = ("heavy", "light")
SCENARIOS = {("heavy", "printed"): "falling-bar", ("heavy", "calibrated"): "falling-bar-calibrated",
             ("light", "printed"): "falling-bar-light", ("light", "calibrated"): "falling-bar-light-calibrated"}


@dataclass(frozen=True)
class Plan:
    """The cases of one reproduction. Sizes are ``mesh.size`` values (mm); ``ring_size``
    and ``slab_size`` None: the built-in scenario's own (the paper's size); ``ring``,
    ``slab``: whether to run them; empty speeds or sizes: that study is not run;
    ``sets``: ``--set`` lines for every case (solver settings)."""

    name: str
    bar_size: float = 20.0
    heavy_velocities: tuple[float, ...] = HEAVY_VELOCITIES
    light_velocities: tuple[float, ...] = HEAVY_VELOCITIES
    objectivity_sizes: tuple[float, ...] = (20.0, 10.0)
    objectivity_ring_sizes: tuple[float, ...] = (20.0, 10.0)
    ring_size: float | None = None
    slab_size: float | None = None
    ring: bool = True
    slab: bool = True
    sets: tuple[str, ...] = ()

    def velocities(self, bar: str) -> tuple[float, ...]:
        return self.heavy_velocities if bar == "heavy" else self.light_velocities

    def has(self, bar: str, v: float) -> bool:
        return any(math.isclose(v, u, rel_tol=1e-9) for u in self.velocities(bar))

    def describe(self) -> str:
        ring = "its scenario's size (5 mm, the paper's)" if self.ring_size is None else f"size {self.ring_size:g} mm"
        slab = "its scenario's size (3.63 mm, the paper's)" if self.slab_size is None else f"size {self.slab_size:g} mm"
        ring, slab = (ring if self.ring else "(not run)"), (slab if self.slab else "(not run)")
        sizes = lambda xs: ", ".join(f"{x:g}" for x in xs) or "none"  # noqa: E731
        nx, ny = round(4000 / self.bar_size), round(200 / self.bar_size)
        return (f"bars on {nx} × {ny} elements (h̄ = {self.bar_size:g} mm), heavy at "
                f"{sizes(self.heavy_velocities)} m/s, light at {sizes(self.light_velocities)} m/s; mesh objectivity on "
                f"h̄ = {sizes(self.objectivity_sizes)} mm (bar) and sizes {sizes(self.objectivity_ring_sizes)} mm (ring); the ring at {ring}, the slab at "
                f"{slab}" + (f"; every case with {', '.join(self.sets)}" if self.sets else ""))


FULL = Plan("full", objectivity_sizes=(20.0, 10.0, 5.0))
QUICK = Plan("quick", bar_size=40.0, light_velocities=LIGHT_VELOCITIES, objectivity_sizes=(40.0, 20.0),
             objectivity_ring_sizes=(40.0, 20.0), ring_size=20.0, slab_size=19.05)


@dataclass
class Case:
    """One case: ``summary`` (``summary.json``; None when it failed), ``folder`` (its
    files; None for a fixture), ``status`` and ``message`` (``case.json``), the case's
    wall time."""

    summary: dict | None
    folder: Path | None = None
    status: str = "converged"
    message: str = ""
    wall_time_s: float | None = None


@dataclass
class Results:
    """Every planned case: ``bars[(set, bar, U- m/s)]``, ``ring[size]`` (the ring at
    ``plan.ring_size``, key None for the scenario's own), ``slab``, the mesh-objectivity
    study (:class:`~percussion.studies.objectivity.Objectivity`), and ``timing`` (what
    :func:`~.run.reproduce` measured: wall time, cases run and kept, the machine)."""

    plan: Plan
    bars: dict = field(default_factory=dict)
    ring: Case | None = None
    slab: Case | None = None
    objectivity: object | None = None
    timing: dict = field(default_factory=dict)

    def bar(self, parameters: str, bar: str, v: float) -> Case | None:
        for (p, b, u), c in self.bars.items():
            if p == parameters and b == bar and math.isclose(u, v, rel_tol=1e-9):
                return c
        return None

    def summaries(self, parameters: str) -> dict:
        """``{(bar, U-): summary or None}`` of one parameter set: the input of
        :func:`percussion.studies.claims.score`."""
        return {(b, u): c.summary for (p, b, u), c in self.bars.items() if p == parameters}
