"""Post-processing and outputs of 3-D results on hexahedral meshes, from hand-made fields.

No 3-D collision is solved here: the fields (nodal ``U+ (n, 3)``, ``β+``) are made by hand
on :func:`percussion.mesh.box` meshes, and a result is a small stand-in object holding
what the post-processing reads.
"""

from types import SimpleNamespace

import numpy as np
import pytest

from percussion import operators
from percussion.mesh import box
from percussion.mesh.hex import HEX_CORNERS, HexMesh, trilinear_shape_functions
from percussion.pieces import find_fragments, is_debris, rigid_fit, rigid_velocity
from percussion.post.regime import classify, fragment_motions, polygon_distance
from percussion.scenario.model import Obstacle


def _reference_hex_rule(mesh):
    """The 2×2×2 Gauss rule of Q1 hexahedra, written out here (weights ``det J``)."""
    g = HEX_CORNERS / np.sqrt(3.0)
    N = np.prod(1.0 + g[:, None, :] * HEX_CORNERS[None, :, :], axis=2) / 8.0  # (8 points, 8 nodes)
    dN = trilinear_shape_functions(g)[1]
    X = mesh.nodes[mesh.cells]
    J = np.einsum("cai,gaj->cgij", X, dN)
    grad = np.einsum("gaj,cgji->cgai", dN, np.linalg.inv(J))
    points = np.einsum("ga,cai->cgi", N, X)
    return operators.GaussRule(np.linalg.det(J).ravel(), N, grad, points, mesh.cells, mesh.n_nodes)


def _has_hex_rule() -> bool:
    try:
        return operators.gauss_rule(box((1, 1, 1), (1, 1, 1))).N.shape == (8, 8)
    except Exception:  # noqa: BLE001 - any failure: the operators have no 3-D rule yet
        return False


@pytest.fixture(autouse=True)
def hex_rule(monkeypatch):
    """The operators' Gauss rule when it handles hexahedra, else the reference rule above
    (in :mod:`percussion.pieces`, which reads it)."""
    if not _has_hex_rule():
        import percussion.pieces

        original = operators.gauss_rule
        monkeypatch.setattr(percussion.pieces, "gauss_rule",
                            lambda mesh: _reference_hex_rule(mesh) if mesh.dim == 3 else original(mesh))


def distorted_box(seed: int = 0) -> HexMesh:
    """A 4 × 3 × 2 box with its inner nodes moved at random (cells stay valid)."""
    mesh = box((4.0, 3.0, 2.0), (4, 3, 2))
    x = mesh.nodes.copy()
    inner = np.all((x > 1e-9) & (x < np.array([4.0, 3.0, 2.0]) - 1e-9), axis=1)
    x[inner] += np.random.default_rng(seed).uniform(-0.2, 0.2, (int(inner.sum()), 3))
    return HexMesh(x, mesh.cells)


def cut_bar(x_cut: float = 15.0, size=(40.0, 4.0, 4.0), divisions=(40, 4, 4)):
    """A bar of unit cubes with β+ = 0 on the node plane ``x = x_cut``: the two layers of
    cells beside it have mean β+ = 0.5 (broken), the rest is sound."""
    mesh = box(size, divisions)
    beta = np.where(np.isclose(mesh.nodes[:, 0], x_cut), 0.0, 1.0)
    return mesh, beta


# ------------------------------------------------------------------- rigid fits


def test_rigid_fit_is_exact_on_a_rigid_field():
    mesh = distorted_box()
    rng = np.random.default_rng(3)
    v, omega, about = rng.normal(size=3), rng.normal(size=3), np.array([1.0, -2.0, 0.5])
    U = v + np.cross(omega, mesh.nodes - about)
    (piece,), fid = find_fragments(mesh, np.ones(mesh.n_nodes), U)
    assert np.all(fid == 0) and piece.measure == pytest.approx(24.0, rel=1e-12)
    assert piece.volume == piece.measure and piece.dim == 3
    np.testing.assert_allclose(piece.angular_velocity, omega, atol=1e-12)
    # v at the centroid: the rigid motion about `about`, read at x_c
    np.testing.assert_allclose(piece.velocity, v + np.cross(omega, piece.centroid - about), atol=1e-12)
    assert piece.residual < 1e-13
    np.testing.assert_allclose(piece.rigid_velocity(mesh.nodes), U, atol=1e-12)
    d = piece.to_dict()
    assert d["volume"] == pytest.approx(24.0) and "area" not in d and len(d["angular_velocity"]) == 3


