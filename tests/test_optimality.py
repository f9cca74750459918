"""What certifies a solution, tested where it must say no: the KKT residual, the
tangent majorizer of the velocity step, the descent of ``J``, and the independence of
the answer from how the interior point is started and where the starts run.

Mutations checked: each made in ``src/`` (a scratch copy), the tests run and seen to
fail, the change undone.

- ``kkt_residual`` returns all zeros: every test_kkt_residual_is_large_* (seven)
- ``kkt_residual`` without the products ``|p div|``, ``|r_N U·N|``:
  test_kkt_residual_is_large_where_a_pressure_opens_a_crack, ..._where_a_contact_reaction_*
- ``kkt_residual`` without the negative-multiplier terms: test_kkt_residual_is_large_for_a_negative_*
- ``kkt_residual`` without the internal force ``Bᵀ(wΣ)``: test_kkt_residual_is_small_at_the_solution
  (both), test_J_never_rises_*[heavy]
- ``VelocityStep.point_costs``: slope ``2λ t̃^(r−1)`` → ``λ t̃^(r−1)``: test_the_tangent_majorizer_*,
  test_J_never_rises_*[heavy], test_kkt_residual_is_small_*[fractured]
- ``VelocityStep.point_costs``: ``(β- + β)/2`` → ``β``: test_the_tangent_majorizer_*,
  test_J_never_rises_*[heavy], test_kkt_residual_is_small_*[fractured]
- ``functional.concave_dissipation``: exponent ``r`` → ``r + 0.01``: test_the_tangent_majorizer_*
- ``functional.kinetic`` × 1.01, ``contact`` ``λs/4``, ``cohesion`` ``w``, ``damage_viscosity``
  ``c/2``: test_J_never_rises_*[heavy] (the J reported is no longer the one minimized)
- ``VelocityStep._solution``: contact reactions × 2: test_the_contact_reactions_balance_*,
  test_kkt_residual_is_small_*[fractured]
- ``discrete``: contact normals zeroed (the constraint ``U·N ≤ 0`` ignored):
  test_kkt_residual_is_large_where_a_contact_reaction_*, test_warm_and_cold_* (all three)
- ``VelocityStep.solve_structured``: a warm-started step solved to 1e-3 only:
  test_warm_and_cold_* (all three), test_J_never_rises_* (both)
- the worker processes given ``SolverSettings(q_path=...)`` instead of the run's settings:
  test_starts_in_this_process_and_in_worker_processes_*
"""

import dataclasses
import itertools

import numpy as np
import pytest

import by_hand
from conftest import BLOCK, SMALL_BAR, make
from percussion import functional as F
from percussion import solve
from percussion.discrete import discretize
from percussion.solver import solve_problem
from percussion.solver.damage import DamageStep
from percussion.solver.kkt import kkt_residual
from percussion.solver.interior_point import IPMStatus
from percussion.solver.velocity import VelocityRoute, VelocityStep

# the 4000 x 200 bar on three supports, 20 x 2 cells, at 50 m/s: it breaks (cells that
# open, div U > 0) and stays pressed on its supports (U·N = 0, r_N > 0)
FRACTURE = make(SMALL_BAR, mesh={"nx": 20, "ny": 2}, before={"velocity": [0.0, -50000.0]})
# the 100 x 50 block rebounds rigidly: its contact nodes separate (U·N < 0)
REBOUND = make(BLOCK)


@pytest.fixture(scope="module")
def fractured():
    return solve(FRACTURE)


@pytest.fixture(scope="module")
def rebound():
    return solve(REBOUND)


def kkt(r, U=None, beta=None, pressure=None, reaction=None):
    """The KKT residual of ``r`` with some of its parts replaced."""
    p = r.problem
    return kkt_residual(
        p,
        r.U if U is None else U,
        r.beta if beta is None else beta,
        r.q,
        r.stress,
        r.pressure if pressure is None else pressure,
        r.contact_reaction if reaction is None else reaction,
        DamageStep(p),
    )


