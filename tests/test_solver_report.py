"""How the solver says how it got there, and where it restarts from.

* A run whose velocity steps fell back to Clarabel says so in ``summary.json`` and on the
  terminal, and counts the failed interior-point attempts' factorizations.
* The iteration counts include every factorization: a stalled interior point's count is
  its number of Newton systems, not the index of its best iterate.
* Restart with changed parameters takes the saved state of lowest ``J`` *for the new
  problem at its final q*, and the run's own ``floor_min``.
* Every tolerance and name list is defined once.

Mutations checked (each made in the code, the test seen failing, the code restored):
``degraded`` ignoring the fallback route (``StartReport.degraded`` without
``CLARABEL_FALLBACK``) → ``test_a_run_that_fell_back_says_so``; the CLI not printing the
degraded warning → same test; ``VelocityStep.solve`` dropping ``sol.ip_iterations =
exc.iterations`` → same test; ``ConeQPSolver.solve`` returning the best iterate's index on
a stall → ``test_a_stalled_interior_point_counts_every_factorization``; ``restart.continue_from``
choosing by the saved ``objective_previous`` (the old code) →
``test_restart_with_changed_parameters_takes_the_lowest_state_of_the_new_problem``;
``restart.continue_from`` using ``SolverSettings.floor_min`` instead of the run's → same test;
``minima`` not merging equal points, or its gap measured from the worst point →
``test_the_distinct_minima_are_listed...``; ``ambiguity`` comparing ``>=`` the gap →
same test; the floor not reset after the convex stage, or held in every start →
``test_the_new_starts_run_and_are_reported``; the interior point raising at its
iteration limit whatever its best iterate → ``test_an_interior_point_out_of_iterations...``.
"""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from conftest import SMALL_BAR, make
from percussion.cli import main
from percussion.discrete import discretize
from percussion.functional import objective
from percussion.scenario import SolverSettings
from percussion.solver import Checkpoint
from percussion.solver.restart import continue_from
from percussion.solver import velocity as velocity_module
from percussion.solver.checkpoint import SolverState
from percussion.solver.interior_point import ConeQPSolver, IPMFailure, IPMStatus
from percussion.scenario.settings import InteriorPointSettings
from percussion.solver.velocity import VelocityRoute, VelocityStep
from percussion.functional import strain_rate_norm

SRC = Path(__file__).resolve().parents[1] / "src" / "percussion"


def small_bar_toml(tmp_path: Path) -> Path:
    """The small bar on 20 × 2 elements, one start, as a scenario file for the CLI."""
    path = tmp_path / "bar.toml"
    path.write_text(
        "\n".join(
            [
                'name = "bar"',
                "[geometry]",
                'kind = "rectangle"',
                "length = 4000.0",
                "height = 200.0",
                "[mesh]",
                "nx = 20",
                "ny = 2",
                "[material]",
                *(f"{k} = {v}" for k, v in SMALL_BAR["material"].items()),
                *(
                    f"[[obstacles]]\nsegment = {o['segment']}\nnormal = {o['normal']}\nlambda_s = {o['lambda_s']}"
                    for o in SMALL_BAR["obstacles"]
                ),
                "[before]",
                "velocity = [0.0, -12500.0]",
                "[solver]",
                "q_path = [2.0, 1.2, 1.01]",
                'starts = ["direct"]',
                "",
            ]
        )
    )
    return path


@pytest.mark.slow
def test_a_run_that_fell_back_says_so(monkeypatch, tmp_path, capsys):
    """Every interior-point step fails after 3 factorizations: each step goes to Clarabel,
    the summary and the terminal say so, and the iteration count keeps the failed ones."""

    def fail(self, *args, **kwargs):
        raise IPMFailure("forced", iterations=3)

    monkeypatch.setattr(velocity_module.VelocityStep, "solve_structured", fail)
    out = tmp_path / "out"
    code = main(["run", str(small_bar_toml(tmp_path)), "--out", str(out), "--quiet"])
    captured = capsys.readouterr()
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    (start,) = summary["starts"]
    report = start["report"]
    n = report["velocity_steps"]
    assert n == start["iterations"] > 0
    assert report["routes"] == {"interior point": 0, "interior point, refined": 0, "clarabel": 0, "clarabel fallback": n, "clarabel redo": 0}
    # both attempts, without and with iterative refinement, failed after 3 factorizations
    assert report["degraded"] and report["ip_iterations"] == 6 * n
    assert start["conic_iterations"] == report["ip_iterations"] + report["clarabel_iterations"]
    assert summary["degraded"]["direct"].startswith(f"{n} of {n} velocity steps fell back to Clarabel")
    assert f"start 'direct' took degraded steps: {n} of {n} velocity steps fell back to Clarabel" in captured.err
    assert "DEGRADED steps in 1 start(s)" in captured.out