def test_rigid_fit_of_a_shear_by_hand():
    """U = (0, 0, x − x_c) on a unit cube: v = 0, I_yy = ∫(dx² + dz²) = 1/6, (Σ d × U)_y =
    −∫dx² = −1/12, so ω = (0, −1/2, 0); the rest, (dz/2, 0, dx/2), is a pure strain:
    residual² = ∫(dx² + dz²)/4 / ∫dx² = 1/2."""
    mesh = box((1.0, 1.0, 1.0), (2, 2, 2), origin=(-0.5, -0.5, -0.5))
    U = np.column_stack([np.zeros(mesh.n_nodes), np.zeros(mesh.n_nodes), mesh.nodes[:, 0]])
    (piece,), _ = find_fragments(mesh, np.ones(mesh.n_nodes), U)
    np.testing.assert_allclose(piece.centroid, 0.0, atol=1e-15)
    np.testing.assert_allclose(piece.velocity, 0.0, atol=1e-15)
    np.testing.assert_allclose(piece.angular_velocity, [0.0, -0.5, 0.0], atol=1e-14)
    assert piece.residual == pytest.approx(np.sqrt(0.5), rel=1e-12)


def test_rigid_fit_in_2d_keeps_a_scalar_omega():
    X = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    U = rigid_velocity([1.0, 2.0], 3.0, [0.5, 0.5], X)
    xc, v, omega, res = rigid_fit(X, U, np.ones(4), np.zeros(4, dtype=np.int64), 1)
    assert omega.shape == (1,) and omega[0] == pytest.approx(3.0) and res[0] < 1e-15
    np.testing.assert_allclose(v[0], [1.0, 2.0])


