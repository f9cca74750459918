"""Scenario files: the built-in, round trips, ``--set`` overrides and the error messages."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import pytest

from conftest import BAR_MATERIAL_TOML

from percussion.mesh import build_mesh, contact_nodes, nodes_on_segment, rectangle, validate_against_mesh
from percussion.scenario import (
    Obstacle,
    Scenario,
    ScenarioError,
    builtin_names,
    builtin_text,
    from_dict,
    load,
    to_dict,
    to_toml,
)

# A small bar (400 x 20 mm, 20 x 2 cells) resting on one support under its left end.
BASE = f"""\
name = "bar"

[geometry]
kind = "rectangle"
length = 400.0
height = 20.0

[mesh]
nx = 20
ny = 2

{BAR_MATERIAL_TOML}
[[obstacles]]
segment = [[0.0, 0.0], [40.0, 0.0]]
normal = [0.0, 1.0]
lambda_s = 100.0

[before]
velocity = [0.0, -12500.0]

[solver]
q_path = [2.0, 1.5, 1.01]
"""

OBSTACLE = """\
[[obstacles]]
segment = [[0.0, 0.0], [40.0, 0.0]]
normal = [0.0, 1.0]
lambda_s = 100.0
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    return path


def mesh_of(s: Scenario):
    g = s.geometry
    return rectangle(g.length, g.height, s.mesh.nx, s.mesh.ny, origin=g.origin)


def unbased(s: Scenario) -> Scenario:
    return dataclasses.replace(s, base_dir=None)


# ------------------------------------------------------------------------ the built-in


def test_builtin_falling_bar_has_the_paper_values():
    s = load("falling-bar")
    assert "falling-bar" in builtin_names()
    assert s.name == "falling-bar"
    g = s.geometry
    assert (g.kind, g.length, g.height, g.origin, g.file) == ("rectangle", 4000.0, 200.0, (0.0, 0.0), None)
    assert (s.mesh.nx, s.mesh.ny) == (200, 10)
    m = s.material
    assert (m.rho, m.mu, m.lam, m.r, m.q, m.c, m.k, m.w) == (3e-5, 500.0, 100.0, 0.5, 1.01, 1000.0, 0.1, 2000.0)
    assert [o.segment for o in s.obstacles] == [
        ((0.0, 0.0), (160.0, 0.0)),
        ((1920.0, 0.0), (2080.0, 0.0)),
        ((3840.0, 0.0), (4000.0, 0.0)),
    ]
    assert all(o.normal == (0.0, 1.0) and o.lambda_s == 100.0 and o.gap == 0.0 for o in s.obstacles)
    assert s.clamped == () and s.percussions == ()
    assert (s.before.velocity, s.before.angular_velocity, s.before.damage) == ((0.0, -12500.0), 0.0, 1.0)
    assert s.solver.q_path == (2.0, 1.5, 1.2, 1.1, 1.05, 1.01)
    assert (s.solver.tolerance, s.solver.max_iterations) == (1e-6, 60)
    assert s.source == "falling-bar.toml"


def test_builtin_text_is_the_commented_file():
    text = builtin_text("falling-bar")
    assert "# " in text and "mm" in text
    assert from_dict(tomllib.loads(text)) == unbased(load("falling-bar"))


def test_builtin_fits_its_mesh():
    s = load("falling-bar")
    mesh = mesh_of(s)
    validate_against_mesh(s, mesh)
    assert contact_nodes(mesh, s.obstacles[0]).tolist() == list(range(9))  # x = 0, 20, ..., 160
    assert [contact_nodes(mesh, o).size for o in s.obstacles] == [9, 9, 9]


@pytest.mark.parametrize(
    ("source", "fragment"),
    [
        ("falling-barr", "unknown scenario 'falling-barr': it is neither a built-in nor a file"),
        ("falling-barr", "did you mean 'falling-bar'?"),
        ("nosuch", "built-ins: falling-bar"),
        ("missing/file.toml", "scenario file 'missing/file.toml' does not exist; built-ins: falling-bar"),
    ],
)
def test_unknown_source_lists_the_builtins(source, fragment):
    with pytest.raises(ScenarioError) as err:
        load(source)
    assert fragment in str(err.value)


def test_unknown_builtin_text():
    with pytest.raises(ScenarioError, match="built-ins: falling-bar"):
        builtin_text("nosuch")


# ------------------------------------------------------------------------- round trips


