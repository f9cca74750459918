"""The built-in scenarios: they load with the paper's values, and coarse versions solve
(energy, constraints, clamps and the impulse balance checked)."""

import dataclasses
import tomllib

import numpy as np
import pytest

from conftest import check_invariants
from percussion import solve
from percussion.post.energy import energy_balance
from percussion.post.fragments import find_fragments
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
    assert builtin_names() == ["falling-bar", "falling-bar-light", "annular-disk", "slab-impact"]


@pytest.mark.parametrize("name", builtin_names())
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


@pytest.fixture(scope="module")
def coarse():
    """Each built-in, coarse, solved once for the tests of this module."""
    return {name: solve(load(name, COARSE[name])) for name in builtin_names()}


@pytest.mark.parametrize("name", builtin_names())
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


def slab_momentum_balance(r):
    """Total momentum after, applied impulse, clamp reaction: each summed over the nodes.

    The clamp reaction ``R`` (the percussion the clamps apply to the body) is the
    residual, on the clamped dofs, of the discrete momentum balance
    ``ρM(U − U-) + MΓ(U + U-) − F + Bᵀ(wΣ) − Dᵀ(|K|p) + Cᵀr_N = R`` (zero on the free
    dofs; SPEC §1, with the constitutive stress of ``solver/kkt.py``). Summed over the
    nodes, the internal and pressure terms vanish (a translation has no strain rate), so
    ``∫ρU+ − ∫ρU- = ΣF + ΣR`` (+ contact percussions, none here).
    """
    p = r.problem
    stress, _ = constitutive_stress(p, r.U, r.beta, r.q, r.stress, 1e-6, p.velocity_scale())
    inertia = p.material.rho * (p.mass @ (r.U - p.U_before))
    internal = p.strain_rate.T @ (p.weights[:, None] * stress).ravel()
    pressure = -(p.mean_divergence.T @ (p.mesh.cell_areas * r.pressure))
    residual = inertia + internal + pressure - p.external_load  # no obstacle: no contact terms
    clamp = np.zeros_like(residual)
    clamp[p.clamped_dofs] = residual[p.clamped_dofs]
    free = np.zeros(residual.size, dtype=bool)
    free[p.free_dofs] = True
    total = lambda f: f.reshape(-1, 2).sum(axis=0)  # noqa: E731
    return total(p.material.rho * (p.mass @ r.U)), total(p.external_load), total(clamp), np.where(free, residual, 0.0)


def test_coarse_slab_clamps_hold_and_the_impulse_balances(coarse):
    r = coarse["slab-impact"]
    x = r.mesh.nodes[:, 0]
    clamped = np.isclose(x, 0.0) | np.isclose(x, 1524.0)
    assert clamped.sum() == 2 * 5
    assert np.all(r.U_plus[clamped] == 0.0)  # exactly
    assert np.all(r.U_before == 0.0)
    momentum, impulse, clamp, free_residual = slab_momentum_balance(r)
    np.testing.assert_allclose(impulse, [0.0, -300.0 * 152.4], rtol=1e-12)  # P × loaded width, per mm of depth
    # ∫ρU+ = applied impulse + clamp reactions (U- = 0, no contact), to the solver's accuracy:
    # what is left over is exactly the momentum residual summed over the free dofs (the
    # internal forces sum to zero), small by the KKT residual
    free_sum = free_residual.reshape(-1, 2).sum(axis=0)
    np.testing.assert_allclose(momentum - impulse - clamp, free_sum, atol=1e-9 * abs(impulse[1]))
    assert r.kkt["momentum"] < 1e-4
    np.testing.assert_allclose(momentum, impulse + clamp, atol=5e-4 * abs(impulse[1]))
    # the clamps push up, and carry part of the blow only: the slab moves down
    assert 0 < clamp[1] < abs(impulse[1]) and momentum[1] < 0
    # each clamp pushes up (the two carry nearly half each: the coarse solution is not exactly symmetric)
    held = np.unique(r.problem.clamped_dofs // 2)
    for side in (held[x[held] < 1.0], held[x[held] > 1523.0]):
        assert 0.4 * clamp[1] < slab_residual_at(r, side)[1] < 0.6 * clamp[1]


def slab_residual_at(r, nodes):
    p = r.problem
    stress, _ = constitutive_stress(p, r.U, r.beta, r.q, r.stress, 1e-6, p.velocity_scale())
    res = (
        p.material.rho * (p.mass @ (r.U - p.U_before))
        + p.strain_rate.T @ (p.weights[:, None] * stress).ravel()
        - p.mean_divergence.T @ (p.mesh.cell_areas * r.pressure)
        - p.external_load
    ).reshape(-1, 2)
    return res[np.unique(nodes)].sum(axis=0)
