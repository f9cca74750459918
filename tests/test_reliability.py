"""Failure modes, made explicit: what a run does when it does not converge, when the
solver breaks down, when it is killed, and on extreme but valid input.

Exit codes (percussion.cli): 0 converged, 2 bad input (test_bad_input.py), 3 solved but
not converged (results written, ``"converged": false``), 4 solver failure (nothing
written but the checkpoint of the last good iteration).

test_named_small_scenarios_converge and test_extreme_but_valid_input_solves_or_fails_clearly
name the cases that must converge; checked against mutations in ``src/`` (a scratch
copy, seen to fail, undone): ``kkt_residual`` without the internal force (every named
case, every extreme case but "light and slow"); a warm-started velocity step solved to
1e-3 only; contact reactions × 2; contact normals zeroed. The old form of the extreme
test, which accepted any not-converged end with a reason, let these through.
test_the_start_workers_die_with_a_killed_parent fails when the workers do not ask for
``PR_SET_PDEATHSIG`` (the ``prctl`` call replaced by ``pass``: the coarse start's worker
outlived its parent).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import meshio
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from conftest import BLOCK, SMALL_BAR, check_invariants, make
from percussion import load, solve
from percussion.cli import main
from percussion.discrete import discretize
from percussion.output.report import summary
from percussion.scenario import to_toml
from percussion.solver import SolverFailure, load_checkpoint
from percussion.solver import velocity as velocity_module
from percussion.solver.damage import DamageStatus, DamageStep

# The 4000 x 200 mm bar on three supports, 20 x 2 cells, at 50 m/s: it breaks in 4
# pieces in about 0.3 s (two starts).
FRACTURE = make(SMALL_BAR, mesh={"nx": 20, "ny": 2}, before={"velocity": [0.0, -50000.0]})
# 40 x 4 cells with a weak cohesion: 4 pieces, ~56 outer iterations (so as many
# checkpoint writes), about 2 s of solving: long enough for a kill to land mid-run.
# a run that lasts a few seconds (3.4 s with the default starts on an idle 2-core machine):
# long enough that a signal sent after its first checkpoint lands while it solves, even
# when the machine is loaded (at 40 x 4 cells it took 1.1 s, and a loaded CI run once
# finished before the test's SIGINT)
LONG = make(SMALL_BAR, material={"w": 200.0}, mesh={"nx": 120, "ny": 12})

def write_toml(folder: Path, scenario, name: str = "scenario.toml") -> Path:
    path = folder / name
    path.write_text(to_toml(scenario), encoding="utf-8")
    return path


def no_constants(token: str):
    raise ValueError(f"summary.json holds the non-JSON constant {token}")


def read_summary(out: Path) -> dict:
    """summary.json, refusing NaN / Infinity (invalid JSON that Python would accept)."""
    return json.loads((out / "summary.json").read_text(encoding="utf-8"), parse_constant=no_constants)


def assert_finite_outputs(out: Path) -> dict:
    """Every number in summary.json and every array of result.vtu is finite."""
    data = read_summary(out)

    def walk(value, where):
        if isinstance(value, dict):
            for k, v in value.items():
                walk(v, f"{where}.{k}")
        elif isinstance(value, list):
            for i, v in enumerate(value):
                walk(v, f"{where}[{i}]")
        elif isinstance(value, float):
            assert math.isfinite(value), where

    walk(data, "summary")
    m = meshio.read(out / "result.vtu")
    assert np.all(np.isfinite(m.points))
    for name, value in m.point_data.items():
        assert np.all(np.isfinite(value)), f"point data {name}"
    for name, blocks in m.cell_data.items():
        for value in blocks:
            assert np.all(np.isfinite(value)), f"cell data {name}"
    return data


def assert_invariants_of_summary(s: dict, tol: float = 1e-6) -> None:
    """conftest.check_invariants, read back from summary.json."""
    e = s["energy_balance"]
    scale = e["kinetic_energy_before"] + abs(e["external_work"])
    assert e["kinetic_energy_after"] <= e["kinetic_energy_before"] + e["external_work"] + 1e-9 * scale
    assert e["dissipated_volume"] >= -1e-9 * scale and e["dissipated_contact"] >= -1e-9 * scale
    for name, value in s["constraint_violation"].items():
        assert value <= tol, f"{name} violated by {value}"


# ------------------------------------------------------------------- not converged: 3


@pytest.mark.slow
def test_not_converged_exits_3_writes_results_and_says_what_to_try(tmp_path, capsys):
    path = write_toml(tmp_path, FRACTURE)
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--quiet", "--set", "solver.max_iterations=1"])
    err = capsys.readouterr().err
    assert code == 3
    assert "not converged within solver.max_iterations" in err
    assert f"--restart {out}/checkpoint.npz --set solver.max_iterations=2" in err
    s = assert_finite_outputs(out)
    assert s["converged"] is False
    assert {"summary.json", "result.vtu", "checkpoint.npz"} <= {p.name for p in out.iterdir()}
    # what the message suggests: more iterations, continuing from the checkpoint
    more = solve(load(path, ["solver.max_iterations=60"]), restart=out / "checkpoint.npz")
    assert more.converged and more.start == "restart"


# ----------------------------------------------------------------- solver failure: 4


class NaNOnCall:
    """Replaces VelocityStep.solve: call number ``bad`` (1-based) among the calls with
    exponent ``q`` (any when None) returns its solution with a NaN in U; the U of every
    counted call is kept. The starts run in worker processes, each with its own count:
    ``q`` picks the start (the continuation begins at q = 2, the direct start at 1.01)."""

    def __init__(self, monkeypatch, bad: int, q: float | None = None):
        self.bad, self.calls, self.lock = bad, [], threading.Lock()
        original = velocity_module.VelocityStep.solve

        def solve(step, beta, tangent, **kwargs):
            sol = original(step, beta, tangent, **kwargs)
            if q is not None and step.q != q:
                return sol
            with self.lock:
                self.calls.append(sol.U.copy())
                n = len(self.calls)
            if n == self.bad:
                U = sol.U.copy()
                U[7] = np.nan
                return dataclasses.replace(sol, U=U)
            return sol

        monkeypatch.setattr(velocity_module.VelocityStep, "solve", solve)


@pytest.mark.slow
def test_nan_exits_4_writes_nothing_and_keeps_the_last_good_checkpoint(tmp_path, capsys, monkeypatch):
    one_start = dataclasses.replace(FRACTURE, solver=dataclasses.replace(FRACTURE.solver, starts=("continuation",)))
    path = write_toml(tmp_path, one_start)
    out = tmp_path / "out"
    spy = NaNOnCall(monkeypatch, bad=3)
    code = main(["run", str(path), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 4
    assert "percussion: solver failure: start 'continuation', stage 0 (q = 2.0), outer iteration 3: " in err
    assert "NaN or inf in the velocity U+" in err and "checkpoint" in err
    assert "Traceback" not in err
    assert not (out / "summary.json").exists() and not (out / "result.vtu").exists()
    assert {p.name for p in out.iterdir()} == {"checkpoint.npz"}
    assert len(spy.calls) == 3  # it stopped at the failure

    saved = load_checkpoint(out / "checkpoint.npz")
    assert saved.finished == {} and list(saved.running) == ["continuation"]
    state = saved.running["continuation"]
    assert (state.stage, state.iteration) == (0, 2)  # the last good iteration
    assert np.array_equal(state.U, spy.calls[1])
    for name in ("U", "beta", "stress", "pressure", "contact_reaction"):
        assert np.all(np.isfinite(getattr(state, name))), name
    assert math.isfinite(state.objective_previous)

    # the checkpoint is usable: without the fault the run resumes and ends as a plain run
    monkeypatch.undo()
    resumed = tmp_path / "resumed"
    assert main(["run", str(path), "--out", str(resumed), "--quiet", "--restart", str(out / "checkpoint.npz")]) == 0
    assert read_summary(resumed)["objective"] == solve(load(path)).objective


@pytest.mark.slow
def test_a_start_that_breaks_down_does_not_sink_the_run(tmp_path, capsys, monkeypatch):
    """The starts in parallel, one (the only one with a q = 2 stage) hits a NaN: the other one's answer is written, the
    failure is reported on stderr and in summary.json, and no output holds a NaN."""
    out = tmp_path / "out"
    NaNOnCall(monkeypatch, bad=3, q=2.0)
    assert main(["run", str(write_toml(tmp_path, FRACTURE)), "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "percussion: warning: start '" in err and "NaN or inf in the velocity U+ at" not in err
    s = read_summary(out)
    failed = [st for st in s["starts"] if "failed" in st]
    assert len(failed) == 1 and "NaN or inf in the velocity U+" in failed[0]["failed"]
    assert failed[0]["name"] == "continuation" and s["start"].removesuffix("+moves") in ("direct", "convex", "homotopy", "coarse")
    mesh = meshio.read(out / "result.vtu")
    assert all(np.all(np.isfinite(v)) for v in mesh.point_data.values())


def test_conic_solver_failure_exits_4(tmp_path, capsys, monkeypatch):
    def broken(step, beta, tangent, **kwargs):
        raise SolverFailure(f"velocity step (q = {step.q}): conic solver ended with status NumericalError")

    monkeypatch.setattr(velocity_module.VelocityStep, "solve", broken)
    out = tmp_path / "out"
    assert main(["run", str(write_toml(tmp_path, FRACTURE)), "--out", str(out), "--quiet"]) == 4
    err = capsys.readouterr().err
    assert "percussion: solver failure: start 'continuation', stage 0 (q = 2.0), outer iteration 1: " in err
    assert "velocity step (q = " in err and "NumericalError" in err and "start 'direct'" in err
    assert not out.exists() or not {"summary.json", "result.vtu"} & {p.name for p in out.iterdir()}


@pytest.mark.slow
def test_failed_run_leaves_no_stale_result(tmp_path, capsys, monkeypatch):
    path, out = write_toml(tmp_path, FRACTURE), tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    NaNOnCall(monkeypatch, bad=1)
    assert main(["run", str(path), "--out", str(out), "--quiet", "--set", 'solver.starts=["direct"]', "--force"]) == 4
    assert {p.name for p in out.iterdir()} <= {"checkpoint.npz"}


@pytest.mark.parametrize("mesh", [{"nx": 20, "ny": 2}, {"nx": 60, "ny": 4}])
def test_weak_bar_that_stalled_the_conic_solver_solves(mesh):
    """These cases ended in InsufficientProgress before the cautious retries."""
    r = solve(make(SMALL_BAR, mesh=mesh, material={"w": 200.0}))
    check_invariants(r)
    assert r.converged


@pytest.mark.parametrize("q", [1.01, 2.0])
def test_without_the_concave_term_rigid_points_do_not_spoil_the_kkt_residual(q):
    r = solve(make(SMALL_BAR, mesh={"nx": 20, "ny": 2}, material={"lambda": 0.0, "q": q},
                   solver={"q_path": sorted({2.0, q}, reverse=True)}))
    check_invariants(r)
    assert r.converged and r.kkt["total"] < 1e-4


@pytest.mark.slow
def test_interrupt_stops_promptly_and_keeps_the_checkpoint(tmp_path):
    path, out = write_toml(tmp_path, LONG), tmp_path / "out"
    # Ctrl-C's default in the run, whatever this process inherited: a shell ignores SIGINT
    # in the commands it starts in the background (`nohup`, `&` without job control), and
    # a Python started with SIGINT ignored never raises KeyboardInterrupt
    proc = subprocess.Popen(cli_process(str(path), "--out", str(out), "--quiet"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while signature(out / "checkpoint.npz") is None and time.monotonic() < deadline:
        time.sleep(0.005)
    t = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert time.monotonic() - t < 5.0  # at the end of the outer iterations in progress
    assert b"Traceback" not in err and b"--restart" in err
    assert load_checkpoint(out / "checkpoint.npz").running
    assert not (out / "summary.json").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


# ---------------------------------------------------------------------------- killed


def signature(path: Path):
    try:
        st_ = path.stat()
    except FileNotFoundError:
        return None
    return st_.st_ino, st_.st_mtime_ns, st_.st_size


def cli_process(*args: str) -> list[str]:
    return [sys.executable, "-m", "percussion.cli", "run", *args, "--quiet"]


@pytest.mark.slow
def test_killed_run_leaves_complete_files_and_restarts_exactly(tmp_path):
    path = write_toml(tmp_path, LONG)
    killed, resumed = tmp_path / "killed", tmp_path / "resumed"
    checkpoint = killed / "checkpoint.npz"
    rewrites = random.Random(5).randint(3, 20)  # the kill lands after this many checkpoint writes

    command = cli_process(str(path), "--out", str(killed), "--checkpoint-every", "0")  # after every outer iteration
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen, last, deadline = 0, None, time.monotonic() + 60
    try:
        while seen < rewrites and proc.poll() is None and time.monotonic() < deadline:
            now = signature(checkpoint)
            if now is not None and now != last:
                seen, last = seen + 1, now
            time.sleep(0.002)
    finally:
        proc.kill()
        _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL, f"the run ended before the kill: {stderr.decode()}"
    assert seen >= rewrites

    # nothing half-written: every file is complete; only hidden *.tmp* names may be left
    for p in killed.iterdir():
        if p.name.startswith("."):
            assert ".tmp" in p.name, p.name  # an interrupted atomic write: never read as a result
        elif p.suffix == ".json":
            json.loads(p.read_text(encoding="utf-8"), parse_constant=no_constants)
        elif p.suffix == ".vtu":
            meshio.read(p)
        elif p.suffix == ".png":
            assert p.read_bytes().startswith(b"\x89PNG") and p.read_bytes().endswith(b"IEND\xaeB`\x82")
    state = load_checkpoint(checkpoint)
    assert state.running  # killed mid-run
    assert not (killed / "summary.json").exists()

    restart = subprocess.run(
        cli_process(str(path), "--out", str(resumed), "--restart", str(checkpoint)), capture_output=True, timeout=120
    )
    assert restart.returncode == 0, restart.stderr.decode()

    plain = solve(load(path))  # the same scenario, uninterrupted
    s = assert_finite_outputs(resumed)
    assert s["objective"] == pytest.approx(plain.objective, rel=1e-12, abs=0)
    assert s["iterations"] == plain.iterations
    U = meshio.read(resumed / "result.vtu").point_data["U_plus"][:, :2]
    assert np.abs(U - plain.U_plus).max() <= 1e-12 * np.abs(plain.U_plus).max()


# ------------------------------------------------------------- the damage step exactly

DAMAGE_MESH = {"nx": 3, "ny": 2}  # 12 nodes, 24 Gauss points
N_NODES, N_POINTS = 12, 24

coefficients = st.one_of(st.just(0.0), st.floats(1e-6, 1e6))
strain_norms = st.one_of(st.just(0.0), st.floats(0.0, 10.0), st.floats(1e3, 1e8))
damages = st.one_of(st.just(0.0), st.just(1.0), st.floats(0.0, 1.0))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    t=st.lists(strain_norms, min_size=N_POINTS, max_size=N_POINTS),
    beta_before=st.lists(damages, min_size=N_NODES, max_size=N_NODES),
    c=coefficients,
    k=coefficients,
    w=coefficients,
    mu=coefficients,
    q=st.floats(1.0, 2.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_damage_step_returns_the_minimizer_of_its_box_qp(t, beta_before, c, k, w, mu, q, seed):
    s = make(BLOCK, mesh=DAMAGE_MESH, material={"c": c, "k": k, "w": w, "mu": mu, "q": q}, solver={"q_path": [q]})
    problem = discretize(s, beta_before=np.array(beta_before))
    step = DamageStep(problem)
    t = np.array(t)
    up = problem.beta_before
    start = np.random.default_rng(seed).uniform(0.0, 1.0, N_NODES) * up
    solution = step.solve(t, q, start)
    beta = solution.beta

    H, l = step.H, step.linear_term(t, q)
    assert np.all(np.isfinite(beta))
    assert solution.status is not DamageStatus.LIMIT
    # in the box up to rounding (the result is clipped to the box)
    ulp = 4 * np.finfo(float).eps
    assert np.all(beta >= -ulp) and np.all(beta <= up * (1 + ulp) + ulp)
    # KKT of ½βᵀHβ + lᵀβ on 0 ≤ β ≤ β-, to a tolerance relative to the data
    g = H @ beta + l
    tol = 1e-9 * (np.abs(l).max() + abs(H).max() + 1e-300)
    boxed = up > ulp  # a node with β- ≈ 0 is at both bounds: any gradient will do
    at_lo, at_up = boxed & (beta <= ulp), boxed & (beta >= up * (1 - ulp))
    free = boxed & ~at_lo & ~at_up
    assert np.all(np.abs(g[free]) <= tol)
    assert np.all(g[at_lo] >= -tol)
    assert np.all(g[at_up] <= tol)

    # no feasible perturbation lowers the objective
    def f(b):
        return 0.5 * b @ (H @ b) + l @ b

    f0 = f(beta)
    slack = 1e-9 * (np.abs(l) @ up + 0.5 * up @ (abs(H) @ up)) + 1e-300
    rng = np.random.default_rng(seed + 1)
    for scale in (1e-6, 1e-3, 1e-1, 1.0):
        for _ in range(5):
            trial = np.clip(beta + scale * rng.standard_normal(N_NODES), 0.0, up)
            assert f(trial) >= f0 - slack


# ------------------------------------------------------------ random valid scenarios

BLOCK_H = math.sqrt((100.0 / 6) * (50.0 / 2))  # h̄ of the 6 x 2 block
CONIC_FAILURE = re.compile(
    r"start '\w+', stage \d+ \(q = \S+\), outer iteration \d+: (the interior point failed \(.*\), then )?"
    r"velocity step \(q = \S+\): "
    r"the conic solver did not solve it \(statuses .*\)"
)


def small_block(log_rho, log_v, q, lam, w):
    """The 6 x 2 block on a floor with density 10^log_rho, falling at 10^log_v."""
    return make(
        BLOCK,
        mesh={"nx": 6, "ny": 2},
        material={"rho": 10.0**log_rho, "q": q, "lambda": lam, "w": w},
        before={"velocity": [0.0, -(10.0**log_v)]},
        solver={"q_path": sorted({2.0, q}, reverse=True), "max_iterations": 30},
    )


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(
    log_rho=st.floats(-6.0, 0.0),
    log_v=st.floats(0.0, 5.0),
    q=st.sampled_from([1.0, 1.01, 1.5, 2.0]),
    lam=st.sampled_from([0.0, 10.0, 100.0]),
    w=st.sampled_from([0.0, 10.0, 1e4]),
)
@pytest.mark.slow
def test_random_small_scenarios_lose_energy_and_meet_the_constraints(log_rho, log_v, q, lam, w):
    """A 6 x 2 block on a floor: K+ <= K-, constraints met (conftest.check_invariants).

    Two known defects are let through here, explicitly (see docs/troubleshooting.md):
    where the kinetic energy is below 1e-3 of the concave term's scale (2λ/r)(V/h̄)^r the
    energy balance sits at rounding level and its dissipation check flips sign, so such
    draws are skipped; and the conic solver ends InsufficientProgress / DualInfeasible on
    about 1.5 % of these scenarios, which must then be a SolverFailure naming the step,
    q and the status (exit code 4), never a wrong answer or another exception.
    """
    rho, v = 10.0**log_rho, 10.0**log_v
    assume(rho * v**2 >= 1e-3 * (2 * lam / 0.5) * (v / BLOCK_H) ** 0.5)
    try:
        result = solve(small_block(log_rho, log_v, q, lam, w))
    except SolverFailure as exc:
        assert CONIC_FAILURE.fullmatch(str(exc)), str(exc)
        return
    check_invariants(result)


# (log10 rho, log10 v, q, lambda, w) of the family above that must converge: its corners
# (light and heavy, slow and fast) and each q, lambda and w. Of a grid of 252 such draws
# (rho 1e-6, 1e-3, 1; v 1, 316, 1e5; every q, lambda, w above; the same skip rule) all but
# four: rho = 1e-3, v = 1e5, q = 1.5, lambda in {0, 10}, w in {0, 10} (not converged
# within 30 outer iterations).
MUST_CONVERGE = {
    "light, slow, q = 1.01, no concave term": (-6.0, 0.0, 1.01, 0.0, 10.0),
    "light, fast, q = 1, w = 0": (-6.0, 5.0, 1.0, 100.0, 0.0),
    "light, fast, q = 1.5": (-6.0, 5.0, 1.5, 10.0, 1e4),
    "mid, q = 1.5, lambda = 10": (-3.0, 2.5, 1.5, 10.0, 1e4),
    "mid, fast, q = 1.01": (-3.0, 5.0, 1.01, 100.0, 10.0),
    "heavy, slow, q = 2": (0.0, 0.0, 2.0, 100.0, 10.0),
    "heavy, slow, q = 1": (0.0, 0.0, 1.0, 10.0, 0.0),
    "heavy, fast, q = 1.5, w = 0": (0.0, 5.0, 1.5, 0.0, 0.0),
}


@pytest.mark.parametrize("log_rho, log_v, q, lam, w", list(MUST_CONVERGE.values()), ids=list(MUST_CONVERGE))
def test_named_small_scenarios_converge(log_rho, log_v, q, lam, w):
    """The random family at named points: a SolverFailure or a run that stops short is a
    regression here, not an accepted outcome."""
    result = solve(small_block(log_rho, log_v, q, lam, w))
    check_invariants(result)
    assert result.converged, result.kkt


# --------------------------------------------------------- extreme but valid inputs

BAR = {"mesh": {"nx": 20, "ny": 2}}
EXTREME = {
    "1 mm/s": {"before": {"velocity": [0.0, -1.0]}},
    "1e6 mm/s": {"before": {"velocity": [0.0, -1e6]}},
    "rho 3e-8": {"material": {"rho": 3e-8}},
    "rho 3e-2": {"material": {"rho": 3e-2}},
    "q = 1": {"material": {"q": 1.0}, "solver": {"q_path": [2.0, 1.2, 1.0]}},
    "lambda = 0": {"material": {"lambda": 0.0}},
    "w = 0": {"material": {"w": 0.0}},
    "ny = 1": {"mesh": {"nx": 20, "ny": 1}},
    "light and slow": {"material": {"rho": 3e-8}, "before": {"velocity": [0.0, -1.0]}},
    "heavy and fast": {"material": {"rho": 3e-2}, "before": {"velocity": [0.0, -1e6]}},
}
# every case converges today but "light and slow" (KKT residual 8e-4 after 40 outer
# iterations: exit 3, the results written)
MAY_STOP_SHORT = {"light and slow"}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(EXTREME))
def test_extreme_but_valid_input_solves_or_fails_clearly(name):
    """Solved with the invariants and a finite summary (exit 0). Only the cases of
    MAY_STOP_SHORT may end not converged (exit 3, the KKT residual or the change of J
    says why) or with a SolverFailure naming the step, q and the conic status (exit 4)."""
    scenario = make(SMALL_BAR, **{**BAR, **EXTREME[name]})
    try:
        result = solve(scenario)
    except SolverFailure as exc:
        assert name in MAY_STOP_SHORT, str(exc)
        assert CONIC_FAILURE.fullmatch(str(exc)) or "NaN or inf" in str(exc), str(exc)
        return
    check_invariants(result)
    json.dumps(summary(result), allow_nan=False)  # what summary.json would hold: finite
    assert result.converged or name in MAY_STOP_SHORT, result.kkt
    if not result.converged:  # exit 3: the KKT residual or the change of J says why
        change = result.history[-1]["relative_change"]
        s = scenario.solver
        assert result.kkt["total"] > s.kkt_tolerance or change is None or change > s.tolerance


# ------------------------------------------------------------- no NaN in any output


@pytest.mark.slow
def test_no_output_file_contains_nan(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(write_toml(tmp_path, FRACTURE)), "--out", str(out), "--quiet"]) == 0
    s = assert_finite_outputs(out)
    assert s["n_fragments"] > 1  # a fractured body: damage, fragments, fits all in the files
    assert_invariants_of_summary(s)
    text = (out / "summary.json").read_text()
    assert "NaN" not in text and "Infinity" not in text


def _children(pid: int) -> list[int]:
    """The live processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            fields = dict(line.split(":\t", 1) for line in status.read_text().splitlines() if ":\t" in line)
        except OSError:
            continue
        if fields.get("PPid", "").strip() == str(pid) and not fields.get("State", "").startswith("Z"):
            out.append(int(status.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in state


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG and /proc are Linux's")
def test_the_start_workers_die_with_a_killed_parent(tmp_path):
    """A run killed with SIGKILL cannot stop its workers; they ask the kernel to kill them
    when their parent dies. The coarse start of an 800 x 40 bar spends about half a minute
    in its coarse solve without reporting, so only that request ends it at once."""
    script = tmp_path / "run.py"
    script.write_text(
        "import percussion\n"
        "percussion.solve(percussion.load('falling-bar', ['mesh.nx=800', 'mesh.ny=40', 'solver.moves=0']))\n"
    )
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.2)
            workers = _children(parent.pid)
        assert len(workers) >= 2, "the two start workers never appeared"
        time.sleep(1.0)  # inside their first steps (the coarse one in its coarse solve)
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers), "a start worker outlived its killed parent"
    finally:
        if parent.poll() is None:
            parent.kill()
        for w in workers:  # orphans of a failed check: do not leave them computing
            if _alive(w):
                try:
                    os.kill(w, signal.SIGKILL)
                except OSError:
                    pass
