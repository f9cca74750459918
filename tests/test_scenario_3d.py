"""3-D scenarios: the keys of a box, a thick ring and a hexahedral mesh file, their
polygons, components and 3-vectors, the refusals, and the meshes up to
``validate_against_mesh``."""

import copy
import math
import tomllib

import meshio
import numpy as np
import pytest

from percussion.cli import main
from percussion.mesh import HexMesh, MeshError, QuadMesh, build_mesh, coarser, contact_nodes, read, validate_against_mesh
from percussion.mesh.files import split_tetrahedra
from percussion.mesh.gmsh import annulus_divisions
from percussion.mesh.hex import HEX_MIRROR, box, corner_jacobians
from percussion.scenario import ScenarioError, builtin_names, builtin_text, from_dict, load, to_dict, to_toml

MATERIAL = {"rho": 3e-5, "mu": 500.0, "lambda": 100.0, "r": 0.5, "q": 1.01, "c": 1000.0, "k": 0.1, "w": 2000.0}
BOTTOM = [[0.0, 0.0, 0.0], [400.0, 0.0, 0.0], [400.0, 0.0, 100.0], [0.0, 0.0, 100.0]]  # y = 0 under the brick
LEFT = [[0.0, 0.0, 0.0], [0.0, 200.0, 0.0], [0.0, 200.0, 100.0], [0.0, 0.0, 100.0]]  # x = 0
TOP = [[0.0, 200.0, 0.0], [100.0, 200.0, 0.0], [100.0, 200.0, 100.0], [0.0, 200.0, 100.0]]  # y = 200, x <= 100

BRICK = {
    "name": "brick",
    "geometry": {"kind": "box", "size": [400.0, 200.0, 100.0]},
    "mesh": {"nx": 4, "ny": 2, "nz": 2},
    "material": MATERIAL,
    "obstacles": [{"polygon": BOTTOM, "normal": [0.0, 1.0, 0.0], "lambda_s": 100.0}],
    "before": {"velocity": [0.0, -1000.0, 0.0]},
}
RING = {
    "name": "thick-ring",
    "geometry": {"kind": "annulus", "center": [0.0, 500.0], "inner_radius": 300.0, "outer_radius": 500.0,
                 "thickness": 200.0},
    "mesh": {"size": 50.0},
    "material": MATERIAL,
    "obstacles": [{"polygon": [[-500.0, 0.0, 0.0], [500.0, 0.0, 0.0], [500.0, 0.0, 200.0], [-500.0, 0.0, 200.0]],
                   "normal": [0.0, 1.0, 0.0], "lambda_s": 100.0, "gap": 5.0}],
    "before": {"velocity": [0.0, -1000.0, 0.0]},
}
BAR_2D = {
    "name": "bar",
    "geometry": {"kind": "rectangle", "length": 400.0, "height": 100.0},
    "mesh": {"nx": 4, "ny": 2},
    "material": MATERIAL,
    "obstacles": [{"segment": [[0.0, 0.0], [400.0, 0.0]], "normal": [0.0, 1.0], "lambda_s": 100.0}],
    "before": {"velocity": [0.0, -1000.0]},
}


def changed(base, *edits):
    """``base`` with each edit ``(path, value)`` applied: ``("obstacles.0.normal", [1, 0, 0])``;
    the value None removes the key."""
    data = copy.deepcopy(base)
    for path, value in edits:
        *keys, last = path.split(".")
        table = data
        for k in keys:
            table = table[int(k)] if k.isdigit() else table.setdefault(k, {})
        if value is None:
            table.pop(last, None)
        elif isinstance(table, list):
            table[int(last)] = value
        else:
            table[last] = value
    return data


# ----------------------------------------------------------------------------- the keys


def test_a_box_scenario_reads_every_3d_key():
    data = changed(
        BRICK,
        ("geometry.origin", [10.0, 20.0, 30.0]),
        ("obstacles.0.polygon", [[10.0, 20.0, 30.0], [410.0, 20.0, 30.0], [410.0, 20.0, 130.0], [10.0, 20.0, 130.0]]),
        ("obstacles.0.normal", [0.0, 2.0, 0.0]),
        ("obstacles.0.lambda_s", None),
        ("obstacles.0.lambda_n", 50.0),
        ("obstacles.0.lambda_t", 0.0),
        ("obstacles.0.gap", 1.5),
        ("clamped", [{"polygon": [[10.0, 20.0, 30.0], [10.0, 220.0, 30.0], [10.0, 220.0, 130.0], [10.0, 20.0, 130.0]],
                      "components": ["x", "z"]}]),
        ("percussions", [{"polygon": [[10.0, 220.0, 30.0], [110.0, 220.0, 30.0], [110.0, 220.0, 130.0]],
                          "impulse": [0.0, -3.0, 1.0]}]),
        ("before.angular_velocity", [0.5, -1.0, 2.0]),
    )
    s = from_dict(data)
    assert s.geometry.dim == 3 and s.geometry.size == (400.0, 200.0, 100.0) and s.geometry.origin == (10.0, 20.0, 30.0)
    assert (s.mesh.nx, s.mesh.ny, s.mesh.nz) == (4, 2, 2)
    o = s.obstacles[0]
    assert o.segment is None and o.dim == 3 and o.polygon[1] == (410.0, 20.0, 30.0)
    assert o.normal == (0.0, 1.0, 0.0) and (o.normal_constant, o.tangential_constant, o.gap) == (50.0, 0.0, 1.5)
    assert s.clamped[0].components == ("x", "z") and s.clamped[0].dim == 3 and s.clamped[0].segment is None
    assert s.percussions[0].impulse == (0.0, -3.0, 1.0) and len(s.percussions[0].polygon) == 3
    assert s.before.velocity == (0.0, -1000.0, 0.0) and s.before.angular_velocity == (0.5, -1.0, 2.0)


