"""A structured primal–dual interior-point method for the velocity step.

The convexified velocity step (:mod:`.velocity`) has a structure a general conic solver
does not see: one small second-order cone per Gauss point, coupled to the velocity only
through the strain-rate operator, plus a quadratic (mass) term and one linear inequality
per cell and per contact node. In scaled variables it reads

``min  ½ xᵀPx + cᵀx + Σ_g φ_g(t_g)``, ``φ_g(t) = a_g t + b_g t^q``

``s.t. (t_g, E_g x + f_g) ∈ K_soc`` (``t_g ≥ ||e_g||``), ``G x + h ≥ 0``,

with ``x`` the velocity dofs (clamped ones held at 0), ``t_g`` one scalar per Gauss point.
The ``q`` term is kept as a smooth convex function of ``t_g > 0`` (no power cone). The
method is Mehrotra's predictor–corrector with Nesterov–Todd scaling of each cone
(Vandenberghe, *The CVXOPT linear and quadratic cone program solvers*, 2010). Each Newton
system is reduced, point by point, to one sparse symmetric positive definite system in
``x`` with the sparsity of the Q1 velocity matrix:

``(P + Σ_g E_gᵀ S_g E_g + Gᵀ diag(y/s) G) Δx = rhs``,
``S_g = H_ee − H_et H_teᵀ/(φ_g'' + H_tt)``, ``H = W_g⁻²``,

assembled cell by cell (8×8 blocks, vectorized) into a fixed pattern and factored by an
LDLᵀ (``qdldl``) whose symbolic analysis is done once. The cone variables, slacks and
multipliers are recovered pointwise.

The duals ``z_g`` (cones) and ``y`` (inequalities) have the sign and scaling of a conic
solver's, so the caller turns them into stresses, pressures and reactions unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import qdldl
import scipy.sparse as sp

__all__ = ["ConeQP", "IPMFailure", "IPMResult", "solve_cone_qp"]


import os
_DEBUG = bool(os.environ.get("PERCUSSION_IPM_DEBUG"))
_REFINE = int(os.environ.get("PERCUSSION_IPM_REFINE", "0"))
_ALMOST = 1e-6  # accepted when the iteration stalls (cf. Clarabel's reduced tolerances)
_RESTORE = not os.environ.get("PERCUSSION_IPM_NORESTORE")


class IPMFailure(RuntimeError):
    """The interior-point iteration did not converge (or produced non-finite values)."""


@dataclass
class ConeQP:
    """Data of the structured problem (see module docstring), all in scaled units.

    ``E_local[c, g]`` is the ``3×8`` block of ``E`` for Gauss point ``g`` of cell ``c`` on
    the cell's dofs ``cell_dofs[c]``; ``E`` is the same operator as a sparse matrix. ``G``
    has one row per cell (``G_cell[c]`` on ``cell_dofs[c]``) then one row per contact node
    (``G_node[j]`` on dofs ``node_dofs[j]``)."""

    P: sp.csr_matrix  # (n, n) SPD on the free dofs
    c: np.ndarray  # (n,)
    E: sp.csr_matrix  # (3 ng, n)
    f: np.ndarray  # (ng, 3)
    E_local: np.ndarray  # (m, 4, 3, 8)
    cell_dofs: np.ndarray  # (m, 8)
    G: sp.csr_matrix  # (m + nc, n)
    h: np.ndarray  # (m + nc,)
    G_cell: np.ndarray  # (m, 8)
    G_node: np.ndarray  # (nc, 2)
    node_dofs: np.ndarray  # (nc, 2)
    clamped: np.ndarray  # (n,) bool
    q: float
    offset: float = 0.0  # constant of the objective (sets the scale of the gap test)


@dataclass
class IPMResult:
    x: np.ndarray
    t: np.ndarray
    z: np.ndarray  # (ng, 4) cone duals
    y: np.ndarray  # (m + nc,) inequality duals
    iterations: int
    objective: float
    status: str


# ---------------------------------------------------------------- second-order cone algebra


def _dot3(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise dot product of ``(n, 3)`` arrays."""
    return u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1] + u[:, 2] * v[:, 2]


def _jdet(v: np.ndarray) -> np.ndarray:
    """``v0² − ||v1||²`` computed as ``(v0 − ||v1||)(v0 + ||v1||)``."""
    r = np.sqrt(_dot3(v[:, 1:], v[:, 1:]))
    return (v[:, 0] - r) * (v[:, 0] + r)


