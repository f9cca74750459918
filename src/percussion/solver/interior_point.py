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
``S_g = H_ee − H_et H_teᵀ/(φ_g'' + H_tt)``, ``H = W_g⁻²``.

With ``H = η⁻²(2 v vᵀ − J)`` (``v = J w̄``, the NT scaling point) ``S_g`` is the identity
plus a rank-one term, ``S_g = η⁻² I + c_g w̄1 w̄1ᵀ``, so each cell's block (``8×8`` for a quadrilateral,
``24×24`` for a hexahedron: the cell's velocity dofs) is
``Σ_g η_g⁻² E_gᵀE_g + c_g (E_gᵀw̄1)(E_gᵀw̄1)ᵀ``. The blocks are summed into a fixed
pattern and factored (:mod:`.factorization`: qdldl's LDLᵀ, or MKL PARDISO's Cholesky)
with the symbolic analysis done once per problem. Cone variables, slacks and
multipliers are recovered point by point; arrays of cone quantities are stored
component-major, ``(1 + n_strain, ng)``: cones of size 4 in 2-D (strain rate
``[Exx, Eyy, √2 Exy]``), 7 in 3-D (``[Exx, Eyy, Ezz, √2 Eyz, √2 Exz, √2 Exy]``). Every
size is read from the data (:class:`ConeQP`).

The duals ``z_g`` (cones) and ``y`` (inequalities) have the sign and scaling of a conic
solver's, so the caller turns them into stresses, pressures and reactions unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import scipy.sparse as sp

from ..scenario.settings import InteriorPointSettings
from .cones import dot
from .factorization import factorization, resolve
from .kernel_sets import kernel_set
from .point_costs import slope

__all__ = ["ConeQP", "ConeQPSolver", "IPMFailure", "IPMResult", "IPMStatus"]


class IPMStatus(StrEnum):
    """How an interior-point solve ended (a failure raises :class:`IPMFailure`)."""

    SOLVED = "solved"  # merit below the tolerance asked for
    ALMOST_SOLVED = "almost solved"  # stalled below almost_tolerance: the best iterate


class IPMFailure(RuntimeError):
    """The interior-point iteration did not converge (or produced non-finite values);
    ``iterations`` is the number of factorizations it made before giving up."""

    def __init__(self, message: str, iterations: int = 0) -> None:
        super().__init__(message)
        self.iterations = iterations


@dataclass
class ConeQP:
    """Data of the structured problem (see module docstring), all in scaled units.

    ``E_local[c, g]`` is the ``n_strain × k`` block of ``E`` for Gauss point ``g`` of cell
    ``c`` on the cell's ``k`` dofs ``cell_dofs[c]``; ``E`` is the same operator as a sparse
    matrix (row ``n_strain·p + i``: component ``i`` of point ``p = n_gauss·c + g``). ``G``
    has one row per cell (``G_cell[c]`` on ``cell_dofs[c]``) then one row per contact node
    (``G_node[j]`` on its ``d`` dofs ``node_dofs[j]``). The sizes come from the arrays:
    2-D Q1 ``n_gauss = 4``, ``n_strain = 3``, ``k = 8``, ``d = 2``; 3-D Q1
    ``n_gauss = 8``, ``n_strain = 6``, ``k = 24``, ``d = 3``; cones of size
    ``1 + n_strain``."""

    P: sp.csr_matrix  # (n, n) SPD on the free dofs
    c: np.ndarray  # (n,)
    E: sp.csr_matrix  # (n_strain ng, n)
    f: np.ndarray  # (ng, n_strain)
    E_local: np.ndarray  # (m, n_gauss, n_strain, k), ng = m n_gauss
    cell_dofs: np.ndarray  # (m, k)
    G: sp.csr_matrix  # (m + nc, n)
    h: np.ndarray  # (m + nc,)
    G_cell: np.ndarray  # (m, k)
    G_node: np.ndarray  # (nc, d)
    node_dofs: np.ndarray  # (nc, d)
    clamped: np.ndarray  # (n,) bool
    q: float


