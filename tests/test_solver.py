"""The collision solver against closed forms and invariants (SPEC §1, §3)."""

import numpy as np
import pytest

from conftest import BLOCK, SMALL_BAR, check_invariants, make
from percussion import solve
from percussion.discrete import discretize
from percussion.functional import objective
from percussion.mesh import build_mesh, from_arrays
from percussion.solver import solve_problem
from percussion.solver.damage import DamageStep


def restitution(V, m, lambda_s_A):
    """Rigid-limit formula of SPEC §1: upward velocity after a flat impact at speed V."""
    return V * max(0.0, (lambda_s_A - m) / (lambda_s_A + m))


@pytest.mark.parametrize(
    "rho, lambda_s, regime",
    [(1e-3, 1.0, "heavy: stops"), (1e-3, 0.5, "heavy: stops"), (1e-4, 1.0, "light: rebounds"), (1e-5, 1.0, "light")],
)
def test_rigid_limit_restitution(rho, lambda_s, regime):
    """λ = 0, q = 1, μ large, w huge: the block moves rigidly with the closed-form speed."""
    obstacle = dict(BLOCK["obstacles"][0], lambda_s=lambda_s)
    s = make(BLOCK, material={"rho": rho}, obstacles=[obstacle])
    r = solve(s)
    check_invariants(r)
    m, A, V = rho * 100.0 * 50.0, 100.0, 1000.0
    expected = restitution(V, m, lambda_s * A)
    U = r.U_plus
    assert r.converged
    assert np.abs(U[:, 0]).max() <= 1e-6 * V
    np.testing.assert_allclose(U[:, 1], expected, atol=0.01 * V)
    if expected > 0:
        np.testing.assert_allclose(U[:, 1], expected, rtol=0.01)
    assert np.all(r.beta_plus == 1.0)


def test_damage_threshold_for_a_uniform_strain_rate():
    """β- = 1, uniform e: β = clip(1 + (w − (μ/2q)||e||^q)/c, 0, 1) (eq. 29 with Δβ = 0)."""
    s = make(BLOCK, material={"mu": 500.0, "w": 2000.0, "c": 1000.0, "k": 0.1, "q": 1.01}, solver={"q_path": [1.01]})
    p = discretize(s)
    step = DamageStep(p)
    X = p.mesh.nodes
    q, mu, w, c = 1.01, 500.0, 2000.0, 1000.0
    threshold = (2 * q * w / mu) ** (1 / q)  # (μ/2q) t^q = w
    total = (2 * q * (w + c) / mu) ** (1 / q)  # (μ/2q) t^q = w + c
    for t in [0.5 * threshold, 0.999 * threshold, 0.5 * (threshold + total), 1.001 * total, 3 * total]:
        # U + U- = 2 t x e_x: e = E((U + U-)/2) = t e_x⊗e_x, ||e|| = t
        U = (np.column_stack([2 * t * X[:, 0], np.zeros(len(X))]).ravel() - p.U_before)
        beta = step.solve(np.linalg.norm(p.strain_rate_at(U), axis=1), q, p.beta_before.copy()).beta
        expected = np.clip(1 + (w - mu / (2 * q) * t**q) / c, 0, 1)
        np.testing.assert_allclose(beta, expected, atol=1e-10)
        assert step.stationarity(beta, np.full(4 * p.mesh.n_cells, t), q) < 1e-12


@pytest.fixture(scope="module")
def bar_result():
    return solve(make(SMALL_BAR))


@pytest.fixture(scope="module")
def direct_bar():
    """The small bar solved straight at q = 1.01 (a path that is symmetric up to rounding)."""
    return solve(make(SMALL_BAR, solver={"starts": ["direct"]}))


def test_falling_bar_breaks_and_satisfies_the_invariants(bar_result):
    r = bar_result
    check_invariants(r)
    assert r.converged and r.kkt["total"] < 1e-4
    assert r.beta_plus.min() == 0.0  # fractures: β+ = 0 somewhere
    # J at the answer is the lowest of the starts, and matches a recomputation
    assert [s["name"] for s in r.starts] == ["continuation", "direct"]
    assert r.objective == pytest.approx(min(s["objective"] for s in r.starts), rel=1e-12)
    assert r.objective == pytest.approx(objective(r.problem, r.U, r.beta), rel=1e-12)
    # the rigid rebound would cost about 2 m V²: breaking is cheaper
    m, V = 3e-5 * 4000 * 200, 12500.0
    assert r.objective < 2 * m * V**2


def mirror_nodes(X, L):
    key = {tuple(np.round(p, 6)): i for i, p in enumerate(X)}
    return np.array([key[(round(L - x, 6), round(y, 6))] for x, y in X])


def test_falling_bar_is_mirror_symmetric(direct_bar):
    r = direct_bar
    check_invariants(r)
    mirror = mirror_nodes(r.mesh.nodes, 4000.0)
    U, V = r.U_plus, 12500.0
    assert r.beta_plus.min() == 0.0
    np.testing.assert_allclose(U[mirror, 0], -U[:, 0], atol=1e-5 * V)
    np.testing.assert_allclose(U[mirror, 1], U[:, 1], atol=1e-5 * V)
    np.testing.assert_allclose(r.beta_plus[mirror], r.beta_plus, atol=1e-6)


def test_rotated_problem_gives_rotated_solution(direct_bar):
    """Body, obstacles and U- turned by 90° (the bar hits a wall): U+ turns, β+ is the same."""

    def rot(p):
        return [-p[1], p[0]]

    base = make(SMALL_BAR, solver={"starts": ["direct"]})
    obstacles = [
        {"segment": [rot(o.segment[0]), rot(o.segment[1])], "normal": rot(o.normal), "lambda_s": o.lambda_s}
        for o in base.obstacles
    ]
    turned = make(SMALL_BAR, obstacles=obstacles, before={"velocity": rot(base.before.velocity)}, solver={"starts": ["direct"]})
    mesh = build_mesh(base)
    p = discretize(turned, mesh=from_arrays(np.column_stack([-mesh.nodes[:, 1], mesh.nodes[:, 0]]), mesh.cells))
    best, _, _ = solve_problem(p, turned.solver, starts=("direct",))
    U0, U1 = direct_bar.U_plus, best.U.reshape(-1, 2)
    np.testing.assert_allclose(U1, np.column_stack([-U0[:, 1], U0[:, 0]]), atol=1e-5 * 12500.0)
    np.testing.assert_allclose(best.beta, direct_bar.beta_plus, atol=1e-6)
    assert best.objective == pytest.approx(direct_bar.objective, rel=1e-8)
