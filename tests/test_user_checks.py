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
- ``discrete`` contact mass: ``lambda_n`` for the tangential block too, and ``lambda_n``,
  ``lambda_t`` swapped: test_oblique_impact_on_an_anisotropic_floor (three of four),
  test_lambda_s_is_the_isotropic_shorthand; ``checks._check_contact_form``: the both-given
  check removed: test_contact_forms_refused[lambda_s and lambda_n]; the half-given check
  removed: test_contact_forms_refused[lambda_n without ..., lambda_t without ...];
  ``overrides._drop_replaced_contact_form`` not dropping ``lambda_s``:
  test_anisotropic_obstacles_round_trip_and_override.
- ``post.regime.fragment_motions``: the at-rest exception dropped (``and not at_rest``):
  test_a_piece_that_is_not_rigid_deforms; ``DEFORMS = 0.9`` and ``DEFORMS = 0.01``, the
  residual test off (``deforms = False``): test_a_piece_that_is_not_rigid_deforms (and the
  no-obstacle case for 0.9 and off); the tangential part ignored (``moving = False``):
  test_motion_by_normal_and_tangential_parts[sliding to the right]; ``t`` flipped: three
  of its cases; the range over two nodes only: test_a_piece_that_is_not_rigid_deforms.
- ``api._state_from_result``: the missing-file check off:
  test_before_from_a_missing_file_is_refused; ``SystemExit`` not caught:
  test_before_from_that_is_not_a_vtu_is_refused; ``checks``: the damage/from pair check
  off: test_before_damage_with_before_from_is_refused (and the --set case);
  ``toml_io.to_dict`` keeping ``damage`` with ``from``, ``overrides._drop_replaced_damage``
  not dropping it: test_set_before_from_replaces_the_files_damage.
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


@pytest.mark.slow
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


@pytest.mark.slow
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


# ------------------------------------------------------------- 3. anisotropic contact


def oblique(lambda_n, lambda_t, rho=1e-3):
    """The rigid-limit block of test_solver (100 x 50, m = 5000 ρ, A = 100) hitting the
    floor at U- = [500, −1000] with normal and tangential contact constants."""
    obstacle = {k: v for k, v in BLOCK["obstacles"][0].items() if k != "lambda_s"}
    obstacle.update(lambda_n=lambda_n, lambda_t=lambda_t)
    return make(BLOCK, material={"rho": rho, "mu": 1e4, "lambda": 0.0, "q": 1.0, "w": 1e12},
                obstacles=[obstacle], before={"velocity": [500.0, -1000.0]})


def rigid_oblique(lambda_n, lambda_t, rho=1e-3):
    """``(u, v, ω)``, by hand: the rigid motion ``(u, v) + ω e_z × (x − x_c)`` minimizing
    ``m/2 ((u − a)² + (v + V)²) + I/2 ω² + ∫_bottom λn/2 (U_y − V)² + λt/2 (U_x + a)²`` with
    ``U_y ≥ 0`` on the floor (``a = 500``, ``V = 1000`` mm/s; the block is 100 × 50, centroid
    (50, 25): on the bottom ``U_x = u + 25 ω``, ``U_y = v + ω ξ``, ``ξ ∈ [−50, 50]``;
    ``m = 5000 ρ``, ``I = m (100² + 50²)/12``, ``A = 100``). With ``λt = 0`` nothing turns
    the block and this is the rigid-limit formula per component: ``u = a`` (it slides on),
    ``v = V max(0, (λn A − m)/(λn A + m))``; with ``λt > 0`` the tangential term's torque
    spins it too. Solved exactly by enumerating the active sets of ``v ± 50 ω ≥ 0``."""
    m, A, a, V = rho * 5000.0, 100.0, 500.0, 1000.0
    inertia = m * (100.0**2 + 50.0**2) / 12.0
    # J = ½ xᵀ H x − bᵀ x + const, x = (u, v, ω)
    H = np.array([
        [m + lambda_t * A, 0.0, 25.0 * lambda_t * A],
        [0.0, m + lambda_n * A, 0.0],
        [25.0 * lambda_t * A, 0.0, inertia + lambda_n * A**3 / 12.0 + 625.0 * lambda_t * A],
    ])
    b = np.array([m * a - lambda_t * A * a, -m * V + lambda_n * A * V, -25.0 * lambda_t * A * a])
    G = np.array([[0.0, 1.0, -50.0], [0.0, 1.0, 50.0]])  # G x ≥ 0
    for active in ([], [0], [1], [0, 1]):
        k = len(active)
        K = np.block([[H, -G[active].T], [G[active], np.zeros((k, k))]])
        sol = np.linalg.solve(K, np.concatenate([b, np.zeros(k)]))
        x, mult = sol[:3], sol[3:]
        if np.all(G @ x >= -1e-9 * V) and np.all(mult >= -1e-12):
            return x
    raise AssertionError("no active set")


