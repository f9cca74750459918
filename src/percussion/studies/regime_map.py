"""The regime map of a sweep (``OUT/regime_map.png``).

* One varied key: a **strip** of the damage fields ``β+`` of the cases (read from each
  case's ``result.vtu``), stacked top to bottom in increasing order of the value (a
  number by its value, an array such as a velocity by its length), like the paper's
  Fig. 2 and Fig. 8; beside each, the value on the left and the number of pieces and the
  regime on the right (a failed case: its message). A 3-D body shows its outer surface
  as ``damage.png`` does (:func:`percussion.output.plots3d.surface_patches`), every case
  seen from the direction of the first one's
  (:func:`~percussion.output.plots3d.view_direction`), named in the title.
* Two varied keys: a **grid**, the first key along x and the second along y, each cell
  coloured by the regime and annotated with the number of pieces (``×`` failed, ``nc``
  not converged).

Other numbers of keys get no map. The values come from the table's rows (which read
them from ``summary.json``), the fields from ``result.vtu``; nothing is recomputed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import PolyCollection
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.tri import Triangulation

from ..output.files import atomic_path
from ..output.plots import DAMAGE_LABEL
from ..output.plots3d import _shown, camera, surface_patches, view_direction
from ..output.vtu import read_vtu
from .table import DONE_STATUSES

__all__ = ["order_key", "key_label", "regime_map", "strip", "strip_figure", "grid", "grid_figure", "grid_cells",
           "REGIME_COLOURS"]

DPI = 150
REGIME_COLOURS = {
    "not fractured": "#4575b4",
    "fractured": "#fdae61",
    "fragmented": "#d73027",
    "failed": "#9e9e9e",
    "missing": "#ffffff",
}


def order_key(value: Any):
    """Sort key of a varied value: a number by itself, an array of numbers by its length
    (then its entries), anything else by its text after the numbers."""
    if isinstance(value, bool):
        return (1, float(value), ())
    if isinstance(value, (int, float)):
        return (0, float(value), ())
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, (int, float)) for v in value):
        return (0, math.hypot(*map(float, value)), tuple(float(v) for v in value))
    return (2, 0.0, (str(value),))


def key_label(key: str) -> str:
    """A varied key as the picture names it: with its unit (``before.velocity (mm/s)``,
    from :data:`percussion.output.units.UNITS`; an obstacle's index as ``[]``), bare when
    it has none or is a pure number."""
    import re

    from ..output.units import unit_of

    unit = unit_of("parameters." + re.sub(r"\[\d+\]", "[]", key))
    if unit is None and key.startswith("obstacles."):  # obstacles.lambda_s: every obstacle's
        unit = unit_of("parameters.obstacles[]." + key.removeprefix("obstacles."))
    return key if unit in (None, "1") else f"{key} ({unit})"


def _label(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_label(v) for v in value) + "]"
    return str(value)


def _done(row: dict) -> bool:
    return row.get("status") in DONE_STATUSES


def _save(fig: Figure, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png", bbox_inches="tight")  # the labels beside the strip stay in
    return path


def strip(path: str | Path, out: str | Path, rows: Sequence[dict], key: str, title: str) -> Path:
    """The strip of damage fields of ``rows`` (cases in ``out``) ordered by ``key``."""
    return _save(strip_figure(out, rows, key, title), Path(path))


def strip_figure(out: str | Path, rows: Sequence[dict], key: str, title: str) -> Figure:
    """The figure of :func:`strip`: one axes per case, the values on the left under the
    key's :func:`key_label`."""
    out = Path(out)
    rows = sorted(rows, key=lambda r: order_key(r.get(key)))
    fields = []
    for r in rows:
        field = None
        if _done(r):
            try:
                mesh, points, _ = read_vtu(out / r["folder"] / "result.vtu")
                field = (mesh, np.asarray(points["beta_plus"], dtype=float))
            except (OSError, ValueError, KeyError) as exc:
                r = {**r, "status": "failed", "message": f"result.vtu cannot be read: {exc}"}
        fields.append((r, field))
    meshes = [f[0] for _, f in fields if f is not None]
    direction = view = None
    if meshes and meshes[0].dim == 3:  # the outer surfaces, all seen from the first one's direction
        direction = view_direction(meshes[0])
        view = camera(direction)
        title += f" (outer surface seen from {_shown(direction)})"
    shapes = [m.nodes if view is None else m.nodes @ view[:2].T for m in meshes]
    lo = np.min([s.min(axis=0) for s in shapes], axis=0) if shapes else np.zeros(2)
    hi = np.max([s.max(axis=0) for s in shapes], axis=0) if shapes else np.ones(2)
    aspect = float((hi[0] - lo[0]) / max(hi[1] - lo[1], 1e-12))
    plot_w, left, right = 7.5, 1.9, 2.6  # inches: the fields, the value labels, the pieces
    row_h = float(np.clip(plot_w / aspect, 0.3, 2.5))
    gap, top, bottom = 0.22, 0.55, 0.75
    n = max(len(rows), 1)
    width, height = left + plot_w + right, top + bottom + n * row_h + (n - 1) * gap
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.suptitle(title, y=1 - 0.12 / height, fontsize=11, va="top")
    mappable = None
    for i, (r, field) in enumerate(fields):
        y0 = bottom + (n - 1 - i) * (row_h + gap)
        ax = fig.add_axes((left / width, y0 / height, plot_w / width, row_h / height))
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal" if aspect < 50 else "auto")
        ax.text(-0.02, 0.5, _label(r.get(key)), transform=ax.transAxes, ha="right", va="center", fontsize=9)
        if field is None:
            ax.set_facecolor(REGIME_COLOURS["failed"])
            msg = str(r.get("message") or r.get("status"))
            ax.text(1.02, 0.5, "failed: " + (msg[:60] + "…" if len(msg) > 60 else msg), transform=ax.transAxes,
                    ha="left", va="center", fontsize=8, wrap=True)
            continue
        mesh, beta = field
        if mesh.dim == 3:
            mappable = ScalarMappable(Normalize(0.0, 1.0), colormaps["RdYlBu"])
            polygons, rgba = surface_patches(mesh, direction, np.clip(beta, 0.0, 1.0), mappable)
            ax.add_collection(PolyCollection(polygons, facecolors=rgba, edgecolors=rgba, linewidths=0.3))
        else:
            c = mesh.cells
            tri = Triangulation(mesh.nodes[:, 0], mesh.nodes[:, 1], np.concatenate([c[:, [0, 1, 2]], c[:, [0, 2, 3]]]))
            mappable = ax.tripcolor(tri, beta, shading="gouraud", cmap="RdYlBu", vmin=0.0, vmax=1.0)
        nc = ("" if r.get("converged") else ", not converged") + (", count uncertain" if r.get("uncertain") else "")
        ax.text(1.02, 0.5, f"{r.get('n_fragments')} piece(s), {r.get('regime')}{nc}", transform=ax.transAxes,
                ha="left", va="center", fontsize=9)
    fig.text(left / width / 2, 1 - 0.4 / height, key_label(key), ha="center", va="top", fontsize=9, style="italic")
    if mappable is not None:
        cax = fig.add_axes(((left + plot_w * 0.25) / width, 0.28 / height, plot_w * 0.5 / width, 0.12 / height))
        fig.colorbar(mappable, cax=cax, orientation="horizontal", label=DAMAGE_LABEL)
    return fig


def grid_cells(rows: Sequence[dict], keys: Sequence[str]) -> tuple[list, list, list[list[str]], list[list[str]]]:
    """``(x values, y values, regime[y][x], text[y][x])`` of the grid: values sorted by
    :func:`order_key`; a regime name, ``failed`` or ``missing``; the number of pieces
    (``×`` failed, ``nc`` added when not converged)."""
    kx, ky = keys
    xs, ys = [], []
    for r in rows:
        for v, seen in ((r.get(kx), xs), (r.get(ky), ys)):
            if v not in seen:
                seen.append(v)
    xs.sort(key=order_key)
    ys.sort(key=order_key)
    regime = [["missing"] * len(xs) for _ in ys]
    text = [[""] * len(xs) for _ in ys]
    for r in rows:
        i, j = ys.index(r.get(ky)), xs.index(r.get(kx))
        if _done(r):
            regime[i][j] = r.get("regime") or "missing"
            text[i][j] = f"{r.get('n_fragments')}" + ("" if r.get("converged") else " nc")
        else:
            regime[i][j], text[i][j] = "failed", "×"
    return xs, ys, regime, text


def grid(path: str | Path, rows: Sequence[dict], keys: Sequence[str], title: str) -> Path:
    """The grid of regimes over two varied keys."""
    return _save(grid_figure(rows, keys, title), Path(path))


def grid_figure(rows: Sequence[dict], keys: Sequence[str], title: str) -> Figure:
    """The figure of :func:`grid`, its axes named by the keys' :func:`key_label`."""
    xs, ys, regime, text = grid_cells(rows, keys)
    names = list(REGIME_COLOURS)
    codes = np.array([[names.index(g) for g in line] for line in regime], dtype=float)
    width = float(np.clip(2.5 + 1.0 * len(xs), 5.0, 16.0))
    height = float(np.clip(2.0 + 0.6 * len(ys), 3.5, 12.0))
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    cmap = ListedColormap([REGIME_COLOURS[k] for k in names])
    ax.pcolormesh(np.arange(len(xs) + 1) - 0.5, np.arange(len(ys) + 1) - 0.5, codes, cmap=cmap, vmin=-0.5,
                  vmax=len(names) - 0.5, edgecolors="k", linewidth=0.5)
    for i in range(len(ys)):
        for j in range(len(xs)):
            ax.text(j, i, text[i][j], ha="center", va="center", fontsize=10)
    ax.set_xticks(range(len(xs)), [_label(v) for v in xs], rotation=30 if len(xs) > 4 else 0)
    ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
    ax.set_xlabel(key_label(keys[0]))
    ax.set_ylabel(key_label(keys[1]))
    ax.set_title(title + "\n(number: pieces; × failed; nc not converged)", fontsize=10)
    present = {g for line in regime for g in line}
    ax.legend(handles=[Patch(facecolor=REGIME_COLOURS[k], edgecolor="k", label=k) for k in names if k in present],
              loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return fig


def regime_map(path: str | Path, out: str | Path, rows: Sequence[dict], keys: Sequence[str], scenario: str) -> Path | None:
    """The strip (one key) or the grid (two keys) of ``rows``; None for other numbers of keys
    or no rows."""
    if not rows:
        return None
    if len(keys) == 1:
        return strip(path, out, rows, keys[0], f"{scenario}: damage β+ after the collision, by {keys[0]}")
    if len(keys) == 2:
        return grid(path, rows, keys, f"{scenario}: regime by {keys[0]} and {keys[1]}")
    return None
