"""Percussions, clamps, rotating and pre-damaged bodies against independent answers."""

import dataclasses

import numpy as np
import pytest
from scipy.optimize import minimize

from conftest import BLOCK, SMALL_BAR, check_invariants, make
from percussion import solve
from percussion.discrete import discretize
from percussion.mesh import build_mesh
from percussion.post.energy import energy_balance
from percussion.scenario import Percussion, ScenarioError

RIGID = {"mu": 1e4, "lambda": 0.0, "q": 1.0, "w": 1e12}  # the rigid limit of SPEC §1


def test_free_block_struck_by_a_percussion_moves_with_impulse_over_mass():
    """No obstacle: the block leaves rigidly with v = impulse / mass and ω = angular impulse
    about the centroid / moment of inertia (the percussion acts on the boundary facets on
    its segment: the half [50, 100] of the top face, so it also spins the block)."""
    s = make(
        BLOCK,
        material=RIGID,
        obstacles=[],
        percussions=[{"segment": [[50.0, 50.0], [100.0, 50.0]], "impulse": [0.0, -2.0]}],
        before={"velocity": [0.0, 0.0]},
    )
    r = solve(s)
    check_invariants(r)
    mass = 1e-3 * 100.0 * 50.0
    inertia = mass * (100.0**2 + 50.0**2) / 12.0
    v = -2.0 * 50.0 / mass  # -20 mm/s
    omega = -2.0 * (75.0 - 50.0) * 50.0 / inertia  # ∫_50^100 (x − 50)(−2) dx / I
    d = r.mesh.nodes - [50.0, 25.0]
    expected = np.column_stack([-omega * d[:, 1], v + omega * d[:, 0]])
    np.testing.assert_allclose(r.U_plus, expected, atol=1e-3 * abs(v))
    e = energy_balance(r)
    assert e["external_work"] > 0 and r.kinetic_energy_after <= e["external_work"] * (1 + 1e-9)
    assert abs(e["relative_discrepancy"]) < 1e-4


def test_clamped_nodes_have_exactly_zero_velocity_and_the_impulse_balances():
    s = make(
        BLOCK,
        material={"mu": 50.0, "lambda": 10.0, "q": 1.01, "w": 10.0},
        obstacles=[],
        clamped=[{"segment": [[0.0, 0.0], [0.0, 50.0]]}],
        percussions=[{"segment": [[50.0, 50.0], [100.0, 50.0]], "impulse": [0.0, -500.0]}],
        before={"velocity": [0.0, 0.0]},
        solver={"q_path": [2.0, 1.01]},
    )
    r = solve(s)
    check_invariants(r)
    clamped = np.isclose(r.mesh.nodes[:, 0], 0.0)
    assert np.all(r.U_plus[clamped] == 0.0)
    assert np.abs(r.U_plus[~clamped]).max() > 0
    e = energy_balance(r)
    assert r.kinetic_energy_after <= e["external_work"]
    assert abs(e["relative_discrepancy"]) < 1e-3


def rigid_answer(problem):
    """Independent answer in the rigid limit: minimize J over rigid motions v + ω×(x − x_c)
    (3 unknowns, SLSQP) with U·N ≤ 0 at the contact nodes, on the same discrete matrices."""
    X = problem.mesh.nodes
    xc = X.mean(axis=0)
    d = X - xc
    basis = np.zeros((2 * len(X), 3))
    basis[0::2, 0] = 1.0
    basis[1::2, 1] = 1.0
    basis[0::2, 2], basis[1::2, 2] = -d[:, 1], d[:, 0]
    rho, M, Mc, Um = problem.material.rho, problem.mass, problem.contact_mass, problem.U_before
    C = problem.contact_operator @ basis

    def J(a):
        U = basis @ a
        return 0.5 * rho * (U - Um) @ (M @ (U - Um)) + 0.5 * (U + Um) @ (Mc @ (U + Um))

    res = minimize(J, np.zeros(3), method="SLSQP", constraints=[{"type": "ineq", "fun": lambda a: -(C @ a)}],
                   options={"ftol": 1e-14, "maxiter": 500})
    return basis @ res.x


