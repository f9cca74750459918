"""Command line: ``percussion run | sweep | calibrate | reproduce | scenarios | show``.

stdout carries only the result line of a run (and the output of ``scenarios``, ``show``);
progress (``percussion.progress``), warnings and errors go to stderr.

Exit codes (:class:`percussion.exit_codes.ExitCode`): 0 converged; 2 bad input (scenario, mesh, checkpoint, option);
3 solved but not converged (results written, marked ``converged: false``);
4 the solver broke down (no result written; the last checkpoint is kept);
130 interrupted (Ctrl-C; the checkpoint holds the last state saved).
"""

from __future__ import annotations

import argparse
import shlex
import sys

from .exit_codes import ExitCode
from .solver.checkpoint import CHECKPOINT_INTERVAL_S

_RUN_HELP = """\
Solve one collision and write its results to DIR (default results/<name>/):
  summary.json      J and its terms, constraint violations, KKT residual, energies,
                    fragments (area, velocity, angular velocity), timings
  result.vtu        fields for ParaView: U_plus, beta_plus, U_before, beta_before,
                    contact_reaction (point data); div_U_plus, strain_rate_norm, pressure,
                    fragment_id, with [thermal] T_plus, T_rise (cells); field data:
                    scenario, J, impact_speed, impulse, kkt_residual, n_fragments,
                    converged
  damage.png        β+ (1 = sound, 0 = broken)
  velocity.png      |U+| and arrows, a scale arrow
  divergence.png    div U+ (opening fractures show as div U+ > 0; symmetric-log scale)
  fragments.png     cells coloured by piece, each piece's velocity as an arrow (pieces
                    under 9 cells or 1 % of the area: mesh-scale debris, no velocity)
  (every picture of the body draws the obstacles, clamps and percussions)
  lines.csv/.png    U+ along horizontal lines at 1/4 and 3/4 of the height
  temperature.png   with [thermal]: T+ - T- per cell, the hottest cell (docs/thermal.md)
  checkpoint.npz    solver state (for --restart), saved at the end of each stage and
                    every --checkpoint-every seconds
DIR holding another scenario's results (summary.json's parameters differ) is refused
(exit 2, naming the keys) unless --force or --restart DIR/checkpoint.npz.
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="percussion",
        description="Velocity and damage of a solid after a collision with rigid obstacles "
        "(Freddi–Frémond theory, Q1–P0 finite elements).",
    )
    from . import __version__

    p.add_argument("--version", action="version", version=f"percussion {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser(
        "run", help="solve a scenario", description=_RUN_HELP, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    run.add_argument("scenario", nargs="?", default="falling-bar", help="built-in name or TOML file (default: falling-bar)")
    run.add_argument("--out", metavar="DIR", help="output folder (default: results/<name>/)")
    run.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="override a scenario key, e.g. --set material.rho=3e-6 --set before.velocity=[0,-6250] (repeatable)",
    )
    run.add_argument("--restart", metavar="FILE", help="continue from a checkpoint (parameters may differ)")
    run.add_argument(
        "--checkpoint-every", metavar="SECONDS", type=_seconds, default=CHECKPOINT_INTERVAL_S,
        help=f"save the solver state at most this often while a start runs, besides at the end of each "
        f"stage (default {CHECKPOINT_INTERVAL_S:g}; 0: after every outer iteration)",
    )
    run.add_argument(
        "--force",
        action="store_true",
        help="replace the results of another scenario in DIR (refused otherwise: exit 2 naming the differing keys)",
    )
    run.add_argument(
        "--quiet", action="store_true",
        help="no progress: only the result line (stdout), warnings and errors (stderr)",
    )
    run.add_argument(
        "--progress", action="store_true",
        help="a log line per outer iteration on stderr (default: one updating line when stderr is a terminal, "
        "nothing otherwise)",
    )
    _sweep_parser(sub)
    _calibrate_parser(sub)
    _reproduce_parser(sub)
    sub.add_parser("scenarios", help="list the built-in scenarios, one line each (the description of each file)")
    show = sub.add_parser("show", help="print a built-in scenario's TOML (copy it to edit)")
    show.add_argument("name")
    return p


_SWEEP_HELP = """\
Run every combination of the --vary values as one case (`percussion run` each, on Dask)
and write to DIR (default results/<name>-sweep/):
  <case>/           the outputs of `percussion run` for that case, and case.json (its
                    values, exit code, status, message, wall time, Dask worker)
  sweep.csv/.json   one row per case: the varied values, status, exit code, message,
                    converged, J, KKT, pieces, regime, kinetic energy before/after,
                    damaged area fraction, per obstacle the mean normal velocity of the
                    pieces touching it and their motion, wall time, folder
  regime_map.png    one varied key: the damage fields stacked in order of the value;
                    two keys: a grid coloured by regime, annotated with the pieces
