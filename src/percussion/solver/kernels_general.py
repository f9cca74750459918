"""Fused Numba kernels of the interior-point iteration for second-order cones of any size.

:mod:`.kernels` unrolls each point's four components (the plane strain rates' cones,
``1 + 3``); the kernels here do the same arithmetic with loops over the ``k``
components of each cone, ``k`` read from the arrays: the 3-D strain rates' cones of size
``1 + 6 = 7``, and any other. Cells may have any number of Gauss points and of dofs.
:class:`NumbaKernelsGeneral` has the interface of :class:`~.kernel_sets.NumpyKernels`;
:func:`~.kernel_sets.kernel_set` takes it for cones of size other than 4.

Notation as in :mod:`.kernels`. A point's algebra (``W v``, ``W⁻¹ v``, ``W⁻² v``, the
Jordan solve, the step to the boundary) is written once, on a column ``g`` of a
``(k, ng)`` array, compiled into the kernels that call it (no call, no reference
counting per point); the vectors a point needs only in passing (``W⁻¹Δs``, ``WΔz`` of
Mehrotra's corrector) are formed component by component where they are used. The sums
run in the order of the numpy code (:mod:`.cones`), so that the results agree with it to
rounding. Compiled on first use and cached as :mod:`.kernels` is (:func:`.kernels._jit`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .kernels import NumbaKernels, _costs, _jit, _slope


def _inline(fn):
    """A point's algebra, compiled into each kernel that calls it (``inline="always"``:
    no call, and no reference counting of the arrays it is passed, per point)."""
    return numba.njit(inline="always", error_model="numpy")(fn)

__all__ = [
    "NumbaKernelsGeneral",
    "assemble_general",
    "complementarity_rhs_general",
    "cone_residuals_general",
    "inside_after_general",
    "max_step_general",
    "nt_scaling_general",
    "point_terms_general",
    "recover_general",
    "reduce_rhs_general",
    "restore_stationarity_general",
    "strain_columns",
    "warm_up_general",
]


# ---------------------------------------------------------------- one point's algebra


@_inline
def _dot1(u, gu, v, gv):
    """``u1ᵀv1`` of columns ``gu`` of ``u`` and ``gv`` of ``v`` (the vector parts)."""
    acc = u[1, gu] * v[1, gv]
    for k in range(2, u.shape[0]):
        acc += u[k, gu] * v[k, gv]
    return acc


@_inline
def _jdet(v, g):
    """``v0² − ||v1||²`` of column ``g`` as ``(v0 − ||v1||)(v0 + ||v1||)``."""
    r = math.sqrt(_dot1(v, g, v, g))
    return (v[0, g] - r) * (v[0, g] + r)


@_inline
def _apply_w(w, eta, g, v, gv, out, go):
    """``out[:, go] = W v[:, gv]`` (``W = η W̄`` of point ``g``; ``out`` may be ``v``)."""
    p = _dot1(w, g, v, gv)
    f = v[0, gv] + p / (1.0 + w[0, g])
    out[0, go] = eta * (w[0, g] * v[0, gv] + p)
    for k in range(1, w.shape[0]):
        out[k, go] = eta * (v[k, gv] + f * w[k, g])


@_inline
def _apply_w_inv(w, eta, g, v, gv, out, go):
    """``out[:, go] = W⁻¹ v[:, gv] = η⁻¹ J W̄ J v`` (``out`` may be ``v``)."""
    p = -_dot1(w, g, v, gv)
    f = v[0, gv] + p / (1.0 + w[0, g])
    out[0, go] = (w[0, g] * v[0, gv] + p) / eta
    for k in range(1, w.shape[0]):
        out[k, go] = (v[k, gv] - f * w[k, g]) / eta


@_inline
def _apply_w_inv2(w, eta, g, v, gv, out, go):
    """``out[:, go] = W⁻² v[:, gv] = η⁻²(2 (Jw̄)(Jw̄ · v) − J v)`` (``out`` may be ``v``)."""
    c = 2.0 * (w[0, g] * v[0, gv] - _dot1(w, g, v, gv))
    e2 = eta * eta
    out[0, go] = (c * w[0, g] - v[0, gv]) / e2
    for k in range(1, w.shape[0]):
        out[k, go] = (v[k, gv] - c * w[k, g]) / e2


@_inline
def _cone_step(s, gs, d, gd):
    """Largest ``α`` with ``s + α d`` (columns ``gs``, ``gd``) in the cone (``inf`` if the
    ray stays inside): the smallest positive root of ``det(s + α d) = a α² + 2 b α + c``,
    from ``s`` and ``d`` scaled to unit size (``α = c/(√(b² − ac) − b)`` scaled)."""
    nk = s.shape[0]
    ns, nd = abs(s[0, gs]), abs(d[0, gd])
    for k in range(1, nk):
        ns = max(ns, abs(s[k, gs]))
        nd = max(nd, abs(d[k, gd]))
    if not nd > 0:
        nd = 1.0
    i_s, i_d = 1.0 / ns, 1.0 / nd
    s0, d0 = s[0, gs] * i_s, d[0, gd] * i_d
    sk, dk = s[1, gs] * i_s, d[1, gd] * i_d
    dd, sd, ss = dk * dk, sk * dk, sk * sk
    for k in range(2, nk):
        sk, dk = s[k, gs] * i_s, d[k, gd] * i_d
        dd += dk * dk
        sd += sk * dk
        ss += sk * sk
    rd, rs = math.sqrt(dd), math.sqrt(ss)
    a = (d0 - rd) * (d0 + rd)
    b = s0 * d0 - sd
    c = (s0 - rs) * (s0 + rs)
    disc = b * b - a * c
    if disc >= 0 and (a < 0 or b < 0):
        return (c / (math.sqrt(disc) - b)) * ns * i_d
    return math.inf


# ---------------------------------------------------------------- kernels over points


@_jit
def point_terms_general(s, z, a, b, q, rigid):
    """:func:`.kernels.point_terms` for cones of any size: ``(r_t, φ'', ž0, Σ φ(t),
    max |φ' − ž0| (t > rigid), max |ž0|, Σ sᵀz, Σ sᵀž)`` with ``ž0 = max(φ'(t), ||z1||)``."""
    ng = s.shape[1]
    r_t, d2, zc0 = np.empty(ng), np.empty(ng), np.empty(ng)
    phi_sum = r_max = zc_max = gap = gap_chk = 0.0
    for g in range(ng):
        t = s[0, g]
        phi, dphi, d2[g] = _costs(t, a[g], b[g], q)
        phi_sum += phi
        r_t[g] = dphi - z[0, g]
        zc = max(dphi, math.sqrt(_dot1(z, g, z, g)))
        zc0[g] = zc
        if t > rigid:
            r_max = max(r_max, abs(dphi - zc))
        zc_max = max(zc_max, abs(zc))
        s1z1 = _dot1(s, g, z, g)
        gap += s[0, g] * z[0, g] + s1z1
        gap_chk += s[0, g] * zc + s1z1
    return r_t, d2, zc0, phi_sum, r_max, zc_max, gap, gap_chk


@_jit
def nt_scaling_general(s, z, d2):
    """:func:`.kernels.nt_scaling` for cones of any size: ``(w̄, η, λ, κ, c)``."""
    nk, ng = s.shape
    w, lam = np.empty((nk, ng)), np.empty((nk, ng))
    eta, kappa, c_rank = np.empty(ng), np.empty(ng), np.empty(ng)
    for g in range(ng):
        ds = math.sqrt(_jdet(s, g))
        dz = math.sqrt(_jdet(z, g))
        sz = (s[0, g] / ds) * (z[0, g] / dz)
        for k in range(1, nk):
            sz += (s[k, g] / ds) * (z[k, g] / dz)
        gamma2 = 2.0 * math.sqrt(0.5 * (1.0 + sz))
        w[0, g] = (s[0, g] / ds + z[0, g] / dz) / gamma2
        for k in range(1, nk):
            w[k, g] = (s[k, g] / ds - z[k, g] / dz) / gamma2
        e = math.sqrt(ds / dz)
        eta[g] = e
        _apply_w(w, e, g, z, g, lam, g)
        w0 = w[0, g]
        ie = 1.0 / (e * e)
        kk = d2[g] + ie * (2.0 * (w0 * w0) - 1.0)
        kappa[g] = kk
        h = 2.0 * ie * w0
        c_rank[g] = 2.0 * ie - (h * h) / kk
    return w, eta, lam, kappa, c_rank


@_jit
def reduce_rhs_general(w, eta, kappa, R2, R3):
    """:func:`.kernels.reduce_rhs` for cones of any size: ``u = W⁻¹ R3`` and
    ``u1 − H_e0 (u0 + R2)/κ``. Returns ``(u, w_e)``."""
    nk, ng = w.shape
    u, w_e = np.empty((nk, ng)), np.empty((nk - 1, ng))
    for g in range(ng):
        e = eta[g]
        _apply_w_inv(w, e, g, R3, g, u, g)
        h = -2.0 * (1.0 / (e * e)) * w[0, g]
        f = (u[0, g] + R2[g]) / kappa[g]
        for k in range(1, nk):
            w_e[k - 1, g] = u[k, g] - h * w[k, g] * f
    return u, w_e


@_jit
def recover_general(w, eta, kappa, R2, u, de):
    """:func:`.kernels.recover` for cones of any size: ``Δs = ((R2 + u0 − H_e0ᵀΔe)/κ, Δe)``,
    ``Δz = u − W⁻² Δs``. Returns ``(Δs, Δz)``."""
    nk, ng = w.shape
    ds, dz = np.empty((nk, ng)), np.empty((nk, ng))
    for g in range(ng):
        e = eta[g]
        h = -2.0 * (1.0 / (e * e)) * w[0, g]
        he = h * w[1, g] * de[0, g]
        ds[1, g] = de[0, g]
        for k in range(2, nk):
            he += h * w[k, g] * de[k - 1, g]
            ds[k, g] = de[k - 1, g]
        ds[0, g] = (R2[g] + u[0, g] - he) / kappa[g]
        _apply_w_inv2(w, e, g, ds, g, dz, g)
        for k in range(nk):
            dz[k, g] = u[k, g] - dz[k, g]
    return ds, dz


@_jit
def cone_residuals_general(w, eta, d2, R2, R3, ds, dz):
    """:func:`.kernels.cone_residuals` for cones of any size: ``R2 − (φ'' Δs0 − Δz0)`` and
    ``R3 − (W Δz + W⁻¹ Δs)``."""
    nk, ng = w.shape
    r2, r3 = np.empty(ng), np.empty((nk, ng))
    for g in range(ng):
        e = eta[g]
        r2[g] = R2[g] - (d2[g] * ds[0, g] - dz[0, g])
        _apply_w(w, e, g, dz, g, r3, g)  # W Δz, then W⁻¹ Δs added component by component
        p = -_dot1(w, g, ds, g)
        f = ds[0, g] + p / (1.0 + w[0, g])
        r3[0, g] = R3[0, g] - (r3[0, g] + (w[0, g] * ds[0, g] + p) / e)
        for k in range(1, nk):
            r3[k, g] = R3[k, g] - (r3[k, g] + (ds[k, g] - f * w[k, g]) / e)
    return r2, r3


@_jit
def complementarity_rhs_general(lam, w, eta, ds, dz, sigma_mu, corrector):
    """:func:`.kernels.complementarity_rhs` for cones of any size: ``λ⁻¹ ∘ r`` with
    ``r = −λ∘λ`` or, with ``corrector``, ``r = −λ∘λ − (W⁻¹Δs_a)∘(WΔz_a) + σμ e``. The
    components of ``a = W⁻¹Δs_a`` and ``b = WΔz_a`` are formed where they are used, from
    ``a0``, ``b0`` and the factors of :func:`_apply_w_inv`, :func:`_apply_w`; ``r1`` is
    kept in the output, which the Jordan solve then overwrites."""
    nk, ng = lam.shape
    out = np.empty((nk, ng))
    for g in range(ng):
        l0 = lam[0, g]
        r0 = l0 * l0  # the sums from the first component, as numpy's
        for k in range(1, nk):
            r0 += lam[k, g] * lam[k, g]
        r0 = -r0
        for k in range(1, nk):
            out[k, g] = -(l0 * lam[k, g] + l0 * lam[k, g])
        if corrector:
            e, w0 = eta[g], w[0, g]
            pa = -_dot1(w, g, ds, g)
            fa = ds[0, g] + pa / (1.0 + w0)
            pb = _dot1(w, g, dz, g)
            fb = dz[0, g] + pb / (1.0 + w0)
            a0, b0 = (w0 * ds[0, g] + pa) / e, e * (w0 * dz[0, g] + pb)
            ab = a0 * b0
            for k in range(1, nk):
                ak, bk = (ds[k, g] - fa * w[k, g]) / e, e * (dz[k, g] + fb * w[k, g])
                ab += ak * bk
                out[k, g] = out[k, g] - (a0 * bk + b0 * ak)
            r0 = r0 - ab + sigma_mu
        # x with λ ∘ x = r: x0 = (λ0 r0 − λ1ᵀr1)/det λ, x1 = (r1 − x0 λ1)/λ0
        x0 = (l0 * r0 - _dot1(lam, g, out, g)) / _jdet(lam, g)
        out[0, g] = x0
        for k in range(1, nk):
            out[k, g] = (out[k, g] - x0 * lam[k, g]) / l0
    return out


@_jit
def max_step_general(s, ds, z, dz, sl, dsl, y, dy):
    """:func:`.kernels.max_step` for cones of any size."""
    alpha = math.inf
    for g in range(s.shape[1]):
        alpha = min(alpha, _cone_step(s, g, ds, g))
        alpha = min(alpha, _cone_step(z, g, dz, g))
    for i in range(sl.shape[0]):
        if dsl[i] < 0:
            alpha = min(alpha, -sl[i] / dsl[i])
        if dy[i] < 0:
            alpha = min(alpha, -y[i] / dy[i])
    return alpha


@_jit
def _inside_after(v, dv, g, alpha):
    """Whether cone ``g`` of ``v + αΔv`` is strictly inside (``v0 > 0`` and
    ``det = (v0 − ||v1||)(v0 + ||v1||) > 0``)."""
    v0 = v[0, g] + alpha * dv[0, g]
    vv = 0.0
    for k in range(1, v.shape[0]):
        x = v[k, g] + alpha * dv[k, g]
        vv += x * x
    r = math.sqrt(vv)
    return v0 > 0 and (v0 - r) * (v0 + r) > 0


@_jit
def inside_after_general(s, ds, z, dz, alpha):
    """Whether ``s + αΔs`` and ``z + αΔz`` are strictly inside every cone."""
    for g in range(s.shape[1]):
        if not (_inside_after(s, ds, g, alpha) and _inside_after(z, dz, g, alpha)):
            return False
    return True


@_jit
def restore_stationarity_general(s, z, a, b, q, margin):
    """:func:`.kernels.restore_stationarity` for cones of any size (in place)."""
    for g in range(s.shape[1]):
        dphi = _slope(s[0, g], a[g], b[g], q)
        nz1 = math.sqrt(_dot1(z, g, z, g))
        z0 = max(dphi, nz1 + 0.5 * (z[0, g] - nz1))
        if z0 - nz1 > margin * z0:
            z[0, g] = z0


# ---------------------------------------------------------------- kernels over cells


def strain_columns(E_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The local dofs each strain component reads: ``(count, columns)``, ``columns[k, :count[k]]``
    the dofs ``j`` (ascending) where ``E_local[c, g, k, j] ≠ 0`` for some cell ``c`` and
    point ``g`` (a hexahedron's ``Exx`` reads the 8 ``x`` dofs, ``√2 Eyz`` the 16 ``y`` and
    ``z`` dofs: 72 of the 144 entries of ``E_g``)."""
    used = (E_local != 0).any(axis=(0, 1))
    count = used.sum(axis=1).astype(np.int64)
    columns = np.zeros(used.shape, dtype=np.int64)
    for k, row in enumerate(used):
        columns[k, :count[k]] = np.flatnonzero(row)
    return count, columns