@pytest.mark.parametrize(
    "lambda_n, lambda_t",
    [
        pytest.param(1.0, 0.0, id="lambda_t = 0: it slides on"),
        pytest.param(1.0, 1.0, id="lambda_n = lambda_t: the tangential part reverses too"),
        pytest.param(1.0, 0.02, id="lambda_t A < m: slowed, not reversed"),
        pytest.param(0.02, 1.0, id="lambda_n A < m: stops on the floor, reverses along it"),
    ],
)
def test_oblique_impact_on_an_anisotropic_floor(lambda_n, lambda_t):
    from percussion import solve

    r = solve(oblique(lambda_n, lambda_t))
    assert r.converged
    u, v, omega = rigid_oblique(lambda_n, lambda_t)
    d = r.mesh.nodes - [50.0, 25.0]
    expected = np.column_stack([u - omega * d[:, 1], v + omega * d[:, 0]])
    np.testing.assert_allclose(r.U_plus, expected, rtol=0, atol=1e-6 * 1000.0)
    if lambda_t == 0.0:  # the rigid-limit formula, per component
        np.testing.assert_allclose(r.U_plus, np.broadcast_to([500.0, 1000.0 * max(0.0, (lambda_n * 100 - 5) / (
            lambda_n * 100 + 5))], r.U_plus.shape), atol=1e-6 * 1000.0)
    else:  # the tangential velocity at the contact reverses (or slows)
        assert u + 25.0 * omega < 500.0 * (1 - 1e-3)
    # J of the rigid motion by hand: each square integrated over the body and the bottom
    m, A, a, V, inertia = 5.0, 100.0, 500.0, 1000.0, 5.0 * (100.0**2 + 50.0**2) / 12.0
    J = (m / 2 * ((u - a) ** 2 + (v + V) ** 2) + inertia / 2 * omega**2
         + lambda_n / 2 * (A * (v - V) ** 2 + omega**2 * A**3 / 12) + lambda_t / 2 * A * (u + 25 * omega + a) ** 2)
    assert r.objective == pytest.approx(J, rel=1e-8, abs=2 * 1e12 * 5000.0 * np.finfo(float).eps)


def test_lambda_s_is_the_isotropic_shorthand():
    """lambda_s = 0.7 and lambda_n = lambda_t = 0.7 assemble the same contact mass, and
    on an inclined obstacle (normal [0.6, 0.8]) the anisotropic blocks are
    λn n nᵀ + λt (I − n nᵀ) times the facet mass."""
    iso = discretize(make(BLOCK, obstacles=[dict(BLOCK["obstacles"][0], lambda_s=0.7)]))
    split = discretize(oblique(0.7, 0.7))
    assert (iso.contact_mass != split.contact_mass).nnz == 0
    n = np.array([0.0, 1.0])
    for ln, lt in [(2.0, 0.0), (0.0, 3.0), (2.0, 3.0)]:
        p = discretize(oblique(ln, lt))
        M = p.contact_mass.toarray()
        scalar = discretize(oblique(1.0, 1.0)).contact_mass.toarray()[0::2, 0::2]
        block = ln * np.outer(n, n) + lt * (np.eye(2) - np.outer(n, n))
        np.testing.assert_allclose(M, np.kron(scalar, block), atol=1e-12)


