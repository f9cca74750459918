"""The factorizations of the interior point's reduced Newton matrix (qdldl, MKL PARDISO)
against dense linear algebra, and the setting that chooses them.

Every factorization is checked on the reduced system's own fixed pattern (the velocity
matrix of a small clamped bar) with two sets of values, so that reusing the analysis is
checked too; PARDISO's hand-over of a matrix that is not positive definite to qdldl, and
the messages where pypardiso is not installed (reading the scenario, the command line,
settings made in code). The PARDISO tests run where the extra
``percussion[pardiso]`` is installed (the test extra installs it on x86-64).

Mutations checked (each made in ``solver/factorization.py`` or where said, each failing
a test here): the CSC → CSR permutation dropped (``self._perm = np.arange(...)``) →
``test_each_factorization_solves_the_reduced_system``; the qdldl fallback of a rejected
matrix removed (``self._use_fallback = False``) →
``test_pardiso_hands_a_matrix_that_is_not_positive_definite_to_qdldl``; the fallback
left on after the next matrix (``self._use_fallback = self._use_fallback or ...``) →
the same test; ``check_factorization`` not called in ``solve_problem`` →
``test_a_missing_pypardiso_is_named_before_any_start_runs``; the schema's check of
pypardiso removed → ``test_a_scenario_asking_for_a_missing_pypardiso_is_refused_with_the_install_command``; ``_ReducedSystem`` always
given ``"qdldl"`` → ``test_a_velocity_step_reaches_the_same_point_with_either_factorization``;
``_mkl_rt_path`` returning ``None`` (pypardiso searches) →
``test_mkl_is_loaded_from_the_wheels_record_without_searching_the_file_system``.
"""

import sys
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp

from conftest import SMALL_BAR, drawn_damage_and_tangent, make
from percussion import solve
from percussion.cli import main
from percussion.discrete import discretize
from percussion.scenario.model import ScenarioError
from percussion.scenario.settings import InteriorPointSettings
from percussion.solver import SolverFailure
from percussion.solver import factorization as fz
from percussion.solver.interior_point import ConeQPSolver, _ReducedSystem
from percussion.solver.velocity import VelocityStep

needs_pardiso = pytest.mark.skipif(not fz.pardiso_available(), reason="pypardiso (MKL) is not installed")
METHODS = ["qdldl", pytest.param("pardiso", marks=needs_pardiso)]

CLAMPED_BAR = make(SMALL_BAR, mesh={"nx": 12, "ny": 3}, clamped=[{"segment": [[0.0, 0.0], [0.0, 200.0]]}])


def reduced_system(method: str = "qdldl") -> _ReducedSystem:
    p = discretize(CLAMPED_BAR)
    return _ReducedSystem(VelocityStep(p, 1.01).qp, method)


def spd_values(system: _ReducedSystem, seed: int) -> np.ndarray:
    """Values of an SPD matrix on the system's pattern: ``P`` plus random cell blocks
    ``BᵀB`` (positive semi-definite, so the sum is SPD)."""
    rng = np.random.default_rng(seed)
    m = system.pos_el.size  # entries of the upper triangles of all cell blocks
    n_cell = system.upper_el.shape[0]
    B = rng.normal(size=(n_cell, 8, 8))
    K = np.einsum("cki,ckj->cij", B, B)
    assert K[system.upper_el].size == m
    return system.values(K, np.zeros((0, 2, 2)))


def dense(system: _ReducedSystem, data: np.ndarray) -> np.ndarray:
    A = sp.csc_matrix((data, system.indices, system.indptr), shape=(system.n, system.n)).toarray()
    return A + np.triu(A, 1).T


@pytest.mark.parametrize("method", METHODS)
def test_each_factorization_solves_the_reduced_system(method):
    system = reduced_system(method)
    rng = np.random.default_rng(0)
    for seed in (1, 2):  # the second factorization reuses the first one's analysis
        data = spd_values(system, seed)
        system.factorize(data)
        rhs = rng.normal(size=system.n)
        x = system.solve(rhs)
        A = dense(system, data)
        np.testing.assert_allclose(x, np.linalg.solve(A, rhs), rtol=1e-9, atol=1e-12)
    assert system.factor.name == method