Finished cases are never run again: the same command after an interruption runs the
missing ones only; other values into the same DIR add cases. Exit codes: 0 all
converged, 2 bad input (nothing ran, nothing is left behind), 3 some not converged, 4
some failed, 130 interrupted. See docs/sweep.md.
"""


def _sweep_parser(sub) -> None:
    sw = sub.add_parser(
        "sweep", help="run a scenario over combinations of values (Dask)", description=_SWEEP_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sw.add_argument("scenario", help="built-in name or TOML file")
    sw.add_argument(
        "--vary", metavar="'KEY=V1;V2;...'", action="append", default=[],
        help="a key and its values (TOML, separated by ';'), e.g. --vary 'material.rho=3e-5;3e-6' (repeatable: "
        "every combination is one case)",
    )
    sw.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                    help="override a key in every case, as for run (repeatable)")
    sw.add_argument("--workers", type=int, metavar="N",
                    help="worker processes of the local Dask cluster (default: one per two cores, at least 1)")
    sw.add_argument("--scheduler", metavar="ADDRESS",
                    help="an existing Dask scheduler, e.g. tcp://host:8786, instead of a local cluster")
    sw.add_argument("--out", metavar="DIR", help="output folder (default: results/<name>-sweep/)")
    sw.add_argument("--quiet", action="store_true", help="no progress, no notes (warnings and errors only)")
    sw.add_argument("--progress", action="store_true",
                    help="a log line per finished case on stderr (default: an updating display on a terminal, "
                    "log lines otherwise)")


def _sweep(args) -> int:
    from .studies import SweepError, sweep

    say = None if args.quiet else (lambda text: print(f"percussion: {text}", file=sys.stderr, flush=True))
    mode = None if args.quiet else "log" if args.progress or not sys.stderr.isatty() else "live"
    try:
        table = sweep(args.scenario, args.vary, args.set, out=args.out, workers=args.workers,
                      scheduler=args.scheduler, progress=mode, say=say)
    except SweepError as exc:
        print(f"percussion: error: {exc}", file=sys.stderr)
        return ExitCode.INPUT
    except KeyboardInterrupt:
        print("\npercussion: sweep interrupted; the finished cases are kept, run the same command again to "
              "finish the others", file=sys.stderr)
        return ExitCode.INTERRUPTED
    for name in table.failed:
        row = next(r for r in table.rows if r["folder"] == name)
        print(f"percussion: case {name} failed: {row['message']}", file=sys.stderr)
    picture = f", regime map {table.picture.name}" if table.picture else ""
    print(
        f"percussion: sweep: {len(table.cases)} case(s): {len(table.ran)} run now, {len(table.kept)} done before, "
        f"{len(table.failed)} failed, {len(table.not_converged)} not converged; table sweep.csv, sweep.json"
        f"{picture} in {table.out}/"
    )
    return table.exit_code


_CALIBRATE_HELP = """\
Search the falling bar's uncertain parameters (obstacles' lambda_s, mu, lambda, w, c, k
and a density scale; log-scaled ranges) for the set that best reproduces the paper's
sequence (docs/paper-claims.md), with Optuna (TPE, seeded). Each trial is two sweeps (heavy
and light bar over the paper's velocities, on Dask) into DIR/trials/<hash>/, scored by
percussion.studies.claims (one term per claim, in [0, 1]; the score is their mean).
Writes to DIR (default results/calibration/):
  study.db          the Optuna study (SQLite; or the database of --storage)
  trials.csv        one row per trial: state, score, claims met, parameters, each term,
                    the pieces of each case, failed cases, wall time, folder
  best.json         the best trial: parameters, the --set lines of both bars, score,
                    terms, claims met and missed, and the printed parameters' score
  history.png       each completed trial's score and the best so far
  importance.json   from 3 completed trials: each parameter's importance (Optuna's
                    PED-ANOVA) for the score and for each claim's term
