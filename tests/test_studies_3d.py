"""3-D scenarios through every command a 2-D one has: bad input at the command line (one
line, exit 2), ``calibrate``'s refusal, restart from a checkpoint, successive collisions
(``before.from`` a 3-D ``result.vtu``), the thick ring and hexahedral mesh files end to
end, and a sweep of ``falling-bar-3d`` over two speeds with its table and regime strip.

The small body is the falling bar's 4000 × 200 × 200 mm box on three pads across its
width (the supports of conftest's BAR_OBSTACLES_TOML swept over the width), 20 × 2 × 1 hexahedra.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import shutil

import meshio
import numpy as np
import pytest

from conftest import BAR_MATERIAL_TOML, make
from percussion import solve
from percussion.cli import main
from percussion.mesh import hex as hexmesh
from percussion.output.vtu import read_vtu, write_vtu
from percussion.post.energy import energy_balance
from percussion.scenario import ScenarioError, load, to_toml
from percussion.scenario.model import Percussion
from percussion.solver import load_checkpoint


def pad(x0: float, x1: float, depth: float = 200.0) -> list[list[float]]:
    """The support ``[x0, x1] × {y = 0} × [0, depth]`` as a polygon."""
    return [[x0, 0.0, 0.0], [x1, 0.0, 0.0], [x1, 0.0, depth], [x0, 0.0, depth]]


SMALL_BOX = {
    "name": "small-box",
    "geometry": {"kind": "box", "size": [4000.0, 200.0, 200.0]},
    "mesh": {"nx": 20, "ny": 2, "nz": 1},
    "material": {"rho": 3e-5, "mu": 500.0, "lambda": 100.0, "r": 0.5, "q": 1.01, "c": 1000.0, "k": 0.1, "w": 2000.0},
    "obstacles": [
        {"polygon": pad(x0, x1), "normal": [0.0, 1.0, 0.0], "lambda_s": 100.0}
        for x0, x1 in [(0.0, 200.0), (1800.0, 2200.0), (3800.0, 4000.0)]
    ],
    "before": {"velocity": [0.0, -12500.0, 0.0]},
    "solver": {"q_path": [2.0, 1.2, 1.01], "tolerance": 1e-6, "max_iterations": 40},
}

OBSTACLES_3D = "".join(
    f"""
