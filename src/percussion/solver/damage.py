"""The damage step: ``β+`` for a fixed velocity, solved exactly.

With ``U`` fixed, the ``β``-dependent part of ``J`` is the convex quadratic

``Jβ(β) = ∫ (μ/q) β ||e||^q + c (β − β-)² + k |grad β|² − 2w β``

(the ``(2μ/q)(β-/2)||e||^q`` and ``2w`` parts are constants), minimized over
``0 ≤ β ≤ β-`` at the nodes. Its optimality system is eq. 29–30 in weak form,
``c(β − β-) − kΔβ + ∂I ∋ w − (μ/2q)||e||^q``, ``∂β/∂N = 0``. In matrix form:
minimize ``½ βᵀHβ + lᵀβ`` with ``H = 2(c Mβ + k Kβ)`` and
``l = Nᵀ W (μ/q)||e||^q − 2c Mβ β- − 2w Mβ 1``. It is solved by a primal–dual
active-set method (a semismooth Newton method on ``β = clip(β − (Hβ + l)/diag H)``),
which terminates with the exact solution once the active sets repeat.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..discrete import DiscreteProblem

__all__ = ["DamageStep"]


class DamageStep:
    """Prepared box-constrained quadratic problem of the damage step."""

    def __init__(self, problem: DiscreteProblem) -> None:
        self.problem = problem
        mat = problem.material
        self.H = (2.0 * (mat.c * problem.damage_mass + mat.k * problem.damage_stiffness)).tocsr()
        self.diag = self.H.diagonal()
        mass_beta = problem.damage_mass
        self.l_const = -2.0 * mat.c * (mass_beta @ problem.beta_before) - 2.0 * mat.w * np.asarray(
            mass_beta.sum(axis=1)
        ).ravel()
        self.upper = problem.beta_before

    def linear_term(self, strain_norm: np.ndarray, q: float) -> np.ndarray:
        """``l = Nᵀ W (μ/q)||e||^q − 2c Mβ β- − 2w Mβ 1``."""
        p = self.problem
        drive = p.weights * (p.material.mu / q) * strain_norm**q
        return p.interpolation.T @ drive + self.l_const

    def gradient(self, beta: np.ndarray, strain_norm: np.ndarray, q: float) -> np.ndarray:
        return self.H @ beta + self.linear_term(strain_norm, q)

    def stationarity(self, beta: np.ndarray, strain_norm: np.ndarray, q: float) -> float:
        """``max |β − clip(β − ∇Jβ / diag H, 0, β-)|``: zero exactly at the minimizer."""
        g = self.gradient(beta, strain_norm, q)
        with np.errstate(divide="ignore", invalid="ignore"):
            trial = np.where(self.diag > 0, beta - g / self.diag, np.where(g > 0, -np.inf, np.inf))
        return float(np.abs(beta - np.clip(trial, 0.0, self.upper)).max(initial=0.0))

    def solve(self, strain_norm: np.ndarray, q: float, beta0: np.ndarray, max_iter: int = 100) -> np.ndarray:
        """The exact minimizer of ``Jβ`` on ``0 ≤ β ≤ β-`` (``beta0`` is the starting guess)."""
        l = self.linear_term(strain_norm, q)
        lo, up = np.zeros_like(self.upper), self.upper
        if not np.any(self.diag > 0):  # c = k = 0: linear problem, bang-bang solution
            return np.where(l < 0, up, lo)
        beta = np.clip(beta0, lo, up)
        seen = set()
        for _ in range(max_iter):
            trial = beta - (self.H @ beta + l) / self.diag
            at_lo = trial <= lo
            at_up = (trial >= up) & ~at_lo
            key = (at_lo.tobytes(), at_up.tobytes())
            if key in seen:
                break
            seen.add(key)
            free = ~(at_lo | at_up)
            beta = np.where(at_lo, lo, np.where(at_up, up, 0.0))
            if np.any(free):
                Hff = self.H[free][:, free]
                rhs = -(l[free] + self.H[free][:, ~free] @ beta[~free])
                beta[free] = spla.spsolve(Hff.tocsc(), rhs)
        else:
            raise RuntimeError("damage step: the active-set method did not settle")
        if self.stationarity(beta, strain_norm, q) > 1e-9:
            beta = _projected_newton(self.H, l, lo, up, beta)
        return beta


def _projected_newton(H: sp.csr_matrix, l: np.ndarray, lo: np.ndarray, up: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Fallback when the active sets cycle: projected gradient with exact line search on
    the free variables, then a Newton solve on the free set, until the projected
    gradient vanishes (to 1e-12)."""
    d = H.diagonal()
    for _ in range(1000):
        g = H @ beta + l
        free = ~(((beta <= lo) & (g > 0)) | ((beta >= up) & (g < 0)))
        pg = np.where(free, g, 0.0)
        if np.abs(pg).max(initial=0.0) <= 1e-12 * (1 + np.abs(l).max()):
            break
        step = -pg / d
        curv = step @ (H @ step)
        alpha = -(pg @ step) / curv if curv > 0 else 1.0
        beta = np.clip(beta + alpha * step, lo, up)
        if np.any(free):
            bf = beta.copy()
            rhs = -(l[free] + H[free][:, ~free] @ beta[~free])
            bf[free] = spla.spsolve(H[free][:, free].tocsc(), rhs)
            bf = np.clip(bf, lo, up)
            if 0.5 * bf @ (H @ bf) + l @ bf <= 0.5 * beta @ (H @ beta) + l @ beta:
                beta = bf
    return beta