@pytest.mark.parametrize(
    "replace, fragments",
    [
        pytest.param(("lambda_s = 100.0", "lambda_s = 100.0\nlambda_n = 5.0"),
                     ["obstacles[0].lambda_s = 100.0 and obstacles[0].lambda_n = 5.0 are both given",
                      "give either lambda_s (isotropic contact) or lambda_n and lambda_t", "not both"],
                     id="lambda_s and lambda_n"),
        pytest.param(("lambda_s = 100.0", "lambda_n = 5.0"),
                     ["obstacles[0].lambda_t is missing: obstacles[0].lambda_n = 5.0 needs lambda_t as well"],
                     id="lambda_n without lambda_t"),
        pytest.param(("lambda_s = 100.0", "lambda_t = 5.0"),
                     ["obstacles[0].lambda_n is missing: obstacles[0].lambda_t = 5.0 needs lambda_n as well"],
                     id="lambda_t without lambda_n"),
        pytest.param(("lambda_s = 100.0\n", ""),
                     ["obstacles[0].lambda_s is missing: each [[obstacles]] needs a contact constant"],
                     id="no contact constant"),
        pytest.param(("lambda_s = 100.0", "lambda_n = 5.0\nlambda_t = -1.0"),
                     ["obstacles[0].lambda_t = -1.0 is out of range: lambda_t must be >= 0"], id="lambda_t < 0"),
    ],
)
def test_contact_forms_refused(tmp_path, capsys, replace, fragments):
    refused(tmp_path, capsys, BASE.replace(*replace, 1), *fragments)


def test_anisotropic_obstacles_round_trip_and_override(tmp_path):
    """to_toml writes the form given and load reads it back equal; --set lambda_n and
    lambda_t replace a file's lambda_s (and --set lambda_s a file's lambda_n, lambda_t)."""
    from percussion.scenario import to_dict, to_toml

    s = load("falling-bar", ["obstacles.lambda_n=100", "obstacles.lambda_t=0"])
    assert [(o.lambda_s, o.lambda_n, o.lambda_t) for o in s.obstacles] == [(None, 100.0, 0.0)] * 3
    assert "lambda_s" not in to_dict(s)["obstacles"][0]
    (tmp_path / "s.toml").write_text(to_toml(s))
    back = load(tmp_path / "s.toml")
    assert back.obstacles == s.obstacles
    again = load(tmp_path / "s.toml", ["obstacles[1].lambda_s=20"])
    assert (again.obstacles[1].lambda_s, again.obstacles[1].lambda_n, again.obstacles[1].lambda_t) == (20.0, None, None)
    assert again.obstacles[0].lambda_n == 100.0


# ------------------------------------------------------------- 4. motion labels


def motions_of(U, scenario=None):
    """fragment_motions of one sound piece, the block of conftest on its floor, with
    ``U+`` made by hand (the reference speed is max |U-| = 1000 mm/s)."""
    from types import SimpleNamespace

    from percussion.pieces import find_fragments
    from percussion.post.regime import fragment_motions

    s = make(BLOCK) if scenario is None else scenario
    p = discretize(s)
    U = np.broadcast_to(np.asarray(U, dtype=float), (p.n_nodes, 2)) if np.ndim(U) == 1 else U
    result = SimpleNamespace(mesh=p.mesh, U_plus=U, scenario=s, problem=p)
    fragments, _ = find_fragments(p.mesh, np.ones(p.n_nodes), U)
    return fragments, fragment_motions(result, fragments)


@pytest.mark.parametrize(
    "U, motion, vt",
    [
        pytest.param([0.0, 5.0], "stops on the obstacle", 0.0, id="still (0.5 % of V)"),
        pytest.param([300.0, 5.0], "slides", -300.0, id="sliding to the right"),
        pytest.param([-400.0, 800.0], "rebounds", 400.0, id="rebounds moving left"),
        pytest.param([0.0, 800.0], "rebounds", 0.0, id="rebounds straight"),
        pytest.param([50.0, -300.0], "moves toward", -50.0, id="into the floor"),
    ],
)
def test_motion_by_normal_and_tangential_parts(U, motion, vt):
    """Floor normal n = (0, 1), t = (−1, 0); a part is still at 1 % of 1000 mm/s."""
    _, (m,) = motions_of(U)
    assert m["motion"] == motion
    assert m["normal_velocity"] == pytest.approx(U[1]) and m["tangential_velocity"] == pytest.approx(vt)
    assert m["normal_velocity_range"] is None


