"""Meshes made with gmsh: one job, to mesh the annulus (ring) of a scenario.

Holds :func:`annulus` and :func:`annulus_divisions`.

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

from .quad import MeshError, QuadMesh

__all__ = ["annulus", "annulus_divisions"]

_GMSH_QUAD = 3  # gmsh element type of the 4-node quadrangle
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
    import gmsh  # imported here: only the annulus needs it

    with _LOCK:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.option.setNumber("General.Verbosity", 0)
            gmsh.model.add("annulus")
            geo = gmsh.model.geo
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
            geo.synchronize()
            mesh = gmsh.model.mesh
            for arc in inner_arcs + outer_arcs:
                mesh.setTransfiniteCurve(arc, n_around // 4 + 1)
            for line in radials:
                mesh.setTransfiniteCurve(line, n_radial + 1)
            for s in surfaces:
                mesh.setTransfiniteSurface(s)
                mesh.setRecombine(2, s)
            mesh.generate(2)
            tags, coords, _ = mesh.getNodes()
            types, _, element_nodes = mesh.getElements(2)
        finally:
            gmsh.finalize()

    if list(types) != [_GMSH_QUAD]:
        raise MeshError(f"gmsh made element types {list(types)} for the annulus, expected only quadrangles (3)")
    position = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    position[tags.astype(np.int64)] = np.arange(tags.size)
    points = coords.reshape(-1, 3)[:, :2]
    cells = position[np.asarray(element_nodes[0], dtype=np.int64)].reshape(-1, 4)
    used, cells = np.unique(cells, return_inverse=True)  # drop the centre point, renumber in gmsh's order
    cells = cells.reshape(-1, 4)
    nodes = points[used]
    # put the nodes of the circles exactly on them (gmsh places them to ~1e-16 relative)
    d = nodes - (cx, cy)
    radius = np.hypot(d[:, 0], d[:, 1])
    for r in (inner_radius, outer_radius):
        on = np.abs(radius - r) <= 1e-9 * outer_radius
        nodes[on] = (cx, cy) + d[on] * (r / radius[on])[:, None]
    p = nodes[cells]
    signed = np.sum(p[..., 0] * np.roll(p[..., 1], -1, axis=1) - np.roll(p[..., 0], -1, axis=1) * p[..., 1], axis=1)
    cells[signed < 0] = cells[signed < 0][:, ::-1]
    return QuadMesh(nodes, cells)