def smooth_field(problem, amplitude):
    """``amplitude × (sin(πx/L), cos(πy/H) sin(πx/L))`` at the nodes, interleaved."""
    X = problem.mesh.nodes
    L, H = np.ptp(X, axis=0)
    s = np.sin(np.pi * X[:, 0] / L)
    return amplitude * np.column_stack([s, np.cos(np.pi * X[:, 1] / H) * s]).ravel()


# ------------------------------------------------------------------- the KKT residual


@pytest.mark.parametrize("case", ["fractured", "rebound"])
def test_kkt_residual_is_small_at_the_solution(case, request):
    r = request.getfixturevalue(case)
    assert r.converged
    again = kkt(r)
    assert again["total"] == r.kkt["total"] <= r.scenario.solver.kkt_tolerance
    assert again["complementarity"] < 1e-9


@pytest.mark.parametrize("case", ["fractured", "rebound"])
def test_kkt_residual_is_large_at_a_perturbed_velocity(case, request):
    """``U+`` moved by a smooth field of 0.1 % of ``V``: the momentum balance fails."""
    r = request.getfixturevalue(case)
    U = r.U + smooth_field(r.problem, 1e-3 * r.problem.velocity_scale())
    assert kkt(r, U=U)["momentum"] > 0.1


def test_kkt_residual_is_large_at_a_perturbed_damage(fractured):
    r = fractured
    X = r.mesh.nodes
    beta = np.clip(r.beta - 0.01 * np.sin(np.pi * X[:, 0] / 4000.0) ** 2, 0.0, 1.0)
    assert kkt(r, beta=beta)["damage"] > 1e-3


def test_kkt_residual_is_large_where_a_pressure_opens_a_crack(fractured):
    """``p > 0`` in a cell with ``div(U + U-) > 0`` (``p div ≠ 0``)."""
    r, p = fractured, fractured.problem
    div = p.mean_divergence @ (r.U + p.U_before)
    opening = int(np.argmax(div))
    assert div[opening] * p.mesh.h / p.velocity_scale() > 0.01  # a crack opens there
    pressure = r.pressure.copy()
    pressure[opening] = r.pressure.max()
    assert kkt(r, pressure=pressure)["complementarity"] > 1e-3


def test_kkt_residual_is_large_where_a_contact_reaction_holds_a_separating_node(rebound):
    """``r_N > 0`` at a node leaving the obstacle (``U·N < 0``), of the size that would
    stop the block's share of momentum there."""
    r, p = rebound, rebound.problem
    un = p.contact_operator @ r.U
    assert np.all(un < -0.5 * p.velocity_scale())  # every contact node separates
    reaction = r.contact_reaction.copy()
    reaction[0] = p.material.rho * p.area * p.velocity_scale() / un.size
    assert kkt(r, reaction=reaction)["complementarity"] > 1e-2


def test_kkt_residual_is_large_for_a_negative_pressure(fractured):
    r = fractured
    pressure = r.pressure.copy()
    c = int(np.argmax(pressure))
    pressure[c] = -pressure[c]
    assert kkt(r, pressure=pressure)["complementarity"] > 1e-2


def test_kkt_residual_is_large_for_a_negative_contact_reaction(fractured):
    r = fractured
    assert np.all(r.contact_reaction > 0)  # pressed on its three supports
    reaction = r.contact_reaction.copy()
    reaction[1] = -reaction[1]
    assert kkt(r, reaction=reaction)["complementarity"] > 1e-2


def test_the_contact_reactions_balance_the_change_of_momentum(fractured):
    """The bar stays pressed on its supports, which are narrower than a cell (no ``λs``
    facet): the change of momentum, by hand, is the sum of the reactions ``r_N n``, the
    velocity step's multipliers (tests/by_hand.py)."""
    change, external, obstacles = by_hand.impulse_balance(fractured)
    assert np.all(external == 0.0) and obstacles[1] > 0
    np.testing.assert_allclose(change, obstacles, rtol=0, atol=1e-6 * obstacles[1])


