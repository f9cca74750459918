"""The gmsh annulus, and the scenario keys that choose meshes: ``mesh.size``, ``kind = "annulus"``."""

import math

import gmsh
import numpy as np
import pytest

from percussion.mesh import MeshError, annulus, annulus_divisions, build_mesh, validate_against_mesh
from percussion.scenario import ScenarioError, from_dict, load, to_dict

CENTER, RI, RO = (10.0, -20.0), 30.0, 50.0


@pytest.mark.parametrize("size", [25.0, 8.0, 5.0, 2.5])
def test_annulus_is_counter_clockwise_quads_of_the_right_area(size):
    m = annulus(CENTER, RI, RO, size)  # QuadMesh checks every corner's Jacobian on construction
    p = m.nodes[m.cells]
    nxt, prv = np.roll(p, -1, axis=1) - p, np.roll(p, 1, axis=1) - p
    det = nxt[..., 0] * prv[..., 1] - nxt[..., 1] * prv[..., 0]
    assert np.all(det > 0)  # positively oriented at all four corners
    n_radial, n_around = annulus_divisions(RI, RO, size)
    exact = math.pi * (RO**2 - RI**2)
    # straight chords: the polygon is short of the ring by 1 − sin(θ)/θ, θ = 2π / n_around
    theta = 2 * math.pi / n_around
    assert m.cell_areas.sum() == pytest.approx(exact * math.sin(theta) / theta, rel=1e-12)
    if n_around >= 36:  # within 0.5 % from 36 cells around
        assert m.cell_areas.sum() == pytest.approx(exact, rel=5e-3)
    radius = np.hypot(*(m.nodes - CENTER).T)
    assert radius.min() == pytest.approx(RI, rel=1e-12) and radius.max() == pytest.approx(RO, rel=1e-12)
    boundary = radius[m.boundary_nodes]
    assert np.all(np.isclose(boundary, RI, rtol=1e-12) | np.isclose(boundary, RO, rtol=1e-12))
    assert m.n_cells == n_radial * n_around and m.n_nodes == (n_radial + 1) * n_around
    assert not gmsh.isInitialized()  # finalized


def test_annulus_is_deterministic_and_has_its_lowest_point_as_a_node():
    a, b = annulus(CENTER, RI, RO, 4.0), annulus(CENTER, RI, RO, 4.0)
    np.testing.assert_array_equal(a.nodes, b.nodes)
    np.testing.assert_array_equal(a.cells, b.cells)
    lowest = a.nodes[np.argmin(a.nodes[:, 1])]
    np.testing.assert_allclose(lowest, [CENTER[0], CENTER[1] - RO], atol=1e-12)


def test_annulus_divisions():
    assert annulus_divisions(300.0, 500.0, 5.0) == (40, 504)  # the annular-disk built-in: 20,160 cells
    assert annulus_divisions(1.0, 2.0, 100.0) == (1, 4)  # at least one cell across, four around
    assert annulus_divisions(1.0, 3.0, 0.8) == (3, 16)  # 2.5 rounds up; 2π·2/0.8/4 = 3.93 -> 4 per quarter


@pytest.mark.parametrize(("args", "message"), [((2.0, 1.0, 0.5), "0 < inner_radius < outer_radius"),
                                               ((0.0, 1.0, 0.5), "0 < inner_radius"),
                                               ((1.0, 2.0, 0.0), "element size > 0")])
def test_annulus_bad_input(args, message):
    with pytest.raises(MeshError, match=message):
        annulus((0.0, 0.0), *args)
    assert not gmsh.isInitialized()


# ---------------------------------------------------------------- scenario keys

RING = {
    "name": "ring",
    "geometry": {"kind": "annulus", "center": [0.0, 50.0], "inner_radius": 30.0, "outer_radius": 50.0},
    "mesh": {"size": 10.0},
    "material": {"rho": 3e-6, "mu": 80.0, "lambda": 10.0, "r": 0.5, "q": 1.01, "c": 1000.0, "k": 0.1, "w": 10.0},
    "obstacles": [{"segment": [[-50.0, 0.0], [50.0, 0.0]], "normal": [0.0, 1.0], "lambda_s": 2000.0, "gap": 1.0}],
    "before": {"velocity": [0.0, -1000.0]},
}

BAR = {
    "name": "bar",
    "geometry": {"kind": "rectangle", "length": 400.0, "height": 20.0},
    "mesh": {"size": 20.0},
    "material": RING["material"],
    "obstacles": [{"segment": [[0.0, 0.0], [40.0, 0.0]], "normal": [0.0, 1.0], "lambda_s": 100.0}],
}


