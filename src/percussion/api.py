"""Python API: load a scenario, solve it, get a :class:`~percussion.result.Result`.

>>> import percussion
>>> scenario = percussion.load("falling-bar", ["mesh.nx=40", "mesh.ny=2"])
>>> result = percussion.solve(scenario)          # doctest: +SKIP
>>> result.U_plus, result.beta_plus, result.objective   # doctest: +SKIP

:func:`run` is ``percussion run`` as a function: the command and each case of a sweep
(:mod:`percussion.studies.child`) call it, so both write the same files and say the same.
"""

from __future__ import annotations

import contextlib
import io
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from typing import Callable, TextIO

from . import scenario as _scenario
from .exit_codes import ExitCode
from .discrete import discretize
from .mesh import build_mesh
from .plausibility import damage_length_warning
from .result import Result
from .scenario import Scenario, ScenarioError
from .solver import CHECKPOINT_INTERVAL_S, Checkpoint, load_checkpoint, solve_problem

__all__ = ["load", "solve", "run"]


def load(source: str | Path, overrides=()) -> Scenario:
    """A built-in scenario by name, or a TOML file, with ``KEY=VALUE`` overrides."""
    return _scenario.load(source, overrides)


def _state_from_result(scenario: Scenario, mesh, path: Path, beta_before, U_before):
    """``β+`` (and, with ``from_velocity``, ``U+``) of an earlier run's ``result.vtu`` as
    the state before this collision; the earlier mesh must be this one. With a
    ``[thermal]`` table, also the temperature before: the earlier ``T_plus`` cell field
    when the result has one (then ``thermal.temperature_before`` must not be given), else
    None (the uniform ``thermal.temperature_before``)."""
    from .mesh import MeshError
    from .output.vtu import read_vtu

    import meshio

    where = f"{scenario.source}: before.from = {scenario.before.from_result!r}"
    if not Path(path).is_file():
        what = "is a directory, not a result.vtu" if Path(path).is_dir() else "does not exist"
        raise ScenarioError(
            f"{where}: {path} {what} (before.from is relative to the scenario file's folder; "
            f"run the earlier collision first, or give its result.vtu's path)"
        )
    said = io.StringIO()
    try:  # meshio prints and exits on some files it cannot parse: keep both in the message
        with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
            earlier, points, cell_fields = read_vtu(path)
    except (MeshError, OSError, ValueError, meshio.ReadError, SystemExit) as exc:
        detail = " ".join(said.getvalue().split()).removeprefix("Error: ")
        detail = detail if isinstance(exc, SystemExit) else f"{exc}" + (f" ({detail})" if detail else "")
        raise ScenarioError(f"{where}: cannot read the earlier result: {detail or 'meshio gave up on it'}") from None
    same = (
        earlier.dim == mesh.dim
        and earlier.n_nodes == mesh.n_nodes
        and earlier.n_cells == mesh.n_cells
        and np.array_equal(earlier.cells, mesh.cells)
        and np.allclose(earlier.nodes, mesh.nodes, rtol=0.0, atol=1e-9 * float(np.ptp(mesh.nodes, axis=0).max()))
    )
    if not same:
        dims = ("", "") if earlier.dim == mesh.dim else (f"{earlier.dim}-D, ", f"{mesh.dim}-D, ")
        raise ScenarioError(
            f"{where}: the earlier result's mesh ({dims[0]}{earlier.n_nodes} nodes, {earlier.n_cells} cells) "
            f"is not this scenario's mesh ({dims[1]}{mesh.n_nodes} nodes, {mesh.n_cells} cells)"
        )
    for name in ("beta_plus",) + (("U_plus",) if scenario.before.from_velocity else ()):
        if name not in points:
            raise ScenarioError(f"{where}: the earlier result has no point field {name!r}")
    if beta_before is None:
        beta_before = np.clip(points["beta_plus"], 0.0, 1.0)
    if U_before is None and scenario.before.from_velocity:
        U_before = points["U_plus"]
    T_before = None
    thermal = scenario.thermal
    if thermal is not None and "T_plus" in cell_fields:  # successive collisions: the temperature carries over
        if thermal.temperature_before is not None:
            raise ScenarioError(
                f"{where}: thermal.temperature_before = {thermal.temperature_before:g} and the earlier result's "
                f"T_plus are both given: the temperature before is the earlier result's T_plus; remove "
                f"thermal.temperature_before"
            )
        T_before = np.asarray(cell_fields["T_plus"], dtype=float)
        if T_before.shape != (mesh.n_cells,) or not np.all(np.isfinite(T_before)) or np.any(T_before <= 0):
            raise ScenarioError(f"{where}: the earlier result's T_plus is not a cell field of absolute temperatures")
    return beta_before, U_before, T_before


