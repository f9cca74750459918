"""The terms of ``J`` (paper eq. 14–16 multiplied out), each written once.

``J(U, β) = ∫Ω ρ/2 |U − U-|² + (2λ/r)||e||^r + (2μ/q)((β- + β)/2)||e||^q
            + c (β − β-)² + k |grad β|² + 2w (1 − β) dΩ
          + ∫∂Ω1 λs/2 |U + U-|² dΓ − ∫ΓP P·U dΓ``,   ``e = E((U + U-)/2)``.

One class per term (as CVXPY's atoms or dolfinx_optim's convex terms with their
``conic_repr``): each holds, in one place, everything the solver and the
post-processing need of it, all derived from the same formula:

* ``value(U, β)``, the term evaluated by the discretization's quadrature;
* ``force(U, β)`` = ``∂J_t/∂U`` (nodal, ``(dim n,)``) and ``damage_gradient(β, t)`` =
  ``∂J_t/∂β`` (nodal, ``(n,)``; ``t = ||e||`` at the Gauss points, for the terms that see
  the strain rate);
* its part of the **velocity step**: ``velocity_quadratic()`` = ``(A, b)`` with
  ``J_t = ½ UᵀAU + bᵀU + const`` for the terms quadratic in ``U``, or
  ``cone_form(β, t̃, weights, scale)`` for the terms of ``t = ||e||``: the per-point
  coefficients of ``φ_g(t) = a_g t + b_g t^q + c_g`` that the cone kernels minimize (the
  concave term by its tangent at ``t̃``, a majorizer that touches at ``t = t̃``);
* its part of the **damage step**: ``damage_hessian()`` (``∂²J_t/∂β²``, or None) and
  ``damage_gradient``;
* its part of the **stress** of the KKT residual: ``stress_coefficient(t, β)`` with
  ``Σ_t = coef · e`` (eq. 18) where ``e ≠ 0``, and ``rigid_radius(t_r, β)``, the largest
  ``||Σ_t||`` of its subdifferential at ``||e|| ≤ t_r`` (``inf``: any stress);
* its **energy** (:class:`Energy`): its work ``∂J_t/∂U · (U + U-)/2 + ½ ∂J_t/∂β · [β]``
  (``J`` is twice the physical potentials in ``β``: the physical damage force is half
  ``∂J/∂β``), split into the heat it releases (dissipated, per cell), the change of the
  energy it stores (kinetic energy, free energy) and the work supplied from outside.

The strain rate comes from the element (``problem.strain_rate_at``, any length of the
strain vector), so a new element adds operators, not a copy of these terms.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np
import scipy.sparse as sp

from .. import operators as op
from ..discrete import DiscreteProblem

__all__ = [
    "Term",
    "Energy",
    "ConeForm",
    "Kinetic",
    "ConcaveDissipation",
    "NortonHoffDissipation",
    "DamageViscosity",
    "DamageGradient",
    "Cohesion",
    "Contact",
    "ExternalWork",
    "TERMS",
    "strain_rate_norm",
    "stress_work",
]


def strain_rate_norm(problem: DiscreteProblem, U: np.ndarray) -> np.ndarray:
    """``||e||`` at the Gauss points, ``e = E((U + U-)/2)``."""
    return np.linalg.norm(problem.strain_rate_at(U), axis=1)


def stress_work(problem: DiscreteProblem, U: np.ndarray, stress: np.ndarray) -> np.ndarray:
    """``w_g Σ_g : e_g`` at each Gauss point: the work of a stress (the solver's multiplier
    ``Σ``, eq. 18 without the pressure, which does no work) on ``e = E((U + U-)/2)``."""
    return problem.weights * np.einsum("gi,gi->g", stress, problem.strain_rate_at(U))


def _per_cell(problem: DiscreteProblem, at_points: np.ndarray) -> np.ndarray:
    """Gauss-point values summed over each cell (Q1–P0: a cell is its Gauss points)."""
    return at_points.reshape(problem.mesh.n_cells, -1).sum(axis=1)


@dataclass(frozen=True)
class Energy:
    """A term's share of the energy of the collision, ``work = Σ heat + Σ stored − supplied``:
    ``work`` (N·mm; per mm of depth in 2-D), ``heat`` the dissipated work per cell by part
    (``post.thermal`` names the parts), ``stored`` the change of the energy the term
    stores, per cell, ``supplied`` the work brought from outside."""

    work: float
    heat: dict = field(default_factory=dict)
    stored: np.ndarray | float = 0.0
    supplied: float = 0.0

    @property
    def total_heat(self) -> float:
        return float(sum(float(np.sum(v)) for v in self.heat.values()))


@dataclass(frozen=True)
class ConeForm:
    """Per-point ``φ_g(t) = linear_g t + power_g t^q + constant_g`` of a term of ``t = ||e||``
    (after ``t = scale · t̂``: the coefficients of ``t̂``); ``Σ_g φ_g(||e_g||)`` is the term
    (the concave one: its tangent majorizer, equal to it at ``t = t̃``)."""

    linear: np.ndarray
    power: np.ndarray
    constant: np.ndarray
    q: float

    def at(self, t: np.ndarray) -> np.ndarray:
        return self.linear * t + self.power * t**self.q + self.constant


@dataclass(frozen=True, eq=False, repr=False)
class Term:
    """One term ``J_t`` of ``J`` on a discrete problem (see the module docstring)."""

    problem: DiscreteProblem
    name: ClassVar[str] = ""
    concave: ClassVar[bool] = False  # concave in U (the velocity step takes its tangent)
    strain_rate: ClassVar[bool] = False  # a function of t = ||e||: a cone form and a stress
    damage: ClassVar[bool] = False  # depends on β: a part of the damage step

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name})"

    def with_q(self, q: float) -> "Term":
        """The same term for the Norton–Hoff exponent ``q`` (only that term has one)."""
        return self

    def value(self, U: np.ndarray, beta: np.ndarray) -> float:
        raise NotImplementedError

    def force(self, U: np.ndarray, beta: np.ndarray) -> np.ndarray:
        """``∂J_t/∂U``, nodal ``(dim n,)``; the terms of ``||e||`` through their stress."""
        if not self.strain_rate:
            return np.zeros_like(self.problem.U_before)
        p = self.problem
        e = p.strain_rate_at(U)
        t = np.linalg.norm(e, axis=1)
        # at e = 0 exactly the zero stress (an element of the subdifferential)
        stress = self.stress_coefficient(np.where(t > 0, t, 1.0), beta)[:, None] * e
        return p.strain_rate.T @ (p.weights[:, None] * stress).ravel()

    def damage_gradient(self, beta: np.ndarray, t: np.ndarray | None = None) -> np.ndarray | None:
        """``∂J_t/∂β``, nodal ``(n,)`` (None: the term does not depend on ``β``)."""
        return None

    def damage_hessian(self) -> sp.csr_matrix | None:
        """``∂²J_t/∂β²`` (None: linear in ``β`` or independent of it)."""
        return None

    def velocity_quadratic(self) -> tuple[sp.csr_matrix | None, np.ndarray] | None:
        """``(A, b)`` of ``J_t = ½UᵀAU + bᵀU + const`` (None: not quadratic in ``U``)."""
        return None

    def cone_form(self, beta, tangent, weights=None, scale: float = 1.0) -> ConeForm | None:
        """Per-point coefficients for the cone kernels (None: not a term of ``||e||``)."""
        return None

    def stress_coefficient(self, t: np.ndarray, beta: np.ndarray) -> np.ndarray:
        """``Σ_t = coef · e`` at points with ``||e|| = t > 0`` (eq. 18)."""
        raise NotImplementedError

    def rigid_radius(self, t_rigid: float, beta: np.ndarray) -> np.ndarray | float:
        """The largest ``||Σ_t||`` of the subdifferential over ``||e|| ≤ t_rigid``."""
        raise NotImplementedError

    def energy(self, U: np.ndarray, beta: np.ndarray) -> Energy:
        raise NotImplementedError

    # shared pieces
    def _mean_velocity(self, U):
        return 0.5 * (U + self.problem.U_before)

    def _work(self, U, beta) -> float:
        """``∂J_t/∂U · (U + U-)/2 + ½ ∂J_t/∂β · (β − β-)``."""
        work = float(self.force(U, beta) @ self._mean_velocity(U))
        g = self.damage_gradient(beta, strain_rate_norm(self.problem, U))
        if g is not None:
            work += 0.5 * float(g @ (beta - self.problem.beta_before))
        return work

    def _zero_cells(self):
        return np.zeros(self.problem.mesh.n_cells)


@dataclass(frozen=True, eq=False, repr=False)
class Kinetic(Term):
    """``∫ ρ/2 |U − U-|²``: the change of momentum (eq. 12)."""

    name: ClassVar[str] = "kinetic"

    def value(self, U, beta=None):
        p = self.problem
        dU = U - p.U_before
        return 0.5 * p.material.rho * float(dU @ (p.mass @ dU))

    def force(self, U, beta=None):
        p = self.problem
        return p.material.rho * (p.mass @ (U - p.U_before))

    def velocity_quadratic(self):
        p = self.problem
        rho = p.material.rho
        return rho * p.mass, -rho * (p.mass @ p.U_before)

    def energy(self, U, beta=None):
        """Stores ``½ρ|U+|² − ½ρ|U-|²`` (the kinetic energy), releases no heat."""
        p = self.problem
        N = p.interpolation
        after, before = N @ U.reshape(p.n_nodes, -1), N @ p.U_before.reshape(p.n_nodes, -1)
        density = 0.5 * p.material.rho * ((after**2).sum(axis=1) - (before**2).sum(axis=1))
        return Energy(work=self._work(U, beta), stored=_per_cell(p, p.weights * density))


@dataclass(frozen=True, eq=False, repr=False)
class ConcaveDissipation(Term):
    """``∫ (2λ/r) ||e||^r`` (eq. 15, concave for ``r < 1``)."""

    name: ClassVar[str] = "concave_dissipation"
    concave: ClassVar[bool] = True
    strain_rate: ClassVar[bool] = True

    def value(self, U, beta=None):
        p, m = self.problem, self.problem.material
        return float(p.weights @ (2.0 * m.lam / m.r * strain_rate_norm(p, U) ** m.r))

    def cone_form(self, beta, tangent, weights=None, scale=1.0):
        """The tangent at ``t̃``: ``(2λ/r)t̃^r + 2λ t̃^(r−1)(t − t̃)`` (≥ the term, = at ``t̃``)."""
        p, m = self.problem, self.problem.material
        w = p.weights if weights is None else weights
        slope = 2.0 * m.lam * tangent ** (m.r - 1.0)
        constant = w * (2.0 * m.lam / m.r - 2.0 * m.lam) * tangent**m.r
        return ConeForm(w * scale * slope, np.zeros_like(slope), constant, 1.0)

    def stress_coefficient(self, t, beta=None):
        """``λ||e||^(r−2)``."""
        m = self.problem.material
        return m.lam * t ** (m.r - 2.0)

    def rigid_radius(self, t_rigid, beta=None):
        """``||e||^r`` has an infinite slope at 0: at a rigid point any stress."""
        return np.inf

    def energy(self, U, beta=None):
        """Releases ``Σ:e = λ||e||^r`` (eq. 18 dotted with ``e``)."""
        p, m = self.problem, self.problem.material
        heat = _per_cell(p, p.weights * m.lam * strain_rate_norm(p, U) ** m.r)
        return Energy(work=self._work(U, beta), heat={"stress_work": heat})


@dataclass(frozen=True, eq=False, repr=False)
class NortonHoffDissipation(Term):
    """``∫ (2μ/q) ((β- + β)/2) ||e||^q`` (eq. 15, Norton–Hoff, convex in ``e``)."""

    q: float = 2.0
    name: ClassVar[str] = "plastic_dissipation"
    strain_rate: ClassVar[bool] = True
    damage: ClassVar[bool] = True

    def with_q(self, q):
        return self if q == self.q else replace(self, q=float(q))

    def mean_damage(self, beta):
        """``(β- + β)/2`` at the Gauss points."""
        p = self.problem
        return p.interpolation @ (0.5 * (p.beta_before + beta))

    def value(self, U, beta):
        p, m, q = self.problem, self.problem.material, self.q
        return float(p.weights @ (2.0 * m.mu / q * self.mean_damage(beta) * strain_rate_norm(p, U) ** q))

    def damage_gradient(self, beta, t=None):
        """``Nᵀ W (μ/q)||e||^q`` (independent of ``β``: the term is linear in it)."""
        p = self.problem
        return p.interpolation.T @ (p.weights * (p.material.mu / self.q) * t**self.q)

    def cone_form(self, beta, tangent=None, weights=None, scale=1.0):
        p, m, q = self.problem, self.problem.material, self.q
        w = p.weights if weights is None else weights
        power = w * scale**q * (2.0 * m.mu / q) * self.mean_damage(beta)
        return ConeForm(np.zeros_like(power), power, np.zeros_like(power), q)

    def stress_coefficient(self, t, beta):
        """``μ ((β- + β)/2) ||e||^(q−2)``."""
        return self.problem.material.mu * self.mean_damage(beta) * t ** (self.q - 2.0)

    def rigid_radius(self, t_rigid, beta):
        """``{μ b ||e||^(q−2) e : ||e|| ≤ t_r}`` is the ball of radius ``μ b t_r^(q−1)``."""
        return self.problem.material.mu * self.mean_damage(beta) * t_rigid ** (self.q - 1.0)

    def energy(self, U, beta):
        """Releases ``Σ:e = μ b ||e||^q`` and the work ``(μ/2q)||e||^q [β]`` of its damage
        force (eq. 19; ≤ 0, outweighed by the first)."""
        p, m, q = self.problem, self.problem.material, self.q
        t = strain_rate_norm(p, U)
        jump = p.interpolation @ (beta - p.beta_before)
        heat = {
            "stress_work": _per_cell(p, p.weights * m.mu * self.mean_damage(beta) * t**q),
            "damage_drive": _per_cell(p, p.weights * (m.mu / (2.0 * q)) * t**q * jump),
        }
        return Energy(work=self._work(U, beta), heat=heat)


@dataclass(frozen=True, eq=False, repr=False)
class DamageViscosity(Term):
    """``∫ c (β − β-)²``."""

    name: ClassVar[str] = "damage_viscosity"
    damage: ClassVar[bool] = True

    def value(self, U, beta):
        p = self.problem
        d = beta - p.beta_before
        return p.material.c * float(d @ (p.damage_mass @ d))

    def damage_gradient(self, beta, t=None):
        p = self.problem
        return 2.0 * p.material.c * (p.damage_mass @ (beta - p.beta_before))

    def damage_hessian(self):
        return 2.0 * self.problem.material.c * self.problem.damage_mass

    def energy(self, U, beta):
        """Releases ``c[β]²``, the work of its damage force ``c[β]`` (eq. 19)."""
        p = self.problem
        jump = p.interpolation @ (beta - p.beta_before)
        return Energy(work=self._work(U, beta), heat={"damage_viscosity": _per_cell(p, p.weights * p.material.c * jump**2)})


@dataclass(frozen=True, eq=False, repr=False)
class DamageGradient(Term):
    """``∫ k |grad β|²`` (eq. 14)."""

    name: ClassVar[str] = "damage_gradient"
    damage: ClassVar[bool] = True

    def value(self, U, beta):
        p = self.problem
        return p.material.k * float(beta @ (p.damage_stiffness @ beta))

    def damage_gradient(self, beta, t=None):
        p = self.problem
        return 2.0 * p.material.k * (p.damage_stiffness @ beta)

    def damage_hessian(self):
        return 2.0 * self.problem.material.k * self.problem.damage_stiffness

    def _gradient_squared(self, beta):
        """``|grad β|²`` at the Gauss points."""
        p = self.problem
        g = np.einsum("cgai,ca->cgi", p.rule.grad, beta[p.mesh.cells])
        return np.einsum("cgi,cgi->cg", g, g).ravel()

    def energy(self, U, beta):
        """Stores ``[(k/2)|grad β|²]`` (free energy) and releases ``(k/2)|grad[β]|²``: the
        work of ``H = k grad β+`` (eq. 20, at ``β+``, eq. 23) minus that change."""
        p, k = self.problem, self.problem.material.k
        w = p.weights
        heat = _per_cell(p, w * 0.5 * k * self._gradient_squared(beta - p.beta_before))
        stored = _per_cell(p, w * 0.5 * k * (self._gradient_squared(beta) - self._gradient_squared(p.beta_before)))
        return Energy(work=self._work(U, beta), heat={"damage_gradient": heat}, stored=stored)


@dataclass(frozen=True, eq=False, repr=False)
class Cohesion(Term):
    """``∫ 2w (1 − β)`` (eq. 14)."""

    name: ClassVar[str] = "cohesion"
    damage: ClassVar[bool] = True

    def value(self, U, beta):
        p = self.problem
        # 1 − β interpolated (not 1 minus the interpolated β): exactly 0 where β = 1, whatever
        # the rounding of the interpolation rows' sums
        return 2.0 * p.material.w * float(p.weights @ (p.interpolation @ (1.0 - beta)))

    def damage_gradient(self, beta, t=None):
        """``−2w ∫ φ_i`` (the rows of the damage mass: ``Σ_j φ_j = 1``)."""
        p = self.problem
        return -2.0 * p.material.w * np.asarray(p.damage_mass.sum(axis=1)).ravel()

    def energy(self, U, beta):
        """Stores ``[w(1 − β)]``, the energy of the broken bonds (new surface), releases none."""
        p = self.problem
        stored = _per_cell(p, p.weights * p.material.w * (p.interpolation @ (p.beta_before - beta)))
        return Energy(work=self._work(U, beta), stored=stored)


@dataclass(frozen=True, eq=False, repr=False)
class Contact(Term):
    """``∫∂Ω1 (λn/2 (U_N + U-_N)² + λt/2 |U_T + U-_T|²)`` (eq. 16; ``λn = λt = λs``: the
    isotropic ``λs/2 |U + U-|²``), on the contact facets."""

    name: ClassVar[str] = "contact"

    def value(self, U, beta=None):
        s = U + self.problem.U_before
        return 0.5 * float(s @ (self.problem.contact_mass @ s))

    def force(self, U, beta=None):
        return self.problem.contact_mass @ (U + self.problem.U_before)

    def velocity_quadratic(self):
        p = self.problem
        return p.contact_mass, p.contact_mass @ p.U_before

    def facet_heat(self, U) -> np.ndarray:
        """Per contact facet, ``½ ∫_f s·B s`` with ``s = U + U-`` and the facet's block
        ``B = λn n nᵀ + λt (I − n nᵀ)``: the term facet by facet."""
        p = self.problem
        facets = p.contact_facets
        if len(facets) == 0:
            return np.zeros(0)
        s = (U + p.U_before).reshape(p.n_nodes, -1)[facets]  # (f, facet nodes, dim)
        M = op.facet_mass_local(p.mesh.nodes, facets)  # (f, facet nodes, facet nodes)
        return 0.5 * np.einsum("fab,fai,fij,fbj->f", M, s, p.contact_facet_blocks, s)

    def energy(self, U, beta=None):
        """Releases ``λs|U + U-|²/2`` on each contact facet, heat of the facet's cell (the
        multiplier ``r_N`` adds its own work, not a term's)."""
        p = self.problem
        heat = self._zero_cells()
        np.add.at(heat, p.contact_facet_cells, self.facet_heat(U))
        return Energy(work=float(self._mean_velocity(U) @ self.force(U)), heat={"contact": heat})


@dataclass(frozen=True, eq=False, repr=False)
class ExternalWork(Term):
    """``− ∫ΓP P·U``."""

    name: ClassVar[str] = "external_work"

    def value(self, U, beta=None):
        return -float(self.problem.external_load @ U)

    def force(self, U, beta=None):
        return -self.problem.external_load

    def velocity_quadratic(self):
        return None, -self.problem.external_load

    def energy(self, U, beta=None):
        """Supplies ``∫ΓP P·(U + U-)/2``, the work of the external percussion."""
        supplied = float(self.problem.external_load @ self._mean_velocity(U))
        return Energy(work=-supplied, supplied=supplied)


#: every term of J, in the order of the paper's eq. 14–16 (the order of ``objective_terms``)
TERMS: tuple[type[Term], ...] = (
    Kinetic,
    ConcaveDissipation,
    NortonHoffDissipation,
    DamageViscosity,
    DamageGradient,
    Cohesion,
    Contact,
    ExternalWork,
)
