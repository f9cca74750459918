"""Regime on hand-made damage fields, fragment motions, U+ along lines, the new outputs."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.image import imread

from conftest import SMALL_BAR, make
from percussion.discrete import discretize
from percussion.mesh import QuadMesh, annulus, build_mesh, rectangle
from percussion.output.plots import plot_fragments, plot_lines
from percussion.output.vtu import read_vtu
from percussion.pieces import find_fragments
from percussion.post.lines import column_names, default_heights, lines_csv_text, sample_lines
from percussion.post.regime import MOTIONS, REGIMES, classify, fragment_motions


@pytest.fixture
def bar():
    return rectangle(400.0, 40.0, 40, 4)  # 10 mm squares, node (i, j) = 41 j + i


def column_band(mesh, x0, x1, value=0.2):
    """β = value on the nodes with x0 ≤ x ≤ x1: the cells between have mean β = value, their
    neighbours (1 + value)/2 > 0.5: a damaged band exactly (x1 − x0)/h cells wide."""
    x = mesh.nodes[:, 0]
    return np.where((x >= x0 - 1e-9) & (x <= x1 + 1e-9), value, 1.0)


def test_undamaged_is_not_fractured(bar):
    c = classify(bar, np.ones(bar.n_nodes))
    assert c["regime"] == "not fractured" and c["regime"] in REGIMES
    assert c["zones"] == [] and c["n_pieces"] == 1 and not c["partial_cracks"]
    assert c["damaged_area_fraction"] == 0.0
    assert c["thresholds"] == {"damage": 0.5, "band_width_elements": 4.0, "diffuse_fraction": 0.02,
                               "opening_div_times_h_over_velocity": 0.01}
    assert "band_width" in c["rule"] and "diffuse_fraction" in c["rule"]


def test_one_element_band_across_the_bar_is_fractured(bar):
    c = classify(bar, column_band(bar, 200.0, 210.0))
    assert c["regime"] == "fractured" and c["n_pieces"] == 2
    (zone,) = c["zones"]
    assert zone["kind"] == "band" and zone["through"] and zone["boundary_stretches"] == 2
    assert zone["n_cells"] == 4 and zone["area"] == pytest.approx(400.0)
    assert zone["width_elements"] == pytest.approx(400.0 / (np.hypot(10.0, 40.0) * 10.0), rel=5e-3)  # ≈ 1
    np.testing.assert_allclose(zone["centroid"], [205.0, 20.0])
    assert c["band_area_fraction"] == pytest.approx(400.0 / 16000.0) and c["diffuse_area_fraction"] == 0.0


def test_three_element_band_is_still_a_band(bar):
    c = classify(bar, column_band(bar, 100.0, 130.0))
    assert c["regime"] == "fractured" and c["zones"][0]["kind"] == "band"
    assert 2.0 < c["zones"][0]["width_elements"] <= 4.0


def test_crack_part_way_is_not_fractured_but_partial(bar):
    beta = column_band(bar, 200.0, 210.0)
    beta[bar.nodes[:, 1] > 25.0] = 1.0  # the band stops at mid-height
    c = classify(bar, beta)
    assert c["regime"] == "not fractured" and c["partial_cracks"]
    assert c["zones"][0]["boundary_stretches"] == 1 and not c["zones"][0]["through"]


def test_wide_damaged_blob_is_fragmented():
    mesh = rectangle(400.0, 200.0, 40, 20)
    d = np.hypot(*(mesh.nodes - [200.0, 100.0]).T)
    c = classify(mesh, np.where(d < 60.0, 0.0, 1.0))  # a disk 12 elements across: 15 % of the body
    assert c["regime"] == "fragmented" and c["n_pieces"] == 1
    (zone,) = c["zones"]
    assert zone["kind"] == "diffuse" and zone["width_elements"] > 4.0
    assert c["diffuse_area_fraction"] == pytest.approx(zone["area_fraction"]) and 0.1 < zone["area_fraction"] < 0.2
    # the same blob below the threshold: a small powder zone inside the body, one piece
    assert classify(mesh, np.where(d < 60.0, 0.0, 1.0), diffuse_fraction=0.2)["regime"] == "not fractured"


def test_fragmented_wins_over_fractures_and_zones_are_sorted():
    mesh = rectangle(400.0, 100.0, 40, 10)
    beta = np.minimum(column_band(mesh, 50.0, 60.0), column_band(mesh, 200.0, 300.0, value=0.0))
    c = classify(mesh, beta)  # a 1-element band and a 10 x 10 powder block, both through the bar
    assert c["regime"] == "fragmented" and (c["n_bands"], c["n_diffuse"]) == (1, 1)
    assert [z["kind"] for z in c["zones"]] == ["diffuse", "band"]  # by decreasing area
    assert c["n_pieces"] == 3


def test_ring_cut_once_is_fractured_in_one_piece():
    ring = annulus((0.0, 0.0), 30.0, 50.0, 5.0)
    angle = np.arctan2(ring.nodes[:, 1], ring.nodes[:, 0])
    step = 2 * np.pi / 52
    beta = np.where(np.abs(angle - np.pi / 2) <= 0.5 * step + 1e-9, 0.2, 1.0)  # the radial node line at 90°
    beta = np.minimum(beta, np.where(np.abs(angle - np.pi / 2 - step) <= 0.5 * step, 0.2, 1.0))  # and its neighbour
    c = classify(ring, beta)
    assert c["n_pieces"] == 1 and c["regime"] == "fractured"
    (zone,) = c["zones"]
    assert zone["kind"] == "band" and zone["through"] and zone["n_cells"] == 4


def test_opening_and_closed_zones(bar):
    beta = np.minimum(column_band(bar, 50.0, 60.0), column_band(bar, 300.0, 310.0))
    div = np.zeros(bar.n_cells)
    div[np.isclose(bar.cell_centroids[:, 0], 55.0)] = 50.0  # opening: 50 1/s > 1 % of 1000 / 10
    zones = classify(bar, beta, div_U_plus=div, velocity_scale=1000.0)["zones"]
    modes = {round(z["centroid"][0]): (z["mode"], z["mean_div_U_plus"]) for z in zones}
    assert modes == {55: ("opening", 50.0), 305: ("closed", 0.0)}


# ------------------------------------------------------------------ fragment motions


def test_fragment_motions_on_a_hand_made_result():
    """The small bar on its three supports, cut at x = 1000 and 3000 (one element each):
    the left piece rebounds from its support and rotates, the middle one stops on the
    central support ("stops on the obstacle"), the right one falls without touching (the support under it is
    removed) — velocities made by hand."""
    s = make(SMALL_BAR, obstacles=SMALL_BAR["obstacles"][:2])
    mesh = build_mesh(s)  # 40 x 4 cells of 100 x 50 mm
    x = mesh.nodes[:, 0]
    beta = np.minimum(column_band(mesh, 1000.0, 1100.0), column_band(mesh, 2900.0, 3000.0))
    U = np.zeros((mesh.n_nodes, 2))
    left, right = x <= 1000.0, x >= 3000.0
    d = mesh.nodes - [500.0, 100.0]
    U[left] = [0.0, 5000.0] + 2.0 * np.column_stack([-d[:, 1], d[:, 0]])[left]  # up at 5 m/s, ω = 2 rad/s
    U[(x > 1000.0) & (x < 3000.0)] = [0.0, 50.0]  # 0.4 % of 12.5 m/s: stopped
    U[right] = [0.0, -6000.0]
    result = SimpleNamespace(mesh=mesh, U_plus=U, scenario=s, problem=discretize(s, mesh))
    fragments, _ = find_fragments(mesh, beta, U)
    by_place = {round(f.centroid[0], -2): m for f, m in zip(fragments, fragment_motions(result, fragments))}
    assert sorted(by_place) == [500.0, 2000.0, 3500.0]
    l, mid, r = by_place[500.0], by_place[2000.0], by_place[3500.0]
    assert l["touches_obstacles"] == [0] and l["motion"] == "rebounds" and l["rotates"]
    assert l["normal_velocity"] == pytest.approx(5000.0) and l["rotation_speed"] == pytest.approx(2.0 * np.hypot(500.0, 100.0))
    assert mid["touches_obstacles"] == [1] and mid["motion"] == "stops on the obstacle" and not mid["rotates"]
    assert mid["contact_normal_velocity"] == pytest.approx(50.0)
    assert r["touches_obstacles"] == [] and r["reference_obstacle"] == 1 and r["motion"] == "falls"
    assert r["normal_velocity"] == pytest.approx(-6000.0) and r["reference_speed"] == 12500.0
    assert not any(m["clamped"] for m in by_place.values())


# --------------------------------------------------------------------------- lines


def test_a_linear_field_along_lines_is_exact_on_distorted_quads():
    rng = np.random.default_rng(1)
    m = rectangle(400.0, 200.0, 8, 4)
    X = m.nodes.copy()
    inner = (X[:, 0] > 0) & (X[:, 0] < 400) & (X[:, 1] > 0) & (X[:, 1] < 200)
    X[inner] += rng.uniform(-15.0, 15.0, (inner.sum(), 2))
    m = QuadMesh(X, m.cells)
    U = np.column_stack([3.0 + 2.0 * X[:, 0] - 5.0 * X[:, 1], -1.0 + 0.5 * X[:, 0] + 4.0 * X[:, 1]])
    heights = [0.0, 37.0, 100.0, 150.0, 200.0]
    x, values = sample_lines(m, U, heights)
    assert x[0] == 0.0 and x[-1] == 400.0 and values.shape == (5, x.size, 2)
    for i, y in enumerate(heights):
        np.testing.assert_allclose(values[i, :, 0], 3.0 + 2.0 * x - 5.0 * y, atol=1e-9)
        np.testing.assert_allclose(values[i, :, 1], -1.0 + 0.5 * x + 4.0 * y, atol=1e-9)
    assert default_heights(m) == (50.0, 150.0)


def test_lines_through_a_ring_have_gaps_and_the_csv_leaves_them_empty():
    ring = annulus((0.0, 0.0), 30.0, 50.0, 5.0)
    U = np.column_stack([ring.nodes[:, 0], 2.0 * ring.nodes[:, 1]])
    x, values = sample_lines(ring, U, [0.0], x=np.array([-40.0, 0.0, 40.0, 60.0]))
    np.testing.assert_allclose(values[0, [0, 2]], [[-40.0, 0.0], [40.0, 0.0]], atol=1e-9)
    assert np.isnan(values[0, [1, 3]]).all()  # the hole, and beyond the ring
    lines = lines_csv_text(x, values, [0.0]).splitlines()
    assert lines[0] == "x (mm),U+_x at y=0 mm (mm/s),U+_y at y=0 mm (mm/s)"
    assert lines[2] == "0.0,," and lines[4] == "60.0,,"
    np.testing.assert_allclose([float(v) for v in lines[1].split(",")], [-40.0, -40.0, 0.0], atol=1e-9)
    assert column_names([25.0, 75.5]) == ["x (mm)", "U+_x at y=25 mm (mm/s)", "U+_y at y=25 mm (mm/s)",
                                         "U+_x at y=75.5 mm (mm/s)", "U+_y at y=75.5 mm (mm/s)"]


def test_fragment_and_line_pictures(tmp_path, bar):
    beta = column_band(bar, 200.0, 210.0)
    U = np.column_stack([np.zeros(bar.n_nodes), np.where(bar.nodes[:, 0] < 205.0, 1000.0, -500.0)])
    fragments, fid = find_fragments(bar, beta, U)
    dicts = [dict(f.to_dict(), motion="rebounds", rotates=False) for f in fragments]
    for path in (plot_fragments(tmp_path / "f.png", bar, fid, dicts, "pieces"),
                 plot_lines(tmp_path / "l.png", *sample_lines(bar, U, [10.0, 30.0]), [10.0, 30.0], "lines")):
        img = imread(path)
        assert img.shape[1] == 1800 and np.ptp(img[..., :3]) > 0.5
    with pytest.raises(ValueError):
        plot_fragments(tmp_path / "bad.png", bar, fid[:-1], dicts, "t")


@pytest.mark.slow
def test_run_outputs_have_regime_motions_lines_and_fragment_ids(tmp_path):
    """A coarse heavy bar through write_outputs: the new keys and files, and the VTU
    round trip keeps fragment_id."""
    from percussion import solve
    from percussion.output.report import write_outputs

    s = make(SMALL_BAR, mesh={"nx": 20, "ny": 2}, solver={"q_path": [2.0, 1.01], "max_iterations": 30})
    r = solve(s)
    written = write_outputs(r, tmp_path)
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["regime"]["regime"] in REGIMES and "thresholds" in data["regime"] and "zones" in data["regime"]
    for key in ("energy_balance", "n_fragments", "fragments", "damaged_area_fraction", "impact_speed"):
        assert key in data
    for f in data["fragments"]:
        assert {"area", "centroid", "velocity", "angular_velocity", "fit_residual", "n_cells"} <= set(f)
        assert f["motion"] in MOTIONS and "rotates" in f
    for name in ("fragments.png", "lines.png", "lines.csv", "damage.png", "velocity.png", "divergence.png"):
        assert (tmp_path / name).stat().st_size > 100
    header = (tmp_path / "lines.csv").read_text().splitlines()[0]
    assert header == ("x (mm),U+_x at y=50 mm (mm/s),U+_y at y=50 mm (mm/s),"
                      "U+_x at y=150 mm (mm/s),U+_y at y=150 mm (mm/s)")
    mesh, _, cells = read_vtu(tmp_path / "result.vtu")
    _, fid = find_fragments(r.mesh, r.beta_plus, r.U_plus)
    np.testing.assert_array_equal(cells["fragment_id"], fid)
    assert cells["fragment_id"].max() == data["n_fragments"] - 1
    assert written["paths"]["fragments"].name == "fragments.png"
    write_outputs(r, tmp_path / "other", line_heights=[20.0])
    assert (tmp_path / "other" / "lines.csv").read_text().splitlines()[0] == (
        "x (mm),U+_x at y=20 mm (mm/s),U+_y at y=20 mm (mm/s)")