@pytest.mark.slow
def test_a_healthy_run_is_not_flagged(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(small_bar_toml(tmp_path)), "--out", str(out), "--quiet"]) == 0
    captured = capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    report = summary["starts"][0]["report"]
    assert summary["degraded"] == {} and not report["degraded"]
    assert report["routes"]["interior point"] == report["velocity_steps"]
    assert "DEGRADED" not in captured.out and "degraded" not in captured.err
    # the almost-solved steps are counted and shown, not hidden
    assert summary["almost_solved_steps"] == report["almost_solved"]
    if report["almost_solved"]:
        assert f"({report['almost_solved']} of {report['velocity_steps']} velocity steps almost solved)" in captured.out


def test_a_stalled_interior_point_counts_every_factorization():
    """Asked for 1e-16, the method stalls at the limit of the arithmetic and returns its best
    iterate: the count is the number of systems factored, larger than the best's index."""
    p = discretize(make(SMALL_BAR))
    step = VelocityStep(p, 1.01)
    tangent = np.maximum(strain_rate_norm(p, p.U_before), 1e-10 * p.velocity_scale() / p.mesh.h)
    a, b = step.point_costs(p.beta_before, tangent)
    solver = ConeQPSolver(step.qp, InteriorPointSettings(max_iterations=60))
    counted = []
    original = solver.system.factorize

    def factorize(*args):
        counted.append(1)
        return original(*args)

    solver.system.factorize = factorize
    res = solver.solve(a, b, p.U_before / step.V, tol=1e-16)
    assert res.status is IPMStatus.ALMOST_SOLVED
    assert res.iterations == len(counted)
    assert max(res.primal_residual, res.dual_residual, res.gap) <= 1e-6


def test_restart_with_changed_parameters_takes_the_lowest_state_of_the_new_problem():
    """A running start saved at q = 2 with a low J *at q = 2*, a finished one at q = 1.01: the
    new run must compare both with the new problem's J at its final q."""
    scenario = make(SMALL_BAR, mesh={"nx": 10, "ny": 2}, material={"w": 500.0})
    problem = discretize(scenario)
    settings = SolverSettings(q_path=(2.0, 1.2, 1.01), floor_min=1e-8)
    V = problem.velocity_scale()
    rebound = -problem.U_before  # a rigid rebound
    stopped = np.zeros_like(problem.U_before)  # stopped dead
    beta = problem.beta_before.copy()
    J = {name: objective(problem, U, beta, 1.01) for name, U in (("rebound", rebound), ("stopped", stopped))}
    low, high = ("rebound", "stopped") if J["rebound"] < J["stopped"] else ("stopped", "rebound")
    U_of = {"rebound": rebound, "stopped": stopped}
    # the state that is worse for the new problem carries a saved J far below the other's
    running = SolverState(U=U_of[high], beta=beta, q_path=(2.0, 1.2, 1.01), stage=0, floor=1e-4,
                          objective_previous=-1e30)
    finished = {"U": U_of[low], "beta": beta, "q": 1.01, "objective": 1e30}
    state = continue_from(Checkpoint({"continuation": running}, {"direct": finished}), problem, settings)
    np.testing.assert_array_equal(state.U, U_of[low])
    assert state.q_path == (1.01,) and state.floor == 1e-8  # the run's floor_min
    # the other way round, the running state is taken, with its q and floor
    running = SolverState(U=U_of[low], beta=beta, q_path=(2.0, 1.2, 1.01), stage=1, floor=1e-4, objective_previous=1e30)
    finished = {"U": U_of[high], "beta": beta, "q": 1.01, "objective": -1e30}
    state = continue_from(Checkpoint({"continuation": running}, {"direct": finished}), problem, settings)
    np.testing.assert_array_equal(state.U, U_of[low])
    assert state.q_path == (1.01,) and state.floor == 1e-4
    assert abs(J["rebound"] - J["stopped"]) > 1e-3 * V  # the two states are far apart


def _definitions(pattern: str) -> list[str]:
    """``file:line`` of every line of the package's source matching ``pattern``."""
    rx = re.compile(pattern)
    return [
        f"{path.relative_to(SRC)}:{i}"
        for path in sorted(SRC.rglob("*.py"))
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if rx.search(line)
    ]


