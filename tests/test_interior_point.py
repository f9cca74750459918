"""The structured interior-point method of the velocity step, against independent answers:
the second-order-cone algebra by hand, and every velocity step against Clarabel (a
general conic solver given the same problem with power cones)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import BLOCK, SMALL_BAR, drawn_damage_and_tangent, make
from percussion import solve
from percussion.discrete import discretize
from percussion.solver import velocity as velocity_module
from percussion.solver.cones import NTScaling, jdet, jordan, jordan_solve, max_step_soc
from percussion.scenario.settings import InteriorPointSettings
from percussion.solver.interior_point import ConeQPSolver, IPMFailure, IPMStatus
from percussion.solver.report import describe_degraded, start_report
from percussion.solver.velocity import VelocityRoute, VelocityStep


def interior(rng, n):
    """``n`` random points strictly inside the 4-dimensional second-order cone, as (4, n)."""
    v = rng.normal(size=(3, n))
    t = np.linalg.norm(v, axis=0) * (1.0 + rng.uniform(0.01, 2.0, size=n))
    return np.vstack([t, v])


def test_nesterov_todd_scaling_maps_z_and_s_to_the_same_point():
    rng = np.random.default_rng(0)
    s, z = interior(rng, 50), interior(rng, 50)
    nt = NTScaling(s, z)
    lam = nt.apply(z)
    np.testing.assert_allclose(lam, nt.apply_inverse(s), rtol=1e-12, atol=1e-12)  # W z = W⁻¹ s
    v = rng.normal(size=(4, 50))
    np.testing.assert_allclose(nt.apply(nt.apply_inverse(v)), v, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(nt.apply_inverse_square(v), nt.apply_inverse(nt.apply_inverse(v)), rtol=1e-11, atol=1e-11)
    # W⁻² as a matrix: η⁻²(2 v vᵀ − J), v = J w̄; symmetric positive definite
    J = np.diag([1.0, -1.0, -1.0, -1.0])
    Hv = nt.apply_inverse_square(v)
    for g in range(5):
        Jw = J @ nt.w[:, g]
        H = (2 * np.outer(Jw, Jw) - J) / nt.eta[g] ** 2
        np.testing.assert_allclose(H @ v[:, g], Hv[:, g], rtol=1e-10, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(H) > 0)


def test_jordan_product_and_its_inverse():
    u = np.array([[3.0], [1.0], [-2.0], [0.5]])
    v = np.array([[2.0], [0.0], [1.0], [1.0]])
    # u∘v = (u·v, u0 v1 + v0 u1) by hand
    np.testing.assert_allclose(jordan(u, v)[:, 0], [3 * 2 + 0 - 2 + 0.5, 3 * 0 + 2 * 1, 3 * 1 + 2 * -2, 3 * 1 + 2 * 0.5])
    rng = np.random.default_rng(1)
    lam, r = interior(rng, 20), rng.normal(size=(4, 20))
    np.testing.assert_allclose(jordan(lam, jordan_solve(lam, r)), r, rtol=1e-10, atol=1e-12)
    assert jdet(np.array([[5.0], [3.0], [4.0], [0.0]]))[0] == 0.0  # on the boundary


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000))
def test_max_step_lands_on_the_cone_boundary(seed):
    rng = np.random.default_rng(seed)
    s, ds = interior(rng, 1), rng.normal(size=(4, 1)) * 3
    alpha = max_step_soc(s, ds)
    if np.isinf(alpha):  # the whole ray stays inside
        for a in (1.0, 10.0, 1e3):
            p = s + a * ds
            assert p[0, 0] >= np.linalg.norm(p[1:, 0]) - 1e-9 * a
        return
    p = s + alpha * ds
    assert p[0, 0] == pytest.approx(np.linalg.norm(p[1:, 0]), abs=1e-9 * (1 + abs(p[0, 0])))
    inside = s + 0.999 * alpha * ds
    assert inside[0, 0] > np.linalg.norm(inside[1:, 0])


def surrogate(step, U, beta, tangent):
    """The convexified objective of the velocity step (scaled), evaluated independently."""
    x = U / step.V
    a, b = step.point_costs(beta, tangent)
    e = (step.qp.E @ x).reshape(-1, 3) + step.qp.f
    t = np.linalg.norm(e, axis=1)
    return 0.5 * x @ (step.qp.P @ x) + step.qp.c @ x + (a * t + b * t**step.q).sum()


SLAB = make(
    BLOCK,
    material={"mu": 50.0, "lambda": 10.0, "q": 1.01, "w": 10.0},
    obstacles=[],
    clamped=[{"segment": [[0.0, 0.0], [0.0, 50.0]]}, {"segment": [[100.0, 0.0], [100.0, 50.0]]}],
    mesh={"nx": 10, "ny": 4},
    percussions=[{"segment": [[40.0, 50.0], [60.0, 50.0]], "impulse": [0.0, -500.0]}],
    before={"velocity": [0.0, 0.0]},
    solver={"q_path": [2.0, 1.01]},
)


@pytest.mark.parametrize(
    "scenario, q, floor",
    [
        (make(SMALL_BAR), 1.01, 1e-2),  # obstacles, fracture ahead, tangent floor high
        (make(SMALL_BAR), 1.01, 1e-10),  # the smallest floor: large tangent slopes
        (make(SMALL_BAR), 2.0, 1e-4),  # the first stage of the continuation
        (make(SMALL_BAR, material={"lambda": 0.0, "q": 1.0}, solver={"q_path": [1.0]}), 1.0, 1e-2),  # the convex sub-problem
        (SLAB, 1.01, 1e-6),  # clamps and an external percussion, at rest before
    ],
)
def test_velocity_step_matches_clarabel(scenario, q, floor):
    """Same convex program, two solvers: the objectives agree to 1e-9 relative (ours is
    never worse by more), the constraints hold, and the multipliers give the same forces."""
    p = discretize(scenario)
    step = VelocityStep(p, q)
    es = p.velocity_scale() / p.mesh.h
    beta, tangent = drawn_damage_and_tangent(p, floor)
    ours = step.solve_structured(beta, tangent)
    ref = step.solve_clarabel(beta, tangent)
    assert ours.route is VelocityRoute.INTERIOR_POINT and ours.status in (IPMStatus.SOLVED, IPMStatus.ALMOST_SOLVED)
    # the residuals of the last iterate are reported and meet the merit asked for
    assert ours.ip_iterations > 0 and max(ours.primal_residual, ours.dual_residual, ours.gap) <= 1e-6
    f_ours, f_ref = surrogate(step, ours.U, beta, tangent), surrogate(step, ref.U, beta, tangent)
    assert f_ours <= f_ref + 1e-9 * max(1.0, abs(f_ref))
    assert f_ours == pytest.approx(f_ref, rel=1e-8, abs=1e-9)
    V = p.velocity_scale()
    div = p.mean_divergence @ (ours.U + p.U_before)
    assert div.min() >= -1e-8 * V / p.mesh.h
    assert (p.contact_operator @ ours.U).max(initial=0.0) <= 1e-8 * V
    assert np.all(ours.U[p.clamped_dofs] == 0.0)
    assert ours.pressure.min() >= 0 and ours.contact_reaction.min(initial=0.0) >= 0
    # the net contact reaction agrees, on the scale of the body's momentum
    momentum = p.material.rho * p.area * V
    assert ours.contact_reaction.sum() == pytest.approx(ref.contact_reaction.sum(), abs=1e-6 * momentum)


def test_a_failing_interior_point_falls_back_to_clarabel(monkeypatch):
    def fail(self, *args, **kwargs):
        raise IPMFailure("forced")

    monkeypatch.setattr(velocity_module.VelocityStep, "solve_structured", fail)
    r = solve(make(SMALL_BAR, mesh={"nx": 20, "ny": 2}, solver={"starts": ["direct"]}))
    assert r.converged
    assert all(rec["velocity_route"] == VelocityRoute.CLARABEL_FALLBACK for rec in r.history)
    assert all("the interior point failed: forced" in rec["velocity_note"] for rec in r.history)
    report = r.starts[0]["report"]
    assert report["degraded"] and report["routes"][VelocityRoute.CLARABEL_FALLBACK] == len(r.history)
    plain = solve(make(SMALL_BAR, mesh={"nx": 20, "ny": 2}, solver={"starts": ["direct"], "velocity_solver": "clarabel"}))
    assert r.objective == plain.objective  # every step went to Clarabel


def test_a_step_that_fails_without_refinement_is_solved_again_with_it(monkeypatch):
    """When the interior point fails without iterative refinement (the default), the step
    is solved again with ``retry_refinement`` rounds before any Clarabel fallback: the run
    is then the run with refinement throughout, to the bit, every step on the route
    'interior point, refined', the failed attempts' factorizations counted."""
    original = ConeQPSolver.solve

    def fail_unrefined(self, *args, refinement=None, **kwargs):
        if (self.settings.refinement if refinement is None else refinement) == 0:
            raise IPMFailure("forced", iterations=5)
        return original(self, *args, refinement=refinement, **kwargs)

    scenario = make(SMALL_BAR, mesh={"nx": 20, "ny": 2}, solver={"starts": ["direct"]})
    refined = solve(make(SMALL_BAR, mesh={"nx": 20, "ny": 2}, solver={"starts": ["direct"], "interior_point": {"refinement": 1}}))
    monkeypatch.setattr(ConeQPSolver, "solve", fail_unrefined)
    r = solve(scenario)
    assert r.converged and r.objective == refined.objective
    assert np.array_equal(r.U, refined.U) and np.array_equal(r.beta, refined.beta)
    assert all(rec["velocity_route"] == VelocityRoute.INTERIOR_POINT_REFINED for rec in r.history)
    assert [rec["ip_iterations"] for rec in r.history] == [rec["ip_iterations"] + 5 for rec in refined.history]
    report = r.starts[0]["report"]
    assert not report["degraded"] and report["routes"][VelocityRoute.INTERIOR_POINT_REFINED] == len(r.history)
    assert "solved again with iterative refinement" in describe_degraded(report)