def test_a_damaged_layer_splits_the_bar_into_two_pieces():
    mesh, beta = cut_bar()
    left_v, right_omega = np.array([0.0, 0.0, 1000.0]), np.array([0.0, 2.0, 0.0])
    right_c = np.array([28.0, 2.0, 2.0])  # the centroid of x in [16, 40]
    U = np.where(mesh.nodes[:, :1] < 15.0, left_v, np.cross(right_omega, mesh.nodes - right_c))
    frags, fid = find_fragments(mesh, beta, U)
    assert len(frags) == 2
    right, left = frags  # by decreasing volume
    assert right.volume == pytest.approx(24 * 16.0, rel=1e-12) and left.volume == pytest.approx(14 * 16.0, rel=1e-12)
    column = mesh.cell_centroids[:, 0]
    np.testing.assert_array_equal(fid, np.select([column < 14, column > 16], [1, 0], -1))
    np.testing.assert_allclose(right.centroid, right_c, atol=1e-12)
    np.testing.assert_allclose(left.centroid, [7.0, 2.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(left.velocity, left_v, atol=1e-9)
    np.testing.assert_allclose(left.angular_velocity, 0.0, atol=1e-9)
    np.testing.assert_allclose(right.velocity, 0.0, atol=1e-9)
    np.testing.assert_allclose(right.angular_velocity, right_omega, atol=1e-12)
    assert left.residual < 1e-12 and right.residual < 1e-12
    body = float(mesh.cell_volumes.sum())
    assert not is_debris(left, body) and not is_debris(right, body)
    # a slice of 16 cells 0.25 thick cut off the end: 0.625 % of the volume, debris by volume
    mesh, beta = cut_bar(0.5, divisions=(160, 4, 4))
    frags, _ = find_fragments(mesh, beta, np.zeros((mesh.n_nodes, 3)))
    assert [len(f.cells) for f in frags] == [157 * 16, 16]
    assert frags[1].volume == pytest.approx(4.0) and is_debris(frags[1], 640.0) and not is_debris(frags[0], 640.0)


def test_shape_errors_name_the_field():
    mesh, beta = cut_bar()
    with pytest.raises(ValueError, match=r"U_plus must have shape \(\d+, 3\)"):
        find_fragments(mesh, beta, np.zeros((mesh.n_nodes, 2)))


# ---------------------------------------------------------------------- regime


def test_regime_of_a_cut_bar_is_fractured_with_a_two_element_sheet():
    mesh, beta = cut_bar()
    c = classify(mesh, beta)
    assert c["regime"] == "fractured" and c["n_pieces"] == 2 and not c["partial_cracks"]
    (zone,) = c["zones"]
    assert zone["kind"] == "band" and zone["n_cells"] == 32 and zone["volume"] == pytest.approx(32.0)
    np.testing.assert_allclose(zone["extents"], [4.0, 4.0, 2.0], atol=1e-12)
    assert zone["width_elements"] == pytest.approx(2.0)  # V / (L1 L2 h) = 32 / (4 · 4 · 1)
    assert zone["boundary_stretches"] == 1 and zone["encircles"] and zone["through"]
    np.testing.assert_allclose(zone["centroid"], [15.0, 2.0, 2.0])
    assert c["damaged_volume_fraction"] == pytest.approx(32 / 640) and c["band_volume_fraction"] == pytest.approx(32 / 640)
    assert "area" not in zone and "damaged_area_fraction" not in c and "shared faces" in c["rule"]


def test_a_crack_from_the_top_part_way_down_is_partial():
    mesh, beta = cut_bar()
    beta[mesh.nodes[:, 2] < 2.5] = 1.0  # only the nodes at z = 3, 4: the top layer of cells
    c = classify(mesh, beta)
    assert c["regime"] == "not fractured" and c["partial_cracks"]
    (zone,) = c["zones"]
    assert zone["n_cells"] == 8 and zone["boundary_stretches"] == 1
    assert not zone["encircles"] and not zone["through"]  # top and both sides: one disc-like patch


def test_a_slit_through_the_thickness_of_a_plate_runs_through():
    """A plate 12 × 12 × 2 with β+ = 0 on x = 6 for 4 ≤ y ≤ 8: the zone meets the top and
    the bottom in two separate patches, so it runs through, in one piece."""
    mesh = box((12.0, 12.0, 2.0), (12, 12, 2))
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    beta = np.where(np.isclose(x, 6.0) & (y > 3.5) & (y < 8.5), 0.0, 1.0)
    c = classify(mesh, beta)
    (zone,) = c["zones"]
    assert zone["boundary_stretches"] == 2 and zone["through"] and not zone["encircles"]
    assert c["n_pieces"] == 1 and c["regime"] == "fractured"


def test_a_damaged_cube_inside_is_diffuse_and_fragmented():
    mesh = box((12.0, 12.0, 12.0), (12, 12, 12))
    inside = np.all((mesh.nodes >= 3.0 - 1e-9) & (mesh.nodes <= 9.0 + 1e-9), axis=1)
    c = classify(mesh, np.where(inside, 0.0, 1.0))
    (zone,) = c["zones"]
    # 6³ cells inside and the 6 × 36 beside its faces (mean β+ = 0.5); widths 8 along the axes
    assert zone["n_cells"] == 432 and zone["kind"] == "diffuse"
    assert zone["width_elements"] == pytest.approx(432 / 64)
    assert zone["boundary_stretches"] == 0 and not zone["through"]
    assert c["regime"] == "fragmented" and c["diffuse_volume_fraction"] == pytest.approx(432 / 1728)


def test_polygon_distance():
    square = [(0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (2.0, 2.0, 0.0), (0.0, 2.0, 0.0)]
    assert polygon_distance([1.0, 1.5, 3.0], square) == pytest.approx(3.0)
    assert polygon_distance([1.0, 1.5, -3.0], square[::-1]) == pytest.approx(3.0)
    assert polygon_distance([5.0, 1.0, 4.0], square) == pytest.approx(5.0)  # to the edge x = 2: (3, 0, 4)
    assert polygon_distance([-1.0, -1.0, 0.0], square) == pytest.approx(np.sqrt(2.0))  # to the corner


def _obstacle(x0: float, x1: float) -> Obstacle:
    """A floor z = 0 under x0 ≤ x ≤ x1 of the 4 × 4 cross-section, normal +z."""
    return Obstacle(segment=None, normal=(0.0, 0.0, 1.0), lambda_s=1.0,
                    polygon=((x0, 0.0, 0.0), (x1, 0.0, 0.0), (x1, 4.0, 0.0), (x0, 4.0, 0.0)))


def fake_result(mesh, U, obstacles, clamped_dofs=(), speed=1000.0):
    """What :func:`fragment_motions` reads of a result."""
    return SimpleNamespace(
        mesh=mesh, U_plus=U, scenario=SimpleNamespace(obstacles=list(obstacles)),
        problem=SimpleNamespace(clamped_dofs=np.asarray(clamped_dofs, dtype=np.int64), velocity_scale=lambda: speed),
    )


def test_motions_of_three_pieces_on_two_floors():
    """A bar cut at x = 15 and 30: the left piece rebounds from the floor under it and
    spins about z, the middle one slides along the second floor, the right one falls
    with no floor under it (its reference: the nearest floor, the second)."""
    mesh, beta = cut_bar()
    beta = np.minimum(beta, cut_bar(30.0)[1])
    x = mesh.nodes
    U = np.zeros((mesh.n_nodes, 3))
    left, middle, right = x[:, 0] < 15.0, (x[:, 0] > 15.0) & (x[:, 0] < 30.0), x[:, 0] > 30.0
    U[left] = [0.0, 0.0, 800.0] + np.cross([0.0, 0.0, 5.0], x[left] - [7.0, 2.0, 2.0])
    U[middle] = [400.0, 0.0, 5.0]  # a normal part 0.5 % of the speed: still
    U[right] = [0.0, 0.0, -500.0]
    frags, _ = find_fragments(mesh, beta, U)
    result = fake_result(mesh, U.ravel(), [_obstacle(0.0, 10.0), _obstacle(18.0, 25.0)], clamped_dofs=[2])
    by_place = {round(float(f.centroid[0])): m for f, m in zip(frags, fragment_motions(result, frags))}
    assert sorted(by_place) == [7, 22, 35]
    l, m, r = by_place[7], by_place[22], by_place[35]
    assert l["touches_obstacles"] == [0] and l["motion"] == "rebounds" and l["rotates"] and l["clamped"]
    assert l["normal_velocity"] == pytest.approx(800.0)
    assert l["rotation_speed"] == pytest.approx(5.0 * np.sqrt(7.0**2 + 2.0**2 + 2.0**2))
    assert l["contact_normal_velocity"] == pytest.approx(800.0)
    assert m["touches_obstacles"] == [1] and m["motion"] == "slides" and not m["rotates"]
    np.testing.assert_allclose(m["tangential_velocity"], [400.0, 0.0, 0.0], atol=1e-9)
    assert r["touches_obstacles"] == [] and r["reference_obstacle"] == 1 and r["motion"] == "falls"
    assert r["normal_velocity"] == pytest.approx(-500.0) and not r["clamped"]


# --------------------------------------------------------------- lines, transfer


def test_lines_and_transfer_are_exact_for_a_trilinear_field_on_distorted_hexahedra():
    from percussion.post.lines import lines_csv_text, mid_depth, sample_lines
    from percussion.transfer import interpolate

    mesh = distorted_box(1)

    def field(x):  # linear in x, y, z: reproduced exactly by Q1 on any hexahedron
        return np.column_stack([1.0 + 2.0 * x[:, 0] - x[:, 1], 3.0 * x[:, 2] - 0.5 * x[:, 0], x[:, 1] + x[:, 2]])

    U = field(mesh.nodes)
    points = np.random.default_rng(2).uniform([0.3, 0.3, 0.3], [3.7, 2.7, 1.7], (50, 3))
    np.testing.assert_allclose(interpolate(mesh, U, points), field(points), atol=1e-10)
    x, values = sample_lines(mesh, U, [1.0, 2.0], x=np.array([-1.0, 0.5, 2.0, 3.5, 5.0]))
    assert mid_depth(mesh) == 1.0 and values.shape == (2, 5, 3)
    for i, y in enumerate([1.0, 2.0]):
        pts = np.column_stack([x, np.full(5, y), np.full(5, 1.0)])
        np.testing.assert_allclose(values[i, 1:4], field(pts)[1:4], atol=1e-10)
    assert np.isnan(values[:, [0, 4]]).all()  # beyond the ends
    header = lines_csv_text(x, values, [1.0, 2.0], mid_depth(mesh)).splitlines()[0]
    assert header.startswith("x (mm),U+_x at y=1 mm z=1 mm (mm/s),U+_y at y=1 mm z=1 mm (mm/s),U+_z at y=1 mm z=1 mm")


def test_facet_node_shares_integrate_the_shape_functions():
    from percussion.post.thermal import facet_node_shares

    nodes = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0],
                      [2.0, 0.0, 1.0], [1.0, 2.0, 1.0], [0.0, 2.0, 1.0]])
    shares = facet_node_shares(nodes, np.array([[0, 1, 2, 3], [4, 5, 6, 7]]))
    np.testing.assert_allclose(shares[0], 0.5, atol=1e-15)  # a parallelogram of area 2: A/4 each
    # the trapezoid (0,0) (2,0) (1,2) (0,2) in z = 1 (area 3): ∫φ_a by a 12-point Gauss rule
    g, w = np.polynomial.legendre.leggauss(12)
    xi, eta = (a.ravel() for a in np.meshgrid(g, g))
    ref = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    N = 0.25 * (1 + np.outer(xi, ref[:, 0])) * (1 + np.outer(eta, ref[:, 1]))
    P = nodes[4:, :2]
    dxi = (0.25 * ref[:, 0] * (1 + np.outer(eta, ref[:, 1]))) @ P
    deta = (0.25 * ref[:, 1] * (1 + np.outer(xi, ref[:, 0]))) @ P
    detJ = dxi[:, 0] * deta[:, 1] - dxi[:, 1] * deta[:, 0]
    np.testing.assert_allclose(shares[1], (np.outer(w, w).ravel() * detJ) @ N, rtol=1e-13)
    assert shares[1].sum() == pytest.approx(3.0, rel=1e-14)
    edge = facet_node_shares(nodes, np.array([[0, 1]]))
    np.testing.assert_allclose(edge, [[1.0, 1.0]])


