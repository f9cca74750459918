"""The velocity step: ``U+`` for a fixed damage, as one convex conic program.

With ``β`` fixed, the only non-convex part of ``J`` is the concave term
``(2λ/r)||e||^r``. It is replaced by its tangent at the current strain-rate norms
``t̃_g`` (convex–concave procedure): ``(2λ/r)t^r ≤ (2λ/r)t̃^r + 2λ t̃^(r−1)(t − t̃)``, a
majorizer that touches at ``t = t̃``. The step then minimizes, exactly, the convex problem

``ρ/2|U−U-|²_M + λs/2|U+U-|²_MΓ − F·U + Σ_g w_g [2λ t̃_g^(r−1) t_g + (2μ/q) b_g s_g]``

over ``U`` (free dofs), ``t_g ≥ ||e_g(U)||`` (second-order cones) and ``s_g ≥ t_g^q``
(power cones ``(s, 1, t) ∈ K_pow(1/q)``; for ``q = 1`` simply ``s = t``), subject to
``mean div(U + U-) ≥ 0`` per cell and ``U·N ≤ 0`` at the contact nodes; ``b_g`` is
``(β- + β)/2`` at the Gauss points. It is solved by the Clarabel interior-point solver on
a nondimensionalized copy (velocities by ``V``, strain rates by ``V/h̄``, ``J`` by
``ρV²|Ω|``). The constant matrices are built once per ``q``.

The conic duals give the multipliers of the discrete problem: the percussion stress
``Σ_g`` at each Gauss point (``[Σxx, Σyy, √2 Σxy]``, eq. 18 without the pressure), the
cell pressure ``p ≥ 0`` (eq. 22) and the nodal contact reaction ``r_N ≥ 0`` (eq. 21).
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp

from ..discrete import DiscreteProblem

__all__ = ["VelocityStep", "VelocitySolution", "SolverFailure"]


class SolverFailure(RuntimeError):
    """The inner conic solver did not reach a usable solution."""


# Clarabel settings tried, in turn, when the default ones stall.
RETRIES: tuple[dict, ...] = (
    {"max_step_fraction": 0.9},
    {"static_regularization_constant": 1e-7},
    {"equilibrate_enable": False},
)


@dataclass
class VelocitySolution:
    U: np.ndarray  # (2n,) velocity after
    stress: np.ndarray  # (n_points, 3) Σ_g from the conic duals
    pressure: np.ndarray  # (m,) P0 pressure p >= 0
    contact_reaction: np.ndarray  # (n_c,) r_N >= 0 (nodal percussion)
    iterations: int
    status: str


class VelocityStep:
    """Prepared conic program of the velocity step for one exponent ``q``."""

    def __init__(self, problem: DiscreteProblem, q: float, tol: float = 1e-9) -> None:
        self.problem = problem
        self.q = float(q)
        mat = problem.material
        self.V = problem.velocity_scale()
        self.h = problem.mesh.h
        self.es = self.V / self.h
        self.Js = mat.rho * self.V**2 * problem.area
        free = problem.free_dofs
        nf, ng = free.size, problem.rule.n_points
        self.nf, self.ng = nf, ng
        self.power = self.q > 1.0
        nvar = nf + ng * (2 if self.power else 1)
        self.nvar = nvar
        V, es, Js, h = self.V, self.es, self.Js, self.h

        # quadratic part: ρM + MΓ on the free dofs (scaled)
        K = (mat.rho * problem.mass + problem.contact_mass).tocsc()[free][:, free]
        g = -mat.rho * (problem.mass @ problem.U_before) + problem.contact_mass @ problem.U_before
        g = (g - problem.external_load)[free]
        P = sp.block_diag([(V**2 / Js) * K, sp.csc_matrix((nvar - nf, nvar - nf))], format="csc")
        self.P = sp.triu(P, format="csc")
        self.c_u = (V / Js) * g

        B = problem.strain_rate.tocsc()[:, free]
        D = problem.mean_divergence.tocsc()[:, free]
        C = problem.contact_operator.tocsc()[:, free]
        m, nc = D.shape[0], C.shape[0]

        # nonnegative cone: cells' mean divergence, then contact (−U·N ≥ 0)
        A_div = sp.hstack([-h * D, sp.csc_matrix((m, nvar - nf))])
        b_div = (h / V) * (problem.mean_divergence @ problem.U_before)
        A_con = sp.hstack([C, sp.csc_matrix((nc, nvar - nf))])
        b_con = np.zeros(nc)
        # second-order cones (t̂_g, ê_g), ê = B(V û + U-)/(2 es)
        Be = (-(V / (2 * es)) * B).tocsr()
        be = (problem.strain_rate @ problem.U_before) / (2 * es)
        soc_rows = np.arange(4 * ng).reshape(ng, 4)
        rows_t = sp.csr_matrix((-np.ones(ng), (soc_rows[:, 0], nf + np.arange(ng))), shape=(4 * ng, nvar))
        e_rows = soc_rows[:, 1:].ravel()
        Be_full = sp.csr_matrix(
            (Be.data, Be.indices, _expand_indptr(Be.indptr, e_rows, 4 * ng)), shape=(4 * ng, nf)
        )
        A_soc = (rows_t + sp.hstack([Be_full, sp.csr_matrix((4 * ng, nvar - nf))])).tocsc()
        b_soc = np.zeros(4 * ng)
        b_soc[e_rows] = be
        blocks_A, blocks_b = [A_div, A_con, A_soc], [b_div, b_con, b_soc]
        cones = [clarabel.NonnegativeConeT(m + nc)] + [clarabel.SecondOrderConeT(4)] * ng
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
        self.tol = tol
        self.settings = self.clarabel_settings()

    def clarabel_settings(self, **changes) -> "clarabel.DefaultSettings":
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = self.tol
        settings.max_iter = 400
        settings.max_threads = 1
        for key, value in changes.items():
            setattr(settings, key, value)
        return settings

    def linear_cost(self, beta: np.ndarray, tangent: np.ndarray) -> np.ndarray:
        """Objective's linear coefficients for damage ``β`` and tangent points ``t̃_g``."""
        p, mat, q = self.problem, self.problem.material, self.q
        w = p.weights / self.Js
        b = p.interpolation @ (0.5 * (p.beta_before + beta))
        slope = 2.0 * mat.lam * tangent ** (mat.r - 1.0) if mat.lam > 0 else np.zeros(self.ng)
        if self.power:
            c_t = w * self.es * slope
            c_s = w * self.es**self.q * (2.0 * mat.mu / q) * b
            return np.concatenate([self.c_u, c_t, c_s])
        return np.concatenate([self.c_u, w * self.es * (slope + 2.0 * mat.mu * b)])

    def solve(self, beta: np.ndarray, tangent: np.ndarray) -> VelocitySolution:
        """The exact minimizer of the convexified step. When the interior-point method
        stalls (``InsufficientProgress``, a spurious infeasibility certificate), it is
        retried with more cautious settings in turn (:data:`RETRIES`); a problem that
        solves at the first try is not affected."""
        c = self.linear_cost(beta, tangent)
        statuses = []
        for changes in ({},) + RETRIES:
            settings = self.clarabel_settings(**changes) if changes else self.settings
            sol = clarabel.DefaultSolver(self.P, c, self.A, self.b, self.cones, settings).solve()
            statuses.append(str(sol.status).rsplit(".", 1)[-1])
            x, z = np.asarray(sol.x), np.asarray(sol.z)
            if statuses[-1] in ("Solved", "AlmostSolved") and np.all(np.isfinite(x)) and np.all(np.isfinite(z)):
                break
        else:
            raise SolverFailure(
                f"velocity step (q = {self.q}): the conic solver did not solve it "
                f"(statuses {', '.join(statuses)} with the default and {len(RETRIES)} more cautious settings)"
            )
        status = statuses[-1]
        p = self.problem
        U = np.zeros(2 * p.n_nodes)
        U[p.free_dofs] = self.V * x[: self.nf]
        m, nc = self.n_nonneg
        areas = p.mesh.cell_areas
        pressure = self.Js * self.h * z[:m] / (self.V * areas)
        reaction = (self.Js / self.V) * z[m : m + nc]
        z_soc = z[m + nc : m + nc + 4 * self.ng].reshape(self.ng, 4)
        stress = -self.Js * z_soc[:, 1:] / (2.0 * self.es * p.weights[:, None])
        return VelocitySolution(U, stress, pressure, reaction, int(sol.iterations), status)


def _expand_indptr(indptr: np.ndarray, target_rows: np.ndarray, n_rows: int) -> np.ndarray:
    """Row pointer of a CSR matrix whose rows are placed at ``target_rows`` of a taller one."""
    counts = np.zeros(n_rows, dtype=np.int64)
    counts[target_rows] = np.diff(indptr)
    return np.concatenate([[0], np.cumsum(counts)])
