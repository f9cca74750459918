"""The collision solver in 3-D against closed forms, an independent rigid-body problem and
invariants: plane strain reproduced by a prism, the rigid limits of a block resting on a
floor (closed form) and of an oblique rotating impact (a 6-unknown problem over rigid
motions solved by SLSQP on the same discrete matrices), a problem turned by a general
3-D rotation, a mirror-symmetric bar, damage that never heals.

Mutations checked (each made in ``src/``, the tests seen to fail, the change undone):
``operators`` the hexahedron's shear rows paired wrongly; ``discrete`` the clamp's
``components`` ignored (all components held); ``mesh.build.velocity_before`` ``d × ω``
for ``ω × d``; ``functional`` the contact blocks ``λn`` and ``λt`` swapped.
"""

import copy

import numpy as np
import pytest
from scipy.optimize import minimize

from conftest import SMALL_BAR, check_invariants, make
from percussion import solve
from percussion.discrete import discretize
from percussion.functional.objective import objective, objective_terms
from percussion.mesh import HexMesh, build_mesh
from percussion.scenario import from_dict
from percussion.solver import solve_problem
from percussion.solver.velocity import VelocityStep

RIGID = {"rho": 1e-3, "mu": 1e4, "lambda": 0.0, "r": 0.5, "q": 1.0, "c": 1000.0, "k": 0.1, "w": 1e12}
FLOOR = [[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.0, 0.0, 40.0], [0.0, 0.0, 40.0]]  # y = 0 under the block
BLOCK_3D = {
    "name": "block-3d",
    "geometry": {"kind": "box", "size": [100.0, 50.0, 40.0]},
    "mesh": {"nx": 3, "ny": 2, "nz": 2},
    "material": RIGID,
    "obstacles": [{"polygon": FLOOR, "normal": [0.0, 1.0, 0.0], "lambda_s": 1.0}],
    "before": {"velocity": [0.0, -1000.0, 0.0]},
    "solver": {"q_path": [1.0], "tolerance": 1e-7, "max_iterations": 30, "starts": ["direct"], "moves": 0},
}


def swept(segment, depth):
    (ax, ay), (bx, by) = segment
    return [[ax, ay, 0.0], [bx, by, 0.0], [bx, by, depth], [ax, ay, depth]]


def bar_3d(nx=50, ny=2, nz=2, width=200.0, **solver):
    """The small bar of the 2-D tests with a ``width`` across z, on pads across the whole width."""
    data = copy.deepcopy(SMALL_BAR)
    data["geometry"] = {"kind": "box", "size": [4000.0, 200.0, width]}
    data["mesh"] = {"nx": nx, "ny": ny, "nz": nz}
    data["obstacles"] = [
        {"polygon": swept(o["segment"], width), "normal": [0.0, 1.0, 0.0], "lambda_s": o["lambda_s"]}
        for o in SMALL_BAR["obstacles"]
    ]
    data["before"] = {"velocity": [0.0, -12500.0, 0.0]}
    # J's relative change stops the run at 1e-10: the stationary point is then reached to
    # about 1e-9 whatever path rounding takes (1e-6 stops paths that differ by rounding
    # 1e-6 apart in J)
    data["solver"] = {"q_path": [1.01], "tolerance": 1e-10, "max_iterations": 100, "starts": ["direct"], "moves": 0,
                      **solver}
    return data


# (rho, lambda_s): the block is 100 x 50 x 40, m = 2e5 rho, its bottom face A = 4000
RIGID_LIMIT = {
    "rebounds: λs A = 20 m": (1e-3, 1.0),
    "rebounds: λs A = 4 m": (1e-3, 0.2),
    "stops: λs A = 0.4 m": (1e-2, 0.2),
}