def rich_dict() -> dict:
    """Every section, awkward floats, a non-unit normal, a quoted and non-ASCII name."""
    d = to_dict(load("falling-bar"))
    d["name"] = 'bar "β" \\ test'
    d["material"]["rho"] = 1 / 3
    d["obstacles"][1]["normal"] = [3, 4]
    d["obstacles"][1]["gap"] = 0.1 + 0.2
    d["clamped"] = [{"segment": [[0, 200], [40, 200]]}]
    d["percussions"] = [{"segment": [[0, 0], [0, 200]], "impulse": [1e-7, -2.5e12]}]
    d["before"]["angular_velocity"] = -0.7
    return d


def plain_types(value) -> bool:
    if isinstance(value, dict):
        return all(isinstance(k, str) and plain_types(v) for k, v in value.items())
    if isinstance(value, list):
        return all(plain_types(v) for v in value)
    return isinstance(value, (str, int, float))


def test_dict_round_trip():
    for s in (load("falling-bar"), from_dict(rich_dict())):
        d = to_dict(s)
        assert plain_types(d) and "base_dir" not in d
        json.dumps(d)
        assert from_dict(d) == unbased(s)
        assert from_dict(json.loads(json.dumps(d))) == unbased(s)


def test_toml_round_trip(tmp_path):
    for s in (load("falling-bar"), from_dict(rich_dict())):
        path = write(tmp_path, to_toml(s))
        assert unbased(load(path)) == unbased(s)
        assert to_toml(load(path)) == to_toml(s)


def test_mesh_kind_round_trip_and_relative_file(tmp_path):
    import meshio

    m = rectangle(2.0, 1.0, 2, 1)
    meshio.write(tmp_path / "body.vtu", meshio.Mesh(m.nodes, [("quad", m.cells)]))
    text = BASE.replace('kind = "rectangle"\nlength = 400.0\nheight = 20.0', 'kind = "mesh"\nfile = "body.vtu"')
    text = text.replace("nx = 20\nny = 2\n", "")
    s = load(write(tmp_path, text))
    assert s.base_dir == tmp_path.resolve()
    assert build_mesh(s).n_cells == 2
    assert "length" not in to_dict(s)["geometry"] and to_dict(s)["mesh"] == {}
    assert from_dict(to_dict(s), base_dir=tmp_path) == s


# --------------------------------------------------------------- conversion, defaults


def test_defaults_and_conversions(tmp_path):
    text = BASE.replace("rho = 3e-5", "rho = 1").replace("nx = 20", "nx = 20.0").replace("q = 1.01", "q = 1.2")
    text = text.replace("normal = [0.0, 1.0]", "normal = [0, 2]")
    text = text.replace("[before]\nvelocity = [0.0, -12500.0]\n\n[solver]\nq_path = [2.0, 1.5, 1.01]\n", "")
    s = load(write(tmp_path, text))
    assert type(s.material.rho) is float and s.material.rho == 1.0
    assert type(s.mesh.nx) is int and s.mesh.nx == 20
    assert s.obstacles[0].normal == (0.0, 1.0)
    assert s.obstacles[0].gap == 0.0
    assert s.before == type(s.before)()
    assert s.solver.q_path == (2.0, 1.5, 1.2)  # the default path, cut off at q
    tilted = from_dict({**to_dict(s), "obstacles": [{**to_dict(s)["obstacles"][0], "normal": [3, 4]}]})
    assert tilted.obstacles[0].normal == (0.6, 0.8)


# -------------------------------------------------------------------------- overrides


def test_overrides():
    s = load(
        "falling-bar",
        [
            "material.rho=3e-6",
            "before.velocity=[0,-6250]",
            "solver.q_path=[2,1.5,1.01]",
            "mesh.nx=50",
            "obstacles[1].lambda_s=20",
            "name=my run",
            "geometry.origin = [1, 2]",
        ],
    )
    assert s.material.rho == 3e-6
    assert s.before.velocity == (0.0, -6250.0)
    assert s.solver.q_path == (2.0, 1.5, 1.01)
    assert s.mesh.nx == 50
    assert [o.lambda_s for o in s.obstacles] == [100.0, 20.0, 100.0]
    assert s.name == "my run"
    assert s.geometry.origin == (1.0, 2.0)


