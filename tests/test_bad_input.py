"""Bad input through the command line: exit code 2, one clear message, nothing written.

Every case is a malformed scenario file (or mesh file, ``--set`` override, ``--restart``
checkpoint) run with ``percussion run PATH --out DIR --quiet``. The messages themselves
are unit-tested in test_scenario.py; here each case checks what a user sees: the exit
code, a message on stderr naming the key and the rule (no traceback), and an output
folder that stays empty (no summary.json, result.vtu or checkpoint to mistake for a
result). The mesh checks behind the mesh-file cases are tested directly at the end.
"""

from __future__ import annotations

import json
from pathlib import Path

import meshio
import numpy as np
import pytest

from conftest import BAR_MATERIAL_TOML, BAR_OBSTACLES_TOML

from percussion.cli import main
from percussion.mesh import MeshError, from_arrays, read, rectangle

# A 4000 x 200 mm bar, 20 x 2 cells, on three supports (it rebounds whole: a valid run).
GEOMETRY = """\
[geometry]
kind = "rectangle"
length = 4000.0
height = 200.0

[mesh]
nx = 20
ny = 2
"""

MESH_FILE_GEOMETRY = """\
[geometry]
kind = "mesh"
file = "body.vtu"
"""

OBSTACLES = BAR_OBSTACLES_TOML

BASE = f"""\
name = "bar"

{GEOMETRY}
{BAR_MATERIAL_TOML}
{OBSTACLES}
[before]
velocity = [0.0, -1562.5]

[solver]
q_path = [2.0, 1.01]
max_iterations = 30
"""


def run_cli(args: list[str], capsys) -> tuple[int, str]:
    code = main(args)
    captured = capsys.readouterr()
    return code, captured.err


def write_scenario(folder: Path, text: str) -> Path:
    path = folder / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------ the files a case needs


def write_quads(path: Path, nodes: np.ndarray, cells: np.ndarray, z: np.ndarray | None = None) -> None:
    points = np.column_stack([nodes, np.zeros(len(nodes)) if z is None else z])
    meshio.write(path, meshio.Mesh(points, [("quad", np.asarray(cells))]))


def bar_mesh():
    return rectangle(4000.0, 200.0, 20, 2)


def folded_mesh_file(folder: Path) -> None:
    """Node 22 (x = 200, mid-height) dragged to x = 500: cell 1 folds over its
    neighbour (self-intersecting, part of it inverted), and cell 2 turns non-convex."""
    m = bar_mesh()
    nodes = m.nodes.copy()
    nodes[22] = [500.0, 100.0]
    write_quads(folder / "body.vtu", nodes, m.cells)


def quadratic_triangle_mesh_file(folder: Path) -> None:
    """6-node triangles (their mid-edge nodes are not read: the test is of the type)."""
    m = bar_mesh()
    tris = np.vstack([m.cells[:, [0, 1, 2]], m.cells[:, [0, 2, 3]]])
    points = np.column_stack([m.nodes, np.zeros(m.n_nodes)])
    meshio.write(folder / "body.vtu", meshio.Mesh(points, [("triangle6", np.hstack([tris, tris]))]))


def degenerate_triangle_mesh_file(folder: Path) -> None:
    """Triangles, the first one replaced by nodes 0, 1, 2 of the bottom edge (on one line)."""
    m = bar_mesh()
    tris = np.vstack([m.cells[:, [0, 1, 2]], m.cells[:, [0, 2, 3]]])
    tris[0] = [0, 1, 2]
    points = np.column_stack([m.nodes, np.zeros(m.n_nodes)])
    meshio.write(folder / "body.vtu", meshio.Mesh(points, [("triangle", tris)]))


