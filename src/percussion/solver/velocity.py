"""The velocity step: ``U+`` for a fixed damage, as one convex cone program.

With ``β`` fixed, the only non-convex part of ``J`` is its concave term. Each term of
the functional (:mod:`percussion.functional.terms`) gives its part of the step: the
terms quadratic in ``U`` (kinetic, contact, external work) their ``½UᵀAU + bᵀU``, the
terms of ``t = ||e||`` their per-point cone form ``φ_g(t) = a_g t + b_g t^q`` (the
concave term by its tangent at the current strain-rate norms ``t̃_g``, a majorizer that
touches at ``t = t̃``: the convex–concave procedure). The step then minimizes, exactly,
the convex problem

``½UᵀAU + bᵀU + Σ_g φ_g(t_g)``

over ``U`` (free dofs) and ``t_g ≥ ||e_g(U)||`` (second-order cones), subject to
``mean div(U + U-) ≥ 0`` per cell and ``U·N ≤ 0`` at the contact nodes. Everything is
nondimensionalized (velocities by ``V``, strain rates by ``V/h̄``, ``J`` by ``ρV²|Ω|``)
and built once per ``q``.

Two solvers (``method``): the structured interior-point method of
:mod:`.interior_point` (the default), with Clarabel as its fallback; or Clarabel alone,
given the same problem as a conic program with power cones ``(s_g, 1, t_g) ∈ K_pow(1/q)``
for ``s_g ≥ t_g^q``.

The duals give the multipliers of the discrete problem: the percussion stress ``Σ_g``
at each Gauss point (``[Σxx, Σyy, √2 Σxy]``, eq. 18 without the pressure), the cell
pressure ``p ≥ 0`` (eq. 22) and the nodal contact reaction ``r_N ≥ 0`` (eq. 21).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import clarabel
import numpy as np
import scipy.sparse as sp

from .. import operators as op
from ..discrete import DiscreteProblem
from ..functional import Functional, as_functional
from .interior_point import ConeQP, ConeQPSolver, IPMFailure, IPMStatus
from ..scenario.settings import ClarabelSettings, SolverSettings

__all__ = ["VelocityStep", "VelocitySolution", "VelocityRoute", "SolverFailure"]


class SolverFailure(RuntimeError):
    """The inner conic solver did not reach a usable solution."""


class VelocityRoute(StrEnum):
    """Which solver gave a velocity step, and why."""

    INTERIOR_POINT = "interior point"  # the structured method (the default)
    INTERIOR_POINT_REFINED = "interior point, refined"  # it failed; solved again with refinement
    CLARABEL = "clarabel"  # velocity_solver = "clarabel": the general solver by choice
    CLARABEL_FALLBACK = "clarabel fallback"  # the interior point failed
    CLARABEL_REDO = "clarabel redo"  # an almost-solved interior point made J rise


@dataclass
class VelocitySolution:
    """A velocity step's minimizer, its multipliers and how it was reached.

    ``status`` is that of the solver that gave ``U`` (Clarabel's ``Solved`` and
    ``AlmostSolved`` map onto the same enum); ``ip_iterations`` counts every
    interior-point factorization made for this step, a failed or discarded attempt
    included, ``clarabel_iterations`` Clarabel's iterations (all its retries),
    ``factorization_fallbacks`` the Newton matrices PARDISO rejected (not positive
    definite to its pivoting) that qdldl factored instead (correct, but slow in 3-D); the
    residuals are the relative primal and dual residuals and gap of the solver's last
    iterate; ``note`` says why a fallback was taken."""

    U: np.ndarray  # (dim n,) velocity after
    stress: np.ndarray  # (n_points, n_strain) Σ_g from the conic duals
    pressure: np.ndarray  # (m,) P0 pressure p >= 0
    contact_reaction: np.ndarray  # (n_c,) r_N >= 0 (nodal percussion)
    route: VelocityRoute
    status: IPMStatus
    ip_iterations: int = 0
    clarabel_iterations: int = 0
    factorization_fallbacks: int = 0
    primal_residual: float = float("nan")
    dual_residual: float = float("nan")
    gap: float = float("nan")
    note: str = ""
    # the scaled duals of the structured method (cones (ng, 1 + n_strain), inequalities), to warm-start
    # the next step; None when Clarabel solved it
    duals: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def iterations(self) -> int:
        """Every conic iteration of the step, both solvers together."""
        return self.ip_iterations + self.clarabel_iterations


class VelocityStep:
    """Prepared conic program of the velocity step of ``functional`` (a
    :class:`Functional`, or a problem: its whole ``J``) for one exponent ``q``; the
    solvers' tolerances and limits come from ``settings`` (:class:`SolverSettings`)."""

    def __init__(self, functional: Functional | DiscreteProblem, q: float, settings: SolverSettings | None = None) -> None:
        settings = settings or SolverSettings()  # its velocity_solver checked where it was built
        self.functional = as_functional(functional, float(q))
        self.problem = problem = self.functional.problem
        self.q = float(q)
        mat = problem.material
        self.V = problem.velocity_scale()
        self.h = problem.mesh.h
        self.es = self.V / self.h
        self.Js = mat.rho * self.V**2 * problem.measure
        self.nf, self.ng = problem.free_dofs.size, problem.rule.n_points
        self.cone_size = 1 + problem.n_strain  # (t_g, e_g): 4 in 2-D, 7 in 3-D
        self.power = self.q > 1.0
        self.settings = settings
        self.method = settings.velocity_solver
        self.qp = self._cone_qp()
        self._ipm: ConeQPSolver | None = None
        self._clarabel_ready = False

    def _cone_qp(self) -> ConeQP:
        """The step as the structured problem of :mod:`.interior_point` (same scaling)."""
        p = self.problem
        V, es, Js, h = self.V, self.es, self.Js, self.h
        n2 = p.U_before.size
        clamped = np.zeros(n2, dtype=bool)
        clamped[p.clamped_dofs] = True
        K, g = self.functional.velocity_quadratic()  # ½UᵀKU + gᵀU of the terms quadratic in U
        D = p.mean_divergence
        C = p.contact_operator
        nodes = p.contact_nodes
        return ConeQP(
            P=((V**2 / Js) * K).tocsr(),
            c=(V / Js) * g,
            E=((V / (2 * es)) * p.strain_rate).tocsr(),
            f=(p.strain_rate @ p.U_before).reshape(self.ng, -1) / (2 * es),
            E_local=(V / (2 * es)) * op.strain_rate_local(p.rule),
            cell_dofs=op.cell_dofs(p.mesh.cells, p.dim),
            G=sp.vstack([h * D, -C], format="csr"),
            h=np.concatenate([(h / V) * (D @ p.U_before), np.zeros(C.shape[0])]),
            G_cell=h * op.mean_divergence_local(p.rule),
            G_node=-p.contact_normals,
            node_dofs=p.dim * nodes[:, None] + np.arange(p.dim)[None, :],
            clamped=clamped,
            q=self.q,
        )

    def _prepare_clarabel(self) -> None:
        """The same step as a general conic program for Clarabel (built on first use)."""
        if self._clarabel_ready:
            return
        problem = self.problem
        V, es, h = self.V, self.es, self.h
        free = problem.free_dofs
        nf, ng = self.nf, self.ng
        nvar = nf + ng * (2 if self.power else 1)
        self.nvar = nvar

        # quadratic part: the structured problem's ρM + MΓ and linear term, on the free dofs
        P = sp.block_diag([self.qp.P.tocsc()[free][:, free], sp.csc_matrix((nvar - nf, nvar - nf))], format="csc")
        self.P = sp.triu(P, format="csc")
        self.c_u = self.qp.c[free]

        B = problem.strain_rate.tocsc()[:, free]
        D = problem.mean_divergence.tocsc()[:, free]
        C = problem.contact_operator.tocsc()[:, free]
        m, nc = D.shape[0], C.shape[0]

        # nonnegative cone: cells' mean divergence, then contact (−U·N ≥ 0)
        A_div = sp.hstack([-h * D, sp.csc_matrix((m, nvar - nf))])
        b_div = (h / V) * (problem.mean_divergence @ problem.U_before)
        A_con = sp.hstack([C, sp.csc_matrix((nc, nvar - nf))])
        b_con = np.zeros(nc)
        # second-order cones (t̂_g, ê_g) of size 1 + n_strain, ê = B(V û + U-)/(2 es)
        nk = self.cone_size
        Be = (-(V / (2 * es)) * B).tocsr()
        be = (problem.strain_rate @ problem.U_before) / (2 * es)
        soc_rows = np.arange(nk * ng).reshape(ng, nk)
        rows_t = sp.csr_matrix((-np.ones(ng), (soc_rows[:, 0], nf + np.arange(ng))), shape=(nk * ng, nvar))
        e_rows = soc_rows[:, 1:].ravel()
        Be_full = sp.csr_matrix(
            (Be.data, Be.indices, _expand_indptr(Be.indptr, e_rows, nk * ng)), shape=(nk * ng, nf)
        )
        A_soc = (rows_t + sp.hstack([Be_full, sp.csr_matrix((nk * ng, nvar - nf))])).tocsc()
        b_soc = np.zeros(nk * ng)
        b_soc[e_rows] = be
        blocks_A, blocks_b = [A_div, A_con, A_soc], [b_div, b_con, b_soc]
        cones = [clarabel.NonnegativeConeT(m + nc)] + [clarabel.SecondOrderConeT(nk)] * ng
        if self.power:
            # power cones (ŝ_g, 1, t̂_g): ŝ^(1/q) ≥ |t̂|
            pr = np.arange(3 * ng).reshape(ng, 3)
            rows = np.concatenate([pr[:, 0], pr[:, 2]])
            cols = np.concatenate([nf + ng + np.arange(ng), nf + np.arange(ng)])
            A_pow = sp.csc_matrix((-np.ones(2 * ng), (rows, cols)), shape=(3 * ng, nvar))
            b_pow = np.zeros(3 * ng)
            b_pow[pr[:, 1]] = 1.0
            blocks_A.append(A_pow)
            blocks_b.append(b_pow)
            cones += [clarabel.PowerConeT(1.0 / self.q)] * ng
        self.A = sp.vstack(blocks_A, format="csc")
        self.b = np.concatenate(blocks_b)
        self.cones = cones
        self.n_nonneg = (m, nc)
        self.settings_clarabel = self.clarabel_settings()
        self._clarabel_ready = True

    def clarabel_settings(self, changes=()) -> "clarabel.DefaultSettings":
        """Clarabel's settings from :class:`ClarabelSettings`, with ``changes`` (pairs of
        setting name and value) applied."""
        ours: ClarabelSettings = self.settings.clarabel
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = ours.tolerance
        settings.max_iter = ours.max_iterations
        settings.max_threads = 1
        for key, value in changes:
            setattr(settings, key, value)
        return settings

    def point_costs(self, beta: np.ndarray, tangent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled ``(a_g, b_g)`` of ``φ_g(t̂) = a_g t̂ + b_g t̂^q`` at each Gauss point: the
        terms' cone forms (:meth:`Functional.point_costs`) with the weights ``w_g/(ρV²|Ω|)``
        and ``t = (V/h̄) t̂``."""
        return self.functional.point_costs(beta, tangent, self.problem.weights / self.Js, self.es)

    def linear_cost(self, beta: np.ndarray, tangent: np.ndarray) -> np.ndarray:
        """Clarabel's linear objective for damage ``β`` and tangent points ``t̃_g``."""
        a, b = self.point_costs(beta, tangent)
        if self.power:
            return np.concatenate([self.c_u, a, b])
        return np.concatenate([self.c_u, a + b])

    def solve(self, beta: np.ndarray, tangent: np.ndarray, U_guess: np.ndarray | None = None, warm=None, tol=None) -> VelocitySolution:
        """The exact minimizer of the convexified step, by the structured interior-point
        method started from ``U_guess`` (default ``U-``) and the duals ``warm`` of the
        previous step (see :meth:`ConeQPSolver.solve`) to the merit ``tol`` (default:
        the interior point's ``tolerance``); if that fails, by the interior point again with
        ``retry_refinement`` rounds of iterative refinement (route
        :attr:`VelocityRoute.INTERIOR_POINT_REFINED`), and if that fails too, by Clarabel
        (route :attr:`VelocityRoute.CLARABEL_FALLBACK`); the failed attempts' iterations
        are kept in the count."""
        if self.method == "clarabel":
            return self.solve_clarabel(beta, tangent)
        try:
            return self.solve_structured(beta, tangent, U_guess, warm, tol)
        except IPMFailure as exc:
            failure, iterations = exc, exc.iterations
        ip = self.settings.interior_point
        if ip.retry_refinement > ip.refinement:
            # a second attempt with iterative refinement of every corrector, for a step whose
            # Newton systems were solved too inexactly (numerically singular rigid zones)
            try:
                sol = self.solve_structured(beta, tangent, U_guess, warm, tol, refinement=ip.retry_refinement)
            except IPMFailure as exc:
                iterations += exc.iterations
                failure = IPMFailure(f"{failure}; with {ip.retry_refinement} round(s) of refinement: {exc}", iterations)
            else:
                sol.route = VelocityRoute.INTERIOR_POINT_REFINED
                sol.ip_iterations += iterations
                sol.note = f"the interior point failed ({failure}); solved with {ip.retry_refinement} round(s) of refinement"
                return sol
        try:
            sol = self.solve_clarabel(beta, tangent, VelocityRoute.CLARABEL_FALLBACK)
        except SolverFailure as fallback:
            raise SolverFailure(f"the interior point failed ({failure}), then {fallback}") from None
        sol.ip_iterations = iterations
        sol.note = f"the interior point failed: {failure}"
        return sol

    def solve_structured(self, beta, tangent, U_guess=None, warm=None, tol=None, refinement=None) -> VelocitySolution:
        """The structured interior point alone (``refinement``: rounds of iterative
        refinement, default the settings'); raises :class:`IPMFailure` when it fails."""
        a, b = self.point_costs(beta, tangent)
        U0 = self.problem.U_before if U_guess is None else U_guess
        if self._ipm is None:
            self._ipm = ConeQPSolver(self.qp, self.settings.interior_point)
        factor = self._ipm.system.factor
        rejected = getattr(factor, "fallbacks", 0)
        res = self._ipm.solve(a, b, U0 / self.V, tol=tol, warm=warm, refinement=refinement)
        rejected = getattr(factor, "fallbacks", 0) - rejected
        if not (np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.z)) and np.all(np.isfinite(res.y))):
            raise IPMFailure("non-finite solution", res.iterations)
        p = self.problem
        U = self.V * res.x
        U[p.clamped_dofs] = 0.0
        m = p.mesh.n_cells
        sol = self._solution(U, res.y[:m], res.y[m:], res.z, VelocityRoute.INTERIOR_POINT, res.status)
        sol.ip_iterations = res.iterations
        sol.factorization_fallbacks = rejected
        sol.primal_residual, sol.dual_residual, sol.gap = res.primal_residual, res.dual_residual, res.gap
        sol.duals = (res.z, res.y)
        return sol

    def _solution(self, U, z_div, z_con, z_soc, route, status) -> VelocitySolution:
        """Multipliers in physical units from the scaled duals."""
        p = self.problem
        pressure = self.Js * self.h * z_div / (self.V * p.mesh.cell_measures)
        reaction = (self.Js / self.V) * z_con
        stress = -self.Js * z_soc[:, 1:] / (2.0 * self.es * p.weights[:, None])
        return VelocitySolution(U, stress, pressure, reaction, route, status)

    def solve_clarabel(self, beta: np.ndarray, tangent: np.ndarray, route: VelocityRoute | None = None) -> VelocitySolution:
        """The exact minimizer by Clarabel (``route`` says why; default: by choice).
        When its interior-point method stalls (``InsufficientProgress``, a spurious
        infeasibility certificate), it is retried with more cautious settings in turn
        (:attr:`ClarabelSettings.retries`); a problem that solves at the first try is
        not affected."""
        self._prepare_clarabel()
        c = self.linear_cost(beta, tangent)
        statuses, iterations = [], 0
        for changes in ((),) + tuple(self.settings.clarabel.retries):
            settings = self.clarabel_settings(changes) if changes else self.settings_clarabel
            sol = clarabel.DefaultSolver(self.P, c, self.A, self.b, self.cones, settings).solve()
            statuses.append(str(sol.status).rsplit(".", 1)[-1])
            iterations += int(sol.iterations)
            x, z = np.asarray(sol.x), np.asarray(sol.z)
            if statuses[-1] in ("Solved", "AlmostSolved") and np.all(np.isfinite(x)) and np.all(np.isfinite(z)):
                break
        else:
            raise SolverFailure(
                f"velocity step (q = {self.q}): the conic solver did not solve it "
                f"(statuses {', '.join(statuses)} with the default and "
                f"{len(self.settings.clarabel.retries)} more cautious settings)"
            )
        p = self.problem
        U = np.zeros(p.U_before.size)
        U[p.free_dofs] = self.V * x[: self.nf]
        m, nc = self.n_nonneg
        nk = self.cone_size
        z_soc = z[m + nc : m + nc + nk * self.ng].reshape(self.ng, nk)
        status = IPMStatus.SOLVED if statuses[-1] == "Solved" else IPMStatus.ALMOST_SOLVED
        out = self._solution(U, z[:m], z[m : m + nc], z_soc, route or VelocityRoute.CLARABEL, status)
        out.clarabel_iterations = iterations
        out.primal_residual, out.dual_residual = float(sol.r_prim), float(sol.r_dual)
        out.gap = abs(float(sol.obj_val) - float(sol.obj_val_dual)) / max(1.0, abs(float(sol.obj_val)))
        if len(statuses) > 1:
            out.note = f"Clarabel statuses {', '.join(statuses)}"
        return out


def _expand_indptr(indptr: np.ndarray, target_rows: np.ndarray, n_rows: int) -> np.ndarray:
    """Row pointer of a CSR matrix whose rows are placed at ``target_rows`` of a taller one."""
    counts = np.zeros(n_rows, dtype=np.int64)
    counts[target_rows] = np.diff(indptr)
    return np.concatenate([[0], np.cumsum(counts)])
