"""How a start got to its answer: counts of each velocity-step route and degraded step.

Computed from the history records of :func:`percussion.solver.continuation.run_continuation`
(which the checkpoint keeps), so a resumed start reports its whole path. A start is
*degraded* when any of its steps left the normal route: an interior-point step that fell
back to Clarabel, one redone by Clarabel after ``J`` rose, a damage step that hit its
limits short of stationarity. A step whose interior point failed without iterative
refinement and was then solved with it (``interior point, refined``) is exact, not
degraded, and is counted and named apart. Steps accepted as *almost solved* (the solver stalled at
the limit of the arithmetic below ``almost_tolerance``, short of ``tolerance``) are
counted apart: they are common at the end of a fracture run, and the KKT residual of the
answer, computed independently, says whether they matter.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from .damage import DamageStatus
from .interior_point import IPMStatus
from .velocity import VelocityRoute

__all__ = ["StartReport", "start_report", "describe_degraded"]


@dataclass
class StartReport:
    """Counts over the outer iterations of one start.

    ``routes``: velocity steps per :class:`VelocityRoute` value; ``almost_solved``:
    velocity steps whose solver stalled and returned its best iterate; ``damage_fallback``:
    damage steps finished by the projected-Newton fallback; ``damage_limit``: damage steps
    that ended short of stationarity; ``ip_iterations``: every interior-point
    factorization; ``clarabel_iterations``: every Clarabel iteration;
    ``factorization_fallbacks``: Newton matrices PARDISO rejected and qdldl factored (not
    a degraded step: the same answer, slower)."""

    velocity_steps: int = 0
    routes: dict = field(default_factory=lambda: {route.value: 0 for route in VelocityRoute})
    almost_solved: int = 0
    damage_fallback: int = 0
    damage_limit: int = 0
    ip_iterations: int = 0
    clarabel_iterations: int = 0
    factorization_fallbacks: int = 0

    @property
    def degraded(self) -> bool:
        """Any step off the normal route (see the module docstring)."""
        return bool(
            self.routes[VelocityRoute.CLARABEL_FALLBACK] or self.routes[VelocityRoute.CLARABEL_REDO] or self.damage_limit
        )

    def to_dict(self) -> dict:
        return {**asdict(self), "degraded": self.degraded}


def start_report(history: list[dict]) -> StartReport:
    """The :class:`StartReport` of a start's history records."""
    report = StartReport()
    for rec in history:
        report.velocity_steps += 1
        report.routes[VelocityRoute(rec["velocity_route"]).value] += 1
        report.almost_solved += IPMStatus(rec["velocity_status"]) is IPMStatus.ALMOST_SOLVED
        damage = DamageStatus(rec["damage_status"])
        report.damage_fallback += damage is DamageStatus.PROJECTED_NEWTON
        report.damage_limit += damage is DamageStatus.LIMIT
        report.ip_iterations += int(rec["ip_iterations"])
        report.clarabel_iterations += int(rec["clarabel_iterations"])
        report.factorization_fallbacks += int(rec.get("factorization_fallbacks", 0))  # absent in older checkpoints
    return report


def describe_degraded(report: StartReport | dict) -> str:
    """One phrase listing the degraded and almost-solved steps (empty when there are
    none), e.g. ``"3 of 30 velocity steps fell back to Clarabel, 1 accepted as almost solved"``."""
    r = report.to_dict() if isinstance(report, StartReport) else report
    n, routes = r["velocity_steps"], r["routes"]
    parts = []
    if routes[VelocityRoute.CLARABEL_FALLBACK]:
        parts.append(f"{routes[VelocityRoute.CLARABEL_FALLBACK]} of {n} velocity steps fell back to Clarabel")
    if routes[VelocityRoute.CLARABEL_REDO]:
        parts.append(f"{routes[VelocityRoute.CLARABEL_REDO]} redone by Clarabel after J rose")
    if routes.get(VelocityRoute.INTERIOR_POINT_REFINED):
        parts.append(f"{routes[VelocityRoute.INTERIOR_POINT_REFINED]} solved again with iterative refinement")
    if r["almost_solved"]:
        parts.append(f"{r['almost_solved']} accepted as almost solved")
    if r["damage_limit"]:
        parts.append(f"{r['damage_limit']} damage steps hit their limit short of stationarity")
    return ", ".join(parts)