# ------------------------------------------------------------- the tangent majorizer

MAJORIZED = make(BLOCK, mesh={"nx": 4, "ny": 2}, material={"lambda": 37.0, "r": 0.43, "q": 1.3, "w": 20.0},
                 solver={"q_path": [1.3]})


def convexified(problem, step, beta, tangent, U):
    """The velocity step's objective at ``U``: ``J`` with the concave term replaced by its
    tangent ``(2λ/r)t̃^r + 2λt̃^(r−1)(t − t̃)``, the slope and the ``q`` term taken from the
    solver's own point costs (scaled by ``ρV²|Ω|`` and ``V/h̄``), the constant
    ``(2λ/r − 2λ) t̃^r`` by hand."""
    m = problem.material
    a, b = step.point_costs(beta, tangent)
    t = F.strain_rate_norm(problem, U) / step.es
    constant = problem.weights @ ((2 * m.lam / m.r - 2 * m.lam) * tangent**m.r)
    rest = sum(F.objective_terms(problem, U, beta, step.q).values())
    rest -= F.concave_dissipation(problem, U) + F.plastic_dissipation(problem, U, beta, step.q)
    return rest + step.Js * (a @ t + b @ t**step.q) + constant


def test_the_tangent_majorizer_touches_J_at_the_tangent_point_and_lies_above_it():
    p = discretize(MAJORIZED)
    step = VelocityStep(p, 1.3)
    V = p.velocity_scale()
    rng = np.random.default_rng(7)
    U0 = p.U_before + smooth_field(p, 0.3 * V) + 0.05 * V * rng.standard_normal(2 * p.n_nodes)
    beta = np.clip(1.0 - 0.3 * rng.random(p.n_nodes), 0.0, 1.0)
    tangent = F.strain_rate_norm(p, U0)
    assert tangent.min() > 1e-3 * V / p.mesh.h  # no point at the floor: the tangent is at ||e(U0)||
    J0 = F.objective(p, U0, beta, 1.3)
    assert convexified(p, step, beta, tangent, U0) == pytest.approx(J0, rel=1e-12)
    samples = [p.U_before, -p.U_before, 2 * U0 - p.U_before]
    samples += [U0 + s * V * rng.standard_normal(2 * p.n_nodes) for s in (1e-4, 1e-2, 0.3, 3.0)]
    for U in samples:
        J = F.objective(p, U, beta, 1.3)
        gap = convexified(p, step, beta, tangent, U) - J
        assert gap >= -1e-12 * abs(J)
    # and it is not the concave term itself: away from the tangent point the gap is real
    assert convexified(p, step, beta, tangent, samples[-1]) - F.objective(p, samples[-1], beta, 1.3) > 1e-3 * J0


# ------------------------------------------------------------------ descent of J


@pytest.fixture(scope="module")
def bars(small_bar_solved):
    """The small bar (heavy) and ten times lighter (the concave term then weighs more)."""
    return {"heavy": small_bar_solved, "light": solve(make(SMALL_BAR, material={"rho": 3e-6}))}


def final_stage_steps(r, floor_min):
    """``(start, record before, record after)`` for each outer iteration of each start's
    final stage that follows another one with the tangent floor at its minimum."""
    for start in dict.fromkeys(h["start"] for h in r.history):
        records = [h for h in r.history if h["start"] == start]
        final = [h for h in records if h["stage"] == records[-1]["stage"] and h["floor"] <= floor_min * (1 + 1e-9)]
        for before, after in itertools.pairwise(final):
            yield start, before, after