def _coarse_problem(scenario: Scenario, problem):
    """``(coarse, why)``: the problem on the mesh of twice the element size
    (:func:`percussion.mesh.coarser`) for the ``coarse`` start, with the state before
    restricted onto it, or ``None`` and the reason when there is no coarser mesh or it
    does not resolve the scenario's boundary conditions."""
    from .mesh import MeshError, coarser
    from .transfer import interpolate

    coarse = coarser(scenario)
    if coarse is None:
        return None, "there is no coarser mesh (a mesh file, or a single cell)"
    try:
        mesh = build_mesh(coarse)
        nodes = mesh.nodes
        # (clipped: the shape functions sum to 1 only to rounding)
        beta = np.clip(interpolate(problem.mesh, problem.beta_before, nodes), 0.0, 1.0)
        U = interpolate(problem.mesh, problem.U_before.reshape(-1, problem.dim), nodes)
        return discretize(coarse, mesh=mesh, beta_before=beta, U_before=U), ""
    except (MeshError, ScenarioError) as exc:
        return None, f"the mesh of twice the element size does not fit the scenario ({exc})"


def solve(
    scenario: Scenario,
    restart: str | Path | Checkpoint | None = None,
    checkpoint: str | Path | None = None,
    progress: Callable[[dict], None] | None = None,
    beta_before=None,
    U_before=None,
    on_start: Callable[[], None] | None = None,
    checkpoint_interval: float = CHECKPOINT_INTERVAL_S,
) -> Result:
    """Solve the collision of ``scenario``.

    ``restart``: a checkpoint file (or loaded :class:`Checkpoint`) to continue from;
    ``checkpoint``: where to write the solver state: at the end of each start and of each
    of its stages, and after an outer iteration ``checkpoint_interval`` seconds or more
    after the start's last state written (0: after every outer iteration);
    ``progress``: called with each outer iteration's diagnostics;
    ``beta_before`` ``(n,)``, ``U_before`` ``(n, dim)``: nodal fields replacing the
    scenario's uniform damage and rigid velocity before the collision;
    ``on_start``: called once the problem is built and the checkpoint read, before solving.
    Raises :class:`~percussion.solver.SolverFailure` when the solver breaks down.
    """
    mesh = build_mesh(scenario)
    earlier = scenario.result_before_path()
    T_before = None
    if earlier is not None:
        beta_before, U_before, T_before = _state_from_result(scenario, mesh, earlier, beta_before, U_before)
    problem = discretize(scenario, mesh=mesh, beta_before=beta_before, U_before=U_before)
    # what the run tells: how the mesh was made, the setup's own warnings, the damage length against the mesh
    length = damage_length_warning(scenario.material, mesh.h)
    problem = replace(problem, warnings=mesh.notes + problem.warnings + ((length,) if length else ()))
    coarse = None
    if "coarse" in scenario.solver.starts:
        coarse, why = _coarse_problem(scenario, problem)
        if coarse is None:  # the user asked for it: say why it does not run
            left = [s for s in scenario.solver.starts if s != "coarse"]
            instead = "the other starts run" if left else "the direct start runs instead"
            problem = replace(problem, warnings=problem.warnings + (f"the coarse start is left out: {why}; {instead}",))
    if isinstance(restart, (str, Path)):
        restart = load_checkpoint(restart)
    scenario_dict = _scenario.to_dict(scenario)
    if on_start is not None:
        on_start()
    t0 = time.perf_counter()
    best, outputs, failures = solve_problem(
        problem,
        scenario.solver,
        restart=restart,
        checkpoint_path=checkpoint,
        scenario_dict=scenario_dict,
        progress=progress,
        coarse=coarse,
        checkpoint_interval=checkpoint_interval,
    )
    return Result(
        scenario=scenario,
        problem=problem,
        U=best.U,
        beta=best.beta,
        q=best.q,
        stress=best.stress,
        pressure=best.pressure,
        contact_reaction=best.contact_reaction,
        kkt=best.kkt,
        converged=best.converged,
        iterations=sum(o.iterations for o in outputs),
        conic_iterations=sum(o.conic_iterations for o in outputs),
        wall_time_s=time.perf_counter() - t0,
        history=[{"start": o.name, **h} for o in outputs for h in o.history],
        starts=[
            {
                "name": o.name,
                "objective": o.objective,
                "converged": o.converged,
                "kkt_residual": o.kkt["total"],
                "iterations": o.iterations,
                "conic_iterations": o.conic_iterations,
                "wall_time_s": o.wall_time_s,
                "report": o.report.to_dict(),
                **({"moves": o.moves} if o.moves else {}),
            }
            for o in outputs
        ]
        + [{"name": name, "failed": message} for name, message in failures.items()],
        start=best.name,
        start_states={o.name: (o.U, o.beta) for o in outputs},
        T_before=T_before,
    )