def duplicate_node_mesh_file(folder: Path) -> None:
    """The bar cut at x = 2000: the cells right of the cut use copies of the nodes on it
    (a common meshing mistake: two parts glued by coincident, unmerged nodes)."""
    m = bar_mesh()
    on_cut = np.nonzero(np.isclose(m.nodes[:, 0], 2000.0))[0]
    copies = m.n_nodes + np.arange(on_cut.size)
    renumber = np.arange(m.n_nodes)
    cells = m.cells.copy()
    right = m.cell_centroids[:, 0] > 2000.0
    renumber[on_cut] = copies
    cells[right] = renumber[cells[right]]
    write_quads(folder / "body.vtu", np.vstack([m.nodes, m.nodes[on_cut]]), cells)


def warped_mesh_file(folder: Path) -> None:
    m = bar_mesh()
    write_quads(folder / "body.vtu", m.nodes, m.cells, z=0.01 * m.nodes[:, 0])


def garbage_mesh_file(folder: Path) -> None:
    (folder / "body.vtu").write_text("this is not a VTU file\n")


def checkpoint_of_another_mesh(folder: Path) -> None:
    """A real checkpoint, from the same bar with 10 x 2 cells."""
    other = write_scenario(folder, BASE.replace("nx = 20", "nx = 10"))
    assert main(["run", str(other), "--out", str(folder / "other"), "--quiet"]) == 0
    (folder / "other" / "checkpoint.npz").rename(folder / "restart.npz")


def checkpoint_of_a_transposed_mesh(folder: Path) -> None:
    """A checkpoint of a 2 x 20 bar: as many nodes (63) as the 20 x 2 one, other mesh."""
    other = write_scenario(folder, BASE.replace("nx = 20", "nx = 2").replace("ny = 2\n", "ny = 20\n"))
    assert main(["run", str(other), "--out", str(folder / "other"), "--quiet"]) in (0, 3)
    (folder / "other" / "checkpoint.npz").rename(folder / "restart.npz")


def text_as_checkpoint(folder: Path) -> None:
    (folder / "restart.npz").write_text("not a checkpoint")


def foreign_npz_as_checkpoint(folder: Path) -> None:
    np.savez(folder / "restart.npz", meta=np.array(json.dumps({"format": "someone-else-1"})), U=np.zeros(4))


def summary_as_checkpoint(folder: Path) -> None:
    (folder / "restart.npz").write_text(json.dumps({"objective": 1.0}))


# ----------------------------------------------------------------------------- the cases


def case(name, *fragments, replace=(), args=(), files=None, marks=()):
    """A scenario made from BASE by the ``(old, new)`` replacements, the extra command
    line ``args`` (``{dir}`` is the test's folder), a function writing the files it
    needs, and the fragments the message must contain; ``marks``: the case's pytest marks."""
    return pytest.param(replace, args, files, fragments, id=name, marks=marks)


MESH_KIND = (GEOMETRY, MESH_FILE_GEOMETRY)
RESTART = ("--restart", "{dir}/restart.npz")

