"""``percussion sweep``: many collisions on Dask (``dask.distributed``), resumable, one table.

:func:`sweep` checks every value and every case (:mod:`.cases`) before anything runs,
takes the output folder's lock, sorts the cases into those done before (kept, not run
again), those to run and those whose earlier attempt failed (run again), and runs the
ones left as Dask tasks (:func:`~.runner.run_case`: ``percussion run`` in a child
process, see :mod:`.runner` for why) on a ``LocalCluster`` of ``workers`` single-thread
worker processes, or on the cluster of an existing scheduler (``scheduler``). After
every finished case it rewrites ``sweep.csv`` and ``sweep.json`` (:mod:`.table`), at the
end it draws ``regime_map.png`` (:mod:`.regime_map`).

Never losing work:

* **completion**: a case folder ``OUT/<case>/`` appears only complete: the attempt runs
  in ``OUT/.partial/<case>/``, ``case.json`` (exit code, status, message) is written
  there last and the folder renamed into place in one step. A case is done when its
  folder's ``case.json`` says ``converged`` or ``not converged`` (the run wrote all its
  outputs); a failed one is run again by the next sweep;
* **interruption**: a killed sweep leaves its finished cases and, under ``.partial/``,
  the checkpoints of the running ones; the same command continues those from their
  checkpoint (``--restart``) and runs the missing cases only. The table is built from the
  case folders, so each case is in it once;
* **identity**: a case is its resolved scenario (``parameters``). A planned case whose
  folder holds other parameters (the scenario or ``--set`` changed) is refused before
  anything runs; one whose parameters are those of a finished case of another name (an
  earlier sweep that varied other keys) is not run again. New values into an existing
  folder add cases; the earlier ones stay in the table;
* **one writer**: ``OUT/.sweep.lock`` is held with ``flock`` for the whole sweep; a second
  sweep into the same folder is refused at once. The kernel drops the lock when the
  process dies however it dies, so a killed sweep leaves no stale lock (a lock file
  created with ``O_EXCL`` would stay and block the rerun). ``flock`` needs a file system
  that supports it between the machines that run sweeps into one folder (local disks,
  NFSv4 do).
"""

from __future__ import annotations

import dataclasses
import json
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

from ..api import load
from ..exit_codes import ExitCode
from .cases import Case, parse_vary, plan_cases, scenario_source
from .cluster import NEEDS_DISTRIBUTED, ClusterError, check_scheduler, client, default_workers
from .display import SweepDisplay
from .folders import claimed_folder
from .runner import PARTIAL, record_failure, run_case
from .table import DONE_STATUSES, case_row, read_case, rows_of, write_table

__all__ = ["sweep", "SweepError", "SweepTable", "NEEDS_DISTRIBUTED", "LOCK_FILE"]

LOCK_FILE = ".sweep.lock"


class SweepError(ValueError):
    """A sweep that cannot start: no ``distributed``, the folder busy or holding other
    cases under the same names, no scheduler at the address."""


@dataclass
class SweepTable:
    """What :func:`sweep` returns: the table's ``rows`` (dicts, ``columns`` order; earlier
    cases of the folder included), the folder, and this sweep's cases by what happened
    (``ran``: run now; ``kept``: done before; ``failed``, ``not_converged``: of all this
    sweep's cases), the map's path."""

    rows: list[dict]
    columns: list[str]
    out: Path
    cases: list[str]
    ran: list[str] = field(default_factory=list)
    kept: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    not_converged: list[str] = field(default_factory=list)
    picture: Path | None = None

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self):
        return iter(self.rows)

    def __getitem__(self, i):
        return self.rows[i]

    @property
    def exit_code(self) -> ExitCode:
        """``OK`` every case converged, ``NOT_CONVERGED`` some did not (results written),
        ``SOLVER`` some failed."""
        return ExitCode.SOLVER if self.failed else ExitCode.NOT_CONVERGED if self.not_converged else ExitCode.OK


def _lock(out: Path):
    return claimed_folder(
        out, LOCK_FILE,
        refused=lambda holder: SweepError(
            f"{out}/ is being written by another sweep ({holder}); wait for it to end, or sweep into another --out"),
        error=SweepError)