--trials N is the number of completed trials the study should hold: the same command
again resumes the study, its sampler where it stopped (no completed point is drawn
again; a killed trial is run again). Exit codes: 0 done, 2 bad input (nothing is left
behind) or no optuna, 130 interrupted. See docs/calibration.md.
"""


def _calibrate_parser(sub) -> None:
    ca = sub.add_parser(
        "calibrate", help="search the falling bar's parameters for the paper's sequence (Optuna, Dask)",
        description=_CALIBRATE_HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ca.add_argument("scenario", nargs="?", help=argparse.SUPPRESS)  # none: refused with the reason
    ca.add_argument("--trials", type=int, default=50, metavar="N",
                    help="completed trials the study should hold (default 50)")
    ca.add_argument("--workers", type=int, metavar="N",
                    help="worker processes of the local Dask cluster (default: one per two cores, at least 1)")
    ca.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler instead of a local cluster")
    ca.add_argument("--out", metavar="DIR", default="results/calibration",
                    help="output folder (default: results/calibration/)")
    ca.add_argument("--mesh", metavar="NXxNY", default="100x5", help="the trials' mesh (default 100x5)")
    ca.add_argument("--storage", metavar="URL",
                    help="an Optuna storage URL to share one study (default: sqlite:///DIR/study.db)")
    ca.add_argument("--velocities", metavar="V1,V2,...",
                    help="falling speeds in m/s for both bars instead of the paper's (heavy 0.5 ... 50, light "
                    "6.25 ... 50); claims about missing speeds score 0 (for quick checks)")
    ca.add_argument("--set", metavar="KEY=VALUE", action="append",
                    help="a solver setting for every case (repeatable; default solver.moves=0)")
    ca.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    ca.add_argument("--quiet", action="store_true", help="no line per trial on stderr")


def _no_scenario_to_calibrate(name: str) -> str:
    """Why ``calibrate NAME`` is refused: the study is that of the paper's 2-D bars; a 3-D
    scenario is named as such."""
    from .scenario import ScenarioError, load

    try:
        sc = load(name)
        dims = {sc.geometry.dim} | {item.dim for item in (*sc.obstacles, *sc.clamped, *sc.percussions)}
    except (ScenarioError, OSError):
        dims = set()
    study = ("calibrate takes no scenario: it searches the parameters of the paper's 2-D falling bars (falling-bar "
             "and falling-bar-light) against the paper's claims (docs/paper-claims.md)")
    if 3 in dims:
        return f"{study}, which are about those 2-D bars only: {name!r} is 3-D and has none to be scored by; " \
               f"run or sweep it instead"
    return f"{study}; give no scenario ({name!r})"


def _calibrate(args) -> int:
    say = None if args.quiet else (lambda text: print(f"percussion: {text}", file=sys.stderr, flush=True))
    from .studies.calibrate import DEFAULT_SETS, CalibrateError, calibrate

    kwargs = {}
    try:
        if args.scenario is not None:
            raise CalibrateError(_no_scenario_to_calibrate(args.scenario))
        if args.velocities is not None:
            try:
                v = [float(x) for x in args.velocities.split(",") if x.strip()]
            except ValueError:
                raise CalibrateError(f"--velocities {args.velocities!r}: give speeds in m/s separated by commas") \
                    from None
            kwargs = {"heavy_velocities": v, "light_velocities": v}
        result = calibrate(args.trials, args.out, workers=args.workers, scheduler=args.scheduler, mesh=args.mesh,
                           storage=args.storage, sets=args.set if args.set is not None else DEFAULT_SETS,
                           seed=args.seed, say=say, **kwargs)
    except CalibrateError as exc:
        print(f"percussion: error: {exc}", file=sys.stderr)
        return ExitCode.INPUT
    except KeyboardInterrupt:
        print("\npercussion: calibration interrupted; run the same command again to resume the study",
              file=sys.stderr)
        return ExitCode.INTERRUPTED
    b = result.best
    best = (f"best trial {b['trial']}: score {b['score']:.3f}, {len(b['met'])} of {len(b['terms'])} claims met"
            if b else "no completed trial")
    print(f"percussion: calibrate: {sum(r['state'] == 'COMPLETE' for r in result.rows)} completed trial(s), "
          f"{result.ran} run now; {best}; trials.csv, best.json in {result.out}/")
    return ExitCode.OK


_REPRODUCE_HELP = """\
Run the paper's studies and write a report: the heavy and the light falling bar over the
paper's speeds with the printed and the calibrated parameters, the mesh-objectivity
study, the ring and the slab, and every claim of the paper (docs/paper-claims.md) checked against them.
Writes to DIR (default results/reproduction/):
  report.md         the report, with its pictures in img/
  report.html       the same as one self-contained page (pictures embedded)
  claims.json/.csv  the claims table: the paper's words, the rule, per parameter set
                    the term, the verdict and what the product gave
  run.json          wall time, cases run and kept, the machine
  runs/             the cases (`percussion sweep` folders)
