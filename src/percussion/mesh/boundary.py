"""Queries of the mesh boundary: one job, to say which boundary nodes a scenario's segments touch.

Holds :func:`nodes_on_segment` (boundary nodes on a clamp's or a percussion's segment),
:func:`nodes_on_polygon` (the same on a 3-D scenario's planar polygon), :func:`nodes_on`
(whichever the item has), :func:`contact_nodes` (boundary nodes facing an obstacle,
within its gap) and
:func:`validate_against_mesh` (every obstacle touches the body from the right side,
every clamp and percussion covers a boundary facet), with their tolerances.
"""

from __future__ import annotations

import numpy as np

from ..scenario.messages import show
from ..scenario.model import Obstacle, Polygon, Scenario, ScenarioError, Segment
from .quad import QuadMesh

__all__ = ["nodes_on_segment", "nodes_on_polygon", "nodes_on", "polygon_normal", "contact_nodes", "validate_against_mesh"]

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


def _inward_normal_sum(mesh: QuadMesh, nodes: np.ndarray) -> np.ndarray:
    """Sum of the inward normals (scaled by length) of the boundary facets at ``nodes``."""
    facets = mesh.boundary_facets[np.isin(mesh.boundary_facets, nodes).any(axis=1)]
    t = mesh.nodes[facets[:, 1]] - mesh.nodes[facets[:, 0]]
    return np.column_stack([-t[:, 1], t[:, 0]]).sum(axis=0)  # the body is on the left of each facet


def validate_against_mesh(scenario: Scenario, mesh: QuadMesh) -> None:
    """Check the obstacles, clamps and percussions against the boundary of ``mesh``.

    Raises :class:`ScenarioError` when nothing stops or strikes the body, when an obstacle
    touches no boundary node or its normal points away from the body, or when a clamp or
    percussion segment covers no boundary facet.
    """
    src = scenario.source
    if not (scenario.obstacles or scenario.clamped or scenario.percussions):
        raise ScenarioError(
            f"{src}: nothing stops or strikes the body: add an [[obstacles]], [[clamped]] or [[percussions]] entry"
        )
    tol = _default_tol(mesh)
    boundary = mesh.nodes[mesh.boundary_nodes]
    for i, obstacle in enumerate(scenario.obstacles):
        touching = contact_nodes(mesh, obstacle)
        if touching.size == 0:
            nearest = float(_distance_to_segment(boundary, obstacle.segment).min())
            raise ScenarioError(
                f"{src}: obstacles[{i}] (segment {show(obstacle.segment)}, "
                f"normal {show(list(obstacle.normal))}, gap {show(obstacle.gap)}) touches no boundary node "
                f"of the body; increase its gap or move it (the nearest boundary node is {nearest:.6g} mm away)"
            )
        d = (mesh.nodes[touching] - obstacle.segment[0]) @ np.asarray(obstacle.normal)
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
            on = nodes_on_segment(mesh, item.segment)
            if not np.isin(facets, on).all(axis=1).any():
                raise ScenarioError(
                    f"{src}: {name}[{i}] (segment {show(item.segment)}) covers no boundary facet of "
                    f"the body: it must run along the boundary over at least one element edge"
                )