def _identity(parameters) -> str:
    return json.dumps(parameters, sort_keys=True)


def _sort_out(cases: list[Case], out: Path):
    """``(names, todo, kept, retry, earlier)``: the table order of this sweep's cases (a
    case done before under another name by that name), the cases to run, those done,
    those failed before, and the other case folders of ``out``."""
    from ..output.report import differing_keys

    existing = {}
    if out.is_dir():
        for p in sorted(out.iterdir()):
            if p.is_dir() and not p.name.startswith("."):
                record = read_case(p)
                if record is not None:
                    existing[p.name] = record
    done_as = {_identity(r.get("parameters")): n for n, r in existing.items() if r.get("status") in DONE_STATUSES}
    names, todo, kept, retry = [], [], [], []
    for c in cases:
        record = existing.get(c.name)
        ident = _identity(c.parameters)
        if record is not None and _identity(record.get("parameters")) != ident:
            keys = differing_keys(record.get("parameters") or {}, c.parameters)
            shown = ", ".join(keys[:6]) + (f" and {len(keys) - 6} more" if len(keys) > 6 else "")
            raise SweepError(
                f"{out}/{c.name}/ holds that case with other parameters (its case.json differs in {shown}: the "
                "scenario or --set changed since); sweep into another --out, or remove that folder"
            )
        if record is not None and record.get("status") in DONE_STATUSES:
            kept.append(c.name)
        elif record is None and ident in done_as:
            kept.append(done_as[ident])
            names.append(done_as[ident])
            continue
        else:
            todo.append(c)
            if record is not None:
                retry.append(c.name)
        names.append(c.name)
    earlier = [n for n in existing if n not in names]
    return names, todo, kept, retry, earlier


def _keys(vary_keys: list[str], out: Path, names: Iterable[str]) -> list[str]:
    """This sweep's varied keys, then those earlier sweeps into ``out`` varied."""
    keys = list(vary_keys)
    for n in names:
        record = read_case(out / n) or {}
        keys += [k for k in record.get("values", {}) if k not in keys]
    return keys


def _running(client, keys: set[str], slots: int) -> int:
    try:
        processing = client.processing()
    except Exception:  # the display is no reason to stop a sweep
        return 0
    return min(slots, sum(1 for ks in processing.values() for k in ks if k in keys))