def test_3d_defaults_are_zero_3_vectors_and_the_origin():
    s = from_dict(changed(BRICK, ("before", {}), ("mesh", {"size": 50.0})))
    assert s.geometry.origin == (0.0, 0.0, 0.0)
    assert s.before.velocity == (0.0, 0.0, 0.0) and s.before.angular_velocity == (0.0, 0.0, 0.0)
    assert s.clamped == () and s.mesh.divisions_3d(s.geometry.size) == (8, 4, 2)
    clamp = from_dict(changed(BRICK, ("clamped", [{"polygon": LEFT}]))).clamped[0]
    assert clamp.components is None  # every component
    # a 2-D scenario keeps its 2-vector and scalar defaults and its components among x, y
    s2 = from_dict(changed(BAR_2D, ("before", {}), ("clamped", [{"segment": [[0.0, 0.0], [0.0, 100.0]],
                                                                "components": ["y"]}])))
    assert s2.geometry.dim == 2 and s2.before.velocity == (0.0, 0.0) and s2.before.angular_velocity == 0.0
    assert s2.clamped[0].components == ("y",)


def test_a_thick_ring_reads_its_thickness_and_layers():
    s = from_dict(changed(RING, ("mesh.nz", 3)))
    assert s.geometry.dim == 3 and s.geometry.thickness == 200.0 and (s.mesh.size, s.mesh.nz) == (50.0, 3)
    assert from_dict(changed(RING, ("geometry.thickness", None), ("obstacles.0", BAR_2D["obstacles"][0]),
                             ("before.velocity", [0.0, -1.0]))).geometry.dim == 2  # no thickness: the flat ring


# ----------------------------------------------------------------------------- refusals

SQUARE = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]
STAR = [[math.cos(0.8 * math.pi * k), math.sin(0.8 * math.pi * k), 0.0] for k in range(5)]