@pytest.mark.parametrize("case", ["heavy", "light"])
def test_J_never_rises_along_the_final_stage(bars, case):
    """Each outer iteration of the final stage, once the tangent floor is at its minimum,
    minimizes a majorizer of ``J`` (velocity step) then ``J`` itself (damage step): ``J``
    cannot rise, up to

    * the accuracy of the inner solves (the interior point stops at 1e-9): 1e-9 |J|;
    * the floor: where ``||e|| <`` floor (the rigid points) the tangent is taken at the
      floor ``t_f``, where it lies above the concave term by up to
      ``(2λ/r)(1 − r) t_f^r`` per unit area; the majorizer touches ``J`` elsewhere only,
      and a step may give back this much. On the heavy bar ``J`` falls at every step
      without this slack; on the light one it rises by up to 3.6e-6 |J| (the bound is
      3.1e-5 |J|).
    """
    r = bars[case]
    p, m = r.problem, r.problem.material
    floor_min = r.scenario.solver.floor_min
    t_f = floor_min * p.velocity_scale() / p.mesh.h
    floor_slack = 2 * m.lam / m.r * (1 - m.r) * t_f**m.r * p.area if case == "light" else 0.0
    steps = list(final_stage_steps(r, floor_min))
    assert len(steps) >= 8
    for start, before, after in steps:
        J0, J1 = before["objective"], after["objective"]
        assert J1 <= J0 + 1e-9 * abs(J0) + floor_slack, (start, after["iteration"], (J1 - J0) / abs(J0))


# ------------------------------------------------- how the interior point is started


@pytest.fixture(scope="module")
def fracture_problem():
    return discretize(FRACTURE)


@pytest.mark.parametrize("q", [1.0, 1.01, 2.0])
def test_warm_and_cold_started_interior_points_reach_the_same_minimizer(fracture_problem, q):
    """A velocity step solved from ``U-`` without duals, and from the previous step's
    ``U`` and duals: the step's problem is strictly convex (``ρM`` is positive definite),
    so both reach the one minimizer, to the solver's accuracy."""
    p = fracture_problem
    V, es = p.velocity_scale(), p.velocity_scale() / p.mesh.h
    step, damage = VelocityStep(p, q), DamageStep(p)
    U, beta = p.U_before.copy(), p.beta_before.copy()
    for floor in (1e-2, 1e-3, 1e-4):  # three outer iterations, as the continuation makes them
        previous = step.solve(beta, np.maximum(F.strain_rate_norm(p, U), floor * es), U_guess=U)
        U, beta = previous.U, damage.solve(F.strain_rate_norm(p, previous.U), q, beta).beta
    tangent = np.maximum(F.strain_rate_norm(p, U), 1e-5 * es)
    cold = step.solve(beta, tangent)
    warm = step.solve(beta, tangent, U_guess=U, warm=previous.duals)
    assert cold.status is warm.status is IPMStatus.SOLVED
    assert cold.route is warm.route is VelocityRoute.INTERIOR_POINT
    np.testing.assert_allclose(warm.U, cold.U, rtol=0, atol=1e-5 * V)
    Jc = [convexified(p, step, beta, tangent, s.U) for s in (cold, warm)]
    assert Jc[0] == pytest.approx(Jc[1], rel=1e-9)
    np.testing.assert_allclose(warm.contact_reaction, cold.contact_reaction, rtol=1e-4)


def test_starts_in_this_process_and_in_worker_processes_give_identical_results(fracture_problem):
    """Two starts one after the other here, and in two worker processes: the same bits.
    The settings are away from their defaults (both change the answer), so that settings
    lost on the way to a worker show."""
    settings = dataclasses.replace(FRACTURE.solver, floor_factor=0.2, tolerance=1e-8, starts=("continuation", "direct"))
    here = solve_problem(fracture_problem, settings, workers=1)
    there = solve_problem(fracture_problem, settings, workers=2)
    assert [o.name for o in here[1]] == [o.name for o in there[1]] == ["continuation", "direct"]
    for a, b in zip(here[1], there[1]):
        assert np.array_equal(a.U, b.U) and np.array_equal(a.beta, b.beta)
        assert a.objective == b.objective and a.iterations == b.iterations
        assert np.array_equal(a.stress, b.stress) and np.array_equal(a.contact_reaction, b.contact_reaction)
    assert here[0].name == there[0].name and here[0].objective == there[0].objective
