"""Queries of the mesh boundary: one job, to say which boundary nodes a scenario's segments touch.

Holds :func:`nodes_on_segment` (boundary nodes on a clamp's or a percussion's segment),
:func:`contact_nodes` (boundary nodes facing an obstacle, within its gap) and
:func:`validate_against_mesh` (every obstacle touches the body from the right side,
every clamp and percussion covers a boundary facet), with their tolerances.
"""

from __future__ import annotations

import numpy as np

from ..scenario.messages import show
from ..scenario.model import Obstacle, Scenario, ScenarioError, Segment
from .quad import QuadMesh

__all__ = ["nodes_on_segment", "contact_nodes", "validate_against_mesh"]

_TAU = 1e-9  # slack on the projection parameter along an obstacle segment


def _default_tol(mesh: QuadMesh) -> float:
    lo, hi = mesh.bounding_box
    return 1e-9 * float(np.hypot(*(hi - lo)))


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


def contact_nodes(mesh: QuadMesh, obstacle: Obstacle) -> np.ndarray:
    """Boundary nodes (sorted indices) facing the obstacle: projection parameter along the
    segment in [0, 1] and signed distance along the normal in [0, gap] (both up to a tolerance)."""
    tol = _default_tol(mesh)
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
