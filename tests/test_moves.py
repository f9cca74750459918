"""Non-local moves (percussion.solver.moves): a deforming piece set in rigid motion, then
a local solve, kept only when J falls.

The case: the heavy bar at 9.375 m/s on the default 200 × 10 mesh, one start (direct),
where every start ends with two bending spans (J = 2.6552e9, five pieces) and the moves
reach J = 2.6311e9 (issue 11's target: at or below 2.641e9 for the full budget).

Mutations these tests catch (each made by hand, each failed a test): accepting a move
that raises J (``<`` → ``>`` in the acceptance), the rigid fit without its rotation
(``ω`` dropped in ``rigidified``), the clamped degrees of freedom left moving, the budget
not checked, the polish run again on a restart that had finished it.
"""

import shutil

import numpy as np
import pytest

import percussion
from percussion import solve
from percussion.discrete import discretize
from percussion.functional import objective
from percussion.mesh import build_mesh
from percussion.output.report import summary
from percussion.pieces import find_fragments
from percussion.scenario import ScenarioError
from percussion.solver import load_checkpoint
from percussion.solver.moves import MoveKind, rigidified

CASE = ["before.velocity=[0.0, -9375.0]", 'solver.starts=["direct"]']


def _load(*extra):
    return percussion.load("falling-bar", CASE + list(extra))


@pytest.fixture(scope="module")
def polished(tmp_path_factory):
    """The case with a budget of 3 local solves, a checkpoint, and the checkpoint as it
    stood while the moves ran (copied at the first move's first iteration)."""
    d = tmp_path_factory.mktemp("moves")
    ck, during = d / "checkpoint.npz", d / "during.npz"

    def grab(rec):
        if rec.get("move") == 0 and rec["iteration"] == 1 and not during.exists():
            shutil.copy(ck, during)

    result = solve(_load("solver.moves=3"), checkpoint=ck, progress=grab)
    return result, ck, during


@pytest.mark.slow
def test_a_move_lowers_J_and_ends_at_a_stationary_point(polished):
    r, _, _ = polished
    s = summary(r)
    m = s["moves"]
    assert m["from"] == "direct" and r.start == "direct+moves"
    assert 1 <= m["accepted"] <= m["tried"] <= 3
    start_J = next(x["objective"] for x in r.starts if x["name"] == "direct")
    assert m["objective_before"] == start_J
    # the case's direct start ends at 2.6552e9; the first move alone gains 0.38 %
    assert start_J == pytest.approx(2.65522e9, rel=1e-4)
    assert r.objective < start_J * (1 - 1e-3)
    assert r.objective == pytest.approx(m["objective_after"], rel=0, abs=0)
    # J recomputed from the fields, with the functional's own terms
    assert objective(r.problem, r.U, r.beta, r.q) == pytest.approx(r.objective, rel=1e-12)
    assert r.kkt["total"] <= r.scenario.solver.kkt_tolerance and r.converged
    # each accepted local solve lowered J below the point it started from
    kept = [x for x in m["local_solves"] if x["accepted"]]
    assert all(x["objective"] < x["objective_before"] for x in kept)
    assert all(x["kind"] in {k.value for k in MoveKind} for x in m["local_solves"])
    # the point the moves found is one of the distinct minima, the lowest
    assert s["minima"][0]["starts"] == ["direct+moves"] and s["minima"][0]["gap"] == 0.0
    assert s["minima"][1]["starts"] == ["direct"] and s["minima"][1]["gap"] > 1e-3
    # the moves cut two single cells out between the cracks: mesh-scale debris, reported as
    # such, and not a different piece count from the start's five
    assert s["n_fragments"] == 7 and s["n_debris"] == 2
    assert [f["n_cells"] for f in s["fragments"] if f["debris"]] == [1, 1]
    assert [m["n_pieces_without_debris"] for m in s["minima"]] == [5, 5]