@dataclass
class IPMResult:
    """The point returned and how it was reached. ``iterations`` counts every Newton
    system factored (one per iteration), including those after the best iterate when a
    stalled solve returns it; the residuals are those of the point returned: primal
    (the inequalities' slack equation), dual (momentum and t-stationarity), each relative
    to the terms it balances, and the gap relative to ``max(1, |objective|)``."""

    x: np.ndarray
    t: np.ndarray
    z: np.ndarray  # (ng, 1 + n_strain) cone duals (point-major, as a conic solver returns them)
    y: np.ndarray  # (m + nc,) inequality duals
    iterations: int
    objective: float
    status: IPMStatus
    primal_residual: float
    dual_residual: float
    gap: float
    warm_shift: float | None = None  # the shift of a warm start (None: a cold start)


def _rel(r: np.ndarray, *terms) -> float:
    """``||r||∞`` relative to the largest of ``terms`` (numbers or arrays)."""
    scale = max(float(np.abs(t).max(initial=0.0)) if isinstance(t, np.ndarray) else abs(t) for t in terms)
    return float(np.abs(r).max(initial=0.0)) / scale



@dataclass
class _Evaluation:
    """The KKT residuals at one iterate: momentum ``r_x``, t-stationarity ``r_t``
    (with ``φ''`` as ``d2``), slack equation ``r_l``; the objective; the check point ``ž``;
    the relative primal and dual residuals, the gap ``sᵀz + s_lᵀy`` and its relative
    value (at ``ž``), ``res = max(primal, dual)`` and the merit ``max(res, gap_rel)``."""

    r_x: np.ndarray
    r_t: np.ndarray
    d2: np.ndarray
    r_l: np.ndarray
    objective: float
    z_chk: np.ndarray
    primal: float
    dual: float
    gap: float
    gap_rel: float
    res: float
    merit: float

    @property
    def parts(self) -> tuple[float, float, float]:
        return (self.primal, self.dual, self.gap_rel)


# ---------------------------------------------------------------- the reduced system


