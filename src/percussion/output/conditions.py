"""The boundary conditions drawn on every picture: obstacles, clamped segments, loads.

:class:`Conditions` holds them (from a scenario, :meth:`Conditions.of`);
:func:`draw_conditions` draws each obstacle as its face (dark line) with a hatched strip
on the obstacle's side, each clamped segment as a black line with a cross-hatched strip
outside the body, each loaded segment as red arrows in the direction of the impulse with
its size (N s/mm²); :func:`bounds` is the box of the body and its decorations, so that a
plot's limits take them in. The strips are a tenth of the body's smaller side deep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon
from scipy.spatial import cKDTree

from ..mesh import QuadMesh

__all__ = ["Conditions", "NO_CONDITIONS", "bounds", "decorations", "draw_conditions", "extent"]


def extent(mesh: QuadMesh) -> tuple[float, float]:
    lo, hi = mesh.bounding_box
    return float(hi[0] - lo[0]), float(hi[1] - lo[1])


@dataclass(frozen=True)
class Conditions:
    """The boundary conditions drawn on every picture: ``obstacles`` ``((segment,
    normal), ...)`` (normal toward the body), ``clamped`` ``(segment, ...)``, ``loads``
    ``((segment, impulse), ...)`` (impulse in N s/mm²)."""

    obstacles: tuple = ()
    clamped: tuple = ()
    loads: tuple = ()

    @classmethod
    def of(cls, scenario) -> "Conditions":
        """The conditions of a :class:`~percussion.scenario.Scenario`."""
        return cls(
            obstacles=tuple((np.asarray(o.segment, float), np.asarray(o.normal, float)) for o in scenario.obstacles),
            clamped=tuple(np.asarray(c.segment, float) for c in scenario.clamped),
            loads=tuple((np.asarray(p.segment, float), np.asarray(p.impulse, float)) for p in scenario.percussions),
        )


NO_CONDITIONS = Conditions()
_STRIP = 0.1  # depth of the obstacle and clamp strips, times the body's smaller side
_LOAD_ARROW = 0.35  # length of the load arrows, times the body's smaller side


def _outward(mesh: QuadMesh, segment: np.ndarray) -> np.ndarray:
    """The unit normal of ``segment`` pointing away from the body (from the nearest cell
    centroid to the segment's midpoint)."""
    a, b = segment
    t = (b - a) / max(float(np.linalg.norm(b - a)), 1e-300)
    n = np.array([-t[1], t[0]])
    mid = 0.5 * (a + b)
    _, cell = cKDTree(mesh.cell_centroids).query(mid)
    return n if float((mid - mesh.cell_centroids[cell]) @ n) >= 0 else -n


def decorations(mesh: QuadMesh, conditions: Conditions) -> list:
    """What :func:`draw_conditions` draws, as ``(kind, points, extra)``: hatched strips
    (obstacles, clamps) and load arrows ``(tail, head)``."""
    lx, ly = extent(mesh)
    depth = _STRIP * min(lx, ly)
    items = []
    for segment, normal in conditions.obstacles:
        n = normal / np.linalg.norm(normal)
        a, b = segment
        items.append(("obstacle", np.array([a, b, b - depth * n, a - depth * n]), segment))
    for segment in conditions.clamped:
        n = _outward(mesh, segment)
        a, b = segment
        items.append(("clamp", np.array([a, b, b + depth * n, a + depth * n]), segment))
    for segment, impulse in conditions.loads:
        size = float(np.linalg.norm(impulse))
        if size == 0:
            continue
        u = impulse / size
        a, b = segment
        length = _LOAD_ARROW * min(lx, ly)
        count = int(np.clip(round(np.linalg.norm(b - a) / (0.4 * length)), 2, 9))
        heads = a + np.linspace(0.1, 0.9, count)[:, None] * (b - a)
        pushes = float(u @ _outward(mesh, segment)) < 0  # toward the body: arrows come from outside
        tails = heads - length * u if pushes else heads
        tips = heads if pushes else heads + length * u
        items.append(("load", np.stack([tails, tips], axis=1), size))
    return items


def bounds(mesh: QuadMesh, conditions: Conditions) -> tuple[np.ndarray, np.ndarray]:
    """The bounding box of the body and its drawn conditions."""
    lo, hi = (np.array(v, dtype=float) for v in mesh.bounding_box)
    for _, points, _ in decorations(mesh, conditions):
        pts = points.reshape(-1, 2)
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    return lo, hi


def draw_conditions(ax: Axes, mesh: QuadMesh, conditions: Conditions) -> list:
    """Draw the obstacles, clamps and loads; return legend handles for those present."""
    handles, seen = [], set()
    for kind, points, extra in decorations(mesh, conditions):
        if kind == "obstacle":
            ax.add_patch(Polygon(points, closed=True, facecolor="0.88", edgecolor="0.35", hatch="////",
                                 linewidth=0.0, zorder=2))
            ax.plot(extra[:, 0], extra[:, 1], color="0.15", linewidth=2.0, solid_capstyle="butt", zorder=5)
            label = "obstacle (hatched side)"
        elif kind == "clamp":
            ax.add_patch(Polygon(points, closed=True, facecolor="white", edgecolor="black", hatch="xxx",
                                 linewidth=0.0, zorder=2))
            ax.plot(points[:2, 0], points[:2, 1], color="black", linewidth=2.5, solid_capstyle="butt", zorder=5)
            label = "clamped (U+ = 0)"
        else:
            for tail, tip in points:
                ax.annotate("", xy=tip, xytext=tail, zorder=6,
                            arrowprops=dict(arrowstyle="-|>", color="crimson", linewidth=1.6, shrinkA=0, shrinkB=0))
            label = f"percussion {extra:.4g} N s/mm²"
        if label not in seen:
            seen.add(label)
            if kind == "obstacle":
                handles.append(Patch(facecolor="0.88", edgecolor="0.35", hatch="////", label=label))
            elif kind == "clamp":
                handles.append(Patch(facecolor="white", edgecolor="black", hatch="xxx", label=label))
            else:
                handles.append(Line2D([], [], color="crimson", marker=">", linewidth=1.6, label=label))
    return handles
