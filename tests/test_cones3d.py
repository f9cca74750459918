"""The structured interior point on problems of the 3-D shapes: cones of size 7
(``1 + 6`` strain components), 8 Gauss points and 24 dofs per cell, 3×3 contact node
blocks.

A random cone program of those shapes (:func:`random_cone_qp`: the cells of a small
hexahedral box, random strain blocks, an SPD quadratic part assembled from random cell
blocks, cell and contact-node inequalities, clamped dofs) is solved by
:class:`ConeQPSolver` with both kernel sets and by Clarabel given the same program as a
general conic one (second-order cones, power cones for ``t^q``): same objective and
``x``. The second-order-cone algebra holds its identities for size 7 (and 4). On real
3-D problems: the velocity step of a box (:class:`VelocityStep`) against Clarabel, and a
prism of one layer solved end to end by the interior point, ``J`` = depth × the 2-D one.

Mutations checked (each made, the test seen failing, the code restored):
``assemble_general`` dropping the rank-one row's weight (``WBt[j, r0 + n_s] = 0``) →
``test_the_structured_solver_matches_clarabel[…-numba]`` (and
``test_kernels.py::test_cell_blocks_match_numpy[hex-…]``); ``NumpyKernels.matrix_values``
without the rank-one term → ``test_the_structured_solver_matches_clarabel[…-numpy]``;
the general ``_apply_w_inv`` with ``+ f w̄k`` → ``…matches_clarabel[…-numba]`` (and
``test_kernels.py::test_scaling_and_newton_pieces_match_numpy[7-general]``);
``ConeQPSolver._warm_point`` with ten times the shift on ``t`` →
``test_a_warm_start_from_the_duals``; ``NTScaling`` with ``γ = √(1 + s̄ᵀz̄)`` →
``test_nesterov_todd_scaling_identities``.
"""

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp

from percussion.mesh.hex import box
from percussion.scenario import InteriorPointSettings
from percussion.solver.cones import NTScaling, jdet, jordan, jordan_solve, max_step_soc
from percussion.solver.factorization import pardiso_available, resolve
from percussion.solver.interior_point import ConeQP, ConeQPSolver, IPMStatus

N_GAUSS, N_STRAIN, DIM = 8, 6, 3


def interior(rng, k, n, depth=(0.01, 2.0)):
    """``n`` random points strictly inside the second-order cone of size ``k``, as (k, n)."""
    v = rng.normal(size=(k - 1, n))
    t = np.linalg.norm(v, axis=0) * (1.0 + rng.uniform(*depth, size=n))
    return np.vstack([t, v])


def random_cone_qp(seed=0, divisions=(2, 2, 1), q=1.5, n_contact=4, clamp=True):
    """A :class:`ConeQP` of the 3-D shapes on the cells of a hexahedral box: random strain
    blocks ``E_local (m, 8, 6, 24)`` on the dofs ``3 node + comp``, ``P`` the sum of random
    SPD cell blocks (plus a small multiple of the identity), cell rows ``G_cell`` with
    ``h > 0`` (``x = 0`` strictly feasible), ``n_contact`` contact nodes with unit normals
    and ``h = 0``, the first node's dofs clamped. Returns ``(qp, a, b)``, costs of one
    step: ``a ≥ 0``, ``b > 0``."""
    rng = np.random.default_rng(seed)
    mesh = box((2.0, 2.0, 1.0), divisions)
    cells = mesh.cells
    m, n = cells.shape[0], DIM * mesh.n_nodes
    k = DIM * cells.shape[1]
    cell_dofs = (DIM * cells[:, :, None] + np.arange(DIM)).reshape(m, k)
    E_local = rng.normal(size=(m, N_GAUSS, N_STRAIN, k))
    ng = m * N_GAUSS
    rows = np.broadcast_to(N_STRAIN * np.arange(ng).reshape(m, N_GAUSS)[:, :, None, None]
                           + np.arange(N_STRAIN)[None, None, :, None], E_local.shape)
    cols = np.broadcast_to(cell_dofs[:, None, None, :], E_local.shape)
    E = sp.csr_matrix((E_local.ravel(), (rows.ravel(), cols.ravel())), shape=(N_STRAIN * ng, n))
    R = rng.normal(size=(m, k, k)) / k
    blocks = np.einsum("cij,ckj->cik", R, R)
    P = sp.csr_matrix((blocks.ravel(), (np.repeat(cell_dofs, k, axis=1).ravel(), np.tile(cell_dofs, (1, k)).ravel())),
                      shape=(n, n)) + 0.05 * sp.identity(n, format="csr")
    G_cell = rng.normal(size=(m, k))
    nodes = rng.choice(np.arange(1, mesh.n_nodes), size=n_contact, replace=False)
    normals = rng.normal(size=(n_contact, DIM))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    node_dofs = DIM * nodes[:, None] + np.arange(DIM)
    G = sp.vstack([
        sp.csr_matrix((G_cell.ravel(), (np.repeat(np.arange(m), k), cell_dofs.ravel())), shape=(m, n)),
        sp.csr_matrix((normals.ravel(), (np.repeat(np.arange(n_contact), DIM), node_dofs.ravel())), shape=(n_contact, n)),
    ], format="csr")
    clamped = np.zeros(n, dtype=bool)
    if clamp:
        clamped[:DIM] = True
    qp = ConeQP(
        P=P.tocsr(), c=rng.normal(size=n), E=E, f=rng.normal(size=(ng, N_STRAIN)) * 0.5, E_local=E_local,
        cell_dofs=cell_dofs, G=G, h=np.concatenate([rng.uniform(0.1, 1.0, m), np.zeros(n_contact)]), G_cell=G_cell,
        G_node=normals, node_dofs=node_dofs, clamped=clamped, q=q,
    )
    a, b = rng.uniform(0.0, 1.0, ng), rng.uniform(0.2, 1.0, ng)
    return qp, a, b