# ------------------------------------------------------------------- result.vtu


def test_vtu_round_trip_with_hexahedra(tmp_path):
    import meshio

    from percussion.output.vtu import read_field_data, read_vtu, write_vtu

    mesh = distorted_box(4)
    rng = np.random.default_rng(5)
    U = np.column_stack([rng.normal(size=(mesh.n_nodes, 2)), np.zeros(mesh.n_nodes)])  # z = 0 everywhere
    stress = rng.normal(size=(mesh.n_cells, 6))
    path = write_vtu(tmp_path / "r.vtu", mesh, {"U_plus": U, "beta_plus": rng.uniform(size=mesh.n_nodes)},
                     {"stress": stress, "fragment_id": np.arange(mesh.n_cells) % 3 - 1}, {"scenario": "box", "J": 2.5})
    raw = meshio.read(path)
    assert [b.type for b in raw.cells] == ["hexahedron"]  # VTK_HEXAHEDRON, VTK's node order
    np.testing.assert_array_equal(raw.points, mesh.nodes)
    back, points, cells = read_vtu(path)
    assert isinstance(back, HexMesh)
    np.testing.assert_array_equal(back.cells, mesh.cells)
    np.testing.assert_array_equal(back.nodes, mesh.nodes)
    assert points["U_plus"].shape == (mesh.n_nodes, 3)  # a 3-D file's vectors keep their zero z
    np.testing.assert_allclose(points["U_plus"], U, atol=1e-15)
    np.testing.assert_allclose(cells["stress"], stress, atol=1e-15)
    np.testing.assert_array_equal(cells["fragment_id"], np.arange(mesh.n_cells) % 3 - 1)
    assert read_field_data(path) == {"scenario": "box", "J": 2.5}


