"""Checkpoints: a restarted run ends exactly as the uninterrupted one; runs are deterministic;
the checkpoint's cadence (every outer iteration, or the stage ends and the end only)."""

import shutil

import numpy as np
import pytest

from conftest import SMALL_BAR, check_invariants, make
from percussion import solve
from percussion.discrete import discretize
from percussion.solver import CheckpointError, load_checkpoint
from percussion.solver.continuation import initial_state
from percussion.solver.pool import run_start
from percussion.solver.velocity import VelocityStep


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    ck, mid = d / "checkpoint.npz", d / "mid.npz"

    def grab(rec):  # at iteration 2 of stage 1 the file holds the state after iteration 1
        if rec["start"] == "continuation" and rec["stage"] == 1 and rec["iteration"] == 2:
            shutil.copy(ck, mid)

    result = solve(make(SMALL_BAR), checkpoint=ck, progress=grab, checkpoint_interval=0.0)
    return result, ck, mid


def test_restart_from_mid_continuation_equals_uninterrupted_run(full_run):
    full, _, mid = full_run
    saved = load_checkpoint(mid)
    state = saved.running["continuation"]
    assert (state.stage, state.iteration) == (1, 1)
    resumed = solve(make(SMALL_BAR), restart=mid)
    assert np.array_equal(resumed.U, full.U)
    assert np.array_equal(resumed.beta, full.beta)
    assert resumed.objective == full.objective
    assert [s["objective"] for s in resumed.starts] == [s["objective"] for s in full.starts]
    assert resumed.iterations == full.iterations


def test_restart_from_a_finished_checkpoint_returns_the_same_result(full_run):
    full, ck, _ = full_run
    again = solve(make(SMALL_BAR), restart=ck)
    assert np.array_equal(again.U, full.U) and again.objective == full.objective


def test_same_input_same_output(full_run, small_bar_solved):
    full, _, _ = full_run
    other = small_bar_solved  # solve(make(SMALL_BAR)), another solve than full_run's
    assert np.array_equal(other.U, full.U) and np.array_equal(other.beta, full.beta)


def test_restart_with_changed_parameters_continues_from_the_saved_state(full_run):
    full, ck, _ = full_run
    changed = make(SMALL_BAR, material={"q": 1.0}, solver={"q_path": [2.0, 1.2, 1.01, 1.0]})
    r = solve(changed, restart=ck)
    check_invariants(r)
    assert r.start == "restart" and r.q == 1.0
    assert {h["q"] for h in r.history} == {1.0}  # only the stages below the q reached
    assert r.iterations < full.iterations


def test_checkpoint_of_another_mesh_is_refused(full_run):
    _, ck, _ = full_run
    with pytest.raises(CheckpointError, match="nodes"):
        solve(make(SMALL_BAR, mesh={"nx": 20}), restart=ck)


def test_unreadable_checkpoint_is_refused(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_checkpoint(bad)


ONE_START = make(SMALL_BAR, solver={"starts": ["continuation"], "moves": 0})


def test_the_checkpoint_is_written_at_each_stage_end_and_at_the_end(tmp_path):
    """With a checkpoint interval longer than the run, the file is written only at the end of
    each stage but the last, and when the start ends; a restart from the checkpoint written
    at a stage's end ends as the uninterrupted run, bit for bit."""
    ck, mid = tmp_path / "checkpoint.npz", tmp_path / "mid.npz"
    written, last = [], None

    def watch(rec):  # in this process, before the iteration's state is handed on
        nonlocal last
        if ck.exists() and ((st := ck.stat()).st_ino, st.st_mtime_ns) != last:
            last = st.st_ino, st.st_mtime_ns
            state = load_checkpoint(ck).running["continuation"]
            written.append((state.stage, state.iteration, state.stage_done))
        if rec["stage"] == 1 and rec["iteration"] == 2 and not mid.exists():
            shutil.copy(ck, mid)

    full = solve(ONE_START, checkpoint=ck, progress=watch, checkpoint_interval=1e9)
    per_stage = [sum(h["stage"] == s for h in full.history) for s in range(3)]
    assert written == [(0, per_stage[0], True), (1, per_stage[1], True)]
    end = load_checkpoint(ck)
    assert not end.running and set(end.finished) == {"continuation"}
    assert np.array_equal(end.finished["continuation"]["U"], full.U)

    resumed = solve(ONE_START, restart=mid)
    assert np.array_equal(resumed.U, full.U) and np.array_equal(resumed.beta, full.beta)
    assert resumed.objective == full.objective and resumed.iterations == full.iterations


@pytest.fixture(scope="module")
def one_start_problem():
    return discretize(ONE_START), ONE_START.solver


def _events(problem, settings, every):
    events = []
    run_start("continuation", problem, settings, initial_state(problem, settings),
              lambda kind, name, payload: events.append((kind, payload)), every=every)
    return events


def test_a_start_sends_its_state_every_interval_and_none_without_a_checkpoint(one_start_problem):
    problem, settings = one_start_problem
    every = _events(problem, settings, 0.0)
    done = [p for k, p in every if k == "done"]
    assert len(done) == 1
    states = [p for k, p in every if k == "state"]
    # after every outer iteration, each a copy of the state as it was then
    assert [(s.stage, s.iteration) for s in states] == [(h["stage"], h["iteration"]) for h in done[0].history]
    assert [len(s.history) for s in states] == list(range(1, len(done[0].history) + 1))
    none = _events(problem, settings, None)
    assert [k for k, _ in none if k == "state"] == []
    assert np.array_equal([p for k, p in none if k == "done"][0].U, done[0].U)


def test_a_start_that_breaks_down_sends_its_last_good_state(one_start_problem, monkeypatch):
    problem, settings = one_start_problem
    calls = []
    solve_step = VelocityStep.solve

    def failing(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 4:
            from percussion.solver import SolverFailure
            raise SolverFailure("broken on purpose")
        return solve_step(self, *args, **kwargs)

    monkeypatch.setattr(VelocityStep, "solve", failing)
    events = _events(problem, settings, 1e9)
    assert [k for k, _ in events if k != "progress"] == ["state", "failed"]
    state = events[-2][1]
    assert (state.stage, state.iteration, len(state.history)) == (0, 3, 3)
