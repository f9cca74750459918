"""The report's pictures: the stacked damage strips of the bars (the paper's Fig. 2 and
Fig. 8, printed and calibrated parameters side by side) and small copies of the cases'
own pictures.

:func:`damage_columns` reads each case's ``result.vtu`` (β+ on its mesh) and draws one
row per speed, one column per parameter set, the pieces and the regime above each strip.
:func:`small_copy` copies a PNG of a case into the report's folder, scaled down to a
width (Pillow, which matplotlib already needs) and reduced to a palette when still large.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ...output.files import atomic_path
from ...output.plots import DAMAGE_LABEL
from ...output.vtu import read_vtu
from .results import Case

__all__ = ["damage_columns", "small_copy", "MAX_WIDTH", "MAX_BYTES"]

MAX_WIDTH = 800      # pixels of a copied picture
MAX_BYTES = 150_000  # a copy larger than this is reduced to 256 colours


def _field(case: Case | None):
    if case is None or case.summary is None or case.folder is None:
        return None
    try:
        mesh, points, _ = read_vtu(Path(case.folder) / "result.vtu")
    except (OSError, ValueError, KeyError):
        return None
    return mesh, np.asarray(points["beta_plus"], dtype=float)


def _label(case: Case | None) -> str:
    if case is None:
        return "not run"
    s = case.summary
    if s is None:
        return f"failed: {case.message[:50]}"
    debris = f" (+{s['n_debris']} debris)" if s.get("n_debris") else ""
    return f"{s['n_fragments'] - (s.get('n_debris') or 0)} piece(s){debris}, {s['regime']['regime']}" + \
        ("" if s.get("converged") else ", not converged")


def damage_columns(path: str | Path, title: str, velocities: Sequence[float], columns: dict[str, dict],
                   dpi: int = 100) -> Path:
    """Rows: ``velocities`` (m/s); columns: ``{label: {U-: Case}}``. Returns ``path``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.tri import Triangulation

    n, m = len(velocities), len(columns)
    col_w, left, gap_x, row_h, gap_y, top, bottom = 5.2, 0.8, 0.25, 0.26, 0.34, 0.75, 0.95
    width = left + m * col_w + (m - 1) * gap_x + 0.15
    height = top + bottom + n * row_h + n * gap_y
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    fig.suptitle(title, y=1 - 0.1 / height, va="top", fontsize=10)
    mappable = None
    for j, (label, cases) in enumerate(columns.items()):
        x0 = left + j * (col_w + gap_x)
        fig.text((x0 + col_w / 2) / width, 1 - 0.45 / height, label, ha="center", va="top", fontsize=9, weight="bold")
        for i, v in enumerate(velocities):
            y0 = bottom + (n - 1 - i) * (row_h + gap_y)
            ax = fig.add_axes((x0 / width, y0 / height, col_w / width, row_h / height))
            ax.set_xticks([])
            ax.set_yticks([])
            case = next((c for u, c in cases.items() if abs(u - v) <= 1e-9 * max(1.0, v)), None)
            ax.set_title(_label(case), fontsize=7, pad=2, loc="left")
            if j == 0:
                ax.text(-0.02, 0.5, f"{v:g} m/s", transform=ax.transAxes, ha="right", va="center", fontsize=8)
            field = _field(case)
            if field is None:
                ax.set_facecolor("#dddddd")
                continue
            mesh, beta = field
            c = mesh.cells
            tri = Triangulation(mesh.nodes[:, 0], mesh.nodes[:, 1], np.concatenate([c[:, [0, 1, 2]], c[:, [0, 2, 3]]]))
            mappable = ax.tripcolor(tri, beta, shading="gouraud", cmap="RdYlBu", vmin=0.0, vmax=1.0)
            lo, hi = mesh.nodes.min(axis=0), mesh.nodes.max(axis=0)
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
    if mappable is not None:
        cax = fig.add_axes(((width / 2 - 2.0) / width, 0.5 / height, 4.0 / width, 0.1 / height))
        fig.colorbar(mappable, cax=cax, orientation="horizontal", label=DAMAGE_LABEL)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return path


def small_copy(source: str | Path, target: str | Path, max_width: int = MAX_WIDTH) -> Path | None:
    """``source`` scaled down to ``max_width`` pixels into ``target``; None when missing."""
    from PIL import Image

    source, target = Path(source), Path(target)
    if not source.is_file():
        return None
    with Image.open(source) as im:
        im = im.convert("RGB")
        if im.width > max_width:
            im = im.resize((max_width, round(im.height * max_width / im.width)), Image.LANCZOS)
        with atomic_path(target) as tmp:
            im.save(tmp, format="PNG", optimize=True)
        if target.stat().st_size > MAX_BYTES:
            with atomic_path(target) as tmp:
                im.quantize(256).save(tmp, format="PNG", optimize=True)
    return target
