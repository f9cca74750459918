"""The interior point's per-point and per-cell work in numpy, and the choice of kernels.

:class:`NumpyKernels` is the vectorized reference implementation of the operations of
one iteration of :class:`~.interior_point.ConeQPSolver` (NT scaling, cell blocks, Newton
reduction and recovery, step lengths, ...) on ``(1 + n_strain, ng)`` cone arrays (cones of
size 4 in 2-D, 7 in 3-D), with the algebra of :mod:`.cones`; :mod:`.kernels` fuses the
same operations with Numba for cones of size 4, :mod:`.kernels_general` for any size.
:func:`kernel_set` binds the set ``InteriorPointSettings.kernels`` names to a solver, and
:func:`preload_kernels` loads the Numba ones before the starts' workers are forked.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np

from ..scenario.settings import InteriorPointSettings
from .cones import NTScaling, dot, jordan, jordan_solve, max_step_nonneg, max_step_soc, strictly_inside
from .point_costs import costs, slope

if TYPE_CHECKING:
    from .interior_point import ConeQPSolver

__all__ = ["NumpyKernels", "kernel_set", "preload_kernels"]


_ETE_MAX = 256  # values of E_gᵀE_g kept per cell (a 2-D cell's 4 × 64)
_CHUNK = 1024  # cells per batched product where they are not kept (bounds the temporaries)


class NumpyKernels:
    """The point-wise and cell-wise work of one iteration, vectorized with numpy over
    ``(1 + n_strain, ng)`` arrays, any cone size (the reference implementation;
    :class:`.kernels.NumbaKernels` and :class:`.kernels_general.NumbaKernelsGeneral` fuse
    each method into one compiled loop with the same interface and results).

    ``sc``, the scaling returned by :meth:`scaling` and passed back to the other methods,
    is opaque to the caller."""

    name = "numpy"

    def __init__(self, solver: "ConeQPSolver") -> None:
        qp, m = solver.qp, solver.n_cell
        El = solver.E_local
        _, n_gauss, _, k = El.shape
        self.system = solver.system
        self.E_local = El
        # E_gᵀE_g once per point where it is small (2-D: 4 × 64 values a cell); for larger
        # cells (3-D: 8 × 576, 37 kB a cell) the blocks are formed from E_local each time
        self.EtE = (np.einsum("cgki,cgkj->cgij", El, El).reshape(m, n_gauss, k * k)
                    if n_gauss * k * k <= _ETE_MAX else None)
        self.GG_cell = qp.G_cell[:, :, None] * qp.G_cell[:, None, :]
        self.GG_node = qp.G_node[:, :, None] * qp.G_node[:, None, :]

    @staticmethod
    def point_terms(s, z, a, b, q, rigid):
        """``(r_t, φ'', ž0, Σ φ(t), max |φ' − ž0| (t > rigid), max |ž0|, sᵀz, sᵀž)`` at
        ``t = s0`` (``φ`` of :func:`.point_costs.costs`), with ``ž0 = max(φ'(t), ||z1||)``
        (see :func:`.kernels.point_terms`)."""
        t = s[0]
        phi, dphi, d2 = costs(t, a, b, q)
        z_chk = z.copy()
        z_chk[0] = np.maximum(dphi, np.sqrt(dot(z[1:], z[1:])))
        r_t_chk = np.where(t > rigid, dphi - z_chk[0], 0.0)
        return (
            dphi - z[0],
            d2,
            z_chk[0],
            float(phi.sum()),
            float(np.abs(r_t_chk).max(initial=0.0)),
            float(np.abs(z_chk[0]).max(initial=0.0)),
            float(np.vdot(s, z)),
            float(np.vdot(s, z_chk)),
        )

    @staticmethod
    def scaling(s, z, d2):
        """NT scaling, ``λ = W z``, the t-row pivot ``κ = φ'' + η⁻²(2w̄0² − 1)``,
        ``H_e0 = W⁻²[1:, 0] = −2η⁻² w̄0 w̄1`` and ``c = 2η⁻² − (2η⁻² w̄0)²/κ``
        (``W⁻² = η⁻²(2 v vᵀ − J)``, ``v = J w̄``, ``S = η⁻² I + c w̄1 w̄1ᵀ``)."""
        nt = NTScaling(s, z)
        w, ieta2 = nt.w, 1.0 / nt.eta**2
        kappa = d2 + ieta2 * (2.0 * w[0] ** 2 - 1.0)
        H_e0 = -2.0 * ieta2 * w[0] * w[1:]
        c_rank = 2.0 * ieta2 - (2.0 * ieta2 * w[0]) ** 2 / kappa
        return nt, nt.apply(z), kappa, H_e0, c_rank, ieta2

    def matrix_values(self, sc, D):
        """Cell blocks ``Σ_g η⁻² E_gᵀE_g + c_g (E_gᵀw̄1)(E_gᵀw̄1)ᵀ + D_c G_cG_cᵀ`` and node
        blocks ``D_j G_jG_jᵀ``, summed into the system's values array."""
        nt, _, _, _, c_rank, ieta2 = sc
        m, n_gauss, n_strain, k = self.E_local.shape
        ie = ieta2.reshape(m, n_gauss)
        if self.EtE is not None:
            K_cell = np.matmul(ie[:, None, :], self.EtE).reshape(m, k, k)
        else:  # Σ_g η_g⁻² E_gᵀE_g = Eᵀ diag(η⁻²) E over the cell's n_gauss·n_strain rows, by chunks
            E_rows = self.E_local.reshape(m, n_gauss * n_strain, k)
            ie_rows = np.repeat(ie, n_strain, axis=1)
            K_cell = np.empty((m, k, k))
            for c0 in range(0, m, _CHUNK):
                Ec = E_rows[c0:c0 + _CHUNK]
                np.matmul(Ec.transpose(0, 2, 1) * ie_rows[c0:c0 + _CHUNK, None, :], Ec, out=K_cell[c0:c0 + _CHUNK])
        Ew = np.matmul(nt.w[1:].T.reshape(m, n_gauss, 1, n_strain), self.E_local).reshape(m, n_gauss, k)
        K_cell += np.matmul(Ew.transpose(0, 2, 1) * c_rank.reshape(m, 1, n_gauss), Ew)
        K_cell += D[:m, None, None] * self.GG_cell
        return self.system.values(K_cell, D[m:, None, None] * self.GG_node)

    @staticmethod
    def reduce_rhs(sc, R2, R3):
        """``u = W⁻¹ R3`` and ``u1 − H_e0 (u0 + R2)/κ``."""
        nt, _, kappa, H_e0, _, _ = sc
        u = nt.apply_inverse(R3)
        return u, u[1:] - H_e0 * ((u[0] + R2) / kappa)

    @staticmethod
    def recover(sc, R2, u, de):
        """``Δs = ((R2 + u0 − H_e0ᵀΔe)/κ, Δe)``, ``Δz = u − W⁻² Δs``."""
        nt, _, kappa, H_e0, _, _ = sc
        ds = np.empty((1 + de.shape[0], de.shape[1]))
        ds[0] = (R2 + u[0] - dot(H_e0, de)) / kappa
        ds[1:] = de
        return ds, u - nt.apply_inverse_square(ds)

    @staticmethod
    def cone_residuals(sc, d2, R2, R3, ds, dz):
        """``R2 − (φ'' Δs0 − Δz0)`` and ``R3 − (W Δz + W⁻¹ Δs)``."""
        nt = sc[0]
        return R2 - (d2 * ds[0] - dz[0]), R3 - (nt.apply(dz) + nt.apply_inverse(ds))

    @staticmethod
    def complementarity_rhs(sc, ds=None, dz=None, sigma_mu=0.0):
        """``λ⁻¹ ∘ r`` with ``r = −λ∘λ`` (predictor) or, given the predictor's ``(Δs, Δz)``,
        ``r = −λ∘λ − (W⁻¹Δs)∘(WΔz) + σμ e`` (Mehrotra's corrector)."""
        nt, lam = sc[0], sc[1]
        rc = -jordan(lam, lam)
        if ds is not None:
            rc = rc - jordan(nt.apply_inverse(ds), nt.apply(dz))
            rc[0] += sigma_mu
        return jordan_solve(lam, rc)

    @staticmethod
    def max_step(s, ds, z, dz, sl, dsl, y, dy):
        return min(max_step_soc(s, ds), max_step_soc(z, dz), max_step_nonneg(sl, dsl), max_step_nonneg(y, dy))

    @staticmethod
    def gap_after(s, ds, z, dz, sl, dsl, y, dy, alpha):
        return float(np.vdot(s + alpha * ds, z + alpha * dz) + (sl + alpha * dsl) @ (y + alpha * dy))

    @staticmethod
    def inside_after(s, ds, z, dz, alpha):
        return strictly_inside(s + alpha * ds) and strictly_inside(z + alpha * dz)

    @staticmethod
    def restore_stationarity(s, z, a, b, q, margin):
        """In place: ``z0 ← max(φ'(s0), ||z1|| + (z0 − ||z1||)/2)`` where that keeps
        ``z0 − ||z1|| > margin z0``."""
        nz1 = np.sqrt(dot(z[1:], z[1:]))
        z0 = np.maximum(slope(s[0], a, b, q), nz1 + 0.5 * (z[0] - nz1))
        safe = z0 - nz1 > margin * z0  # not where rounding would put z on the boundary
        z[0, safe] = z0[safe]


_FALLBACK_WARNED = False


def preload_kernels(settings: InteriorPointSettings, cone_size: int = 4) -> None:
    """Load (or compile) the kernels ``settings.kernels`` names for cones of ``cone_size``
    (``1 + n_strain``: 4 in 2-D, 7 in 3-D) in this process, so that the processes forked
    from it (the starts' workers) inherit them instead of each importing numba and loading
    them (about 0.35 s of CPU each); nothing for numpy, or where numba cannot be imported
    (the solver then warns, in the worker)."""
    if settings.kernels == "numba":
        try:
            if cone_size == 4:
                from .kernels import warm_up
            else:
                from .kernels_general import warm_up_general as warm_up
        except Exception:
            return
        warm_up()


def kernel_set(settings: InteriorPointSettings, solver: "ConeQPSolver"):
    """The kernel set ``settings.kernels`` names (:data:`~percussion.scenario.settings.KERNELS`,
    checked by the settings) bound to ``solver``'s data: for ``"numba"``, the unrolled
    kernels of :mod:`.kernels` for cones of size 4 (2-D), those of :mod:`.kernels_general`
    for any other size (``solver.cone``). ``"numba"`` falls back to numpy, with one warning
    per process, where numba cannot be imported (not installed, or built for another
    numpy)."""
    global _FALLBACK_WARNED
    if settings.kernels == "numba":
        try:
            if solver.cone == 4:
                from .kernels import NumbaKernels
            else:
                from .kernels_general import NumbaKernelsGeneral as NumbaKernels
        except Exception as exc:  # ImportError, or numba refusing this numpy
            if not _FALLBACK_WARNED:
                warnings.warn(f"numba kernels unavailable ({exc}); the interior point uses numpy", RuntimeWarning, stacklevel=3)
                _FALLBACK_WARNED = True
        else:
            return NumbaKernels(solver)
    return NumpyKernels(solver)
