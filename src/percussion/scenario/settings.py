"""Every tolerance and limit of the solver: one frozen settings object per layer.

The layers, from the inside out:

* :class:`InteriorPointSettings` — the structured interior-point method of one velocity
  step (:mod:`percussion.solver.interior_point`);
* :class:`ClarabelSettings` — the general conic solver used as its fallback, or alone;
* :class:`DamageSettings` — the exact damage step (:mod:`percussion.solver.damage`);
* :class:`SolverSettings` — the outer iteration (alternate minimization, continuation in
  ``q``, tangent floor, stopping rules) and the starts; it holds the three above.

The scenario's ``[solver]`` table maps onto :class:`SolverSettings` key for key (the
nested layers through ``[solver.interior_point]``, ``[solver.clarabel]``,
``[solver.damage]``); the defaults below are the only ones. Scaled units: velocities in
``V = max|U-|``, strain-rate norms in ``V/h̄``, ``J`` in ``ρV²|Ω|``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = [
    "KERNELS",
    "FACTORIZATIONS",
    "STARTS",
    "VELOCITY_SOLVERS",
    "InteriorPointSettings",
    "ClarabelSettings",
    "DamageSettings",
    "SolverSettings",
]

#: The starting paths of the solver: ``continuation`` along ``q_path`` (the paper's
#: path); ``direct`` straight at the final ``q`` from ``U = U-``, ``β = β-``; ``convex``
#: the convex problem first (``J`` without its concave term, at ``q = 1``), then the full
#: problem at the final ``q`` from its solution, the tangent floor starting again at
#: ``floor_start``; ``homotopy`` straight at the final ``q`` with the floor held at each
#: level until ``J`` settles (graduated non-convexity: the floor smooths the concave term);
#: ``coarse`` the same problem on a mesh of twice the element size solved first (by the
#: ``coarse_starts``), its solution prolonged onto this mesh, then straight at the final
#: ``q`` from there.
STARTS = ("continuation", "direct", "convex", "homotopy", "coarse")

#: The solvers of a velocity step: ``interior-point`` (the structured method, Clarabel
#: when it fails) or ``clarabel`` (the general conic solver for every step).
VELOCITY_SOLVERS = ("interior-point", "clarabel")

#: The implementations of the interior point's point-wise work: ``numba`` (fused compiled
#: loops, :mod:`percussion.solver.kernels`) or ``numpy`` (vectorized, the reference).
KERNELS = ("numba", "numpy")

#: The factorizations of the interior point's reduced Newton matrix: ``qdldl`` (simplicial
#: LDLᵀ), ``pardiso`` (MKL PARDISO's supernodal Cholesky, a core dependency on x86-64) or
#: ``auto`` (PARDISO from ``pardiso_min_unknowns`` unknowns where it is installed, qdldl
#: otherwise), :mod:`percussion.solver.factorization`.
FACTORIZATIONS = ("auto", "qdldl", "pardiso")


def _check_names(owner: str, key: str, names, known: tuple[str, ...], what: str) -> None:
    """Refuse any of ``names`` (the setting ``owner.key``) that is not one of ``known``."""
    for name in names:
        if name not in known:
            raise ValueError(f"{owner}.{key}: {name!r} is not a known {what}; known: {', '.join(known)}")


@dataclass(frozen=True)
class InteriorPointSettings:
    """The structured primal–dual interior-point method of a velocity step.

    ``tolerance``: a step is *solved* when the largest of the relative primal residual,
    the relative dual residual and the relative gap is below it (the final steps of a
    run); ``rough_tolerance``: the same for the steps that only have to point the outer
    iteration the right way (tangent floor still falling, intermediate stages);
    ``almost_tolerance``: when the merit has not halved over ``stall_window`` iterations
    and is below this, the iteration has stalled at the limit of the arithmetic and the
    best iterate is returned as *almost solved* (cf. Clarabel's reduced tolerances);
    ``max_iterations``: iterations (= factorizations) before the step fails — or, when
    its best iterate is below ``almost_tolerance``, returns that iterate as *almost
    solved*, as a stall does;
    ``step_fraction``: fraction of the largest step to the cone boundaries;
    ``backtrack_factor``, ``backtrack_tries``: shortening of a step that rounding put
    outside a cone; ``cold_shift``: distance from the cone boundaries of a cold start
    (``t = ||e|| + shift``, slacks ``max(Gx + h, 0) + shift``), whose duals ``z0`` are
    at least ``cold_dual_floor`` times their mean; ``warm_shift``, ``warm_shift_min``,
    ``warm_shift_gain``: the same for a start from the previous step's duals, which are
    pushed inside their cones by it (times their mean size), sized by the change:
    ``δ = clip(warm_shift_gain · median_g ρ_g, warm_shift_min, warm_shift)`` with
    ``ρ_g`` the relative change of point ``g``'s t-stationarity that the new costs make
    at the warm point — ``warm_shift`` when the tangent floor falls (every rigid point's
    cost changes), near ``warm_shift_min`` in the tail of the alternation (a few cells
    change at a crack front); only the steps solved to ``tolerance`` are sized, those
    solved to ``rough_tolerance`` (which choose the path) keep ``warm_shift``; a warm point
    that already meets the tolerance is taken as it is; ``warm_shift_min ≥ warm_shift``
    gives the fixed shift ``warm_shift`` everywhere; ``refinement``: rounds of iterative refinement of the
    corrector on the unreduced Newton system — none by default: on every case measured
    (``docs/performance.md``) a round changed no iteration count and ``J`` by at most
    1e-8 relative, at the cost of a back-substitution and the residual products, a fifth
    of an iteration's time; ``retry_refinement``: the rounds of a second attempt at a step
    whose interior point failed with fewer (before the step goes to Clarabel);
    ``rigid``: scaled strain-rate norm below
    which a point counts as rigid in the convergence test (its t-stationarity
    ``φ'(t) = z0`` involves ``t^(q−1)``, which cannot be met in floating point as
    ``t → 0``) — a numerical threshold of the method, far below
    :attr:`SolverSettings.kkt_rigid`, which classifies rigid points of the solution;
    ``balance``, ``sigma_min``: when the residual exceeds the relative gap ``balance``
    times, the centring parameter is at least ``sigma_min``; ``boundary_margin``: after
    each step ``z0`` is reset to ``φ'(t)`` where that keeps ``z0 − ||z1||`` above this
    fraction of ``z0`` (not where rounding would put ``z`` on the cone boundary);
    ``kernels``: the implementation of the point-wise and cell-wise work of each iteration
    (:data:`KERNELS`): ``"numba"``, fused compiled loops (compiled on first use and
    cached; numpy with a warning where numba cannot be imported), or ``"numpy"``, the
    vectorized reference — the same method, results equal to rounding;
    ``factorization``: the sparse factorization of each Newton system
    (:data:`FACTORIZATIONS`): ``"qdldl"``, simplicial LDLᵀ, or ``"pardiso"``, MKL
    PARDISO's supernodal Cholesky (``pypardiso``, a core dependency on x86-64), about
    2× faster per factorization at 32,000 elements and 3× at 128,000 (matrices it rejects
    as not positive definite go to qdldl) — the same method, results equal to rounding;
    ``"auto"`` (the default) is PARDISO for systems of at least ``pardiso_min_unknowns``
    unknowns where it is installed, qdldl otherwise (below the threshold qdldl is as
    fast, and a run there does not load MKL)."""

    tolerance: float = 1e-9
    rough_tolerance: float = 1e-6
    almost_tolerance: float = 1e-6
    stall_window: int = 6
    max_iterations: int = 100
    step_fraction: float = 0.99
    backtrack_factor: float = 0.8
    backtrack_tries: int = 30
    cold_shift: float = 1e-2
    cold_dual_floor: float = 1e-3
    warm_shift: float = 1e-3
    warm_shift_min: float = 1e-6
    warm_shift_gain: float = 1e-2
    refinement: int = 0
    retry_refinement: int = 1
    rigid: float = 1e-11
    balance: float = 100.0
    sigma_min: float = 0.1
    boundary_margin: float = 1e-8
    kernels: str = "numba"
    factorization: str = "auto"
    pardiso_min_unknowns: int = 10_000

    def __post_init__(self) -> None:
        """The named choices checked once, here (the scenario file's keys are checked
        earlier, with their paths, by :mod:`percussion.scenario.schema`)."""
        _check_names("InteriorPointSettings", "kernels", (self.kernels,), KERNELS, "kernel set")
        _check_names("InteriorPointSettings", "factorization", (self.factorization,), FACTORIZATIONS, "factorization")


#: Clarabel settings tried, in turn, when the default ones stall.
CLARABEL_RETRIES: tuple[tuple[tuple[str, float | bool], ...], ...] = (
    (("max_step_fraction", 0.9),),
    (("static_regularization_constant", 1e-7),),
    (("equilibrate_enable", False),),
)


@dataclass(frozen=True)
class ClarabelSettings:
    """The general conic solver (fallback of the interior point, or every step).

    ``tolerance``: its absolute and relative gap and feasibility tolerances;
    ``max_iterations``: its iteration limit; ``retries``: more cautious settings tried in
    turn when the default ones stall (pairs of Clarabel setting name and value)."""

    tolerance: float = 1e-9
    max_iterations: int = 400
    retries: tuple = CLARABEL_RETRIES


@dataclass(frozen=True)
class DamageSettings:
    """The exact damage step (a box-constrained convex quadratic in ``β``).

    ``max_active_set_iterations``: iterations of the primal–dual active-set method (it
    ends earlier, exactly, when its active sets repeat); ``stationarity``: the projected
    step ``max |β − clip(β − ∇/diag H)|`` above which its result goes to the projected
    Newton fallback; ``projected_tolerance``: the fallback's projected gradient, relative
    to ``1 + max |l|``; ``max_projected_iterations``: the fallback's iterations. A step
    that ends with the projected step above ``stationarity`` is reported as having hit
    its limit."""

    max_active_set_iterations: int = 100
    stationarity: float = 1e-9
    projected_tolerance: float = 1e-12
    max_projected_iterations: int = 1000


@dataclass(frozen=True)
class SolverSettings:
    """The outer iteration (the alternate minimization of docs/solver.md) and the starts.

    ``q_path``: the continuation in ``q`` (the last entry is the material's ``q``);
    ``tolerance``: relative change of ``J`` between outer iterations at which the final
    stage stops; ``stage_tolerance``: the same for the intermediate stages (the larger of
    the two is used there); ``kkt_tolerance``: the KKT residual the final stage must reach
    to be called converged; ``max_iterations``: outer iterations of the final stage;
    ``stage_max_iterations``: of each intermediate stage; ``floor_start``,
    ``floor_min``, ``floor_factor``: the tangent floor of the concave term (in ``V/h̄``),
    multiplied by ``floor_factor`` each outer iteration from ``floor_start`` down to
    ``floor_min``; ``hold_tolerance``, ``hold_max_iterations``: the ``homotopy`` start
    lowers the floor once the relative change of ``J`` is below ``hold_tolerance``, or
    after ``hold_max_iterations`` outer iterations at one level; ``jump``: a relative
    rise of ``J`` after an *almost solved*
    interior-point step beyond which the step is redone by Clarabel (rounding-level rises
    at the end of a run are 1e-7–4e-6); ``kkt_rigid``: strain-rate norm (in ``V/h̄``)
    below which the KKT check treats a Gauss point as rigid; ``moves``: the budget of
    local solves of the non-local moves made from the best start's end
    (:mod:`percussion.solver.moves`; 0: none); ``move_workers``: how many of a round's
    local solves run at a time, in worker processes (0: as many as the starts, up to one
    per core; 1: one after the other in the solving process) — the moves made and the result do not depend on it;
    ``move_floors``: the tangent floors (in
    ``V/h̄``) a move's local solve starts from, tried in turn; ``move_tolerance``: the
    relative decrease of ``J`` at which a move is accepted; ``move_residual``: the
    residual of a piece's rigid fit above which it counts as deforming (and a move sets it
    in rigid motion); ``move_threshold``: the cell mean of ``β`` above which a cell is
    sound (the pieces are the connected sound cells); ``move_mirror``: where the problem
    and the best point are mirror-symmetric, a one-piece move whose mirror image (the move
    of the mirror piece from the same floor) was solved in the same round and raised ``J``
    or lowered it by less than half of ``move_tolerance`` is not solved but recorded as
    rejected (its end is that one's mirror image, with the same ``J``); ``starts``: the starting
    paths (of :data:`STARTS`; by default ``continuation`` and ``coarse``, the smallest set
    that reaches the lowest ``J`` on the case set of ``benchmarks/starts.py``, with the
    moves), the lowest ``J`` wins; ``coarse_starts``: the starts that solve the
    coarser problem of the ``coarse`` start (any but ``coarse``); ``velocity_solver``: one of
    :data:`VELOCITY_SOLVERS`; ``interior_point``, ``clarabel``, ``damage``: the inner
    layers' settings."""

    q_path: tuple[float, ...] = (2.0, 1.5, 1.2, 1.1, 1.05, 1.01)
    tolerance: float = 1e-6
    stage_tolerance: float = 1e-3
    kkt_tolerance: float = 1e-4
    max_iterations: int = 60
    stage_max_iterations: int = 5
    floor_start: float = 1e-2
    floor_min: float = 1e-10
    floor_factor: float = 0.1
    hold_tolerance: float = 1e-4
    hold_max_iterations: int = 5
    jump: float = 1e-3
    kkt_rigid: float = 1e-6
    moves: int = 24
    move_workers: int = 0
    move_floors: tuple[float, ...] = (1e-4, 1e-5)
    move_tolerance: float = 1e-5
    move_residual: float = 0.02
    move_threshold: float = 0.5
    move_mirror: bool = True
    starts: tuple[str, ...] = ("continuation", "coarse")
    coarse_starts: tuple[str, ...] = ("direct",)
    velocity_solver: str = "interior-point"
    interior_point: InteriorPointSettings = field(default_factory=InteriorPointSettings)
    clarabel: ClarabelSettings = field(default_factory=ClarabelSettings)
    damage: DamageSettings = field(default_factory=DamageSettings)

    def __post_init__(self) -> None:
        """The named choices checked once, here: the solver takes them as given (the
        scenario file's keys are checked earlier, with their paths, by
        :mod:`percussion.scenario.schema`)."""
        for key in ("starts", "coarse_starts"):
            if not getattr(self, key):
                raise ValueError(f"SolverSettings.{key} is empty: give at least one of {', '.join(STARTS)}")
            _check_names("SolverSettings", key, getattr(self, key), STARTS, "start")
        _check_names("SolverSettings", "velocity_solver", (self.velocity_solver,), VELOCITY_SOLVERS, "velocity solver")
