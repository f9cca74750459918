"""Checkpoints: a restarted run ends exactly as the uninterrupted one; runs are deterministic."""

import shutil

import numpy as np
import pytest

from conftest import SMALL_BAR, check_invariants, make
from percussion import solve
from percussion.solver import CheckpointError, load_checkpoint


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    ck, mid = d / "checkpoint.npz", d / "mid.npz"

    def grab(rec):  # at iteration 2 of stage 1 the file holds the state after iteration 1
        if rec["start"] == "continuation" and rec["stage"] == 1 and rec["iteration"] == 2:
            shutil.copy(ck, mid)

    result = solve(make(SMALL_BAR), checkpoint=ck, progress=grab)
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