# ------------------------------------------------------- summary, files, pictures


def _scenario():
    from percussion.scenario.model import Before, Geometry, Material, MeshSpec, Scenario

    floor = Obstacle(segment=None, normal=(0.0, 1.0, 0.0), lambda_s=1.0,
                     polygon=((0.0, 0.0, 0.0), (10.0, 0.0, 0.0), (10.0, 0.0, 4.0), (0.0, 0.0, 4.0)))
    return Scenario(name="cracked-bar", geometry=Geometry(kind="box", size=(40.0, 4.0, 4.0), origin=(0.0, 0.0, 0.0)),
                    mesh=MeshSpec(nx=40, ny=4, nz=4),
                    material=Material(rho=3e-5, mu=500.0, lam=100.0, r=0.5, q=1.01, c=1000.0, k=0.1, w=2000.0),
                    obstacles=(floor,), before=Before(velocity=(0.0, -1000.0, 0.0), angular_velocity=(0.0, 0.0, 0.0)))


def cracked_result(x_cut: float = 13.0):
    """A stand-in for a 3-D :class:`~percussion.result.Result` (what the output stage
    reads of it): the 40 × 4 × 4 bar falling at 1 m/s onto a floor under its left end,
    cracked through at ``x_cut`` and part-way (from the top, y ≥ 2) at x = 30; the left
    piece rebounds spinning about z, the right one falls on."""
    import scipy.sparse as sp

    from percussion.mesh import contact_nodes

    scenario = _scenario()
    mesh, beta = cut_bar(x_cut, size=(40.0, 4.0, 4.0), divisions=(40, 4, 4))
    x = mesh.nodes
    beta[np.isclose(x[:, 0], 30.0) & (x[:, 1] >= 2.0)] = 0.0
    U = np.zeros((mesh.n_nodes, 3))
    left = x[:, 0] < x_cut
    U[left] = [0.0, 600.0, 0.0] + np.cross([0.0, 0.0, 20.0], x[left] - [(x_cut - 1) / 2, 2.0, 2.0])  # about its centroid
    U[~left] = [0.0, -900.0, 100.0]
    U_before = np.tile([0.0, -1000.0, 0.0], mesh.n_nodes)
    touching = contact_nodes(mesh, scenario.obstacles[0])
    n_points = 8 * mesh.n_cells
    problem = SimpleNamespace(
        mesh=mesh, U_before=U_before, beta_before=np.ones(mesh.n_nodes), external_load=np.zeros(3 * mesh.n_nodes),
        velocity_scale=lambda: 1000.0, warnings=(), clamped_dofs=np.zeros(0, dtype=np.int64), contact_nodes=touching,
        weights=np.repeat(mesh.cell_volumes / 8, 8), strain_rate=sp.csr_matrix((6 * n_points, 3 * mesh.n_nodes)),
    )
    stress = np.zeros((n_points, 6))
    stress[:, 5] = np.sqrt(2.0) * 3.0  # Σxy = 3 in the strain-vector form (√2 Σxy)
    return SimpleNamespace(
        scenario=scenario, problem=problem, mesh=mesh, U=U.ravel(), U_plus=U.ravel(), beta=beta, beta_plus=beta,
        beta_before=problem.beta_before, U_before=U_before, q=1.01, stress=stress, pressure=np.zeros(mesh.n_cells),
        contact_reaction=np.full(touching.size, 0.5), kkt={"total": 1e-5}, converged=True, iterations=7,
        conic_iterations=70, wall_time_s=1.0, history=[], starts=[], start="continuation", start_states={},
        objective=-1.0, objective_terms={"kinetic": -1.0}, constraint_violation={"clamp": 0.0},
        kinetic_energy_before=15.0, kinetic_energy_after=6.0, div_U_plus=np.zeros(mesh.n_cells), T_before=None,
    )


