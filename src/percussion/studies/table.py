"""The table of a sweep: one row per case folder, read back from its files.

A case folder ``OUT/<case>/`` holds the outputs of ``percussion run`` and ``case.json``
(written by :mod:`.sweep` last, before the folder is moved into place): the case's
varied values, its ``--set`` overrides, its resolved parameters, the run's exit code,
status and message, its wall time and the Dask worker that ran it. Every number of a
row comes from the case's ``summary.json`` as written by the run (nothing is
recomputed); the only derived columns are ``kinetic_energy_ratio`` (after / before) and,
per obstacle ``i``, ``obstacle<i>_normal_velocity``: the area-weighted (3-D: volume-weighted) mean of the
``normal_velocity`` (mm/s, > 0 away from the obstacle) of the pieces that touch obstacle
``i`` (a piece that deforms has none and is left out of the mean) and
``obstacle<i>_motion``: the ``motion`` of those pieces (``rebounds``, ``stops on the
obstacle``, ... joined by ``/``; ``deforms`` included), i.e. whether the material over
each support stopped or rebounded.

``sweep.csv`` (values as TOML text) and ``sweep.json`` (values as JSON, the columns and
their units) are written atomically.
"""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path
from typing import Any, Sequence

from ..output.files import atomic_write_text

__all__ = ["CASE_FILE", "read_case", "case_row", "rows_of", "write_table", "lookup", "DONE_STATUSES", "COLUMNS"]

CASE_FILE = "case.json"
DONE_STATUSES = ("converged", "not converged")  # the run wrote its outputs

COLUMNS = {  # column: unit (after the varied keys)
    "case": "",
    "status": "",
    "exit_code": "",
    "message": "",
    "converged": "",
    "objective": "N*mm (per mm of depth in 2-D)",
    "kkt_residual": "1",
    "n_fragments": "1",
    "regime": "",
    "uncertain": "",
    "kinetic_energy_before": "N*mm (per mm of depth in 2-D)",
    "kinetic_energy_after": "N*mm (per mm of depth in 2-D)",
    "kinetic_energy_ratio": "1",
    "damaged_area_fraction": "1 (2-D)",
    "damaged_volume_fraction": "1 (3-D)",
    "wall_time_s": "s",
    "solve_time_s": "s",
    "start": "",
    "worker": "",
    "folder": "",
}


def read_case(folder: str | Path) -> dict | None:
    """``case.json`` of a case folder, or None when there is none (not a case, or not
    finished) or it cannot be read."""
    path = Path(folder) / CASE_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and "name" in data else None


_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?")


def lookup(parameters: dict, key: str) -> Any:
    """The value of the key path ``key`` (``material.rho``, ``obstacles[1].gap``,
    ``solver.interior_point.tolerance``) in a resolved scenario; ``obstacles.gap`` (every
    obstacle) gives the common value, or the list when they differ; None when absent."""
    values = [parameters]
    for part in key.split("."):
        m = _PART.fullmatch(part.strip())
        if m is None:
            return None
        nxt = []
        for v in values:
            if not isinstance(v, dict) or m[1] not in v:
                return None
            v = v[m[1]]
            if m[2] is not None:
                if not isinstance(v, list) or int(m[2]) >= len(v):
                    return None
                nxt.append(v[int(m[2])])
            elif isinstance(v, list) and v and all(isinstance(t, dict) for t in v):
                nxt.extend(v)
            else:
                nxt.append(v)
        values = nxt
    if not values:
        return None
    return values[0] if all(v == values[0] for v in values) else values


def _obstacle_columns(summary: dict) -> dict[str, Any]:
    n = len(summary.get("parameters", {}).get("obstacles", []))
    out: dict[str, Any] = {}
    for i in range(n):
        pieces = [f for f in summary.get("fragments", []) if i in (f.get("touches_obstacles") or [])]
        rigid = [f for f in pieces if f.get("normal_velocity") is not None]
        measure = [f["area"] if "area" in f else f["volume"] for f in rigid]
        total = sum(measure)
        out[f"obstacle{i}_normal_velocity"] = (
            sum(a * f["normal_velocity"] for a, f in zip(measure, rigid)) / total if rigid and total > 0 else None
        )
        motions = list(dict.fromkeys(f.get("motion") for f in pieces if f.get("motion")))
        out[f"obstacle{i}_motion"] = "/".join(motions) if motions else None
    return out


