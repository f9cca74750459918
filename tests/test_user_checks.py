"""What a new user can get wrong without being told (issue 12): refusals and warnings.

Every refusal is checked through the command line (exit code 2, one line on stderr, the
message's words, nothing written) and every warning through the command line (exit 0,
the warning on stderr and in summary.json's ``warnings``) or, where the solve adds
nothing, on :func:`percussion.discrete.discretize`.

Mutations checked (each made in ``src/``, seen to make the named tests fail, undone):

- ``plausibility.check_collision``: the ``raise`` removed: test_no_approach_is_refused (all),
  test_successive_collision_moving_away_is_refused; the approach sign flipped
  (``-einsum``): test_no_approach_is_refused, test_an_approaching_body_is_accepted;
  ``GRAZING = 0``: test_no_approach_is_refused[grazing within the tolerance];
  ``GRAZING = 1e-2``: test_an_approaching_body_is_accepted[just above the tolerance];
  the percussion/clamp exemption removed: test_no_approach_with_a_percussion_or_clamp_is_accepted;
  the separating-node warning removed: test_some_nodes_separating_is_warned.
- ``plausibility.speed_warning``: ``SLOW = 1e-1`` and ``SLOW = 1e-4``, ``min`` of the scales
  replaced by ``max``: test_the_speed_rule_at_its_thresholds; the 100 mm/s cap removed:
  test_the_tests_cases_are_not_warned[rigid-limit block, lightest] and the thresholds test;
  ``sqrt(w/rho)`` for ``sqrt(4w/rho)``: test_a_speed_in_m_per_s_is_warned_once and the
  thresholds test; ``discrete``: the speed warning not appended:
  test_a_speed_in_m_per_s_is_warned_once.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import BLOCK, SMALL_BAR, make
from test_bad_input import BASE, run_cli, write_scenario

from percussion.discrete import discretize
from percussion.mesh import build_mesh
from percussion.output.vtu import write_vtu
from percussion.plausibility import speed_scales, speed_warning
from percussion.scenario import load


def refused(tmp_path, capsys, text: str, *fragments: str) -> str:
    """Run ``text`` as a scenario file: exit 2, one line, the fragments, nothing written."""
    out = tmp_path / "out"
    capsys.readouterr()
    code, err = run_cli(["run", str(write_scenario(tmp_path, text)), "--out", str(out), "--quiet"], capsys)
    assert code == 2, err
    assert err.startswith("percussion: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in err, f"{fragment!r} not in {err!r}"
    assert not out.exists() or not any(out.iterdir())
    return err


def with_velocity(v: str, text: str = BASE) -> str:
    old = "velocity = [0.0, -1562.5]"
    assert old in text
    return text.replace(old, f"velocity = {v}")


# ------------------------------------------------------------- 1. non-collisions refused


@pytest.mark.parametrize(
    "velocity, fragments",
    [
        pytest.param("[0.0, 1000.0]", ["obstacles[0]: U-·N = -1000 mm/s", "obstacles[1]: U-·N = -1000 mm/s",
                                       "moving away"], id="moving away"),
        pytest.param("[1000.0, 0.0]", ["obstacles[0]: U-·N = 0 mm/s", "sliding or at rest"], id="sliding"),
        pytest.param("[1000.0, -1e-4]", ["U-·N = 0.0001 mm/s", "sliding or at rest"],
                     id="grazing within the tolerance"),
        pytest.param("[0.0, 0.0]", ["obstacles[1]: U-·N = 0 mm/s"], id="at rest"),
    ],
)
def test_no_approach_is_refused(tmp_path, capsys, velocity, fragments):
    refused(tmp_path, capsys, with_velocity(velocity), "scenario.toml: no collision: no contact node approaches",
            "no percussion or clamp acts", "before.velocity", *fragments)


@pytest.mark.parametrize(
    "velocity",
    [pytest.param([0.0, -1562.5], id="falling"), pytest.param([1000.0, -1e-2], id="just above the tolerance")],
)
def test_an_approaching_body_is_accepted(tmp_path, velocity):
    p = discretize(load(write_scenario(tmp_path, with_velocity(str(velocity)))))
    assert p.contact_nodes.size > 0 and not [w for w in p.warnings if "move away" in w]


@pytest.mark.parametrize(
    "extra",
    [
        pytest.param('[[percussions]]\nsegment = [[1000.0, 200.0], [3000.0, 200.0]]\nimpulse = [0.0, -1.0]\n',
                     id="percussion"),
        pytest.param('[[clamped]]\nsegment = [[4000.0, 0.0], [4000.0, 200.0]]\n', id="clamp"),
    ],
)
def test_no_approach_with_a_percussion_or_clamp_is_accepted(tmp_path, extra):
    text = with_velocity("[0.0, 1000.0]").replace("[before]", extra + "\n[before]")
    p = discretize(load(write_scenario(tmp_path, text)))
    assert p.contact_nodes.size > 0


def test_successive_collision_moving_away_is_refused(tmp_path, capsys):
    """``before.from`` with ``from_velocity``: ``U-`` is the earlier ``U+`` (here a rebound
    at +800 mm/s), which moves away from the supports: refused, naming the file."""
    scenario = load(write_scenario(tmp_path, BASE))
    mesh = build_mesh(scenario)
    U = np.tile([0.0, 800.0], (mesh.n_nodes, 1))
    write_vtu(tmp_path / "earlier.vtu", mesh, point_data={"U_plus": U, "beta_plus": np.ones(mesh.n_nodes)})
    text = BASE.replace("[before]\n", '[before]\nfrom = "earlier.vtu"\nfrom_velocity = true\n')
    refused(tmp_path, capsys, text, "no collision", "U-·N = -800 mm/s",
            "the U+ of before.from = 'earlier.vtu' (from_velocity = true)")
    # the same file without from_velocity: U- is before.velocity (falling), accepted
    ok = load(write_scenario(tmp_path, BASE.replace("[before]\n", '[before]\nfrom = "earlier.vtu"\n')))
    assert ok.before.from_velocity is False


def test_some_nodes_separating_is_warned(tmp_path, capsys):
    """The block (floor nodes at x = 0, 16.7, ..., 100) falls at 1000 mm/s turning clockwise
    at 30 rad/s about its centroid x = 50: U-·N = 1000 + 30 (x − 50) is −500 at x = 0
    (separates), 0 at x = 16.7 (grazes) and > 0 beyond (approaches); the warning names the
    obstacle, the count and the speed. Through the command line, the bar turning clockwise
    lifts its left end off obstacles[0]: the warning is on stderr and in summary.json."""
    s = make(BLOCK, before={"velocity": [0.0, -1000.0], "angular_velocity": -30.0})
    warnings = [w for w in discretize(s).warnings if "move away" in w]
    assert len(warnings) == 1 and warnings[0].startswith(
        "obstacles[0]: 1 of 7 contact node(s) move away from it before the collision (U-·N = -500 mm/s")
    # through the command line (the falling bar turning clockwise lifts its left end)
    text = with_velocity("[0.0, -1562.5]\nangular_velocity = -1.2")
    out = tmp_path / "out"
    code, err = run_cli(["run", str(write_scenario(tmp_path, text)), "--out", str(out), "--quiet"], capsys)
    assert code in (0, 3), err
    assert "percussion: warning: obstacles[0]: " in err and "move away from it before the collision" in err
    summary = json.loads((out / "summary.json").read_text())
    assert any(w.startswith("obstacles[0]: ") and "move away" in w for w in summary["warnings"])
    assert not any(w.startswith("obstacles[1]: ") for w in summary["warnings"])


# ------------------------------------------------------------- 2. implausible speeds warned


def test_a_speed_in_m_per_s_is_warned_once(tmp_path, capsys):
    """``[0.5, -1.0]`` meant as m/s is 1.12 mm/s, 1.5e4 times below sqrt(4w/ρ) of the bar:
    warned once, on stderr and in summary.json; the run itself goes on and writes its results
    (exit 0, or 3: at 1 mm/s this bar is at the solver's edge, see test_reliability)."""
    out = tmp_path / "out"
    path = write_scenario(tmp_path, with_velocity("[0.5, -1.0]"))
    code, err = run_cli(["run", str(path), "--out", str(out), "--quiet"], capsys)
    assert code in (0, 3), err
    assert err.count("velocities are in mm/s") == 1, err
    assert "percussion: warning: velocities are in mm/s: before.velocity = [0.5, -1] is 1.12 mm/s" in err
    assert "sqrt(4w/rho) = 1.63e+04" in err and "did you mean m/s (multiply by 1000)?" in err
    summary = json.loads((out / "summary.json").read_text())
    assert sum("velocities are in mm/s" in w for w in summary["warnings"]) == 1


BUILTIN_SPEEDS = {  # built-in: (paper-size h̄, impact speed V: |U-|, or impulse / mass for the slab)
    "falling-bar": (20.0, 12500.0),
    "falling-bar-light": (20.0, 12500.0),
    "annular-disk": (5.0, 25000.0),
    "slab-impact": (3.63, 300.0 * 152.4 / (2.5e-5 * 1524.0 * 152.4)),
}


@pytest.mark.parametrize("name", list(BUILTIN_SPEEDS))
def test_the_builtins_speeds_are_plausible(name):
    """Not even close: each built-in's V is at least 0.2 × its smallest speed scale (the
    warning needs 1e-3 ×), at the paper's element size."""
    h, V = BUILTIN_SPEEDS[name]
    s = load(name)
    assert speed_warning(s.material, h, V, "V") is None
    assert V >= 0.2 * min(speed_scales(s.material, h).values())


@pytest.mark.parametrize(
    "scenario",
    [
        pytest.param(lambda: load("falling-bar"), id="falling-bar (discretized)"),
        pytest.param(lambda: load("falling-bar-light"), id="falling-bar-light (discretized)"),
        pytest.param(lambda: make(BLOCK, material={"rho": 1e-5}), id="rigid-limit block, lightest"),
        pytest.param(lambda: make(BLOCK, material={"rho": 1e-1}), id="rigid-limit block, heaviest"),
        pytest.param(lambda: make(SMALL_BAR), id="small bar"),
        pytest.param(lambda: make(SMALL_BAR, before={"velocity": [0.0, -1000.0]}), id="small bar at 1 m/s"),
    ],
)
def test_the_tests_cases_are_not_warned(scenario):
    assert not [w for w in discretize(scenario()).warnings if "mm/s:" in w]


def test_the_speed_rule_at_its_thresholds():
    """Falling bar material, h̄ = 20: the smallest scale is sqrt(4w/ρ) = 16 330 mm/s, so
    the rule warns below 16.33 mm/s; the lightest rigid-limit block has scales of 6e7 and
    more but V = 150 mm/s is not warned (above 100 mm/s it does not read as m/s)."""
    m = load("falling-bar").material
    assert speed_warning(m, 20.0, 16.0, "V") is not None
    assert speed_warning(m, 20.0, 16.7, "V") is None
    block = make(BLOCK, material={"rho": 1e-5}).material
    assert speed_warning(block, 16.7, 99.0, "V") is not None
    assert speed_warning(block, 16.7, 150.0, "V") is None
    assert speed_warning(m, 20.0, 0.0, "V") is None  # at rest (a percussion): no impact speed