def clarabel_solution(qp, a, b):
    """The same program for Clarabel: variables ``(x_free, t, s)``,
    ``min ½xᵀPx + cᵀx + Σ a t + b s`` with ``(t, E x + f) ∈ K_soc(7)``,
    ``(s, 1, t) ∈ K_pow(1/q)`` (``s ≥ t^q``), ``G x + h ≥ 0``. Returns ``(objective, x)``."""
    free = ~qp.clamped
    nf, ng = int(free.sum()), qp.f.shape[0]
    ns = qp.f.shape[1]
    nv = nf + 2 * ng
    P = sp.block_diag([qp.P[free][:, free], sp.csc_matrix((2 * ng, 2 * ng))], format="csc")
    c = np.concatenate([qp.c[free], a, b])
    Gf, Ef = qp.G[:, free], qp.E[:, free]
    A_lin = sp.hstack([-Gf, sp.csr_matrix((Gf.shape[0], 2 * ng))])
    # second-order cones: rows (t_g, e_g) of point g, b − A v = (t, E x + f)
    k = 1 + ns
    t_rows = sp.csr_matrix((-np.ones(ng), (k * np.arange(ng), nf + np.arange(ng))), shape=(k * ng, nv))
    e_index = (k * np.arange(ng)[:, None] + 1 + np.arange(ns)).ravel()
    perm = sp.csr_matrix((np.ones(ns * ng), (e_index, np.arange(ns * ng))), shape=(k * ng, ns * ng))
    A_soc = t_rows + sp.hstack([-(perm @ Ef), sp.csr_matrix((k * ng, 2 * ng))])
    b_soc = np.zeros(k * ng)
    b_soc[e_index] = qp.f.ravel()
    # power cones (s, 1, t)
    pr = 3 * np.arange(ng)
    A_pow = sp.csr_matrix((-np.ones(2 * ng), (np.concatenate([pr, pr + 2]), np.concatenate([nf + ng + np.arange(ng), nf + np.arange(ng)]))),
                          shape=(3 * ng, nv))
    b_pow = np.zeros(3 * ng)
    b_pow[pr + 1] = 1.0
    A = sp.vstack([A_lin, A_soc, A_pow], format="csc")
    bb = np.concatenate([qp.h, b_soc, b_pow])
    cones = [clarabel.NonnegativeConeT(qp.h.size)] + [clarabel.SecondOrderConeT(k)] * ng + [clarabel.PowerConeT(1.0 / qp.q)] * ng
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    settings.max_threads = 1
    sol = clarabel.DefaultSolver(sp.triu(P, format="csc"), c, A, bb, cones, settings).solve()
    assert str(sol.status).endswith("Solved"), sol.status
    x = np.zeros(qp.P.shape[0])
    x[free] = np.asarray(sol.x)[:nf]
    return float(sol.obj_val), x