REFUSED = [
    ("non-planar polygon", changed(BRICK, ("obstacles.0.polygon", [[0, 0, 0], [400, 0, 0], [400, 1, 100], [0, 0, 100]])),
     ["obstacles[0].polygon = ", "is not planar: vertex", "off the plane"]),
    ("non-convex polygon", changed(BRICK, ("obstacles.0.polygon", [[0, 0, 0], [400, 0, 0], [200, 0, 20], [400, 0, 100],
                                                                   [0, 0, 100]])),
     ["obstacles[0].polygon = ", "is not convex: it turns the other way at vertex 2"]),
    ("bow-tie polygon", changed(BRICK, ("clamped", [{"polygon": [SQUARE[0], SQUARE[2], SQUARE[1], SQUARE[3]]}])),
     ["clamped[0].polygon = ", "is not convex"]),
    ("star polygon", changed(BRICK, ("percussions", [{"polygon": STAR, "impulse": [0.0, 0.0, 1.0]}])),
     ["percussions[0].polygon = ", "intersects itself: its edges go 2 times around"]),
    ("two vertices", changed(BRICK, ("obstacles.0.polygon", [[0, 0, 0], [400, 0, 0]])),
     ["obstacles[0].polygon = [[0, 0, 0], [400, 0, 0]] has too few vertices: a polygon needs at least 3, got 2 entries"]),
    ("repeated vertex", changed(BRICK, ("obstacles.0.polygon", [[0, 0, 0], [400, 0, 0], [400, 0, 0], [0, 0, 100]])),
     ["obstacles[0].polygon = ", "repeats a vertex: vertices 1 and 2 are the same point"]),
    ("vertices on a line", changed(BRICK, ("obstacles.0.polygon", [[0, 0, 0], [100, 0, 0], [300, 0, 0]])),
     ["obstacles[0].polygon = ", "is degenerate: its vertices lie on one line"]),
    ("vertex of 2 numbers", changed(BRICK, ("obstacles.0.polygon", [[0, 0, 0], [400, 0], [0, 0, 100]])),
     ["obstacles[0].polygon[1] = [400, 0] has the wrong shape: expected [x, y, z] (3 numbers), got 2 entries"]),
    ("normal not normal to the polygon", changed(BRICK, ("obstacles.0.normal", [0.0, 1.0, 0.1])),
     ["obstacles[0].normal = ", "is not normal to obstacles[0].polygon: it is 5.71 degrees off the polygon's normal",
      "[0.0, -1.0, 0.0]"]),
    ("segment in 3-D", changed(BRICK, ("obstacles.0", {"segment": [[0.0, 0.0], [400.0, 0.0]], "normal": [0.0, 1.0],
                                                       "lambda_s": 1.0})),
     ["obstacles[0].segment = [[0.0, 0.0], [400.0, 0.0]] is a 2-D segment, but the scenario is 3-D: "
      'geometry.kind = "box"; give obstacles[0].polygon = [[x, y, z], ...]']),
    ("segment clamp on a thick ring", changed(RING, ("clamped", [{"segment": [[0.0, 0.0], [1.0, 0.0]]}])),
     ['clamped[0].segment = [[0.0, 0.0], [1.0, 0.0]] is a 2-D segment, but the scenario is 3-D: geometry.kind = '
      '"annulus" with a geometry.thickness']),
    ("polygon in 2-D", changed(BAR_2D, ("percussions", [{"polygon": BOTTOM, "impulse": [0.0, 1.0]}])),
     ['percussions[0].polygon = [[0.0, 0.0, 0.0], ', 'is a 3-D polygon, but the scenario is 2-D: geometry.kind = '
      '"rectangle"; give percussions[0].segment = [[x0, y0], [x1, y1]] instead']),
    ("segment and polygon", changed(BRICK, ("obstacles.0.segment", [[0.0, 0.0], [1.0, 0.0]])),
     ["obstacles[0].segment and obstacles[0].polygon are both given: give a segment (2-D) or a polygon (3-D), not both"]),
    ("neither segment nor polygon", changed(BRICK, ("clamped", [{"components": ["x"]}])),
     ["clamped[0].segment is missing: each [[clamped]] needs a segment = [[x0, y0], [x1, y1]] (2-D) or a polygon"]),
    ("2-vector velocity in 3-D", changed(BRICK, ("before.velocity", [0.0, -1000.0])),
     ['before.velocity = [0.0, -1000.0] has the wrong shape: expected [x, y, z] (3 numbers), got 2 entries (the '
      'scenario is 3-D: geometry.kind = "box")']),
    ("3-vector velocity in 2-D", changed(BAR_2D, ("before.velocity", [0.0, -1000.0, 0.0])),
     ["before.velocity = [0.0, -1000.0, 0.0] has the wrong shape: expected [x, y] (2 numbers), got 3 entries (the "
      'scenario is 2-D: geometry.kind = "rectangle")']),
    ("4-vector velocity", changed(BRICK, ("before.velocity", [0.0, 0.0, 0.0, 1.0])),
     ["before.velocity = [0.0, 0.0, 0.0, 1.0] has the wrong shape: expected [x, y] (2 numbers, 2-D) or [x, y, z] "
      "(3 numbers, 3-D), got 4 entries"]),
    ("scalar angular velocity in 3-D", changed(BRICK, ("before.angular_velocity", 2.0)),
     ["before.angular_velocity = 2.0 has the wrong type: expected [wx, wy, wz] (3 numbers, rad/s), got a number",
      "e.g. [0.0, 0.0, 2.0] turns about z"]),
    ("vector angular velocity in 2-D", changed(BAR_2D, ("before.angular_velocity", [0.0, 0.0, 2.0])),
     ["before.angular_velocity = [0.0, 0.0, 2.0] has the wrong type: expected a number"]),
    ("2-vector normal with a polygon", changed(BRICK, ("obstacles.0.normal", [0.0, 1.0])),
     ["obstacles[0].normal = [0.0, 1.0] has the wrong shape: expected [x, y, z] (3 numbers), got 2 entries (it goes "
      "with obstacles[0].polygon, a 3-D polygon)"]),
    ("3-vector impulse with a segment", changed(BAR_2D, ("percussions", [{"segment": [[0.0, 100.0], [100.0, 100.0]],
                                                                          "impulse": [0.0, -1.0, 0.0]}])),
     ["percussions[0].impulse = [0.0, -1.0, 0.0] has the wrong shape: expected [x, y] (2 numbers), got 3 entries"]),
    ("z component in 2-D", changed(BAR_2D, ("clamped", [{"segment": [[0.0, 0.0], [0.0, 100.0]], "components": ["z"]}])),
     ['clamped[0].components = ["z"] names "z", but clamped[0] gives a segment (2-D): the components of a 2-D '
      'scenario are "x" and "y"']),
    ("unknown component", changed(BRICK, ("clamped", [{"polygon": LEFT, "components": ["x", "w"]}])),
     ['clamped[0].components[1] = "w" is not a component name: they are "x", "y" and (3-D) "z"']),
    ("repeated component", changed(BRICK, ("clamped", [{"polygon": LEFT, "components": ["z", "z"]}])),
     ['clamped[0].components = ["z", "z"] repeats "z": name each component once']),
    ("no component", changed(BRICK, ("clamped", [{"polygon": LEFT, "components": []}])),
     ["clamped[0].components = [] is empty: name the components the clamp fixes"]),
    ("box of zero height", changed(BRICK, ("geometry.size", [400.0, 0.0, 100.0])),
     ["geometry.size = [400.0, 0.0, 100.0] is out of range: every side of the box must be > 0 (size[1] = 0.0)"]),
    ("box of negative width", changed(BRICK, ("geometry.size", [400.0, 200.0, -1.0])),
     ["geometry.size = [400.0, 200.0, -1.0] is out of range: every side of the box must be > 0 (size[2] = -1.0)"]),
    ("box of two sides", changed(BRICK, ("geometry.size", [400.0, 200.0])),
     ["geometry.size = [400.0, 200.0] has the wrong shape: expected [Lx, Ly, Lz] (3 numbers, mm), got 2 entries"]),
    ("box without a size", changed(BRICK, ("geometry.size", None)),
     ['geometry.size is missing: it is required when geometry.kind = "box"']),
    ("box origin of 2 numbers", changed(BRICK, ("geometry.origin", [0.0, 0.0])),
     ['geometry.origin = [0.0, 0.0] has the wrong shape: expected [x, y, z] (3 numbers), got 2 entries (the scenario '
      'is 3-D: geometry.kind = "box")']),
    ("box without nz", changed(BRICK, ("mesh.nz", None)),
     ['mesh.nz is missing: a geometry.kind = "box" needs a mesh: give either mesh.size (the element size, mm) or '
      "mesh.nx, mesh.ny and mesh.nz"]),
    ("box with size and counts", changed(BRICK, ("mesh.size", 50.0)),
     ["mesh.size = 50.0 and mesh.nx = 4 are both given"]),
    ("ring of zero thickness", changed(RING, ("geometry.thickness", 0.0)),
     ["geometry.thickness = 0.0 is out of range: thickness must be > 0"]),
    ("layers of a flat ring", changed(RING, ("geometry.thickness", None), ("mesh.nz", 2)),
     ['mesh.nz = 2 is not used when geometry.kind = "annulus" has no geometry.thickness (a flat ring)']),
    ("thickness of a rectangle", changed(BAR_2D, ("geometry.thickness", 10.0)),
     ['geometry.thickness = 10.0 is not used when geometry.kind = "rectangle"; remove it']),
    ("nz of a rectangle", changed(BAR_2D, ("mesh.nz", 2)),
     ['mesh.nz = 2 is not used when geometry.kind = "rectangle"; remove it']),
    ("segments and polygons in a mesh file", {**changed(BRICK, ("clamped", [{"segment": [[0.0, 0.0], [0.0, 1.0]]}])),
                                              "geometry": {"kind": "mesh", "file": "brick.vtu"}, "mesh": {}},
     ["obstacles[0]", "clamped[0] gives a segment (2-D) and obstacles[0] a polygon (3-D): the obstacles, clamps and "
      "percussions of a scenario are all segments (2-D) or all polygons (3-D)"]),
]


