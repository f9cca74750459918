"""The built-in scenarios: they load with the paper's values, and coarse versions solve
(energy, constraints, clamps and the impulse balance checked).

The impulse balances were checked against these mutations (each made in ``src/``, a
scratch copy, seen to fail, undone): ``discrete``: contact mass with ``2 λs``
(test_coarse_bar_impulse_balances, both); ``operators``: mass matrix × 1.01 (both bars
and the slab); ``operators.facet_load``: ``0.6 ℓ`` per node instead of ``ℓ/2`` (the
slab)."""

import dataclasses
import tomllib

import numpy as np
import pytest

import by_hand
from conftest import check_invariants
from percussion import solve
from percussion.post.energy import energy_balance
from percussion.pieces import find_fragments
from percussion.post.regime import fragment_motions
from percussion.mesh import build_mesh, contact_nodes
from percussion.scenario import builtin_names, builtin_text, from_dict, load, to_dict, to_toml
from percussion.solver.kkt import constitutive_stress

PAPER = {  # SPEC §4, as printed
    "falling-bar": {"rho": 3e-5, "mu": 500.0, "lambda": 100.0, "c": 1000.0, "w": 2000.0},
    "falling-bar-light": {"rho": 3e-6, "mu": 500.0, "lambda": 100.0, "c": 1000.0, "w": 2000.0},
    "annular-disk": {"rho": 3e-6, "mu": 80.0, "lambda": 10.0, "c": 1000.0, "w": 10.0},
    "slab-impact": {"rho": 2.5e-5, "mu": 500.0, "lambda": 10.0, "c": 3000.0, "w": 10.0},
}

# coarse versions for CI: a few hundred cells, a short q path
FAST = ["solver.q_path=[2.0, 1.2, 1.01]"]
COARSE = {
    "falling-bar": ["mesh.size=80", *FAST],  # 50 x 3 cells: the supports fall on nodes
    "falling-bar-light": ["mesh.size=80", *FAST],
    "annular-disk": ["mesh.size=50", *FAST],  # 4 x 52 cells
    "slab-impact": ["mesh.size=38.1", *FAST],  # 40 x 4 cells
}


def unbased(s):
    return dataclasses.replace(s, base_dir=None)


def test_the_builtins_are_the_papers_in_its_order():
    # then the others sorted: the 3-D ones (tests/test_scenario_3d.py) and the calibrated bars (issue 14;
    # their values are checked in tests/test_calibrate.py)
    assert builtin_names() == ["falling-bar", "falling-bar-light", "annular-disk", "slab-impact",
                               "corner-impact", "falling-bar-3d", "falling-bar-calibrated",
                               "falling-bar-light-calibrated"]


@pytest.mark.parametrize("name", list(PAPER))
def test_every_builtin_loads_round_trips_and_has_the_printed_values(name, tmp_path):
    s = load(name)
    assert s.name == name and s.source == f"{name}.toml"
    m = to_dict(s)["material"]
    assert {k: m[k] for k in PAPER[name]} == PAPER[name]
    assert (m["r"], m["q"], m["k"]) == (0.5, 1.01, 0.1)
    assert from_dict(tomllib.loads(builtin_text(name))) == unbased(s)  # the commented file is the scenario
    path = tmp_path / "again.toml"
    path.write_text(to_toml(s))
    assert to_dict(load(path)) == to_dict(s)
    assert "#" in builtin_text(name)  # commented


def test_paper_size_meshes():
    """The element counts the files state: 2,000 (bars), 20,160 (ring), 17,640 (slab)."""
    bar, light = load("falling-bar"), load("falling-bar-light")
    assert (bar.mesh.nx, bar.mesh.ny) == (light.mesh.nx, light.mesh.ny) == (200, 10)
    slab = load("slab-impact")
    assert slab.mesh.divisions(slab.geometry.length, slab.geometry.height) == (420, 42)
    from percussion.mesh import annulus_divisions

    g, size = load("annular-disk").geometry, load("annular-disk").mesh.size
    assert annulus_divisions(g.inner_radius, g.outer_radius, size) == (40, 504)


def test_light_bar_is_the_heavy_bar_ten_times_lighter():
    heavy, light = to_dict(load("falling-bar")), to_dict(load("falling-bar-light"))
    assert light["material"].pop("rho") * 10 == pytest.approx(heavy["material"].pop("rho"))
    assert light.pop("name") == "falling-bar-light" and heavy.pop("name") == "falling-bar"
    assert light == heavy


def test_ring_contact_is_the_bottom_arc():
    s = load("annular-disk", ["mesh.size=20"])
    mesh = build_mesh(s)
    touching = contact_nodes(mesh, s.obstacles[0])
    centre, radius = np.asarray(s.geometry.center), s.geometry.outer_radius
    angle = np.degrees(np.arctan2(*(mesh.nodes[touching] - centre).T[::-1]))
    assert touching.size == 5 and np.all(np.abs(angle + 90.0) < 8.2)  # within acos(1 - 5/500)
    assert np.allclose(np.hypot(*(mesh.nodes[touching] - centre).T), radius)


# the coarse built-ins whose solve (default starts and moves) takes more than 1.5 s of CPU
SLOW = {"falling-bar", "slab-impact"}


