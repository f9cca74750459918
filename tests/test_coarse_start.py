"""The transfer of nodal fields between meshes (percussion.transfer) and the ``coarse``
start built on it: the problem on twice the element size first, its solution prolonged.

Mutations these tests catch (each made by hand, each failed a test): the shape functions'
corners swapped in the transfer (ξ ↔ η), one Newton iteration instead of twelve on the
distorted mesh, the clamp of outside points dropped, β not clipped to β- after the
prolongation, the coarse mesh not halved (nx // 2 → nx), the coarse start's clamped
degrees of freedom left moving.
"""

from dataclasses import replace

import numpy as np
import pytest

import percussion
from percussion.api import _coarse_problem
from percussion.discrete import discretize
from percussion.mesh import annulus, build_mesh, coarser, from_arrays, rectangle
from percussion.output.report import summary
from percussion.solver import solve_problem, start_state
from percussion.solver.starts import Coarse
from percussion.solver.continuation import initial_state, run_continuation
from percussion.transfer import interpolate, locate


def _distorted(nx=6, ny=4, seed=3):
    """A rectangle mesh with its interior nodes moved: no cell a parallelogram."""
    m = rectangle(6.0, 4.0, nx, ny)
    x = m.nodes.copy()
    inner = (x[:, 0] > 0) & (x[:, 0] < 6) & (x[:, 1] > 0) & (x[:, 1] < 4)
    x[inner] += np.random.default_rng(seed).uniform(-0.25, 0.25, size=(inner.sum(), 2))
    return from_arrays(x, m.cells)


def test_a_linear_field_is_transferred_exactly_on_distorted_and_curved_meshes():
    src = _distorted()
    pts = np.random.default_rng(0).uniform([0, 0], [6, 4], size=(500, 2))
    f = lambda p: np.column_stack([3 * p[:, 0] - 2 * p[:, 1] + 1, -p[:, 0] + 0.5 * p[:, 1]])
    assert np.abs(interpolate(src, f(src.nodes), pts) - f(pts)).max() <= 1e-12
    coarse, fine = annulus((0.0, 0.0), 100.0, 200.0, 20.0), annulus((0.0, 0.0), 100.0, 200.0, 10.0)
    g = 2 * coarse.nodes[:, 0] - coarse.nodes[:, 1]
    r = np.hypot(*fine.nodes.T)
    inside = (r > 105) & (r < 195)  # the boundary nodes of the finer ring lie off the coarser polygon
    assert np.abs(interpolate(coarse, g, fine.nodes[inside]) - (2 * fine.nodes[inside, 0] - fine.nodes[inside, 1])).max() <= 1e-10


def test_a_Q1_field_is_reproduced_at_its_own_nodes_and_bilinear_fields_on_rectangles():
    src = _distorted()
    u = np.random.default_rng(1).normal(size=(src.n_nodes, 2))
    assert np.abs(interpolate(src, u, src.nodes) - u).max() <= 1e-12
    c, f = rectangle(40.0, 10.0, 4, 2), rectangle(40.0, 10.0, 16, 8)
    xy = lambda p: p[:, 0] * p[:, 1] - 3 * p[:, 0] + 2 * p[:, 1]  # bilinear: Q1 on axis-aligned cells
    assert np.abs(interpolate(c, xy(c.nodes), f.nodes) - xy(f.nodes)).max() <= 1e-11


def test_a_point_outside_the_mesh_takes_the_value_at_the_nearest_boundary_point():
    src = rectangle(2.0, 1.0, 2, 1)
    u = src.nodes[:, 0] + 10 * src.nodes[:, 1]
    cell, xi = locate(src, np.array([[2.5, 0.5], [-1.0, 2.0]]))
    assert np.all(np.abs(xi) <= 1.0)
    v = interpolate(src, u, np.array([[2.5, 0.5], [-1.0, 2.0]]))
    assert v == pytest.approx([2.0 + 5.0, 0.0 + 10.0], abs=1e-12)
    with pytest.raises(ValueError, match="one row per node"):
        interpolate(src, np.zeros(3), np.zeros((1, 2)))


def test_coarser_halves_the_element_size():
    bar = percussion.load("falling-bar", [])
    assert (coarser(bar).mesh.nx, coarser(bar).mesh.ny) == (100, 5)
    odd = percussion.load("falling-bar", ["mesh.nx=3", "mesh.ny=1"])
    assert (coarser(odd).mesh.nx, coarser(odd).mesh.ny) == (1, 1)
    assert coarser(percussion.load("falling-bar", ["mesh.nx=1", "mesh.ny=1"])) is None
    ring = percussion.load("annular-disk", ["mesh.size=20"])
    assert coarser(ring).mesh.size == 40.0