@pytest.mark.parametrize(("data", "fragments"), [pytest.param(d, f, id=i) for i, d, f in REFUSED])
def test_bad_3d_input_is_refused_in_one_line_naming_the_key(data, fragments):
    with pytest.raises(ScenarioError) as err:
        from_dict(data)
    message = str(err.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message


def test_the_cli_refuses_a_bad_3d_scenario_with_exit_2(tmp_path, capsys):
    text = builtin_text("falling-bar-3d").replace("velocity = [0.0, -12500.0, 0.0]", "velocity = [0.0, -12500.0]")
    path = tmp_path / "bar.toml"
    path.write_text(text)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "before.velocity = [0.0, -12500.0] has the wrong shape" in err
    assert not (tmp_path / "out").exists()


def test_a_3d_velocity_override_takes_3_vectors():
    assert load("falling-bar-3d", ["before.velocity=[0, 0, -5000]"]).before.velocity == (0.0, 0.0, -5000.0)
    with pytest.raises(ScenarioError, match=r"before.velocity = \[0.0, -5000.0\] has the wrong shape: expected "
                                            r"\[x, y, z\] .*\(from --set before.velocity=\[0,-5000\]\)"):
        load("falling-bar-3d", ["before.velocity=[0,-5000]"])
    with pytest.raises(ScenarioError, match=r"angular_velocity = 1.0 has the wrong type.*from --set"):
        load("falling-bar-3d", ["before.angular_velocity=1.0"])
    assert load("falling-bar-3d", ["before.angular_velocity=[0, 1, 0]"]).before.angular_velocity == (0.0, 1.0, 0.0)
    # the size replaces a box's nx, ny and nz; a count replaces its size
    s = load("falling-bar-3d", ["mesh.size=100"])
    assert (s.mesh.nx, s.mesh.ny, s.mesh.nz, s.mesh.divisions_3d(s.geometry.size)) == (None, None, None, (40, 2, 2))
    s = load("falling-bar-3d", ["mesh.nz=4"])
    assert (s.mesh.nx, s.mesh.ny, s.mesh.nz, s.mesh.size) == (100, 5, 4, None)


def test_a_thick_rings_size_override_keeps_its_layers(tmp_path):
    path = tmp_path / "ring.toml"
    path.write_text(to_toml(from_dict(changed(RING, ("mesh.nz", 3)))))
    s = load(path, ["mesh.size=25"])
    assert (s.mesh.size, s.mesh.nz) == (25.0, 3)


# ----------------------------------------------------------------------------- meshes


def test_a_box_mesh_has_its_counts_and_volume():
    s = from_dict(changed(BRICK, ("geometry.origin", [1.0, 2.0, 3.0]),
                          ("obstacles.0.polygon", [[p[0] + 1.0, p[1] + 2.0, p[2] + 3.0] for p in BOTTOM])))
    m = build_mesh(s)
    assert isinstance(m, HexMesh) and m.dim == 3
    assert (m.n_nodes, m.n_cells) == (5 * 3 * 3, 4 * 2 * 2)
    assert m.cell_volumes.sum() == pytest.approx(400.0 * 200.0 * 100.0, rel=1e-14)
    np.testing.assert_allclose(m.bounding_box[0], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(m.bounding_box[1], [401.0, 202.0, 103.0])
    sized = build_mesh(from_dict(changed(BRICK, ("mesh", {"size": 50.0}))))
    assert sized.n_cells == 8 * 4 * 2 and np.allclose(sized.cell_volumes, 50.0**3)


def test_a_thick_ring_is_hexahedra_of_the_rings_volume():
    """Volume ``t π(R² − r²) sin θ/θ`` (the nodes on both cylinders, ``θ = 2π/n_around``),
    every corner Jacobian positive, the layers from the size or ``nz``."""
    s = from_dict(RING)
    m = build_mesh(s)
    n_radial, n_around = annulus_divisions(300.0, 500.0, 50.0)
    layers = 4  # 200 / 50
    assert isinstance(m, HexMesh) and m.n_cells == n_radial * n_around * layers
    assert m.n_nodes == (n_radial + 1) * n_around * (layers + 1)
    theta = 2 * math.pi / n_around
    exact = 200.0 * math.pi * (500.0**2 - 300.0**2)
    assert m.cell_volumes.sum() == pytest.approx(exact * math.sin(theta) / theta, rel=1e-12)
    assert m.cell_volumes.sum() == pytest.approx(exact, rel=0.02)
    assert corner_jacobians(m.nodes, m.cells).min() > 0
    r = np.hypot(m.nodes[:, 0], m.nodes[:, 1] - 500.0)
    assert np.all((np.abs(r - 300.0) < 1e-9) | (np.abs(r - 500.0) < 1e-9) | ((r > 300.0) & (r < 500.0)))
    assert set(np.unique(m.nodes[:, 2])) == {0.0, 50.0, 100.0, 150.0, 200.0}
    assert build_mesh(from_dict(changed(RING, ("mesh.nz", 1)))).n_cells == n_radial * n_around
    validate_against_mesh(s, m)
    touching = contact_nodes(m, s.obstacles[0])
    # the bottom line and the outer circle's next nodes, 500 (1 - cos θ) = 3.6 mm up, within the gap of 5 mm,
    # in each of the 5 layers of nodes
    assert 500.0 * (1 - math.cos(theta)) < 5.0 < 500.0 * (1 - math.cos(2 * theta))
    assert touching.size == 3 * 5 and np.all(m.nodes[touching, 1] <= 5.0 + 1e-9)
    assert np.sum(np.abs(m.nodes[touching, 0]) < 1e-9) == 5 and np.allclose(r[touching], 500.0)


def _write(path, nodes, cells, kind="hexahedron", extra=()):
    meshio.write(path, meshio.Mesh(np.asarray(nodes, float), [(kind, np.asarray(cells)), *extra]))


@pytest.mark.parametrize("suffix", [".vtu", ".msh"])
def test_a_hexahedral_file_is_read_as_a_hexmesh(tmp_path, suffix):
    b = box((400.0, 200.0, 100.0), (4, 2, 2))
    path = tmp_path / f"brick{suffix}"
    extra = [("quad", b.boundary_facets)]  # boundary tags: ignored
    if suffix == ".msh":
        meshio.write(path, meshio.Mesh(b.nodes, [("hexahedron", b.cells), *extra]), file_format="gmsh22", binary=False)
    else:
        _write(path, b.nodes, b.cells, extra=extra)
    m = read(path)
    assert isinstance(m, HexMesh) and (m.n_nodes, m.n_cells) == (45, 16)
    assert m.cell_volumes.sum() == pytest.approx(8e6, rel=1e-14)
    s = from_dict({**BRICK, "geometry": {"kind": "mesh", "file": path.name}, "mesh": {}}, base_dir=tmp_path)
    assert s.geometry.dim is None and s.before.angular_velocity == (0.0, 0.0, 0.0)  # the polygons say 3-D
    mesh = build_mesh(s)
    assert isinstance(mesh, HexMesh)
    validate_against_mesh(s, mesh)


def test_a_2d_file_is_still_read_as_a_quadmesh(tmp_path):
    nodes = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]
    _write(tmp_path / "square.vtu", nodes, [[0, 1, 2, 3]], kind="quad")
    m = read(tmp_path / "square.vtu")
    assert isinstance(m, QuadMesh) and m.dim == 2 and m.cell_areas.sum() == pytest.approx(1.0)


def test_mirrored_hexahedra_are_reoriented_and_twisted_ones_refused(tmp_path):
    b = box((2.0, 1.0, 1.0), (2, 1, 1))
    cells = b.cells.copy()
    cells[1] = cells[1][HEX_MIRROR]  # every corner Jacobian negative
    assert np.all(corner_jacobians(b.nodes, cells[1:]) < 0)
    _write(tmp_path / "mirrored.vtu", b.nodes, cells)
    m = read(tmp_path / "mirrored.vtu")
    assert m.cell_volumes.tolist() == pytest.approx([1.0, 1.0])
    twisted = b.cells.copy()
    twisted[1, [0, 1]] = twisted[1, [1, 0]]  # two corners swapped: inverted in part
    _write(tmp_path / "twisted.vtu", b.nodes, twisted)
    with pytest.raises(MeshError, match=r"twisted.vtu: 1 hexahedron\(s\) have a non-positive Jacobian; cell 1 is "
                                        r"degenerate or badly distorted: nodes \[2, 1, "):
        read(tmp_path / "twisted.vtu")


def test_tetrahedra_are_split_into_four_hexahedra_each(tmp_path):
    """The cube cut into 6 tetrahedra (Kuhn): 24 hexahedra of the cube's volume, every
    corner Jacobian positive; the split is said in the mesh's notes."""
    corners = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=float)
    paths = [(1, 3), (1, 5), (2, 3), (2, 6), (4, 5), (4, 6)]  # 0 -> a -> b -> 7 along the edges
    tetra = np.array([[0, a, b, 7] for a, b in paths])
    _write(tmp_path / "cube.vtu", corners, tetra, kind="tetra")
    m = read(tmp_path / "cube.vtu")
    assert isinstance(m, HexMesh) and m.n_cells == 24
    assert m.n_nodes == 8 + 19 + 18 + 6  # vertices, edges, faces, centroids
    assert m.cell_volumes.sum() == pytest.approx(1.0, rel=1e-12) and corner_jacobians(m.nodes, m.cells).min() > 0
    assert "its 6 tetrahedra are split into four hexahedra each" in m.notes[0]
    assert m.n_pieces == 1 and len(m.boundary_facets) == 6 * 2 * 3  # each cube face: two triangles, three quads each
    nodes, cells = split_tetrahedra(corners, tetra[:, [1, 0, 2, 3]])  # negatively oriented: turned
    assert HexMesh(nodes, cells).cell_volumes.sum() == pytest.approx(1.0)


