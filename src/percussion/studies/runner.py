"""One case of a sweep, run where Dask puts it: ``percussion run`` in a child process.

:func:`run_case` is the Dask task. It runs ``python -m percussion.studies.child PID SOURCE
--set ...`` (``--restart checkpoint.npz`` when an interrupted attempt left one) in the
attempt's folder ``OUT/.partial/<case>/`` (the child's output folder is ``.``, so what it
writes into ``run.log`` names no path that the move below makes stale), waits for it,
writes ``case.json`` (exit code, status, message, wall time, worker) into that folder
last, and renames the folder to ``OUT/<case>/`` in one step. So a case folder exists only
complete: a sweep killed at any moment leaves finished cases, and unfinished ones only
under ``.partial/``, whose checkpoints the next sweep continues from.

Why a child process rather than the solver in the Dask worker itself:

* Dask's worker processes are daemonic, and a daemonic process may not start
  processes: :func:`percussion.solver.solve_problem` would run the starts one after the
  other instead of in parallel worker processes. The child is an ordinary process and
  runs them in parallel as ``percussion run`` does;
* crash isolation: a case that dies (out of memory, a segmentation fault in a compiled
  kernel, killed) ends its child with a signal, which is recorded as that case's
  failure; the Dask worker, and the other cases, go on;
* one code path: the child runs :func:`percussion.api.run`, the function of
  ``percussion run``: the outputs, the output-folder check, the checkpoint, the exit
  codes and the messages are exactly the command's, and each file is written
  atomically; all memory is returned after each case.

Its cost is one interpreter start and import per case (about 1 s), small next to a
solve. The child asks the kernel to kill it when the worker thread that started it dies
(Linux ``PR_SET_PDEATHSIG``, :mod:`.child`): a lost worker leaves no case computing on,
and Dask's retry of the case cannot meet a living earlier attempt in the same folder
(an ``flock`` on ``.partial/<case>.lock`` makes sure of it).
"""

from __future__ import annotations

import fcntl
import json
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

from ..exit_codes import ExitCode
from ..output.files import atomic_write_text
from .table import CASE_FILE

__all__ = ["PARTIAL", "run_case", "publish", "status_of", "message_of"]

PARTIAL = ".partial"  # OUT/.partial/<case>/: attempts in progress (or interrupted)
ATTEMPT_FILE = "attempt.json"  # in an attempt's folder only: whose attempt it is

#: Environment variables of a Dask worker that the case's process must not inherit:
#: Dask's nanny sets ``MALLOC_TRIM_THRESHOLD_=65536`` for the worker's own memory, which
#: makes glibc map and unmap every large temporary array of the solver afresh (1.5 × the
#: CPU time of one start at 8,000 elements, a third of it in the kernel,
#: ``docs/performance.md``).
WORKER_ONLY_ENVIRONMENT = ("MALLOC_TRIM_THRESHOLD_",)


def child_environment(environ=None) -> dict[str, str]:
    """The environment a case's ``percussion run`` starts with: this process's
    (``environ``, default ``os.environ``) without :data:`WORKER_ONLY_ENVIRONMENT`."""
    environ = os.environ if environ is None else environ
    return {k: v for k, v in environ.items() if k not in WORKER_ONLY_ENVIRONMENT}

def status_of(code: int) -> str:
    """``converged`` (0), ``not converged`` (3: outputs written), ``interrupted`` (130,
    Ctrl-C: the attempt is kept under ``.partial/`` to continue), else ``failed``."""
    return {ExitCode.OK: "converged", ExitCode.NOT_CONVERGED: "not converged",
            ExitCode.INTERRUPTED: "interrupted"}.get(code, "failed")


def message_of(code: int, log: str) -> str:
    """What went wrong (or the warning of a run that did not converge), from the child's
    output: its ``percussion: error``, ``solver failure`` or ``not converged`` line, else
    its last line; for a child ended by a signal, which one."""
    lines = [ln.strip() for ln in log.splitlines() if ln.strip()]
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        tail = f"; its last words: {lines[-1]}" if lines else ""
        return f"the case's process was killed by {name} (out of memory?){tail}"
    if code == ExitCode.OK:
        return ""
    for prefix in ("percussion: error: ", "percussion: solver failure: ", "percussion: not converged"):
        for ln in lines:
            if ln.startswith(prefix):
                return ln.removeprefix("percussion: ")
    if lines:
        return f"exit code {code}: {lines[-1]}"
    return f"exit code {code}, no output"


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"{socket.gethostname()} (pid {os.getpid()})"


