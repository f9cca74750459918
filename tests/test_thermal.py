"""Temperature after the collision from the dissipated work (issue 15, ``post/thermal.py``,
``docs/thermal.md``).

The independent truths: the energy balance of :mod:`percussion.post.energy` (kinetic
energies before and after, the work of the external percussion), the free energy from
the functional's own terms (``cohesion``, ``damage_gradient``), the rigid rebound (all
the lost kinetic energy goes to the contacts), a by-hand conversion in SI units, and
files written and read back.

Mutations checked (each made in ``src/``, seen to make the named tests fail, undone):

- the terms' heat (``functional.terms``, summed by ``post.thermal.heat``): the damage
  viscosity's ``c [β]²`` times 2; ``(μ/2q)`` as ``(μ/q)`` in the Norton–Hoff term's damage
  drive; the damage gradient's ``(k/2)|grad[β]|²`` times 2 (on the slab, where ``k``
  counts); ``functional.stress_work`` without the Gauss weights; in ``post.thermal.heat``
  the reaction of ``β ≥ 0`` left out, its ``−0.5`` as ``+0.5``:
  test_heat_balances_the_dissipated_energy.
- ``post.thermal._contact_heat``: the reaction work left out:
  test_a_heavy_block_that_stops_turns_its_kinetic_energy_into_contact_heat (the bar and
  the light bar rebound: ``r_N = 0``); the contact term's facet heat put on cell 0:
  test_a_rigid_rebound_heats_only_the_contacts (the facet heat itself: test_terms).
- ``post.thermal.temperature``: ``contact_share`` ignored (always 1):
  test_the_contact_share_splits_the_contact_heat, test_heat_balances_the_dissipated_energy;
  ``rho`` left out: test_the_heat_capacity_in_si_units; ``heat_capacity ** 1.0`` as
  ``heat_capacity ** 0.5``: test_doubling_the_heat_capacity_halves_the_rise.
- ``post.thermal.thermal_summary``: ``damaged`` from the cell mean instead of its
  lowest node: test_a_fracture_heats_the_damaged_bands.
- ``scenario.schema``: the ``_CLOSED_UNIT`` rule of ``contact_share`` removed, the
  ``_POSITIVE`` rule of ``heat_capacity`` removed: test_bad_thermal_input_is_refused;
  ``optional=True`` removed from ``[thermal]`` (an empty table is read): same test
  (``[thermal]`` requires heat_capacity is then asked of every scenario) and
  test_without_a_thermal_table_nothing_changes.
- ``scenario.toml_io.to_dict``: the optional table written when absent:
  test_without_a_thermal_table_nothing_changes.
- ``api._state_from_result``: ``T_plus`` not read (``T_before`` None):
  test_the_temperature_carries_over; the both-given check off: the same test.
- ``output.report.write_outputs``: ``T_rise`` not written, ``temperature.png`` not
  drawn: test_the_outputs.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from conftest import BLOCK, make
from test_outputs_units import numeric_leaves

import percussion
from percussion.cli import main
from percussion.functional import cohesion, damage_gradient
from percussion.output.report import summary, write_outputs
from percussion.output.units import FIELD_UNITS, unit_of
from percussion.output.vtu import read_vtu, write_vtu
from percussion.post.energy import energy_balance
from percussion.post.thermal import temperature
from percussion.scenario import Thermal, load, to_toml

CONCRETE = 880.0  # J/(kg K), a typical specific heat of concrete
C = CONCRETE * 1e6  # mm^2/(s^2 K)
ONE_START = 'solver.starts=["continuation"]'
BAR = ["mesh.nx=50", "mesh.ny=5", ONE_START, f"thermal.heat_capacity={C}"]  # 12.5 m/s: fractures
SLAB = ["mesh.size=38.1", ONE_START, f"thermal.heat_capacity={C}"]  # 40 x 4, clamped, struck
LIGHT = ["mesh.nx=50", "mesh.ny=5", ONE_START, "before.velocity=[0,-6250]", f"thermal.heat_capacity={C}"]


@pytest.fixture(scope="module")
def bar():
    return percussion.solve(load("falling-bar", BAR))


@pytest.fixture(scope="module")
def slab():
    return percussion.solve(load("slab-impact", SLAB))


@pytest.fixture(scope="module")
def light():
    """The light bar at 6.25 m/s: a rigid rebound, no damage."""
    return percussion.solve(load("falling-bar-light", LIGHT))


@pytest.fixture(scope="module")
def bar_dir(bar, tmp_path_factory):
    out = tmp_path_factory.mktemp("thermal") / "bar"
    return out, write_outputs(bar, out)["summary"]


def areas(result):
    return result.mesh.cell_areas


def heat_in_body(result, temp):
    """``∫ρC(T+ − T-)`` from the temperature field."""
    return result.problem.material.rho * temp.thermal.heat_capacity * float(temp.T_rise @ areas(result))


@pytest.mark.parametrize("case", ["bar", "slab"])
def test_heat_balances_the_dissipated_energy(case, request):
    """``∫ρC(T+ − T-)`` + the contact heat that goes into the obstacles + the energy stored
    in the broken bonds ``[∫Ψ]`` = ``K- + W_ext − K+``, the dissipated energy of the
    balance (to the balance's own accuracy)."""
    result = request.getfixturevalue(case)
    p = result.problem
    assert result.beta.min() == 0.0  # both break: the damage terms count
    temp = temperature(result, result.scenario.thermal)
    e = energy_balance(result)
    dissipated = e["kinetic_energy_before"] + e["external_work"] - e["kinetic_energy_after"]
    # Ψ = w(1 − β) + (k/2)|grad β|²: half the functional's 2w(1 − β) and k|grad β|²
    stored = 0.5 * (cohesion(p, result.beta) - cohesion(p, p.beta_before)
                    + damage_gradient(p, result.beta) - damage_gradient(p, p.beta_before))
    out = (1.0 - temp.thermal.contact_share) * e["dissipated_contact"]
    scale = e["kinetic_energy_before"] + abs(e["external_work"])
    tolerance = abs(e["relative_discrepancy"]) + 1e-9
    assert stored > (0.01 * dissipated if case == "bar" else 0)  # the broken bonds' energy is not heat
    assert heat_in_body(result, temp) + out + stored == pytest.approx(dissipated, abs=tolerance * scale)
    check = summary(result, temp=temp)["thermal"]["check"]
    assert abs(check["relative_discrepancy"]) <= 1e-9
    assert check["stored_energy_change"] == pytest.approx(stored, rel=1e-12)
    # the second law cell by cell: no cell cools
    assert temp.T_rise.min() >= -1e-9 * temp.T_rise.max()
    if case == "slab":  # no obstacle: all the heat is volume heat, and W_ext − K+ pays for it
        assert e["dissipated_contact"] == 0.0 and e["external_work"] > 0


def test_a_rigid_rebound_heats_only_the_contacts(light):
    """No damage, ``U+`` rigid: the volume dissipates nothing, all the kinetic energy lost
    goes into the contacts, and only the cells on the contact facets warm up."""
    assert light.beta.min() == 1.0
    share = 0.5
    temp = temperature(light, Thermal(C, contact_share=share))
    mesh = light.mesh
    touching = np.zeros(mesh.n_cells, dtype=bool)
    bottom = mesh.cell_centroids[:, 1] < mesh.h  # the bottom row, over the supports' x ranges
    for o in light.scenario.obstacles:
        (x0, _), (x1, _) = o.segment
        x = mesh.nodes[mesh.cells][:, :, 0]
        touching |= bottom & (x.min(axis=1) >= x0 - 1e-9) & (x.max(axis=1) <= x1 + 1e-9)
    assert touching.sum() == 6  # 2 cells of 80 mm on each 160 mm support
    lost = light.kinetic_energy_before - light.kinetic_energy_after
    rise = temp.T_rise
    assert rise[~touching].max() <= 1e-6 * rise[touching].min()
    into = light.problem.material.rho * C * float(rise[touching] @ areas(light)[touching])
    assert into == pytest.approx(share * lost, rel=1e-6)


def test_a_heavy_block_that_stops_turns_its_kinetic_energy_into_contact_heat():
    """The rigid-limit block (SPEC §1) with ``m = 500 > λs A = 100`` stops on the floor
    (``U+ = 0``): all of ``K-`` is dissipated at the contact, ``λs V² A / 2`` by the
    ``λs`` term and the rest by the non-interpenetration reaction ``r_N``; with
    ``contact_share = 1`` it all heats the bottom row of cells, and nothing else."""
    block = percussion.solve(make(BLOCK, material={"rho": 0.1}, thermal={"heat_capacity": C, "contact_share": 1.0}))
    assert np.abs(block.U).max() <= 1e-6 * 1000.0
    temp = temperature(block, block.scenario.thermal)
    K = block.kinetic_energy_before
    lambda_s_part = 0.5 * 1.0 * 1000.0**2 * 100.0  # λs |U-|² A / 2 with U+ = 0
    assert lambda_s_part < 0.5 * K  # the reaction r_N carries most of it
    assert temp.heat.contact.sum() == pytest.approx(K, rel=1e-6)
    bottom = block.mesh.cell_centroids[:, 1] < 50.0 / 3
    assert heat_in_body(block, temp) == pytest.approx(K, rel=1e-6)
    assert temp.T_rise[~bottom].max() <= 1e-6 * temp.T_rise[bottom].min()


def test_the_contact_share_splits_the_contact_heat(light):
    hot = temperature(light, Thermal(C, contact_share=1.0))
    none = temperature(light, Thermal(C, contact_share=0.0))
    assert heat_in_body(light, none) <= 1e-6 * heat_in_body(light, hot)
    contact = energy_balance(light)["dissipated_contact"]
    assert heat_in_body(light, hot) - heat_in_body(light, none) == pytest.approx(contact, rel=1e-12)


def test_a_fracture_heats_the_damaged_bands(bar):
    """The heat of the volume is released where the bar breaks: the hottest cell is in a
    band (a node with β+ = 0), and most of the heat in the few cells that touch damage."""
    temp = temperature(bar, Thermal(C, contact_share=0.0))  # the volume heat alone
    low = bar.beta[bar.mesh.cells].min(axis=1)
    damaged = low < 0.5
    hottest = int(np.argmax(temp.T_rise))
    assert low[hottest] == 0.0
    heat = temp.T_rise * areas(bar)
    in_bands = heat[damaged].sum() / heat.sum()
    area_of_bands = areas(bar)[damaged].sum() / areas(bar).sum()
    assert in_bands > 0.8 and in_bands > 2 * area_of_bands
    s = summary(bar, temp=temp)["thermal"]
    assert s["hottest"]["damaged"] and "damaged band" in s["hottest"]["where"]
    assert s["hot_region"]["damaged_fraction"] >= 0.5 and "damaged band" in s["hot_region"]["where"]
    lo, hi = np.array(s["hot_region"]["bounding_box"])
    assert np.all(lo <= bar.mesh.cell_centroids[hottest]) and np.all(bar.mesh.cell_centroids[hottest] <= hi)


def test_doubling_the_heat_capacity_halves_the_rise(bar):
    once = temperature(bar, Thermal(C))
    twice = temperature(bar, Thermal(2 * C))
    np.testing.assert_allclose(twice.T_rise, 0.5 * once.T_rise, rtol=1e-12, atol=0)
    assert np.allclose(twice.T_plus - twice.T_before, twice.T_rise)


def test_the_heat_capacity_in_si_units(bar):
    """``C[mm²/(s²K)] = 1e6 C[J/(kg K)]``, by hand in SI: a cell's heat ``Q`` (N mm per mm
    of depth) in a 1 mm thick slice is ``Q·1e-3`` J in ``|K|·1e-9`` m³ of density
    ``ρ·1e12`` kg/m³ (``ρ`` in N s²/mm⁴ = tonne/mm³)."""
    temp = temperature(bar, Thermal(C))
    h = temp.heat
    Q = h.volume + 0.5 * h.contact
    K = int(np.argmax(Q))
    joules = Q[K] * 1e-3
    kilograms = bar.problem.material.rho * 1e12 * areas(bar)[K] * 1e-9
    assert temp.T_rise[K] == pytest.approx(joules / (kilograms * CONCRETE), rel=1e-12)


def strip_times(obj):
    if isinstance(obj, dict):
        return {k: strip_times(v) for k, v in obj.items() if k not in ("wall_time_s", "time_s", "t")}
    if isinstance(obj, list):
        return [strip_times(v) for v in obj]
    return obj


@pytest.mark.slow
def test_without_a_thermal_table_nothing_changes(slab, tmp_path):
    """No ``[thermal]``: the same solution, the same summary without ``thermal``, no
    ``T_plus``/``T_rise`` and no temperature.png; the TOML writer leaves the table out
    and writes it back when present."""
    plain = dataclasses.replace(load("slab-impact", SLAB[:-1]), thermal=None)  # the built-in has [thermal]
    assert plain.thermal is None and "[thermal]" not in to_toml(plain)
    result = percussion.solve(plain)
    np.testing.assert_array_equal(result.U, slab.U)
    without, with_ = summary(result), summary(slab)
    assert "thermal" not in without and "thermal" not in without["parameters"]
    assert set(with_) - set(without) == {"thermal"}
    with_["parameters"].pop("thermal")
    del with_["thermal"]
    assert strip_times(with_) == strip_times(without)
    write_outputs(result, tmp_path / "plain")
    assert not (tmp_path / "plain" / "temperature.png").exists()
    _, _, cells = read_vtu(tmp_path / "plain" / "result.vtu")
    assert "T_plus" not in cells and "T_rise" not in cells
    # the writer round-trips a table that is there
    text = to_toml(slab.scenario)
    assert "[thermal]" in text
    (tmp_path / "again.toml").write_text(text)
    assert load(tmp_path / "again.toml").thermal == slab.scenario.thermal == Thermal(C)


def test_the_outputs(bar, bar_dir):
    out, s = bar_dir
    temp = temperature(bar, bar.scenario.thermal)
    _, _, cells = read_vtu(out / "result.vtu")
    np.testing.assert_allclose(cells["T_plus"], temp.T_plus, rtol=1e-12)
    np.testing.assert_allclose(cells["T_rise"], temp.T_rise, rtol=1e-12, atol=1e-14)
    assert (out / "temperature.png").stat().st_size > 10_000
    t = s["thermal"]
    assert t["T_rise"]["max"] == pytest.approx(temp.T_rise.max())
    assert t["T_rise"]["mean"] == pytest.approx(float(temp.T_rise @ areas(bar)) / areas(bar).sum())
    assert t["T_plus"]["max"] == pytest.approx(Thermal.DEFAULT_TEMPERATURE + temp.T_rise.max())
    assert t["hottest"]["T_rise"] == t["T_rise"]["max"]
    assert json.loads((out / "summary.json").read_text())["thermal"]["check"] == t["check"]
    missing = sorted({p for p, _ in numeric_leaves({"thermal": t, "parameters": s["parameters"]})
                      if unit_of(p) is None})
    assert missing == []
    assert unit_of("thermal.T_rise.max") == "K" and unit_of("parameters.thermal.heat_capacity").startswith("mm^2/(s^2*K)")
    assert FIELD_UNITS["T_plus"] == "K"


@pytest.mark.parametrize(
    "sets, named",
    [
        (["thermal.heat_capacity=-880"], "thermal.heat_capacity = -880 is out of range"),
        (["thermal.heat_capacity=0"], "thermal.heat_capacity = 0 is out of range"),
        ([f"thermal.heat_capacity={C}", "thermal.contact_share=2"], "thermal.contact_share = 2 is out of range"),
        ([f"thermal.heat_capacity={C}", "thermal.temperature_before=-5"], "absolute temperature"),
        ([f"thermal.heat_capacity={C}", "thermal.capacity=1"], "unknown key thermal.capacity"),
        (['thermal.heat_capacity="880"'], "thermal.heat_capacity"),
    ],
)
def test_bad_thermal_input_is_refused(sets, named, capsys, tmp_path):
    args = ["run", "falling-bar", "--out", str(tmp_path / "out"), "--quiet"]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_the_temperature_carries_over(bar, bar_dir, tmp_path, capsys):
    """Successive collisions: the earlier result's ``T_plus`` is the temperature before
    (``before.from``), the heat of the second collision adds to it; without a ``T_plus``
    in the earlier file the uniform ``temperature_before`` is used; both given: refused."""
    out, _ = bar_dir
    first = temperature(bar, bar.scenario.thermal)
    scenario = load("falling-bar", BAR + [f"before.from={out / 'result.vtu'}", "before.velocity=[0,-3000]"])
    second = percussion.solve(scenario)
    np.testing.assert_allclose(second.T_before, first.T_plus, rtol=1e-12)
    s = summary(second)["thermal"]
    assert s["T_before"]["max"] == pytest.approx(first.T_plus.max())
    assert abs(s["check"]["relative_discrepancy"]) <= 1e-9
    again = temperature(second, scenario.thermal, second.T_before)
    np.testing.assert_allclose(again.T_plus - first.T_plus, again.T_rise, atol=1e-12)
    # an earlier file with a known T_plus (and one without)
    mesh = bar.mesh
    known = 300.0 + np.arange(mesh.n_cells) / mesh.n_cells
    write_vtu(tmp_path / "known.vtu", mesh, point_data={"beta_plus": np.ones(mesh.n_nodes)},
              cell_data={"T_plus": known})
    write_vtu(tmp_path / "plain.vtu", mesh, point_data={"beta_plus": np.ones(mesh.n_nodes)})
    slow = BAR + ["before.velocity=[0,-1000]"]
    carried = percussion.solve(load("falling-bar", slow + [f"before.from={tmp_path / 'known.vtu'}"]))
    np.testing.assert_array_equal(carried.T_before, known)
    assert summary(carried)["thermal"]["T_before"]["min"] == 300.0
    uniform = percussion.solve(load("falling-bar", slow + [f"before.from={tmp_path / 'plain.vtu'}",
                                                           "thermal.temperature_before=280"]))
    assert uniform.T_before is None and summary(uniform)["thermal"]["T_before"]["max"] == 280.0
    args = ["run", "falling-bar", "--out", str(tmp_path / "both"), "--quiet"]
    for item in slow + [f"before.from={tmp_path / 'known.vtu'}", "thermal.temperature_before=280"]:
        args += ["--set", item]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "thermal.temperature_before = 280 and the earlier result's T_plus are both given" in err
    assert "Traceback" not in err


def test_thermal_table_is_data_only():
    """Lower stages never import higher ones: post.thermal uses result, mesh, functional,
    scenario and post.energy only."""
    import ast
    import inspect

    import percussion.post.thermal as thermal

    tree = ast.parse(inspect.getsource(thermal))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not any(m.startswith(("output", "cli", "api", "solver")) for m in imported)
