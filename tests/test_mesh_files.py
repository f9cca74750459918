"""Scenarios on meshes read from files, with obstacles of any orientation."""

import meshio
import numpy as np
import pytest

from conftest import BAR_MATERIAL_TOML, SMALL_BAR, check_invariants, make
from percussion import solve
from percussion.mesh import build_mesh
from percussion.scenario import load

ANGLE = np.deg2rad(30.0)
R = np.array([[np.cos(ANGLE), -np.sin(ANGLE)], [np.sin(ANGLE), np.cos(ANGLE)]])

TOML = """
name = "tilted-bar"
[geometry]
kind = "mesh"
file = "{file}"
{material}{obstacles}
[before]
velocity = {velocity}
[solver]
q_path = [1.01]
starts = ["direct"]
"""


def test_bar_tilted_by_30_degrees_from_a_mesh_file_gives_the_turned_solution(tmp_path):
    """The small bar, its supports and U- turned by 30°, the mesh read from a .vtu file
    relative to the scenario: U+ turns with them, β+ is unchanged."""
    flat = make(SMALL_BAR, solver={"q_path": [1.01], "starts": ["direct"]})
    mesh = build_mesh(flat)
    nodes = mesh.nodes @ R.T
    meshio.write(tmp_path / "bar.vtu", meshio.Mesh(np.column_stack([nodes, np.zeros(len(nodes))]), [("quad", mesh.cells)]))
    blocks = []
    for o in flat.obstacles:
        a, b = ((np.asarray(p) @ R.T).tolist() for p in o.segment)
        n = (R @ np.asarray(o.normal)).tolist()
        blocks.append(
            f"[[obstacles]]\nsegment = [[{a[0]!r}, {a[1]!r}], [{b[0]!r}, {b[1]!r}]]\n"
            f"normal = [{n[0]!r}, {n[1]!r}]\nlambda_s = {o.lambda_s!r}\n"
        )
    v = (R @ np.asarray(flat.before.velocity)).tolist()
    (tmp_path / "tilted.toml").write_text(
        TOML.format(file="bar.vtu", material=BAR_MATERIAL_TOML, obstacles="\n".join(blocks), velocity=f"[{v[0]!r}, {v[1]!r}]")
    )
    tilted = load(tmp_path / "tilted.toml")
    r1 = solve(tilted)
    r0 = solve(flat)
    check_invariants(r1)
    assert r1.problem.contact_nodes.size == r0.problem.contact_nodes.size
    # the turned mesh is exact only to rounding and the interior-point path differs at that
    # level; the outer iterations stop at a relative change of J of 1e-6, which leaves
    # velocities defined to about 1e-4 V in the near-rigid directions
    np.testing.assert_allclose(r1.U_plus, r0.U_plus @ R.T, atol=5e-4 * 12500.0)
    np.testing.assert_allclose(r1.beta_plus, r0.beta_plus, atol=1e-3)
    assert r1.objective == pytest.approx(r0.objective, rel=1e-6)