def publish(folder: Path, final: Path) -> None:
    """Move the finished attempt ``folder`` to ``final`` (a failed earlier record there is
    moved aside first and removed after)."""
    old = None
    if final.exists():
        old = final.parent / PARTIAL / f".replaced-{final.name}-{uuid.uuid4().hex[:8]}"
        os.rename(final, old)
    os.rename(folder, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def record_failure(out: Path, name: str, case: dict, message: str) -> dict:
    """Record a case whose task itself failed (an exception, a lost worker): a case folder
    holding only ``case.json``, written from the client. Returns the record."""
    record = {**case, "status": "failed", "exit_code": None, "message": message, "wall_time_s": None,
              "worker": None, "finished": time.time()}
    tmp = out / PARTIAL / f".record-{name}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir(parents=True)
    atomic_write_text(tmp / CASE_FILE, json.dumps(record, indent=2) + "\n")
    publish(tmp, out / name)
    return record


def _own_attempt(partial: Path, parameters: dict) -> None:
    """Keep an interrupted attempt in ``partial`` (its checkpoint is continued) only when it
    was an attempt at these ``parameters`` (:data:`ATTEMPT_FILE`); an attempt at other ones
    (the scenario or ``--set`` changed since) is removed."""
    marker = partial / ATTEMPT_FILE
    try:
        same = json.loads(marker.read_text(encoding="utf-8")).get("parameters") == parameters
    except (OSError, ValueError, AttributeError):
        same = not any(partial.iterdir())
    if not same:
        shutil.rmtree(partial)
        partial.mkdir()
    atomic_write_text(marker, json.dumps({"parameters": parameters}, indent=2) + "\n")


def run_case(out: str, source: str, case: dict) -> dict:
    """The Dask task of one case: ``case`` holds ``name``, ``values``, ``texts``,
    ``overrides`` and ``parameters`` (:class:`~percussion.studies.cases.Case`); returns
    its record (what ``case.json`` holds)."""
    out_dir = Path(out)
    name = case["name"]
    partial = out_dir / PARTIAL / name
    partial.parent.mkdir(parents=True, exist_ok=True)
    with open(out_dir / PARTIAL / f"{name}.lock", "a+") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # an earlier attempt of this case is over
        partial.mkdir(exist_ok=True)
        _own_attempt(partial, case["parameters"])
        cmd = [sys.executable, "-m", "percussion.studies.child", str(os.getpid()), source]
        for item in case["overrides"]:
            cmd += ["--set", item]
        resumed = (partial / "checkpoint.npz").is_file()
        if resumed:
            cmd += ["--restart", "checkpoint.npz"]
        log_path = partial / "run.log"
        start = log_path.stat().st_size if log_path.exists() else 0
        t0 = time.perf_counter()
        with open(log_path, "ab") as log:
            log.write(f"$ {shlex.join(cmd)}   # in this folder\n".encode())
            log.flush()
            code = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                  cwd=partial, env=child_environment()).returncode
        wall = time.perf_counter() - t0
        with open(log_path, "rb") as log:
            log.seek(start)
            said = log.read().decode("utf-8", "replace")
        status = status_of(code)
        if status in ("converged", "not converged") and not (partial / "summary.json").is_file():
            status = "failed"  # cannot happen with percussion run; never take it as done
        record = {
            **case,
            "status": status,
            "exit_code": code,
            "message": message_of(code, said),
            "wall_time_s": wall,
            "resumed": resumed,
            "worker": _worker_address(),
            "finished": time.time(),
        }
        if status == "interrupted":  # keep the attempt: the next sweep continues it
            return record
        (partial / ATTEMPT_FILE).unlink(missing_ok=True)  # a finished case is no attempt
        atomic_write_text(partial / CASE_FILE, json.dumps(record, indent=2) + "\n")
        publish(partial, out_dir / name)
    return record
