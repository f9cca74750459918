"""The starts as objects (percussion.solver.starts), the settings' checks of named
choices, and the record a run keeps of its starts' events (RunRecord).

Each start's initial state is compared field by field with the state it must set up; the
rules that drop a start which would repeat another's path are checked case by case
against the table of :func:`~percussion.solver.starts.starts_to_run`; an unknown start,
kernel set, factorization or velocity solver is refused by the settings with a message
naming it and the known ones; the run record's checkpoint holds what its events said.

Mutations checked (each made by hand, the test seen failing, the code restored):
``Convex.initial`` with ``q_path = (q_final,)`` → ``test_each_start_sets_up_its_initial_state``;
``Continuation.initial`` keeping only the last ``q`` → same test; ``Homotopy.initial``
without ``hold_floor`` → same test; ``Coarse.initial`` without ``from_coarse`` → same test;
``Direct.runs_as`` ignoring ``len(q_path) == 1`` → ``test_the_starts_that_repeat_another_path_are_dropped``;
``Homotopy.same_as_direct`` as ``lam != 0`` → same test and
``test_homotopy_is_direct_again_without_the_concave_term``; ``Coarse.runs_as`` returning
``None`` alone → ``test_the_starts_that_repeat_another_path_are_dropped``; ``start`` raising a
bare ``KeyError`` → ``test_an_unknown_start_is_refused_with_the_known_ones``;
``SolverSettings.__post_init__`` not checking ``coarse_starts`` →
``test_the_settings_refuse_unknown_names_where_they_are_built``; ``solve_problem`` passing
only the first of the ``starts`` it is given through the settings →
``test_an_unknown_start_is_refused_with_the_known_ones``;
``RunRecord.handle`` leaving a finished start in ``running`` →
``test_the_run_record_keeps_the_checkpoint_of_its_events``; ``RunRecord.handle`` dropping the
start's name from the progress record → same test.
"""

from dataclasses import dataclass, replace
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import SMALL_BAR, make
from percussion.discrete import discretize
from percussion.scenario.settings import STARTS, InteriorPointSettings, SolverSettings
from percussion.solver import solve_problem, start_state
from percussion.solver.checkpoint import RunRecord, SolverState, load_checkpoint
from percussion.solver.starts import Coarse, Continuation, Convex, Direct, Homotopy, start, starts_to_run

Q_PATH = (2.0, 1.5, 1.01)


def _blank():
    return SolverState(U=np.arange(4.0), beta=np.ones(2), q_path=(), floor=1e-2)


def test_the_registry_holds_one_object_per_start_name():
    assert [start(name).name for name in STARTS] == list(STARTS)
    assert [type(start(name)) for name in STARTS] == [Continuation, Direct, Convex, Homotopy, Coarse]
    assert start("direct") is start("direct")  # registered once


@pytest.mark.parametrize(
    "name, changes",
    [
        ("continuation", {"q_path": (2.0, 1.5, 1.01)}),
        ("direct", {"q_path": (1.01,)}),
        ("convex", {"q_path": (1.0, 1.01), "convex_stages": 1}),
        ("homotopy", {"q_path": (1.01,), "hold_floor": True}),
        ("coarse", {"q_path": (1.01,), "from_coarse": True}),
    ],
)
def test_each_start_sets_up_its_initial_state(name, changes):
    blank = _blank()
    got = start_state(name, blank, list(Q_PATH))
    expected = replace(blank, **changes)
    for field in ("q_path", "stage", "iteration", "floor", "convex_stages", "hold_floor", "from_coarse",
                  "floor_iterations", "elapsed_s"):
        assert getattr(got, field) == getattr(expected, field), field
    assert got.U is blank.U and got.beta is blank.beta  # U-, β- as given
    assert blank.q_path == ()  # the blank state is not changed


def test_an_unknown_start_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown start 'bogus'; known starts: continuation, direct, convex, homotopy, coarse"):
        start("bogus")
    problem = discretize(make(SMALL_BAR, mesh={"nx": 4, "ny": 1}))
    with pytest.raises(ValueError, match=r"SolverSettings\.starts: 'bogus' is not a known start; known: continuation"):
        solve_problem(problem, SolverSettings(q_path=(1.01,)), starts=("direct", "bogus"), workers=1)


def _problem(lam):
    return SimpleNamespace(material=SimpleNamespace(lam=lam))