def objective(qp, x, a, b):
    """``½xᵀPx + cᵀx + Σ_g a t + b t^q`` at ``t = ||E x + f||``, evaluated independently."""
    t = np.linalg.norm((qp.E @ x).reshape(qp.f.shape) + qp.f, axis=1)
    return 0.5 * x @ (qp.P @ x) + qp.c @ x + float(np.sum(a * t + b * t**qp.q))


@pytest.mark.parametrize(
    "kernels, factorization, seed, q",
    [(k, "auto", seed, q) for k in ("numpy", "numba") for seed, q in ((0, 1.5), (1, 1.01), (2, 1.9))]
    + [("numba", "qdldl", 0, 1.5)],
)
def test_the_structured_solver_matches_clarabel(kernels, factorization, seed, q):
    """Cones of size 7, 8 points and 24 dofs per cell, 3×3 node blocks, clamps: the
    structured method and Clarabel reach the same objective (1e-8 relative) and ``x``
    (``auto``: PARDISO where MKL is installed, as at any size in 3-D; and qdldl)."""
    qp, a, b = random_cone_qp(seed, q=q)
    solver = ConeQPSolver(qp, InteriorPointSettings(kernels=kernels, factorization=factorization))
    assert solver.kernels.name == kernels and solver.cone == 7 and solver.n_gauss == 8 and solver.cell_size == 24
    assert solver.dim == 3 and solver.factorization == ("qdldl" if factorization == "qdldl" else resolve("auto", 1, 10**9, 3))
    assert solver.system.pos_node.shape == (4, 3, 3) and solver.system.pos_pair.shape == (qp.cell_dofs.shape[0], 300)
    res = solver.solve(a, b, np.zeros(qp.P.shape[0]))
    assert res.status is IPMStatus.SOLVED and res.iterations > 3
    assert res.z.shape == (qp.f.shape[0], 7)
    f_ref, x_ref = clarabel_solution(qp, a, b)
    f_ours = objective(qp, res.x, a, b)
    assert f_ours == pytest.approx(f_ref, rel=1e-8, abs=1e-9)
    assert res.objective == pytest.approx(f_ours, rel=1e-8, abs=1e-9)
    np.testing.assert_allclose(res.x, x_ref, atol=2e-5 * np.abs(x_ref).max())  # x to ~1e-5 at a merit of 1e-9
    assert np.all(res.x[qp.clamped] == 0.0)
    assert (qp.G @ res.x + qp.h).min() >= -1e-8  # the inequalities hold
    # some contact rows are active at the solution, so the node blocks matter
    assert np.any(res.y[-4:] > 1e-6 * np.abs(res.y).max())


def test_both_kernel_sets_take_the_same_path():
    """Cones of size 7: the Numba kernels and the numpy ones make the same iterations
    (their arithmetic agrees to rounding) and reach the same point."""
    qp, a, b = random_cone_qp(3)
    out = {name: ConeQPSolver(qp, InteriorPointSettings(kernels=name)).solve(a, b, np.zeros(qp.P.shape[0]))
           for name in ("numpy", "numba")}
    assert out["numba"].iterations == out["numpy"].iterations
    assert out["numba"].objective == pytest.approx(out["numpy"].objective, rel=1e-10)
    np.testing.assert_allclose(out["numba"].x, out["numpy"].x, atol=1e-8 * np.abs(out["numpy"].x).max())


@pytest.mark.parametrize("kernels", ["numpy", "numba"])
def test_a_warm_start_from_the_duals(kernels):
    """The duals ``(ng, 7)`` of one solve start the next one (costs changed a little,
    the shift sized from the change): the same solution as a cold start, in fewer
    iterations."""
    qp, a, b = random_cone_qp(4)
    solver = ConeQPSolver(qp, InteriorPointSettings(kernels=kernels))
    x0 = np.zeros(qp.P.shape[0])
    first = solver.solve(a, b, x0)
    a2 = a * (1.0 + 0.01 * np.random.default_rng(5).uniform(-1, 1, a.size))
    cold = solver.solve(a2, b, x0)
    warm = solver.solve(a2, b, first.x, warm=(first.z, first.y))
    assert warm.status is IPMStatus.SOLVED and warm.warm_shift is not None
    assert warm.iterations < cold.iterations
    assert warm.objective == pytest.approx(cold.objective, rel=1e-9)
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-5 * np.abs(cold.x).max())


