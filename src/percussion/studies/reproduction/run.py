"""``percussion reproduce``: run the paper's studies through the sweep machinery and write
the report (``report.md`` with its pictures, ``report.html``, ``claims.json``,
``claims.csv``, ``run.json``).

The cases run as sweeps (:func:`percussion.studies.sweep`) into ``OUT/runs/``:
``heavy-printed``, ``heavy-calibrated``, ``light-printed``, ``light-calibrated`` (the bars
over the plan's speeds), ``objectivity/`` (:mod:`percussion.studies.objectivity`),
``ring`` and ``slab`` — all on one local Dask cluster kept for the whole command. Every
sweep keeps its finished cases, so the same command into the same folder reuses them and
runs only what is missing (an interrupted run continues).
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import time
from pathlib import Path
from typing import Callable, Sequence

from ...output.files import atomic_write_text
from ..cluster import NEEDS_DISTRIBUTED, default_workers, scheduler_address
from ..folders import claimed_folder
from ..objectivity import run as run_objectivity
from ..sweep import SweepError, sweep
from ..table import DONE_STATUSES
from .document import to_html, to_markdown
from .report import build
from .results import FULL, QUICK, SCENARIOS, Case, Plan, Results

__all__ = ["reproduce", "ReproduceError", "Reproduction", "LOCK_FILE"]

LOCK_FILE = ".reproduce.lock"


class ReproduceError(ValueError):
    """A reproduction that cannot start: a bad output folder, a bad option, no
    ``distributed``, the folder in use."""


class Reproduction:
    """What :func:`reproduce` returns: the folder, the files written, the results, the
    claims table and the sweeps' exit code (0 all converged, 3 some not, 4 some failed)."""

    def __init__(self, out: Path, files: dict, results: Results, claims: list[dict], exit_code: int):
        self.out, self.files, self.results, self.claims, self.exit_code = out, files, results, claims, exit_code


def _machine() -> str:
    mem = ""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            kib = int(next(line for line in f if line.startswith("MemTotal")).split()[1])
        mem = f", {kib / 2**20:.0f} GiB"
    except (OSError, StopIteration, ValueError):
        pass
    return f"{os.cpu_count()} cores {platform.machine()}{mem}, Python {platform.python_version()}"


def _cases(table) -> dict[float, Case]:
    """``{U- in m/s or mesh.size: Case}`` of a sweep's own cases."""
    out = {}
    for row in table.rows:
        if row["folder"] not in table.cases:
            continue
        folder = table.out / row["folder"]
        summary = None
        if row["status"] in DONE_STATUSES:
            summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        case = Case(summary, folder, row["status"], row.get("message") or "", row.get("wall_time_s"))
        record = json.loads((folder / "case.json").read_text(encoding="utf-8")) if (folder / "case.json").is_file() else {}
        values = record.get("values") or {}
        if "before.velocity" in values:
            key = -float(values["before.velocity"][1]) / 1000.0
        else:
            key = values.get("mesh.size")
        out[key] = case
    return out


def _wall(tables) -> tuple[float, int, int]:
    times = [r.get("wall_time_s") or 0.0 for t in tables for r in t.rows if r["folder"] in t.cases]
    return float(sum(float(x) for x in times)), sum(len(t.ran) for t in tables), sum(len(t.kept) for t in tables)


def _claims_csv(table: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["key", "subject", "paper", "rule", "printed_term", "printed_verdict", "printed_observed",
                "calibrated_term", "calibrated_verdict", "calibrated_observed"])
    for e in table:
        w.writerow([e["key"], e["subject"], e["paper"], e["rule"],
                    *(x for p in ("printed", "calibrated") for x in (
                        "" if e[p]["term"] is None else f"{e[p]['term']:.3f}", e[p]["verdict"], e[p]["observed"]))])
    return buf.getvalue()


def write_report(results: Results, out: Path) -> dict:
    """Build the document and write every file of the report into ``out``; returns
    ``{name: path}``."""
    doc, table = build(results, out)
    files = {"report.md": out / "report.md", "report.html": out / "report.html", "claims.json": out / "claims.json",
             "claims.csv": out / "claims.csv"}
    atomic_write_text(files["report.md"], to_markdown(doc, out))
    atomic_write_text(files["report.html"], to_html(doc))
    atomic_write_text(files["claims.json"], json.dumps({"claims": table}, indent=1, ensure_ascii=False) + "\n")
    atomic_write_text(files["claims.csv"], _claims_csv(table))
    return files | {"figures": [f.path for f in doc.figures], "claims": table}