@needs_pardiso
def test_pardiso_hands_a_matrix_that_is_not_positive_definite_to_qdldl():
    system = reduced_system("pardiso")
    good = spd_values(system, 3)
    bad = good.copy()
    j = system.n // 2
    k = system.indptr[j + 1] - 1  # the diagonal entry (j, j): the last of column j in the upper CSC pattern
    assert system.indices[k] == j
    bad[k] = -10.0 * np.abs(good).max()  # symmetric, indefinite, still invertible
    rhs = np.random.default_rng(4).normal(size=system.n)
    system.factorize(bad)
    assert system.factor.fallbacks == 1
    np.testing.assert_allclose(system.solve(rhs), np.linalg.solve(dense(system, bad), rhs), rtol=1e-8, atol=1e-12)
    system.factorize(good)  # the next matrix is PARDISO's again
    assert system.factor.fallbacks == 1 and not system.factor._use_fallback
    np.testing.assert_allclose(system.solve(rhs), np.linalg.solve(dense(system, good), rhs), rtol=1e-9, atol=1e-12)


@needs_pardiso
def test_the_pardiso_setting_is_read_where_pypardiso_is_installed():
    s = make(SMALL_BAR, solver={"interior_point": {"factorization": "pardiso"}})
    assert s.solver.interior_point.factorization == "pardiso"


@needs_pardiso
def test_a_velocity_step_reaches_the_same_point_with_either_factorization():
    """One velocity step (damage and tangent drawn as in ``test_velocity_step_matches_clarabel``)
    solved to 1e-9 with each factorization: the same objective to 1e-9, the same point; and
    PARDISO's solve repeated gives the same bits (the solver must be deterministic)."""
    p = discretize(make(SMALL_BAR))
    step = VelocityStep(p, 1.01)
    beta, tangent = drawn_damage_and_tangent(p, 1e-10)
    a, b = step.point_costs(beta, tangent)
    out = {}
    for name in ("qdldl", "pardiso"):
        solver = ConeQPSolver(step.qp, InteriorPointSettings(factorization=name))
        assert solver.system.factor.name == name
        out[name] = solver.solve(a, b, p.U_before / step.V)
    ref, got = out["qdldl"], out["pardiso"]
    assert got.status is ref.status
    assert got.objective == pytest.approx(ref.objective, rel=1e-9)
    np.testing.assert_allclose(got.x, ref.x, atol=1e-5)
    # deterministic (MKL sequential): the same step again, in a new solver, to the last bit
    again = ConeQPSolver(step.qp, InteriorPointSettings(factorization="pardiso")).solve(a, b, p.U_before / step.V)
    np.testing.assert_array_equal(again.x, got.x)
    assert again.iterations == got.iterations


def test_the_factorization_setting_is_read_and_checked():
    s = make(SMALL_BAR, solver={"interior_point": {"factorization": "qdldl", "pardiso_min_unknowns": 500}})
    assert s.solver.interior_point.factorization == "qdldl" and s.solver.interior_point.pardiso_min_unknowns == 500
    assert InteriorPointSettings().factorization == "auto"
    with pytest.raises(ScenarioError, match=r"pardiso_min_unknowns"):
        make(SMALL_BAR, solver={"interior_point": {"pardiso_min_unknowns": 0}})
    with pytest.raises(ScenarioError, match=r'solver\.interior_point\.factorization = "mumps" is not a known factorization.*pardiso'):
        make(SMALL_BAR, solver={"interior_point": {"factorization": "mumps"}})
    with pytest.raises(ValueError, match="unknown factorization 'mumps'"):
        fz.factorization("mumps", np.zeros(0, int), np.zeros(1, int), 0)


def hide_pypardiso(monkeypatch):
    monkeypatch.setitem(sys.modules, "pypardiso", None)  # import pypardiso -> ImportError
    monkeypatch.setattr(fz, "_MKL", None)


def test_a_scenario_asking_for_a_missing_pypardiso_is_refused_with_the_install_command(monkeypatch, tmp_path, capsys):
    hide_pypardiso(monkeypatch)
    assert not fz.pardiso_available()
    with pytest.raises(ScenarioError, match=r'factorization = "pardiso" needs the package pypardiso.*pip install "percussion\[pardiso\]"'):
        make(SMALL_BAR, solver={"interior_point": {"factorization": "pardiso"}})
    out = tmp_path / "out"
    code = main(["run", "falling-bar", "--out", str(out), "--quiet",
                 "--set", 'solver.interior_point.factorization="pardiso"'])
    err = capsys.readouterr().err
    assert code == 2 and "needs the package pypardiso" in err and "Traceback" not in err
    assert not out.exists() or not any(out.iterdir())  # nothing written


def test_a_missing_pypardiso_is_named_before_any_start_runs(monkeypatch):
    """Settings made in code (not read from a scenario): the solve stops before its starts."""
    scenario = make(SMALL_BAR)
    hide_pypardiso(monkeypatch)
    settings = replace(scenario.solver, interior_point=InteriorPointSettings(factorization="pardiso"))
    with pytest.raises(SolverFailure, match=r"needs the package pypardiso.*pip install \"percussion\[pardiso\]\""):
        solve(replace(scenario, solver=settings))