@pytest.mark.slow
def test_both_velocity_solvers_reach_the_same_collision(small_bar_direct_solved):
    """The whole solve (small bar, fracture) with each velocity solver: same pieces, J
    within 1e-5 (the non-convex path amplifies each step's last digits)."""
    ours = small_bar_direct_solved  # solve(make(SMALL_BAR, solver={"starts": ["direct"]}))
    ref = solve(make(SMALL_BAR, solver={"starts": ["direct"], "velocity_solver": "clarabel"}))
    assert ours.converged and ref.converged
    assert ours.objective == pytest.approx(ref.objective, rel=1e-5)
    np.testing.assert_allclose(ours.beta_plus, ref.beta_plus, atol=1e-3)
    np.testing.assert_allclose(ours.U_plus, ref.U_plus, atol=1e-3 * 12500.0)


def test_an_unknown_velocity_solver_is_refused_by_name():
    from percussion.scenario import ScenarioError

    with pytest.raises(ScenarioError, match=r'solver.velocity_solver = "ipopt" is not a known velocity solver.*clarabel'):
        make(SMALL_BAR, solver={"velocity_solver": "ipopt"})


def test_a_stalled_step_that_raises_j_is_redone_by_clarabel():
    """Strain-rate costs 1e9 times the kinetic ones (ρ = 1e-6, 1 mm/s, λ = 100 on a
    small block): the interior point stalls at its reduced tolerance and J jumps by orders
    of magnitude between outer iterations; those steps are redone by Clarabel, and the
    run converges (without the guard: 30 iterations, not converged)."""
    s = make(BLOCK, mesh={"nx": 6, "ny": 2}, material={"rho": 1e-6, "q": 1.01, "lambda": 100.0, "w": 10.0},
             before={"velocity": [0.0, -1.0]}, solver={"q_path": [2.0, 1.01], "max_iterations": 30})
    r = solve(s)
    assert r.converged and r.kkt["total"] < 1e-4
    redone = [rec for rec in r.history if rec["velocity_route"] == VelocityRoute.CLARABEL_REDO]
    assert redone and all(rec["ip_iterations"] > 0 and rec["clarabel_iterations"] > 0 for rec in redone)
    report = start_report(r.history)
    assert report.degraded and report.routes[VelocityRoute.CLARABEL_REDO] == len(redone)
    # the iteration count includes the discarded interior-point attempts
    assert r.conic_iterations == report.ip_iterations + report.clarabel_iterations


