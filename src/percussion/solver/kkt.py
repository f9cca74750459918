"""Stationarity (KKT) residual of the discrete problem, independent of how it was solved.

At a solution ``(U, β)`` with multipliers ``p ≥ 0`` (cell pressure), ``r_N ≥ 0``
(contact reaction) and Gauss-point stresses ``Σ_g``:

* momentum balance (weak eq. 26–28 with eq. 21): on the free dofs
  ``∂J/∂U`` of the terms quadratic in ``U`` (``ρM(U − U-) + MΓ(U + U-) − F``)
  ``+ Σ_g w_g B_gᵀ Σ_g − Dᵀ(|K| p) + Cᵀ r_N = 0``;
* constitutive law (eq. 18): where ``e_g ≠ 0``, ``Σ_g`` is the sum of the stresses of
  the terms of ``||e||`` (:meth:`Functional.stress`; ``λ||e||^(r−2) e + μ b ||e||^(q−2) e``,
  ``b = (β- + β)/2``); where the point is rigid (``||e_g|| ≤ rigid_tol · V/h̄``) ``Σ_g`` is
  any element of the subdifferential: unbounded with the concave term (infinite slope of
  ``||e||^r``); without it, the ball of the terms' ``rigid_radius``
  (``||Σ|| ≤ μ b (rigid_tol V/h̄)^(q−1)``, ``μ b`` for ``q = 1``) — the multiplier found by
  the solver is projected on it;
* complementarity: ``p · mean div(U + U-) = 0``, ``r_N · U·N = 0``;
* damage (eq. 29): ``β`` minimizes the damage step's quadratic on ``[0, β-]``.

The residual is the largest of: the momentum imbalance relative to the sum of the
magnitudes of the forces in it; the complementarity products relative to ``ρV²|Ω|``;
the damage projected-gradient step (``β`` is dimensionless).
"""

from __future__ import annotations

import numpy as np

from ..discrete import DiscreteProblem
from ..functional import Functional, as_functional
from ..scenario.settings import SolverSettings

__all__ = ["constitutive_stress", "kkt_residual"]


def constitutive_stress(functional: Functional | DiscreteProblem, U, beta, q: float, stress_guess, rigid_tol: float,
                        velocity_scale: float):
    """``Σ_g`` from the constitutive law at non-rigid points, the projected multiplier
    ``stress_guess`` at rigid ones (:meth:`Functional.stress`). Returns ``(stress, rigid_mask)``."""
    J = as_functional(functional, q)
    return J.stress(U, beta, stress_guess, rigid_tol * velocity_scale / J.problem.mesh.h)


def kkt_residual(
    functional: Functional | DiscreteProblem, U, beta, q, stress_guess, pressure, reaction, damage_step,
    rigid_tol=SolverSettings.kkt_rigid
) -> dict:
    """The parts of the stationarity residual (see module docstring) and their max, of
    ``functional`` (a :class:`Functional`, or a problem: its whole ``J``) at the exponent
    ``q``; ``rigid_tol`` is :attr:`SolverSettings.kkt_rigid`."""
    J = as_functional(functional, q)
    problem = J.problem
    mat = problem.material
    V = problem.velocity_scale()
    stress, rigid = constitutive_stress(J, U, beta, q, stress_guess, rigid_tol, V)
    w = problem.weights
    smooth = J.force(U, beta, smooth_only=True)  # the terms quadratic in U: a formula everywhere
    internal = problem.strain_rate.T @ (w[:, None] * stress).ravel()
    areas = problem.mesh.cell_measures  # |K|: areas (2-D) or volumes (3-D)
    pressure_force = -(problem.mean_divergence.T @ (areas * pressure))
    reaction_force = problem.contact_operator.T @ reaction
    forces = [smooth, internal, pressure_force, reaction_force]
    free = problem.free_dofs
    residual = sum(forces)[free]
    scale = sum(np.linalg.norm(f[free]) for f in forces)
    momentum = float(np.linalg.norm(residual) / scale) if scale > 0 else 0.0

    div = problem.mean_divergence @ (U + problem.U_before)
    un = problem.contact_operator @ U
    energy = mat.rho * V**2 * problem.measure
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
