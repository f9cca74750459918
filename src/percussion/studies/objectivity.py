"""Mesh objectivity (the paper's Fig. 13): the heavy bar at 5 m/s on several element sizes,
with the printed (``falling-bar``) and the calibrated (``falling-bar-calibrated``)
parameters, and the ring (``annular-disk``) at several element sizes.

:func:`run` computes it as sweeps (:func:`percussion.studies.sweep`, varying
``mesh.size``) into ``OUT/printed``, ``OUT/calibrated`` and ``OUT/ring`` — resumable like
every sweep — and :func:`analyse` reads the finished cases back: for each mesh ``J``, the
pieces (mesh-scale debris counted apart), the kinetic energy after / before, the damaged
area fraction, the case's wall time, and for the bars the damage field β+ sampled on one
common grid (:data:`GRID`, 400 × 20 points over the bar, by
:func:`percussion.transfer.interpolate`) with its mean absolute difference to the finest
mesh's. The gradient term ``k |∇β|²`` sets the lengths ``sqrt(k/w)`` and ``sqrt(k/c)``:
each row carries them, to compare with h̄. :func:`picture` draws the sampled maps.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..output.files import atomic_path
from ..output.vtu import read_vtu
from ..transfer import interpolate
from .sweep import sweep
from .table import DONE_STATUSES

__all__ = ["BARS", "VELOCITY", "GRID", "GRID_SHAPE", "Objectivity", "run", "analyse", "picture", "lengths"]

BARS = {"printed": "falling-bar", "calibrated": "falling-bar-calibrated"}
VELOCITY = 5.0  # m/s, the paper's Fig. 13
GRID_SHAPE = (20, 400)  # rows (y), columns (x)
GRID = np.stack(np.meshgrid(np.linspace(5.0, 3995.0, GRID_SHAPE[1]), np.linspace(5.0, 195.0, GRID_SHAPE[0])),
                axis=-1).reshape(-1, 2)


@dataclass
class Objectivity:
    """The study's ``rows`` (one dict per case: ``study`` bar/ring, ``parameters``
    printed/calibrated, ``size`` the mesh.size asked, ``h`` the mesh's, the numbers
    above; a failed case: ``status`` and ``message`` only) and the bars' sampled β+ maps
    ``{(parameters, h): (20, 400) array}``."""

    rows: list[dict] = field(default_factory=list)
    maps: dict = field(default_factory=dict)


def lengths(material: dict) -> tuple[float | None, float | None]:
    """``(sqrt(k/w), sqrt(k/c))`` in mm (None where ``w`` or ``c`` is 0)."""
    k, w, c = float(material["k"]), float(material["w"]), float(material["c"])
    return (math.sqrt(k / w) if w > 0 else None, math.sqrt(k / c) if c > 0 else None)


def run(out: str | Path, bar_sizes: Sequence[float] = (20.0, 10.0), ring_sizes: Sequence[float] = (20.0, 10.0),
        sets: Sequence[str] = (), workers: int | None = None, scheduler: str | None = None,
        progress: str | None = None, say: Callable[[str], None] | None = None) -> tuple[Objectivity, list]:
    """Run the study into ``out`` and return ``(analyse(...), the sweeps' tables)``."""
    out = Path(out)
    tables, folders = [], []
    velocity = f"before.velocity=[0.0, {-1000.0 * VELOCITY!r}]"
    for label, scenario in BARS.items():
        if bar_sizes:
            t = sweep(scenario, {"mesh.size": [float(s) for s in bar_sizes]}, [velocity, *sets], out=out / label,
                      workers=workers, scheduler=scheduler, progress=progress, say=say)
            tables.append(t)
            folders.append(("bar", label, t))
    if ring_sizes:
        t = sweep("annular-disk", {"mesh.size": [float(s) for s in ring_sizes]}, list(sets), out=out / "ring",
                  workers=workers, scheduler=scheduler, progress=progress, say=say)
        tables.append(t)
        folders.append(("ring", "printed", t))
    return analyse([(study, label, t.out / r["folder"]) for study, label, t in folders for r in t.rows
                    if r["folder"] in t.cases]), tables


def _case(folder: Path) -> tuple[dict | None, dict | None]:
    case = json.loads((folder / "case.json").read_text(encoding="utf-8")) if (folder / "case.json").is_file() else {}
    if case.get("status") not in DONE_STATUSES:
        return None, case
    return json.loads((folder / "summary.json").read_text(encoding="utf-8")), case


def analyse(cases: Sequence[tuple[str, str, Path]]) -> Objectivity:
    """The study from finished case folders ``[(study 'bar' or 'ring', parameters label,
    folder)]`` (``summary.json``, ``case.json``, ``result.vtu`` of each)."""
    study = Objectivity()
    for kind, label, folder in cases:
        folder = Path(folder)
        s, case = _case(folder)
        size = (case.get("values") or {}).get("mesh.size")
        if s is None:
            study.rows.append({"study": kind, "parameters": label, "size": size, "folder": str(folder),
                               "status": case.get("status", "missing"), "message": case.get("message", "")})
            continue
        p = s["parameters"]
        lw, lc = lengths(p["material"])
        row = {
            "study": kind, "parameters": label, "size": size, "folder": str(folder), "status": case["status"],
            "h": s["mesh"]["h"], "n_elements": s["mesh"]["n_elements"], "objective": s["objective"],
            "n_fragments": s["n_fragments"], "n_debris": s["n_debris"],
            "pieces_without_debris": s["n_fragments"] - s["n_debris"],
            "kinetic_energy_ratio": s["kinetic_energy_after"] / s["kinetic_energy_before"],
            "damaged_area_fraction": s["damaged_area_fraction"], "regime": s["regime"]["regime"],
            "converged": s["converged"], "kkt_residual": s["kkt_residual"], "start": s["start"],
            "ambiguity": s["ambiguity"], "wall_time_s": case.get("wall_time_s"),
            "length_k_over_w": lw, "length_k_over_c": lc,
        }
        study.rows.append(row)
        if kind == "bar":
            mesh, points, _ = read_vtu(folder / "result.vtu")
            study.maps[(label, row["h"])] = interpolate(mesh, np.asarray(points["beta_plus"], float), GRID).reshape(GRID_SHAPE)
    for label in {r["parameters"] for r in study.rows if r["study"] == "bar"}:
        hs = [h for (lab, h) in study.maps if lab == label]
        if not hs:
            continue
        finest = study.maps[(label, min(hs))]
        for row in study.rows:
            if row["study"] == "bar" and row["parameters"] == label and (label, row.get("h")) in study.maps:
                row["mean_abs_damage_difference_to_finest"] = float(np.mean(np.abs(study.maps[(label, row["h"])] - finest)))
    return study


def picture(study: Objectivity, path: str | Path, dpi: int = 100) -> Path | None:
    """The bars' sampled damage maps, one row per (parameters, h̄); None without maps."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not study.maps:
        return None
    keys = sorted(study.maps, key=lambda k: (k[0] != "printed", -k[1]))
    fig = Figure(figsize=(9.0, 0.75 * len(keys) + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(keys), 1, squeeze=False)[:, 0]
    for ax, key in zip(axes, keys):
        shown = ax.imshow(study.maps[key], origin="lower", extent=(0, 4000, 0, 200), cmap="RdYlBu", vmin=0, vmax=1,
                          aspect="auto")
        ax.set_yticks([])
        ax.set_ylabel(f"{key[0]}\nh̄ = {key[1]:g} mm", rotation=0, ha="right", va="center", fontsize=8)
    axes[-1].set_xlabel("x (mm)")
    fig.colorbar(shown, ax=list(axes), label="β+", shrink=0.8)
    fig.suptitle(f"Heavy bar at {VELOCITY:g} m/s: β+ sampled on one {GRID_SHAPE[1]} × {GRID_SHAPE[0]} grid, by mesh",
                 fontsize=10)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return path
