"""Queries of the mesh boundary: one job, to say which boundary nodes a scenario's segments touch.

Holds :func:`nodes_on_segment` (boundary nodes on a clamp's or a percussion's segment),
:func:`nodes_on_polygon` (the same on a 3-D scenario's planar polygon), :func:`nodes_on`
(whichever the item has), :func:`contact_nodes` (boundary nodes facing an obstacle,
within its gap) and
:func:`check_dimension` (the scenario's 2-D or 3-D forms match the mesh's) and
:func:`validate_against_mesh` (every obstacle touches the body from the right side,
every clamp and percussion covers a boundary facet), with their tolerances.
"""

from __future__ import annotations

import numpy as np

from ..scenario.messages import show
from ..scenario.model import Obstacle, Polygon, Scenario, ScenarioError, Segment
from .quad import QuadMesh

__all__ = ["nodes_on_segment", "nodes_on_polygon", "nodes_on", "polygon_normal", "contact_nodes", "check_dimension",
           "validate_against_mesh"]

_TAU = 1e-9  # slack on the projection parameter along an obstacle segment


def _default_tol(mesh) -> float:
    return 1e-9 * mesh.diameter


def polygon_normal(polygon: Polygon) -> np.ndarray:
    """Unit normal of a planar polygon by Newell's formula, oriented by the right-hand
    rule of its vertex order (``(p1 − p0) × (p2 − p1)`` for a convex one)."""
    p = np.asarray(polygon, dtype=float)
    n = np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)
    return n / np.linalg.norm(n)


def _inside_polygon(points: np.ndarray, polygon: Polygon, tol: float) -> np.ndarray:
    """Whether the projections of ``points (k, 3)`` on the polygon's plane fall inside the
    convex polygon, up to ``tol`` (a length) outside its edges."""
    p = np.asarray(polygon, dtype=float)
    n = polygon_normal(polygon)
    edges = np.roll(p, -1, axis=0) - p  # (v, 3)
    inward = np.cross(n, edges)  # points into the polygon from each edge
    inward /= np.linalg.norm(inward, axis=1, keepdims=True)
    reach = np.einsum("kvi,vi->kv", points[:, None, :] - p[None], inward)
    return np.all(reach >= -tol, axis=1)


def _distance_to_segment(points: np.ndarray, segment: Segment) -> np.ndarray:
    a, b = np.asarray(segment, dtype=float)
    ab = b - a
    s = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * ab), axis=1)


def nodes_on_segment(mesh: QuadMesh, segment: Segment, tol: float | None = None) -> np.ndarray:
    """Boundary nodes (sorted indices) within ``tol`` of the finite segment;
    ``tol`` defaults to 1e-9 × the mesh diameter."""
    tol = _default_tol(mesh) if tol is None else tol
    nodes = mesh.boundary_nodes
    return nodes[_distance_to_segment(mesh.nodes[nodes], segment) <= tol]


def nodes_on_polygon(mesh, polygon: Polygon, tol: float | None = None) -> np.ndarray:
    """Boundary nodes (sorted indices) of a 3-D mesh within ``tol`` of the plane of the
    convex ``polygon`` and inside it (up to ``tol``); ``tol`` defaults to 1e-9 × the mesh
    diameter."""
    tol = _default_tol(mesh) if tol is None else tol
    nodes = mesh.boundary_nodes
    x = mesh.nodes[nodes]
    p0 = np.asarray(polygon[0], dtype=float)
    near = np.abs((x - p0) @ polygon_normal(polygon)) <= tol
    return nodes[near & _inside_polygon(x, polygon, tol)]


def nodes_on(mesh, item, tol: float | None = None) -> np.ndarray:
    """Boundary nodes on a clamp's or a percussion's ``segment`` (2-D) or ``polygon`` (3-D)."""
    if getattr(item, "polygon", None) is not None:
        return nodes_on_polygon(mesh, item.polygon, tol)
    return nodes_on_segment(mesh, item.segment, tol)


