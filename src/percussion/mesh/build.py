"""A scenario on its mesh: one job, to build the scenario's mesh and its nodal state before.

Holds :func:`build_mesh` (the rectangle, the box, the gmsh annulus, flat or thick, or
the mesh file that the scenario's ``[geometry]`` and ``[mesh]`` name), :func:`coarser` (the mesh of twice the
element size, for the solver's ``coarse`` start) and :func:`velocity_before` (the rigid
velocity before the collision at the nodes).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..scenario.model import MeshSpec, Scenario, ScenarioError
from .files import read
from .gmsh import annulus, thick_annulus
from .hex import HexMesh, box
from .quad import MeshError, QuadMesh, rectangle

__all__ = ["build_mesh", "coarser", "velocity_before"]


def build_mesh(scenario: Scenario) -> QuadMesh | HexMesh:
    """The mesh of the scenario's body: a rectangle's or a flat annulus' quadrilaterals, a
    box's or a thick annulus' hexahedra, or a mesh file's cells (2-D or 3-D, as the file
    says: :func:`~.files.read`), read relative to the scenario's folder."""
    g = scenario.geometry
    if g.kind == "rectangle":
        nx, ny = scenario.mesh.divisions(g.length, g.height)
        return rectangle(g.length, g.height, nx, ny, origin=g.origin)
    if g.kind == "box":
        return box(g.size, scenario.mesh.divisions_3d(g.size), origin=g.origin)
    if g.kind == "annulus" and g.thickness is not None:
        return thick_annulus(g.center, g.inner_radius, g.outer_radius, g.thickness, scenario.mesh.size,
                             scenario.mesh.nz)
    if g.kind == "annulus":
        return annulus(g.center, g.inner_radius, g.outer_radius, scenario.mesh.size)
    if g.kind == "mesh":
        path = Path(g.file)
        if not path.is_absolute() and scenario.base_dir is not None:
            path = scenario.base_dir / path
        try:
            return read(path)
        except MeshError as exc:
            raise MeshError(f"{scenario.source}: geometry.file = {g.file!r}: {exc}") from None
    raise ScenarioError(f"geometry.kind = {g.kind!r} is not supported (use 'rectangle', 'box', 'annulus' or 'mesh')")


def coarser(scenario: Scenario) -> Scenario | None:
    """The scenario on a mesh of twice the element size: a rectangle's ``nx // 2 × ny // 2``
    cells and a box's ``nx // 2 × ny // 2 × nz // 2`` (at least one each way), an
    annulus' ``2 × size`` (a thick one's layers ``nz // 2``, at least one, or from the
    doubled size); ``None`` for a mesh file (nothing to coarsen) and a rectangle or box of
    one cell each way."""
    g = scenario.geometry
    if g.kind == "rectangle":
        nx, ny = scenario.mesh.divisions(g.length, g.height)
        if nx < 2 and ny < 2:
            return None
        return replace(scenario, mesh=MeshSpec(nx=max(1, nx // 2), ny=max(1, ny // 2)))
    if g.kind == "box":
        counts = scenario.mesh.divisions_3d(g.size)
        if max(counts) < 2:
            return None
        nx, ny, nz = (max(1, n // 2) for n in counts)
        return replace(scenario, mesh=MeshSpec(nx=nx, ny=ny, nz=nz))
    if g.kind == "annulus" and g.thickness is not None:
        nz = scenario.mesh.nz
        return replace(scenario, mesh=MeshSpec(size=2.0 * scenario.mesh.size, nz=None if nz is None else max(1, nz // 2)))
    if g.kind == "annulus":
        return replace(scenario, mesh=MeshSpec(size=2.0 * scenario.mesh.size))
    return None


def velocity_before(scenario: Scenario, mesh) -> np.ndarray:
    """Nodal rigid velocity ``U-(x)`` of ``[before]``, shape ``(n, dim)``: in 2-D
    ``v + ω e_z × (x − x_c)`` (``ω`` a number), in 3-D ``v + ω × (x − x_c)`` (``ω`` a
    3-vector; a number there is ``ω e_z``).

    ``x_c = Σ_K |K| x̄_K / Σ_K |K|``: the mean of the cells' vertex averages ``x̄_K`` (the
    mean of a cell's corners) weighted by the cells' measures ``|K|`` (areas, volumes). It
    is the centroid of the body when every cell is a parallelogram (parallelepiped), and
    close to it otherwise.
    """
    a = mesh.cell_measures
    centroid = (a[:, None] * mesh.cell_centroids).sum(axis=0) / a.sum()
    d = mesh.nodes - centroid
    omega = scenario.before.angular_velocity
    v = np.asarray(scenario.before.velocity, dtype=float)
    if mesh.dim == 3:
        # a number is a rotation about e_z, as in 2-D
        omega = np.array([0.0, 0.0, omega]) if np.ndim(omega) == 0 else np.asarray(omega, dtype=float)
        return v[None, :] + np.cross(omega[None, :], d)
    return v[None, :] + omega * np.column_stack([-d[:, 1], d[:, 0]])