@pytest.mark.parametrize("k", [4, 7])
def test_nesterov_todd_scaling_identities(k):
    """``W z = W⁻¹ s = λ``, ``W W⁻¹ = I``, ``W⁻² = (W⁻¹)²`` and ``W⁻²`` the SPD matrix
    ``η⁻²(2 v vᵀ − J)`` (``v = J w̄``); ``W`` maps the cone onto itself (``det`` scales
    by ``η²``)."""
    rng = np.random.default_rng(k)
    s, z = interior(rng, k, 50), interior(rng, k, 50)
    nt = NTScaling(s, z)
    lam = nt.apply(z)
    np.testing.assert_allclose(lam, nt.apply_inverse(s), rtol=1e-12, atol=1e-12)
    v = rng.normal(size=(k, 50))
    np.testing.assert_allclose(nt.apply(nt.apply_inverse(v)), v, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(nt.apply_inverse_square(v), nt.apply_inverse(nt.apply_inverse(v)), rtol=1e-11, atol=1e-11)
    J = np.diag([1.0] + [-1.0] * (k - 1))
    Hv = nt.apply_inverse_square(v)
    for g in range(5):
        Jw = J @ nt.w[:, g]
        H = (2 * np.outer(Jw, Jw) - J) / nt.eta[g] ** 2
        np.testing.assert_allclose(H @ v[:, g], Hv[:, g], rtol=1e-10, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(H) > 0)
    u = interior(rng, k, 50)
    np.testing.assert_allclose(jdet(nt.apply(u)), nt.eta**2 * jdet(u), rtol=1e-9)
    assert np.all(jdet(nt.w) == pytest.approx(1.0, rel=1e-12))  # w̄ has unit determinant


def test_jordan_product_of_size_7_by_hand_and_its_inverse():
    u = np.array([[3.0], [1.0], [-2.0], [0.5], [1.0], [0.0], [-1.0]])
    v = np.array([[2.0], [0.0], [1.0], [1.0], [-1.0], [2.0], [0.5]])
    # u∘v = (u·v, u0 v1 + v0 u1)
    by_hand = [6 + 0 - 2 + 0.5 - 1 + 0 - 0.5, 0 + 2, 3 - 4, 3 + 1, -3 + 2, 6 + 0, 1.5 - 2]
    np.testing.assert_allclose(jordan(u, v)[:, 0], by_hand)
    rng = np.random.default_rng(1)
    lam, r = interior(rng, 7, 20), rng.normal(size=(7, 20))
    np.testing.assert_allclose(jordan(lam, jordan_solve(lam, r)), r, rtol=1e-10, atol=1e-12)
    assert jdet(np.array([[13.0], [3.0], [4.0], [0.0], [12.0], [0.0], [0.0]]))[0] == 0.0  # 13² = 3² + 4² + 12²


def test_max_step_lands_on_the_boundary_of_a_7_cone():
    rng = np.random.default_rng(2)
    s, ds = interior(rng, 7, 200), rng.normal(size=(7, 200)) * 3
    for g in range(200):
        alpha = max_step_soc(s[:, g:g + 1], ds[:, g:g + 1])
        if np.isinf(alpha):
            p = s[:, g] + 1e3 * ds[:, g]
            assert p[0] >= np.linalg.norm(p[1:]) - 1e-9 * 1e3
            continue
        p = s[:, g] + alpha * ds[:, g]
        assert p[0] == pytest.approx(np.linalg.norm(p[1:]), abs=1e-9 * (1 + abs(p[0])))
        inside = s[:, g] + 0.999 * alpha * ds[:, g]
        assert inside[0] > np.linalg.norm(inside[1:])


@pytest.mark.skipif(not pardiso_available(), reason="MKL PARDISO not installed")
def test_auto_is_pardiso_at_any_size_in_3d():
    """In 3-D qdldl's fill-in makes it slower than PARDISO at every size (1.4× at 192
    unknowns): ``auto`` takes PARDISO whatever ``pardiso_min_unknowns``; 2-D keeps the
    threshold."""
    assert resolve("auto", 10, 10_000, 3) == "pardiso"
    assert resolve("auto", 10, 10_000, 2) == "qdldl" and resolve("auto", 10_000, 10_000, 2) == "pardiso"
    assert resolve("qdldl", 10, 10_000, 3) == "qdldl"
    qp = random_cone_qp(0)[0]
    assert ConeQPSolver(qp, InteriorPointSettings(pardiso_min_unknowns=10**9)).factorization == "pardiso"


# ------------------------------------------------------------------ 3-D velocity steps of the solver


def box_velocity_step():
    """The velocity step of the box of ``tests/test_hex.py`` (4 × 2 × 3 hexahedra, damage
    0.91, an obstacle face, a clamp of ``z``, a percussion face, a rigid motion before):
    ``(problem, step)``."""
    from test_hex import DIVISIONS, L3, box_scenario

    from hex_cases import discretize3d
    from percussion.solver.velocity import VelocityStep

    p = discretize3d(box_scenario(damage=0.91), box(L3, DIVISIONS))
    return p, VelocityStep(p, 1.01)


@pytest.fixture(scope="module")
def box_step():
    """:func:`box_velocity_step`, once for the module."""
    return box_velocity_step()


@pytest.mark.parametrize("kernels", ["numpy", "numba"])
def test_a_3d_velocity_step_matches_clarabel(box_step, kernels):
    """The velocity step of a 3-D problem, built by :class:`VelocityStep` (cones of 7,
    24×24 cell blocks, 3×3 contact nodes, a clamped component): the structured interior
    point and Clarabel reach the same objective and velocity, the constraints hold."""
    from dataclasses import replace as with_changes

    from conftest import drawn_damage_and_tangent
    from percussion.scenario import SolverSettings
    from percussion.solver.velocity import VelocityRoute, VelocityStep

    p, step = box_step
    step = VelocityStep(p, 1.01, with_changes(SolverSettings(), interior_point=InteriorPointSettings(kernels=kernels)))
    beta, tangent = drawn_damage_and_tangent(p, 1e-4)
    ours = step.solve_structured(beta, tangent)
    ref = step.solve_clarabel(beta, tangent)
    assert ours.route is VelocityRoute.INTERIOR_POINT and ours.ip_iterations > 0
    assert ours.duals[0].shape == (p.rule.n_points, 7) and ours.stress.shape == (p.rule.n_points, 6)
    a, b = step.point_costs(beta, tangent)
    qp = step.qp

    def f(U):
        return objective(qp, U / step.V, a, b)

    assert f(ours.U) == pytest.approx(f(ref.U), rel=1e-8, abs=1e-9)
    V = p.velocity_scale()
    np.testing.assert_allclose(ours.U, ref.U, atol=1e-4 * V)
    assert np.all(ours.U[p.clamped_dofs] == 0.0)
    assert (p.contact_operator @ ours.U).max(initial=0.0) <= 1e-8 * V
    assert (p.mean_divergence @ (ours.U + p.U_before)).min() >= -1e-8 * V / p.mesh.h
    assert ours.contact_reaction.sum() == pytest.approx(ref.contact_reaction.sum(), abs=1e-6 * p.material.rho * p.area * V)


def test_a_prism_collides_as_its_block_with_the_interior_point():
    """The whole solve with the structured interior point (the default velocity solver)
    on the prism of the conftest block, one layer of depth 20, and on the block itself:
    ``J3 = 20 J2`` and ``U3`` the 2-D ``U+`` carried up, to the solver's tolerance
    (``tests/test_hex.py`` checks the same with Clarabel's velocity steps)."""
    from conftest import BLOCK, make
    from hex_cases import discretize3d, prism_scenario
    from percussion.discrete import discretize
    from percussion.mesh import rectangle
    from percussion.mesh.prism import extrude_velocity, prism
    from percussion.solver import solve_problem

    sc2 = make({**BLOCK, "mesh": {"nx": 4, "ny": 2}})
    m2 = rectangle(100.0, 50.0, 4, 2)
    p2 = discretize(sc2, mesh=m2)
    p3 = discretize3d(prism_scenario(sc2, 20.0), prism(m2, 20.0, 1))
    best2, _, _ = solve_problem(p2, sc2.solver, workers=1)
    best3, _, _ = solve_problem(p3, sc2.solver, workers=1)
    assert best2.converged and best3.converged
    routes = {rec["velocity_route"] for rec in best3.history}
    assert routes == {"interior point"}
    assert best3.objective == pytest.approx(20.0 * best2.objective, rel=1e-9)  # 6e-15 measured
    np.testing.assert_allclose(best3.U, extrude_velocity(best2.U, 1), atol=1e-8 * p2.velocity_scale())