def sweep(
    scenario: str | Path = "falling-bar",
    vary: Iterable[str] | Mapping[str, Sequence] = (),
    overrides: Sequence[str] = (),
    out: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: str | None = None,
    say: Callable[[str], None] | None = None,
) -> SweepTable:
    """Run every combination of the ``vary`` values of ``scenario`` (with the ``--set``
    ``overrides``) into ``out`` (default ``results/<name>-sweep/``) and return the table.

    ``vary``: ``'KEY=V1;V2;...'`` strings (TOML values separated by ``;``) or a mapping
    ``{key: [values]}``; ``workers``: processes of the local cluster (default
    :func:`default_workers`); ``scheduler``: the address of an existing Dask scheduler
    (``tcp://host:8786``; then ``workers`` is unused, the workers must see ``out`` and
    the scenario file at the same paths); ``progress``: ``"live"``, ``"log"`` or None
    (stderr); ``say``: where the sweep's notes go (default: nowhere).

    Raises :class:`ScenarioError` for a bad key or value (nothing has run),
    :class:`SweepError` when the sweep cannot start; ``KeyboardInterrupt`` after the
    table of the finished cases is written.
    """
    say = say or (lambda text: None)
    source = scenario_source(scenario)
    overrides = list(overrides)
    base = load(source, overrides)
    varies = parse_vary(vary, source, overrides)
    cases = plan_cases(source, varies, overrides)
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise SweepError(NEEDS_DISTRIBUTED) from None
    if workers is not None and workers < 1:
        raise SweepError(f"--workers {workers}: give at least 1")
    workers = workers or default_workers()
    if scheduler:
        try:
            check_scheduler(scheduler)
        except ClusterError as exc:
            raise SweepError(str(exc)) from None
    out = Path(out) if out is not None else Path("results") / f"{base.name}-sweep"
    from .. import __version__

    meta = {"scenario": source, "set": overrides, "vary": {v.key: list(v.texts) for v in varies},
            "percussion": __version__}
    with _lock(out) as out:
        names, todo, kept, retry, earlier = _sort_out(cases, out)
        keys = _keys([v.key for v in varies], out, [*names, *earlier])
        resumable = sum((out / PARTIAL / c.name / "checkpoint.npz").is_file() for c in todo)
        note = f"sweep of {len(cases)} case(s) of {base.name} into {out}/"
        if kept or earlier or retry:
            parts = [f"{len(kept)} done before, kept (not run again)"] if kept else []
            if todo:
                parts.append(f"{len(todo) - len(retry)} new" if len(todo) > len(retry) else "")
            if retry:
                parts.append(f"{len(retry)} failed before, run again")
            note += ": " + ", ".join(p for p in parts if p)
        if resumable:
            note += f"; {resumable} continue from the checkpoint of an interrupted attempt"
        say(note)
        if earlier:
            say(f"{len(earlier)} case(s) of earlier sweeps in {out}/ kept in the table beside this sweep's")
        display = None
        records: dict[str, dict] = {}
        try:
            if todo:
                with _connect(workers, scheduler) as dask:
                    slots = sum(dask.nthreads().values())
                    if scheduler and not slots:
                        say(f"the scheduler at {scheduler} has no workers yet; the cases wait for `dask worker {scheduler}`")
                    display = SweepDisplay(progress, len(cases), len(kept))
                    run_id = uuid.uuid4().hex[:8]
                    futures = {
                        dask.submit(run_case, str(out), source, dataclasses.asdict(c),
                                      key=f"percussion-case-{c.name}-{run_id}", pure=False): c
                        for c in todo
                    }
                    tasks = {f.key for f in futures}
                    _collect(dask, futures, tasks, out, keys, names, meta, display, records)
        except KeyboardInterrupt:
            if display is not None:
                display.close()
            write_table(out, rows_of(out, names, keys), keys, meta)
            raise
        finally:
            if display is not None:
                display.close()
        rows = rows_of(out, names, keys)
        write_table(out, rows, keys, meta)
        mine = [r for r in rows if r["folder"] in names]
        from .regime_map import regime_map

        picture = regime_map(out / "regime_map.png", out, mine, [v.key for v in varies], base.name)
    columns = json.loads((out / "sweep.json").read_text(encoding="utf-8"))["columns"]
    return SweepTable(
        rows=rows,
        columns=columns,
        out=out,
        cases=names,
        ran=[c.name for c in todo if records.get(c.name, {}).get("status") in DONE_STATUSES],
        kept=kept,
        failed=[r["folder"] for r in mine if r["status"] not in DONE_STATUSES],
        not_converged=[r["folder"] for r in mine if r["status"] == "not converged"],
        picture=picture,
    )


@contextmanager
def _connect(workers: int, scheduler: str | None):
    try:
        with client(workers, scheduler) as dask:
            yield dask
    except ClusterError as exc:
        raise SweepError(str(exc)) from None


def _collect(client, futures: dict, tasks: set, out: Path, keys, names, meta, display: SweepDisplay, records) -> None:
    """Wait for the cases' tasks; record each as it ends (a task that raised or whose
    worker was lost as a failed case), rewrite the table, keep the display current."""
    from distributed import wait

    pending = set(futures)
    while pending:
        try:
            done, pending = wait(pending, timeout=0.5, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        for f in done:
            c = futures[f]
            try:
                record = f.result()
            except Exception as exc:  # the task raised, or its worker was lost (KilledWorker)
                message = f"the case's task failed: {type(exc).__name__}: {exc}"
                try:
                    record = record_failure(out, c.name, dataclasses.asdict(c), message)
                except OSError as err:
                    record = {"name": c.name, "status": "failed", "message": f"{message} (not recorded: {err})"}
            records[c.name] = record
            row = case_row(out / c.name, keys)
            display.finished(record, row)
            write_table(out, rows_of(out, names, keys), keys, meta)
        display.update(_running(client, tasks, sum(client.nthreads().values())), sum(client.nthreads().values()))