def _jordan(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Jordan product ``u ∘ v = (uᵀv, u0 v1 + v0 u1)``."""
    out = np.empty_like(u)
    out[:, 0] = u[:, 0] * v[:, 0] + _dot3(u[:, 1:], v[:, 1:])
    out[:, 1:] = u[:, :1] * v[:, 1:] + v[:, :1] * u[:, 1:]
    return out


def _jordan_solve(lam: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``x`` with ``lam ∘ x = r``."""
    x = np.empty_like(r)
    x[:, 0] = (lam[:, 0] * r[:, 0] - _dot3(lam[:, 1:], r[:, 1:])) / _jdet(lam)
    x[:, 1:] = (r[:, 1:] - x[:, :1] * lam[:, 1:]) / lam[:, :1]
    return x


def _max_step_soc(s: np.ndarray, ds: np.ndarray) -> np.ndarray:
    """Largest ``α`` with ``s + α ds`` in the cone, per cone (``inf`` when unbounded)."""
    a = _jdet(ds)
    b = s[:, 0] * ds[:, 0] - _dot3(s[:, 1:], ds[:, 1:])
    c = _jdet(s)
    disc = b * b - a * c
    ok = (disc >= 0) & ((a < 0) | (b < 0))
    alpha = np.full(s.shape[0], np.inf)
    root = np.sqrt(np.where(ok, disc, 0.0))
    alpha[ok] = c[ok] / (root[ok] - b[ok])
    return alpha


def _strictly_inside(v: np.ndarray) -> bool:
    return bool(np.all(v[:, 0] > 0) and np.all(_jdet(v) > 0))


def _rel(r: np.ndarray, *terms) -> float:
    """``||r||∞`` relative to the largest of ``terms`` (numbers or arrays)."""
    scale = max(float(np.abs(t).max(initial=0.0)) if isinstance(t, np.ndarray) else abs(t) for t in terms)
    return float(np.abs(r).max(initial=0.0)) / scale


def _max_step_nonneg(s: np.ndarray, ds: np.ndarray) -> float:
    neg = ds < 0
    return float(np.min(-s[neg] / ds[neg])) if np.any(neg) else np.inf


class _NTScaling:
    """Nesterov–Todd scaling ``W = η W̄`` of each cone at ``(s, z)``: ``W z = W⁻¹ s = λ``."""

    def __init__(self, s: np.ndarray, z: np.ndarray) -> None:
        ds, dz = np.sqrt(_jdet(s)), np.sqrt(_jdet(z))
        sb, zb = s / ds[:, None], z / dz[:, None]
        gamma = np.sqrt(0.5 * (1.0 + sb[:, 0] * zb[:, 0] + _dot3(sb[:, 1:], zb[:, 1:])))
        w = np.empty_like(s)
        w[:, 0] = (sb[:, 0] + zb[:, 0]) / (2 * gamma)
        w[:, 1:] = (sb[:, 1:] - zb[:, 1:]) / (2 * gamma)[:, None]
        self.w = w
        self.eta = np.sqrt(ds / dz)

    def _apply_bar(self, v: np.ndarray) -> np.ndarray:
        w = self.w
        w1v1 = _dot3(w[:, 1:], v[:, 1:])
        out = np.empty_like(v)
        out[:, 0] = w[:, 0] * v[:, 0] + w1v1
        out[:, 1:] = v[:, 1:] + (v[:, :1] + (w1v1 / (1.0 + w[:, 0]))[:, None]) * w[:, 1:]
        return out

    def apply(self, v: np.ndarray) -> np.ndarray:
        """``W v``."""
        return self.eta[:, None] * self._apply_bar(v)

    def apply_inverse(self, v: np.ndarray) -> np.ndarray:
        """``W⁻¹ v = η⁻¹ J W̄ J v``."""
        Jv = v.copy()
        Jv[:, 1:] *= -1
        out = self._apply_bar(Jv)
        out[:, 1:] *= -1
        return out / self.eta[:, None]

    def inverse_square(self) -> np.ndarray:
        """``H = W⁻² = η⁻² (2 (Jw̄)(Jw̄)ᵀ − J)``, shape ``(ng, 4, 4)``."""
        Jw = self.w.copy()
        Jw[:, 1:] *= -1
        H = 2.0 * Jw[:, :, None] * Jw[:, None, :]
        H[:, 0, 0] -= 1.0
        H[:, 1, 1] += 1.0
        H[:, 2, 2] += 1.0
        H[:, 3, 3] += 1.0
        return H / (self.eta**2)[:, None, None]


# ---------------------------------------------------------------- the reduced system


class _ReducedSystem:
    """``P + Σ E_gᵀ S_g E_g + Gᵀ D G`` assembled into a fixed upper-triangular CSC pattern
    and factored with the symbolic analysis reused."""

    def __init__(self, qp: ConeQP) -> None:
        n = qp.P.shape[0]
        self.n = n
        dofs = qp.cell_dofs
        m = dofs.shape[0]
        rows_el = np.broadcast_to(dofs[:, :, None], (m, 8, 8))
        cols_el = np.broadcast_to(dofs[:, None, :], (m, 8, 8))
        upper_el = rows_el <= cols_el
        nd = qp.node_dofs
        rows_nd = np.broadcast_to(nd[:, :, None], (nd.shape[0], 2, 2))
        cols_nd = np.broadcast_to(nd[:, None, :], (nd.shape[0], 2, 2))
        upper_nd = rows_nd <= cols_nd
        Pu = sp.triu(qp.P, format="coo")
        diag = np.arange(n)
        all_r = np.concatenate([rows_el[upper_el], rows_nd[upper_nd], Pu.row, diag])
        all_c = np.concatenate([cols_el[upper_el], cols_nd[upper_nd], Pu.col, diag])
        pattern = sp.csc_matrix((np.ones(all_r.size), (all_r, all_c)), shape=(n, n))
        pattern.sum_duplicates()
        pattern.sort_indices()
        self.indices, self.indptr = pattern.indices.copy(), pattern.indptr.copy()
        keys = np.repeat(np.arange(n), np.diff(self.indptr)).astype(np.int64) * n + self.indices

        def position(r, c):
            return np.searchsorted(keys, c.astype(np.int64) * n + r)

        self.upper_el, self.upper_nd = upper_el, upper_nd
        self.pos_el = position(rows_el[upper_el], cols_el[upper_el])
        self.pos_nd = position(rows_nd[upper_nd], cols_nd[upper_nd])
        self.P_data = np.bincount(position(Pu.row, Pu.col), weights=Pu.data, minlength=keys.size)
        clamped = qp.clamped
        r_of = self.indices
        c_of = np.repeat(np.arange(n), np.diff(self.indptr))
        self.clamped_entries = clamped[r_of] | clamped[c_of]
        self.clamped_diag = position(np.nonzero(clamped)[0], np.nonzero(clamped)[0])
        self.nnz = keys.size
        self.rows, self.cols = r_of, c_of
        self.factor: qdldl.Solver | None = None
        self.matrix: sp.csc_matrix | None = None

    def assemble_and_factor(self, K_cell: np.ndarray, K_node: np.ndarray) -> None:
        data = self.P_data.copy()
        data += np.bincount(self.pos_el, weights=K_cell[self.upper_el], minlength=self.nnz)
        if K_node.size:
            data += np.bincount(self.pos_nd, weights=K_node[self.upper_nd], minlength=self.nnz)
        data[self.clamped_entries] = 0.0
        data[self.clamped_diag] = 1.0
        A = sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
        if self.factor is None:
            self.factor = qdldl.Solver(A, upper=True)
        else:
            self.factor.update(A, upper=True)
        self.matrix = A

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        return self.factor.solve(rhs)


# ---------------------------------------------------------------- the method


def solve_cone_qp(
    qp: ConeQP,
    a: np.ndarray,
    b: np.ndarray,
    x0: np.ndarray,
    tol: float = 1e-9,
    max_iterations: int = 100,
    step_fraction: float = 0.99,
) -> IPMResult:
    """Minimize the structured problem with ``φ_g(t) = a_g t + b_g t^q`` from the primal
    guess ``x0`` (any point: the inequalities may be violated there)."""
    q = qp.q
    smooth = q > 1.0
    ng, m_lin = qp.f.shape[0], qp.h.size
    n_cell = qp.cell_dofs.shape[0]
    free = ~qp.clamped
    system = _ReducedSystem(qp)
    E, ET, G, GT = qp.E, qp.E.T.tocsr(), qp.G, qp.G.T.tocsr()
    E_local_T = np.ascontiguousarray(qp.E_local.reshape(n_cell, 12, 8).transpose(0, 2, 1))

    def dphi(t):
        return a + b * q * t ** (q - 1.0) if smooth else a + b

    def d2phi(t):
        return b * q * (q - 1.0) * t ** (q - 2.0) if smooth else np.zeros_like(t)

    def phi(t):
        return a * t + b * t**q

    x = np.where(free, x0, 0.0)
    e = (E @ x).reshape(ng, 3) + qp.f
    s = np.empty((ng, 4))
    s[:, 0] = np.linalg.norm(e, axis=1) + 1.0
    s[:, 1:] = e
    z = np.zeros((ng, 4))
    scale_z = max(float(np.mean(dphi(s[:, 0]))), 1e-300)
    z[:, 0] = np.maximum(dphi(s[:, 0]), 1e-3 * scale_z)
    sl = np.maximum(G @ x + qp.h, 0.0) + 1.0
    mu0 = float(np.mean(s[:, 0] * z[:, 0]))
    y = mu0 / sl
    nu = ng + m_lin
    norm_c = 1.0 + float(np.abs(qp.c).max(initial=0.0))
    norm_h = 1.0 + float(np.abs(qp.h).max(initial=0.0))
    norm_a = 1.0 + float(np.abs(dphi(s[:, 0])).max(initial=0.0))
    status = "MaxIterations"
    history: list[float] = []
    for it in range(1, max_iterations + 1):
        t = s[:, 0]
        r_x = qp.P @ x + qp.c - ET @ z[:, 1:].ravel() - GT @ y
        r_x[~free] = 0.0
        r_t = dphi(t) - z[:, 0]
        r_l = sl - (G @ x + qp.h)
        objective = float(0.5 * x @ (qp.P @ x) + qp.c @ x + phi(t).sum())
        # Convergence is tested on the dual point with z0 = max(φ'(t), ||z1||): it meets
        # the t-stationarity exactly wherever the cone allows. Without this, points going
        # rigid (t -> 0) keep a residual φ'(t) − z0 ~ b t^(q−1) that Newton's linearization
        # of t^(q−1), q − 1 = 0.01, reduces only slowly; the primal point is the same.
        z_chk = z.copy()
        z_chk[:, 0] = np.maximum(dphi(t), np.linalg.norm(z[:, 1:], axis=1))
        # residuals relative to the terms they balance (as a conic solver measures them)
        Px, Ez, Gy = qp.P @ x, ET @ z_chk[:, 1:].ravel(), GT @ y
        Gx = G @ x
        res = max(
            _rel(r_x, 1.0, qp.c, Px, Ez, Gy),
            _rel(dphi(t) - z_chk[:, 0], 1.0, z_chk[:, 0]),
            _rel(r_l, 1.0, qp.h, Gx, sl),
        )
        gap_chk = float(np.vdot(s, z_chk) + sl @ y)
        gap = float(np.vdot(s, z) + sl @ y)
        if not (np.isfinite(res) and np.isfinite(gap)):
            raise IPMFailure(f"non-finite residual at iteration {it}")
        merit = max(res, gap_chk / max(1.0, abs(objective + qp.offset)))
        history.append(merit)
        if merit <= tol:
            status = "Solved"
            z = z_chk
            break
        if len(history) > 6 and merit <= _ALMOST and history[-6] <= 2.0 * merit:
            status = "AlmostSolved"  # stalled at the limit of the arithmetic
            z = z_chk
            break
        mu = gap / nu
        if _DEBUG:
            print(f"  it {it:3d} obj {objective:.10e} merit {merit:.1e} res {res:.1e} gapchk {gap_chk:.1e} rx {np.abs(r_x).max()/norm_c:.1e} rt {np.abs(r_t).max()/norm_a:.1e} rl {np.abs(r_l).max()/norm_h:.1e} gap {gap:.2e} minjdet_s {_jdet(s).min():.1e} minjdet_z {_jdet(z).min():.1e}")
            k = int(np.argmax(np.abs(r_t)))
            print(f"       worst rt at {k}: t {t[k]:.3e} a {a[k]:.3e} b {b[k]:.3e} z {z[k]} s {s[k]} dphi {dphi(t)[k]:.3e}")
        nt = _NTScaling(s, z)
        lam = nt.apply(z)
        H = nt.inverse_square()
        kappa = d2phi(t) + H[:, 0, 0]
        S = H[:, 1:, 1:] - H[:, 1:, :1] * H[:, :1, 1:] / kappa[:, None, None]
        D = y / sl
        # reduced matrix, cell by cell
        SE = np.matmul(S.reshape(n_cell, 4, 3, 3), qp.E_local).reshape(n_cell, 12, 8)
        K_cell = np.matmul(E_local_T, SE)
        K_cell += D[:n_cell, None, None] * qp.G_cell[:, :, None] * qp.G_cell[:, None, :]
        Dn = D[n_cell:]
        K_node = Dn[:, None, None] * qp.G_node[:, :, None] * qp.G_node[:, None, :]
        system.assemble_and_factor(K_cell, K_node)

        def direction(rc: np.ndarray, rc_l: np.ndarray):
            u = nt.apply_inverse(_jordan_solve(lam, rc))
            g_l = rc_l / sl
            w_e = u[:, 1:] - H[:, 1:, 0] * ((u[:, 0] - r_t) / kappa)[:, None]
            rhs = -r_x + ET @ w_e.ravel() + GT @ (g_l + D * r_l)
            rhs[~free] = 0.0
            dx = np.zeros_like(x)
            for _ in range(1 + _REFINE):
                dx = dx + system.solve(rhs)
                if not np.all(np.isfinite(dx)):
                    raise IPMFailure(f"the reduced Newton system is singular at iteration {it}")
                de = (E @ dx).reshape(ng, 3)
                dt = (-r_t + u[:, 0] - _dot3(H[:, 0, 1:], de)) / kappa
                ds = np.concatenate([dt[:, None], de], axis=1)
                dz = u - np.matmul(H, ds[:, :, None])[:, :, 0]
                dsl = G @ dx - r_l
                dy = g_l - D * dsl
                # residual of the momentum row of the unreduced Newton system: the other
                # rows hold by construction, point by point
                rhs = -(qp.P @ dx - ET @ dz[:, 1:].ravel() - GT @ dy + r_x)
                rhs[~free] = 0.0
            return dx, ds, dz, dsl, dy

        def step_length(ds, dz, dsl, dy):
            return min(
                float(np.min(_max_step_soc(s, ds), initial=np.inf)),
                float(np.min(_max_step_soc(z, dz), initial=np.inf)),
                _max_step_nonneg(sl, dsl),
                _max_step_nonneg(y, dy),
            )

        # predictor (affine scaling)
        dx, ds, dz, dsl, dy = direction(-_jordan(lam, lam), -sl * y)
        alpha = min(1.0, step_length(ds, dz, dsl, dy))
        gap_aff = float(np.vdot(s + alpha * ds, z + alpha * dz) + (sl + alpha * dsl) @ (y + alpha * dy))
        sigma = min(1.0, max(0.0, gap_aff / gap)) ** 3
        # corrector
        rc = -_jordan(lam, lam) - _jordan(nt.apply_inverse(ds), nt.apply(dz))
        rc[:, 0] += sigma * mu
        rc_l = -sl * y - dsl * dy + sigma * mu
        dx, ds, dz, dsl, dy = direction(rc, rc_l)
        alpha = min(1.0, step_fraction * step_length(ds, dz, dsl, dy))
        if _DEBUG:
            print(f"       alpha {alpha:.3f} sigma {sigma:.2e}")
        # rounding can put a point just outside a cone whose boundary it approaches:
        # shorten the step until every cone variable is strictly inside
        for _ in range(30):
            s_new, z_new = s + alpha * ds, z + alpha * dz
            if _strictly_inside(s_new) and _strictly_inside(z_new):
                break
            alpha *= 0.8
        else:
            raise IPMFailure(f"no step keeps the iterate inside the cones at iteration {it}")
        x = x + alpha * dx
        s, z = s_new, z_new
        sl = sl + alpha * dsl
        y = y + alpha * dy
        # t-stationarity restored where the dual cone allows it (z0 -> φ'(t), keeping at
        # least half of z's distance to the cone's boundary): see the note on z_chk
        if smooth and _RESTORE:
            nz1 = np.linalg.norm(z[:, 1:], axis=1)
            z0 = np.maximum(dphi(s[:, 0]), nz1 + 0.5 * (z[:, 0] - nz1))
            safe = z0 - nz1 > 1e-8 * z0  # not where rounding would put z on the boundary
            z[safe, 0] = z0[safe]
    if status == "MaxIterations":
        raise IPMFailure(f"no convergence in {max_iterations} iterations (residual {res:.1e}, gap {gap:.1e})")
    return IPMResult(x=x, t=s[:, 0], z=z, y=y, iterations=it - 1, objective=objective, status=status)
