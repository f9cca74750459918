"""Fused per-point and per-cell kernels of the interior-point iteration (Numba).

The numpy implementation of one interior-point iteration (:mod:`.interior_point`,
:class:`~.interior_point.NumpyKernels`, with the cone algebra of :mod:`.cones`) makes a
``(4, ng)`` temporary for nearly every operation. The kernels here do the same
arithmetic in one pass over the Gauss points (or the cells), keeping each point's four
components in registers: same formulas, no temporaries beyond the results, one loop per
operation of the method. :class:`NumbaKernels` has the interface of
:class:`~.interior_point.NumpyKernels`; ``InteriorPointSettings.kernels`` chooses.

Notation (as in :mod:`.cones`): a cone quantity ``v = (v0, v1)`` is a column of a
``(4, ng)`` array, ``J = diag(1, −1, −1, −1)``; the Nesterov–Todd scaling at ``(s, z)``
is ``W = η W̄``, ``W̄ v = (w̄0 v0 + w̄1ᵀv1, v1 + (v0 + w̄1ᵀv1/(1 + w̄0)) w̄1)``,
``W⁻¹ = η⁻¹ J W̄ J``, ``W⁻² = η⁻²(2 (Jw̄)(Jw̄)ᵀ − J)``; the Jordan product is
``u ∘ v = (uᵀv, u0 v1 + v0 u1)``.

The operations are written in the order of the numpy code, so that most results agree
with it to the last bit; the sums over points (objective, gaps) are sequential here and
pairwise in numpy, so those agree to rounding. The point costs ``φ``, ``φ′``, ``φ″`` are
the functions of :mod:`.point_costs`, compiled here and evaluated vectorized there.
Compiled on first use and cached next to this module (``cache=True``),
or where ``NUMBA_CACHE_DIR`` says; where no cache directory is writable the kernels are
compiled in each process instead.

About 430 lines: one kernel per operation of the iteration, each short, kept together so
that the fused code can be read against :class:`~.kernel_sets.NumpyKernels` in one place.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import point_costs

__all__ = [
    "NumbaKernels",
    "assemble",
    "complementarity_rhs",
    "cone_residuals",
    "gap_after",
    "inside_after",
    "max_step",
    "nt_scaling",
    "point_terms",
    "recover",
    "reduce_rhs",
    "restore_stationarity",
    "warm_up",
]


def _jit(fn):
    """``numba.njit(cache=True)``, or without the cache where numba finds no writable
    cache directory (it raises at decoration then). Floating-point errors follow numpy
    (``error_model="numpy"``: a division by zero gives ``inf`` or ``nan``, which the
    iteration detects, instead of raising ``ZeroDivisionError``)."""
    try:
        return numba.njit(cache=True, error_model="numpy")(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return numba.njit(error_model="numpy")(fn)


# ---------------------------------------------------------------- one point's algebra

_costs = _jit(point_costs.costs)  # φ, φ′, φ″ of a point's t: the numpy kernels' definition


@_jit
def _slope(t, a, b, q):
    """``φ′(t)`` alone (:func:`.point_costs.slope`; the compiler drops the rest of ``_costs``)."""
    return _costs(t, a, b, q)[1]



@_jit
def _jdet(v0, v1, v2, v3):
    """``v0² − ||v1||²`` as ``(v0 − ||v1||)(v0 + ||v1||)``."""
    r = math.sqrt(v1 * v1 + v2 * v2 + v3 * v3)
    return (v0 - r) * (v0 + r)


@_jit
def _apply_w(w0, w1, w2, w3, eta, v0, v1, v2, v3):
    """``W v = η W̄ v``."""
    p = w1 * v1 + w2 * v2 + w3 * v3
    f = v0 + p / (1.0 + w0)
    return eta * (w0 * v0 + p), eta * (v1 + f * w1), eta * (v2 + f * w2), eta * (v3 + f * w3)


@_jit
def _apply_w_inv(w0, w1, w2, w3, eta, v0, v1, v2, v3):
    """``W⁻¹ v = η⁻¹ J W̄ J v``."""
    p = -(w1 * v1 + w2 * v2 + w3 * v3)
    f = v0 + p / (1.0 + w0)
    return (w0 * v0 + p) / eta, (v1 - f * w1) / eta, (v2 - f * w2) / eta, (v3 - f * w3) / eta


@_jit
def _apply_w_inv2(w0, w1, w2, w3, eta, v0, v1, v2, v3):
    """``W⁻² v = η⁻²(2 (Jw̄)(Jw̄ · v) − J v)``."""
    c = 2.0 * (w0 * v0 - (w1 * v1 + w2 * v2 + w3 * v3))
    e2 = eta * eta
    return (c * w0 - v0) / e2, (v1 - c * w1) / e2, (v2 - c * w2) / e2, (v3 - c * w3) / e2


@_jit
def _jordan_solve(l0, l1, l2, l3, r0, r1, r2, r3):
    """``x`` with ``λ ∘ x = r``: ``x0 = (λ0 r0 − λ1ᵀr1)/det λ``, ``x1 = (r1 − x0 λ1)/λ0``."""
    x0 = (l0 * r0 - (l1 * r1 + l2 * r2 + l3 * r3)) / _jdet(l0, l1, l2, l3)
    return x0, (r1 - x0 * l1) / l0, (r2 - x0 * l2) / l0, (r3 - x0 * l3) / l0


@_jit
def _cone_step(s0, s1, s2, s3, d0, d1, d2, d3):
    """Largest ``α`` with ``s + α d`` in the cone (``inf`` if the ray stays inside): the
    smallest positive root of ``det(s + α d) = a α² + 2 b α + c``, from ``s`` and ``d``
    scaled to unit size (``α = c/(√(b² − ac) − b)`` in the scaled variables)."""
    ns = max(abs(s0), abs(s1), abs(s2), abs(s3))
    nd = max(abs(d0), abs(d1), abs(d2), abs(d3))
    if not nd > 0:
        nd = 1.0
    i_s, i_d = 1.0 / ns, 1.0 / nd
    s0, s1, s2, s3 = s0 * i_s, s1 * i_s, s2 * i_s, s3 * i_s
    d0, d1, d2, d3 = d0 * i_d, d1 * i_d, d2 * i_d, d3 * i_d
    a = _jdet(d0, d1, d2, d3)
    b = s0 * d0 - (s1 * d1 + s2 * d2 + s3 * d3)
    c = _jdet(s0, s1, s2, s3)
    disc = b * b - a * c
    if disc >= 0 and (a < 0 or b < 0):
        return (c / (math.sqrt(disc) - b)) * ns * i_d
    return math.inf


# ---------------------------------------------------------------- kernels over points


@_jit
def point_terms(s, z, a, b, q, rigid):
    """The point-wise part of the residuals and of the Newton matrix at ``t = s0``:

    ``φ(t)``, ``φ'(t)``, ``φ''(t)`` of :func:`.point_costs.costs`; ``r_t = φ'(t) − z0``;
    the check point ``ž0 = max(φ'(t), ||z1||)`` and its residual ``φ'(t) − ž0`` where
    ``t > rigid``. Returns ``(r_t, φ'', ž0, Σ φ(t), max |φ' − ž0|, max |ž0|, Σ sᵀz,
    Σ sᵀž)``."""
    ng = s.shape[1]
    r_t, d2, zc0 = np.empty(ng), np.empty(ng), np.empty(ng)
    phi_sum = r_max = zc_max = gap = gap_chk = 0.0
    for g in range(ng):
        t = s[0, g]
        phi, dphi, d2[g] = _costs(t, a[g], b[g], q)
        phi_sum += phi
        r_t[g] = dphi - z[0, g]
        nz1 = math.sqrt(z[1, g] * z[1, g] + z[2, g] * z[2, g] + z[3, g] * z[3, g])
        zc = max(dphi, nz1)
        zc0[g] = zc
        if t > rigid:
            r_max = max(r_max, abs(dphi - zc))
        zc_max = max(zc_max, abs(zc))
        s1z1 = s[1, g] * z[1, g] + s[2, g] * z[2, g] + s[3, g] * z[3, g]
        gap += s[0, g] * z[0, g] + s1z1
        gap_chk += s[0, g] * zc + s1z1
    return r_t, d2, zc0, phi_sum, r_max, zc_max, gap, gap_chk


@_jit
def nt_scaling(s, z, d2):
    """Nesterov–Todd scaling of every cone and the coefficients of the reduced system:

    ``s̄ = s/√det s``, ``z̄ = z/√det z``, ``γ = √((1 + s̄ᵀz̄)/2)``,
    ``w̄ = (s̄0 + z̄0, s̄1 − z̄1)/(2γ)``, ``η = (det s/det z)^(1/4)``, ``λ = W z``;
    ``κ = φ'' + η⁻²(2 w̄0² − 1)`` (the t-row pivot), ``c = 2η⁻² − (2η⁻² w̄0)²/κ``
    (the rank-one weight of ``S = η⁻² I + c w̄1 w̄1ᵀ``). Returns ``(w̄, η, λ, κ, c)``."""
    ng = s.shape[1]
    w, lam = np.empty((4, ng)), np.empty((4, ng))
    eta, kappa, c_rank = np.empty(ng), np.empty(ng), np.empty(ng)
    for g in range(ng):
        ds = math.sqrt(_jdet(s[0, g], s[1, g], s[2, g], s[3, g]))
        dz = math.sqrt(_jdet(z[0, g], z[1, g], z[2, g], z[3, g]))
        sb0, sb1, sb2, sb3 = s[0, g] / ds, s[1, g] / ds, s[2, g] / ds, s[3, g] / ds
        zb0, zb1, zb2, zb3 = z[0, g] / dz, z[1, g] / dz, z[2, g] / dz, z[3, g] / dz
        gamma2 = 2.0 * math.sqrt(0.5 * (1.0 + (sb0 * zb0 + sb1 * zb1 + sb2 * zb2 + sb3 * zb3)))
        w0, w1, w2, w3 = (sb0 + zb0) / gamma2, (sb1 - zb1) / gamma2, (sb2 - zb2) / gamma2, (sb3 - zb3) / gamma2
        e = math.sqrt(ds / dz)
        w[0, g], w[1, g], w[2, g], w[3, g] = w0, w1, w2, w3
        eta[g] = e
        lam[0, g], lam[1, g], lam[2, g], lam[3, g] = _apply_w(w0, w1, w2, w3, e, z[0, g], z[1, g], z[2, g], z[3, g])
        ie = 1.0 / (e * e)
        k = d2[g] + ie * (2.0 * (w0 * w0) - 1.0)
        kappa[g] = k
        h = 2.0 * ie * w0
        c_rank[g] = 2.0 * ie - (h * h) / k
    return w, eta, lam, kappa, c_rank


@_jit
def reduce_rhs(w, eta, kappa, R2, R3):
    """The point-wise part of the reduced right-hand side: ``u = W⁻¹ R3`` and
    ``u1 − H_e0 (u0 + R2)/κ`` with ``H_e0 = −2η⁻² w̄0 w̄1`` (``W⁻²[1:, 0]``); the caller
    adds ``Eᵀ`` of the latter. Returns ``(u, w_e)``."""
    ng = w.shape[1]
    u, w_e = np.empty((4, ng)), np.empty((3, ng))
    for g in range(ng):
        w0, w1, w2, w3, e = w[0, g], w[1, g], w[2, g], w[3, g], eta[g]
        u0, u1, u2, u3 = _apply_w_inv(w0, w1, w2, w3, e, R3[0, g], R3[1, g], R3[2, g], R3[3, g])
        u[0, g], u[1, g], u[2, g], u[3, g] = u0, u1, u2, u3
        h = -2.0 * (1.0 / (e * e)) * w0
        f = (u0 + R2[g]) / kappa[g]
        w_e[0, g], w_e[1, g], w_e[2, g] = u1 - h * w1 * f, u2 - h * w2 * f, u3 - h * w3 * f
    return u, w_e


@_jit
def recover(w, eta, kappa, R2, u, de):
    """Cone steps from ``Δe = E Δx``: ``Δs = ((R2 + u0 − H_e0ᵀΔe)/κ, Δe)`` and
    ``Δz = u − W⁻² Δs``. Returns ``(Δs, Δz)``."""
    ng = w.shape[1]
    ds, dz = np.empty((4, ng)), np.empty((4, ng))
    for g in range(ng):
        w0, w1, w2, w3, e = w[0, g], w[1, g], w[2, g], w[3, g], eta[g]
        h = -2.0 * (1.0 / (e * e)) * w0
        e1, e2, e3 = de[0, g], de[1, g], de[2, g]
        d0 = (R2[g] + u[0, g] - (h * w1 * e1 + h * w2 * e2 + h * w3 * e3)) / kappa[g]
        ds[0, g], ds[1, g], ds[2, g], ds[3, g] = d0, e1, e2, e3
        h0, h1, h2, h3 = _apply_w_inv2(w0, w1, w2, w3, e, d0, e1, e2, e3)
        dz[0, g], dz[1, g], dz[2, g], dz[3, g] = u[0, g] - h0, u[1, g] - h1, u[2, g] - h2, u[3, g] - h3
    return ds, dz


@_jit
def cone_residuals(w, eta, d2, R2, R3, ds, dz):
    """Residuals of the t rows and the cone rows of the unreduced Newton system, for
    iterative refinement: ``R2 − (φ'' Δs0 − Δz0)`` and ``R3 − (W Δz + W⁻¹ Δs)``."""
    ng = w.shape[1]
    r2, r3 = np.empty(ng), np.empty((4, ng))
    for g in range(ng):
        w0, w1, w2, w3, e = w[0, g], w[1, g], w[2, g], w[3, g], eta[g]
        r2[g] = R2[g] - (d2[g] * ds[0, g] - dz[0, g])
        a0, a1, a2, a3 = _apply_w(w0, w1, w2, w3, e, dz[0, g], dz[1, g], dz[2, g], dz[3, g])
        b0, b1, b2, b3 = _apply_w_inv(w0, w1, w2, w3, e, ds[0, g], ds[1, g], ds[2, g], ds[3, g])
        r3[0, g], r3[1, g] = R3[0, g] - (a0 + b0), R3[1, g] - (a1 + b1)
        r3[2, g], r3[3, g] = R3[2, g] - (a2 + b2), R3[3, g] - (a3 + b3)
    return r2, r3


@_jit
def complementarity_rhs(lam, w, eta, ds, dz, sigma_mu, corrector):
    """The cone rows' right-hand side ``λ⁻¹ ∘ r``: ``r = −λ∘λ`` (predictor) or, with
    ``corrector``, Mehrotra's ``r = −λ∘λ − (W⁻¹Δs_a)∘(WΔz_a) + σμ e`` from the
    predictor's ``(Δs_a, Δz_a)`` (ignored for the predictor)."""
    ng = lam.shape[1]
    out = np.empty((4, ng))
    for g in range(ng):
        l0, l1, l2, l3 = lam[0, g], lam[1, g], lam[2, g], lam[3, g]
        r0 = -(l0 * l0 + l1 * l1 + l2 * l2 + l3 * l3)
        r1, r2, r3 = -(l0 * l1 + l0 * l1), -(l0 * l2 + l0 * l2), -(l0 * l3 + l0 * l3)
        if corrector:
            w0, w1, w2, w3, e = w[0, g], w[1, g], w[2, g], w[3, g], eta[g]
            a0, a1, a2, a3 = _apply_w_inv(w0, w1, w2, w3, e, ds[0, g], ds[1, g], ds[2, g], ds[3, g])
            b0, b1, b2, b3 = _apply_w(w0, w1, w2, w3, e, dz[0, g], dz[1, g], dz[2, g], dz[3, g])
            r0 = r0 - (a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3) + sigma_mu
            r1, r2, r3 = r1 - (a0 * b1 + b0 * a1), r2 - (a0 * b2 + b0 * a2), r3 - (a0 * b3 + b0 * a3)
        out[0, g], out[1, g], out[2, g], out[3, g] = _jordan_solve(l0, l1, l2, l3, r0, r1, r2, r3)
    return out


@_jit
def max_step(s, ds, z, dz, sl, dsl, y, dy):
    """Largest ``α`` keeping ``s + αΔs``, ``z + αΔz`` in every cone and ``s_l + αΔs_l``,
    ``y + αΔy`` non-negative (``inf`` when no bound applies). A cone's root that evaluates
    to ``nan`` (``0/0``: a point on its boundary to rounding, moving inward) bounds
    nothing; the check of the step that follows (:func:`inside_after`) still applies."""
    alpha = math.inf
    for g in range(s.shape[1]):
        alpha = min(alpha, _cone_step(s[0, g], s[1, g], s[2, g], s[3, g], ds[0, g], ds[1, g], ds[2, g], ds[3, g]))
        alpha = min(alpha, _cone_step(z[0, g], z[1, g], z[2, g], z[3, g], dz[0, g], dz[1, g], dz[2, g], dz[3, g]))
    for i in range(sl.shape[0]):
        if dsl[i] < 0:
            alpha = min(alpha, -sl[i] / dsl[i])
        if dy[i] < 0:
            alpha = min(alpha, -y[i] / dy[i])
    return alpha


@_jit
def gap_after(s, ds, z, dz, sl, dsl, y, dy, alpha):
    """The complementarity gap ``(s + αΔs)ᵀ(z + αΔz) + (s_l + αΔs_l)ᵀ(y + αΔy)`` (cones
    of any size: both kernel sets use it)."""
    total = 0.0
    for g in range(s.shape[1]):
        for k in range(s.shape[0]):
            total += (s[k, g] + alpha * ds[k, g]) * (z[k, g] + alpha * dz[k, g])
    for i in range(sl.shape[0]):
        total += (sl[i] + alpha * dsl[i]) * (y[i] + alpha * dy[i])
    return total


@_jit
def inside_after(s, ds, z, dz, alpha):
    """Whether ``s + αΔs`` and ``z + αΔz`` are strictly inside every cone
    (``v0 > 0`` and ``det v > 0``)."""
    for g in range(s.shape[1]):
        v0, v1, v2, v3 = s[0, g] + alpha * ds[0, g], s[1, g] + alpha * ds[1, g], s[2, g] + alpha * ds[2, g], s[3, g] + alpha * ds[3, g]
        if not (v0 > 0 and _jdet(v0, v1, v2, v3) > 0):
            return False
        v0, v1, v2, v3 = z[0, g] + alpha * dz[0, g], z[1, g] + alpha * dz[1, g], z[2, g] + alpha * dz[2, g], z[3, g] + alpha * dz[3, g]
        if not (v0 > 0 and _jdet(v0, v1, v2, v3) > 0):
            return False
    return True


@_jit
def restore_stationarity(s, z, a, b, q, margin):
    """In place: ``z0 ← max(φ'(s0), ||z1|| + (z0 − ||z1||)/2)`` wherever the result keeps
    ``z0 − ||z1|| > margin z0`` (t-stationarity restored as far as the dual cone allows)."""
    for g in range(s.shape[1]):
        dphi = _slope(s[0, g], a[g], b[g], q)
        nz1 = math.sqrt(z[1, g] * z[1, g] + z[2, g] * z[2, g] + z[3, g] * z[3, g])
        z0 = max(dphi, nz1 + 0.5 * (z[0, g] - nz1))
        if z0 - nz1 > margin * z0:
            z[0, g] = z0


# ---------------------------------------------------------------- kernels over cells


@_jit
def assemble(data, pos_pair, pos_node, E_local, w, eta, c_rank, D, G_cell, G_node):
    """Add, in place, every cell's block and every contact node's block of the reduced
    matrix to ``data`` (the values of its fixed CSC pattern, ``P`` already there):

    ``K_c = Σ_g η_g⁻² E_gᵀE_g + c_g (E_gᵀw̄1_g)(E_gᵀw̄1_g)ᵀ + D_c G_c G_cᵀ`` (``g`` the
    cell's four points, ``E_g`` its ``3×8`` strain block), computed as ``Bᵀ diag(ω) B``
    with the 16 rows ``B = [E_g; w̄1_gᵀE_g]_g`` and weights ``ω = (η⁻², η⁻², η⁻², c)_g``;
    ``D_j G_j G_jᵀ`` per contact node. ``pos_pair[c, k]`` is the position in ``data`` of
    the ``k``-th pair ``i ≤ j`` of the cell's local dofs (row-major), ``pos_node[j, a, b]``
    that of a node's entry (``−1``: lower triangle); ``−1`` also marks clamped rows and
    columns, which are not assembled."""
    m = E_local.shape[0]
    B, WB = np.empty((16, 8)), np.empty((16, 8))
    for c in range(m):
        for gl in range(4):
            g = 4 * c + gl
            ie = 1.0 / (eta[g] * eta[g])
            for j in range(8):
                e0, e1, e2 = E_local[c, gl, 0, j], E_local[c, gl, 1, j], E_local[c, gl, 2, j]
                ew = w[1, g] * e0 + w[2, g] * e1 + w[3, g] * e2
                B[4 * gl, j], B[4 * gl + 1, j], B[4 * gl + 2, j], B[4 * gl + 3, j] = e0, e1, e2, ew
                WB[4 * gl, j], WB[4 * gl + 1, j], WB[4 * gl + 2, j] = ie * e0, ie * e1, ie * e2
                WB[4 * gl + 3, j] = c_rank[g] * ew
        k = 0
        for i in range(8):
            for j in range(i, 8):
                p = pos_pair[c, k]
                k += 1
                if p >= 0:
                    k_ij = 0.0
                    for r in range(16):
                        k_ij += WB[r, i] * B[r, j]
                    data[p] += k_ij + D[c] * (G_cell[c, i] * G_cell[c, j])
    for n in range(pos_node.shape[0]):
        for i in range(2):
            for j in range(2):
                p = pos_node[n, i, j]
                if p >= 0:
                    data[p] += D[m + n] * (G_node[n, i] * G_node[n, j])


def warm_up() -> None:
    """Compile (or load from the cache) every kernel for the argument types the solver
    passes, on a one-cell problem: processes forked afterwards inherit the machine code."""
    ng, m = 4, 1
    s = np.empty((4, ng))
    s[0], s[1:] = 2.0, 0.5
    a, b, d2 = np.ones(ng), np.ones(ng), np.ones(ng)
    r_t, d2, _, _, _, _, _, _ = point_terms(s, s.copy(), a, b, 1.01, 1e-11)
    w, eta, lam, kappa, c_rank = nt_scaling(s, s.copy(), d2)
    data = np.zeros(1)
    assemble(data, np.full((m, 36), -1, dtype=np.int64), np.full((1, 2, 2), -1, dtype=np.int64), np.zeros((m, 4, 3, 8)),
             w, eta, c_rank, np.ones(m + 1), np.zeros((m, 8)), np.zeros((1, 2)))
    R3 = complementarity_rhs(lam, w, eta, lam, lam, 0.0, False)
    u, _ = reduce_rhs(w, eta, kappa, r_t, R3)
    ds, dz = recover(w, eta, kappa, r_t, u, np.zeros((3, ng)))
    cone_residuals(w, eta, d2, r_t, R3, ds, dz)
    sl = np.ones(2)
    max_step(s, ds, s, dz, sl, sl.copy(), sl.copy(), sl.copy())
    gap_after(s, ds, s, dz, sl, sl.copy(), sl.copy(), sl.copy(), 0.5)
    inside_after(s, ds, s, dz, 0.5)
    restore_stationarity(s, s.copy(), a, b, 1.01, 1e-8)


# ---------------------------------------------------------------- the kernel set


class NumbaKernels:
    """The kernels above behind the interface of :class:`~.interior_point.NumpyKernels`
    (same arguments, same results to rounding), bound to one solver's data; ``sc`` is
    the tuple ``(w̄, η, λ, κ, c)`` of :func:`nt_scaling`.

    The kernels it calls are class attributes (``_reduce_rhs``, ...):
    :class:`~.kernels_general.NumbaKernelsGeneral` is this class with the kernels for
    cones of any size in their place and its own cell-block assembly."""

    name = "numba"

    point_terms = staticmethod(point_terms)
    scaling = staticmethod(nt_scaling)
    max_step = staticmethod(max_step)
    gap_after = staticmethod(gap_after)
    inside_after = staticmethod(inside_after)
    restore_stationarity = staticmethod(restore_stationarity)
    _reduce_rhs = staticmethod(reduce_rhs)
    _recover = staticmethod(recover)
    _cone_residuals = staticmethod(cone_residuals)
    _complementarity_rhs = staticmethod(complementarity_rhs)

    def __init__(self, solver) -> None:
        qp = solver.qp
        self.system = solver.system
        self.E_local = np.ascontiguousarray(solver.E_local, dtype=np.float64)
        self.G_cell = np.ascontiguousarray(qp.G_cell, dtype=np.float64)
        self.G_node = np.ascontiguousarray(qp.G_node, dtype=np.float64).reshape(-1, qp.node_dofs.shape[1])

    def matrix_values(self, sc, D):
        sys_ = self.system
        data = sys_.held_data.copy()
        assemble(data, sys_.pos_pair, sys_.pos_node, self.E_local, sc[0], sc[1], sc[4], D, self.G_cell, self.G_node)
        return data

    @classmethod
    def reduce_rhs(cls, sc, R2, R3):
        return cls._reduce_rhs(sc[0], sc[1], sc[3], R2, R3)

    @classmethod
    def recover(cls, sc, R2, u, de):
        return cls._recover(sc[0], sc[1], sc[3], R2, u, de)

    @classmethod
    def cone_residuals(cls, sc, d2, R2, R3, ds, dz):
        return cls._cone_residuals(sc[0], sc[1], d2, R2, R3, ds, dz)

    @classmethod
    def complementarity_rhs(cls, sc, ds=None, dz=None, sigma_mu=0.0):
        w, eta, lam = sc[0], sc[1], sc[2]
        if ds is None:  # the predictor: (Δs, Δz) are not read
            return cls._complementarity_rhs(lam, w, eta, lam, lam, 0.0, False)
        return cls._complementarity_rhs(lam, w, eta, ds, dz, sigma_mu, True)