def test_a_piece_that_is_not_rigid_deforms():
    """A bent block (U+_y = 800 − 0.6 (x − 50)², 800 mm/s at mid-span, −700 at the ends):
    its rigid-fit residual is above 0.2, so it "deforms", with the range of its normal
    velocity over its nodes and no single normal velocity; the same bend scaled down to
    a residual below 0.2 (over a rebound) keeps the rigid label."""
    s = make(BLOCK)
    x = discretize(s).mesh.nodes[:, 0]
    bend = 0.6 * (x - 50.0) ** 2
    fragments, (m,) = motions_of(np.column_stack([np.zeros_like(x), 800.0 - bend]))
    assert fragments[0].residual > 0.2
    assert m["motion"] == "deforms" and m["normal_velocity"] is None and m["tangential_velocity"] is None
    assert m["normal_velocity_range"] == pytest.approx([800.0 - 0.6 * 2500.0, 800.0])
    fragments, (m,) = motions_of(np.column_stack([np.zeros_like(x), 800.0 - 0.05 * bend]))
    assert 0.0 < fragments[0].residual < 0.2 and m["motion"] == "rebounds"
    # the same bend scaled down below the still speed (1 % of 1000 mm/s) everywhere: the
    # residual, relative to U+, is as large, but a piece at rest does not deform
    fragments, (m,) = motions_of(np.column_stack([np.zeros_like(x), 0.005 * (800.0 - bend)]))
    assert fragments[0].residual > 0.2 and m["motion"] == "stops on the obstacle"


def test_a_deforming_piece_without_obstacles_gets_its_speed_range():
    s = make(BLOCK, obstacles=[], clamped=[{"segment": [[0.0, 0.0], [0.0, 50.0]]}],
             before={"velocity": [0.0, -1000.0]})
    x = discretize(s).mesh.nodes[:, 0]
    _, (m,) = motions_of(np.column_stack([np.zeros_like(x), -10.0 * x]), s)  # 0 at the clamp, −1000 at the tip
    assert m["motion"] == "deforms" and m["speed_range"] == pytest.approx([0.0, 1000.0])


# ------------------------------------------------------------- 5. small ones


def test_version(capsys):
    from percussion import __version__
    from percussion.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out == f"percussion {__version__}\n"


def test_before_from_a_missing_file_is_refused(tmp_path, capsys):
    text = BASE.replace("[before]\n", '[before]\nfrom = "results/none/result.vtu"\n')
    refused(tmp_path, capsys, text, "scenario.toml: before.from = 'results/none/result.vtu': ",
            "result.vtu does not exist (before.from is relative to the scenario file's folder")


def test_before_from_that_is_not_a_vtu_is_refused(tmp_path, capsys):
    (tmp_path / "notes.vtu").write_text("not a mesh")
    text = BASE.replace("[before]\n", '[before]\nfrom = "notes.vtu"\n')
    refused(tmp_path, capsys, text, "before.from = 'notes.vtu': cannot read the earlier result")


def test_before_damage_with_before_from_is_refused(tmp_path, capsys):
    text = BASE.replace("[before]\n", '[before]\nfrom = "earlier.vtu"\ndamage = 0.8\n')
    refused(tmp_path, capsys, text,
            "scenario.toml: before.damage = 0.8 and before.from = \"earlier.vtu\" are both given: with before.from "
            "the damage before is the earlier result's beta+; remove one")


def test_set_before_from_replaces_the_files_damage(tmp_path):
    """The built-ins say damage = 1.0: --set before.from=... drops it (as --set mesh.size
    drops nx, ny) and to_toml leaves it out, so the file reads back; --set of both is refused."""
    from percussion.scenario import ScenarioError, to_toml

    s = load("falling-bar", ['before.from="one/result.vtu"'])
    assert s.before.from_result == "one/result.vtu"
    (tmp_path / "s.toml").write_text(to_toml(s))
    assert "damage = " not in (tmp_path / "s.toml").read_text().split("[before]")[1].split("[")[0]
    assert load(tmp_path / "s.toml").before == s.before
    with pytest.raises(ScenarioError, match="before.damage = 0.5 and before.from"):
        load("falling-bar", ['before.from="one/result.vtu"', "before.damage=0.5"])
