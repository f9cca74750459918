"""The result of a collision: ``U+``, ``β+``, the multipliers and the diagnostics.

Stage 5 of the data flow. A :class:`Result` holds arrays and numbers only; fragments,
regimes and files are computed from it by the post-processing and output stages.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from .discrete import DiscreteProblem
from .functional import constraint_violation, objective_terms
from .scenario import Scenario

__all__ = ["Result"]


@dataclass(eq=False)
class Result:
    scenario: Scenario
    problem: DiscreteProblem
    U: np.ndarray  # (dim n,) interleaved velocity after the collision
    beta: np.ndarray  # (n,) damage after the collision
    q: float
    stress: np.ndarray  # (n_points, n_strain) percussion stress Σ_g (eq. 18 without −pI)
    pressure: np.ndarray  # (m,) P0 pressure p ≥ 0 (eq. 22)
    contact_reaction: np.ndarray  # (n_c,) nodal r_N ≥ 0 (eq. 21)
    kkt: dict
    converged: bool
    iterations: int
    conic_iterations: int
    wall_time_s: float
    history: list = field(default_factory=list)
    starts: list = field(default_factory=list)  # per start: name, objective, iterations, ...
    start: str = ""  # the start that gave the lowest J
    # (U, β) where each finished start ended, by name: the other stationary points found
    start_states: dict = field(default_factory=dict)
    # ([thermal] only) the cell temperature before the collision (K) carried from an earlier
    # result's T_plus (before.from); None: the scenario's uniform thermal.temperature_before
    T_before: np.ndarray | None = None

    def at_start(self, name: str) -> "Result":
        """This result with ``U+, β+`` (and so ``J``, fragments, regime) of the start ``name``
        instead of the best; the multipliers and diagnostics stay the best start's."""
        U, beta = self.start_states[name]
        return replace(self, U=U, beta=beta, start=name)

    @property
    def mesh(self):
        return self.problem.mesh

    @property
    def U_plus(self) -> np.ndarray:
        """Nodal velocity after the collision, ``(n, dim)``."""
        return self.U.reshape(-1, self.problem.dim)

    @property
    def U_before(self) -> np.ndarray:
        return self.problem.U_before.reshape(-1, self.problem.dim)

    @property
    def beta_plus(self) -> np.ndarray:
        return self.beta

    @property
    def beta_before(self) -> np.ndarray:
        return self.problem.beta_before

    @cached_property
    def objective_terms(self) -> dict:
        return objective_terms(self.problem, self.U, self.beta, self.q)

    @property
    def objective(self) -> float:
        """``J(U+, β+)`` with every term of the paper's eq. 14–16."""
        return float(sum(self.objective_terms.values()))

    @cached_property
    def constraint_violation(self) -> dict:
        return constraint_violation(self.problem, self.U, self.beta, self.problem.velocity_scale())

    @cached_property
    def div_U_plus(self) -> np.ndarray:
        """Cell mean of ``div U+`` (the opening of fractures shows as ``div U+ > 0``)."""
        return self.problem.mean_divergence @ self.U

    @cached_property
    def strain_rate_norm(self) -> np.ndarray:
        """Cell mean over the Gauss points of ``||E(U+)||``."""
        p = self.problem
        e = (p.strain_rate @ self.U).reshape(-1, p.rule.n_gauss, p.n_strain)
        return np.linalg.norm(e, axis=2).mean(axis=1)

    def kinetic_energy(self, U: np.ndarray) -> float:
        """``½ ∫ ρ |U|²``."""
        return 0.5 * self.problem.material.rho * float(U @ (self.problem.mass @ U))

    @property
    def kinetic_energy_before(self) -> float:
        return self.kinetic_energy(self.problem.U_before)

    @property
    def kinetic_energy_after(self) -> float:
        return self.kinetic_energy(self.U)