@pytest.fixture
def no_energy_balance(monkeypatch):
    """The energy balance reads the functional's terms, which a stand-in result has not."""
    import percussion.output.report as report

    monkeypatch.setattr(report, "energy_balance", lambda result: {"kinetic_energy_before": 15.0})


def test_summary_of_a_3d_result_has_volumes_and_vector_omegas(no_energy_balance):
    from percussion.output.report import summary
    from percussion.output.units import unit_of

    data = summary(cracked_result())
    assert data["mesh"]["dim"] == 3 and data["n_fragments"] == 2 and data["n_debris"] == 0
    right, left = data["fragments"]
    assert right["volume"] == pytest.approx(26 * 16.0 - 16) and left["volume"] == pytest.approx(12 * 16.0)
    assert "area" not in right and len(right["centroid"]) == 3
    np.testing.assert_allclose(left["angular_velocity"], [0.0, 0.0, 20.0], atol=1e-9)
    np.testing.assert_allclose(left["velocity"], [0.0, 600.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(right["velocity"], [0.0, -900.0, 100.0], atol=1e-9)
    assert left["motion"] == "rebounds" and left["rotates"] and left["touches_obstacles"] == [0]
    assert right["motion"] == "falls" and not right["rotates"]
    np.testing.assert_allclose(right["tangential_velocity"], [0.0, 0.0, 100.0], atol=1e-9)
    assert data["damaged_volume_fraction"] == pytest.approx((32 + 16) / 640)  # the cut, 16 cells of the crack
    r = data["regime"]
    assert r["regime"] == "fractured" and r["n_pieces"] == 2 and len(r["zones"]) == 2
    assert r["zones"][0]["encircles"] and not r["zones"][1]["through"]
    assert data["impact_speed"] == pytest.approx(1000.0) and data["impulse"] == 0.0
    assert data["units"]["keys"]["fragments[].volume"] == "mm^3" and data["units"]["keys"]["objective"] == "N*mm"
    assert unit_of("regime.zones[].extents", 3) == "mm" and unit_of("fragments[].volume", 2) is None


@pytest.fixture
def no_pictures(monkeypatch):
    """The pictures of write_outputs as empty files (they take seconds; the picture tests
    below and the slow test draw them)."""
    import percussion.output.report as report

    def empty(path, *args, **kwargs):
        path.write_bytes(b"")
        return path

    for name in ("plot_surface_damage", "plot_surface_pieces", "plot_sections", "plot_lines"):
        monkeypatch.setattr(report, name, empty)


def test_write_outputs_of_a_3d_result(tmp_path, no_energy_balance, no_pictures):
    import json

    from percussion.output.report import OUTPUT_FILES_3D, write_outputs
    from percussion.output.vtu import read_vtu

    result = cracked_result()
    written = write_outputs(result, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(set(OUTPUT_FILES_3D) - {"temperature.png"})
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data == json.loads(json.dumps(written["summary"]))
    mesh, points, cells = read_vtu(tmp_path / "result.vtu")
    assert isinstance(mesh, HexMesh) and mesh.n_cells == 640
    np.testing.assert_allclose(points["U_plus"], result.U.reshape(-1, 3))
    np.testing.assert_allclose(points["U_before"][:, 1], -1000.0)
    assert set(points) == {"U_plus", "beta_plus", "U_before", "beta_before", "contact_reaction"}
    assert set(cells) == {"div_U_plus", "strain_rate_norm", "pressure", "stress", "fragment_id"}
    np.testing.assert_allclose(cells["stress"], np.tile([0.0, 0.0, 0.0, 3.0, 0.0, 0.0], (640, 1)), atol=1e-14)
    assert points["contact_reaction"].sum() == pytest.approx(0.5 * result.problem.contact_nodes.size)
    assert cells["fragment_id"].max() == 1
    header = (tmp_path / "lines.csv").read_text().splitlines()[0]
    assert header.startswith("x (mm),U+_x at y=1 mm z=2 mm (mm/s),U+_y at y=1 mm z=2 mm (mm/s),U+_z at y=1 mm")
    assert set(written["paths"]) == {"summary", "vtu", "damage", "fragments", "damage_sections", "velocity_sections",
                                     "lines_csv", "lines"}


@pytest.mark.slow
def test_the_pictures_of_a_3d_result_are_drawn(tmp_path, no_energy_balance):
    from matplotlib.image import imread

    from percussion.output.report import write_outputs

    write_outputs(cracked_result(), tmp_path)
    for name in ("damage.png", "fragments.png", "damage_sections.png", "velocity_sections.png", "lines.png"):
        img = imread(tmp_path / name)[..., :3]
        assert img.shape[1] >= 1200 and img.std() > 0.05, name  # drawn, not blank


def test_sections_picture_of_a_cell_field_rings_the_hottest(tmp_path):
    from matplotlib.image import imread

    from percussion.output.plots3d import plot_sections

    mesh = box((40.0, 4.0, 4.0), (20, 2, 2))
    rise = mesh.cell_centroids[:, 0] / 40.0
    img = imread(plot_sections(tmp_path / "t.png", mesh, rise, "T rise", "K", cmap="inferno", vmin=0.0,
                               marks=mesh.cell_centroids[[np.argmax(rise)]]))[..., :3]
    assert img.shape[1] == 1800 and img.std() > 0.1
    assert np.sum((img[..., 0] < 0.1) & (img[..., 1] > 0.9) & (img[..., 2] > 0.9)) > 20  # the cyan ring
    with pytest.raises(ValueError, match="nodal .* or cell"):
        plot_sections(tmp_path / "bad.png", mesh, rise[:-1], "t", "K")


def test_surface_picture_shows_the_crack_and_the_view_in_its_title(tmp_path):
    """The picture of β+ on the cracked bar: red (β+ = 0) pixels where the crack meets
    the surface, and none when the bar is sound."""
    from matplotlib.image import imread

    from percussion.output.plots3d import camera, plot_surface_damage, view_direction, visible_faces

    mesh, beta = cut_bar(13.0)
    assert view_direction(mesh) == (1.0, 2.0, 4.0)  # a long bar: seen nearly across it
    view = camera((1.0, 1.0, 1.0))
    np.testing.assert_allclose(view @ view.T, np.eye(3), atol=1e-15)
    assert view[1] @ [0.0, 1.0, 0.0] > 0.8  # y (the height) shows up the picture
    # seen from (1, 1, 1): the faces x = 40, y = 4, z = 4 (3 × 16 + 40 × 4 × 2 faces)
    assert visible_faces(mesh, (1.0, 1.0, 1.0)).size == 16 + 2 * 160
    red = []
    for b, name in ((beta, "cracked.png"), (np.ones(mesh.n_nodes), "sound.png")):
        img = imread(plot_surface_damage(tmp_path / name, mesh, b, "β+"))[..., :3]
        body = img[60:-120]  # the body, below the title and above the colour bar
        red.append(int(np.sum((body[..., 0] > 0.55) & (body[..., 1] < 0.15) & (body[..., 2] < 0.2))))
    assert red[0] > 200 and red[1] == 0


def shoelace(p: np.ndarray) -> float:
    return 0.5 * abs(float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])))


def test_sections_cut_one_layer_of_cells():
    from percussion.output.plots3d import section

    mesh, _ = cut_bar()
    polygons, cells, weights = section(mesh, 0, 20.0)  # through a layer of nodes: the 16 cells below it
    assert cells.size == 16 and np.all(mesh.cell_centroids[cells, 0] == 19.5)
    assert all(p.shape == (4, 2) for p in polygons)
    area = sum(shoelace(p) for p in polygons)
    assert area == pytest.approx(16.0)
    polygons, cells, _ = section(mesh, 1, 2.5)  # between node layers: one layer of 160 cells
    assert cells.size == 160 and sum(len(p) for p in polygons) == 640
    mesh = distorted_box(6)  # a tilted plane through distorted cells: the cut's area is the box's
    polygons, cells, w = section(mesh, 2, 1.3)
    area = sum(shoelace(p) for p in polygons)
    assert area == pytest.approx(12.0, rel=1e-12)
    np.testing.assert_allclose([wi.sum(axis=1) for wi in w][0], 1.0)