@_jit
def assemble_general(data, pos_pair, pos_node, E_local, n_cols, cols, w, eta, c_rank, D, G_cell, G_node):
    """:func:`.kernels.assemble` for cells of any number ``n_gauss`` of points, ``k`` of
    dofs and strain components ``n_s``: adds every cell's block
    ``K_c = Bᵀ diag(ω) B + D_c G_c G_cᵀ`` (``B`` the ``n_gauss (n_s + 1)`` rows
    ``[E_g; w̄1_gᵀE_g]_g``, ``ω = (η⁻², …, η⁻², c)_g``) and every contact node's
    ``D_j G_j G_jᵀ`` to ``data`` at ``pos_pair``, ``pos_node`` (``−1``: not assembled).

    ``K_c = Σ_r ω_r B_rᵀ B_r`` is summed as rank-one updates in the order of the rows
    ``r``; the update of row ``k`` of ``E_g`` runs over the rows ``i`` of ``K_c`` in
    ``cols[k, :n_cols[k]]`` only (:func:`strain_columns`), since the others are
    ``0 · B_r`` (exact zeros: the sums, and so the blocks, are those of all the rows)."""
    m, n_gauss, n_s, nd = E_local.shape
    K = np.empty((nd, nd))
    ew = np.empty(nd)
    for c in range(m):
        # rank-one updates, each along a whole row j of K: independent along j, so the
        # compiler vectorizes them (a triangular j range runs 3× slower)
        K[:] = 0.0
        for gl in range(n_gauss):
            g = n_gauss * c + gl
            ie = 1.0 / (eta[g] * eta[g])
            w_k = w[1, g]
            for j in range(nd):
                ew[j] = w_k * E_local[c, gl, 0, j]
            for k in range(n_s):
                if k > 0:
                    w_k = w[k + 1, g]
                    for j in range(nd):
                        ew[j] += w_k * E_local[c, gl, k, j]
                for ii in range(n_cols[k]):
                    i = cols[k, ii]
                    wi = ie * E_local[c, gl, k, i]
                    for j in range(nd):
                        K[i, j] += wi * E_local[c, gl, k, j]
            cg = c_rank[g]
            for i in range(nd):
                wi = cg * ew[i]
                for j in range(nd):
                    K[i, j] += wi * ew[j]
        kp = 0
        for i in range(nd):
            for j in range(i, nd):
                p = pos_pair[c, kp]
                kp += 1
                if p >= 0:
                    data[p] += K[i, j] + D[c] * (G_cell[c, i] * G_cell[c, j])
    nn = pos_node.shape[1]
    for n in range(pos_node.shape[0]):
        for i in range(nn):
            for j in range(nn):
                p = pos_node[n, i, j]
                if p >= 0:
                    data[p] += D[m + n] * (G_node[n, i] * G_node[n, j])


