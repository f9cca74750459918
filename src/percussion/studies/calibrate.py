"""``percussion calibrate``: search the falling bar's uncertain parameters for the set that
best reproduces the paper's sequence (docs/paper-claims.md), with Optuna, each trial one sweep on Dask.

A trial is a parameter set (:data:`PARAMETERS`: the obstacles' ``lambda_s``, ``mu``,
``lambda``, ``w``, ``c``, ``k`` and a density scale; the heavy bar has ``rho = 3e-5 ×
scale``, the light one ``3e-6 × scale``, heavy = 10 × light as in the paper). It is
evaluated as two sweeps (:func:`percussion.studies.sweep`) of ``falling-bar`` on a coarse
mesh, the heavy bar over :data:`~.claims.HEAVY_VELOCITIES` and the light one over
:data:`~.claims.LIGHT_VELOCITIES`, into ``OUT/trials/<hash of the parameters>/{heavy,light}/``,
and scored from the cases' ``summary.json`` by :func:`.claims.score` (the mean of one
term per claim; each term is stored as a user attribute of the trial). A case that fails
is recorded (``failed_cases``) and scores 0 in the claims that need it; the trial still
completes.

Persistence: the study lives in an Optuna storage (default SQLite ``OUT/study.db``,
``storage``: any database URL Optuna takes, to share one study between machines).
``trials`` is the number of **completed** trials the study should hold: the same command
again resumes the study and runs the missing ones only. A trial that was running when the
command was killed (state RUNNING in the local study, whose ``OUT/.calibrate.lock`` this
command holds; in a shared storage, RUNNING with a heartbeat older than
:data:`GRACE_S`) or interrupted (Ctrl-C) is failed and its parameters enqueued again;
its sweeps' finished cases are in the folder of those parameters and are not run again.

The sampler is Optuna's TPE (:func:`sampler`), whose random state for trial ``n`` is a
function of ``seed`` and ``n`` (:func:`trial_seed`): a resumed study draws what the same
study run by one command would have drawn, never again the points an earlier command drew. A
new study first evaluates the printed parameters (docs/paper-claims.md; user attribute ``enqueued =
"printed"``, so their score on the same mesh is in the study) and the best point of an
earlier coarse search (``λs = 0.003``, the material constants × 0.015; ``enqueued =
"earlier search"``).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from ..output.files import atomic_path, atomic_write_text
from .claims import CLAIMS, HEAVY_VELOCITIES, LIGHT_VELOCITIES, MET, score
from .cluster import NEEDS_DISTRIBUTED, ClusterError, check_scheduler, default_workers, scheduler_address
from .folders import claimed_folder
from .sweep import SweepError, sweep
from .table import DONE_STATUSES

__all__ = ["calibrate", "CalibrateError", "Calibration", "PARAMETERS", "NEEDS_OPTUNA", "parse_mesh", "sampler",
           "trial_seed"]

NEEDS_OPTUNA = "percussion calibrate needs optuna: pip install 'percussion[calibrate]'"
STUDY_NAME = "falling-bar"
LOCK_FILE = ".calibrate.lock"
HEARTBEAT_S = 60
GRACE_S = 180
RHO_HEAVY = 3e-5  # falling-bar.toml
RHO_LIGHT = 3e-6  # falling-bar-light.toml
DEFAULT_SETS = ("solver.moves=0",)

# name: (scenario key or None for the density scale, printed value, low, high); all log-scaled
PARAMETERS: dict[str, tuple[str | None, float, float, float]] = {
    "lambda_s": ("obstacles.lambda_s", 100.0, 1e-5, 1e3),
    "mu": ("material.mu", 500.0, 1e-1, 1e5),
    "lambda": ("material.lambda", 100.0, 1e-2, 1e4),
    "w": ("material.w", 2000.0, 1e-1, 1e6),
    "c": ("material.c", 1000.0, 1e-1, 1e6),
    "k": ("material.k", 0.1, 1e-5, 1e3),
    "rho_scale": (None, 1.0, 1e-2, 1e3),
}
PRINTED = {n: p[1] for n, p in PARAMETERS.items()}
EARLIER = {"lambda_s": 0.003, "mu": 500.0 * 0.015, "lambda": 100.0 * 0.015, "w": 2000.0 * 0.015,
           "c": 1000.0 * 0.015, "k": 0.1 * 0.015, "rho_scale": 1.0}


class CalibrateError(ValueError):
    """A calibration that cannot start: no optuna, a bad option, the storage unreachable,
    the folder in use."""


@dataclass
class Calibration:
    """What :func:`calibrate` returns: the study's trials (rows of ``trials.csv``), the
    best one (``best.json``'s dict, or None), the folder, the trials run now."""

    out: Path
    storage: str
    rows: list[dict]
    best: dict | None
    ran: int = 0
    files: dict = field(default_factory=dict)


N_STARTUP_TRIALS = 10  # TPE's random trials before it models the scores


def trial_seed(seed: int, number: int) -> int:
    """The sampler's random seed for trial ``number`` of a study seeded ``seed``
    (``numpy.random.SeedSequence([seed, number])``): another for every trial, the same
    whichever command runs the trial."""
    import numpy as np

    return int(np.random.SeedSequence([int(seed), int(number)]).generate_state(1)[0])


def sampler(seed: int = 0):
    """The study's sampler: Optuna's multivariate TPE (:data:`N_STARTUP_TRIALS` random
    trials first), made afresh for each trial with the random state
    :func:`trial_seed` ``(seed, trial.number)``. What it draws for a trial depends on the
    study's earlier trials and the trial's number only, not on how many trials the command
    has run, so a study resumed by another command continues the one sequence."""
    import optuna

    class TrialSeededTPESampler(optuna.samplers.BaseSampler):
        def __init__(self) -> None:
            self._tpe = self._for(0)

        @staticmethod
        def _for(number: int):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.samplers.TPESampler(seed=trial_seed(seed, number), multivariate=True,
                                                  n_startup_trials=N_STARTUP_TRIALS)

        def before_trial(self, study, trial) -> None:
            self._tpe = self._for(trial.number)
            self._tpe.before_trial(study, trial)

        def infer_relative_search_space(self, study, trial):
            return self._tpe.infer_relative_search_space(study, trial)

        def sample_relative(self, study, trial, search_space):
            return self._tpe.sample_relative(study, trial, search_space)

        def sample_independent(self, study, trial, param_name, param_distribution):
            return self._tpe.sample_independent(study, trial, param_name, param_distribution)

        def after_trial(self, study, trial, state, values) -> None:
            self._tpe.after_trial(study, trial, state, values)

        def reseed_rng(self) -> None:
            self._tpe.reseed_rng()

    return TrialSeededTPESampler()


def parse_mesh(text: str) -> tuple[int, int]:
    """``'100x5'`` -> ``(100, 5)``; :class:`CalibrateError` otherwise."""
    parts = str(text).lower().split("x")
    try:
        nx, ny = (int(p) for p in parts)
    except ValueError:
        raise CalibrateError(f"--mesh {text!r}: give NXxNY, e.g. 100x5") from None
    if nx < 2 or ny < 1:
        raise CalibrateError(f"--mesh {text!r}: give at least 2 x 1 cells")
    return nx, ny


def scenario_sets(params: dict) -> tuple[list[str], list[str]]:
    """The ``--set`` overrides of a parameter set: (heavy bar, light bar)."""
    sets = [f"{PARAMETERS[n][0]}={float(v)!r}" for n, v in params.items() if PARAMETERS[n][0]]
    s = float(params["rho_scale"])
    return sets + [f"material.rho={RHO_HEAVY * s!r}"], sets + [f"material.rho={RHO_LIGHT * s!r}"]


def _folder_name(params: dict, mesh, velocities, sets) -> str:
    ident = json.dumps({"p": {k: float(v) for k, v in sorted(params.items())}, "mesh": list(mesh),
                        "v": [list(v) for v in velocities], "set": list(sets)}, sort_keys=True)
    return hashlib.sha1(ident.encode()).hexdigest()[:12]


def evaluate(params: dict, folder: Path, mesh=(100, 5), heavy_velocities=HEAVY_VELOCITIES,
             light_velocities=LIGHT_VELOCITIES, sets: Sequence[str] = DEFAULT_SETS,
             scheduler: str | None = None, workers: int | None = None) -> dict:
    """One parameter set: the two sweeps into ``folder/heavy`` and ``folder/light`` and
    the score. Returns ``{"score", "terms", "met", "failed_cases", "not_converged",
    "pieces"}`` (``pieces``: ``{"heavy 1.5625": n, ...}``)."""
    heavy_sets, light_sets = scenario_sets(params)
    common = [f"mesh.nx={mesh[0]}", f"mesh.ny={mesh[1]}", *sets]
    cases: dict = {}
    failed, not_converged, pieces = [], [], {}
    for bar, extra, velocities in (("heavy", heavy_sets, heavy_velocities), ("light", light_sets, light_velocities)):
        if not velocities:
            continue
        table = sweep("falling-bar", {"before.velocity": [[0.0, -1000.0 * v] for v in velocities]},
                      [*common, *extra], out=folder / bar, workers=workers, scheduler=scheduler)
        for row in table.rows:
            case_dir = table.out / row["folder"]
            summary = None
            if row["status"] in DONE_STATUSES:
                try:
                    summary = json.loads((case_dir / "summary.json").read_text(encoding="utf-8"))
                except (OSError, ValueError):
                    summary = None
            if summary is None:
                failed.append(f"{bar}/{row['folder']}: {row.get('message') or row['status']}")
                continue
            v = -float(summary["parameters"]["before"]["velocity"][1]) / 1000.0
            cases[(bar, v)] = summary
            pieces[f"{bar} {v:g}"] = summary["n_fragments"]
            if row["status"] == "not converged":
                not_converged.append(f"{bar} {v:g}")
    for bar, velocities in (("heavy", heavy_velocities), ("light", light_velocities)):
        for v in velocities:
            cases.setdefault((bar, float(v)), None)
    s = score(cases)
    return {"score": s.value, "terms": s.terms, "met": s.met, "failed_cases": failed,
            "not_converged": not_converged, "pieces": pieces}


def _lock(out: Path):
    return claimed_folder(out, LOCK_FILE, refused=lambda holder: CalibrateError(
        f"{out}/ is used by another calibration ({holder}); wait for it to end, or calibrate into another "
        "--out (share one study with --storage)"
    ), error=CalibrateError)


def _storage(optuna, url: str):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            warnings.simplefilter("ignore", FutureWarning)
            # a trial whose heartbeat stopped (its command was killed, on any machine) is failed by
            # the next command and its parameters enqueued again (Optuna >= 4.9 names the callback
            # heartbeat_stale_trial_callback, older ones failed_trial_callback)
            retry = getattr(optuna.storages, "RetryHeartbeatStaleTrialCallback", None)
            if retry is not None:
                return optuna.storages.RDBStorage(url, heartbeat_interval=HEARTBEAT_S, grace_period=GRACE_S,
                                                  heartbeat_stale_trial_callback=retry(max_retry=1))
            return optuna.storages.RDBStorage(url, heartbeat_interval=HEARTBEAT_S, grace_period=GRACE_S,
                                              failed_trial_callback=optuna.storages.RetryFailedTrialCallback(max_retry=1))
    except Exception as exc:  # sqlalchemy: an unknown dialect, a bad URL, a database that cannot be reached
        raise CalibrateError(f"--storage {url}: cannot open it as an Optuna storage ({type(exc).__name__}: {exc})") \
            from None


def _retry_dead(optuna, study, storage, local: bool, say) -> None:
    """Fail the trials a killed command left RUNNING (local study only: this command holds
    its lock) and enqueue again those and the interrupted ones, once each."""
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    retried = {t.user_attrs.get("retry_of") for t in trials}
    study_id = storage.get_study_id_from_name(study.study_name)
    for t in trials:
        dead = local and t.state == TrialState.RUNNING
        if dead:
            storage.set_trial_state_values(storage.get_trial_id_from_study_id_trial_number(study_id, t.number),
                                           TrialState.FAIL)
        if (dead or (t.state == TrialState.FAIL and t.user_attrs.get("interrupted"))) and t.number not in retried:
            attrs = {"retry_of": t.number}
            if "enqueued" in t.user_attrs:
                attrs["enqueued"] = t.user_attrs["enqueued"]
            study.enqueue_trial(t.params, user_attrs=attrs, skip_if_exists=False)
            say(f"trial {t.number} was {'killed' if dead else 'interrupted'}; its parameters are run again "
                "(the finished cases of its sweeps are kept)")


def _row(t, out: Path) -> dict:
    row = {"number": t.number, "state": t.state.name, "score": t.value if t.values else None,
           "n_met": t.user_attrs.get("n_met")}
    row.update({n: t.params.get(n) for n in PARAMETERS})
    row.update({f"term:{n}": t.user_attrs.get(f"term:{n}") for n in CLAIMS})
    for k in ("pieces", "failed_cases", "not_converged", "wall_s", "folder", "enqueued", "retry_of"):
        row[k] = t.user_attrs.get(k)
    return row


def _write(out: Path, study, meta: dict) -> tuple[list[dict], dict | None]:
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    rows = [_row(t, out) for t in trials]
    columns = list(rows[0]) if rows else ["number", "state", "score"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: json.dumps(v) if isinstance(v, (list, dict)) else "" if v is None else v for k, v in r.items()})
    atomic_write_text(out / "trials.csv", buf.getvalue())
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    best = None
    if done:
        b = max(done, key=lambda t: (t.value, -t.number))
        printed = next((t for t in done if t.user_attrs.get("enqueued") == "printed"), None)
        heavy, light = scenario_sets(b.params)
        best = {
            "trial": b.number,
            "score": b.value,
            "terms": {n: b.user_attrs.get(f"term:{n}") for n in CLAIMS},
            "met": [n for n in CLAIMS if (b.user_attrs.get(f"term:{n}") or 0) >= MET],
            "missed": [n for n in CLAIMS if (b.user_attrs.get(f"term:{n}") or 0) < MET],
            "parameters": dict(b.params),
            "set_heavy": heavy,
            "set_light": light,
            "pieces": b.user_attrs.get("pieces"),
            "folder": b.user_attrs.get("folder"),
            "printed": None if printed is None else {
                "trial": printed.number, "score": printed.value,
                "terms": {n: printed.user_attrs.get(f"term:{n}") for n in CLAIMS},
                "met": [n for n in CLAIMS if (printed.user_attrs.get(f"term:{n}") or 0) >= MET]},
            "completed_trials": len(done),
            **meta,
        }
        atomic_write_text(out / "best.json", json.dumps(best, indent=2) + "\n")
    return rows, best