@pytest.mark.parametrize(
    "pattern, count",
    [
        (r"^STARTS = ", 1),
        (r"^VELOCITY_SOLVERS = ", 1),
        (r"^\s+kkt_tolerance: float = ", 1),
        (r"^\s+kkt_rigid: float = ", 1),
        (r"^\s+floor_min: float = ", 1),
        (r"^\s+tolerance: float = 1e-9", 2),  # the interior point's and Clarabel's
        (r"^\s+rough_tolerance: float = ", 1),
        (r"^\s+almost_tolerance: float = ", 1),
        (r"^\s+jump: float = ", 1),
        (r"^_(RIGID|ALMOST|BALANCE|SIGMA_MIN|REFINE) = |^(ROUGH_TOLERANCE|JUMP|RETRIES|METHODS) = ", 0),
    ],
)
def test_each_tolerance_and_name_list_is_defined_once(pattern, count):
    hits = _definitions(pattern)
    assert len(hits) == count, hits


def test_the_solver_table_maps_onto_the_settings_with_one_set_of_defaults(tmp_path):
    """Every [solver] key, nested layers included, reaches the settings object the solver
    runs with; a key not given takes the settings class's default; to_toml writes the
    nested tables and reads them back; a bad nested value is refused by its full path."""
    from percussion.scenario import ClarabelSettings, DamageSettings, InteriorPointSettings, ScenarioError, load, to_toml

    s = make(
        SMALL_BAR,
        solver={
            "floor_min": 1e-8,
            "jump": 0.01,
            "interior_point": {"tolerance": 1e-8, "max_iterations": 40},
            "clarabel": {"max_iterations": 200},
            "damage": {"stationarity": 1e-10},
        },
    )
    assert isinstance(s.solver, SolverSettings)
    assert s.solver.floor_min == 1e-8 and s.solver.jump == 0.01
    assert s.solver.interior_point == InteriorPointSettings(tolerance=1e-8, max_iterations=40)
    assert s.solver.clarabel == ClarabelSettings(max_iterations=200)
    assert s.solver.damage == DamageSettings(stationarity=1e-10)
    assert s.solver.floor_start == SolverSettings().floor_start and s.solver.kkt_tolerance == SolverSettings().kkt_tolerance
    path = tmp_path / "s.toml"
    path.write_text(to_toml(s))
    assert load(path).solver == s.solver
    assert load(path, ["solver.interior_point.max_iterations=25"]).solver.interior_point.max_iterations == 25
    with pytest.raises(ScenarioError, match=r"solver\.interior_point\.step_fraction = 1\.5 is out of range"):
        make(SMALL_BAR, solver={"interior_point": {"step_fraction": 1.5}})
    with pytest.raises(ScenarioError, match=r"unknown key solver\.damage\.tolerance"):
        make(SMALL_BAR, solver={"damage": {"tolerance": 1e-9}})
    with pytest.raises(ScenarioError, match=r"solver\.floor_min = 0\.1 is above solver\.floor_start"):
        make(SMALL_BAR, solver={"floor_min": 0.1})


def test_a_nested_setting_changes_what_the_solver_does():
    """interior_point.max_iterations = 2 makes every interior-point step fail: each one
    falls back to Clarabel after its two factorizations and two more with refinement."""
    s = make(SMALL_BAR, mesh={"nx": 10, "ny": 2}, solver={"starts": ["direct"], "interior_point": {"max_iterations": 2}})
    from percussion import solve

    r = solve(s)
    assert all(rec["velocity_route"] == VelocityRoute.CLARABEL_FALLBACK and rec["ip_iterations"] == 4 for rec in r.history)


