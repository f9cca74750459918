"""Meshes made with gmsh: one job, to mesh the annulus (ring) of a scenario.

Holds :func:`annulus` and :func:`annulus_divisions` (the flat ring, quadrilaterals) and
:func:`thick_annulus` with :func:`ring_layers` (the thick ring, hexahedra: the flat
ring's quadrilaterals extruded through the thickness).

:func:`annulus` meshes a ring with the gmsh Python API (the ``gmsh`` package), headless
(no configuration files read, nothing printed) and deterministically: the ring is cut
into four quarter rings, each a structured transfinite patch recombined into
quadrilaterals, so that every cell is a well-shaped, counter-clockwise quad and the
four points at angles 0°, 90°, 180°, 270° of both circles are nodes (a flat floor under
the ring touches the node at the bottom of the outer circle).
"""

from __future__ import annotations

import math
import threading

import numpy as np

from .hex import HEX_MIRROR, HexMesh, corner_jacobians
from .quad import MeshError, QuadMesh

__all__ = ["annulus", "annulus_divisions", "thick_annulus", "ring_layers"]

_GMSH_QUAD = 3  # gmsh element type of the 4-node quadrangle
_GMSH_HEXAHEDRON = 5  # gmsh element type of the 8-node hexahedron (its corners in VTK's order)
_LOCK = threading.Lock()  # the gmsh API is one global state: one mesh at a time


def annulus_divisions(inner_radius: float, outer_radius: float, size: float) -> tuple[int, int]:
    """``(n_radial, n_around)``: cells across the ring's thickness and around it for an
    element size ``size`` (both measured at the mean radius; halves rounded up, at least 1);
    ``n_around`` is a multiple of 4."""
    if not (0 < inner_radius < outer_radius):
        raise MeshError(f"annulus needs 0 < inner_radius < outer_radius, got {inner_radius}, {outer_radius}")
    if not size > 0 or not math.isfinite(size):
        raise MeshError(f"annulus needs a finite element size > 0, got {size}")
    n_radial = max(1, math.floor((outer_radius - inner_radius) / size + 0.5))
    mean_circumference = math.pi * (inner_radius + outer_radius)
    n_around = 4 * max(1, math.floor(mean_circumference / size / 4 + 0.5))
    return n_radial, n_around


def _ring_surfaces(geo, cx: float, cy: float, inner_radius: float, outer_radius: float):
    """The four quarter rings of the annulus as gmsh ``geo`` plane surfaces, with their
    inner and outer arcs and their radial lines."""
    centre = geo.addPoint(cx, cy, 0.0)
    angles = [0.5 * math.pi * k for k in range(4)]
    inner = [geo.addPoint(cx + inner_radius * math.cos(a), cy + inner_radius * math.sin(a), 0.0) for a in angles]
    outer = [geo.addPoint(cx + outer_radius * math.cos(a), cy + outer_radius * math.sin(a), 0.0) for a in angles]
    inner_arcs = [geo.addCircleArc(inner[k], centre, inner[(k + 1) % 4]) for k in range(4)]
    outer_arcs = [geo.addCircleArc(outer[k], centre, outer[(k + 1) % 4]) for k in range(4)]
    radials = [geo.addLine(inner[k], outer[k]) for k in range(4)]
    surfaces = []
    for k in range(4):
        # counter-clockwise: out along radial k, along the outer arc, back in, back along the inner arc
        loop = geo.addCurveLoop([radials[k], outer_arcs[k], -radials[(k + 1) % 4], -inner_arcs[k]])
        surfaces.append(geo.addPlaneSurface([loop]))
    return surfaces, inner_arcs + outer_arcs, radials