@pytest.fixture(scope="module")
def solved_step():
    """One velocity step of the small bar solved cold to 1e-9: the solver, its costs and
    the solution (the warm point of the tests below)."""
    sc = make(SMALL_BAR)
    p = discretize(sc)
    step = VelocityStep(p, 1.01, sc.solver)
    beta, tangent = drawn_damage_and_tangent(p, 1e-4)
    a, b = step.point_costs(beta, tangent)
    solver = ConeQPSolver(step.qp, InteriorPointSettings())
    return solver, a, b, solver.solve(a, b, p.U_before / step.V)


def test_a_warm_point_that_solves_the_new_problem_is_taken_as_it_is(solved_step):
    solver, a, b, r = solved_step
    again = solver.solve(a, b, r.x, tol=1e-6, warm=(r.z, r.y))
    assert again.iterations == 0 and again.status is IPMStatus.SOLVED
    assert again.warm_shift == InteriorPointSettings().warm_shift_min
    assert max(again.primal_residual, again.dual_residual, again.gap) <= 1e-6
    assert again.objective == pytest.approx(r.objective, rel=1e-6)
    np.testing.assert_array_equal(again.x, r.x)
    # to 1e-9 it must iterate, from its own solution only a few times
    tight = solver.solve(a, b, r.x, tol=1e-9, warm=(r.z, r.y))
    assert 1 <= tight.iterations <= 5 and tight.objective == pytest.approx(r.objective, rel=1e-9)


