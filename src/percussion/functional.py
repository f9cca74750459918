"""The functional ``J(U, β)`` of SPEC §1 (paper eq. 14–16 multiplied out), term by term.

``J = ∫Ω ρ/2 |U − U-|² + (2λ/r)||e||^r + (2μ/q)((β- + β)/2)||e||^q
        + c (β − β-)² + k |grad β|² + 2w (1 − β) dΩ
      + ∫∂Ω1 λs/2 |U + U-|² dΓ − ∫ΓP P·U dΓ``,   ``e = E((U + U-)/2)``,

subject to ``0 ≤ β ≤ β-``, ``div(U + U-) ≥ 0`` (cell mean), ``U·N ≤ 0`` on ∂Ω1 and
``U = 0`` on ΓD (eq. 17). Every term is evaluated exactly by the discretization's
quadrature; none is dropped as a constant.
"""

from __future__ import annotations

import numpy as np

from .discrete import DiscreteProblem

__all__ = [
    "kinetic",
    "concave_dissipation",
    "plastic_dissipation",
    "damage_viscosity",
    "damage_gradient",
    "cohesion",
    "contact",
    "external_work",
    "objective_terms",
    "objective",
    "constraint_violation",
    "strain_rate_norm",
]


def strain_rate_norm(problem: DiscreteProblem, U: np.ndarray) -> np.ndarray:
    """``||e||`` at the Gauss points, ``e = E((U + U-)/2)``."""
    return np.linalg.norm(problem.strain_rate_at(U), axis=1)


def kinetic(problem: DiscreteProblem, U: np.ndarray) -> float:
    """``∫ ρ/2 |U − U-|²``."""
    dU = U - problem.U_before
    return 0.5 * problem.material.rho * float(dU @ (problem.mass @ dU))


def concave_dissipation(problem: DiscreteProblem, U: np.ndarray) -> float:
    """``∫ (2λ/r) ||e||^r`` (eq. 15, concave for ``r < 1``)."""
    m = problem.material
    return float(problem.weights @ (2.0 * m.lam / m.r * strain_rate_norm(problem, U) ** m.r))


def plastic_dissipation(problem: DiscreteProblem, U: np.ndarray, beta: np.ndarray, q: float) -> float:
    """``∫ (2μ/q) ((β- + β)/2) ||e||^q`` (eq. 15, Norton–Hoff, convex in ``e``)."""
    m = problem.material
    b = problem.interpolation @ (0.5 * (problem.beta_before + beta))
    return float(problem.weights @ (2.0 * m.mu / q * b * strain_rate_norm(problem, U) ** q))


def damage_viscosity(problem: DiscreteProblem, beta: np.ndarray) -> float:
    """``∫ c (β − β-)²``."""
    d = beta - problem.beta_before
    return problem.material.c * float(d @ (problem.damage_mass @ d))


def damage_gradient(problem: DiscreteProblem, beta: np.ndarray) -> float:
    """``∫ k |grad β|²`` (eq. 14)."""
    return problem.material.k * float(beta @ (problem.damage_stiffness @ beta))


def cohesion(problem: DiscreteProblem, beta: np.ndarray) -> float:
    """``∫ 2w (1 − β)`` (eq. 14)."""
    # 1 − β interpolated (not 1 minus the interpolated β): exactly 0 where β = 1, whatever
    # the rounding of the interpolation rows' sums
    return 2.0 * problem.material.w * float(problem.weights @ (problem.interpolation @ (1.0 - beta)))


def contact(problem: DiscreteProblem, U: np.ndarray) -> float:
    """``∫∂Ω1 λs/2 |U + U-|²`` (eq. 16)."""
    s = U + problem.U_before
    return 0.5 * float(s @ (problem.contact_mass @ s))


def external_work(problem: DiscreteProblem, U: np.ndarray) -> float:
    """``− ∫ΓP P·U``."""
    return -float(problem.external_load @ U)


def objective_terms(problem: DiscreteProblem, U: np.ndarray, beta: np.ndarray, q: float | None = None) -> dict:
    """Every term of ``J`` at ``(U, β)`` (``q`` defaults to the material's)."""
    q = problem.material.q if q is None else q
    return {
        "kinetic": kinetic(problem, U),
        "concave_dissipation": concave_dissipation(problem, U),
        "plastic_dissipation": plastic_dissipation(problem, U, beta, q),
        "damage_viscosity": damage_viscosity(problem, beta),
        "damage_gradient": damage_gradient(problem, beta),
        "cohesion": cohesion(problem, beta),
        "contact": contact(problem, U),
        "external_work": external_work(problem, U),
    }


def objective(problem: DiscreteProblem, U: np.ndarray, beta: np.ndarray, q: float | None = None) -> float:
    """``J(U, β)``: the sum of :func:`objective_terms`."""
    return float(sum(objective_terms(problem, U, beta, q).values()))


def constraint_violation(problem: DiscreteProblem, U: np.ndarray, beta: np.ndarray, velocity_scale: float) -> dict:
    """Largest violation of each constraint of eq. 17, made dimensionless:
    ``divergence``: ``max(0, −mean div(U+U-)) h̄ / V``; ``contact``: ``max(0, U·N) / V``;
    ``damage_bounds``: ``max(0, −β, β − β-)``; ``clamped``: ``max |U| / V`` on ΓD."""
    h = problem.mesh.h
    div = problem.mean_divergence @ (U + problem.U_before)
    un = problem.contact_operator @ U
    return {
        "divergence": float(max(0.0, -div.min(initial=0.0)) * h / velocity_scale),
        "contact": float(max(0.0, un.max(initial=0.0)) / velocity_scale),
        "damage_bounds": float(max(0.0, -beta.min(), (beta - problem.beta_before).max())),
        "clamped": float(np.abs(U[problem.clamped_dofs]).max(initial=0.0) / velocity_scale),
    }