def run(
    source: str | Path,
    overrides=(),
    out: str | Path | None = None,
    restart: str | Path | None = None,
    force: bool = False,
    progress: str | None = None,
    quiet: bool = False,
    stdout: TextIO | None = None,
    stderr: TextIO | None = None,
    checkpoint_every: float = CHECKPOINT_INTERVAL_S,
) -> ExitCode:
    """``percussion run SOURCE --set OVERRIDES --out OUT``: load the scenario, solve it and
    write its outputs into ``out`` (default ``results/<name>/``), saying what the command
    says: the result line on ``stdout``, the notes, warnings and errors on ``stderr``
    (default ``sys.stdout``, ``sys.stderr``). ``progress``: ``"live"``, ``"log"`` or None
    (:class:`percussion.progress.Progress`); ``quiet``: no note of where the results go;
    ``checkpoint_every``: the seconds between the checkpoints written while a start runs
    (:func:`solve`'s ``checkpoint_interval``).

    Returns the command's :class:`~percussion.exit_codes.ExitCode`: ``OK``;
    ``INPUT`` (a scenario, mesh, checkpoint or output folder refused, with its
    ``percussion: error:`` line; nothing written); ``NOT_CONVERGED`` (outputs written);
    ``SOLVER`` (no result; the checkpoint is kept). ``KeyboardInterrupt`` is told and
    returned as ``INTERRUPTED``."""
    from .mesh import MeshError
    from .output.report import OutputFolderError
    from .solver import CheckpointError

    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    try:
        return _run(source, overrides, out, restart, force, progress, quiet, stdout, stderr, checkpoint_every)
    except (ScenarioError, MeshError, CheckpointError, OutputFolderError) as exc:
        print(f"percussion: error: {exc}", file=stderr)
        return ExitCode.INPUT


def _run(source, overrides, out, restart, force, progress, quiet, stdout, stderr, checkpoint_every) -> ExitCode:
    from .output.report import check_output_folder, clear_outputs, write_outputs
    from .progress import Progress
    from .solver import SolverFailure

    scenario = load(source, overrides)
    out = Path(out) if out is not None else Path("results") / scenario.name
    checkpoint = out / "checkpoint.npz"
    # continuing the folder's own run (--restart DIR/checkpoint.npz, parameters possibly
    # changed) replaces its results by design; anything else must match them or --force
    own_restart = restart is not None and Path(restart).resolve() == checkpoint.resolve()
    check_output_folder(out, _scenario.to_dict(scenario), force=force or own_restart)
    if not quiet:
        print(f"percussion: {scenario.name} -> {out}/", file=stderr, flush=True)
    t0 = time.perf_counter()
    shown = None if progress is None else Progress(scenario.solver.q_path, progress, stream=stderr)
    try:
        try:
            result = solve(scenario, restart=restart, checkpoint=checkpoint, progress=shown,
                           on_start=lambda: clear_outputs(out), checkpoint_interval=checkpoint_every)
        finally:  # the live line goes before anything else is printed
            if shown is not None:
                shown.close()
    except SolverFailure as exc:
        print(f"percussion: solver failure: {exc}", file=stderr)
        if checkpoint.exists():
            print(f"percussion: the last good state is in {checkpoint}; see docs/troubleshooting.md", file=stderr)
        return ExitCode.SOLVER
    except KeyboardInterrupt:
        print(f"\npercussion: interrupted; {checkpoint} holds the last state saved "
              f"(continue with --restart {checkpoint})", file=stderr)
        return ExitCode.INTERRUPTED
    for start in result.starts:
        if "failed" in start:
            print(f"percussion: warning: start '{start['name']}' broke down, the other start(s) gave the "
                  f"answer: {start['failed']}", file=stderr)
    for warning in result.problem.warnings:
        print(f"percussion: warning: {warning}", file=stderr)
    written = write_outputs(result, out)
    s = written["summary"]
    if s["ambiguity"]:
        print(f"percussion: warning: {s['ambiguity']} (summary.json -> minima)", file=stderr)
    for name, what in s["degraded"].items():
        print(f"percussion: warning: start '{name}' took degraded steps: {what} (see docs/troubleshooting.md)",
              file=stderr)
    degraded = f", DEGRADED steps in {len(s['degraded'])} start(s)" if s["degraded"] else ""
    if s["ambiguity"]:
        degraded += ", PIECE COUNT UNCERTAIN"
    if s["almost_solved_steps"]:
        degraded += f" ({s['almost_solved_steps']} of {s['velocity_steps']} velocity steps almost solved)"
    debris = f" ({s['n_debris']} of them mesh-scale debris)" if s["n_debris"] else ""
    print(
        f"percussion: {scenario.name}: J = {s['objective']:.6e}, KKT = {s['kkt_residual']:.1e}, "
        f"{s['n_fragments']} piece(s){debris}, kinetic energy {s['kinetic_energy_before']:.4e} -> "
        f"{s['kinetic_energy_after']:.4e}, {'converged' if s['converged'] else 'NOT converged'}{degraded} "
        f"in {time.perf_counter() - t0:.1f} s; results in {out}/",
        file=stdout,
    )
    if not s["converged"]:
        more = 2 * scenario.solver.max_iterations
        print(
            f"percussion: not converged within solver.max_iterations = {scenario.solver.max_iterations} "
            f"(KKT residual {s['kkt_residual']:.1e}, asked {scenario.solver.kkt_tolerance:g}); continue with "
            f"--restart {checkpoint} --set solver.max_iterations={more}",
            file=stderr,
        )
        return ExitCode.NOT_CONVERGED
    return ExitCode.OK