CASES = [
    case("unknown key", "unknown key material.muu", "did you mean 'mu'?", replace=[("mu = ", "muu = ")]),
    case("unknown table", "unknown key befor", "did you mean 'before'?", replace=[("[before]", "[befor]")]),
    case(
        "negative rho",
        "material.rho = -1.0 is out of range: rho must be > 0",
        replace=[("rho = 3e-5", "rho = -1.0")],
    ),
    case(
        "q = 2.5",
        "scenario.toml: material.q = 2.5 is out of range: q must be in [1, 2]",
        replace=[("q = 1.01", "q = 2.5")],
    ),
    case("r = 1", "material.r = 1 is out of range: r must be in (0, 1)", replace=[("r = 0.5", "r = 1")]),
    case(
        "lambda < 0",
        "material.lambda = -5.0 is out of range: lambda must be >= 0",
        replace=[("lambda = 100.0", "lambda = -5.0")],
    ),
    case(
        "missing material key",
        "material.w is missing: [material] requires rho, mu, lambda, r, q, c, k, w",
        replace=[("w = 2000.0\n", "")],
    ),
    case(
        "string for a number",
        'material.mu = "500" has the wrong type: expected a number, got a string',
        replace=[("mu = 500.0", 'mu = "500"')],
    ),
    case(
        "wrong vector length",
        "before.velocity = [0.0, -1562.5, 0.0] has the wrong shape: expected [x, y] (2 numbers), got 3 entries",
        replace=[("[0.0, -1562.5]", "[0.0, -1562.5, 0.0]")],
    ),
    case(
        "zero normal",
        "obstacles[0].normal = [0.0, 0.0] is the zero vector: normal must be nonzero",
        replace=[("normal = [0.0, 1.0]", "normal = [0.0, 0.0]")],
    ),
    case(
        "degenerate segment",
        "obstacles[0].segment = [[0.0, 0.0], [0.0, 0.0]] is degenerate: its two endpoints must be distinct",
        replace=[("[[0.0, 0.0], [200.0, 0.0]]", "[[0.0, 0.0], [0.0, 0.0]]")],
    ),
    case(
        "q_path not ending at q",
        "solver.q_path = [2.0, 1.5] ends at 1.5, not at material.q = 1.01",
        "e.g. solver.q_path = [2.0, 1.5, 1.01]",
        replace=[("q_path = [2.0, 1.01]", "q_path = [2.0, 1.5]")],
    ),
    case(
        "increasing q_path",
        "solver.q_path = [1.5, 2.0, 1.01] increases at entry 1 (1.5 -> 2.0): q_path must be non-increasing",
        replace=[("q_path = [2.0, 1.01]", "q_path = [1.5, 2.0, 1.01]")],
    ),
    case("nx = 0", "mesh.nx = 0 is out of range: nx must be >= 1", replace=[("nx = 20", "nx = 0")]),
    case(
        "float for nx",
        "mesh.nx = 2.5 has the wrong type: expected an integer, got a float",
        replace=[("nx = 20", "nx = 2.5")],
    ),
    case(
        "boolean for an int",
        "mesh.ny = true has the wrong type: expected an integer, got a boolean",
        replace=[("ny = 2", "ny = true")],
    ),
    case(
        "boolean for max_iterations",
        "solver.max_iterations = true has the wrong type: expected an integer, got a boolean",
        replace=[("max_iterations = 30", "max_iterations = true")],
    ),
    case(
        "unknown start",
        "solver.starts[0] = \"straight\" is not a known start",
        replace=[("max_iterations = 30", 'max_iterations = 30\nstarts = ["straight"]')],
    ),
    case(
        "TOML syntax error",
        "scenario.toml: TOML syntax error: ",
        "(at line 13, column 7)",
        replace=[("rho = 3e-5", "rho = = 3e-5")],
    ),
    case(
        "unknown geometry kind",
        'geometry.kind = "blob" is not a known kind: kind must be "rectangle"',
        replace=[('kind = "rectangle"', 'kind = "blob"')],
    ),
    case(
        "mesh keys with a mesh file",
        'mesh.nx = 20 is not used when geometry.kind = "mesh"; remove it',
        replace=[("[geometry]\nkind = \"rectangle\"\nlength = 4000.0\nheight = 200.0\n", MESH_FILE_GEOMETRY)],
    ),
    case(
        "mesh kind, missing file",
        "cannot read mesh file ",
        "body.vtu: it does not exist",
        replace=[MESH_KIND],
    ),
    case(
        "mesh file that is not a mesh",
        "cannot read mesh file ",
        "body.vtu: Couldn't read file",
        replace=[MESH_KIND],
        files=garbage_mesh_file,
    ),
    case(
        "mesh file with an inverted element",
        "body.vtu: 2 cell(s) have a non-positive Jacobian; cell 1 is degenerate or non-convex",
        "nodes [1, 2, 23, 22]",
        replace=[MESH_KIND],
        files=folded_mesh_file,
    ),
    case(
        "mesh file with quadratic triangles",
        "body.vtu has surface cells other than 4-node quadrilaterals and 3-node triangles (80 triangle6)",
        replace=[MESH_KIND],
        files=quadratic_triangle_mesh_file,
    ),
    case(
        "mesh file with a degenerate triangle",
        "body.vtu: 1 triangle(s) are degenerate (zero area: their three nodes on one line); triangle 0 has "
        "nodes [0, 1, 2] at [[0.0, 0.0], [200.0, 0.0], [400.0, 0.0]]",
        replace=[MESH_KIND],
        files=degenerate_triangle_mesh_file,
    ),
    case(
        "mesh file with duplicate nodes",
        "body.vtu: duplicate nodes: nodes 10 at [2000.0, 0.0] and 63 at [2000.0, 0.0] are 0 apart",
        "(3 such pairs in all); merge them",
        replace=[MESH_KIND],
        files=duplicate_node_mesh_file,
    ),
    case(
        "mesh file off the plane",
        "body.vtu is not plane: its z coordinates range over [0, 40]",
        replace=[MESH_KIND],
        files=warped_mesh_file,
    ),
    case(
        "obstacle touching no node",
        "obstacles[0] (segment [[0.0, -5.0], [200.0, -5.0]], normal [0.0, 1.0], gap 0.0) touches no boundary node",
        "increase its gap or move it (the nearest boundary node is 5 mm away)",
        replace=[("[[0.0, 0.0], [200.0, 0.0]]", "[[0.0, -5.0], [200.0, -5.0]]")],
    ),
    case(
        "nothing stops or strikes the body",
        "scenario.toml: nothing stops or strikes the body: add an [[obstacles]], [[clamped]] or [[percussions]] entry",
        replace=[(OBSTACLES, "")],
    ),
    case(
        "obstacle normal pointing away",
        "obstacles[0].normal = [0.0, -1.0] points away from the body",
        "flip it to [0.0, 1.0]",
        replace=[("normal = [0.0, 1.0]", "normal = [0.0, -1.0]")],
    ),
    case(
        "clamp off the boundary",
        "clamped[0] (segment [[0.0, 100.0], [4000.0, 100.0]]) covers no boundary facet of the body",
        replace=[("[before]", "[[clamped]]\nsegment = [[0.0, 100.0], [4000.0, 100.0]]\n\n[before]")],
    ),
    case(
        "bad --set key",
        "--set material.rhoo=1: unknown key material.rhoo; did you mean 'rho'?",
        args=("--set", "material.rhoo=1"),
    ),
    case(
        "bad --set table",
        "--set materail.rho=1: unknown key materail; did you mean 'material'?",
        args=("--set", "materail.rho=1"),
    ),
    case(
        "unparsable --set value",
        "--set material.rho=abc: 'abc' is not a valid value",
        args=("--set", "material.rho=abc"),
    ),
    case(
        "unparsable --set array",
        "--set before.velocity=[0, -1: '[0, -1' is not a valid value",
        args=("--set", "before.velocity=[0, -1"),
    ),
    case(
        "--set value out of range",
        "material.q = 2.5 is out of range: q must be in [1, 2] (from --set material.q=2.5)",
        args=("--set", "material.q=2.5"),
    ),
    case(
        "--set index out of range",
        "--set obstacles[5].gap=1: obstacles[5] does not exist: ",
        "scenario.toml has 3 [[obstacles]] (obstacles[0] to obstacles[2])",
        args=("--set", "obstacles[5].gap=1"),
    ),
    case(
        "checkpoint of another mesh with as many nodes",
        "the checkpoint was written for another mesh",
        args=RESTART,
        files=checkpoint_of_a_transposed_mesh,
        marks=pytest.mark.slow,  # its checkpoint comes from a whole run
    ),
    case(
        "checkpoint of another mesh",
        "the checkpoint is for 33 nodes, the mesh has 63",
        args=RESTART,
        files=checkpoint_of_another_mesh,
        marks=pytest.mark.slow,  # its checkpoint comes from a whole run
    ),
    case("restart file that is not a checkpoint", "restart.npz cannot be read", args=RESTART, files=text_as_checkpoint),
    case(
        "restart file of another program",
        "restart.npz is not a percussion checkpoint",
        args=RESTART,
        files=foreign_npz_as_checkpoint,
    ),
    case("restart from a summary.json", "restart.npz cannot be read", args=RESTART, files=summary_as_checkpoint),
    case("restart file missing", "checkpoint ", "restart.npz does not exist", args=RESTART),
]


