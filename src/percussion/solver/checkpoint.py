"""Checkpoints: the solver's whole state in one ``.npz`` file, written atomically.

A run restarted from a checkpoint with the same parameters continues exactly where it
stopped and ends bit-for-bit as the uninterrupted run; with changed parameters (another
``q_path``, another material) it continues from the saved ``(U, β)`` (:mod:`.restart`).
A :class:`RunRecord` keeps a run's checkpoint up to date as its starts report.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import tempfile
import threading
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["CHECKPOINT_INTERVAL_S", "SolverState", "Checkpoint", "RunRecord", "save_checkpoint", "load_checkpoint", "CheckpointError", "mesh_fingerprint"]

# 2: history records carry the velocity step's route and statuses (see solver.report)
FORMAT = "percussion-checkpoint-2"

#: Seconds between the states a start sends for the checkpoint (besides each stage's end):
#: a run killed loses at most about this much of each start's work, and a checkpoint of
#: 17 MB (the heavy bar at 32,000 elements, two starts) is written a few times a minute
#: instead of after every outer iteration.
CHECKPOINT_INTERVAL_S = 5.0


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not fit the problem."""


@dataclass
class SolverState:
    """Where the continuation stands. ``stage`` indexes ``q_path``; ``iteration`` counts
    the outer iterations done in that stage; ``floor`` is the current tangent floor.

    How the start runs: the first ``convex_stages`` stages solve the convex problem
    (``J`` without its concave term, :meth:`Functional.convex`), and the floor is reset to ``floor_start`` when the first
    full stage begins; with ``hold_floor`` the floor is lowered only once ``J`` has settled
    at the present one (``floor_iterations`` counts the iterations made there); with
    ``from_coarse`` the run begins by solving the coarser problem and prolonging its
    solution (the ``coarse`` start; cleared once that is done)."""

    U: np.ndarray
    beta: np.ndarray
    q_path: tuple[float, ...]
    stage: int = 0
    iteration: int = 0
    floor: float = 0.0
    convex_stages: int = 0
    hold_floor: bool = False
    from_coarse: bool = False  # the coarse start before its coarse solve: U, β still to come
    floor_iterations: int = 0
    objective_previous: float = float("inf")
    stage_done: bool = False
    history: list = field(default_factory=list)
    elapsed_s: float = 0.0
    converged: bool = False
    kkt: dict | None = None
    # multipliers of the last velocity step
    stress: np.ndarray | None = None
    pressure: np.ndarray | None = None
    contact_reaction: np.ndarray | None = None
    # scaled duals of the last structured velocity step (the next one's warm start)
    cone_duals: np.ndarray | None = None
    inequality_duals: np.ndarray | None = None

    @property
    def q(self) -> float:
        return self.q_path[self.stage]


_ARRAYS = ("U", "beta", "stress", "pressure", "contact_reaction")
_STATE_ARRAYS = _ARRAYS + ("cone_duals", "inequality_duals")


@dataclass
class Checkpoint:
    """The starts in progress (``running``: name -> state), the starts already finished
    (``finished``: name -> result as a plain dict, arrays included) and the scenario the
    run was made with (``to_dict`` form)."""

    running: dict = field(default_factory=dict)
    finished: dict = field(default_factory=dict)
    scenario: dict | None = None
    mesh: str | None = None  # mesh_fingerprint of the mesh it was written for


def mesh_fingerprint(mesh) -> str:
    """Counts and a SHA-256 of the node coordinates and cells: which mesh a state belongs to."""
    digest = hashlib.sha256(np.ascontiguousarray(mesh.nodes).tobytes())
    digest.update(np.ascontiguousarray(mesh.cells).tobytes())
    return f"{mesh.n_nodes}:{mesh.n_cells}:{digest.hexdigest()}"


def _split(record: dict, prefix: str, arrays: dict) -> dict:
    meta = {}
    for key, value in record.items():
        if key in _STATE_ARRAYS:
            if value is not None:
                arrays[f"{prefix}{key}"] = np.asarray(value)
        else:
            meta[key] = list(value) if isinstance(value, tuple) else value
    return meta


