"""Python API: load a scenario, solve it, get a :class:`~percussion.result.Result`.

>>> import percussion
>>> scenario = percussion.load("falling-bar", ["mesh.nx=40", "mesh.ny=2"])
>>> result = percussion.solve(scenario)          # doctest: +SKIP
>>> result.U_plus, result.beta_plus, result.objective   # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import io
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from typing import Callable

from . import scenario as _scenario
from .discrete import discretize
from .mesh import build_mesh
from .plausibility import damage_length_warning
from .result import Result
from .scenario import Scenario, ScenarioError
from .solver import Checkpoint, load_checkpoint, solve_problem

__all__ = ["load", "solve"]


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
        earlier.n_nodes == mesh.n_nodes
        and earlier.n_cells == mesh.n_cells
        and np.array_equal(earlier.cells, mesh.cells)
        and np.allclose(earlier.nodes, mesh.nodes, rtol=0.0, atol=1e-9 * float(np.ptp(mesh.nodes, axis=0).max()))
    )
    if not same:
        raise ScenarioError(
            f"{where}: the earlier result's mesh ({earlier.n_nodes} nodes, {earlier.n_cells} cells) "
            f"is not this scenario's mesh ({mesh.n_nodes} nodes, {mesh.n_cells} cells)"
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
        U = interpolate(problem.mesh, problem.U_before.reshape(-1, 2), nodes)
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
) -> Result:
    """Solve the collision of ``scenario``.

    ``restart``: a checkpoint file (or loaded :class:`Checkpoint`) to continue from;
    ``checkpoint``: where to write the solver state after every outer iteration;
    ``progress``: called with each outer iteration's diagnostics;
    ``beta_before`` ``(n,)``, ``U_before`` ``(n, 2)``: nodal fields replacing the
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