def warm_up_general() -> None:
    """Compile (or load from the cache) every kernel here for the argument types the
    solver passes, on a one-cell problem of the 3-D shapes (one compilation serves every
    cone size)."""
    nk, n_gauss, nd, m = 7, 8, 24, 1
    ng = n_gauss * m
    s = np.empty((nk, ng))
    s[0], s[1:] = 2.0, 0.5
    a, b = np.ones(ng), np.ones(ng)
    r_t, d2, _, _, _, _, _, _ = point_terms_general(s, s.copy(), a, b, 1.01, 1e-11)
    w, eta, lam, kappa, c_rank = nt_scaling_general(s, s.copy(), d2)
    data = np.zeros(1)
    E_local = np.zeros((m, n_gauss, nk - 1, nd))
    assemble_general(data, np.full((m, nd * (nd + 1) // 2), -1, dtype=np.int64), np.full((1, 3, 3), -1, dtype=np.int64),
                     E_local, *strain_columns(E_local), w, eta, c_rank, np.ones(m + 1), np.zeros((m, nd)),
                     np.zeros((1, 3)))
    R3 = complementarity_rhs_general(lam, w, eta, lam, lam, 0.0, False)
    u, _ = reduce_rhs_general(w, eta, kappa, r_t, R3)
    ds, dz = recover_general(w, eta, kappa, r_t, u, np.zeros((nk - 1, ng)))
    cone_residuals_general(w, eta, d2, r_t, R3, ds, dz)
    sl = np.ones(2)
    max_step_general(s, ds, s, dz, sl, sl.copy(), sl.copy(), sl.copy())
    inside_after_general(s, ds, s, dz, 0.5)
    restore_stationarity_general(s, s.copy(), a, b, 1.01, 1e-8)


# ---------------------------------------------------------------- the kernel set


class NumbaKernelsGeneral(NumbaKernels):
    """:class:`~.kernels.NumbaKernels` with the kernels above in place of the unrolled
    ones (same interface, same results to rounding), bound to one solver's data; ``sc`` is
    the tuple ``(w̄, η, λ, κ, c)`` of :func:`nt_scaling_general`. The cell blocks are
    assembled from the nonzero columns of each strain row (:func:`strain_columns`)."""

    point_terms = staticmethod(point_terms_general)
    scaling = staticmethod(nt_scaling_general)
    max_step = staticmethod(max_step_general)
    inside_after = staticmethod(inside_after_general)
    restore_stationarity = staticmethod(restore_stationarity_general)
    _reduce_rhs = staticmethod(reduce_rhs_general)
    _recover = staticmethod(recover_general)
    _cone_residuals = staticmethod(cone_residuals_general)
    _complementarity_rhs = staticmethod(complementarity_rhs_general)

    def __init__(self, solver) -> None:
        super().__init__(solver)
        self.n_cols, self.cols = strain_columns(self.E_local)

    def matrix_values(self, sc, D):
        sys_ = self.system
        data = sys_.held_data.copy()
        assemble_general(data, sys_.pos_pair, sys_.pos_node, self.E_local, self.n_cols, self.cols, sc[0], sc[1], sc[4],
                         D, self.G_cell, self.G_node)
        return data