@pytest.mark.parametrize(
    "names, lam, q_path, coarse, expected",
    [
        (("continuation", "direct"), 100.0, (1.01,), None, ["continuation"]),  # one q: the same path
        (("continuation", "direct"), 100.0, Q_PATH, None, ["continuation", "direct"]),
        (("direct", "continuation"), 100.0, (1.01,), None, ["continuation"]),
        (("direct",), 100.0, (1.01,), None, ["direct"]),
        (("continuation", "homotopy"), 0.0, Q_PATH, None, ["continuation"]),  # no concave term
        (("direct", "homotopy"), 0.0, Q_PATH, None, ["direct"]),
        (("homotopy", "convex"), 0.0, Q_PATH, None, ["homotopy", "convex"]),
        (("homotopy",), 0.0, Q_PATH, None, ["homotopy"]),
        (("continuation", "homotopy"), 100.0, Q_PATH, None, ["continuation", "homotopy"]),
        (("continuation", "coarse"), 100.0, Q_PATH, "a coarse problem", ["continuation", "coarse"]),
        (("continuation", "coarse"), 100.0, Q_PATH, None, ["continuation"]),  # no coarser mesh
        (("coarse",), 100.0, Q_PATH, None, ["direct"]),  # alone: what it is without its coarse solve
        (("coarse", "direct", "coarse"), 100.0, Q_PATH, "a coarse problem", ["coarse", "direct"]),
    ],
)
def test_the_starts_that_repeat_another_path_are_dropped(names, lam, q_path, coarse, expected):
    assert starts_to_run(names, _problem(lam), q_path, coarse) == expected


def test_homotopy_is_direct_again_without_the_concave_term():
    homotopy = start("homotopy")
    assert homotopy.same_as_direct(discretize(make(SMALL_BAR, mesh={"nx": 4, "ny": 1}, material={"lambda": 0.0})))
    assert not homotopy.same_as_direct(discretize(make(SMALL_BAR, mesh={"nx": 4, "ny": 1})))


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: SolverSettings(starts=("direct", "sideways")), r"SolverSettings\.starts: 'sideways' is not a known start"),
        (lambda: SolverSettings(coarse_starts=("nowhere",)), r"SolverSettings\.coarse_starts: 'nowhere' is not a known start"),
        (lambda: SolverSettings(starts=()), r"SolverSettings\.starts is empty"),
        (lambda: SolverSettings(velocity_solver="ipopt"), r"'ipopt' is not a known velocity solver; known: interior-point, clarabel"),
        (lambda: InteriorPointSettings(kernels="cuda"), r"'cuda' is not a known kernel set; known: numba, numpy"),
        (lambda: InteriorPointSettings(factorization="mumps"), r"'mumps' is not a known factorization; known: auto, qdldl, pardiso"),
        (lambda: replace(SolverSettings(), starts=("x",)), r"'x' is not a known start"),  # a changed copy too
    ],
)
def test_the_settings_refuse_unknown_names_where_they_are_built(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_the_settings_take_every_known_name():
    for name in STARTS:
        assert SolverSettings(starts=(name,)).starts == (name,)
    assert SolverSettings(velocity_solver="clarabel", interior_point=InteriorPointSettings(kernels="numpy", factorization="qdldl"))


@dataclass
class _Output:  # the fields of a SolveOutput the record reads
    name: str
    objective: float
    U: np.ndarray


def test_the_run_record_keeps_the_checkpoint_of_its_events(tmp_path):
    path = tmp_path / "run.npz"
    seen = []
    first = SolverState(U=np.zeros(4), beta=np.ones(2), q_path=(1.01,))
    record = RunRecord(path, {"name": "case"}, "mesh-1", {"direct": first, "convex": first}, {}, seen.append)
    assert record.running["direct"] is not first  # a copy: the caller's state is not the published one

    record.handle("state", "direct", replace(first, iteration=3, U=np.full(4, 2.0)))
    saved = load_checkpoint(path)
    assert saved.running["direct"].iteration == 3 and np.array_equal(saved.running["direct"].U, np.full(4, 2.0))
    assert saved.scenario == {"name": "case"} and saved.mesh == "mesh-1"

    record.handle("progress", "direct", {"iteration": 3})
    assert seen == [{"start": "direct", "iteration": 3}]

    record.handle("done", "direct", _Output("direct", -1.5, np.full(4, 3.0)))
    saved = load_checkpoint(path)
    assert set(saved.running) == {"convex"} and set(saved.finished) == {"direct"}
    assert saved.finished["direct"]["objective"] == -1.5 and np.array_equal(saved.finished["direct"]["U"], np.full(4, 3.0))

    record.handle("failed", "convex", "start 'convex': it broke down")
    assert record.failures == {"convex": "start 'convex': it broke down"}
    assert set(load_checkpoint(path).running) == {"convex"}  # its last state kept

    record.finish(_Output("direct+moves", -2.0, np.full(4, 4.0)))
    assert set(load_checkpoint(path).finished) == {"direct", "direct+moves"}

    with pytest.raises(RuntimeError, match="start 'convex' crashed:\nTraceback"):
        record.handle("error", "convex", "Traceback ...")