@pytest.mark.parametrize("rho, lambda_s", list(RIGID_LIMIT.values()), ids=list(RIGID_LIMIT))
def test_block_resting_on_its_face_rebounds_or_stops(rho, lambda_s):
    """λ = 0, q = 1, μ and w large: the block moves rigidly; it rebounds at
    ``V (λs A − m)/(λs A + m)`` when ``λs A > m`` and stops otherwise, and ``J`` is
    ``m/2 (u + V)² + λs A/2 (u − V)²`` of that rigid motion."""
    s = make(BLOCK_3D, material={"rho": rho}, obstacles=[{"polygon": FLOOR, "normal": [0, 1, 0], "lambda_s": lambda_s}])
    r = solve(s)
    check_invariants(r)
    m, A, V = rho * 100.0 * 50.0 * 40.0, 100.0 * 40.0, 1000.0
    u = V * max(0.0, (lambda_s * A - m) / (lambda_s * A + m))
    assert r.converged
    U = r.U_plus
    assert U.shape == (r.mesh.n_nodes, 3)
    np.testing.assert_allclose(U[:, 1], u, rtol=1e-9, atol=1e-6 * V)
    assert np.abs(U[:, [0, 2]]).max() <= 1e-6 * V
    assert np.all(r.beta_plus == 1.0)
    rounding = 2 * s.material.w * 2e5 * np.finfo(float).eps
    assert r.objective == pytest.approx(m / 2 * (u + V) ** 2 + lambda_s * A / 2 * (u - V) ** 2, rel=1e-9, abs=rounding)


def rigid_answer(problem):
    """Independent answer in the rigid limit: minimize ``J`` over rigid motions
    ``v + ω × (x − x_c)`` (6 unknowns, SLSQP) with ``U·N ≤ 0`` at the contact nodes."""
    X = problem.mesh.nodes
    d = X - X.mean(axis=0)
    n = len(X)
    basis = np.zeros((3 * n, 6))
    for k in range(3):
        basis[k::3, k] = 1.0
        e = np.zeros(3)
        e[k] = 1.0
        basis[:, 3 + k] = np.cross(e, d).ravel()  # e_k × (x − x_c)
    rho, M, Mc, Um = problem.material.rho, problem.mass, problem.contact_mass, problem.U_before
    C = problem.contact_operator @ basis

    def J(a):
        U = basis @ a
        return 0.5 * rho * (U - Um) @ (M @ (U - Um)) + 0.5 * (U + Um) @ (Mc @ (U + Um))

    res = minimize(J, np.zeros(6), method="SLSQP", constraints=[{"type": "ineq", "fun": lambda a: -(C @ a)}],
                   options={"ftol": 1e-15, "maxiter": 1000})
    assert res.success
    return basis @ res.x, res.fun


def test_oblique_rotating_impact_in_the_rigid_limit():
    """``U-`` a translation plus a rotation about a skew axis: the block leaves rigidly as
    the 6-unknown problem over rigid motions says, turning about all three axes."""
    s = make(BLOCK_3D, material={"rho": 1e-4, "mu": 1e5},
                 before={"velocity": [300.0, -1000.0, 200.0], "angular_velocity": [3.0, -2.0, 8.0]})
    r = solve(s)
    check_invariants(r)
    expected, J = rigid_answer(r.problem)
    np.testing.assert_allclose(r.U_plus, expected.reshape(-1, 3), atol=1e-3 * 1000.0)
    assert r.objective == pytest.approx(J, rel=1e-6)
    # the velocity before turns: ω × (x − x_c) at the far corner (100, 50, 40), x_c = (50, 25, 20)
    far = np.flatnonzero(np.all(np.isclose(r.mesh.nodes, [100.0, 50.0, 40.0]), axis=1))[0]
    np.testing.assert_allclose(r.U_before[far], np.array([300.0, -1000.0, 200.0]) + np.cross([3.0, -2.0, 8.0], [50.0, 25.0, 20.0]))
    # and the answer turns about more than one axis (a fit of the rigid motion)
    X = r.mesh.nodes - r.mesh.nodes.mean(axis=0)
    A = np.zeros((3 * len(X), 6))
    for k in range(3):
        A[k::3, k] = 1.0
        e = np.zeros(3)
        e[k] = 1.0
        A[:, 3 + k] = np.cross(e, X).ravel()
    omega = np.linalg.lstsq(A, r.U, rcond=None)[0][3:]
    assert np.count_nonzero(np.abs(omega) > 1e-2 * np.abs(omega).max()) >= 2