@pytest.mark.parametrize(("replace", "args", "files", "fragments"), CASES)
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, replace, args, files, fragments):
    text = BASE
    for old, new in replace:
        assert old in text, old
        text = text.replace(old, new, 1)
    if files is not None:
        files(tmp_path)
    path = write_scenario(tmp_path, text)
    out = tmp_path / "out"
    extra = [a.format(dir=tmp_path) for a in args]
    capsys.readouterr()
    code, err = run_cli(["run", str(path), "--out", str(out), "--quiet", *extra], capsys)
    assert code == 2, err
    assert err.startswith("percussion: error: "), err
    assert err.count("\n") == 1 and "Traceback" not in err, err  # one line, no traceback
    for fragment in fragments:
        assert fragment in err, f"{fragment!r} not in {err!r}"
    assert not (out / "summary.json").exists() and not (out / "result.vtu").exists()
    assert not out.exists() or not any(out.iterdir()), sorted(p.name for p in out.iterdir())


@pytest.mark.slow
def test_the_base_scenario_is_valid(tmp_path, capsys):
    """The control: BASE itself runs (exit 0) and writes its results."""
    out = tmp_path / "out"
    code, err = run_cli(["run", str(write_scenario(tmp_path, BASE)), "--out", str(out), "--quiet"], capsys)
    assert code == 0, err
    assert json.loads((out / "summary.json").read_text())["converged"] is True
    assert (out / "result.vtu").is_file()