[[obstacles]]
polygon = {json.dumps(pad(x0, x1))}
normal = [0.0, 1.0, 0.0]
lambda_s = 100.0
"""
    for x0, x1 in [(0.0, 200.0), (1800.0, 2200.0), (3800.0, 4000.0)]
)

BOX_TOML = f"""\
name = "box"
[geometry]
kind = "box"
size = [4000.0, 200.0, 200.0]
[mesh]
nx = 20
ny = 2
nz = 1
{BAR_MATERIAL_TOML}{OBSTACLES_3D}
[before]
velocity = [0.0, -1562.5, 0.0]
[solver]
q_path = [2.0, 1.01]
"""


def write_scenario(folder, text: str, name: str = "scenario.toml"):
    path = folder / name
    path.write_text(text)
    return path


def run_cli(args, capsys) -> tuple[int, str]:
    capsys.readouterr()
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


def refused(capsys, args, *fragments, out=None) -> str:
    """``percussion ARGS`` exits 2 with one line on stderr holding ``fragments``, no
    traceback, and leaves ``out`` (when given) without results."""
    code, err = run_cli(args, capsys)
    assert code == 2, err
    assert err.startswith("percussion: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in err, f"{fragment!r} not in {err!r}"
    if out is not None:
        assert not out.exists() or not any(out.iterdir()), sorted(p.name for p in out.iterdir())
    return err


# ------------------------------------------------------------- bad 3-D input, CLI


BAD_3D = [
    pytest.param(
        [("[1800.0, 0.0, 0.0], [2200.0, 0.0, 0.0]", "[1800.0, 0.0, 0.0], [2200.0, 5.0, 0.0]")],
        ["obstacles[1].polygon", "is not planar", "a polygon must be flat"],
        id="non-planar polygon",
    ),
    pytest.param(
        [("normal = [0.0, 1.0, 0.0]", "normal = [0.0, 1.0, 0.3]")],
        ["obstacles[0].normal", "is not normal to obstacles[0].polygon", "16.7 degrees off"],
        id="normal not normal to its polygon",
    ),
    pytest.param(
        [(f"polygon = {json.dumps(pad(0.0, 200.0))}\nnormal = [0.0, 1.0, 0.0]",
          "segment = [[0.0, 0.0], [200.0, 0.0]]\nnormal = [0.0, 1.0]")],
        ["obstacles[0].segment", "is a 2-D segment, but the scenario is 3-D",
         "obstacles[0].polygon = [[x, y, z], ...]"],
        id="2-D segment in a box",
    ),
    pytest.param(
        [("velocity = [0.0, -1562.5, 0.0]", "velocity = [0.0, -1562.5]")],
        ["before.velocity", "3 numbers"],
        id="2-vector velocity in a box",
    ),
    pytest.param(
        [("[before]\n", "[[clamped]]\npolygon = [[0.0, 0.0, 0.0], [0.0, 200.0, 0.0], [0.0, 200.0, 200.0], "
          "[0.0, 0.0, 200.0]]\ncomponents = [\"w\"]\n[before]\n")],
        ["clamped[0].components"],
        id="unknown clamp component",
    ),
]


@pytest.mark.parametrize("replace, fragments", BAD_3D)
def test_bad_3d_scenario_is_one_line_and_exit_2(tmp_path, capsys, replace, fragments):
    text = BOX_TOML
    for old, new in replace:
        assert old in text, old
        text = text.replace(old, new, 1)
    out = tmp_path / "out"
    refused(capsys, ["run", write_scenario(tmp_path, text), "--out", out, "--quiet"], *fragments, out=out)


MESH_FILE_TOML = f"""\
name = "brick-file"
[geometry]
kind = "mesh"
file = "body.vtu"
{BAR_MATERIAL_TOML}
[[obstacles]]
polygon = [[0.0, 0.0, 0.0], [400.0, 0.0, 0.0], [400.0, 0.0, 200.0], [0.0, 0.0, 200.0]]
normal = [0.0, 1.0, 0.0]
lambda_s = 100.0
[before]
velocity = [0.0, -10000.0, 0.0]
angular_velocity = [0.0, 0.0, 5.0]
[solver]
q_path = [2.0, 1.01]
starts = ["continuation"]
moves = 0
"""

BRICK = ((400.0, 200.0, 200.0), (4, 2, 2))  # 16 cubes of 100 mm


def write_hexes(path, mesh, **kwargs) -> None:
    meshio.write(path, meshio.Mesh(mesh.nodes, [("hexahedron", mesh.cells)]), **kwargs)


def test_inverted_hexahedron_in_a_file_is_one_line_and_exit_2(tmp_path, capsys):
    m = hexmesh.box(*BRICK)
    cells = m.cells.copy()
    cells[3] = cells[3][[0, 1, 2, 3, 4, 6, 5, 7]]  # two top corners swapped: inverted in part
    meshio.write(tmp_path / "body.vtu", meshio.Mesh(m.nodes, [("hexahedron", cells)]))
    out = tmp_path / "out"
    refused(capsys, ["run", write_scenario(tmp_path, MESH_FILE_TOML), "--out", out, "--quiet"],
            "geometry.file = 'body.vtu'", "1 hexahedron(s) have a non-positive Jacobian", "cell 3", out=out)


def test_segment_with_a_hexahedral_mesh_file_is_one_line_and_exit_2(tmp_path, capsys):
    write_hexes(tmp_path / "body.vtu", hexmesh.box(*BRICK))
    text = (MESH_FILE_TOML.replace("polygon = [[0.0, 0.0, 0.0], [400.0, 0.0, 0.0], [400.0, 0.0, 200.0], [0.0, 0.0, "
                                   "200.0]]\nnormal = [0.0, 1.0, 0.0]", "segment = [[0.0, 0.0], [400.0, 0.0]]\n"
                                   "normal = [0.0, 1.0]")
            .replace("velocity = [0.0, -10000.0, 0.0]\nangular_velocity = [0.0, 0.0, 5.0]", "velocity = [0.0, -1e4]"))
    out = tmp_path / "out"
    refused(capsys, ["run", write_scenario(tmp_path, text), "--out", out, "--quiet"],
            "obstacles[0].segment", "the mesh of geometry.file = \"body.vtu\" is 3-D (hexahedra)", out=out)


# ----------------------------------------------------------------- calibrate, reproduce


def test_calibrate_refuses_a_3d_scenario_in_one_line(tmp_path, capsys):
    """The calibration is that of the paper's 2-D bars (its claims read 2-D results): a
    scenario given to it, 3-D in particular, is refused with the reason, nothing made."""
    out = tmp_path / "cal"
    refused(capsys, ["calibrate", "falling-bar-3d", "--out", out], "calibrate takes no scenario",
            "'falling-bar-3d' is 3-D", "run or sweep it instead")
    refused(capsys, ["calibrate", "falling-bar", "--out", out], "give no scenario ('falling-bar')")
    assert not out.exists()


def test_the_paper_cases_of_reproduce_are_2d():
    """``reproduce`` runs the paper's cases, 2-D by nature: the bars of its plan, the ring
    and the slab are 2-D built-ins, so no 3-D scenario enters it."""
    from percussion.studies.reproduction.results import SCENARIOS

    for name in (*SCENARIOS.values(), "annular-disk", "slab-impact"):
        assert load(name).geometry.dim == 2, name


# ------------------------------------------------------------------ restart, 3-D


def test_a_2d_scenario_refuses_the_checkpoint_of_a_3d_run(tmp_path, capsys):
    """A checkpoint holds ``dim`` velocity components per node: one of a 3-D mesh given to a
    2-D run is named as such (not as a wrong node count)."""
    from percussion.solver.checkpoint import Checkpoint, SolverState, save_checkpoint

    n = hexmesh.box((4000.0, 200.0, 200.0), (20, 2, 1)).n_nodes
    save_checkpoint(tmp_path / "ck.npz", Checkpoint(running={"continuation": SolverState(
        U=np.zeros(3 * n), beta=np.ones(n), q_path=(2.0, 1.01))}))
    refused(capsys, ["run", "falling-bar", "--set", "mesh.nx=20", "--set", "mesh.ny=2", "--out", tmp_path / "o",
                     "--quiet", "--restart", tmp_path / "ck.npz"],
            f"the checkpoint is for a 3-D mesh of {n} nodes, the scenario's mesh is 2-D (63 nodes)")


@pytest.fixture(scope="module")
def full_run_3d(tmp_path_factory):
    d = tmp_path_factory.mktemp("run3d")
    ck, mid = d / "checkpoint.npz", d / "mid.npz"

    def grab(rec):  # at iteration 2 of stage 1 the file holds the state after iteration 1
        if rec["start"] == "continuation" and rec["stage"] == 1 and rec["iteration"] == 2:
            shutil.copy(ck, mid)

    result = solve(make(SMALL_BOX), checkpoint=ck, progress=grab, checkpoint_interval=0.0)  # every outer iteration
    return result, ck, mid


@pytest.mark.slow
def test_3d_restart_from_mid_continuation_equals_uninterrupted_run(full_run_3d):
    full, _, mid = full_run_3d
    assert full.problem.mesh.dim == 3 and full.U.shape == (3 * full.problem.n_nodes,)
    state = load_checkpoint(mid).running["continuation"]
    assert (state.stage, state.iteration) == (1, 1)
    resumed = solve(make(SMALL_BOX), restart=mid)
    assert np.array_equal(resumed.U, full.U)
    assert np.array_equal(resumed.beta, full.beta)
    assert resumed.objective == full.objective
    assert [s["objective"] for s in resumed.starts] == [s["objective"] for s in full.starts]
    assert resumed.iterations == full.iterations
    again = solve(make(SMALL_BOX), restart=full_run_3d[1])  # a finished checkpoint: the same result
    assert np.array_equal(again.U, full.U) and again.objective == full.objective


@pytest.mark.slow
def test_3d_checkpoint_of_another_mesh_is_refused(full_run_3d):
    from percussion.solver import CheckpointError

    _, ck, _ = full_run_3d
    with pytest.raises(CheckpointError, match=r"the checkpoint is for 126 nodes, the mesh has 189$"):
        solve(make(SMALL_BOX, mesh={"nx": 20, "ny": 2, "nz": 2}), restart=ck)


# --------------------------------------------------------- successive collisions, 3-D


@pytest.fixture(scope="module")
def first_collision_3d(tmp_path_factory):
    """``first.toml`` (the small box, one start) and ``one/``, what ``percussion run
    first.toml --out one`` writes."""
    d = tmp_path_factory.mktemp("first3d")
    first = make(SMALL_BOX, solver={"starts": ["direct"], "q_path": [1.01]})
    (d / "first.toml").write_text(to_toml(first))
    assert main(["run", str(d / "first.toml"), "--out", str(d / "one"), "--quiet"]) == 0
    return d


@pytest.mark.slow
def test_successive_3d_collisions_take_the_damage_and_velocity_of_the_earlier_result(first_collision_3d):
    d = first_collision_3d
    _, points, _ = read_vtu(d / "one" / "result.vtu")
    assert points["U_plus"].shape == (126, 3) and points["beta_plus"].min() < 0.9  # the first one damaged it
    # with from_velocity: U- is the earlier U+, which rebounds (no collision alone); a blow
    # down on the top face makes it one
    second = load(d / "first.toml", ['before.from="one/result.vtu"', "before.from_velocity=true"])
    with pytest.raises(ScenarioError, match="no collision: no contact node approaches"):
        solve(second)
    top = ((0.0, 200.0, 0.0), (4000.0, 200.0, 0.0), (4000.0, 200.0, 200.0), (0.0, 200.0, 200.0))
    r = solve(dataclasses.replace(second, percussions=(Percussion(polygon=top, impulse=(0.0, -1.0, 0.0)),)))
    # the balance K- + W = K+ + D_vol + D_contact holds; D_contact >= 0 is not asserted: the
    # contact nodes separate before (N·U- < 0), where the reaction's work r_N N·(U+ + U-)/2
    # is negative
    e = energy_balance(r)
    assert abs(e["relative_discrepancy"]) < 1e-6 and e["dissipated_volume"] >= 0.0
    assert max(r.constraint_violation.values()) <= 1e-6
    np.testing.assert_array_equal(r.beta_before, np.clip(points["beta_plus"], 0, 1))
    np.testing.assert_array_equal(r.U_before.reshape(-1, 3), points["U_plus"])
    assert np.all(r.beta <= r.beta_before)
    # the damage only: the velocity before is the scenario's fall again, and the damage
    # never heals (β+ of the second collision <= β+ of the first, node by node)
    again = solve(load(d / "first.toml", ['before.from="one/result.vtu"']))
    np.testing.assert_allclose(again.U_before.reshape(-1, 3), np.broadcast_to([0.0, -12500.0, 0.0], (126, 3)))
    assert np.all(again.beta <= np.clip(points["beta_plus"], 0, 1))
    assert again.beta.min() < points["beta_plus"].min()  # the second fall breaks it further


def test_an_earlier_3d_result_of_another_mesh_is_refused(tmp_path, capsys):
    """before.from a result.vtu of a 20 × 2 × 2 box into the 20 × 2 × 1 one, and of the 2-D
    bar into the box: refused in one line naming both meshes (and both dimensions)."""
    other = hexmesh.box((4000.0, 200.0, 200.0), (20, 2, 2))
    write_vtu(tmp_path / "other.vtu", other, point_data={"beta_plus": np.ones(other.n_nodes),
                                                          "U_plus": np.zeros((other.n_nodes, 3))})
    path = write_scenario(tmp_path, BOX_TOML.replace("[before]\n", '[before]\nfrom = "other.vtu"\n'))
    refused(capsys, ["run", path, "--out", tmp_path / "o", "--quiet"],
            "before.from = 'other.vtu'", "the earlier result's mesh (189 nodes, 80 cells) is not this scenario's "
            "mesh (126 nodes, 40 cells)")
    from percussion.mesh import rectangle

    flat = rectangle(4000.0, 200.0, 20, 5)  # 126 nodes, as many as the box
    write_vtu(tmp_path / "other.vtu", flat, point_data={"beta_plus": np.ones(flat.n_nodes)})
    refused(capsys, ["run", path, "--out", tmp_path / "o", "--quiet"],
            "the earlier result's mesh (2-D, 126 nodes, 100 cells) is not this scenario's mesh (3-D, 126 nodes, "
            "40 cells)")


# --------------------------------------------------- the thick ring and mesh files, CLI


RING_TOML = """\
name = "thick-ring"
[geometry]
kind = "annulus"
center = [0.0, 500.0]
inner_radius = 300.0
outer_radius = 500.0
thickness = 100.0
[mesh]
size = 100.0
nz = 1
[material]
rho = 3e-6
mu = 80.0
lambda = 10.0
r = 0.5
q = 1.01
c = 1000.0
k = 0.1
w = 10.0
[[obstacles]]
polygon = [[-500.0, 0.0, 0.0], [500.0, 0.0, 0.0], [500.0, 0.0, 100.0], [-500.0, 0.0, 100.0]]
normal = [0.0, 1.0, 0.0]
lambda_s = 2000.0
gap = 30.0
[before]
velocity = [0.0, -25000.0, 0.0]
[solver]
q_path = [2.0, 1.01]
starts = ["continuation"]
moves = 0
[thermal]
heat_capacity = 8.8e8
"""

RUN_FILES_3D = ("summary.json", "result.vtu", "damage.png", "fragments.png", "damage_sections.png",
                "velocity_sections.png", "lines.csv", "lines.png", "checkpoint.npz")


@pytest.mark.slow
def test_thick_ring_runs_end_to_end(tmp_path, capsys):
    """The ring of annular-disk 100 mm thick, coarse (48 hexahedra), falling at 25 m/s:
    every output is written, and the kinetic energy before is ½ ρ V |v|² with V the
    ring's volume π (R² − r²) t (within the polygonal mesh's 2 %)."""
    out = tmp_path / "out"
    code, err = run_cli(["run", write_scenario(tmp_path, RING_TOML), "--out", out, "--quiet"], capsys)
    assert code == 0, err
    for f in (*RUN_FILES_3D, "temperature.png"):
        assert (out / f).is_file(), f
    s = json.loads((out / "summary.json").read_text())
    assert s["mesh"]["dim"] == 3 and s["converged"] is True
    volume = math.pi * (500.0**2 - 300.0**2) * 100.0
    assert s["kinetic_energy_before"] == pytest.approx(0.5 * 3e-6 * volume * 25000.0**2, rel=2e-2)
    mesh, points, cells = read_vtu(out / "result.vtu")
    assert mesh.dim == 3 and points["U_plus"].shape == (mesh.n_nodes, 3) and "T_plus" in cells
    assert s["kinetic_energy_before"] == pytest.approx(0.5 * 3e-6 * mesh.cell_volumes.sum() * 25000.0**2, rel=1e-12)
    assert 0.0 <= s["damaged_volume_fraction"] <= 1.0 and "damaged_area_fraction" not in s
    # a second collision from this result: the damage and the temperature carry over
    second = RING_TOML.replace("[before]\n", '[before]\nfrom = "out/result.vtu"\n')
    code, err = run_cli(["run", write_scenario(tmp_path, second, "second.toml"), "--out", tmp_path / "two", "--quiet"],
                        capsys)
    assert code == 0, err
    _, points2, cells2 = read_vtu(tmp_path / "two" / "result.vtu")
    np.testing.assert_array_equal(points2["beta_before"], np.clip(points["beta_plus"], 0.0, 1.0))
    assert np.all(points2["beta_plus"] <= points["beta_plus"])
    t2 = json.loads((tmp_path / "two" / "summary.json").read_text())["thermal"]
    assert t2["T_before"]["max"] == pytest.approx(float(cells["T_plus"].max()), rel=1e-12)
    assert np.all(cells2["T_plus"] >= cells["T_plus"] - 1e-9)  # the heat of the second one adds to it


@pytest.mark.slow
@pytest.mark.parametrize("suffix, options", [(".vtu", {}), (".msh", {"file_format": "gmsh22", "binary": False})])
def test_hexahedral_mesh_file_runs_end_to_end_as_its_box(tmp_path, capsys, suffix, options):
    """A 4 × 2 × 2 box of hexahedra written by meshio (VTU, and gmsh's MSH) runs through
    ``percussion run`` with every output, and gives the J of the same box meshed by the
    scenario (the same nodes and cells)."""
    write_hexes(tmp_path / f"body{suffix}", hexmesh.box(*BRICK), **options)
    text = MESH_FILE_TOML.replace('file = "body.vtu"', f'file = "body{suffix}"')
    code, err = run_cli(["run", write_scenario(tmp_path, text), "--out", tmp_path / "file", "--quiet"], capsys)
    assert code == 0, err
    for f in RUN_FILES_3D:
        assert (tmp_path / "file" / f).is_file(), f
    from_file = json.loads((tmp_path / "file" / "summary.json").read_text())
    box = text.replace('kind = "mesh"\nfile = "body' + suffix + '"',
                       'kind = "box"\nsize = [400.0, 200.0, 200.0]\n[mesh]\nnx = 4\nny = 2\nnz = 2')
    code, err = run_cli(["run", write_scenario(tmp_path, box, "box.toml"), "--out", tmp_path / "box", "--quiet"],
                        capsys)
    assert code == 0, err
    from_box = json.loads((tmp_path / "box" / "summary.json").read_text())
    assert from_file["mesh"] == from_box["mesh"] and from_file["mesh"]["dim"] == 3
    assert from_file["objective"] == pytest.approx(from_box["objective"], rel=1e-9)


# ------------------------------------------------------------------- sweeps, 3-D


def _fake_result(folder, mesh, beta):
    folder.mkdir(parents=True)
    write_vtu(folder / "result.vtu", mesh, point_data={"beta_plus": beta})


def test_the_regime_strip_of_a_3d_sweep_shows_the_outer_surfaces(tmp_path):
    """One strip per case, each the outer surface of the body seen from its view direction
    (named in the title), coloured by β+ node by node: a box broken (β+ = 0) on its left
    half shows red over half its surface's patches, a sound one none."""
    from matplotlib.collections import PolyCollection

    from percussion.output.plots3d import view_direction, visible_faces
    from percussion.studies.regime_map import strip_figure

    m = hexmesh.box((4000.0, 200.0, 200.0), (20, 2, 2))
    left = m.nodes[:, 0] < 2000.0 - 1e-9
    _fake_result(tmp_path / "slow", m, np.ones(m.n_nodes))
    _fake_result(tmp_path / "fast", m, np.where(left, 0.0, 1.0))
    rows = [{"before.velocity": [0, -12500, 0], "folder": "fast", "status": "converged", "converged": True,
             "n_fragments": 2, "regime": "fractured"},
            {"before.velocity": [0, -6250, 0], "folder": "slow", "status": "converged", "converged": True,
             "n_fragments": 1, "regime": "not fractured"}]
    fig = strip_figure(tmp_path, rows, "before.velocity", "t")
    assert fig._suptitle.get_text() == "t (outer surface seen from (1, 2, 4))"
    assert view_direction(m) == (1.0, 2.0, 4.0)
    strips = [ax for ax in fig.axes if ax.texts]  # the colour bar has none
    texts = [[t.get_text() for t in ax.texts] for ax in strips]
    assert [t[0] for t in texts] == ["[0, -6250, 0]", "[0, -12500, 0]"]  # by the velocity's length
    n_patches = 4 * visible_faces(m, (1.0, 2.0, 4.0)).size  # four corner patches per face seen
    red = []
    for ax in strips:
        (coll,) = [c for c in ax.collections if isinstance(c, PolyCollection)]
        colours = coll.get_facecolor()
        assert len(coll.get_paths()) == n_patches
        red.append(np.mean(colours[:, 0] > 1.5 * colours[:, 2]))  # RdYlBu(0) is red, RdYlBu(1) blue
    assert red[0] == 0.0 and red[1] == pytest.approx(np.mean(left[m.boundary_facets[visible_faces(
        m, (1.0, 2.0, 4.0))]]), abs=1e-12)


@pytest.mark.slow
def test_sweep_of_falling_bar_3d_over_two_speeds(tmp_path, capsys):
    """``percussion sweep falling-bar-3d`` over 6.25 and 12.5 m/s on 50 × 2 × 2 cells: two
    converged cases, their outputs, the table read from their summaries (the volume
    fraction damaged, the kinetic energy before ½ ρ V |v|²) and the regime strip."""
    out = tmp_path / "sweep"
    code, err = run_cli(["sweep", "falling-bar-3d", "--vary", "before.velocity=[0,-6250,0];[0,-12500,0]",
                         "--set", "mesh.size=80", "--out", out, "--quiet"], capsys)
    assert code == 0, err
    names = ["velocity=0,-6250,0", "velocity=0,-12500,0"]
    for name in names:
        for f in (*RUN_FILES_3D, "case.json"):
            assert (out / name / f).is_file(), (name, f)
    data = json.loads((out / "sweep.json").read_text())
    assert [c["case"] for c in data["cases"]] == names
    rows = list(csv.DictReader(io.StringIO((out / "sweep.csv").read_text())))
    mass = 3e-5 * 4000.0 * 200.0 * 200.0
    for row, csv_row, v in zip(data["cases"], rows, (6250.0, 12500.0)):
        s = json.loads((out / row["folder"] / "summary.json").read_text())
        assert row["status"] == "converged" and row["before.velocity"] == [0, -v, 0]
        assert row["kinetic_energy_before"] == pytest.approx(0.5 * mass * v**2, rel=1e-12)
        assert row["damaged_volume_fraction"] == s["damaged_volume_fraction"]
        assert row["damaged_area_fraction"] is None and csv_row["damaged_area_fraction"] == ""
        assert row["objective"] == s["objective"] and float(csv_row["objective"]) == s["objective"]
        assert row["n_fragments"] == s["n_fragments"] and row["regime"] == s["regime"]["regime"]
    assert data["units"]["damaged_volume_fraction"] == "1 (3-D)"
    assert (out / "regime_map.png").stat().st_size > 10_000