def test_rotating_block_in_the_rigid_limit():
    """U- = translation + rotation: the block leaves rigidly, as the 3-unknown problem says."""
    s = make(BLOCK, material=dict(RIGID, rho=1e-4), before={"velocity": [300.0, -1000.0], "angular_velocity": 8.0})
    r = solve(s)
    check_invariants(r)
    expected = rigid_answer(r.problem).reshape(-1, 2)
    np.testing.assert_allclose(r.U_plus, expected, atol=1e-3 * 1000.0)
    # the velocity before really rotates: ω × (x − x_c) at the top corners
    assert r.U_before[-1, 0] == pytest.approx(300.0 - 8.0 * 25.0)


@pytest.mark.slow
def test_previous_damage_field_never_heals_and_is_used(small_bar_solved):
    s = make(SMALL_BAR)
    X = build_mesh(s).nodes
    beta_before = np.where(np.abs(X[:, 0] - 1000.0) < 1.0, 0.0, 1.0)  # a cut through the bar at x = 1000
    r = solve(s, beta_before=beta_before)
    check_invariants(r)
    assert np.all(r.beta_plus <= beta_before)
    assert np.all(r.beta_plus[beta_before == 0.0] == 0.0)
    assert not np.allclose(r.beta_plus, small_bar_solved.beta_plus)  # solve(s) without beta_before


def test_bad_fields_before_are_refused():
    s = make(BLOCK)
    n = build_mesh(s).n_nodes
    with pytest.raises(ValueError, match="values in \\[0, 1\\]"):
        discretize(s, beta_before=np.full(n, 1.5))
    with pytest.raises(ValueError, match="shape"):
        discretize(s, U_before=np.zeros((n, 3)))


@pytest.fixture(scope="module")
def first_collision(tmp_path_factory):
    """A folder with ``first.toml`` (the small bar, one start) and ``one/``, what
    ``percussion run first.toml --out one --quiet`` writes (exit 0)."""
    from percussion.cli import main
    from percussion.scenario import to_toml

    d = tmp_path_factory.mktemp("first")
    first = make(SMALL_BAR, solver={"starts": ["direct"], "q_path": [1.01]})
    (d / "first.toml").write_text(to_toml(first))
    assert main(["run", str(d / "first.toml"), "--out", str(d / "one"), "--quiet"]) == 0
    return d


def copy_of(first_collision, folder):
    """``first.toml`` and ``one/`` of the first collision, copied into ``folder``."""
    import shutil

    shutil.copy(first_collision / "first.toml", folder / "first.toml")
    shutil.copytree(first_collision / "one", folder / "one")


@pytest.mark.slow
def test_successive_collisions_take_the_damage_and_velocity_of_an_earlier_result(first_collision, tmp_path):
    """[before] from = result.vtu of a first collision: its β+ is the damage before the
    second one (and, with from_velocity, its U+ the velocity before)."""
    from percussion.output.vtu import read_vtu
    from percussion.scenario import load

    copy_of(first_collision, tmp_path)
    _, points, _ = read_vtu(tmp_path / "one" / "result.vtu")
    assert points["beta_plus"].min() < 0.5  # the first collision broke the bar

    second = load(tmp_path / "first.toml", ['before.from="one/result.vtu"', "before.from_velocity=true"])
    # the first collision's U+ rebounds on every support: no contact node approaches, so
    # alone it is no collision (refused); a blow on the top face makes it one
    with pytest.raises(ScenarioError, match="no collision: no contact node approaches"):
        solve(second)
    blow = Percussion(segment=((0.0, 200.0), (4000.0, 200.0)), impulse=(0.0, -1.0))
    r = solve(dataclasses.replace(second, percussions=(blow,)))
    check_invariants(r)
    np.testing.assert_array_equal(r.beta_before, np.clip(points["beta_plus"], 0, 1))
    np.testing.assert_array_equal(r.U_before, points["U_plus"])
    assert np.all(r.beta_plus <= r.beta_before)
    # with the damage only, the velocity before is the scenario's rigid fall
    r2 = solve(load(tmp_path / "first.toml", ['before.from="one/result.vtu"']))
    np.testing.assert_allclose(r2.U_before, np.broadcast_to([0.0, -12500.0], r2.U_before.shape))


@pytest.mark.slow
def test_an_earlier_result_on_another_mesh_is_refused(first_collision, tmp_path, capsys):
    from percussion.cli import main

    copy_of(first_collision, tmp_path)
    code = main(["run", str(tmp_path / "first.toml"), "--out", str(tmp_path / "two"), "--quiet",
                 "--set", 'before.from="one/result.vtu"', "--set", "mesh.nx=10"])
    assert code == 2
    assert "is not this scenario's mesh" in capsys.readouterr().err