@pytest.mark.slow
def test_plane_strain_is_the_prism_of_the_2d_problem():
    """One layer of hexahedra with ``U_z = 0`` held on both end faces (``components = ["z"]``):
    the 3-D run is the 2-D run carried up the prism: ``J = depth × J_2d`` to 1e-8, the same
    ``U+`` in the plane (to 1e-5 of the speed) and ``β+`` (1e-4) on both faces, ``U_z = 0``."""
    depth = 50.0
    two = copy.deepcopy(SMALL_BAR)
    two["mesh"] = {"nx": 50, "ny": 2}
    two["solver"] = {"q_path": [2.0, 1.01], "tolerance": 1e-10, "max_iterations": 100, "starts": ["direct"], "moves": 0}
    r2 = solve(from_dict(two))
    three = bar_3d(nx=50, ny=2, nz=1, width=depth, q_path=[2.0, 1.01])
    three["clamped"] = [
        {"polygon": [[0.0, 0.0, z], [4000.0, 0.0, z], [4000.0, 200.0, z], [0.0, 200.0, z]], "components": ["z"]}
        for z in (0.0, depth)
    ]
    r3 = solve(from_dict(three))
    assert r2.beta_plus.min() == 0.0  # it breaks
    assert r3.objective == pytest.approx(depth * r2.objective, rel=1e-8)
    n2 = r2.mesh.n_nodes
    U3 = r3.U_plus
    V = 12500.0
    # J is flat to first order at the minimizer: reached to 1e-9, the fields differ by the
    # rounding of two paths (measured: U 2.5e-6 of the speed, β 3.2e-5)
    for layer in (0, 1):
        np.testing.assert_allclose(r3.mesh.nodes[layer * n2:(layer + 1) * n2, :2], r2.mesh.nodes)
        np.testing.assert_allclose(U3[layer * n2:(layer + 1) * n2, :2], r2.U_plus, atol=1e-5 * V)
        np.testing.assert_allclose(r3.beta_plus[layer * n2:(layer + 1) * n2], r2.beta_plus, atol=1e-4)
    assert np.abs(U3[:, 2]).max() <= 1e-8 * V


@pytest.fixture(scope="module")
def bar3d_solved():
    """The small bar with a 200 mm square section, 50 × 2 × 2 cells (the pads two cells long), one start."""
    return solve(from_dict(bar_3d()))


def mirrors(X):
    """Node maps of the mirror images of the bar's nodes about ``x = 2000`` and ``z = 100``."""
    key = {tuple(np.round(p, 6)): i for i, p in enumerate(X)}
    mx = np.array([key[(round(4000.0 - x, 6), round(y, 6), round(z, 6))] for x, y, z in X])
    mz = np.array([key[(round(x, 6), round(y, 6), round(200.0 - z, 6))] for x, y, z in X])
    return mx, mz


@pytest.mark.slow
def test_the_3d_bar_breaks_and_is_mirror_symmetric_across_its_width(bar3d_solved):
    """Symmetric about ``z = 100``: ``U_z`` odd and ``U_x, U_y`` even in z, ``β+`` even.

    (About ``x = 2000`` the problem is symmetric too, but its minimizer is not: the crack
    over the middle pad opens on one side of the middle node, and the mirror image is the
    other minimizer, with the same ``J``. So the mirror in x is checked on ``J`` only, in
    :func:`test_a_rotated_problem_gives_the_rotated_solution`.)"""
    r = bar3d_solved
    check_invariants(r)
    assert r.converged and r.beta_plus.min() == 0.0
    U, V = r.U_plus, 12500.0
    _, mz = mirrors(r.mesh.nodes)
    np.testing.assert_allclose(U[mz], U * np.array([1.0, 1.0, -1.0]), atol=1e-5 * V)
    np.testing.assert_allclose(r.beta_plus[mz], r.beta_plus, atol=1e-6)
    assert np.abs(U[:, 2]).max() > 1e-2 * V  # and the bar does move across its width