def test_the_distinct_minima_are_listed_and_a_close_rival_with_other_pieces_is_flagged():
    """The summary lists every start's end point once, lowest J first, with its gap and its
    pieces; a state found by two starts is one point; a rival within 0.5 % of the best J with
    another piece count makes the prediction uncertain, one farther away does not."""
    from percussion import solve
    from percussion.output.report import AMBIGUITY_GAP, ambiguity, minima

    r = solve(make(SMALL_BAR, mesh={"nx": 20, "ny": 2}, solver={"starts": ["direct"]}))
    p = r.problem
    rebound = -p.U_before  # the whole bar rebounding rigidly, unbroken: one piece
    states = dict(r.start_states)
    states["copy"] = (r.U.copy(), r.beta.copy())
    states["rigid"] = (rebound, p.beta_before.copy())
    r.start_states = states
    points = minima(r)
    assert [pt["starts"] for pt in points] == [["direct", "copy"], ["rigid"]]
    J_rigid = objective(p, rebound, p.beta_before, 1.01)
    assert points[1]["objective"] == pytest.approx(J_rigid, rel=1e-12)
    assert points[1]["gap"] == pytest.approx((J_rigid - r.objective) / r.objective, rel=1e-12)
    assert points[1]["n_fragments"] == 1 and points[1]["fragments"][0]["motion"] == "rebounds"
    assert points[0]["gap"] == 0.0 and points[0]["objective"] == r.objective
    # the rule, on hand-made points
    near = {"starts": ["b"], "gap": 0.9 * AMBIGUITY_GAP, "n_fragments": 3, "n_pieces_without_debris": 3}
    far = {"starts": ["c"], "gap": 1.1 * AMBIGUITY_GAP, "n_fragments": 3, "n_pieces_without_debris": 3}
    best = {"starts": ["a"], "gap": 0.0, "n_fragments": 5, "n_pieces_without_debris": 5}
    assert "start 'b'" in ambiguity([best, near]) and "3 piece(s) instead of 5" in ambiguity([best, near])
    assert ambiguity([best, far]) == "" and ambiguity([best, dict(near, n_fragments=5, n_pieces_without_debris=5)]) == ""
    # two more one-cell pieces cut out between cracks are no other prediction
    debris_only = dict(near, n_fragments=7, n_pieces_without_debris=5)
    assert ambiguity([best, debris_only]) == ""


def test_the_new_starts_run_and_are_reported(tmp_path):
    """'convex' solves λ = 0 first (its first stage's records say q = 1 and their J has no
    concave term), then the full problem with the floor started again; 'homotopy' holds the
    floor until J settles. Both end at stationary points of the full problem."""
    from percussion import solve

    r = solve(make(SMALL_BAR, mesh={"nx": 20, "ny": 2}, solver={"starts": ["convex", "homotopy"]}))
    by = {s["name"]: s for s in r.starts}
    assert set(by) == {"convex", "homotopy"} and all(s["converged"] for s in by.values())
    convex = [h for h in r.history if h["start"] == "convex"]
    first, full = [h for h in convex if h["stage"] == 0], [h for h in convex if h["stage"] == 1]
    assert first and full and all(h["q"] == 1.0 for h in first) and all(h["q"] == 1.01 for h in full)
    assert full[0]["floor"] == SolverSettings().floor_start  # the floor starts again
    homotopy = [h for h in r.history if h["start"] == "homotopy"]
    floors = [h["floor"] for h in homotopy]
    assert any(a == b for a, b in zip(floors, floors[1:]))  # held at some level
    assert floors == sorted(floors, reverse=True)
    for name in ("convex", "homotopy"):
        U, beta = r.start_states[name]
        assert by[name]["objective"] == pytest.approx(objective(r.problem, U, beta, 1.01), rel=1e-12)


def test_a_builtin_follows_a_changed_material_q():
    """The built-ins leave q_path to its default, so --set material.q=... alone is enough:
    the path ends at the new q (it used to be refused, the file's path ending at 1.01)."""
    from percussion.scenario import load

    assert load("falling-bar", ["material.q=1.05"]).solver.q_path == (2.0, 1.5, 1.2, 1.1, 1.05)
    assert load("slab-impact", ["material.q=1.3"]).solver.q_path == (2.0, 1.5, 1.3)
    assert load("annular-disk").solver.q_path == (2.0, 1.5, 1.2, 1.1, 1.05, 1.01)


def test_an_interior_point_out_of_iterations_returns_a_good_best_iterate():
    """Stall detection off (a window longer than the run) and an unreachable tolerance: the
    method runs out of iterations; its best iterate is below almost_tolerance, so it is
    returned as almost solved (it used to fail and go to Clarabel); with a limit too short
    to get there, it still fails."""
    p = discretize(make(SMALL_BAR))
    step = VelocityStep(p, 1.01)
    tangent = np.maximum(strain_rate_norm(p, p.U_before), 1e-10 * p.velocity_scale() / p.mesh.h)
    a, b = step.point_costs(p.beta_before, tangent)
    long = ConeQPSolver(step.qp, InteriorPointSettings(max_iterations=60, stall_window=1000))
    res = long.solve(a, b, p.U_before / step.V, tol=1e-16)
    assert res.status is IPMStatus.ALMOST_SOLVED and res.iterations == 60
    assert max(res.primal_residual, res.dual_residual, res.gap) <= 1e-6
    short = ConeQPSolver(step.qp, InteriorPointSettings(max_iterations=3, stall_window=1000))
    with pytest.raises(IPMFailure, match="no convergence in 3 iterations"):
        short.solve(a, b, p.U_before / step.V, tol=1e-16)