@pytest.mark.slow
def test_the_budget_bounds_the_local_solves_and_a_rejected_move_changes_nothing():
    # from the floor 1e-10 the rigidified spans stick (J 7 % higher): rejected; the
    # budget of one local solve leaves the floor 1e-4 untried
    r = solve(_load("solver.moves=1", "solver.move_floors=[1e-10, 1e-4]"))
    m = summary(r)["moves"]
    assert m["tried"] == 1 and m["accepted"] == 0 and m["local_solves"][0]["floor"] == 1e-10
    assert m["local_solves"][0]["objective"] > m["objective_before"]
    assert r.start == "direct" and r.objective == m["objective_before"]


@pytest.mark.slow
def test_no_moves_when_the_budget_is_zero():
    r = solve(_load("solver.moves=0"))
    assert r.start == "direct" and summary(r)["moves"]["tried"] == 0
    assert r.objective == pytest.approx(2.65522e9, rel=1e-4)


@pytest.mark.slow
def test_restart_after_the_moves_and_during_them_is_exact(polished):
    full, ck, during = polished
    again = solve(_load("solver.moves=3"), restart=ck)  # finished: nothing runs again
    assert np.array_equal(again.U, full.U) and np.array_equal(again.beta, full.beta)
    assert again.history == full.history
    assert during.exists()
    saved = load_checkpoint(during)
    assert set(saved.finished) == {"direct"} and not saved.finished["direct"].get("moves")
    resumed = solve(_load("solver.moves=3"), restart=during)  # the moves run again, the same
    assert np.array_equal(resumed.U, full.U) and np.array_equal(resumed.beta, full.beta)
    assert resumed.objective == full.objective

    def made(r):
        return [{k: v for k, v in x.items() if k != "wall_time_s"} for x in summary(r)["moves"]["local_solves"]]

    assert made(resumed) == made(full)