class _ReducedSystem:
    """``P + Σ_c K_c + Σ_j K_j`` (cell and contact-node blocks) assembled into a fixed
    upper-triangular CSC pattern and factored with the symbolic analysis reused.

    ``pos_pair[c, k]`` is the position in the values array of the ``k``-th pair ``i ≤ j``
    (row-major) of cell ``c``'s ``k`` local dofs (``k(k+1)/2`` pairs: 36 for a
    quadrilateral, 300 for a hexahedron), ``pos_node[j, a, b]`` that of entry ``(a, b)``
    of contact node ``j``'s block (``−1`` for the lower triangle); ``−1`` also for the
    clamped rows and columns. ``held_data`` holds ``P`` with those rows and columns
    replaced by the identity, so that adding the blocks at ``pos_*`` gives the matrix.
    ``method`` names the factorization (:func:`.factorization.factorization`)."""

    def __init__(self, qp: ConeQP, method: str = "qdldl") -> None:
        n = qp.P.shape[0]
        self.n = n
        dofs = qp.cell_dofs
        m, k = dofs.shape
        rows_el = np.broadcast_to(dofs[:, :, None], (m, k, k))
        cols_el = np.broadcast_to(dofs[:, None, :], (m, k, k))
        upper_el = rows_el <= cols_el
        nd = qp.node_dofs
        d = nd.shape[1]
        rows_nd = np.broadcast_to(nd[:, :, None], (nd.shape[0], d, d))
        cols_nd = np.broadcast_to(nd[:, None, :], (nd.shape[0], d, d))
        upper_nd = rows_nd <= cols_nd
        Pu = sp.triu(qp.P, format="coo")
        diag = np.arange(n)
        all_r = np.concatenate([rows_el[upper_el], rows_nd[upper_nd], Pu.row, diag])
        all_c = np.concatenate([cols_el[upper_el], cols_nd[upper_nd], Pu.col, diag])
        pattern = sp.csc_matrix((np.ones(all_r.size), (all_r, all_c)), shape=(n, n))
        pattern.sum_duplicates()
        pattern.sort_indices()
        self.indices, self.indptr = pattern.indices.copy(), pattern.indptr.copy()
        cols = np.repeat(np.arange(n), np.diff(self.indptr))
        keys = cols.astype(np.int64) * n + self.indices

        def position(r, c):
            return np.searchsorted(keys, c.astype(np.int64) * n + r)

        self.upper_el, self.upper_nd = upper_el, upper_nd
        self.pos_el = position(rows_el[upper_el], cols_el[upper_el])
        self.pos_nd = position(rows_nd[upper_nd], cols_nd[upper_nd])
        self.P_data = np.bincount(position(Pu.row, Pu.col), weights=Pu.data, minlength=keys.size)
        clamped = qp.clamped
        self.clamped_entries = clamped[self.indices] | clamped[cols]
        held = np.nonzero(clamped)[0]
        self.clamped_diag = position(held, held)
        self.nnz = keys.size
        self.held_data = self.P_data.copy()
        self.held_data[self.clamped_entries] = 0.0
        self.held_data[self.clamped_diag] = 1.0
        i, j = np.triu_indices(k)
        r_pair, c_pair = np.minimum(dofs[:, i], dofs[:, j]), np.maximum(dofs[:, i], dofs[:, j])
        self.pos_pair = np.where(clamped[r_pair] | clamped[c_pair], -1, position(r_pair, c_pair)).astype(np.int64)
        kept_nd = upper_nd & ~(clamped[rows_nd] | clamped[cols_nd])
        self.pos_node = np.full(rows_nd.shape, -1, dtype=np.int64)
        self.pos_node[kept_nd] = position(rows_nd[kept_nd], cols_nd[kept_nd])
        self.factor = factorization(method, self.indices, self.indptr, n)

    def values(self, K_cell: np.ndarray, K_node: np.ndarray) -> np.ndarray:
        """The values array of ``P + Σ blocks`` (clamped rows and columns: identity) from
        the ``(m, k, k)`` cell blocks and the ``(nc, d, d)`` node blocks."""
        data = self.P_data.copy()
        data += np.bincount(self.pos_el, weights=K_cell[self.upper_el], minlength=self.nnz)
        if K_node.size:
            data += np.bincount(self.pos_nd, weights=K_node[self.upper_nd], minlength=self.nnz)
        data[self.clamped_entries] = 0.0
        data[self.clamped_diag] = 1.0
        return data

    def factorize(self, data: np.ndarray) -> None:
        self.factor.factorize(data)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        return self.factor.solve(rhs)


# ---------------------------------------------------------------- the method


