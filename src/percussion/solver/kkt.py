"""Stationarity (KKT) residual of the discrete problem, independent of how it was solved.

At a solution ``(U, β)`` with multipliers ``p ≥ 0`` (cell pressure), ``r_N ≥ 0``
(contact reaction) and Gauss-point stresses ``Σ_g``:

* momentum balance (weak eq. 26–28 with eq. 21): on the free dofs
  ``ρM(U − U-) + MΓ(U + U-) − F + Σ_g w_g B_gᵀ Σ_g − Dᵀ(|K| p) + Cᵀ r_N = 0``;
* constitutive law (eq. 18): where ``e_g ≠ 0``,
  ``Σ_g = λ||e||^(r−2) e + μ b ||e||^(q−2) e`` (``b = (β- + β)/2``); where the point is
  rigid (``||e_g|| ≤ rigid_tol · V/h̄``) ``Σ_g`` is any element of the subdifferential:
  unbounded for ``λ > 0`` (infinite slope of ``||e||^r``); for ``λ = 0`` the stresses of
  the points with ``||e|| ≤ rigid_tol · V/h̄``, the ball ``||Σ|| ≤ μ b (rigid_tol V/h̄)^(q−1)``
  (``μ b`` for ``q = 1``) — the multiplier found by the solver is projected on it;
* complementarity: ``p · mean div(U + U-) = 0``, ``r_N · U·N = 0``;
* damage (eq. 29): ``β`` minimizes the damage step's quadratic on ``[0, β-]``.

The residual is the largest of: the momentum imbalance relative to the sum of the
magnitudes of the forces in it; the complementarity products relative to ``ρV²|Ω|``;
the damage projected-gradient step (``β`` is dimensionless).
"""

from __future__ import annotations

import numpy as np

from ..discrete import DiscreteProblem
from ..scenario.settings import SolverSettings

__all__ = ["constitutive_stress", "kkt_residual"]


def constitutive_stress(problem: DiscreteProblem, U, beta, q: float, stress_guess, rigid_tol: float, velocity_scale: float):
    """``Σ_g`` from the constitutive law at non-rigid points, the projected multiplier
    ``stress_guess`` at rigid ones. Returns ``(stress, rigid_mask)``."""
    mat = problem.material
    e = problem.strain_rate_at(U)
    t = np.linalg.norm(e, axis=1)
    b = problem.interpolation @ (0.5 * (problem.beta_before + beta))
    rigid = t <= rigid_tol * velocity_scale / problem.mesh.h
    ts = np.where(rigid, 1.0, t)
    coef = mat.mu * b * ts ** (q - 2.0)
    if mat.lam > 0:
        coef = coef + mat.lam * ts ** (mat.r - 2.0)
    stress = coef[:, None] * e
    guess = np.asarray(stress_guess)
    if mat.lam > 0:
        at_rigid = guess
    else:
        # {Σ = μ b ||e||^(q−2) e : ||e|| ≤ t_r} is the ball of radius μ b t_r^(q−1)
        # (μ b for q = 1): "rigid to the tolerance t_r" admits these stresses
        t_r = rigid_tol * velocity_scale / problem.mesh.h
        radius = mat.mu * b * t_r ** (q - 1.0)
        norm = np.linalg.norm(guess, axis=1)
        at_rigid = guess * np.minimum(1.0, radius / np.maximum(norm, 1e-300))[:, None]
    stress[rigid] = at_rigid[rigid]
    return stress, rigid


def kkt_residual(
    problem: DiscreteProblem, U, beta, q, stress_guess, pressure, reaction, damage_step, rigid_tol=SolverSettings.kkt_rigid
) -> dict:
    """The parts of the stationarity residual (see module docstring) and their max;
    ``rigid_tol`` is :attr:`SolverSettings.kkt_rigid`."""
    mat = problem.material
    V = problem.velocity_scale()
    stress, rigid = constitutive_stress(problem, U, beta, q, stress_guess, rigid_tol, V)
    w = problem.weights
    inertia = mat.rho * (problem.mass @ (U - problem.U_before))
    contact = problem.contact_mass @ (U + problem.U_before) - problem.external_load
    internal = problem.strain_rate.T @ (w[:, None] * stress).ravel()
    areas = problem.mesh.cell_areas
    pressure_force = -(problem.mean_divergence.T @ (areas * pressure))
    reaction_force = problem.contact_operator.T @ reaction
    forces = [inertia + contact, internal, pressure_force, reaction_force]
    free = problem.free_dofs
    residual = sum(forces)[free]
    scale = sum(np.linalg.norm(f[free]) for f in forces)
    momentum = float(np.linalg.norm(residual) / scale) if scale > 0 else 0.0

    div = problem.mean_divergence @ (U + problem.U_before)
    un = problem.contact_operator @ U
    energy = mat.rho * V**2 * problem.area
    complementarity = float(
        (np.abs(areas * pressure * div).sum() + np.abs(reaction * un).sum()) / energy
        + (np.maximum(-pressure, 0) * areas).sum() * V / (problem.mesh.h * energy)
        + np.maximum(-reaction, 0).sum() * V / energy
    )
    t = np.linalg.norm(problem.strain_rate_at(U), axis=1)
    damage = damage_step.stationarity(beta, t, q)
    return {
        "momentum": momentum,
        "complementarity": complementarity,
        "damage": damage,
        "rigid_fraction": float(w[rigid].sum() / w.sum()),
        "total": max(momentum, complementarity, damage),
    }