def coarse_names(names):
    """``names`` as parameters, those of SLOW marked slow."""
    return [pytest.param(name, marks=pytest.mark.slow) if name in SLOW else name for name in names]


class Solved(dict):
    """The coarse built-ins by name, each solved on first use."""

    def __missing__(self, name):
        self[name] = result = solve(load(name, COARSE[name]))
        return result


@pytest.fixture(scope="module")
def coarse():
    """Each built-in, coarse, solved once for the tests of this module (when first asked for)."""
    return Solved()


@pytest.mark.parametrize("name", coarse_names(PAPER))
def test_coarse_builtin_solves_with_energy_and_constraints(coarse, name):
    r = coarse[name]
    assert r.mesh.n_cells <= 250
    check_invariants(r)
    assert r.converged
    e = energy_balance(r)
    assert abs(e["relative_discrepancy"]) < 1e-4


def test_coarse_ring_contact_rebounds(coarse):
    """The contact arc rebounds almost elastically: λs × contact length ≫ mass (rigid limit)."""
    r = coarse["annular-disk"]
    touching = r.problem.contact_nodes
    assert touching.size == 3 and np.all(r.U_plus[touching, 1] > 0.99 * 25000.0)
    assert r.beta_plus.min() < 0.5  # it breaks above the contact


def test_coarse_light_bar_rebounds_whole(coarse):
    """SPEC §5: the light bar rebounds whole at 12.5 m/s, on all three supports."""
    r = coarse["falling-bar-light"]
    fragments, _ = find_fragments(r.mesh, r.beta_plus, r.U_plus)
    (motion,) = fragment_motions(r, fragments)
    assert motion["touches_obstacles"] == [0, 1, 2] and motion["motion"] == "rebounds"
    assert not motion["rotates"] and motion["normal_velocity"] == pytest.approx(12500.0, rel=1e-3)
    assert motion["contact_normal_velocity"] == pytest.approx(12500.0, rel=1e-3)


@pytest.mark.parametrize("name", coarse_names(["falling-bar", "falling-bar-light"]))
def test_coarse_bar_impulse_balances(coarse, name):
    """Change of momentum = percussion of the obstacles (tests/by_hand.py: the momentum
    and the ``λs`` part by hand from U±, the reactions from the solver's multipliers)."""
    r = coarse[name]
    change, external, obstacles = by_hand.impulse_balance(r)
    assert np.all(external == 0.0)
    momentum_before = r.problem.material.rho * by_hand.integral(r.mesh.nodes, r.mesh.cells, np.abs(r.U_before[:, 1]))
    assert change[1] > 0.9 * momentum_before  # stopped, and partly sent back up
    np.testing.assert_allclose(change, obstacles, rtol=0, atol=1e-6 * momentum_before)


def clamp_reaction(r, nodes):
    """The percussion the clamps apply to the body at ``nodes``, summed: the clamped dofs'
    part of the discrete momentum balance
    ``ρM(U − U-) + Bᵀ(wΣ) − Dᵀ(|K|p) − F`` (SPEC §1, the constitutive stress of
    ``solver/kkt.py``; no obstacle here). Clamps are the one percussion with no multiplier
    of its own: this is the stress that the clamped nodes carry."""
    p = r.problem
    stress, _ = constitutive_stress(p, r.U, r.beta, r.q, r.stress, 1e-6, p.velocity_scale())
    res = (
        p.material.rho * (p.mass @ (r.U - p.U_before))
        + p.strain_rate.T @ (p.weights[:, None] * stress).ravel()
        - p.mean_divergence.T @ (p.mesh.cell_areas * r.pressure)
        - p.external_load
    ).reshape(-1, 2)
    return res[np.unique(nodes)].sum(axis=0)


@pytest.mark.slow
def test_coarse_slab_clamps_hold_and_the_impulse_balances(coarse):
    """Momentum after (by hand) = the blow (``P ×`` the struck width, by hand) + the clamp
    reactions: the free nodes are in equilibrium, summed, to the solver's accuracy."""
    r = coarse["slab-impact"]
    x = r.mesh.nodes[:, 0]
    clamped = np.isclose(x, 0.0) | np.isclose(x, 1524.0)
    assert clamped.sum() == 2 * 5
    assert np.all(r.U_plus[clamped] == 0.0)  # exactly
    assert np.all(r.U_before == 0.0)
    change, impulse, obstacles = by_hand.impulse_balance(r)
    np.testing.assert_allclose(impulse, [0.0, -300.0 * 152.4], rtol=1e-12)  # P × loaded width, per mm of depth
    assert np.all(obstacles == 0.0)
    held = np.unique(r.problem.clamped_dofs // 2)
    clamp = clamp_reaction(r, held)
    assert r.kkt["momentum"] < 1e-4
    np.testing.assert_allclose(change, impulse + clamp, atol=5e-4 * abs(impulse[1]))
    # the clamps push up, and carry part of the blow only: the slab moves down
    assert 0 < clamp[1] < abs(impulse[1]) and change[1] < 0
    # each clamp pushes up (the two carry nearly half each: the coarse solution is not exactly symmetric)
    for side in (held[x[held] < 1.0], held[x[held] > 1523.0]):
        assert 0.4 * clamp[1] < clamp_reaction(r, side)[1] < 0.6 * clamp[1]