@needs_pardiso
def test_auto_is_pardiso_from_its_threshold_where_mkl_is_installed():
    assert fz.resolve("auto", 9_999, 10_000) == "qdldl"
    assert fz.resolve("auto", 10_000, 10_000) == "pardiso"
    assert fz.resolve("qdldl", 10**6, 10) == "qdldl" and fz.resolve("pardiso", 1, 10) == "pardiso"
    scenario = make(SMALL_BAR)
    p = discretize(scenario)
    step = VelocityStep(p, 1.01, scenario.solver)
    n = step.qp.P.shape[0]
    below = ConeQPSolver(step.qp, InteriorPointSettings(pardiso_min_unknowns=n + 1))
    at = ConeQPSolver(step.qp, InteriorPointSettings(pardiso_min_unknowns=n))
    assert below.factorization == "qdldl" and isinstance(below.system.factor, fz.QdldlFactorization)
    assert at.factorization == "pardiso" and isinstance(at.system.factor, fz.PardisoFactorization)
    # the default threshold keeps the small meshes on qdldl (no MKL loaded)
    assert ConeQPSolver(step.qp).factorization == "qdldl"


def test_auto_is_qdldl_where_pypardiso_is_missing(monkeypatch):
    hide_pypardiso(monkeypatch)
    assert fz.resolve("auto", 10**6, 10) == "qdldl"
    scenario = make(SMALL_BAR, solver={"interior_point": {"pardiso_min_unknowns": 1}, "starts": ["direct"], "moves": 0})
    result = solve(scenario)  # runs, on qdldl
    assert result.converged


@needs_pardiso
def test_mkl_is_loaded_from_the_wheels_record_without_searching_the_file_system(monkeypatch):
    """The library is the file the ``mkl`` wheel records; loading it walks no folder
    (pypardiso's own search, ``glob`` under ``sys.prefix``, takes seconds) and leaves the
    environment as it was."""
    import glob
    import importlib.metadata
    import os

    path = fz._mkl_rt_path()
    recorded = [f.name for f in importlib.metadata.distribution("mkl").files if "mkl_rt" in f.name]
    assert path is not None and os.path.isfile(path) and os.path.basename(path) in recorded

    def no_search(*args, **kwargs):
        raise AssertionError(f"searched the file system: glob{args}")

    monkeypatch.setattr(glob, "glob", no_search)
    monkeypatch.delenv("PYPARDISO_MKL_RT", raising=False)
    monkeypatch.setattr(fz, "_MKL", None)
    fz.check_factorization("pardiso")
    assert os.path.samefile(fz._MKL._name, path)
    assert "PYPARDISO_MKL_RT" not in os.environ
    system = reduced_system("pardiso")  # and it factors
    values = spd_values(system, 3)
    system.factorize(values)
    rhs = np.arange(system.n, dtype=float)
    np.testing.assert_allclose(dense(system, values) @ system.solve(rhs), rhs, rtol=1e-9, atol=1e-9)


@needs_pardiso
def test_every_matrix_pardiso_rejects_is_counted_in_the_start_report(monkeypatch):
    """PARDISO made to reject every Newton matrix (each then factored by qdldl): the same
    answer, and the start's report counts one fallback per interior-point iteration."""
    s = make(SMALL_BAR, mesh={"nx": 12, "ny": 3},
             solver={"starts": ["direct"], "moves": 0, "interior_point": {"factorization": "pardiso"}})
    p = discretize(s)
    from percussion.solver import solve_problem
    from percussion.solver.report import start_report

    plain, _, _ = solve_problem(p, s.solver, starts=("direct",))
    # (PARDISO itself rejects a few of this bar's matrices, nearly singular at rigid zones)
    assert start_report(plain.history).factorization_fallbacks < start_report(plain.history).ip_iterations

    def rejecting(self, data):
        self.fallbacks += 1
        self._use_fallback = True
        self._fallback.factorize(data)

    monkeypatch.setattr(fz.PardisoFactorization, "factorize", rejecting)
    refused, _, _ = solve_problem(p, s.solver, starts=("direct",))
    report = start_report(refused.history)
    assert report.ip_iterations > 0 and report.factorization_fallbacks == report.ip_iterations
    # qdldl rounds otherwise: the path ends within 1e-6 (docs/performance.md, "The factorization")
    assert refused.objective == pytest.approx(plain.objective, rel=1e-6)