@pytest.mark.parametrize(("cells", "message"), [
    ([("wedge", [[0, 1, 2, 3, 4, 5]])], "has volume cells other than 8-node hexahedra and 4-node tetrahedra (1 wedge)"),
    ([("hexahedron20", [list(range(20))])], "(1 hexahedron20)"),
    ([("hexahedron", [[0, 1, 2, 3, 4, 5, 6, 7]]), ("tetra", [[0, 1, 3, 4]])], "mixes hexahedra and tetrahedra"),
    ([("hexahedron", [[0, 1, 2, 3, 4, 5, 6, 7]]), ("quad", [[8, 9, 10, 11]])],
     "mixes 2-D and 3-D cells: 1 of its 1 quad cells are not on the boundary of its volume cells"),
])
def test_other_volume_cells_and_mixed_files_are_refused(tmp_path, cells, message):
    cube = [[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in (0, 1, 3, 2, 4, 5, 7, 6)]
    points = np.array(cube + [[5.0, 0.0, 0.0], [6.0, 0.0, 0.0], [6.0, 1.0, 0.0], [5.0, 1.0, 0.0]]
                      + [[0.0, 0.0, 2.0 + k] for k in range(8)])
    path = tmp_path / "body.vtu"
    meshio.write(path, meshio.Mesh(points, [(k, np.asarray(c)) for k, c in cells]))
    with pytest.raises(MeshError) as err:
        read(path)
    assert message in str(err.value) and "body.vtu" in str(err.value)


# ----------------------------------------------------------------------------- against the mesh


def test_a_polygon_clamp_covering_a_face_is_accepted_and_one_on_an_edge_refused():
    s = from_dict(changed(BRICK, ("clamped", [{"polygon": LEFT, "components": ["z"]}]),
                          ("percussions", [{"polygon": TOP, "impulse": [0.0, -1.0, 0.0]}])))
    m = build_mesh(s)
    validate_against_mesh(s, m)
    edge = [[0.0, 0.0, 0.0], [0.0, 200.0, 0.0], [-50.0, 200.0, 0.0], [-50.0, 0.0, 0.0]]  # only the edge z = 0 of x = 0
    bad = from_dict(changed(BRICK, ("clamped", [{"polygon": edge}])))
    with pytest.raises(ScenarioError, match=r"clamped\[0\] \(polygon \[\[0.0, 0.0, 0.0\], .*\) covers no boundary face "
                                            r"of the body: it must lie on the boundary and cover at least one element "
                                            r"face \(3 boundary node\(s\) on it\)"):
        validate_against_mesh(bad, m)
    narrow = [[0.0, 0.0, 0.0], [0.0, 50.0, 0.0], [0.0, 50.0, 100.0], [0.0, 0.0, 100.0]]  # half a cell wide
    with pytest.raises(ScenarioError, match=r"percussions\[0\] .* covers no boundary face"):
        validate_against_mesh(from_dict(changed(BRICK, ("percussions", [{"polygon": narrow,
                                                                         "impulse": [1.0, 0.0, 0.0]}]))), m)


def test_an_obstacle_from_the_wrong_side_or_missing_the_body_is_refused():
    m = build_mesh(from_dict(BRICK))
    wrong = from_dict(changed(BRICK, ("obstacles.0.normal", [0.0, -1.0, 0.0])))
    with pytest.raises(ScenarioError, match=r"obstacles\[0\].normal = \[0.0, -1.0, 0.0\] points away from the body: "
                                            r".*flip it to \[0.0, 1.0, 0.0\]"):
        validate_against_mesh(wrong, m)
    below = [[p[0], -30.0, p[2]] for p in BOTTOM]  # 30 mm under the brick, gap 0
    missing = from_dict(changed(BRICK, ("obstacles.0.polygon", below)))
    with pytest.raises(ScenarioError, match=r"obstacles\[0\] \(polygon .*touches no boundary node of the body; "
                                            r"increase its gap or move it \(the nearest boundary node is 30 mm away\)"):
        validate_against_mesh(missing, m)
    validate_against_mesh(from_dict(changed(BRICK, ("obstacles.0.polygon", below), ("obstacles.0.gap", 30.0))), m)
    # beside the brick: the nearest node is the corner (400, 0, 0), at distance hypot(100, 30) from the polygon's edge
    beside = [[500.0, -30.0, 0.0], [900.0, -30.0, 0.0], [900.0, -30.0, 100.0], [500.0, -30.0, 100.0]]
    with pytest.raises(ScenarioError, match=rf"nearest boundary node is {math.hypot(100.0, 30.0):.6g} mm away"):
        validate_against_mesh(from_dict(changed(BRICK, ("obstacles.0.polygon", beside))), m)
    # the corner floor: the lowest corner of the brick touches, the normal points up into it
    floor = [[-960.0, -140.0, 390.0], [240.0, -940.0, 390.0], [960.0, 140.0, -390.0], [-240.0, 940.0, -390.0]]
    tilted = changed(BRICK, ("obstacles.0.polygon", floor), ("obstacles.0.normal", [2.0, 3.0, 6.0]))
    validate_against_mesh(from_dict(tilted), m)
    with pytest.raises(ScenarioError, match="points away from the body"):
        validate_against_mesh(from_dict(changed(tilted, ("obstacles.0.normal", [-2.0, -3.0, -6.0]))), m)


def test_a_mesh_files_dimension_is_checked_against_the_scenario(tmp_path):
    b = box((400.0, 200.0, 100.0), (4, 2, 2))
    _write(tmp_path / "brick.vtu", b.nodes, b.cells)
    flat = changed(BAR_2D, ("geometry", {"kind": "mesh", "file": "brick.vtu"}), ("mesh", None))
    s = from_dict(flat, base_dir=tmp_path)
    with pytest.raises(ScenarioError, match=r"obstacles\[0\].segment = \[\[0.0, 0.0\], \[400.0, 0.0\]\] is a 2-D "
                                            r'segment, but the mesh of geometry.file = "brick.vtu" is 3-D \(hexahedra\); '
                                            r"give obstacles\[0\].polygon"):
        validate_against_mesh(s, build_mesh(s))
    q = tmp_path / "bar.vtu"
    _write(q, [[0.0, 0.0, 0.0], [400.0, 0.0, 0.0], [400.0, 100.0, 0.0], [0.0, 100.0, 0.0]], [[0, 1, 2, 3]], kind="quad")
    s3 = from_dict(changed(BRICK, ("geometry", {"kind": "mesh", "file": "bar.vtu"}), ("mesh", None)), base_dir=tmp_path)
    with pytest.raises(ScenarioError, match=r'obstacles\[0\].polygon = .* is a 3-D polygon, but the mesh of '
                                            r'geometry.file = "bar.vtu" is 2-D \(quadrilaterals\)'):
        validate_against_mesh(s3, build_mesh(s3))
    # a percussion-free mesh-file scenario at rest without items: the velocity's length is checked on the mesh
    bare = from_dict({"name": "x", "geometry": {"kind": "mesh", "file": "brick.vtu"}, "material": MATERIAL,
                      "before": {"velocity": [0.0, 1.0]}, "clamped": []}, base_dir=tmp_path)
    from percussion.mesh.boundary import check_dimension

    with pytest.raises(ScenarioError, match=r"before.velocity = \[0.0, 1.0\] has the wrong shape: expected \[x, y, z\] "
                                            r'\(3 numbers\), got 2 entries \(the mesh of geometry.file = "brick.vtu" is '
                                            r"3-D"):
        check_dimension(bare, build_mesh(bare))


def test_the_cli_refuses_a_segment_on_a_hexahedral_file_with_exit_2(tmp_path, capsys):
    b = box((400.0, 200.0, 100.0), (4, 2, 2))
    _write(tmp_path / "brick.vtu", b.nodes, b.cells)
    path = tmp_path / "s.toml"
    path.write_text(to_toml(from_dict(changed(BAR_2D, ("geometry", {"kind": "mesh", "file": "brick.vtu"}),
                                              ("mesh", None)))))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a 2-D segment, but the mesh of geometry.file" in err


# ----------------------------------------------------------------------------- coarser, built-ins, round trip


def test_coarser_halves_a_box_and_a_thick_ring():
    s = from_dict(changed(BRICK, ("mesh", {"nx": 8, "ny": 3, "nz": 1})))
    c = coarser(s).mesh
    assert (c.nx, c.ny, c.nz) == (4, 1, 1)
    assert coarser(from_dict(changed(BRICK, ("mesh", {"size": 50.0})))).mesh.divisions_3d((400.0, 200.0, 100.0)) == (4, 2, 1)
    assert coarser(from_dict(changed(BRICK, ("mesh", {"nx": 1, "ny": 1, "nz": 1})))) is None
    ring = coarser(from_dict(changed(RING, ("mesh.nz", 4))))
    assert (ring.mesh.size, ring.mesh.nz) == (100.0, 2) and ring.geometry.thickness == 200.0
    plain = coarser(from_dict(RING))
    assert (plain.mesh.size, plain.mesh.nz) == (100.0, None)
    assert build_mesh(plain).n_cells * 8 == pytest.approx(build_mesh(from_dict(RING)).n_cells, rel=0.1)


@pytest.mark.parametrize(("name", "cells", "touching"), [("falling-bar-3d", 2500, [30, 30, 30]), ("corner-impact", 64, [5])])
def test_the_3d_builtins_parse_mesh_and_validate(name, cells, touching):
    assert name in builtin_names()
    s = load(name)
    assert s.geometry.dim == 3 and s.description and len(s.description) <= 70
    m = build_mesh(s)
    assert isinstance(m, HexMesh) and m.n_cells == cells
    validate_against_mesh(s, m)
    assert [contact_nodes(m, o).size for o in s.obstacles] == touching
    assert from_dict(tomllib.loads(builtin_text(name))) == s.__class__(**{**s.__dict__, "base_dir": None})


def test_the_3d_bar_is_the_2d_bar_extruded():
    bar3, bar2 = to_dict(load("falling-bar-3d")), to_dict(load("falling-bar"))
    assert bar3["material"] == bar2["material"] and bar3["thermal"] == bar2["thermal"]
    assert bar3["geometry"]["size"] == [bar2["geometry"]["length"], bar2["geometry"]["height"], 200.0]
    assert bar3["before"]["velocity"] == [*bar2["before"]["velocity"], 0.0]
    for o3, o2 in zip(bar3["obstacles"], bar2["obstacles"], strict=True):
        (x0, y0), (x1, _) = o2["segment"]
        assert o3["polygon"] == [[x0, y0, 0.0], [x1, y0, 0.0], [x1, y0, 200.0], [x0, y0, 200.0]]
        assert o3["normal"] == [*o2["normal"], 0.0] and o3["lambda_s"] == o2["lambda_s"]


def test_the_corner_impact_falls_along_the_floor_normal():
    s = load("corner-impact")
    n = np.asarray(s.obstacles[0].normal)
    np.testing.assert_allclose(n, np.array([-2.0, 6.0, -3.0]) / 7.0, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(s.before.velocity), -14000.0 * n, rtol=1e-14)
    m = build_mesh(s)
    heights = (m.nodes - [400.0, 0.0, 100.0]) @ n
    assert heights.min() == 0.0 and np.sum(heights == 0.0) == 1  # one corner on the floor, the brick above it
    assert np.all(heights[np.any(m.nodes != [400.0, 0.0, 100.0], axis=1)] > 0.0)


def test_a_3d_scenario_round_trips_through_toml(tmp_path):
    data = changed(
        BRICK,
        ("obstacles.0.normal", [0.0, 1.0, 0.0]),
        ("clamped", [{"polygon": LEFT, "components": ["x", "y"]}]),
        ("percussions", [{"polygon": TOP, "impulse": [0.0, -2.0, 0.5]}]),
        ("before.angular_velocity", [0.1, 0.2, 0.3]),
    )
    s = from_dict(data)
    path = tmp_path / "again.toml"
    path.write_text(to_toml(s))
    again = load(path)
    assert again == s.__class__(**{**s.__dict__, "base_dir": tmp_path, "source": str(path)})
    assert to_dict(again) == to_dict(s)
    ring = from_dict(changed(RING, ("mesh.nz", 3)))
    (tmp_path / "ring.toml").write_text(to_toml(ring))
    assert to_dict(load(tmp_path / "ring.toml")) == to_dict(ring)


def test_the_docs_3d_example_is_a_valid_scenario():
    from pathlib import Path

    guide = (Path(__file__).parents[1] / "docs" / "scenarios.md").read_text(encoding="utf-8")
    section = guide.split("## 3-D scenarios", 1)[1]
    example = section.split("```toml\n", 1)[1].split("```", 1)[0]
    s = from_dict(tomllib.loads(example))
    m = build_mesh(s)
    validate_against_mesh(s, m)
    assert m.n_cells == 64 and s.clamped[0].components == ("z",) and s.before.angular_velocity == (0.0, 0.0, 0.5)


def test_a_normal_nearly_normal_to_its_polygon_becomes_the_polygons():
    """Within 1e-4 rad the polygon's own normal replaces the given one (on its side), so
    that the whole face of gap 0 touches: 5 x 3 nodes of the bottom, none lost to the
    tilt of 5e-5 rad (100 mm across it: 5e-3 mm off the face)."""
    s = from_dict(changed(BRICK, ("obstacles.0.normal", [0.0, 1.0, 5e-5])))
    assert s.obstacles[0].normal == (0.0, 1.0, 0.0)
    assert contact_nodes(build_mesh(s), s.obstacles[0]).size == 15
    exact = from_dict(changed(BRICK, ("obstacles.0.normal", [0.0, 2.0, 0.0])))
    assert exact.obstacles[0].normal == (0.0, 1.0, 0.0)
    floor = [[-960.0, -140.0, 390.0], [240.0, -940.0, 390.0], [960.0, 140.0, -390.0], [-240.0, 940.0, -390.0]]
    typed = from_dict(changed(BRICK, ("obstacles.0.polygon", floor), ("obstacles.0.normal", [0.2857, 0.4286, 0.8571])))
    np.testing.assert_allclose(typed.obstacles[0].normal, np.array([2.0, 3.0, 6.0]) / 7.0, rtol=1e-14)


def test_a_3d_sweep_varies_3_vector_velocities_and_refuses_2_vectors():
    from percussion.studies.cases import parse_vary

    (vary,) = parse_vary(["before.velocity=[0,0,-1000];[0,0,-2000]"], "falling-bar-3d", [])
    assert vary.values == ([0, 0, -1000], [0, 0, -2000])
    with pytest.raises(ScenarioError, match=r"--vary before.velocity, value 1 of 2 .*before.velocity = \[0.0, -1000.0\] "
                                            r"has the wrong shape: expected \[x, y, z\]"):
        parse_vary(["before.velocity=[0,-1000];[0,0,-2000]"], "falling-bar-3d", [])