def test_override_all_obstacles_and_order():
    s = load("falling-bar", ["obstacles.lambda_s=20", "obstacles[2].gap=1.5", "obstacles.gap=0.5", "mesh.ny=4"])
    assert [o.lambda_s for o in s.obstacles] == [20.0, 20.0, 20.0]
    assert [o.gap for o in s.obstacles] == [0.5, 0.5, 0.5]
    assert s.mesh.ny == 4


def test_override_adds_a_missing_table(tmp_path):
    text = BASE.replace("[before]\nvelocity = [0.0, -12500.0]\n", "")
    s = load(write(tmp_path, text), ["before.damage=0.5", 'name="quoted name"'])
    assert s.before.damage == 0.5 and s.name == "quoted name"


# --------------------------------------------------------------------- the mesh checks


def test_nodes_on_segment():
    mesh = rectangle(4.0, 2.0, 4, 2)  # nodes j * 5 + i
    assert nodes_on_segment(mesh, ((0.0, 0.0), (4.0, 0.0))).tolist() == [0, 1, 2, 3, 4]
    assert nodes_on_segment(mesh, ((4.0, 2.0), (1.0, 2.0))).tolist() == [11, 12, 13, 14]
    assert nodes_on_segment(mesh, ((0.0, 1.0), (4.0, 1.0))).tolist() == [5, 9]  # interior nodes do not count
    assert nodes_on_segment(mesh, ((0.0, -0.1), (4.0, -0.1))).size == 0
    assert nodes_on_segment(mesh, ((0.0, -0.1), (4.0, -0.1)), tol=0.1 + 1e-12).tolist() == [0, 1, 2, 3, 4]


def test_contact_nodes_and_gap():
    mesh = rectangle(4.0, 2.0, 4, 2)
    below = ((0.0, -1.0), (2.0, -1.0))
    assert contact_nodes(mesh, Obstacle(below, (0.0, 1.0), 1.0, gap=1.0)).tolist() == [0, 1, 2]
    assert contact_nodes(mesh, Obstacle(below, (0.0, 1.0), 1.0, gap=0.5)).size == 0
    assert contact_nodes(mesh, Obstacle(below, (0.0, 1.0), 1.0, gap=5.0)).tolist() == [0, 1, 2, 5, 10, 11, 12]
    wall = ((4.0, 0.0), (4.0, 2.0))
    assert contact_nodes(mesh, Obstacle(wall, (-1.0, 0.0), 1.0)).tolist() == [4, 9, 14]


# ------------------------------------------------------------------ malformed scenarios

CLAMP_INSIDE = "\n[[clamped]]\nsegment = [[0.0, 10.0], [400.0, 10.0]]\n"
PERCUSSION_ON_A_NODE = "\n[[percussions]]\nsegment = [[0.0, 0.0], [5.0, 0.0]]\nimpulse = [0.0, -1.0]\n"


def case(name: str, old: str, new: str, *fragments: str, overrides: tuple[str, ...] = ()):
    """A scenario made by replacing ``old`` with ``new`` in BASE (and applying ``overrides``),
    and the fragments its error message must contain."""
    return pytest.param(old, new, overrides, fragments, id=name)