def changed(base, section, **values):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    data[section] = {k: v for k, v in {**data[section], **values}.items() if v is not None}
    return data


def test_annulus_scenario_builds_its_mesh_and_round_trips():
    s = from_dict(RING)
    mesh = build_mesh(s)
    assert mesh.n_cells == 2 * 24  # 2 across, 4 x round(80π / 10 / 4) = 24 around
    validate_against_mesh(s, mesh)
    d = to_dict(s)
    assert d["geometry"] == {**RING["geometry"], "origin": [0.0, 0.0]} and d["mesh"] == {"size": 10.0}
    assert from_dict(d) == s


def test_rectangle_by_element_size():
    s = from_dict(BAR)
    assert s.mesh.divisions(400.0, 20.0) == (20, 1)
    mesh = build_mesh(s)
    assert (mesh.n_cells, mesh.n_nodes) == (20, 42)
    assert to_dict(s)["mesh"] == {"size": 20.0}  # what was given, not nx, ny
    assert from_dict(changed(BAR, "mesh", size=8.0)).mesh.divisions(400.0, 20.0) == (50, 3)  # 2.5 -> 3
    assert build_mesh(from_dict(changed(BAR, "mesh", size=1000.0))).n_cells == 1  # at least 1 x 1
    assert to_dict(from_dict(changed(BAR, "mesh", size=None, nx=4, ny=2)))["mesh"] == {"nx": 4, "ny": 2}


def test_set_mesh_size_replaces_nx_ny_and_back():
    s = load("falling-bar", ["mesh.size=400"])
    assert (s.mesh.nx, s.mesh.ny, s.mesh.size) == (None, None, 400.0)
    assert build_mesh(s).n_cells == 10
    s = load("slab-impact", ["mesh.nx=10", "mesh.ny=2"])
    assert (s.mesh.nx, s.mesh.ny, s.mesh.size) == (10, 2, None)
    with pytest.raises(ScenarioError, match=r"mesh\.size = 40\.0 and mesh\.nx = 10 are both given.*--set mesh\.size=40"):
        load("falling-bar", ["mesh.size=40", "mesh.nx=10"])


BAD = [
    (changed(BAR, "mesh", nx=20), "<dict>: mesh.size = 20.0 and mesh.nx = 20 are both given: give either mesh.size "
     "(the element size, mm) or mesh.nx and mesh.ny (cells along x and y), not both"),
    (changed(BAR, "mesh", size=None), 'mesh.nx is missing: a geometry.kind = "rectangle" needs a mesh: give either'),
    (changed(BAR, "mesh", size=None, nx=3), "mesh.ny is missing"),
    (changed(BAR, "mesh", size=0.0), "mesh.size = 0.0 is out of range: size must be > 0"),
    (changed(BAR, "mesh", size="fine"), "mesh.size = \"fine\" has the wrong type: expected a number, got a string"),
    (changed(RING, "mesh", size=None), 'mesh.size is missing: it is required when geometry.kind = "annulus"'),
    (changed(RING, "mesh", nx=4), 'mesh.nx = 4 is not used when geometry.kind = "annulus"; remove it'),
    (changed(RING, "geometry", inner_radius=60.0),
     "geometry.inner_radius = 60.0 is out of range: inner_radius must be < geometry.outer_radius = 50.0"),
    (changed(RING, "geometry", inner_radius=-1.0), "geometry.inner_radius = -1.0 is out of range: inner_radius must be > 0"),
    (changed(RING, "geometry", center=None), 'geometry.center is missing: it is required when geometry.kind = "annulus"'),
    (changed(RING, "geometry", center=[1.0]), "geometry.center = [1.0] has the wrong shape"),
    (changed(RING, "geometry", length=3.0), 'geometry.length = 3.0 is not used when geometry.kind = "annulus"'),
    (changed(BAR, "geometry", outer_radius=3.0), 'geometry.outer_radius = 3.0 is not used when geometry.kind = "rectangle"'),
    (changed(BAR, "geometry", kind="anulus"), "geometry.kind = \"anulus\" is not a known kind: kind must be "
     "\"rectangle\", \"mesh\", \"annulus\" or \"box\"; did you mean 'annulus'?"),
]


@pytest.mark.parametrize(("data", "message"), BAD)
def test_bad_mesh_keys(data, message):
    with pytest.raises(ScenarioError) as err:
        from_dict(data)
    assert message in str(err.value)
