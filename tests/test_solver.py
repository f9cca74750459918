"""The collision solver against closed forms and invariants (SPEC §1, §3).

Mutations checked against the rigid limit (with its J by hand) and the bar's J
recomputed by hand (tests/by_hand.py): each made in ``src/`` (a scratch copy), the
tests seen to fail, the change undone.

- ``functional.contact`` ``λs/4``, ``functional.kinetic`` × 1.01, ``discrete``: contact mass
  with ``2 λs``, ``operators``: mass × 1.01: test_rigid_limit_restitution (all seven),
  test_falling_bar_breaks_*
- ``functional.cohesion`` ``w``, ``damage_viscosity`` ``c/2``, ``plastic_dissipation``
  ``β`` for ``(β- + β)/2``, ``concave_dissipation`` exponent ``r + 0.01``, ``operators``
  ``Exy`` for ``√2 Exy``, ``facet_mass`` lumped: test_falling_bar_breaks_*
- ``discrete``: contact normals zeroed (``U·N ≤ 0`` ignored), and the test's own
  ``restitution`` without its ``max(0, …)``: test_rigid_limit_restitution[stops: …] (three)
"""

import numpy as np
import pytest

import by_hand
from conftest import BLOCK, SMALL_BAR, check_invariants, make
from percussion import solve
from percussion.discrete import discretize
from percussion.mesh import build_mesh, from_arrays
from percussion.solver import solve_problem
from percussion.solver.damage import DamageStep


def restitution(V, m, lambda_s_A):
    """Rigid-limit formula of SPEC §1: upward velocity after a flat impact at speed V."""
    return V * max(0.0, (lambda_s_A - m) / (lambda_s_A + m))


# (rho, lambda_s): the block is 100 x 50, so m = 5000 rho and A = 100; it rebounds when
# λs A > m and stops on the obstacle (the max(0, …) branch, U·N ≤ 0 active) when λs A < m
RIGID_LIMIT = {
    "rebounds: λs A = 2000 m": (1e-5, 1.0),
    "rebounds: λs A = 200 m": (1e-4, 1.0),
    "rebounds: λs A = 20 m": (1e-3, 1.0),
    "rebounds: λs A = 10 m": (1e-3, 0.5),
    "stops: λs A = 0.6 m": (1e-2, 0.3),
    "stops: λs A = 0.4 m": (1e-3, 0.02),
    "stops: λs A = 0.2 m": (1e-1, 1.0),
}


@pytest.mark.parametrize("rho, lambda_s", list(RIGID_LIMIT.values()), ids=list(RIGID_LIMIT))
def test_rigid_limit_restitution(rho, lambda_s):
    """λ = 0, q = 1, μ large, w huge: the block moves rigidly with the closed-form speed,
    and ``J`` is that of the rigid motion, by hand: ``m/2 (u + V)² + λs A/2 (u − V)²``."""
    obstacle = dict(BLOCK["obstacles"][0], lambda_s=lambda_s)
    s = make(BLOCK, material={"rho": rho}, obstacles=[obstacle])
    r = solve(s)
    check_invariants(r)
    m, A, V = rho * 100.0 * 50.0, 100.0, 1000.0
    expected = restitution(V, m, lambda_s * A)
    U = r.U_plus
    assert r.converged
    assert np.abs(U[:, 0]).max() <= 1e-6 * V
    np.testing.assert_allclose(U[:, 1], expected, rtol=1e-9, atol=1e-6 * V)
    assert np.all(r.beta_plus == 1.0)
    # the cohesion term 2w∫(1 − β) with β = 1 is rounding times 2w = 2e12
    rounding = 2 * s.material.w * 5000.0 * np.finfo(float).eps
    J = m / 2 * (expected + V) ** 2 + lambda_s * A / 2 * (expected - V) ** 2
    assert r.objective == pytest.approx(J, rel=1e-9, abs=rounding)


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
    # the homotopy start ends creeping (J falls by about 5e-6 per outer iteration) and
    # stops after 38 to 42 iterations depending on the interior point's last digits
    # (numpy or numba kernels): the 40 of SMALL_BAR is too close
    return solve(make(SMALL_BAR, solver={"max_iterations": 60}))


@pytest.fixture(scope="module")
def direct_bar(small_bar_direct_solved):
    """The small bar solved straight at q = 1.01 (a path that is symmetric up to rounding)."""
    return small_bar_direct_solved


def test_falling_bar_breaks_and_satisfies_the_invariants(bar_result):
    r = bar_result
    check_invariants(r)
    assert r.converged and r.kkt["total"] < 1e-4
    assert r.beta_plus.min() == 0.0  # fractures: β+ = 0 somewhere
    # J at the answer is the lowest of the starts, and J of (U+, β+) recomputed by hand
    # (tests/by_hand.py: Q1 on rectangles, without the package's operators)
    names = [s["name"] for s in r.starts]  # the default starts, then what the moves found
    assert names[:2] == ["continuation", "coarse"] and all(n.endswith("+moves") for n in names[2:])
    assert r.objective == pytest.approx(min(s["objective"] for s in r.starts), rel=1e-12)
    J = by_hand.objective(r.scenario, r.mesh.nodes, r.mesh.cells, r.U_plus, r.beta, r.U_before, r.beta_before, r.q)
    assert r.objective == pytest.approx(J, rel=1e-9)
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
