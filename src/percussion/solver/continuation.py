"""Alternate minimization with continuation in ``q`` (paper section 4, docs/solver.md).

For each ``q`` of the path (default 2 → 1.01), starting from the previous stage's
solution, repeat

1. **velocity step** — tangent of the concave term at ``t̃_g = max(||e_g(U)||, floor)``,
   then the exact minimizer in ``U`` of the resulting convex problem (:mod:`.velocity`);
2. **damage step** — the exact minimizer in ``β`` (:mod:`.damage`);

until ``J`` stops decreasing (relative change ≤ ``tolerance``) and the KKT residual is
small. Both steps decrease ``J`` up to the floor's slack: the tangent majorizes the
concave term and touches it wherever ``||e|| ≥ floor``, but at rigid points
(``||e|| < floor``) it lies above it by up to ``(2λ/r)(1 − r) floor^r`` per unit area,
which a step can give back (rises of 1e-7 to 4e-6 relative are seen at the end of a run); the floor
starts at ``floor_start`` (``1e-2 V/h̄``) and is multiplied by ``floor_factor`` (0.1)
each outer iteration down to ``floor_min`` (``1e-10 V/h̄``), which makes the undamaged
zones come out rigid. Every tolerance and limit is in :class:`SolverSettings`. After
every outer iteration the state is handed to ``on_iteration`` (which writes the
checkpoint, :mod:`.pool`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..discrete import DiscreteProblem
from ..functional import Functional, strain_rate_norm
from .checkpoint import SolverState
from .damage import DamageStep
from .interior_point import IPMStatus
from .kkt import kkt_residual
from .report import StartReport, start_report
from ..scenario.settings import SolverSettings
from .velocity import SolverFailure, VelocityRoute, VelocityStep

__all__ = ["SolveOutput", "initial_state", "run_continuation", "SolverFailure"]


@dataclass
class SolveOutput:
    """The end of one start: the minimizer found, its multipliers and diagnostics."""

    name: str
    U: np.ndarray
    beta: np.ndarray
    q: float
    stress: np.ndarray  # (n_points, n_strain) Σ_g
    pressure: np.ndarray  # (m,) p >= 0
    contact_reaction: np.ndarray  # (n_c,) r_N >= 0
    objective: float
    kkt: dict
    converged: bool
    iterations: int  # outer iterations, all stages
    conic_iterations: int  # interior-point factorizations and Clarabel iterations, all steps
    wall_time_s: float
    history: list
    # the local solves of the non-local moves made from this point (:mod:`.moves`), as dicts
    moves: list = field(default_factory=list)

    @property
    def report(self) -> StartReport:
        """Counts of each velocity-step route and of the degraded steps."""
        return start_report(self.history)


def initial_state(problem: DiscreteProblem, settings: SolverSettings) -> SolverState:
    """Start at ``U = U-`` (so ``e = E(U-)``) and ``β = β-``."""
    return SolverState(
        U=problem.U_before.copy(),
        beta=problem.beta_before.copy(),
        q_path=tuple(settings.q_path),
        floor=settings.floor_start,
    )


Progress = Callable[[dict], None]


def _finite_or_none(x: float):
    return float(x) if np.isfinite(x) else None


def run_continuation(
    problem: DiscreteProblem,
    settings: SolverSettings,
    state: SolverState,
    name: str = "continuation",
    on_iteration: Callable[[SolverState], None] | None = None,
    progress: Progress | None = None,
) -> SolveOutput:
    """Run (or resume) the continuation from ``state`` to the end of ``state.q_path``.

    ``on_iteration(state)`` is called after every outer iteration (to write a
    checkpoint); ``progress(record)`` receives each iteration's diagnostics: the record
    also appended to the history (stage, ``q``, ``J``, its relative change, KKT residual,
    floor, the velocity step's route, status, iterations and last residuals, the damage
    step's status)."""
    t0 = time.perf_counter() - state.elapsed_s
    functional = Functional.of(problem)
    damage = DamageStep(functional, settings.damage)
    es = problem.velocity_scale() / problem.mesh.h
    while state.stage < len(state.q_path):
        final = state.stage == len(state.q_path) - 1
        if state.stage_done:
            if final:
                break
            state.stage += 1
            state.iteration, state.stage_done = 0, False
            state.objective_previous = float("inf")
            if state.stage == state.convex_stages > 0:  # the full problem after the convex one
                state.floor, state.floor_iterations = settings.floor_start, 0
            continue
        q = state.q
        tol = settings.tolerance if final else max(settings.tolerance, settings.stage_tolerance)
        limit = settings.max_iterations if final else settings.stage_max_iterations
        # the convex stages of the 'convex' start: J without its concave term
        stage = (functional.convex() if state.stage < state.convex_stages else functional).at_q(q)
        # the floor only matters for the concave term: without it, it is reached
        no_floor = not stage.has_concave
        step = VelocityStep(stage, q, settings)
        while state.iteration < limit and not state.stage_done:
            U, beta = state.U, state.beta
            tangent = np.maximum(strain_rate_norm(problem, U), state.floor * es)
            where = f"start '{name}', stage {state.stage} (q = {q}), outer iteration {state.iteration + 1}"
            try:
                # within a stage, the previous step's duals warm-start this one
                warm = (state.cone_duals, state.inequality_duals) if state.iteration > 0 and state.cone_duals is not None else None
                # while the floor still falls, or before the final stage, the step only
                # has to point the outer iteration the right way: a looser inner tolerance
                exact = final and (_at_floor(state.floor, settings) or no_floor)
                tol_ip = None if exact else settings.interior_point.rough_tolerance
                sol = step.solve(beta, tangent, U_guess=U, warm=warm, tol=tol_ip)
                U_new, dmg, J = _damage_and_objective(stage, damage, sol, q, beta)
                if (
                    sol.route in (VelocityRoute.INTERIOR_POINT, VelocityRoute.INTERIOR_POINT_REFINED)
                    and sol.status is IPMStatus.ALMOST_SOLVED
                    and J - state.objective_previous > settings.jump * abs(state.objective_previous)
                ):
                    # the interior point stalled at its reduced tolerance and J jumped up
                    # (seen when the strain-rate costs dwarf the kinetic ones): redo the
                    # step with Clarabel, keeping the count of the discarded iterations
                    stalled = sol
                    sol = step.solve_clarabel(beta, tangent, VelocityRoute.CLARABEL_REDO)
                    sol.ip_iterations = stalled.ip_iterations
                    sol.note = f"an almost-solved interior point raised J by {(J - state.objective_previous) / abs(state.objective_previous):.1e}"
                    U_new, dmg, J = _damage_and_objective(stage, damage, sol, q, beta)
            except SolverFailure as exc:
                raise SolverFailure(f"{where}: {exc}") from None
            U, beta = U_new, dmg.beta
            _check_finite(where, U, beta, J)
            kkt = kkt_residual(stage, U, beta, q, sol.stress, sol.pressure, sol.contact_reaction, damage, settings.kkt_rigid)
            change = abs(state.objective_previous - J) / max(abs(J), 1e-300)
            state.iteration += 1
            record = {
                "stage": state.stage,
                "q": q,
                "iteration": state.iteration,
                "objective": J,
                "relative_change": float(change) if np.isfinite(change) else None,
                "kkt": kkt["total"],
                "floor": state.floor,
                "velocity_route": sol.route.value,
                "velocity_status": sol.status.value,
                "conic_iterations": sol.iterations,
                "ip_iterations": sol.ip_iterations,
                "clarabel_iterations": sol.clarabel_iterations,
                "factorization_fallbacks": sol.factorization_fallbacks,
                "primal_residual": _finite_or_none(sol.primal_residual),
                "dual_residual": _finite_or_none(sol.dual_residual),
                "gap": _finite_or_none(sol.gap),
                "velocity_note": sol.note,
                "damage_status": dmg.status.value,
                "damage_iterations": dmg.iterations,
                "time_s": time.perf_counter() - t0,
            }
            at_floor = _at_floor(state.floor, settings) or no_floor
            done = at_floor and change <= tol and (not final or kkt["total"] <= settings.kkt_tolerance)
            # a fixed point of the (deterministic) iteration: more iterations repeat it exactly
            stuck = at_floor and np.array_equal(U, state.U) and np.array_equal(beta, state.beta)
            state.U, state.beta = U, beta
            state.stress, state.pressure, state.contact_reaction = sol.stress, sol.pressure, sol.contact_reaction
            state.cone_duals, state.inequality_duals = sol.duals if sol.duals is not None else (None, None)
            state.kkt, state.objective_previous = kkt, J
            state.floor_iterations += 1
            settled = change <= settings.hold_tolerance or state.floor_iterations >= settings.hold_max_iterations
            if not state.hold_floor or settled:
                state.floor = max(state.floor * settings.floor_factor, settings.floor_min)
                state.floor_iterations = 0
            state.converged = bool(done and final)
            state.stage_done = done or stuck or (not final and state.iteration >= limit)
            state.history.append(record)
            state.elapsed_s = time.perf_counter() - t0
            if progress is not None:
                progress(record)
            if on_iteration is not None:
                on_iteration(state)
        if final:
            break
        state.stage_done = True
    if state.stress is None:
        raise SolverFailure("the continuation ran no iteration (max_iterations = 0?)")
    return SolveOutput(
        name=name,
        U=state.U,
        beta=state.beta,
        q=state.q,
        stress=state.stress,
        pressure=state.pressure,
        contact_reaction=state.contact_reaction,
        objective=state.objective_previous,
        kkt=state.kkt,
        converged=state.converged,
        iterations=len(state.history),
        conic_iterations=int(sum(h["conic_iterations"] for h in state.history)),
        wall_time_s=state.elapsed_s,
        history=list(state.history),
    )


def _at_floor(floor: float, settings: SolverSettings) -> bool:
    """The tangent floor has reached its minimum (to rounding)."""
    return floor <= settings.floor_min * (1 + 1e-9)


def _damage_and_objective(functional: Functional, damage, sol, q, beta):
    """The damage step after the velocity step ``sol`` (from ``beta``), and ``functional``
    (the stage's ``J`` at ``q``) there."""
    dmg = damage.solve(strain_rate_norm(functional.problem, sol.U), q, beta)
    return sol.U, dmg, functional.value(sol.U, dmg.beta)


def _check_finite(where: str, U, beta, J) -> None:
    for label, value in (("velocity U+", U), ("damage β+", beta), ("objective J", J)):
        if not np.all(np.isfinite(value)):
            raise SolverFailure(f"{where}: NaN or inf in the {label}; the last checkpoint holds the previous state")
