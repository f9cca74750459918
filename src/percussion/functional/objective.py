"""``J`` as the list of its terms (:mod:`.terms`), and the views of it by name.

:class:`Functional` is what the solver and the post-processing consume: the velocity
step sums the terms' quadratic parts and cone forms, the damage step their β-parts, the
KKT residual their stresses, the energy balance and the temperature their energies.
The ``convex`` start minimizes :meth:`Functional.convex` (``J`` without its concave
term); a material with ``λ = 0`` has no concave term at all.

Subject to ``0 ≤ β ≤ β-``, ``div(U + U-) ≥ 0`` (cell mean), ``U·N ≤ 0`` on ∂Ω1 and
``U = 0`` on ΓD (eq. 17): :func:`constraint_violation`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..discrete import DiscreteProblem
from .terms import (
    TERMS,
    Cohesion,
    ConcaveDissipation,
    Contact,
    DamageGradient,
    DamageViscosity,
    Energy,
    ExternalWork,
    Kinetic,
    NortonHoffDissipation,
    Term,
    strain_rate_norm,
)

__all__ = [
    "Functional",
    "as_functional",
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
]

TERM_NAMES = tuple(t.name for t in TERMS)


def _sum(parts):
    """The sum of the non-None ``parts`` in order, from the first (None if there is none)."""
    total = None
    for part in parts:
        if part is not None:
            total = part if total is None else total + part
    return total


@dataclass(frozen=True, eq=False, repr=False)
class Functional:
    """``J = Σ_t J_t`` on ``problem``: ``terms`` in the order of the paper's eq. 14–16."""

    problem: DiscreteProblem
    terms: tuple[Term, ...]

    def __repr__(self) -> str:
        return f"Functional({', '.join(t.name for t in self.terms)})"

    @classmethod
    def of(cls, problem: DiscreteProblem, q: float | None = None) -> "Functional":
        """Every term of ``J`` for ``problem`` with the Norton–Hoff exponent ``q`` (default
        the material's); the concave term only where ``λ > 0``."""
        q = problem.material.q if q is None else float(q)
        terms = []
        for kind in TERMS:
            if kind is ConcaveDissipation and not cls.has_concave_term(problem.material):
                continue
            terms.append(NortonHoffDissipation(problem, q) if kind is NortonHoffDissipation else kind(problem))
        return cls(problem, tuple(terms))

    @staticmethod
    def has_concave_term(material) -> bool:
        """Whether ``J`` of a body of ``material`` has the concave term ``(2λ/r)||e||^r``:
        where ``λ > 0`` (the one place that decides it; :meth:`of` builds the terms by it)."""
        return material.lam > 0

    # ------------------------------------------------------------------ the term list
    @property
    def q(self) -> float:
        """The Norton–Hoff exponent."""
        return self.term(NortonHoffDissipation.name).q

    def at_q(self, q: float) -> "Functional":
        """The same terms with the Norton–Hoff exponent ``q``."""
        return Functional(self.problem, tuple(t.with_q(q) for t in self.terms))

    def convex(self) -> "Functional":
        """``J`` without its concave terms (the ``convex`` start's first stage)."""
        return Functional(self.problem, tuple(t for t in self.terms if not t.concave))

    @property
    def has_concave(self) -> bool:
        """Whether ``J`` has a concave term (then rigid zones stick: the tangent floor, the
        moves and the unbounded subdifferential at ``e = 0`` matter)."""
        return any(t.concave for t in self.terms)

    def term(self, name: str) -> Term:
        for t in self.terms:
            if t.name == name:
                return t
        raise KeyError(f"J has no term {name!r}; its terms: {', '.join(t.name for t in self.terms)}")

    # ------------------------------------------------------------------ values
    def values(self, U: np.ndarray, beta: np.ndarray) -> dict:
        """Each term's value at ``(U, β)``, by name; every term of eq. 14–16 is named, 0.0
        for a term ``J`` does not have."""
        have = {t.name: t.value(U, beta) for t in self.terms}
        return {name: have.get(name, 0.0) for name in TERM_NAMES}

    def value(self, U: np.ndarray, beta: np.ndarray) -> float:
        """``J(U, β)``."""
        return float(sum(t.value(U, beta) for t in self.terms))

    # ------------------------------------------------------------------ derivatives
    def force(self, U: np.ndarray, beta: np.ndarray, smooth_only: bool = False) -> np.ndarray:
        """``∂J/∂U`` (``smooth_only``: of the terms quadratic in ``U`` only, whose force is
        a formula everywhere; the others' is a stress, a multiplier at rigid points)."""
        return _sum(t.force(U, beta) for t in self.terms if not (smooth_only and t.strain_rate))

    def damage_gradient(self, U: np.ndarray, beta: np.ndarray) -> np.ndarray:
        """``∂J/∂β`` at ``(U, β)``."""
        t = strain_rate_norm(self.problem, U)
        return _sum(term.damage_gradient(beta, t) for term in self.terms)

    # ------------------------------------------------------------------ velocity step
    def velocity_quadratic(self) -> tuple[sp.csr_matrix, np.ndarray]:
        """``(A, b)`` of the terms quadratic in ``U``: ``Σ ½UᵀAU + bᵀU``."""
        parts = [t.velocity_quadratic() for t in self.terms]
        parts = [x for x in parts if x is not None]
        return _sum(A for A, _ in parts), _sum(b for _, b in parts)

    def point_costs(self, beta, tangent, weights=None, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """``(a_g, b_g)`` of ``Σ_t φ_g(t) = a_g t + b_g t^q + const`` over the terms of
        ``||e||`` (the concave one by its tangent at ``tangent``): what the cone kernels
        minimize at each Gauss point."""
        n = self.problem.rule.n_points
        a, b = np.zeros(n), np.zeros(n)
        for t in self.terms:
            form = t.cone_form(beta, tangent, weights, scale)
            if form is not None:
                a, b = a + form.linear, b + form.power
        return a, b

    # ------------------------------------------------------------------ damage step
    def damage_hessian(self) -> sp.csr_matrix:
        """``∂²J/∂β²`` (constant: ``J`` is quadratic in ``β``)."""
        H = _sum(t.damage_hessian() for t in self.terms)
        n = self.problem.n_nodes
        return sp.csr_matrix((n, n)) if H is None else H.tocsr()

    def damage_gradient_fixed(self, beta: np.ndarray) -> np.ndarray:
        """``∂J/∂β`` of the terms that do not see the strain rate."""
        return _sum(t.damage_gradient(beta) for t in self.terms if t.damage and not t.strain_rate)

    def damage_drive(self, strain_norm: np.ndarray) -> np.ndarray:
        """``∂J/∂β`` of the terms of ``||e||`` (linear in ``β``), for ``||e|| = strain_norm``."""
        beta = self.problem.beta_before
        drive = _sum(t.damage_gradient(beta, strain_norm) for t in self.terms if t.damage and t.strain_rate)
        return np.zeros(self.problem.n_nodes) if drive is None else drive

    # ------------------------------------------------------------------ stress
    def stress(self, U, beta, stress_guess, t_rigid: float) -> tuple[np.ndarray, np.ndarray]:
        """``Σ_g`` of eq. 18 from the terms where ``||e|| > t_rigid``; at the rigid points the
        multiplier ``stress_guess`` projected on the subdifferential's ball (its radius the
        terms' sum: unbounded with the concave term). Returns ``(stress, rigid_mask)``."""
        p = self.problem
        e = p.strain_rate_at(U)
        t = np.linalg.norm(e, axis=1)
        rigid = t <= t_rigid
        ts = np.where(rigid, 1.0, t)
        parts = [term for term in self.terms if term.strain_rate]
        coef = _sum(term.stress_coefficient(ts, beta) for term in parts)
        radius = _sum(term.rigid_radius(t_rigid, beta) for term in parts)
        if coef is None:
            coef, radius = np.zeros_like(t), 0.0
        stress = coef[:, None] * e
        guess = np.asarray(stress_guess)
        norm = np.linalg.norm(guess, axis=1)
        at_rigid = guess * np.minimum(1.0, radius / np.maximum(norm, 1e-300))[:, None]
        stress[rigid] = at_rigid[rigid]
        return stress, rigid

    # ------------------------------------------------------------------ energy
    def energies(self, U: np.ndarray, beta: np.ndarray) -> dict[str, Energy]:
        """Each term's :class:`Energy` at ``(U, β)``, by name."""
        return {t.name: t.energy(U, beta) for t in self.terms}


def as_functional(source, q: float | None = None) -> Functional:
    """``source`` (a :class:`Functional` or a :class:`DiscreteProblem`) as the functional
    with the Norton–Hoff exponent ``q`` (default: unchanged / the material's)."""
    if isinstance(source, Functional):
        return source if q is None else source.at_q(q)
    return Functional.of(source, q)


# ---------------------------------------------------------------------- views by name
def kinetic(problem: DiscreteProblem, U: np.ndarray) -> float:
    """``∫ ρ/2 |U − U-|²``."""
    return Kinetic(problem).value(U)


def concave_dissipation(problem: DiscreteProblem, U: np.ndarray) -> float:
    """``∫ (2λ/r) ||e||^r`` (eq. 15, concave for ``r < 1``)."""
    return ConcaveDissipation(problem).value(U)


def plastic_dissipation(problem: DiscreteProblem, U: np.ndarray, beta: np.ndarray, q: float) -> float:
    """``∫ (2μ/q) ((β- + β)/2) ||e||^q`` (eq. 15, Norton–Hoff, convex in ``e``)."""
    return NortonHoffDissipation(problem, float(q)).value(U, beta)


def damage_viscosity(problem: DiscreteProblem, beta: np.ndarray) -> float:
    """``∫ c (β − β-)²``."""
    return DamageViscosity(problem).value(None, beta)


def damage_gradient(problem: DiscreteProblem, beta: np.ndarray) -> float:
    """``∫ k |grad β|²`` (eq. 14)."""
    return DamageGradient(problem).value(None, beta)


def cohesion(problem: DiscreteProblem, beta: np.ndarray) -> float:
    """``∫ 2w (1 − β)`` (eq. 14)."""
    return Cohesion(problem).value(None, beta)


def contact(problem: DiscreteProblem, U: np.ndarray) -> float:
    """``∫∂Ω1 λs/2 |U + U-|²`` (eq. 16)."""
    return Contact(problem).value(U)


def external_work(problem: DiscreteProblem, U: np.ndarray) -> float:
    """``− ∫ΓP P·U``."""
    return ExternalWork(problem).value(U)


def objective_terms(problem: DiscreteProblem, U: np.ndarray, beta: np.ndarray, q: float | None = None) -> dict:
    """Every term of ``J`` at ``(U, β)`` by name (``q`` defaults to the material's)."""
    return Functional.of(problem, q).values(U, beta)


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