class ConeQPSolver:
    """Mehrotra predictor–corrector for one :class:`ConeQP`; everything that does not
    depend on the costs ``(a, b)`` (operators in the order used, the cell data of the
    kernels, the symbolic factorization) is prepared once and reused by every
    :meth:`solve`. Every tolerance and limit is in ``settings``
    (:class:`InteriorPointSettings`); ``settings.kernels`` chooses the implementation of
    the point-wise work (:func:`kernel_set`)."""

    def __init__(self, qp: ConeQP, settings: InteriorPointSettings | None = None) -> None:
        self.qp = qp
        self.settings = settings or InteriorPointSettings()
        ng = qp.f.shape[0]
        self.ng, self.n_cell = ng, qp.cell_dofs.shape[0]
        # sizes from the data: n_gauss points per cell, n_strain components, k cell dofs
        _, self.n_gauss, self.n_strain, self.cell_size = qp.E_local.shape
        self.cone = 1 + self.n_strain  # the second-order cones' size
        ns = self.n_strain
        if qp.f.shape != (ng, ns) or ng != self.n_cell * self.n_gauss or qp.E.shape[0] != ns * ng:
            raise ValueError(
                f"ConeQP: E_local {qp.E_local.shape}, f {qp.f.shape} and E {qp.E.shape} disagree on "
                f"the points and strain components"
            )
        # E with component-major rows: (E x) reshaped to (n_strain, ng) without a copy
        order = (ns * np.arange(ng)[None, :] + np.arange(ns)[:, None]).ravel()
        self.E = qp.E[order].tocsr()
        self.ET = self.E.T.tocsr()
        self.f = np.ascontiguousarray(qp.f.T)
        self.G, self.GT = qp.G.tocsr(), qp.G.T.tocsr()
        self.E_local = qp.E_local
        self.free = ~qp.clamped
        n = qp.P.shape[0]
        self.dim = qp.node_dofs.shape[1]  # a node's velocity components
        self.factorization = resolve(self.settings.factorization, n, self.settings.pardiso_min_unknowns, self.dim)
        self.system = _ReducedSystem(qp, self.factorization)
        self.kernels = kernel_set(self.settings, self)

    def strain(self, x: np.ndarray) -> np.ndarray:
        """``E x + f`` as a ``(n_strain, ng)`` array."""
        return (self.E @ x).reshape(self.n_strain, self.ng) + self.f

    def _cold_point(self, x, e, dphi):
        """``(s, z, s_l, y)`` of a cold start at ``x``: ``t = ||e|| + cold_shift``, slacks
        ``max(Gx + h, 0) + cold_shift``, ``z0 = φ'(t)`` (at least ``cold_dual_floor`` times
        its mean), ``z1 = 0``, ``y`` centred on the mean ``t z0``."""
        st, ng = self.settings, self.ng
        s = np.empty((self.cone, ng))
        s[0] = np.sqrt(dot(e, e)) + st.cold_shift
        s[1:] = e
        z = np.zeros((self.cone, ng))
        z[0] = dphi(s[0])
        z[0] = np.maximum(z[0], st.cold_dual_floor * max(float(np.mean(z[0])), 1e-300))
        sl = np.maximum(self.G @ x + self.qp.h, 0.0) + st.cold_shift
        y = float(np.mean(s[0] * z[0])) / sl
        return s, z, sl, y

    def _warm_point(self, x, e, warm, shift, dphi):
        """``(s, z, s_l, y)`` of a start at ``x`` from the duals ``warm = (z, y)`` of a
        neighbouring problem: ``t = ||e|| + shift``, slacks ``max(Gx + h, 0) + shift``, the
        duals pushed inside their cones by ``shift`` times their mean size (``z0`` at least
        ``φ'(t)`` and ``||z1||``)."""
        z_w, y_w = np.ascontiguousarray(np.asarray(warm[0]).T), np.asarray(warm[1])
        scale = float(np.mean(np.abs(z_w[0])))
        s = np.empty((self.cone, self.ng))
        s[0] = np.sqrt(dot(e, e)) + shift
        s[1:] = e
        z = z_w.copy()
        z[0] = np.maximum(np.maximum(z_w[0], dphi(s[0])), np.sqrt(dot(z_w[1:], z_w[1:]))) + shift * scale
        sl = np.maximum(self.G @ x + self.qp.h, 0.0) + shift
        y = np.maximum(y_w, 0.0) + shift * scale
        return s, z, sl, y

    def _warm_shift(self, x, e, warm, a, b, dphi, tol):
        """The shift of a warm start sized by what the new costs ``(a, b)`` change at the
        warm point, and the warm point itself where it already solves the new problem.

        The warm point pushed only ``warm_shift_min`` inside the cones is measured first:
        with a merit within ``tol`` it is the answer (returned as a solved
        :class:`IPMResult` with no factorization). Otherwise each point's relative change
        of its t-stationarity, ``ρ_g = |φ'_g(t_g) − z0_g| / z0_g`` (the warm dual ``z0``
        is the old ``φ'(t)``), and the typical one, the median, size the shift
        ``δ = clip(warm_shift_gain · median ρ, warm_shift_min, warm_shift)``. While the
        tangent floor falls every rigid point's slope changes by ``10^(1−r) − 1`` and the
        shift is ``warm_shift``; in the tail of the alternation, where a step cracks a few
        cells at a front and most points keep their costs, it is near ``warm_shift_min``
        (a warm point pushed far inside must re-converge; one left near the boundary of
        the cones that did not move does not). The steps solved to a rougher tolerance
        than ``settings.tolerance`` (the floor still falling, the intermediate stages of
        the continuation: the steps that choose the path) keep ``warm_shift``: sized
        there too, the continuation start of the heavy bar at 50 m/s ended at a
        stationary point 1.9e-4 higher (``docs/performance.md``). Returns ``(δ, None)``
        or ``(δ, result)``."""
        st = self.settings
        probe = self._warm_point(x, e, warm, st.warm_shift_min, dphi)
        ev = self._measure(x, *probe, a, b)
        if ev.merit <= tol:
            accepted = IPMResult(x, probe[0][0].copy(), np.ascontiguousarray(ev.z_chk.T), probe[3], 0, ev.objective,
                                 IPMStatus.SOLVED, *ev.parts, warm_shift=st.warm_shift_min)
            return st.warm_shift_min, accepted
        if tol > st.tolerance:  # a rough step: the fixed shift (see the docstring)
            return st.warm_shift, None
        z0 = np.abs(np.asarray(warm[0])[:, 0])
        rho = np.abs(dphi(probe[0][0]) - z0) / np.maximum(z0, 1e-300)
        return float(np.clip(st.warm_shift_gain * np.median(rho), st.warm_shift_min, st.warm_shift)), None

    def _measure(self, x, s, z, sl, y, a, b) -> "_Evaluation":
        """The residuals of the KKT system at ``(x, s, z, s_l, y)`` and the merit of the
        point (see :class:`_Evaluation`)."""
        qp, st, free = self.qp, self.settings, self.free
        Px, Gx, Gy, ETz = qp.P @ x, self.G @ x, self.GT @ y, self.ET @ z[1:].ravel()
        r_x = Px + qp.c - ETz - Gy
        r_x[~free] = 0.0
        # Convergence is tested on the dual point ž with ž0 = max(φ'(t), ||z1||): it
        # meets the t-stationarity exactly wherever the cone allows. At a point going
        # rigid (t -> 0) the exact condition is ||z1|| ≤ φ'(0+) = a (q > 1), but along
        # the way φ'(t) − a = q b t^(q−1) ≈ 0.8 q b even at t = 1e-12 for q = 1.01:
        # it cannot be met in floating point. Points with t ≤ settings.rigid count as
        # rigid here (a threshold of the method, far below the KKT check's).
        r_t, d2, z_chk0, phi_sum, r_t_chk, z_chk_max, sz, sz_chk = self.kernels.point_terms(s, z, a, b, qp.q, st.rigid)
        r_l = sl - (Gx + qp.h)
        objective = float(0.5 * x @ Px + qp.c @ x + phi_sum)
        z_chk = z.copy()
        z_chk[0] = z_chk0
        # residuals relative to the terms they balance (as a conic solver measures them)
        dual = max(_rel(r_x, 1.0, qp.c, Px, ETz, Gy), r_t_chk / max(1.0, z_chk_max))
        primal = _rel(r_l, 1.0, qp.h, Gx, sl)
        gap_chk = float(sz_chk + sl @ y)
        gap = float(sz + sl @ y)
        res = max(primal, dual)
        gap_rel = gap_chk / max(1.0, abs(objective))
        return _Evaluation(r_x, r_t, d2, r_l, objective, z_chk, primal, dual, gap, gap_rel, res, max(res, gap_rel))

    def solve(
        self,
        a: np.ndarray,
        b: np.ndarray,
        x0: np.ndarray,
        tol: float | None = None,
        warm: tuple[np.ndarray, np.ndarray] | None = None,
        refinement: int | None = None,
    ) -> IPMResult:
        """Minimize with ``φ_g(t) = a_g t + b_g t^q`` from the primal guess ``x0`` (any
        point: the inequalities may be violated there) to the merit ``tol`` (default
        ``settings.tolerance``). The cone variables start at
        ``t = ||E x0 + f|| + cold_shift``, the slacks at ``max(G x0 + h, 0) + cold_shift``.

        ``warm = (z, y)``, the duals of a neighbouring problem (the previous outer
        iteration's), starts the duals there, pushed inside their cones, and the primal
        cone and slack variables a shift ``δ`` from the boundary: the barrier then starts
        near the end of the previous solve instead of at its beginning. ``δ`` is sized by
        how much the new costs change the warm point's t-stationarity, between
        ``warm_shift_min`` and ``warm_shift`` (:meth:`_warm_shift`; ``warm_shift`` itself
        where ``warm_shift_min ≥ warm_shift``); a warm point that already meets ``tol`` is
        returned as it is, with no factorization. ``refinement``
        (default ``settings.refinement``): rounds of iterative refinement of each corrector."""
        qp, ng, st, kern = self.qp, self.ng, self.settings, self.kernels
        tol = st.tolerance if tol is None else tol
        refinement = st.refinement if refinement is None else refinement
        q = qp.q
        a = np.array(np.broadcast_to(a, (ng,)), dtype=np.float64)  # contiguous and writable,
        b = np.array(np.broadcast_to(b, (ng,)), dtype=np.float64)  # as the kernels are compiled for
        free = self.free
        E, ET, G, GT = self.E, self.ET, self.G, self.GT

        def dphi(t):
            return slope(t, a, b, q)

        x = np.where(free, x0, 0.0)
        e = self.strain(x)
        shift = None
        if warm is None:
            s, z, sl, y = self._cold_point(x, e, dphi)
        elif st.warm_shift_min >= st.warm_shift:  # a fixed shift
            shift = st.warm_shift
            s, z, sl, y = self._warm_point(x, e, warm, shift, dphi)
        else:  # a warm point within tol is the answer; otherwise the shift (see _warm_shift)
            shift, accepted = self._warm_shift(x, e, warm, a, b, dphi, tol)
            if accepted is not None:
                return accepted
            s, z, sl, y = self._warm_point(x, e, warm, shift, dphi)
        nu = ng + qp.h.size
        status, history, best, factorizations = None, [], None, 0

        def stalled() -> IPMResult:
            """The best iterate, returned when the iteration stalled below almost_tolerance."""
            _, x_b, t_b, z_b, y_b, obj_b, parts = best
            return IPMResult(x_b, t_b, np.ascontiguousarray(z_b.T), y_b, factorizations, obj_b, IPMStatus.ALMOST_SOLVED,
                             *parts, warm_shift=shift)

        for it in range(1, st.max_iterations + 2):
            ev = self._measure(x, s, z, sl, y, a, b)
            if not (np.isfinite(ev.res) and np.isfinite(ev.gap)):
                raise IPMFailure(f"non-finite residual at iteration {it}", factorizations)
            r_x, r_t, d2, r_l, objective, z_chk = ev.r_x, ev.r_t, ev.d2, ev.r_l, ev.objective, ev.z_chk
            res, gap, gap_rel, merit, parts = ev.res, ev.gap, ev.gap_rel, ev.merit, ev.parts
            history.append(merit)
            if merit <= tol:
                status = IPMStatus.SOLVED
                break
            if best is None or merit < best[0]:
                best = (merit, x, s[0].copy(), z_chk, y, objective, parts)
            w_ = st.stall_window
            if len(history) > w_ and merit <= st.almost_tolerance and history[-w_] <= 2.0 * merit:
                return stalled()  # at the limit of the arithmetic
            if factorizations == st.max_iterations:
                break
            mu = gap / nu
            sc = kern.scaling(s, z, d2)
            D = y / sl
            self.system.factorize(kern.matrix_values(sc, D))
            factorizations += 1

            def newton(R1, R2, R3, R4, R5):
                """The Newton system, rows: momentum ``PΔx − EᵀΔz1 − GᵀΔy = R1``; t
                ``φ''Δt − Δz0 = R2``; cones ``WΔz + W⁻¹Δs = R3``; slacks ``Δs_l − GΔx = R4``;
                complementarity ``yΔs_l + s_lΔy = R5`` — reduced to ``K Δx = rhs``."""
                u, w_e = kern.reduce_rhs(sc, R2, R3)
                rhs = R1 + ET @ w_e.ravel() + GT @ (R5 / sl - D * R4)
                rhs[~free] = 0.0
                dx = self.system.solve(rhs)
                if not np.all(np.isfinite(dx)):
                    raise IPMFailure(f"the reduced Newton system is singular at iteration {it}", factorizations)
                ds, dz = kern.recover(sc, R2, u, (E @ dx).reshape(self.n_strain, ng))
                dsl = G @ dx + R4
                dy = R5 / sl - D * dsl
                return dx, ds, dz, dsl, dy

            def residuals(R, d):
                dx, ds, dz, dsl, dy = d
                r1 = R[0] - (qp.P @ dx - ET @ dz[1:].ravel() - GT @ dy)
                r1[~free] = 0.0
                r2, r3 = kern.cone_residuals(sc, d2, R[1], R[2], ds, dz)
                r4 = R[3] - (dsl - G @ dx)
                r5 = R[4] - (y * dsl + sl * dy)
                return r1, r2, r3, r4, r5

            def direction(R3: np.ndarray, rc_l: np.ndarray, refine: int):
                R = (-r_x, -r_t, R3, -r_l, rc_l)
                d = newton(*R)
                for _ in range(refine):  # iterative refinement on the unreduced system
                    c = newton(*residuals(R, d))
                    d = tuple(a + b for a, b in zip(d, c))
                return d

            # predictor (affine scaling), then Mehrotra's corrector
            dx, ds, dz, dsl, dy = direction(kern.complementarity_rhs(sc), -sl * y, 0)
            alpha = min(1.0, kern.max_step(s, ds, z, dz, sl, dsl, y, dy))
            gap_aff = kern.gap_after(s, ds, z, dz, sl, dsl, y, dy, alpha)
            sigma = min(1.0, max(0.0, gap_aff / gap)) ** 3
            if res > st.balance * gap_rel:
                # the residual lags far behind the complementarity: re-centre rather than
                # let μ run to zero ahead of feasibility
                sigma = max(sigma, st.sigma_min)
            rc_l = -sl * y - dsl * dy + sigma * mu
            dx, ds, dz, dsl, dy = direction(kern.complementarity_rhs(sc, ds, dz, sigma * mu), rc_l, refinement)
            alpha = min(1.0, st.step_fraction * kern.max_step(s, ds, z, dz, sl, dsl, y, dy))
            # rounding can put a point just outside a cone whose boundary it approaches:
            # shorten the step until every cone variable is strictly inside
            for _ in range(st.backtrack_tries):
                if kern.inside_after(s, ds, z, dz, alpha):
                    break
                alpha *= st.backtrack_factor
            else:
                if best[0] <= st.almost_tolerance:
                    return stalled()
                raise IPMFailure(f"no step keeps the iterate inside the cones at iteration {it}", factorizations)
            x = x + alpha * dx
            s, z = s + alpha * ds, z + alpha * dz
            sl = sl + alpha * dsl
            y = y + alpha * dy
            if q > 1.0:
                # t-stationarity restored where the dual cone allows it (z0 -> φ'(t),
                # keeping half of z's distance to the boundary; see the note on ž)
                kern.restore_stationarity(s, z, a, b, q, st.boundary_margin)
        if status is None:
            if best is not None and best[0] <= st.almost_tolerance:
                return stalled()  # out of iterations, but its best iterate is as good as a stall's
            raise IPMFailure(
                f"no convergence in {st.max_iterations} iterations (residual {res:.1e}, gap {gap_rel:.1e})", factorizations
            )
        return IPMResult(x, s[0].copy(), np.ascontiguousarray(z_chk.T), y, factorizations, objective, status, *parts,
                         warm_shift=shift)