CASE = ["before.velocity=[0.0, -6250.0]", "solver.moves=0"]


@pytest.fixture(scope="module")
def coarse_run():
    sc = percussion.load("falling-bar", CASE + ['solver.starts=["coarse"]'])
    return sc, percussion.solve(sc)


@pytest.mark.slow
def test_the_coarse_start_is_the_prolonged_coarse_solution_then_the_final_q(coarse_run):
    sc, r = coarse_run
    assert r.start == "coarse" and [s["name"] for s in r.starts] == ["coarse"]
    # the same composition by hand: the coarse problem by the coarse starts (direct), the
    # prolongation, then the outer iteration at the final q
    problem = r.problem
    cproblem, why = _coarse_problem(sc, problem)
    assert cproblem.mesh.n_cells == 500 and why == ""
    cbest, _, _ = solve_problem(cproblem, replace(sc.solver, starts=("direct",)), workers=1)
    U = interpolate(cproblem.mesh, cbest.U.reshape(-1, 2), problem.mesh.nodes).ravel()
    beta = np.clip(interpolate(cproblem.mesh, cbest.beta, problem.mesh.nodes), 0.0, problem.beta_before)
    st = replace(initial_state(problem, sc.solver), U=U, beta=beta, q_path=(sc.solver.q_path[-1],))
    by_hand = run_continuation(problem, sc.solver, st, name="coarse")
    assert np.array_equal(by_hand.U, r.U) and np.array_equal(by_hand.beta, r.beta)
    # at 6.25 m/s it ends below every start on the fine mesh (direct 1.54225e9, homotopy 1.54215e9)
    assert r.objective == pytest.approx(1.540391e9, rel=1e-5)
    assert r.converged and summary(r)["n_fragments"] == 3


def test_the_coarse_start_keeps_the_clamps_and_the_damage_bound_and_needs_a_coarser_mesh():
    sc = percussion.load(
        "falling-bar", ["mesh.nx=40", "mesh.ny=4", 'solver.starts=["coarse"]', "solver.moves=0",
                        "clamped=[{segment = [[0.0, 200.0], [300.0, 200.0]]}]"]
    )
    mesh = build_mesh(sc)
    x = mesh.nodes[:, 0]
    # the clamp ends at a node of this mesh in the middle of a coarse edge (300 mm); damaged
    # before between 1500 and 2500 mm, sound elsewhere: the coarse mesh (20 x 2)
    # sees the band's edges elsewhere, so its prolonged β+ exceeds β- next to them
    problem = discretize(sc, mesh=mesh, beta_before=np.where(np.abs(x - 2000.0) <= 500.0, 0.3, 1.0))
    cproblem, _ = _coarse_problem(sc, problem)
    state = start_state("coarse", initial_state(problem, sc.solver), sc.solver.q_path)
    assert state.from_coarse
    ready = Coarse.prepare(problem, sc.solver, state, cproblem)
    assert not ready.from_coarse and ready.elapsed_s > 0
    assert np.all(ready.beta <= problem.beta_before) and np.all(ready.beta >= 0.0)
    assert problem.clamped_dofs.size and np.all(ready.U[problem.clamped_dofs] == 0.0)
    assert np.abs(ready.U).max() > 0  # the rest moves
    # without a coarser problem (a mesh file has none) the start is left out, the others run
    problem = discretize(sc, mesh=build_mesh(sc))
    best, outs, fails = solve_problem(problem, replace(sc.solver, starts=("coarse", "direct")), coarse=None, workers=1)
    assert [o.name for o in outs] == ["direct"] and not fails


def test_a_scenario_on_a_mesh_file_has_no_coarser_mesh():
    bar = percussion.load("falling-bar", [])
    assert coarser(replace(bar, geometry=replace(bar.geometry, kind="mesh", file="bar.vtu"))) is None


def test_a_coarse_mesh_that_misses_an_obstacle_leaves_the_start_out_and_says_why():
    # 10 x 1 cells of 400 mm: the coarse mesh (5 x 1, 800 mm) has no node on the 160 mm end supports
    sc = percussion.load("falling-bar", ["mesh.nx=10", "mesh.ny=1", 'solver.starts=["coarse"]', "solver.moves=0"])
    problem = discretize(sc, mesh=build_mesh(sc))
    coarse, why = _coarse_problem(sc, problem)
    assert coarse is None and "does not fit the scenario" in why
    r = percussion.solve(sc)
    assert r.start == "direct"
    assert any(w.startswith("the coarse start is left out: the mesh of twice") and "direct start runs instead" in w
               for w in r.problem.warnings)