@pytest.mark.parametrize("kappa", [1e-3, 1e-2])
def test_the_warm_shift_follows_the_change_of_the_costs(solved_step, kappa):
    # every cost scaled by 1 + κ: every point's t-stationarity moves by κ (relative), so
    # the shift is warm_shift_gain · κ
    solver, a, b, r = solved_step
    st = InteriorPointSettings()
    out = solver.solve(a * (1 + kappa), b * (1 + kappa), r.x, warm=(r.z, r.y))
    assert out.status is IPMStatus.SOLVED
    assert out.warm_shift == pytest.approx(st.warm_shift_gain * kappa, rel=0.15)


def test_the_warm_shift_is_bounded_and_sized_by_the_typical_point(solved_step):
    solver, a, b, r = solved_step
    st = InteriorPointSettings()
    # a change of every point by a factor 3 (the floor falling): the largest shift
    assert solver.solve(3 * a, 3 * b, r.x, warm=(r.z, r.y)).warm_shift == st.warm_shift
    # the same change at one point in twenty (a crack front): the typical point is
    # unchanged, the shift fifty times below the largest (by the mean change it would be
    # the largest: 0.05 · 2 · warm_shift_gain)
    few = np.arange(a.size) % 20 == 0
    a3, b3 = np.where(few, 3 * a, a), np.where(few, 3 * b, b)
    out = solver.solve(a3, b3, r.x, warm=(r.z, r.y))
    assert out.status is IPMStatus.SOLVED
    assert st.warm_shift_min <= out.warm_shift <= st.warm_shift / 50
    # warm_shift_min >= warm_shift: the fixed shift of every warm start
    fixed = ConeQPSolver(solver.qp, InteriorPointSettings(warm_shift_min=1e-3, warm_shift=1e-3))
    assert fixed.solve(a3, b3, r.x, warm=(r.z, r.y)).warm_shift == 1e-3
    assert solver.solve(a, b, r.x).warm_shift is None  # a cold start
    # a step to a rougher tolerance than the final one keeps the fixed shift
    rough = solver.solve(a * (1 + 1e-3), b * (1 + 1e-3), r.x, tol=1e-7, warm=(r.z, r.y))
    assert rough.warm_shift == st.warm_shift and rough.status is IPMStatus.SOLVED
