"""The temperature by default: every built-in scenario has a ``[thermal]`` table with the
heat capacity of concrete, so ``percussion run`` writes ``temperature.png`` and
``summary.json → thermal``; the hottest cell of a symmetric body is named with its mirror.

The independent truths: the unit conversion by hand (1 J/(kg K) = 1e6 mm²/(s² K)), the
energy balance in SI units (the heat per kilogram over 880 J/(kg K) is the mean rise),
and the mirror symmetry of the bar.

Mutations checked (each made in ``src/``, seen to make the named tests fail, undone):

- ``scenarios/falling-bar.toml``: ``heat_capacity = 8.8e5`` (J/(kg K) × 1e3, a wrong
  conversion): test_every_builtin_has_the_heat_capacity_of_concrete,
  test_the_default_run_writes_the_temperature; the ``[thermal]`` table removed: both;
- ``output.report.hottest_cells``: ``1 − HOTTEST_TIE`` as ``1 + HOTTEST_TIE`` (no tie):
  test_the_hottest_cells_tie_to_rounding, test_the_default_run_writes_the_temperature;
  the hottest not put first: test_the_hottest_cells_tie_to_rounding;
- ``output.report.summary``: ``tied`` from ``hot[:]`` (the hottest named twice):
  test_the_default_run_writes_the_temperature;
- ``post.thermal.temperature``: ``rho`` left out of ``ρC|K|``:
  test_the_default_run_writes_the_temperature.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from percussion.cli import main
from percussion.output.report import HOTTEST_TIE, hottest_cells
from percussion.output.units import unit_of
from percussion.scenario import ScenarioError, Thermal, builtin_names, builtin_text, load

CONCRETE = 880.0  # J/(kg K): concrete, stone mix, at 300 K (Incropera et al., Table A.3)
MM2_PER_M2 = 1e6  # 1 J/(kg K) = 1 m²/(s² K) = 1e6 mm²/(s² K)


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_has_the_heat_capacity_of_concrete(name):
    s = load(name)
    assert s.thermal == Thermal(heat_capacity=CONCRETE * MM2_PER_M2)  # the default T- and contact share
    assert s.thermal.uniform_temperature_before == 293.15 and s.thermal.contact_share == 0.5
    text = builtin_text(name)
    assert tomllib.loads(text)["thermal"] == {"heat_capacity": 8.8e8}
    assert "880 J/(kg K)" in text and "Incropera" in text and "Table A.3" in text  # the value and its source


def test_the_hottest_cells_tie_to_rounding():
    rise = np.array([1.0, 3.0, 3.0 * (1 - 0.1 * HOTTEST_TIE), 2.0, 3.0 * (1 - 10 * HOTTEST_TIE)])
    assert hottest_cells(rise).tolist() == [1, 2]
    assert hottest_cells(rise[::-1]).tolist() == [3, 2]  # the largest first, then the others by index
    assert hottest_cells(np.array([0.5, 3.0, 1.0, 3.0, 3.0])).tolist() == [1, 3, 4]  # exact ties: by index
    assert hottest_cells(np.zeros(3)).tolist() == [0]  # nothing warms: one cell
    assert unit_of("thermal.hottest.tied[].centroid") == "mm" and unit_of("thermal.hottest.tied[].cell")


def test_a_thermal_table_requires_the_heat_capacity(tmp_path, capsys):
    """A scenario with a ``[thermal]`` table must give ``heat_capacity`` (docs/thermal.md)."""
    text = builtin_text("falling-bar").replace("heat_capacity = 8.8e8", "contact_share = 0.5")
    path = tmp_path / "bar.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=r"thermal.heat_capacity is missing: \[thermal\] requires heat_capacity"):
        load(path)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "thermal.heat_capacity is missing" in capsys.readouterr().err and not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """``percussion run`` with no scenario (the default, falling-bar) on 40 mm elements
    (100 × 5), 12.5 m/s: it breaks."""
    out = tmp_path_factory.mktemp("default") / "out"
    code = main(["run", "--out", str(out), "--quiet", "--set", "mesh.size=40"])
    return code, out, json.loads((out / "summary.json").read_text())


@pytest.mark.slow
def test_the_default_run_writes_the_temperature(default_run):
    code, out, s = default_run
    assert code == 0 and s["scenario"] == "falling-bar"
    assert (out / "temperature.png").stat().st_size > 10_000
    t = s["thermal"]
    assert t["heat_capacity"] == 8.8e8
    # by hand in SI: the heat that stays in the bar per kilogram, over 880 J/(kg K), is the mean rise.
    # Energies are N mm per mm of depth, the mass per mm of depth is rho × area (tonne/mm):
    # N mm / tonne = 1e-3 J / 1e3 kg = 1e-6 J/kg.
    rho, area = 3e-5, 4000.0 * 200.0
    dissipated = s["kinetic_energy_before"] - s["kinetic_energy_after"]  # no external percussion
    heat = dissipated - t["stored_energy_change"]["total"] - t["heat"]["contact_into_obstacles"]
    per_kg = 1e-6 * heat / (rho * area)
    assert t["T_rise"]["mean"] == pytest.approx(per_kg / CONCRETE, rel=1e-6)
    assert 0.01 < t["T_rise"]["mean"] < 0.1  # K: a small rise (78 J/kg of kinetic energy at 12.5 m/s)
    assert t["T_rise"]["max"] > 5 * t["T_rise"]["mean"]  # concentrated in the bands
    # the bar is symmetric about x = 2000: the hottest cell's mirror is as hot, and named with it
    hottest = t["hottest"]
    (x, y), = [hottest["centroid"]]
    assert [c["centroid"] for c in hottest["tied"]] == [pytest.approx([4000.0 - x, y], abs=1e-9)]
    assert hottest["damaged"] and not hottest["at_contact"]