def case_row(folder: str | Path, keys: Sequence[str]) -> dict | None:
    """The row of one case folder (None when it holds no ``case.json``): ``keys``' values
    (the case's own varied values, else looked up in its parameters), then
    :data:`COLUMNS` and the obstacle columns, every number from ``summary.json``."""
    folder = Path(folder)
    case = read_case(folder)
    if case is None:
        return None
    values = case.get("values", {})
    row: dict[str, Any] = {k: values[k] if k in values else lookup(case.get("parameters", {}), k) for k in keys}
    row.update(
        case=case["name"],
        status=case.get("status"),
        exit_code=case.get("exit_code"),
        message=case.get("message", ""),
        wall_time_s=case.get("wall_time_s"),
        worker=case.get("worker"),
        folder=folder.name,
    )
    summary = None
    if case.get("status") in DONE_STATUSES:
        try:
            summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            row.update(status="failed", message=f"summary.json cannot be read: {exc}")
    if summary is not None:
        before, after = summary["kinetic_energy_before"], summary["kinetic_energy_after"]
        row.update(
            converged=summary["converged"],
            objective=summary["objective"],
            kkt_residual=summary["kkt_residual"],
            n_fragments=summary["n_fragments"],
            regime=summary["regime"]["regime"],
            uncertain=bool(summary.get("ambiguity")),
            kinetic_energy_before=before,
            kinetic_energy_after=after,
            kinetic_energy_ratio=after / before if before else None,
            damaged_area_fraction=summary.get("damaged_area_fraction"),
            damaged_volume_fraction=summary.get("damaged_volume_fraction"),
            solve_time_s=summary["wall_time_s"],
            start=summary.get("start"),
        )
        row.update(_obstacle_columns(summary))
    else:
        row["converged"] = False
    return {**{k: row[k] for k in keys}, **{c: row.get(c) for c in COLUMNS}, **{
        k: v for k, v in row.items() if k.startswith("obstacle")}}


def rows_of(out: str | Path, names: Sequence[str], keys: Sequence[str]) -> list[dict]:
    """The rows of the case folders ``names`` (in that order) and then of every other case
    folder of ``out`` (earlier sweeps into the same folder, by name): each case once."""
    out = Path(out)
    others = sorted(
        p.name for p in out.iterdir() if p.is_dir() and not p.name.startswith(".") and p.name not in names
    ) if out.is_dir() else []
    rows = []
    for name in [*names, *others]:
        row = case_row(out / name, keys)
        if row is not None:
            rows.append(row)
    return rows


def _columns(rows: list[dict], keys: Sequence[str]) -> list[str]:
    cols = list(keys) + list(COLUMNS)
    extra = sorted({k for r in rows for k in r if k not in cols}, key=lambda k: (int(re.sub(r"\D.*", "", k[8:]) or 0), k))
    return cols + extra


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, dict)):
        from .cases import toml_value

        return toml_value(value)
    return repr(value) if isinstance(value, float) else str(value)


def write_table(out: str | Path, rows: list[dict], keys: Sequence[str], sweep: dict) -> tuple[Path, Path]:
    """``sweep.csv`` and ``sweep.json`` in ``out``; ``sweep`` (the scenario, ``--set``,
    ``--vary``) goes into ``sweep.json`` beside the rows. Returns both paths."""
    out = Path(out)
    cols = _columns(rows, keys)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    for r in rows:
        writer.writerow([_csv_value(r.get(c)) for c in cols])
    units = {c: COLUMNS.get(c, "") for c in cols if c not in keys}
    units.update({c: "mm/s" for c in cols if c.endswith("_normal_velocity")})
    data = {**sweep, "columns": cols, "units": units, "cases": [{c: r.get(c) for c in cols} for r in rows]}
    csv_path = atomic_write_text(out / "sweep.csv", buf.getvalue())
    json_path = atomic_write_text(out / "sweep.json", json.dumps(data, indent=2) + "\n")
    return csv_path, json_path