def test_rigidified_is_a_rigid_motion_on_the_piece_and_keeps_the_clamps():
    sc = percussion.load("falling-bar", ["mesh.nx=20", "mesh.ny=4", "clamped=[{segment = [[0.0, 200.0], [200.0, 200.0]]}]"])
    p = discretize(sc, mesh=build_mesh(sc))
    rng = np.random.default_rng(7)
    x = p.mesh.nodes
    beta = np.ones(p.n_nodes)
    beta[(x[:, 0] > 1700) & (x[:, 0] < 2300)] = 0.0  # a broken band: two pieces
    U = rng.normal(size=2 * p.n_nodes) * 1000.0
    pieces, label = find_fragments(p.mesh, beta, U.reshape(-1, 2))
    assert len(pieces) == 2
    R = rigidified(p, U, pieces[1:])  # the right-hand piece only
    gauss_cell = np.repeat(np.arange(p.mesh.n_cells), 4)
    right = np.isin(gauss_cell, pieces[1].cells)
    E_R = np.linalg.norm((p.strain_rate @ R).reshape(-1, 3), axis=1)
    E_U = np.linalg.norm((p.strain_rate @ U).reshape(-1, 3), axis=1)
    assert E_R[right].max() <= 1e-9 * E_U.max()  # rigid there: no strain rate
    # its rigid motion is the least-squares fit: the same mean velocity over the piece
    fit, _ = find_fragments(p.mesh, beta, R.reshape(-1, 2))
    assert np.allclose(fit[1].velocity, pieces[1].velocity, rtol=1e-12, atol=1e-9)
    assert fit[1].angular_velocity == pytest.approx(pieces[1].angular_velocity, rel=1e-10)
    assert fit[1].residual <= 1e-12
    # the other piece is untouched, the clamped degrees of freedom stay at zero
    left_nodes = np.unique(p.mesh.cells[pieces[0].cells].ravel())
    right_nodes = np.unique(p.mesh.cells[pieces[1].cells].ravel())
    clamped_nodes = np.unique(p.clamped_dofs // 2)
    only_left = np.setdiff1d(np.setdiff1d(left_nodes, right_nodes), clamped_nodes)
    assert only_left.size > 0
    assert np.array_equal(R.reshape(-1, 2)[only_left], U.reshape(-1, 2)[only_left])
    assert p.clamped_dofs.size > 0 and np.all(R[p.clamped_dofs] == 0.0)


@pytest.mark.parametrize(
    "override, words",
    [
        ("solver.moves=-1", ["solver.moves", ">= 0"]),
        ("solver.move_floors=[1e-4, -1e-5]", ["solver.move_floors[1]", "> 0"]),
        ("solver.move_threshold=1.5", ["solver.move_threshold", "(0, 1)"]),
        ('solver.coarse_starts=["direct", "coarse"]', ["solver.coarse_starts[1]", "not allowed"]),
    ],
)
def test_bad_move_settings_are_refused_by_name(override, words):
    with pytest.raises(ScenarioError) as info:
        percussion.load("falling-bar", [override])
    assert all(w in str(info.value) for w in words)


@pytest.mark.slow
def test_the_result_line_says_which_pieces_are_debris(tmp_path, capsys):
    from percussion.cli import main

    sets = sum((["--set", c] for c in CASE + ["solver.moves=3"]), [])
    assert main(["run", "falling-bar", *sets, "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert "7 piece(s) (2 of them mesh-scale debris)" in capsys.readouterr().out


@pytest.mark.slow
def test_local_solves_run_in_parallel_batches_make_the_moves_of_one_at_a_time():
    """The polish runs the local solves of a round in batches (worker processes, one per
    core); the first of a batch that lowers J is accepted and the rest are dropped, so the
    moves made, their records and the end are those of one local solve at a time."""
    from percussion.solver.pool import local_solves_in_processes
    from percussion.solver.continuation import initial_state, run_continuation
    from percussion.solver.moves import polish

    sc = _load("solver.moves=3")
    p = discretize(sc, mesh=build_mesh(sc))
    start = run_continuation(p, sc.solver, replace_q(initial_state(p, sc.solver), sc.solver), name="direct")
    one, rec_one = polish(p, sc.solver, start)
    two, rec_two = polish(p, sc.solver, start, local_solves=local_solves_in_processes(p, sc.solver, None), batch=2)

    def made(records):
        return [{k: v for k, v in r.to_dict().items() if k != "wall_time_s"} for r in records]

    assert len(rec_one) == 3 and any(r.accepted for r in rec_one)  # a round with a move kept
    assert made(rec_two) == made(rec_one)
    assert np.array_equal(two.U, one.U) and np.array_equal(two.beta, one.beta)
    assert two.objective == one.objective < start.objective and two.name == one.name == "direct+moves"


def replace_q(state, settings):
    from dataclasses import replace

    return replace(state, q_path=(settings.q_path[-1],))


def _symmetric_two_spans():
    """The bar of 40 × 4 cells broken at mid-span (β = 0 on the middle column of nodes), each
    half bending (``Uy = −V (1 + ½ cos(2π x / L))``, symmetric about the middle): two
    deforming pieces, each the mirror image of the other."""
    from percussion.solver.continuation import SolveOutput

    problem = discretize(percussion.load("falling-bar", ["mesh.nx=40", "mesh.ny=4"]))
    x = problem.mesh.nodes[:, 0]
    lo, hi = problem.mesh.bounding_box
    L, V = hi[0] - lo[0], 1.0e4
    U = np.zeros((problem.mesh.n_nodes, 2))
    U[:, 1] = -V * (1.0 + 0.5 * np.cos(2 * np.pi * (x - lo[0]) / L))
    beta = problem.beta_before.copy()
    beta[np.abs(x - 0.5 * (lo[0] + hi[0])) < 0.6 * L / 40] = 0.0
    n_pts = problem.rule.n_points
    start = SolveOutput("direct", U.ravel(), beta, 1.01, np.zeros((n_pts, 3)), np.zeros(problem.mesh.n_cells),
                        np.zeros(problem.contact_nodes.size), 1.0e9, {"total": 0.0}, True, 1, 1, 0.0, [])
    return problem, start


def _fake_local_solves(start, change):
    """Local solves that end at ``J = start J (1 + change(job))`` without solving; the jobs
    are kept in ``calls``."""
    from dataclasses import replace

    calls = []

    def run(jobs, first):
        out = []
        for name, state in jobs:
            calls.append(state)
            out.append(replace(start, objective=start.objective * (1.0 + change(len(calls) - 1, state))))
        return out

    return run, calls


def test_the_mirror_of_the_falling_bar_is_found_and_an_asymmetric_problem_has_none():
    from percussion.solver.moves import mirror_of

    problem, _ = _symmetric_two_spans()
    mirror = mirror_of(problem)
    assert mirror is not None and mirror.axis == 0
    assert np.array_equal(mirror.nodes[mirror.nodes], np.arange(problem.mesh.n_nodes))  # an involution
    x = problem.mesh.nodes[:, 0]
    assert np.allclose(x[mirror.nodes], x.min() + x.max() - x)
    spinning = discretize(percussion.load("falling-bar", ["mesh.nx=40", "mesh.ny=4", "before.angular_velocity=0.5"]))
    assert mirror_of(spinning) is None


@pytest.mark.parametrize("mirror_on", [True, False])
def test_a_clearly_rejected_moves_mirror_image_is_recorded_not_solved(mirror_on):
    from dataclasses import replace as rep

    from percussion.scenario.settings import SolverSettings
    from percussion.solver.moves import polish

    problem, start = _symmetric_two_spans()
    settings = rep(SolverSettings(), move_mirror=mirror_on)
    pieces, _ = find_fragments(problem.mesh, start.beta, start.U.reshape(-1, 2), settings.move_threshold)
    assert len(pieces) == 2 and all(p.residual > settings.move_residual for p in pieces)
    run, calls = _fake_local_solves(start, lambda i, state: 1e-4)  # every move raises J
    best, records = polish(problem, settings, start, local_solves=run, batch=2)
    assert best is None
    # all pieces at once, then each piece alone, each from both floors: 6 moves recorded
    assert [(r.kind, r.pieces, r.floor) for r in records] == [
        (MoveKind.RIGIDIFY_ALL, (0, 1), 1e-4), (MoveKind.RIGIDIFY_ALL, (0, 1), 1e-5),
        (MoveKind.RIGIDIFY, (0,), 1e-4), (MoveKind.RIGIDIFY, (0,), 1e-5),
        (MoveKind.RIGIDIFY, (1,), 1e-4), (MoveKind.RIGIDIFY, (1,), 1e-5)]
    assert all(not r.accepted and r.objective == pytest.approx(1.0001e9) for r in records)
    # the mirror images of piece 0's moves are not solved: 4 local solves instead of 6
    assert len(calls) == (4 if mirror_on else 6)
    assert ("mirror image of local solve 2" in records[4].note) == mirror_on


def test_a_mirror_image_is_solved_when_its_twin_nearly_passed_or_the_point_is_asymmetric():
    from percussion.scenario.settings import SolverSettings
    from percussion.solver.moves import polish

    problem, start = _symmetric_two_spans()
    settings = SolverSettings()
    # piece 0 alone from the first floor lowers J by 0.8 of the tolerance: not clearly rejected
    run, calls = _fake_local_solves(start, lambda i, state: -0.8e-5 if i == 2 else 1e-4)
    _, records = polish(problem, settings, start, local_solves=run, batch=1)
    assert len(records) == 6 and len(calls) == 5  # only the mirror of the move from 1e-5 is skipped
    assert records[4].note == "" and "mirror image of local solve 3" in records[5].note
    # the best point a little asymmetric (β off by 0.05 at one node): every move is solved
    lopsided = start.beta.copy()
    lopsided[np.argmax(problem.mesh.nodes[:, 0])] -= 0.05
    from dataclasses import replace

    run, calls = _fake_local_solves(start, lambda i, state: 1e-4)
    _, records = polish(problem, settings, replace(start, beta=lopsided), local_solves=run, batch=1)
    assert len(calls) == len(records) == 6
