"""VTU round trips, atomic writes and PNG pictures."""

import meshio
import numpy as np
import pytest
from matplotlib.image import imread

from percussion.mesh import rectangle
from percussion.output.files import atomic_write_bytes, atomic_write_text
from percussion.output.plots import plot_cells, plot_damage, plot_nodal, plot_velocity
from percussion.output.vtu import read_vtu, write_vtu


@pytest.fixture
def mesh():
    return rectangle(4.0, 1.0, 8, 3, origin=(1.0, -0.5))


def fields(mesh):
    rng = np.random.default_rng(0)
    point = {"U+": rng.normal(size=(mesh.n_nodes, 2)), "beta+": rng.uniform(size=mesh.n_nodes)}
    cell = {"fragment_id": np.arange(mesh.n_cells) % 3 - 1, "stress": rng.normal(size=(mesh.n_cells, 2))}
    return point, cell


def test_vtu_round_trip(tmp_path, mesh):
    point, cell = fields(mesh)
    path = write_vtu(tmp_path / "out.vtu", mesh, point, cell)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.vtu"]

    raw = meshio.read(path)  # as ParaView sees it: z = 0, 3-component vectors, quads
    np.testing.assert_array_equal(raw.points, np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)]))
    assert [b.type for b in raw.cells] == ["quad"]
    np.testing.assert_array_equal(raw.cells[0].data, mesh.cells)
    np.testing.assert_array_equal(raw.point_data["U+"][:, 2], 0.0)
    np.testing.assert_allclose(raw.point_data["U+"][:, :2], point["U+"], atol=1e-12)

    back, pd, cd = read_vtu(path)
    np.testing.assert_array_equal(back.nodes, mesh.nodes)
    np.testing.assert_array_equal(back.cells, mesh.cells)
    assert set(pd) == set(point) and set(cd) == set(cell)
    for name in point:
        assert pd[name].shape == point[name].shape
        np.testing.assert_allclose(pd[name], point[name], atol=1e-12)
    for name in cell:
        assert cd[name].shape == cell[name].shape
        np.testing.assert_allclose(cd[name], cell[name], atol=1e-12)


@pytest.mark.parametrize("where", ["point", "cell"])
def test_vtu_nan_raises_and_writes_nothing(tmp_path, mesh, where):
    point, cell = fields(mesh)
    bad = point if where == "point" else cell
    bad["broken"] = np.zeros(mesh.n_nodes if where == "point" else mesh.n_cells)
    bad["broken"][1] = np.nan
    with pytest.raises(ValueError, match="broken"):
        write_vtu(tmp_path / "out.vtu", mesh, point, cell)
    assert list(tmp_path.iterdir()) == []


def test_vtu_failure_keeps_previous_file_and_bad_shape_raises(tmp_path, mesh):
    point, cell = fields(mesh)
    path = write_vtu(tmp_path / "out.vtu", mesh, point, cell)
    before = path.read_bytes()
    with pytest.raises(ValueError, match=r"U\+"):
        write_vtu(path, mesh, {"U+": np.full((mesh.n_nodes, 2), np.inf)}, {})
    with pytest.raises(ValueError, match="short"):
        write_vtu(path, mesh, {"short": np.zeros(3)}, {})
    assert path.read_bytes() == before and len(list(tmp_path.iterdir())) == 1


def test_atomic_text_and_bytes(tmp_path):
    p = atomic_write_text(tmp_path / "sub" / "a.json", '{"β": 1}\n')
    assert p.read_text(encoding="utf-8") == '{"β": 1}\n'
    atomic_write_bytes(p, b"xyz")
    assert p.read_bytes() == b"xyz" and [q.name for q in p.parent.iterdir()] == ["a.json"]


def picture(path):
    assert path.stat().st_size > 1000
    img = imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    assert np.ptp(img[..., :3]) > 0.5  # not blank: colours from dark to light
    return img.shape[:2]


def test_plots_of_the_long_bar(tmp_path):
    bar = rectangle(4000.0, 200.0, 80, 4)
    x = bar.nodes[:, 0]
    beta = np.clip(np.abs(x - 2000.0) / 300.0, 0.0, 1.0)
    U = np.column_stack([np.where(x < 2000.0, 1000.0, -500.0), 0.3 * (x - 2000.0)])
    shapes = [
        picture(plot_damage(tmp_path / "damage.png", bar, beta, "damage")),
        picture(plot_velocity(tmp_path / "velocity.png", bar, U, "velocity")),
        picture(plot_nodal(tmp_path / "x.png", bar, x, "x", "x (mm)")),
        picture(plot_cells(tmp_path / "area.png", bar, bar.cell_areas, "area", "mm²", "magma", 0, None)),
    ]
    for h, w in shapes:  # about 12 × 2.5 inches at 150 dpi
        assert w == 1800 and 250 < h < 500
    assert sorted(p.name for p in tmp_path.iterdir()) == ["area.png", "damage.png", "velocity.png", "x.png"]


def test_plots_of_a_compact_body(tmp_path):
    block = rectangle(1.0, 1.0, 2, 2)
    h, w = picture(plot_velocity(tmp_path / "v.png", block, block.nodes[:, ::-1] - 0.5, "v"))
    assert 0.7 < h / w < 1.3
    picture(plot_velocity(tmp_path / "zero.png", block, np.zeros((9, 2)), "at rest"))


def test_plot_rejects_bad_values(tmp_path, mesh):
    with pytest.raises(ValueError):
        plot_nodal(tmp_path / "a.png", mesh, np.zeros(mesh.n_cells), "t", "l")
    with pytest.raises(ValueError):
        plot_cells(tmp_path / "a.png", mesh, np.full(mesh.n_cells, np.nan), "t", "l")
    assert list(tmp_path.iterdir()) == []
