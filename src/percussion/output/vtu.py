"""VTU (VTK unstructured grid) files of the fields, for ParaView, via meshio.

A 2-D mesh's cells are written as ``quad`` (VTK_QUAD), a 3-D mesh's
(:class:`~percussion.mesh.HexMesh`) as ``hexahedron`` (VTK_HEXAHEDRON, the same node
order). In 2-D, points get ``z = 0`` and 2-vectors are padded to 3 components with a zero
``z``, as ParaView expects; :func:`read_vtu` undoes both (and only in 2-D: a 3-D file's
3-vectors stay 3-vectors, even where their ``z`` is zero everywhere).

Field data (one value per file: the scenario's name, ``J``, the impact speed, whether it
converged) goes into a ``<FieldData>`` block of the ``UnstructuredGrid``, which ParaView
lists under "Field Data" (Information panel, spreadsheet view). meshio writes no field
data and reads only numeric arrays, so :func:`write_vtu` inserts the block itself, one
ASCII ``DataArray`` per value: numbers as ``Float64`` (``int`` as ``Int64``, ``bool`` as
``Int8`` 0/1), and a
string ``s`` of key ``k`` as a one-value ``Int8`` array *named* ``k=s`` (so that ParaView
shows the text and meshio still reads the file). :func:`read_field_data` gives them back.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from xml.sax.saxutils import quoteattr

import meshio
import numpy as np

from ..mesh import HexMesh, QuadMesh
from .files import atomic_path

__all__ = ["read_field_data", "read_vtu", "write_vtu"]


def _prepare(fields: Mapping[str, np.ndarray], size: int, where: str) -> dict[str, np.ndarray]:
    """Check shapes and finiteness; pad ``(size, 2)`` vectors to ``(size, 3)`` (a 3-D
    mesh has none)."""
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


def _field_data_xml(field_data: Mapping[str, float | int | bool | str]) -> str:
    """The ``<FieldData>`` block (module docstring); ``ValueError`` on NaN/inf or a key
    holding ``=``."""
    arrays = []
    for key, value in field_data.items():
        if "=" in key:
            raise ValueError(f"field data key {key!r} must not hold '='")
        if isinstance(value, str):
            name, kind, text = f"{key}={value}", "Int8", "1"
        elif isinstance(value, (bool, np.bool_)):
            name, kind, text = key, "Int8", str(int(value))
        elif isinstance(value, (int, np.integer)):
            name, kind, text = key, "Int64", str(int(value))
        else:
            v = float(value)
            if not np.isfinite(v):
                raise ValueError(f"field data {key!r} is NaN or inf")
            name, kind, text = key, "Float64", repr(v)
        arrays.append(
            f'<DataArray type="{kind}" Name={quoteattr(name)} NumberOfTuples="1" format="ascii">{text}</DataArray>\n'
        )
    return "<FieldData>\n" + "".join(arrays) + "</FieldData>\n"


def write_vtu(
    path: str | Path,
    mesh: QuadMesh,
    point_data: Mapping[str, np.ndarray] | None = None,
    cell_data: Mapping[str, np.ndarray] | None = None,
    field_data: Mapping[str, float | int | bool | str] | None = None,
) -> Path:
    """Write the mesh (cells of type ``quad``, or ``hexahedron`` for a 3-D mesh), its
    nodal / cell fields and the ``field_data`` (one number, flag or string each; module
    docstring) to ``path``.

    Raises ``ValueError`` naming the field if a value is NaN or inf or a shape is wrong;
    nothing is written then. Returns ``path``.
    """
    pd = _prepare(point_data or {}, mesh.n_nodes, "point")
    cd = _prepare(cell_data or {}, mesh.n_cells, "cell")
    block = _field_data_xml(field_data) if field_data else ""
    if mesh.dim == 3:
        points, kind = mesh.nodes, "hexahedron"
    else:
        points, kind = np.column_stack([mesh.nodes, np.zeros(mesh.n_nodes)]), "quad"
    m = meshio.Mesh(points, [(kind, mesh.cells)], point_data=pd, cell_data={k: [v] for k, v in cd.items()})
    with atomic_path(path) as tmp:
        meshio.write(tmp, m, file_format="vtu")
        if block:
            text = tmp.read_text(encoding="utf-8")
            head, grid, rest = text.partition("<UnstructuredGrid>\n")
            if not grid:
                raise ValueError("meshio wrote no <UnstructuredGrid> element; cannot add the field data")
            tmp.write_text(head + grid + block + rest, encoding="utf-8")
    return Path(path)


def read_field_data(path: str | Path) -> dict[str, float | int | bool | str]:
    """The field data of a file written by :func:`write_vtu`: numbers as ``float`` or
    ``int``, ``Int8`` flags as ``bool``, ``key=text`` arrays as ``{key: text}``."""
    out: dict[str, float | int | bool | str] = {}
    for name, value in meshio.read(path).field_data.items():
        value = np.asarray(value).ravel()
        if "=" in name:
            key, _, text = name.partition("=")
            out[key] = text
        elif value.dtype == np.int8:
            out[name] = bool(value[0])
        elif value.dtype.kind in "iu":
            out[name] = int(value[0])
        else:
            out[name] = float(value[0])
    return out


def _unpad(a: np.ndarray) -> np.ndarray:
    """``(n, 3)`` with a zero third column -> ``(n, 2)``."""
    a = np.asarray(a)
    return a[:, :2] if a.ndim == 2 and a.shape[1] == 3 and not np.any(a[:, 2]) else a


def read_vtu(path: str | Path) -> tuple[QuadMesh | HexMesh, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Read a file written by :func:`write_vtu`: ``(mesh, point_data, cell_data)``, the
    mesh a :class:`~percussion.mesh.QuadMesh` (quadrilaterals) or a
    :class:`~percussion.mesh.HexMesh` (hexahedra).

    Node numbering is kept (point data stays aligned); in 2-D, 3-vectors with zero ``z``
    come back as ``(n, 2)``. Raises ``ValueError`` for a file with neither kind of cell,
    or with both.
    """
    m = meshio.read(path)
    quads = [i for i, b in enumerate(m.cells) if b.type == "quad"]
    hexes = [i for i, b in enumerate(m.cells) if b.type == "hexahedron"]
    if quads and hexes:
        raise ValueError(f"{path} mixes quadrilaterals and hexahedra; a result holds one kind of cell")
    if not quads and not hexes:
        raise ValueError(f"{path} has no quadrilateral or hexahedral cells")
    blocks = hexes or quads
    cells = np.concatenate([m.cells[i].data for i in blocks])
    if hexes:
        mesh = HexMesh(np.asarray(m.points, dtype=float), cells)
        unpad = np.asarray
    else:
        mesh = QuadMesh(np.asarray(m.points)[:, :2], cells)
        unpad = _unpad
    point_data = {k: unpad(v) for k, v in m.point_data.items()}
    cell_data = {k: unpad(np.concatenate([v[i] for i in blocks])) for k, v in m.cell_data.items()}
    return mesh, point_data, cell_data