def sensitivity(study) -> dict:
    """Optuna's parameter importances (PED-ANOVA: no extra dependency) of the score and of
    each claim's term over the completed trials; a target that cannot be assessed (too
    few trials, a term that never changes) gets the reason instead."""
    import optuna

    evaluator = optuna.importance.PedAnovaImportanceEvaluator()
    out = {"evaluator": "optuna.importance.PedAnovaImportanceEvaluator (default settings)", "targets": {}}
    targets = {"score": None, **{n: (lambda t, n=n: t.user_attrs.get(f"term:{n}", 0.0)) for n in CLAIMS}}
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    for name, target in targets.items():
        values = {t.value if target is None else target(t) for t in done}
        if len(values) < 2:
            out["targets"][name] = f"the same value in every completed trial ({values.pop() if values else 'none'})"
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                imp = optuna.importance.get_param_importances(study, evaluator=evaluator, target=target)
            out["targets"][name] = {k: float(v) for k, v in imp.items()}
        except Exception as exc:  # e.g. too few trials
            out["targets"][name] = f"{type(exc).__name__}: {exc}"
    return out


def plot_history(rows: list[dict], path: Path) -> Path | None:
    """``history.png``: :func:`history_figure` of ``rows`` (None without a completed trial)."""
    fig = history_figure(rows)
    if fig is None:
        return None
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def history_figure(rows: list[dict]):
    """Each completed trial's score and the best so far, against the trial number; the
    enqueued trials named beside their point (towards the middle of the plot, so that
    the names stay inside it); the legend above the plot, clear of the points."""
    done = [r for r in rows if r["state"] == "COMPLETE"]
    if not done:
        return None
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(7, 3.4), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    n = [r["number"] for r in done]
    v = [r["score"] for r in done]
    best, run = [], -1.0
    for x in v:
        run = max(run, x)
        best.append(run)
    ax.plot(n, v, "o", ms=3, color="0.5", label="trial")
    ax.step(n, best, where="post", color="C0", label="best so far")
    middle = (min(n) + max(n)) / 2
    for r in done:
        if r.get("enqueued"):
            right = r["number"] <= middle
            high = r["score"] > 0.8
            ax.annotate(r["enqueued"], (r["number"], r["score"]), fontsize=7, textcoords="offset points",
                        xytext=(4 if right else -4, -4 if high else 4), ha="left" if right else "right",
                        va="top" if high else "bottom")
    ax.set_xlabel("trial")
    ax.set_ylabel(f"score (mean of {len(CLAIMS)} claims)")
    ax.set_ylim(-0.03, 1.03)  # the points at 0 and 1 clear of the frame
    ax.set_xlim(min(n) - 0.5, max(n) + 0.5)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=2, fontsize=8, frameon=False)
    return fig