MALFORMED = [
    case(
        "unknown key",
        "lambda_s = 100.0",
        "lambda = 100.0",
        "unknown key obstacles[0].lambda",
        "did you mean 'lambda_s'?",
    ),
    case("unknown table", "[before]", "[befor]", "unknown key befor", "did you mean 'before'?"),
    case("negative rho", "rho = 3e-5", "rho = -1.0", "material.rho = -1.0 is out of range: rho must be > 0"),
    case(
        "q too large",
        "q = 1.01",
        "q = 2.5",
        "scenario.toml: material.q = 2.5 is out of range: q must be in [1, 2]",
    ),
    case("q too small", "q = 1.01", "q = 0.9", "material.q = 0.9 is out of range: q must be in [1, 2]"),
    case("r = 1", "r = 0.5", "r = 1", "material.r = 1 is out of range: r must be in (0, 1)"),
    case("r = 0", "r = 0.5", "r = 0.0", "material.r = 0.0 is out of range: r must be in (0, 1)"),
    case(
        "negative lambda",
        "lambda = 100.0",
        "lambda = -5.0",
        "material.lambda = -5.0 is out of range: lambda must be >= 0",
    ),
    case(
        "negative lambda_s",
        "lambda_s = 100.0",
        "lambda_s = -1",
        "obstacles[0].lambda_s = -1 is out of range: lambda_s must be >= 0",
    ),
    case(
        "negative gap",
        "lambda_s = 100.0",
        "lambda_s = 100.0\ngap = -0.5",
        "obstacles[0].gap = -0.5 is out of range: gap must be >= 0",
    ),
    case(
        "missing material key",
        "w = 2000.0\n",
        "",
        "material.w is missing: [material] requires rho, mu, lambda, r, q, c, k, w",
    ),
    case("missing name", 'name = "bar"\n', "", "name is missing"),
    case(
        "string for number",
        "mu = 500.0",
        'mu = "500"',
        'material.mu = "500" has the wrong type: expected a number, got a string',
    ),
    case(
        "bool for float",
        "rho = 3e-5",
        "rho = true",
        "material.rho = true has the wrong type: expected a number, got a boolean",
    ),
    case(
        "not finite",
        "rho = 3e-5",
        "rho = inf",
        "material.rho = inf is not finite: rho must be a finite number",
    ),
    case(
        "wrong vector length",
        "velocity = [0.0, -12500.0]",
        "velocity = [0.0, -1.0, 0.0]",
        "before.velocity = [0.0, -1.0, 0.0] has the wrong shape: expected [x, y] (2 numbers), got 3 entries",
    ),
    case(
        "nested list shape",
        "[40.0, 0.0]]",
        "[40.0]]",
        "obstacles[0].segment[1] = [40.0] has the wrong shape: expected [x, y] (2 numbers), got 1 entry",
    ),
    case(
        "zero normal",
        "normal = [0.0, 1.0]",
        "normal = [0.0, 0.0]",
        "obstacles[0].normal = [0.0, 0.0] is the zero vector",
    ),
    case(
        "degenerate segment",
        "[40.0, 0.0]]",
        "[0.0, 0.0]]",
        "obstacles[0].segment = [[0.0, 0.0], [0.0, 0.0]] is degenerate: its two endpoints must be distinct",
    ),
    case(
        "q_path not ending at q",
        "q_path = [2.0, 1.5, 1.01]",
        "q_path = [2.0, 1.5]",
        "solver.q_path = [2.0, 1.5] ends at 1.5, not at material.q = 1.01",
        "e.g. solver.q_path = [2.0, 1.5, 1.01]",
    ),
    case(
        "q_path increasing",
        "q_path = [2.0, 1.5, 1.01]",
        "q_path = [1.5, 2.0, 1.01]",
        "solver.q_path = [1.5, 2.0, 1.01] increases at entry 1 (1.5 -> 2.0): q_path must be non-increasing",
    ),
    case(
        "q_path entry out of range",
        "q_path = [2.0, 1.5, 1.01]",
        "q_path = [2.5, 1.01]",
        "solver.q_path[0] = 2.5 is out of range: q_path entries must be in [1, 2]",
    ),
    case("q_path empty", "q_path = [2.0, 1.5, 1.01]", "q_path = []", "solver.q_path = [] is empty"),
    case(
        "tolerance zero",
        "[solver]",
        "[solver]\ntolerance = 0.0",
        "solver.tolerance = 0.0 is out of range: tolerance must be > 0",
    ),
    case(
        "max_iterations zero",
        "[solver]",
        "[solver]\nmax_iterations = 0",
        "solver.max_iterations = 0 is out of range: max_iterations must be >= 1",
    ),
    case(
        "damage above 1",
        "[before]",
        "[before]\ndamage = 1.5",
        "before.damage = 1.5 is out of range: damage must be in [0, 1]",
    ),
    case("nx = 0", "nx = 20", "nx = 0", "mesh.nx = 0 is out of range: nx must be >= 1"),
    case(
        "nx = 2.5",
        "nx = 20",
        "nx = 2.5",
        "mesh.nx = 2.5 has the wrong type: expected an integer, got a float",
    ),
    case(
        "bool for int",
        "ny = 2",
        "ny = true",
        "mesh.ny = true has the wrong type: expected an integer, got a boolean",
    ),
    case(
        "zero length",
        "length = 400.0",
        "length = 0.0",
        "geometry.length = 0.0 is out of range: length must be > 0",
    ),
    case(
        "rectangle without height",
        "height = 20.0\n",
        "",
        'geometry.height is missing: it is required when geometry.kind = "rectangle"',
    ),
    case(
        "TOML syntax error",
        "rho = 3e-5",
        "rho = = 3e-5",
        "scenario.toml: TOML syntax error: Invalid value (at line 13, column 7)",
    ),
    case(
        "unknown kind",
        'kind = "rectangle"',
        'kind = "anulus"',
        'geometry.kind = "anulus" is not a known kind: kind must be "rectangle", "mesh", "annulus" or "box"; did you mean \'annulus\'?',
    ),
    case(
        "mesh kind without file",
        'kind = "rectangle"',
        'kind = "mesh"',
        'geometry.file is missing: it is required when geometry.kind = "mesh"',
    ),
    case(
        "table for array of tables",
        "[[obstacles]]",
        "[obstacles]",
        "obstacles = {",
        "expected an array of tables ([[obstacles]]), got a table",
    ),
    case(
        "obstacle not touching",
        "segment = [[0.0, 0.0], [40.0, 0.0]]",
        "segment = [[0.0, -5.0], [40.0, -5.0]]",
        "obstacles[0] (segment [[0.0, -5.0], [40.0, -5.0]], normal [0.0, 1.0], gap 0.0)",
        "touches no boundary node of the body; increase its gap or move it",
        "nearest boundary node is 5 mm away",
    ),
    case(
        "obstacle normal away from body",
        "normal = [0.0, 1.0]",
        "normal = [0.0, -1.0]",
        "obstacles[0].normal = [0.0, -1.0] points away from the body",
        "flip it to [0.0, 1.0]",
    ),
    case("no obstacle and no percussion", OBSTACLE, "", "scenario.toml: nothing stops or strikes the body"),
    case(
        "clamp off the boundary",
        "[before]",
        CLAMP_INSIDE + "[before]",
        "clamped[0] (segment [[0.0, 10.0], [400.0, 10.0]]) covers no boundary facet of the body",
    ),
    case(
        "percussion on a single node",
        "[before]",
        PERCUSSION_ON_A_NODE + "[before]",
        "percussions[0] (segment [[0.0, 0.0], [5.0, 0.0]]) covers no boundary facet",
    ),
    case(
        "bad override key",
        "",
        "",
        "--set material.rhoo=1: unknown key material.rhoo; did you mean 'rho'?",
        overrides=("material.rhoo=1",),
    ),
    case(
        "bad override table",
        "",
        "",
        "unknown key materail; did you mean 'material'?",
        overrides=("materail.rho=1",),
    ),
    case(
        "bad override value",
        "",
        "",
        "--set material.rho=abc: 'abc' is not a valid value",
        overrides=("material.rho=abc",),
    ),
    case(
        "override without value",
        "",
        "",
        "--set material.rho: expected KEY=VALUE",
        overrides=("material.rho",),
    ),
    case(
        "override index out of range",
        "",
        "",
        "obstacles[3] does not exist: ",
        "has 1 [[obstacles]]",
        overrides=("obstacles[3].gap=1",),
    ),
    case(
        "override index on a table",
        "",
        "",
        "material is not an array of tables",
        overrides=("material[0].rho=1",),
    ),
    case(
        "override out of range",
        "",
        "",
        "material.q = 2.5 is out of range: q must be in [1, 2] (from --set material.q=2.5)",
        overrides=("material.q=2.5",),
    ),
    case(
        "override on every obstacle",
        "",
        "",
        "obstacles[0].lambda_s = -3 is out of range",
        "(from --set obstacles.lambda_s=-3)",
        overrides=("obstacles.lambda_s=-3",),
    ),
]


@pytest.mark.parametrize(("old", "new", "overrides", "fragments"), MALFORMED)
def test_malformed_scenario(tmp_path, old, new, overrides, fragments):
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ScenarioError) as err:
        s = load(path, overrides)
        validate_against_mesh(s, mesh_of(s))
    message = str(err.value)
    for fragment in fragments:
        assert fragment in message, message
    assert "\n" not in message


def test_base_scenario_is_valid(tmp_path):
    s = load(write(tmp_path, BASE))
    validate_against_mesh(s, mesh_of(s))
    assert s.source.endswith("scenario.toml") and s.base_dir == tmp_path.resolve()


def test_from_dict_names_its_source():
    d = to_dict(load("falling-bar"))
    d["material"]["q"] = 2.5
    with pytest.raises(ScenarioError, match=r"^<dict>: material\.q = 2\.5 is out of range: q must be in \[1, 2\]$"):
        from_dict(d)
    with pytest.raises(ScenarioError, match=r"^mine\.toml: material\.q"):
        from_dict(d, source="mine.toml")