def rotation(axis, angle):
    """Rodrigues' rotation matrix."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.mark.slow
def test_a_rotated_problem_gives_the_rotated_solution(bar3d_solved):
    """Body, pads and ``U-`` turned by a rotation that moves every axis:

    * every term of ``J`` at the bar's solution turned is the term at the solution;
    * the first velocity step (a strictly convex program: one minimizer) gives the turned
      minimizer;
    * the whole run gives ``J`` of the bar, and ``U+``, ``β+`` of the bar turned or of its
      mirror image about ``x = 2000`` (the problem's two minimizers) — or, where rounding
      takes the one start's path to another stationary point, a state whose ``J`` turned
      back is the same in the bar's own frame (checked either way)."""
    # the rotation by 2π/3 about (1, 1, 1), x → y → z → x: exact in floating point. The
    # paths still differ by the order of sums, and rounding decides which stationary
    # point a non-convex path reaches (on some hosts, with AVX-512 in numpy, the turned
    # run ends 9.2e-5 higher in J): the prediction is the lower of several starts, as always.
    R = rotation([1.0, 1.0, 1.0], 2.0 * np.pi / 3.0).round(15)
    data = bar_3d()
    turn = lambda p: (R @ np.asarray(p, float)).tolist()  # noqa: E731
    data["obstacles"] = [
        {"polygon": [turn(v) for v in o["polygon"]], "normal": turn(o["normal"]), "lambda_s": o["lambda_s"]}
        for o in data["obstacles"]
    ]
    data["before"] = {"velocity": turn([0.0, -12500.0, 0.0])}
    s = from_dict(data)
    base = bar3d_solved
    mesh = HexMesh(base.mesh.nodes @ R.T, base.mesh.cells)
    p = discretize(s, mesh=mesh)
    turned = lambda U: (U.reshape(-1, 3) @ R.T).ravel()  # noqa: E731
    # J is invariant, term by term
    here, there = (objective_terms(base.problem, base.U_plus.ravel(), base.beta_plus),
                   objective_terms(p, turned(base.U_plus), base.beta_plus))
    assert here.keys() == there.keys()
    scale = abs(base.objective)
    for name in here:
        assert there[name] == pytest.approx(here[name], rel=1e-10, abs=1e-12 * scale), name
    # the first velocity step: one minimizer, turned
    q = s.solver.q_path[0]
    steps = [VelocityStep(problem, q, s.solver) for problem in (base.problem, p)]
    tangent = np.full(p.rule.n_points, s.solver.floor_start * steps[0].es)
    first = [step.solve(problem.beta_before, tangent).U for step, problem in zip(steps, (base.problem, p))]
    np.testing.assert_allclose(first[1], turned(first[0]), atol=1e-6 * 12500.0)
    assert np.abs(first[0]).max() > 1e-2 * 12500.0
    # the whole run
    best, _, _ = solve_problem(p, s.solver, starts=("direct",))
    assert best.converged
    back = (best.U.reshape(-1, 3) @ R).ravel()
    assert objective(base.problem, back, best.beta) == pytest.approx(best.objective, rel=1e-10)
    if best.objective == pytest.approx(base.objective, rel=1e-8):
        mx, _ = mirrors(base.mesh.nodes)
        candidates = [(base.U_plus, base.beta_plus), (base.U_plus[mx] * np.array([-1.0, 1.0, 1.0]), base.beta_plus[mx])]
        U = best.U.reshape(-1, 3)
        misfit = [max(np.abs(U - U0 @ R.T).max() / 12500.0, np.abs(best.beta - b0).max()) for U0, b0 in candidates]
        assert min(misfit) < 1e-5, misfit
    else:  # another stationary point, within the spread of the one-start minima
        assert best.objective == pytest.approx(base.objective, rel=1e-3)


@pytest.mark.slow
def test_a_second_collision_never_heals_the_damage(bar3d_solved):
    """The bar's ``β+`` as the damage before a second collision: ``β`` never rises, and
    what was broken stays broken."""
    first = bar3d_solved
    s = from_dict(bar_3d())
    again = solve(s, beta_before=first.beta_plus)
    check_invariants(again)
    assert np.all(again.beta_plus <= first.beta_plus + 1e-15)
    assert np.all(again.beta_plus[first.beta_plus == 0.0] == 0.0)
    assert build_mesh(s).n_nodes == first.mesh.n_nodes