def contact_nodes(mesh, obstacle: Obstacle) -> np.ndarray:
    """Boundary nodes (sorted indices) facing the obstacle: their projection on the
    obstacle's segment (parameter in [0, 1]) or polygon (inside it) and their signed
    distance along the normal in [0, gap], both up to a tolerance."""
    tol = _default_tol(mesh)
    if obstacle.polygon is not None:
        n = np.asarray(obstacle.normal, dtype=float)
        n = n / np.linalg.norm(n)
        nodes = mesh.boundary_nodes
        x = mesh.nodes[nodes]
        d = (x - np.asarray(obstacle.polygon[0], dtype=float)) @ n
        keep = _inside_polygon(x, obstacle.polygon, tol) & (d >= -tol) & (d <= obstacle.gap + tol)
        return nodes[keep]
    a, b = np.asarray(obstacle.segment, dtype=float)
    n = np.asarray(obstacle.normal, dtype=float)
    n = n / np.linalg.norm(n)
    nodes = mesh.boundary_nodes
    x = mesh.nodes[nodes] - a
    s = x @ (b - a) / ((b - a) @ (b - a))
    d = x @ n
    keep = (s >= -_TAU) & (s <= 1 + _TAU) & (d >= -tol) & (d <= obstacle.gap + tol)
    return nodes[keep]


def _distance_to_polygon(points: np.ndarray, polygon: Polygon) -> np.ndarray:
    """Distances of ``points (k, 3)`` to the convex planar polygon (its face, edges and vertices)."""
    p = np.asarray(polygon, dtype=float)
    n = polygon_normal(polygon)
    height = (points - p[0]) @ n
    inside = _inside_polygon(points, polygon, 0.0)
    edges = [_distance_to_segment(points, (p[i], p[(i + 1) % len(p)])) for i in range(len(p))]
    return np.where(inside, np.abs(height), np.min(edges, axis=0))


def _inward_normal_sum(mesh, nodes: np.ndarray) -> np.ndarray:
    """Sum of the inward normals (scaled by length in 2-D, by area in 3-D) of the boundary
    facets at ``nodes``."""
    facets = mesh.boundary_facets[np.isin(mesh.boundary_facets, nodes).any(axis=1)]
    if mesh.dim == 3:  # a face (a, b, c, d) counter-clockwise from outside: area vector ½ (c − a) × (d − b)
        x = mesh.nodes[facets]
        return -0.5 * np.cross(x[:, 2] - x[:, 0], x[:, 3] - x[:, 1]).sum(axis=0)
    t = mesh.nodes[facets[:, 1]] - mesh.nodes[facets[:, 0]]
    return np.column_stack([-t[:, 1], t[:, 0]]).sum(axis=0)  # the body is on the left of each facet


def _mesh_says(scenario: Scenario, mesh) -> str:
    """What the mesh is, for messages: ``the mesh of geometry.file = "body.vtu" is 3-D (hexahedra)``."""
    cells = "hexahedra" if mesh.dim == 3 else "quadrilaterals"
    g = scenario.geometry
    where = f"the mesh of geometry.file = {show(g.file)}" if g.kind == "mesh" and g.file is not None else "the mesh"
    return f"{where} is {mesh.dim}-D ({cells})"


def check_dimension(scenario: Scenario, mesh) -> None:
    """The scenario's 2-D or 3-D forms match the mesh's dimension: a ``segment`` on every
    obstacle, clamp and percussion of a 2-D mesh and a ``polygon`` on those of a 3-D one,
    ``before.velocity`` of ``mesh.dim`` components and ``before.angular_velocity`` a number
    (2-D) or a 3-vector (3-D). For a mesh file only the mesh says its dimension, so this
    is where its scenario meets it (:func:`validate_against_mesh` calls it first; the
    scenario checks match a box, a rectangle or an annulus already)."""
    src, dim = scenario.source, mesh.dim
    says = _mesh_says(scenario, mesh)
    for name in ("obstacles", "clamped", "percussions"):
        for i, item in enumerate(getattr(scenario, name)):
            if item.dim == dim:
                continue
            p = f"{name}[{i}]"
            if dim == 3:
                raise ScenarioError(
                    f"{src}: {p}.segment = {show(item.segment)} is a 2-D segment, but {says}; give "
                    f"{p}.polygon = [[x, y, z], ...] (a planar convex polygon, at least 3 vertices) instead"
                )
            raise ScenarioError(
                f"{src}: {p}.polygon = {show(item.polygon)} is a 3-D polygon, but {says}; give "
                f"{p}.segment = [[x0, y0], [x1, y1]] instead"
            )
    b = scenario.before
    if len(b.velocity) != dim:
        expected = "[x, y] (2 numbers)" if dim == 2 else "[x, y, z] (3 numbers)"
        raise ScenarioError(
            f"{src}: before.velocity = {show(list(b.velocity))} has the wrong shape: expected {expected}, got "
            f"{len(b.velocity)} entries ({says})"
        )
    vector = isinstance(b.angular_velocity, (tuple, list))
    if dim == 2 and vector:
        raise ScenarioError(
            f"{src}: before.angular_velocity = {show(list(b.angular_velocity))} has the wrong type: expected a "
            f"number (rad/s, counter-clockwise about the centroid), got an array ({says})"
        )
    if dim == 3 and not vector:
        raise ScenarioError(
            f"{src}: before.angular_velocity = {show(b.angular_velocity)} has the wrong type: expected "
            f"[wx, wy, wz] (3 numbers, rad/s), got a number ({says}); e.g. [0.0, 0.0, {show(b.angular_velocity)}] "
            f"turns about z"
        )


