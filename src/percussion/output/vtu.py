"""VTU (VTK unstructured grid) files of the fields, for ParaView, via meshio.

Points get ``z = 0`` and 2-vectors are padded to 3 components with a zero ``z``, as
ParaView expects; :func:`read_vtu` undoes both.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import meshio
import numpy as np

from ..mesh import QuadMesh
from .files import atomic_path

__all__ = ["read_vtu", "write_vtu"]


def _prepare(fields: Mapping[str, np.ndarray], size: int, where: str) -> dict[str, np.ndarray]:
    """Check shapes and finiteness; pad ``(size, 2)`` vectors to ``(size, 3)``."""
    out = {}
    for name, value in fields.items():
        a = np.asarray(value)
        if a.dtype == bool:
            a = a.astype(np.int8)
        if a.shape[:1] != (size,) or a.ndim > 2:
            raise ValueError(f"{where} field {name!r} must have {size} rows (1 or 2-D), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{where} field {name!r} contains NaN or inf")
        if a.ndim == 2 and a.shape[1] == 2:
            a = np.column_stack([a, np.zeros(size, dtype=a.dtype)])
        out[name] = a
    return out


def write_vtu(
    path: str | Path,
    mesh: QuadMesh,
    point_data: Mapping[str, np.ndarray] | None = None,
    cell_data: Mapping[str, np.ndarray] | None = None,
) -> Path:
    """Write the mesh (cells of type ``quad``) and its nodal / cell fields to ``path``.

    Raises ``ValueError`` naming the field if a value is NaN or inf or a shape is wrong;
    nothing is written then. Returns ``path``.
    """
    pd = _prepare(point_data or {}, mesh.n_nodes, "point")
    cd = _prepare(cell_data or {}, mesh.n_cells, "cell")
    points = np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)])
    m = meshio.Mesh(points, [("quad", mesh.cells)], point_data=pd, cell_data={k: [v] for k, v in cd.items()})
    with atomic_path(path) as tmp:
        meshio.write(tmp, m, file_format="vtu")
    return Path(path)


def _unpad(a: np.ndarray) -> np.ndarray:
    """``(n, 3)`` with a zero third column -> ``(n, 2)``."""
    a = np.asarray(a)
    return a[:, :2] if a.ndim == 2 and a.shape[1] == 3 and not np.any(a[:, 2]) else a


def read_vtu(path: str | Path) -> tuple[QuadMesh, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Read a file written by :func:`write_vtu`: ``(mesh, point_data, cell_data)``.

    Node numbering is kept (point data stays aligned); 3-vectors with zero ``z`` come
    back as ``(n, 2)``.
    """
    m = meshio.read(path)
    blocks = [i for i, b in enumerate(m.cells) if b.type == "quad"]
    if not blocks:
        raise ValueError(f"{path} has no quadrilateral cells")
    mesh = QuadMesh(np.asarray(m.points)[:, :2], np.concatenate([m.cells[i].data for i in blocks]))
    point_data = {k: _unpad(v) for k, v in m.point_data.items()}
    cell_data = {k: _unpad(np.concatenate([v[i] for i in blocks])) for k, v in m.cell_data.items()}
    return mesh, point_data, cell_data