def _join(meta: dict, prefix: str, data, keys=_ARRAYS) -> dict:
    record = dict(meta)
    for key in keys:
        name = f"{prefix}{key}"
        record[key] = data[name].copy() if name in data else None
    return record


def save_checkpoint(path: str | Path, checkpoint: Checkpoint) -> None:
    """Write ``checkpoint`` to ``path`` atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict = {}
    meta = {
        "format": FORMAT,
        "running": {
            name: _split(asdict(st), f"running__{name}__", arrays) for name, st in checkpoint.running.items()
        },
        "finished": {name: _split(rec, f"finished__{name}__", arrays) for name, rec in checkpoint.finished.items()},
        "scenario": checkpoint.scenario,
        "mesh": checkpoint.mesh,
    }
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once: os.umask is process-wide


def load_checkpoint(path: str | Path) -> Checkpoint:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            found = meta.get("format")
            if isinstance(found, str) and found.startswith("percussion-checkpoint-") and found != FORMAT:
                raise CheckpointError(
                    f"{path} was written by another version of percussion ({found}, this one reads {FORMAT}); "
                    "run again without --restart"
                )
            if found != FORMAT:
                raise CheckpointError(f"{path} is not a percussion checkpoint")
            running = {name: _join(st, f"running__{name}__", data, _STATE_ARRAYS) for name, st in meta["running"].items()}
            finished = {name: _join(rec, f"finished__{name}__", data) for name, rec in meta["finished"].items()}
    except CheckpointError:
        raise
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {path} does not exist") from None
    except Exception as exc:
        raise CheckpointError(f"checkpoint {path} cannot be read: {exc}") from None
    for st in running.values():
        st["q_path"] = tuple(st["q_path"])
    running_states = {name: SolverState(**st) for name, st in running.items()}
    return Checkpoint(running_states, finished, meta.get("scenario"), meta.get("mesh"))


class RunRecord:
    """The record of one run as its starts report (the handler of :mod:`.pool`'s events):
    the last state of each start in progress (``running``), the finished ones
    (``finished``: name -> ``SolveOutput``), the failure message of each start that broke
    down (``failures``); written to the checkpoint ``path`` (when given) after each new
    state a start sends (:func:`.pool.run_start`) and each end. Events may come from several threads: each is handled under
    ``lock``."""

    def __init__(self, path, scenario: dict | None, mesh: str, running: dict, finished: dict,
                 progress: Callable[[dict], None] | None = None) -> None:
        self.path, self.scenario, self.mesh, self.progress = path, scenario, mesh, progress
        self.running = {name: copy.deepcopy(st) for name, st in running.items()}
        self.finished = dict(finished)
        self.failures: dict[str, str] = {}
        self.lock = threading.Lock()

    def _save(self) -> None:  # called with the lock held
        if self.path is not None:
            done = {name: asdict(out) for name, out in self.finished.items()}
            save_checkpoint(self.path, Checkpoint(dict(self.running), done, self.scenario, self.mesh))

    def handle(self, kind: str, name: str, payload) -> None:
        """One event of start ``name``: a new state, a progress record, its end (``done``
        with its output, ``failed`` with its message: the other starts go on, the
        checkpoint keeps its last state), or a defect in its worker (raised here)."""
        with self.lock:
            if kind == "state":
                self.running[name] = payload
                self._save()
            elif kind == "progress":
                if self.progress is not None:
                    self.progress({"start": name, **payload})
            elif kind == "done":
                self.finished[name] = payload
                self.running.pop(name, None)
                self._save()
            elif kind == "failed":
                self.failures[name] = payload
            else:
                raise RuntimeError(f"start '{name}' crashed:\n{payload}")

    def finish(self, output) -> None:
        """Record ``output`` (a ``SolveOutput``) as finished under its name, and save."""
        with self.lock:
            self.finished[output.name] = output
            self._save()