def validate_against_mesh(scenario: Scenario, mesh) -> None:
    """Check the obstacles, clamps and percussions against the boundary of ``mesh``.

    Raises :class:`ScenarioError` when the scenario's 2-D or 3-D forms do not match the
    mesh (:func:`check_dimension`), when nothing stops or strikes the body, when an
    obstacle touches no boundary node (the message says how far the nearest one is) or
    its normal points away from the body (judged by the outward normals of the boundary
    facets at its closest touching nodes), or when a clamp or percussion segment (2-D) or
    polygon (3-D) covers no boundary facet (an edge, or a face).
    """
    src = scenario.source
    if not (scenario.obstacles or scenario.clamped or scenario.percussions):
        raise ScenarioError(
            f"{src}: nothing stops or strikes the body: add an [[obstacles]], [[clamped]] or [[percussions]] entry"
        )
    check_dimension(scenario, mesh)
    tol = _default_tol(mesh)
    boundary = mesh.nodes[mesh.boundary_nodes]
    for i, obstacle in enumerate(scenario.obstacles):
        touching = contact_nodes(mesh, obstacle)
        flat = obstacle.polygon is not None
        face = (f"polygon {show(obstacle.polygon)}" if flat else f"segment {show(obstacle.segment)}")
        if touching.size == 0:
            if flat:
                nearest = float(_distance_to_polygon(boundary, obstacle.polygon).min())
            else:
                nearest = float(_distance_to_segment(boundary, obstacle.segment).min())
            raise ScenarioError(
                f"{src}: obstacles[{i}] ({face}, "
                f"normal {show(list(obstacle.normal))}, gap {show(obstacle.gap)}) touches no boundary node "
                f"of the body; increase its gap or move it (the nearest boundary node is {nearest:.6g} mm away)"
            )
        start = obstacle.polygon[0] if flat else obstacle.segment[0]
        d = (mesh.nodes[touching] - np.asarray(start, dtype=float)) @ np.asarray(obstacle.normal)
        closest = touching[d <= d.min() + tol]
        if _inward_normal_sum(mesh, closest) @ np.asarray(obstacle.normal) <= 0:
            flipped = [0.0 - c for c in obstacle.normal]
            raise ScenarioError(
                f"{src}: obstacles[{i}].normal = {show(list(obstacle.normal))} points away from the body: "
                f"the normal must point from the obstacle toward the body (flip it to {show(flipped)}?)"
            )
    facets = mesh.boundary_facets
    for name, items in (("clamped", scenario.clamped), ("percussions", scenario.percussions)):
        for i, item in enumerate(items):
            on = nodes_on(mesh, item)
            if np.isin(facets, on).all(axis=1).any():
                continue
            if item.polygon is not None:
                raise ScenarioError(
                    f"{src}: {name}[{i}] (polygon {show(item.polygon)}) covers no boundary face of the body: it "
                    f"must lie on the boundary and cover at least one element face ({on.size} boundary node(s) "
                    f"on it)"
                )
            raise ScenarioError(
                f"{src}: {name}[{i}] (segment {show(item.segment)}) covers no boundary facet of "
                f"the body: it must run along the boundary over at least one element edge"
            )