def _structure(mesh, surfaces, arcs, radials, n_radial: int, n_around: int) -> None:
    """Transfinite (structured) quarter rings recombined into quadrilaterals."""
    for arc in arcs:
        mesh.setTransfiniteCurve(arc, n_around // 4 + 1)
    for line in radials:
        mesh.setTransfiniteCurve(line, n_radial + 1)
    for s in surfaces:
        mesh.setTransfiniteSurface(s)
        mesh.setRecombine(2, s)


def _start(gmsh, name: str) -> None:
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.option.setNumber("General.Verbosity", 0)
    gmsh.model.add(name)


def _used_nodes(tags, coords, element_nodes, corners: int):
    """``(points (k, 3), cells (m, corners))`` of the elements, the nodes no element uses
    (the circles' centre) dropped, renumbered in gmsh's order."""
    position = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    position[tags.astype(np.int64)] = np.arange(tags.size)
    cells = position[np.asarray(element_nodes, dtype=np.int64)].reshape(-1, corners)
    used, cells = np.unique(cells, return_inverse=True)
    return coords.reshape(-1, 3)[used], cells.reshape(-1, corners)


def _onto_circles(xy: np.ndarray, cx: float, cy: float, inner_radius: float, outer_radius: float) -> None:
    """Put the nodes of the two circles exactly on them (gmsh places them to ~1e-16 relative)."""
    d = xy - (cx, cy)
    radius = np.hypot(d[:, 0], d[:, 1])
    for r in (inner_radius, outer_radius):
        on = np.abs(radius - r) <= 1e-9 * outer_radius
        xy[on] = (cx, cy) + d[on] * (r / radius[on])[:, None]


def _ring_elements(name: str, cx: float, cy: float, inner_radius: float, outer_radius: float, n_radial: int,
                   n_around: int, thickness: float | None = None, layers: int = 1):
    """One gmsh session: the structured ring's surfaces (:func:`_ring_surfaces`,
    :func:`_structure`), extruded along z by ``thickness`` in ``layers`` recombined layers
    when ``thickness`` is given; returns gmsh's node tags and coordinates and the element
    types and nodes of the top dimension (2, or 3 when extruded)."""
    import gmsh  # imported here: only the rings need it

    dim = 2 if thickness is None else 3
    with _LOCK:
        _start(gmsh, name)
        try:
            geo = gmsh.model.geo
            surfaces, arcs, radials = _ring_surfaces(geo, cx, cy, inner_radius, outer_radius)
            if thickness is not None:
                geo.extrude([(2, s) for s in surfaces], 0.0, 0.0, thickness, numElements=[layers], recombine=True)
            geo.synchronize()
            mesh = gmsh.model.mesh
            _structure(mesh, surfaces, arcs, radials, n_radial, n_around)
            mesh.generate(dim)
            tags, coords, _ = mesh.getNodes()
            types, _, element_nodes = mesh.getElements(dim)
        finally:
            gmsh.finalize()
    return tags, coords, types, element_nodes


def annulus(center, inner_radius: float, outer_radius: float, size: float) -> QuadMesh:
    """Quadrilateral mesh of the ring ``inner_radius <= |x − center| <= outer_radius``.

    Element size ``size`` (mm) across the thickness and along the mean circle (see
    :func:`annulus_divisions`); nodes on both circles lie exactly on them, so the cells'
    total area is short of ``π(R² − Ri²)`` by the factor ``sin θ / θ``, ``θ = 2π / n_around``
    (under 0.5 % from 36 cells around). Raises
    :class:`~percussion.mesh.MeshError` on bad input or if gmsh makes anything but quads.
    """
    cx, cy = (float(c) for c in center)
    inner_radius, outer_radius, size = float(inner_radius), float(outer_radius), float(size)
    n_radial, n_around = annulus_divisions(inner_radius, outer_radius, size)
    tags, coords, types, element_nodes = _ring_elements("annulus", cx, cy, inner_radius, outer_radius, n_radial,
                                                        n_around)
    if list(types) != [_GMSH_QUAD]:
        raise MeshError(f"gmsh made element types {list(types)} for the annulus, expected only quadrangles (3)")
    points, cells = _used_nodes(tags, coords, element_nodes[0], 4)
    nodes = np.ascontiguousarray(points[:, :2])
    _onto_circles(nodes, cx, cy, inner_radius, outer_radius)
    p = nodes[cells]
    signed = np.sum(p[..., 0] * np.roll(p[..., 1], -1, axis=1) - np.roll(p[..., 0], -1, axis=1) * p[..., 1], axis=1)
    cells[signed < 0] = cells[signed < 0][:, ::-1]
    return QuadMesh(nodes, cells)


def ring_layers(thickness: float, size: float, nz: int | None = None) -> int:
    """Layers of hexahedra through a thick ring's ``thickness``: ``nz`` when given, else
    ``round(thickness / size)`` (halves rounded up, at least 1)."""
    if nz is not None:
        return int(nz)
    return max(1, math.floor(thickness / size + 0.5))


def thick_annulus(center, inner_radius: float, outer_radius: float, thickness: float, size: float,
                  nz: int | None = None) -> HexMesh:
    """Hexahedral mesh of the thick ring ``inner_radius <= |(x, y) − center| <= outer_radius``,
    ``0 <= z <= thickness``: the quadrilaterals of :func:`annulus` (element size ``size``)
    extruded along z in :func:`ring_layers` layers (gmsh's structured extrusion,
    recombined into hexahedra). Nodes on the two cylinders lie exactly on them, so the
    volume is ``t (π(R² − Ri²)) sin θ / θ``, ``θ = 2π / n_around``."""
    cx, cy = (float(c) for c in center)
    inner_radius, outer_radius, size = float(inner_radius), float(outer_radius), float(size)
    thickness = float(thickness)
    if not thickness > 0 or not math.isfinite(thickness):
        raise MeshError(f"a thick annulus needs a finite thickness > 0, got {thickness}")
    n_radial, n_around = annulus_divisions(inner_radius, outer_radius, size)
    layers = ring_layers(thickness, size, nz)
    if layers < 1:
        raise MeshError(f"a thick annulus needs at least one layer through its thickness, got {layers}")
    tags, coords, types, element_nodes = _ring_elements("thick-annulus", cx, cy, inner_radius, outer_radius, n_radial,
                                                        n_around, thickness, layers)
    if list(types) != [_GMSH_HEXAHEDRON]:
        raise MeshError(f"gmsh made element types {list(types)} for the thick annulus, expected only hexahedra (5)")
    nodes, cells = _used_nodes(tags, coords, element_nodes[0], 8)
    nodes = np.array(nodes)
    xy = nodes[:, :2].copy()
    _onto_circles(xy, cx, cy, inner_radius, outer_radius)
    nodes[:, :2] = xy
    for z in (0.0, thickness):  # the two flat faces exactly at z = 0 and z = thickness
        nodes[np.abs(nodes[:, 2] - z) <= 1e-9 * thickness, 2] = z
    det = corner_jacobians(nodes, cells)
    mirrored = np.all(det < 0, axis=1)
    cells[mirrored] = cells[mirrored][:, HEX_MIRROR]
    return HexMesh(nodes, cells)
