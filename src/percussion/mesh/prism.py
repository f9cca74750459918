"""Prisms: one job, to extrude a quadrilateral mesh into a hexahedral one.

Holds :func:`prism`: the body of a 2-D mesh given a depth, cut into layers. The layer
structure is plain (node ``i`` of the plane at layer ``l`` is node ``l·n + i``, cell
``c`` of layer ``l`` is cell ``l·m + c``), so a 2-D field carries over to every layer by
tiling it: :func:`extrude_nodal`, :func:`extrude_velocity`.
"""

from __future__ import annotations

import numpy as np

from .hex import HexMesh
from .quad import MeshError, QuadMesh

__all__ = ["prism", "extrude_nodal", "extrude_velocity"]


def prism(mesh: QuadMesh, depth: float, layers: int = 1, z0: float = 0.0) -> HexMesh:
    """The prism ``mesh × [z0, z0 + depth]`` cut into ``layers`` equal layers of
    hexahedra: node ``i`` of ``mesh`` at height ``z0 + l·depth/layers`` is node
    ``l·n_nodes + i``; cell ``c`` of layer ``l`` is cell ``l·n_cells + c``, its nodes 0–3
    those of the quadrilateral at the layer's bottom (counter-clockwise seen from
    ``+z``), 4–7 above them (VTK order)."""
    if mesh.dim != 2:
        raise MeshError(f"prism extrudes a 2-D quadrilateral mesh, got a {mesh.dim}-D one")
    if not depth > 0 or not np.isfinite(depth):
        raise MeshError(f"prism needs a positive depth, got {depth}")
    if int(layers) != layers or layers < 1:
        raise MeshError(f"prism needs an integer number of layers >= 1, got {layers}")
    layers = int(layers)
    n, m = mesh.n_nodes, mesh.n_cells
    z = z0 + depth * np.arange(layers + 1) / layers
    nodes = np.column_stack([np.tile(mesh.nodes, (layers + 1, 1)), np.repeat(z, n)])
    bottom = mesh.cells[None, :, :] + n * np.arange(layers)[:, None, None]  # (layers, m, 4)
    cells = np.concatenate([bottom, bottom + n], axis=2).reshape(layers * m, 8)
    return HexMesh(nodes, cells, notes=mesh.notes)


def extrude_nodal(values: np.ndarray, layers: int) -> np.ndarray:
    """A nodal scalar field ``(n,)`` of the 2-D mesh on every node of its :func:`prism` of
    ``layers`` layers, ``((layers + 1) n,)``: the same value up the prism."""
    return np.tile(np.asarray(values, dtype=float), layers + 1)


def extrude_velocity(U: np.ndarray, layers: int) -> np.ndarray:
    """An in-plane velocity of the 2-D mesh (interleaved ``(2n,)`` or nodal ``(n, 2)``) on
    every node of its :func:`prism` of ``layers`` layers with ``U_z = 0``: interleaved
    ``(3 (layers + 1) n,)`` (plane strain)."""
    planar = np.asarray(U, dtype=float).reshape(-1, 2)
    full = np.column_stack([planar, np.zeros(planar.shape[0])])
    return np.tile(full, (layers + 1, 1)).ravel()
