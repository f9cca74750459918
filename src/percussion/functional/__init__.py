"""The functional ``J(U, β)`` of the paper (eq. 14–16 multiplied out), term by term.

``J = ∫Ω ρ/2 |U − U-|² + (2λ/r)||e||^r + (2μ/q)((β- + β)/2)||e||^q
        + c (β − β-)² + k |grad β|² + 2w (1 − β) dΩ
      + ∫∂Ω1 λs/2 |U + U-|² dΓ − ∫ΓP P·U dΓ``,   ``e = E((U + U-)/2)``,

subject to ``0 ≤ β ≤ β-``, ``div(U + U-) ≥ 0`` (cell mean), ``U·N ≤ 0`` on ∂Ω1 and
``U = 0`` on ΓD (eq. 17). Every term is evaluated exactly by the discretization's
quadrature; none is dropped as a constant.

Each term is one object of :mod:`.terms` (its value, derivatives, parts of the velocity
and damage steps, stress and energy); :class:`Functional` is ``J`` as their list
(:mod:`.objective`); the functions by name (:func:`kinetic`, ..., :func:`objective`) are
views of them.
"""

from .objective import (
    TERM_NAMES,
    Functional,
    as_functional,
    cohesion,
    concave_dissipation,
    constraint_violation,
    contact,
    damage_gradient,
    damage_viscosity,
    external_work,
    kinetic,
    objective,
    objective_terms,
    plastic_dissipation,
)
from .terms import TERMS, ConeForm, Energy, Term, strain_rate_norm, stress_work

__all__ = [
    "Functional",
    "as_functional",
    "Term",
    "TERMS",
    "TERM_NAMES",
    "Energy",
    "ConeForm",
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
    "stress_work",
]