The full run uses the paper's meshes (bars 200 x 10; the ring and the slab at their
scenarios' sizes; 37 minutes measured on 2 cores); --quick coarse ones and fewer speeds (a
few minutes). The same command into the same DIR reuses every finished case. Exit codes:
0 all converged, 2 bad input, 3 some cases not converged, 4 some failed (the report is
written in both), 130 interrupted. See docs/reproduction.md.
"""


def _reproduce_parser(sub) -> None:
    rp = sub.add_parser(
        "reproduce", help="run the paper's studies and write the report (Markdown and HTML)",
        description=_REPRODUCE_HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    rp.add_argument("--quick", action="store_true", help="coarse meshes and fewer speeds (a few minutes)")
    rp.add_argument("--out", metavar="DIR", help="output folder (default: results/reproduction/)")
    rp.add_argument("--workers", type=int, metavar="N",
                    help="worker processes of the local Dask cluster (default: one per two cores, at least 1)")
    rp.add_argument("--quiet", action="store_true", help="no progress, no notes (warnings and errors only)")


def _reproduce(args, argv: list[str]) -> int:
    from .studies.reproduction import ReproduceError, reproduce

    say = None if args.quiet else (lambda text: print(f"percussion: {text}", file=sys.stderr, flush=True))
    command = shlex.join(["percussion", *argv])  # run.json records the command as it was given
    try:
        r = reproduce(args.quick, args.out, workers=args.workers, progress=None if args.quiet else "log", say=say,
                      command=command)
    except ReproduceError as exc:
        print(f"percussion: error: {exc}", file=sys.stderr)
        return ExitCode.INPUT
    except KeyboardInterrupt:
        print("\npercussion: reproduce interrupted; the finished cases are kept, run the same command again to "
              "finish", file=sys.stderr)
        return ExitCode.INTERRUPTED
    t = r.results.timing
    counts = {p: sum(e[p]["verdict"] == "agrees" for e in r.claims) for p in ("printed", "calibrated")}
    print(f"percussion: reproduce: {t['ran']} case(s) run, {t['kept']} kept, {t['wall_s']:.0f} s; claims agreeing: "
          f"printed {counts['printed']} of {len(r.claims)}, calibrated {counts['calibrated']}; report.md, report.html "
          f"in {r.out}/")
    return r.exit_code


def _progress_mode(args) -> str | None:
    """The progress display (``percussion.progress``), all on stderr: none with
    ``--quiet``; log lines with ``--progress``; else one live line when stderr is a
    terminal, nothing when it is not."""
    if args.quiet:
        return None
    if args.progress:
        return "log"
    return "live" if sys.stderr.isatty() else None


def _seconds(text: str) -> float:
    """A number of seconds, 0 or more (``--checkpoint-every``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: give a finite number of seconds, 0 or more")
    return value


def _run(args) -> int:
    from .api import run

    return run(args.scenario, args.set, args.out, restart=args.restart, force=args.force,
               progress=_progress_mode(args), quiet=args.quiet, checkpoint_every=args.checkpoint_every)


def main(argv=None) -> int:
    from .mesh import MeshError
    from .output.report import OutputFolderError
    from .scenario import ScenarioError, builtin_names, builtin_text
    from .solver import CheckpointError

    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    args = _parser().parse_args(argv)
    try:
        if args.command == "scenarios":
            from .scenario import load

            names = builtin_names()
            width = max(map(len, names))
            for name in names:
                print(f"{name:<{width}}  {load(name).description or ''}".rstrip())
            return ExitCode.OK
        if args.command == "show":
            print(builtin_text(args.name), end="")
            return ExitCode.OK
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "calibrate":
            return _calibrate(args)
        if args.command == "reproduce":
            return _reproduce(args, argv)
        return _run(args)
    except (ScenarioError, MeshError, CheckpointError, OutputFolderError) as exc:
        print(f"percussion: error: {exc}", file=sys.stderr)
        return ExitCode.INPUT


if __name__ == "__main__":
    sys.exit(main())