def calibrate(
    trials: int = 50,
    out: str | Path = "results/calibration",
    workers: int | None = None,
    scheduler: str | None = None,
    mesh: tuple[int, int] | str = (100, 5),
    storage: str | None = None,
    heavy_velocities: Sequence[float] = HEAVY_VELOCITIES,
    light_velocities: Sequence[float] = LIGHT_VELOCITIES,
    sets: Sequence[str] = DEFAULT_SETS,
    seed: int = 0,
    say: Callable[[str], None] | None = None,
) -> Calibration:
    """Run (or resume) the study until it holds ``trials`` completed trials; write
    ``OUT/trials.csv`` and ``OUT/best.json`` after every trial. ``sets``: ``--set``
    overrides of every case (solver settings; not the searched keys). Raises
    :class:`CalibrateError` when it cannot start, ``KeyboardInterrupt`` after writing the
    tables (the interrupted trial is run again by the next command)."""
    say = say or (lambda text: None)
    try:
        import optuna
    except ImportError:
        raise CalibrateError(NEEDS_OPTUNA) from None
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise CalibrateError(NEEDS_DISTRIBUTED) from None
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise CalibrateError(f"--trials {trials}: give a whole number >= 1")
    if workers is not None and workers < 1:
        raise CalibrateError(f"--workers {workers}: give at least 1")
    mesh = parse_mesh(mesh) if isinstance(mesh, str) else tuple(int(m) for m in mesh)
    searched = {p[0] for p in PARAMETERS.values() if p[0]} | {"material.rho", "before.velocity", "mesh.nx", "mesh.ny",
                                                              "mesh.size"}
    for s in sets:
        key = s.split("=", 1)[0].strip()
        if "=" not in s or key in searched or key.startswith("obstacles"):
            raise CalibrateError(f"--set {s!r}: give KEY=VALUE of a key the study does not set itself "
                                 "(solver settings, e.g. solver.moves=0)")
    for v in [*heavy_velocities, *light_velocities]:
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise CalibrateError(f"velocity {v!r}: give falling speeds in m/s, > 0")
    workers = workers or default_workers()
    if scheduler:
        try:
            check_scheduler(scheduler)
        except ClusterError as exc:
            raise CalibrateError(str(exc)) from None
    velocities = (tuple(float(v) for v in heavy_velocities), tuple(float(v) for v in light_velocities))
    # the cases' settings are checked before anything is created (a bad --set: the scenario's message)
    from ..api import load

    for extra in scenario_sets(PRINTED):
        load("falling-bar", [f"mesh.nx={mesh[0]}", f"mesh.ny={mesh[1]}", *sets, *extra])
    out = Path(out)
    local = storage is None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with _lock(out) as out:
        url = storage or f"sqlite:///{out / 'study.db'}"
        meta = {"mesh": list(mesh), "heavy_velocities": list(velocities[0]), "light_velocities": list(velocities[1]),
                "set": list(sets), "ranges": {n: [p[2], p[3]] for n, p in PARAMETERS.items()},
                "printed_parameters": PRINTED, "storage": url, "seed": seed}
        rdb = _storage(optuna, url)
        try:
            study = optuna.create_study(study_name=STUDY_NAME, storage=rdb, sampler=sampler(seed), direction="maximize",
                                        load_if_exists=True)
        except Exception as exc:
            raise CalibrateError(f"--storage {url}: cannot create or load the study ({type(exc).__name__}: {exc})") \
                from None
        stored = study.user_attrs.get("setup")
        setup = {"mesh": list(mesh), "velocities": [list(v) for v in velocities], "set": list(sets)}
        if stored is not None and stored != setup:
            raise CalibrateError(
                f"the study in {url} was run with {stored}, not {setup}: its scores are not comparable; calibrate "
                "into another --out (or --storage)")
        if stored is None:
            study.set_user_attr("setup", setup)
            study.enqueue_trial(PRINTED, user_attrs={"enqueued": "printed"})
            study.enqueue_trial(EARLIER, user_attrs={"enqueued": "earlier search"})
        _retry_dead(optuna, study, rdb, local, say)

        last: list[int] = []

        def objective(trial) -> float:
            last.append(trial.number)
            params = {}
            for name, (_, _, low, high) in PARAMETERS.items():
                params[name] = trial.suggest_float(name, low, high, log=True)
            folder = out / "trials" / _folder_name(params, mesh, velocities, sets)
            trial.set_user_attr("folder", str(folder.relative_to(out)))
            t0 = time.perf_counter()
            try:
                r = evaluate(params, folder, mesh, velocities[0], velocities[1], sets, scheduler=address)
            except KeyboardInterrupt:
                trial.set_user_attr("interrupted", True)
                raise
            for name, value in r["terms"].items():
                trial.set_user_attr(f"term:{name}", value)
            trial.set_user_attr("n_met", len(r["met"]))
            for k in ("pieces", "failed_cases", "not_converged"):
                trial.set_user_attr(k, r[k])
            trial.set_user_attr("wall_s", round(time.perf_counter() - t0, 1))
            return r["score"]

        from optuna.trial import TrialState

        def complete() -> int:
            return sum(t.state == TrialState.COMPLETE for t in study.get_trials(deepcopy=False))

        ran, failures = 0, 0
        rows, best = _write(out, study, meta)
        if complete() < trials:
            with scheduler_address(workers, scheduler) as address:
                while complete() < trials:
                    last.clear()
                    try:
                        study.optimize(objective, n_trials=1, catch=(SweepError, OSError))
                    except KeyboardInterrupt:
                        _write(out, study, meta)
                        raise
                    t = study.get_trials(deepcopy=False)[last[-1]] if last else None
                    ran += 1
                    if t is not None and t.state == TrialState.COMPLETE:
                        failures = 0
                        say(f"trial {t.number}: score {t.value:.3f}, {t.user_attrs.get('n_met')} of {len(CLAIMS)} "
                            f"claims met, pieces {t.user_attrs.get('pieces')}, {t.user_attrs.get('wall_s')} s "
                            f"({complete()} of {trials} done)")
                    else:
                        failures += 1
                        say(f"trial {t.number if t else '?'} failed")
                        if failures >= 3:
                            _write(out, study, meta)
                            raise CalibrateError(f"three trials in a row failed; see {out}/trials.csv and the "
                                                 "trial folders' run.log")
                    rows, best = _write(out, study, meta)
        if rows:
            plot_history(rows, out / "history.png")
            if sum(r["state"] == "COMPLETE" for r in rows) >= 3:
                atomic_write_text(out / "importance.json", json.dumps(sensitivity(study), indent=2) + "\n")
    return Calibration(out=out, storage=url, rows=rows, best=best, ran=ran,
                       files={"study": out / "study.db" if local else None, "trials": out / "trials.csv",
                              "best": out / "best.json"})