@pytest.mark.slow
def test_mesh_file_cases_are_valid_without_the_defect(tmp_path, capsys):
    """The mesh-file control: the same bar written to a file runs (so the cases above
    fail for the defect they carry, not for the file)."""
    m = bar_mesh()
    write_quads(tmp_path / "body.vtu", m.nodes, m.cells)
    path = write_scenario(tmp_path, BASE.replace(*MESH_KIND))
    code, err = run_cli(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"], capsys)
    assert code == 0, err


def test_unknown_scenario_and_missing_file(tmp_path, capsys):
    code, err = run_cli(["run", "falling-barr", "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == 2 and "unknown scenario 'falling-barr'" in err and "did you mean 'falling-bar'?" in err
    code, err = run_cli(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o"), "--quiet"], capsys)
    assert code == 2 and "nope.toml' does not exist" in err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------- the mesh checks


def split_bar(cut_at: float = 2.0):
    """A 4 x 1 strip of unit cells, with the cells right of ``x = cut_at`` on copies of
    the nodes of the cut."""
    m = rectangle(4.0, 1.0, 4, 1)
    on_cut = np.nonzero(np.isclose(m.nodes[:, 0], cut_at))[0]
    renumber = np.arange(m.n_nodes)
    renumber[on_cut] = m.n_nodes + np.arange(on_cut.size)
    cells = m.cells.copy()
    right = m.cell_centroids[:, 0] > cut_at
    cells[right] = renumber[cells[right]]
    return np.vstack([m.nodes, m.nodes[on_cut]]), cells, on_cut


def test_duplicate_nodes_are_named_with_their_coordinates():
    nodes, cells, on_cut = split_bar()
    with pytest.raises(MeshError) as err:
        from_arrays(nodes, cells)
    message = str(err.value)
    assert f"nodes {on_cut[0]} at [2.0, 0.0] and 10 at [2.0, 0.0] are 0 apart" in message
    assert "(2 such pairs in all)" in message and "\n" not in message


def test_nearly_coincident_nodes_are_duplicates_and_close_ones_are_not():
    nodes, cells, _ = split_bar()
    diameter = np.hypot(4.0, 1.0)
    near = nodes.copy()
    near[-2:, 0] += 0.5e-9 * diameter  # within 1e-9 x the diameter: the same node
    with pytest.raises(MeshError, match="duplicate nodes"):
        from_arrays(near, cells)
    apart = nodes.copy()
    apart[-2:, 0] += 1e-6  # a real (if thin) gap: two pieces, allowed
    mesh = from_arrays(apart, cells)
    assert mesh.n_pieces == 2 and mesh.cell_pieces.tolist() == [0, 0, 1, 1]


def test_unused_nodes_are_allowed_and_do_not_count_as_duplicates(tmp_path):
    m = rectangle(2.0, 1.0, 2, 1)
    stray = np.vstack([m.nodes, m.nodes[:1], [[9.0, 9.0]]])  # a copy of node 0, and a far node
    assert from_arrays(stray, m.cells).n_nodes == m.n_nodes + 2
    path = tmp_path / "stray.vtu"
    write_quads(path, stray, m.cells)
    r = read(path)
    assert r.n_nodes == m.n_nodes and np.array_equal(r.nodes, m.nodes)


def test_read_names_the_file_and_its_own_node_numbers(tmp_path):
    """An unused node 0 in the file shifts the numbering of the mesh that is built; the
    message still names the nodes and cells as the file numbers them."""
    nodes, cells, on_cut = split_bar()
    path = tmp_path / "split.vtu"
    write_quads(path, np.vstack([[[50.0, 50.0]], nodes]), cells + 1)
    with pytest.raises(MeshError) as err:
        read(path)
    assert str(err.value).startswith(f"mesh file {path}: duplicate nodes: nodes {on_cut[0] + 1} at [2.0, 0.0] and 11 at")
    m = rectangle(2.0, 1.0, 2, 1)
    bowtie = m.cells.copy()
    bowtie[1] = bowtie[1][[0, 1, 3, 2]]
    write_quads(path, np.vstack([[[50.0, 50.0]], m.nodes]), bowtie + 1)
    with pytest.raises(MeshError, match=rf"^mesh file .*split\.vtu: .*cell 1 is .*: nodes \[2, 3, 5, 6\]"):
        read(path)


def test_unused_nodes_are_listed():
    m = rectangle(2.0, 1.0, 2, 1)
    assert m.unused_nodes.size == 0
    stray = from_arrays(np.vstack([[[9.0, 9.0]], m.nodes, [[8.0, 8.0]]]), m.cells + 1)
    assert stray.unused_nodes.tolist() == [0, 7]


def test_pieces_of_a_mesh():
    assert rectangle(4.0, 2.0, 4, 2).n_pieces == 1
    assert from_arrays([[0, 0], [1, 0], [1, 1], [0, 1.0]], [[0, 1, 2, 3]]).n_pieces == 1
    # two unit squares touching at one corner (node 2) share no edge: two pieces
    nodes = [[0, 0], [1, 0], [1, 1], [0, 1], [2, 1], [2, 2], [1, 2.0]]
    corner = from_arrays(nodes, [[0, 1, 2, 3], [2, 4, 5, 6]])
    assert corner.n_pieces == 2 and corner.cell_pieces.tolist() == [0, 1]
    # three separate strips, numbered in the order of their first cell
    blocks = [rectangle(1.0, 1.0, 2, 2, origin=(3.0 * i, 0.0)) for i in (0, 1, 2)]
    offsets = np.cumsum([0] + [b.n_nodes for b in blocks[:-1]])
    cells = np.vstack([b.cells + o for b, o in zip(blocks, offsets)])
    mesh = from_arrays(np.vstack([b.nodes for b in blocks]), cells[::-1])
    assert mesh.n_pieces == 3
    assert mesh.cell_pieces.tolist() == [0] * 4 + [1] * 4 + [2] * 4


def test_read_survives_meshio_giving_up(tmp_path):
    """meshio prints and calls sys.exit(1) on an unreadable file of a known format."""
    bad = tmp_path / "bad.vtu"
    bad.write_text("<VTKFile")
    with pytest.raises(MeshError, match=r"cannot read mesh file .*bad\.vtu: Couldn't read file"):
        read(bad)
    with pytest.raises(MeshError, match="it is a directory"):
        read(tmp_path)
    odd = tmp_path / "body.unknown"
    odd.write_text("x")
    with pytest.raises(MeshError, match="Could not deduce file format"):
        read(odd)
