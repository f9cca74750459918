"""The damage step: ``β+`` for a fixed velocity, solved exactly.

With ``U`` fixed, ``J`` is a convex quadratic in ``β`` — in the terms of eq. 14–16

``Jβ(β) = ∫ (μ/q) β ||e||^q + c (β − β-)² + k |grad β|² − 2w β`` (+ constants)

— minimized over ``0 ≤ β ≤ β-`` at the nodes. Its optimality system is eq. 29–30 in
weak form, ``c(β − β-) − kΔβ + ∂I ∋ w − (μ/2q)||e||^q``, ``∂β/∂N = 0``. In matrix form:
minimize ``½ βᵀHβ + lᵀβ``, ``H`` and ``l`` the sums of the terms' parts
(:meth:`Functional.damage_hessian`, the terms' ``damage_gradient``; the strain-rate
terms' part, the *drive*, is the only one that changes with ``U``). It is solved by a
primal–dual active-set method (a semismooth Newton method on
``β = clip(β − (Hβ + l)/diag H)``), which terminates with the exact solution once the
active sets repeat.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..discrete import DiscreteProblem
from ..functional import Functional, as_functional
from ..scenario.settings import DamageSettings

__all__ = ["DamageStep", "DamageSolution", "DamageStatus"]


class DamageStatus(StrEnum):
    """How a damage step ended."""

    EXACT = "exact"  # the active-set method terminated (active sets repeated)
    PROJECTED_NEWTON = "projected newton"  # its result was not stationary; the fallback was
    LIMIT = "limit"  # both hit their iteration limits short of stationarity


@dataclass
class DamageSolution:
    """``β+`` of a damage step; ``iterations``: active-set iterations plus fallback ones;
    ``stationarity``: the projected step at ``β+`` (see :meth:`DamageStep.stationarity`)."""

    beta: np.ndarray
    status: DamageStatus
    iterations: int
    stationarity: float


class DamageStep:
    """Prepared box-constrained quadratic problem of the damage step of ``functional`` (a
    :class:`Functional`, or a problem: its whole ``J``).

    ``H`` and :meth:`linear_term` give the problem in ``β``; it is solved for the
    increment ``δ = β − β-`` (``−β- ≤ δ ≤ 0``), whose gradient ``Hδ + g0``, ``g0`` the
    terms' ``∂J/∂β`` at ``β-`` (``2k Kβ β- − 2w Mβ 1 + Nᵀ W (μ/q)||e||^q``), has no
    cancellation between the large ``c`` terms: the step stays exact for any ``c``."""

    def __init__(self, functional: Functional | DiscreteProblem, settings: DamageSettings | None = None) -> None:
        self.functional = as_functional(functional)
        self.problem = problem = self.functional.problem
        self.settings = settings or DamageSettings()
        self.H = self.functional.damage_hessian()
        self.diag = self.H.diagonal()
        # the terms that do not see the strain rate: ∂J/∂β at β = 0 (l) and at β- (g0)
        self.l_const = self._fixed(np.zeros(problem.n_nodes))
        self.g0_const = self._fixed(problem.beta_before)
        self.upper = problem.beta_before

    def _fixed(self, beta: np.ndarray) -> np.ndarray:
        g = self.functional.damage_gradient_fixed(beta)
        return np.zeros(self.problem.n_nodes) if g is None else g

    def _drive(self, strain_norm: np.ndarray, q: float) -> np.ndarray:
        return self.functional.at_q(q).damage_drive(strain_norm)

    def linear_term(self, strain_norm: np.ndarray, q: float) -> np.ndarray:
        """``l = Nᵀ W (μ/q)||e||^q − 2c Mβ β- − 2w Mβ 1`` (the problem ``½βᵀHβ + lᵀβ``)."""
        return self._drive(strain_norm, q) + self.l_const

    def gradient(self, beta: np.ndarray, strain_norm: np.ndarray, q: float) -> np.ndarray:
        """``∇Jβ(β) = H(β − β-) + g0``."""
        return self.H @ (beta - self.upper) + self._drive(strain_norm, q) + self.g0_const

    def stationarity(self, beta: np.ndarray, strain_norm: np.ndarray, q: float) -> float:
        """``max |β − clip(β − ∇Jβ / diag H, 0, β-)|``: zero exactly at the minimizer."""
        g = self.gradient(beta, strain_norm, q)
        with np.errstate(divide="ignore", invalid="ignore"):
            trial = np.where(self.diag > 0, beta - g / self.diag, np.where(g > 0, -np.inf, np.inf))
        return float(np.abs(beta - np.clip(trial, 0.0, self.upper)).max(initial=0.0))

    def solve(self, strain_norm: np.ndarray, q: float, beta0: np.ndarray) -> DamageSolution:
        """The exact minimizer of ``Jβ`` on ``0 ≤ β ≤ β-`` (``beta0`` is the starting guess)."""
        st = self.settings
        g0 = self._drive(strain_norm, q) + self.g0_const
        lo, up = -self.upper, np.zeros_like(self.upper)  # bounds of δ = β − β-
        if not np.any(self.diag > 0):  # c = k = 0: linear problem, bang-bang solution
            beta = self.upper + np.where(g0 < 0, up, lo)
            return DamageSolution(beta, DamageStatus.EXACT, 0, self.stationarity(beta, strain_norm, q))
        delta = np.clip(beta0 - self.upper, lo, up)
        seen = set()
        iterations = 0
        for _ in range(st.max_active_set_iterations):
            iterations += 1
            trial = delta - (self.H @ delta + g0) / self.diag
            at_lo = trial <= lo
            at_up = (trial >= up) & ~at_lo
            key = (at_lo.tobytes(), at_up.tobytes())
            if key in seen:
                break
            seen.add(key)
            free = ~(at_lo | at_up)
            delta = np.where(at_lo, lo, 0.0)
            if np.any(free):
                rhs = -(g0[free] + self.H[free][:, ~free] @ delta[~free])
                delta[free] = spla.spsolve(self.H[free][:, free].tocsc(), rhs)
        status = DamageStatus.EXACT
        if self.stationarity(self.upper + delta, strain_norm, q) > st.stationarity:
            delta, more = _projected_newton(self.H, g0, lo, up, np.clip(delta, lo, up), st)
            iterations += more
            status = DamageStatus.PROJECTED_NEWTON
        beta = np.clip(self.upper + delta, 0.0, self.upper)
        stationarity = self.stationarity(beta, strain_norm, q)
        if stationarity > st.stationarity:
            status = DamageStatus.LIMIT
        return DamageSolution(beta, status, iterations, stationarity)


def _projected_newton(H: sp.csr_matrix, l: np.ndarray, lo: np.ndarray, up: np.ndarray, x: np.ndarray, settings: DamageSettings):
    """Fallback when the active sets cycle: minimize ``½xᵀHx + lᵀx`` on ``[lo, up]`` by
    projected gradient steps with exact line search, each followed by a Newton solve on
    the free set, until the projected gradient vanishes (``settings.projected_tolerance``
    relative to ``1 + max |l|``). Returns the point and the iterations made."""
    d = H.diagonal()
    iterations = 0
    for _ in range(settings.max_projected_iterations):
        g = H @ x + l
        free = ~(((x <= lo) & (g > 0)) | ((x >= up) & (g < 0)))
        pg = np.where(free, g, 0.0)
        if np.abs(pg).max(initial=0.0) <= settings.projected_tolerance * (1 + np.abs(l).max()):
            break
        iterations += 1
        step = -pg / d
        curv = step @ (H @ step)
        alpha = -(pg @ step) / curv if curv > 0 else 1.0
        x = np.clip(x + alpha * step, lo, up)
        if np.any(free):
            xf = x.copy()
            rhs = -(l[free] + H[free][:, ~free] @ x[~free])
            xf[free] = spla.spsolve(H[free][:, free].tocsc(), rhs)
            xf = np.clip(xf, lo, up)
            if 0.5 * xf @ (H @ xf) + l @ xf <= 0.5 * x @ (H @ x) + l @ x:
                x = xf
    return x, iterations