def reproduce(quick: bool = False, out: str | Path | None = None, workers: int | None = None,
              plan: Plan | None = None, progress: str | None = None,
              say: Callable[[str], None] | None = None, command: str | None = None) -> Reproduction:
    """Run the paper's studies (:data:`~.results.FULL`, or :data:`~.results.QUICK` with
    ``quick``, or any ``plan``) into ``out`` (default ``results/reproduction/``) and write
    the report there. ``workers``: the local Dask cluster's processes (default one per two
    cores); ``progress``: the sweeps' progress (``"live"``, ``"log"``, None); ``say``: the
    notes. Raises :class:`ReproduceError` when it cannot start."""
    say = say or (lambda text: None)
    plan = plan or (QUICK if quick else FULL)
    if workers is not None and workers < 1:
        raise ReproduceError(f"--workers {workers}: give at least 1")
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ReproduceError(NEEDS_DISTRIBUTED.replace("sweep", "reproduce")) from None
    out = Path(out) if out is not None else Path("results") / "reproduction"
    command = command or ("percussion reproduce" + (" --quick" if quick else "") + f" --out {out}"
                          + (f" --workers {workers}" if workers else ""))
    workers = workers or default_workers()
    t0, started = time.perf_counter(), time.strftime("%Y-%m-%d %H:%M")
    sets = list(plan.sets)
    results = Results(plan)
    tables = []
    refused = lambda holder: ReproduceError(  # noqa: E731
        f"{out}/ is being written by another reproduce ({holder}); wait for it to end, or use another --out")
    with claimed_folder(out, LOCK_FILE, refused, ReproduceError) as out:
        runs = out / "runs"
        say(f"reproduce ({plan.name}) into {out}/: {plan.describe()}")
        try:
            with scheduler_address(workers, None) as address:
                common = dict(workers=workers, scheduler=address, progress=progress, say=say)
                for bar in ("heavy", "light"):
                    for p in ("printed", "calibrated"):
                        vs = plan.velocities(bar)
                        if not vs:
                            continue
                        t = sweep(SCENARIOS[(bar, p)], {"before.velocity": [[0.0, -1000.0 * v] for v in vs]},
                                  [f"mesh.size={plan.bar_size!r}", *sets], out=runs / f"{bar}-{p}", **common)
                        tables.append(t)
                        for v, case in _cases(t).items():
                            results.bars[(p, bar, v)] = case
                if plan.objectivity_sizes or plan.objectivity_ring_sizes:
                    results.objectivity, ts = run_objectivity(runs / "objectivity", plan.objectivity_sizes,
                                                              plan.objectivity_ring_sizes, sets, **common)
                    tables += ts
                for name, scenario, size in (("ring", "annular-disk", plan.ring_size),
                                             ("slab", "slab-impact", plan.slab_size)):
                    if not getattr(plan, name):
                        continue
                    t = _single(scenario, size, sets, runs / name, common)
                    tables.append(t)
                    setattr(results, name, next(iter(_cases(t).values()), None))
        except SweepError as exc:
            raise ReproduceError(str(exc)) from None
        case_time, ran, kept = _wall(tables)
        this = {"command": command, "date": started, "wall_s": time.perf_counter() - t0, "ran": ran, "kept": kept,
                "workers": workers, "load_average": list(os.getloadavg())}
        results.timing = {**this, "case_time_s": case_time, "machine": _machine(), "plan": plan.name,
                          "runs": _earlier_runs(out / "run.json", plan.name) + [this]}
        files = write_report(results, out)
        atomic_write_text(out / "run.json", json.dumps(results.timing, indent=1) + "\n")
    code = max((t.exit_code for t in tables), default=0)
    return Reproduction(out, files, results, files["claims"], code)


def _earlier_runs(path: Path, plan: str) -> list[dict]:
    """The commands that computed this folder's cases before (``run.json``'s ``runs``, same plan)."""
    try:
        earlier = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    if earlier.get("plan") not in (plan, None):
        return []
    if "runs" in earlier:
        return list(earlier["runs"])
    keys = ("command", "date", "wall_s", "ran", "kept", "workers", "load_average")  # a run.json of one command
    return [{k: earlier[k] for k in keys if k in earlier}] if "wall_s" in earlier else []


def _single(scenario: str, size: float | None, sets: Sequence[str], out: Path, common: dict):
    """One case of ``scenario`` as a one-case sweep (varying ``mesh.size`` over one value,
    the scenario's own when ``size`` is None)."""
    from ...api import load

    if size is None:
        size = load(scenario).mesh.size
    return sweep(scenario, {"mesh.size": [float(size)]}, list(sets), out=out, **common)
