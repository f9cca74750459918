"""Everything a run writes: ``summary.json``, ``result.vtu``, ``lines.csv`` and the pictures.

``summary.json`` is a contract other tools read; its keys are listed in
:func:`summary` and in the README. Every picture's title names the scenario, the impact
speed ``|U-|`` (and the applied impulse when there is one), the regime and the number
of pieces.

A 3-D result (a :class:`~percussion.mesh.HexMesh`) gets the same files with its own
pictures (:mod:`.plots3d`: the surface coloured by β+ and by piece, β+ and ``|U+|`` on
the three mid-planes, the temperature rise on them) and volumes in place of areas in
the summary (:func:`summary`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..post.energy import energy_balance
from ..pieces import cell_mean, find_fragments, is_debris
from ..post.lines import default_heights, lines_csv_text, mid_depth, sample_lines
from ..post.regime import OPENING, classify, fragment_motions
from ..post.thermal import Temperature, temperature, thermal_summary
from ..result import Result
from ..scenario import to_dict
from ..solver.report import describe_degraded
from .files import atomic_write_text
from .units import units_block
from .conditions import Conditions
from .plots import DAMAGE_LABEL, plot_damage, plot_divergence, plot_fragments, plot_lines, plot_temperature, plot_velocity
from .plots3d import outlines_of, plot_sections, plot_surface_damage, plot_surface_pieces
from .vtu import write_vtu

__all__ = [
    "summary",
    "temperature_of",
    "degraded_steps",
    "minima",
    "moves_block",
    "ambiguity",
    "write_outputs",
    "clear_outputs",
    "check_output_folder",
    "differing_keys",
    "recorded_parameters",
    "OutputFolderError",
    "regime",
    "fragment_dicts",
    "title_tag",
    "vtu_field_data",
    "FRAGMENT_THRESHOLD",
    "HOTTEST_TIE",
    "hottest_cells",
    "OUTPUT_FILES",
    "OUTPUT_FILES_3D",
    "nodal",
    "stress_tensor_cells",
]

FRAGMENT_THRESHOLD = 0.5  # a cell is sound when its mean β+ is above this
# stationary points whose J is within this relative gap of the best are close enough in
# J for the prediction to be in doubt when their pieces differ
AMBIGUITY_GAP = 0.005
# two starts ending within this relative gap of J, with the same pieces, found one point
SAME_POINT = 1e-6
# cells whose temperature rise is within this share of the largest are as hot as the hottest
# (the mirror cell of a symmetric body differs from it by rounding, ~1e-10)
HOTTEST_TIE = 1e-6

OUTPUT_FILES = (
    "summary.json",
    "result.vtu",
    "damage.png",
    "velocity.png",
    "divergence.png",
    "fragments.png",
    "lines.csv",
    "lines.png",
    "temperature.png",  # [thermal] only
    "damage_sections.png",  # 3-D only
    "velocity_sections.png",  # 3-D only
)
#: the pictures of a 3-D result (the others of :data:`OUTPUT_FILES` are 2-D only)
OUTPUT_FILES_3D = (
    "summary.json", "result.vtu", "damage.png", "fragments.png", "damage_sections.png", "velocity_sections.png",
    "lines.csv", "lines.png", "temperature.png",
)


class OutputFolderError(ValueError):
    """The output folder holds the results of another scenario (see :func:`check_output_folder`)."""


def _flatten(obj, prefix: str = "") -> dict:
    """``{"mesh.nx": 200, "obstacles[0].lambda_s": 100.0, ...}``: dicts by ``.``, lists of
    dicts by ``[i]``; other lists are values."""
    if isinstance(obj, dict):
        out = {}
        for key, value in obj.items():
            out.update(_flatten(value, f"{prefix}.{key}" if prefix else str(key)))
        return out
    if isinstance(obj, list) and obj and all(isinstance(v, dict) for v in obj):
        out = {}
        for i, value in enumerate(obj):
            out.update(_flatten(value, f"{prefix}[{i}]"))
        return out
    return {prefix: obj}


def differing_keys(a: dict, b: dict) -> list[str]:
    """The dotted keys whose values differ between two scenario dictionaries (``to_dict``),
    a key present in only one of them included; sorted."""
    fa, fb = _flatten(a), _flatten(b)
    return sorted(k for k in fa.keys() | fb.keys() if k not in fa or k not in fb or fa[k] != fb[k])


def recorded_parameters(out_dir: str | Path) -> dict | None:
    """The scenario whose results ``out_dir`` holds: ``summary.json``'s ``parameters``, or
    (an interrupted run: no summary) the scenario recorded in ``checkpoint.npz``; None
    for a folder holding neither. Raises :class:`OutputFolderError` for a summary that
    cannot be read."""
    out = Path(out_dir)
    summary_path = out / "summary.json"
    if summary_path.is_file():
        try:
            parameters = json.loads(summary_path.read_text(encoding="utf-8"))["parameters"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise OutputFolderError(
                f"{out}/ holds a summary.json that cannot be read ({type(exc).__name__}: {exc}), so whose "
                "results it holds is unknown; run with --force to replace them, or --out DIR to write elsewhere"
            ) from None
        return parameters if isinstance(parameters, dict) else None
    if (out / "checkpoint.npz").is_file():
        from ..solver import CheckpointError, load_checkpoint

        try:
            return load_checkpoint(out / "checkpoint.npz").scenario
        except CheckpointError:
            return None
    return None


def check_output_folder(out_dir: str | Path, parameters: dict, force: bool = False) -> None:
    """Refuse to write into ``out_dir`` when it holds the results (or the checkpoint of an
    interrupted run) of another scenario: ``parameters`` (``to_dict`` of the new scenario)
    against :func:`recorded_parameters`. Raises :class:`OutputFolderError` naming the
    differing keys, unless ``force``."""
    if force:
        return
    recorded = recorded_parameters(out_dir)
    if recorded is None:
        return
    keys = differing_keys(recorded, parameters)
    if not keys:
        return
    shown = ", ".join(keys[:8]) + (f" and {len(keys) - 8} more" if len(keys) > 8 else "")
    source = "summary.json" if (Path(out_dir) / "summary.json").is_file() else "checkpoint.npz"
    name = parameters.get("name")
    whose = (f"{name} with other parameters" if recorded.get("name") == name
             else f"another scenario, {recorded.get('name')!r}")
    raise OutputFolderError(
        f"{Path(out_dir)}/ holds the results of {whose} (its {source} differs in {shown}); "
        "run with --force to replace them, or --out DIR to write elsewhere"
    )


def clear_outputs(out_dir: str | Path) -> None:
    """Remove the results of an earlier run from ``out_dir`` (the checkpoint stays) and the
    temporary files an interrupted run may have left, so that after a failure no stale
    result stands next to the new checkpoint."""
    out = Path(out_dir)
    if not out.is_dir():
        return
    for name in OUTPUT_FILES:
        (out / name).unlink(missing_ok=True)
    for name in OUTPUT_FILES + ("checkpoint.npz",):
        for leftover in list(out.glob(f".{Path(name).stem}.*.tmp*")) + list(out.glob(f".{name}.*.tmp")):
            leftover.unlink(missing_ok=True)


def nodal(result: Result, U: np.ndarray) -> np.ndarray:
    """An interleaved velocity ``(dim·n,)`` of ``result`` as nodal vectors ``(n, dim)``."""
    return np.asarray(U, dtype=float).reshape(-1, result.mesh.dim)


def _U_plus(result: Result) -> np.ndarray:
    return result.U_plus if result.mesh.dim == 2 else nodal(result, result.U)


def _U_before(result: Result) -> np.ndarray:
    return result.U_before if result.mesh.dim == 2 else nodal(result, result.problem.U_before)


def _impact_speed(result: Result) -> float:
    return float(np.linalg.norm(_U_before(result), axis=1).max(initial=0.0))


def _impulse(result: Result) -> float:
    """``|∫_ΓP P|``: the total applied impulse (N s per mm of depth in 2-D, N s in 3-D)."""
    return float(np.linalg.norm(nodal(result, result.problem.external_load).sum(axis=0)))


def _strain_rate_norm(result: Result) -> np.ndarray:
    """Cell mean over the Gauss points of ``||E(U+)||`` (``result.strain_rate_norm`` in 2-D)."""
    if result.mesh.dim == 2:
        return result.strain_rate_norm
    e = (result.problem.strain_rate @ result.U).reshape(result.mesh.n_cells, result.problem.weights.size //
                                                         result.mesh.n_cells, -1)
    return np.linalg.norm(e, axis=2).mean(axis=1)


def _measure_key(mesh) -> str:
    """``area`` in 2-D, ``volume`` in 3-D: the name of a piece's or a zone's measure."""
    return "volume" if mesh.dim == 3 else "area"


#: the order of a symmetric tensor's six components in VTK (ParaView): xx, yy, zz, xy, yz, xz
_VTK_TENSOR = (0, 1, 2, 5, 3, 4)


def stress_tensor_cells(result: Result) -> np.ndarray:
    """The cell mean of the percussion stress as VTK's six symmetric-tensor components
    ``[Σxx, Σyy, Σzz, Σxy, Σyz, Σxz]`` (N s/mm², 3-D): the stored strain-vector form
    ``[Σxx, Σyy, Σzz, √2 Σyz, √2 Σxz, √2 Σxy]`` with its shear parts divided by √2."""
    m = result.mesh.n_cells
    sigma = np.asarray(result.stress, dtype=float).reshape(m, -1, 6).mean(axis=1)
    sigma[:, 3:] /= np.sqrt(2.0)
    return sigma[:, _VTK_TENSOR]


def regime(result: Result) -> dict:
    """:func:`percussion.post.regime.classify` of ``β+``, with ``div U+`` and the velocity scale."""
    return classify(
        result.mesh,
        result.beta,
        div_U_plus=result.div_U_plus,
        velocity_scale=result.problem.velocity_scale(),
        threshold=FRAGMENT_THRESHOLD,
    )


def fragment_dicts(result: Result, fragments) -> list[dict]:
    """Each fragment's summary: :meth:`Fragment.to_dict`, its motion (:func:`fragment_motions`)
    and whether it is mesh-scale debris (:func:`percussion.pieces.is_debris`)."""
    body = float(result.mesh.cell_measures.sum())
    return [
        {**f.to_dict(), **m, "debris": is_debris(f, body)} for f, m in zip(fragments, fragment_motions(result, fragments))
    ]


def _pieces(fragments, body_measure: float) -> int:
    """The pieces that are not mesh-scale debris."""
    return sum(not is_debris(f, body_measure) for f in fragments)


def degraded_steps(result: Result) -> dict[str, str]:
    """Per start whose path left the normal route (a velocity step that fell back to
    Clarabel or was redone by it, a damage step short of stationarity), what happened:
    ``{start: "3 of 30 velocity steps fell back ..."}``; empty for a healthy run."""
    return {s["name"]: describe_degraded(s["report"]) for s in result.starts if "report" in s and s["report"]["degraded"]}


def almost_solved_steps(result: Result) -> tuple[int, int]:
    """``(almost solved, all)`` velocity steps over the finished starts."""
    reports = [s["report"] for s in result.starts if "report" in s]
    return sum(r["almost_solved"] for r in reports), sum(r["velocity_steps"] for r in reports)


def minima(result: Result, fragments=None) -> list[dict]:
    """The distinct stationary points the starts ended at, lowest ``J`` first: ``J``, its
    relative ``gap`` to the best, ``n_fragments``, each piece's area, velocity and motion,
    the regime, and the ``starts`` that found it. Starts whose ``J`` agree to
    :data:`SAME_POINT` with the same number of pieces count as one point."""
    points: list[dict] = []
    best = result.objective
    runs = {n: result if n == result.start else result.at_start(n) for n in result.start_states}
    for start, r in sorted(runs.items(), key=lambda item: item[1].objective):
        J = r.objective
        if start == result.start and fragments is not None:
            frags = fragments
        else:
            frags, _ = find_fragments(r.mesh, r.beta, _U_plus(r), FRAGMENT_THRESHOLD)
        same = [
            p for p in points
            if abs(p["objective"] - J) <= SAME_POINT * abs(best) and p["n_fragments"] == len(frags)
        ]
        if same:
            same[0]["starts"].append(start)
            continue
        motions = fragment_motions(r, frags)
        points.append(
            {
                "starts": [start],
                "objective": J,
                "gap": (J - best) / abs(best) if best else 0.0,
                "n_fragments": len(frags),
                "n_pieces_without_debris": _pieces(frags, float(r.mesh.cell_measures.sum())),
                "regime": regime(r)["regime"],
                "fragments": [
                    {_measure_key(r.mesh): float(f.measure), "velocity": [float(v) for v in f.velocity], "motion": m["motion"],
                     "rotates": m["rotates"]}
                    for f, m in zip(frags, motions)
                ],
            }
        )
    return points


def ambiguity(points: list[dict]) -> str:
    """A sentence when a stationary point within :data:`AMBIGUITY_GAP` of the best has
    another number of pieces (the prediction is then in doubt); empty otherwise."""
    if not points:
        return ""
    best = points[0]
    # the pieces that are not mesh-scale debris: a cell cut out more or less is no other prediction
    key = "n_pieces_without_debris"
    rivals = [p for p in points[1:] if p["gap"] <= AMBIGUITY_GAP and p[key] != best[key]]
    if not rivals:
        return ""
    p = rivals[0]
    return (
        f"start '{p['starts'][0]}' ended {100 * p['gap']:.2g} % above the best J with "
        f"{p[key]} piece(s) instead of {best[key]} (mesh-scale debris not counted): the piece count is not certain"
    )


def moves_block(result: Result) -> dict:
    """What the non-local moves (:mod:`percussion.solver.moves`) did: from which start,
    how many local solves were made and kept, ``J`` before and after, and every local solve
    (kind, pieces, floor, ``J``, accepted). ``tried = 0`` when there was nothing to move."""
    for s in result.starts:
        records = s.get("moves")
        if records:
            before = records[0]["objective_before"]
            accepted = [r for r in records if r["accepted"]]
            after = accepted[-1]["objective"] if accepted else before
            return {
                "from": s["name"].removesuffix("+moves"),
                "tried": len(records),
                "accepted": len(accepted),
                "objective_before": before,
                "objective_after": after,
                "relative_change": (after - before) / abs(before) if before else 0.0,
                "local_solves": records,
            }
    return {"from": result.start, "tried": 0, "accepted": 0, "local_solves": []}


def temperature_of(result: Result) -> Temperature | None:
    """The temperature after the collision (:func:`percussion.post.thermal.temperature`)
    when the scenario has a ``[thermal]`` table, None otherwise; ``T-`` is the earlier
    result's ``T_plus`` when the run carried it over (``result.T_before``)."""
    if result.scenario.thermal is None:
        return None
    return temperature(result, result.scenario.thermal, result.T_before)


def hottest_cells(T_rise: np.ndarray) -> np.ndarray:
    """The cells as hot as the hottest: a rise of at least ``(1 − HOTTEST_TIE)`` times the
    largest (the hottest first, then by cell index), e.g. both cells of a symmetric pair."""
    T_rise = np.asarray(T_rise, dtype=float)
    top = int(np.argmax(T_rise))
    tied = np.flatnonzero(T_rise >= (1.0 - HOTTEST_TIE) * T_rise[top]) if T_rise[top] > 0 else np.array([top])
    return np.concatenate([[top], tied[tied != top]]).astype(np.int64)


def summary(result: Result, fragments=None, temp: Temperature | None = None) -> dict:
    """The ``summary.json`` dictionary (plain JSON types only); ``fragments`` as found by
    :func:`find_fragments` and ``temp`` by :func:`temperature_of` when the caller has them
    already. ``units`` names the unit of every number (:mod:`percussion.output.units`).
    With a ``[thermal]`` table it has ``thermal`` (:func:`thermal_summary`, its ``hottest``
    with ``tied``: the other cells of :func:`hottest_cells`), else not.

    A 3-D result has the same keys but for the measures: ``mesh.dim`` (3; absent in 2-D),
    ``damaged_volume_fraction`` for ``damaged_area_fraction``, each piece's ``volume``
    for ``area`` and its ``angular_velocity`` a 3-vector ``[ωx, ωy, ωz]`` (rad/s) with
    ``velocity`` ``[vx, vy, vz]``, ``tangential_velocity`` the vector ``v_t``, the
    ``regime``'s ``*_volume_fraction`` and its zones' ``volume``, ``volume_fraction``,
    ``extents`` and ``encircles``, ``minima[].fragments[].volume``, the ``thermal`` hot
    region's ``volume``; the units of :func:`~.units.units_block` for ``dim = 3``."""
    if temp is None:
        temp = temperature_of(result)
    if fragments is None:
        fragments, _ = find_fragments(result.mesh, result.beta, _U_plus(result), FRAGMENT_THRESHOLD)
    sound = cell_mean(result.mesh, result.beta) > FRAGMENT_THRESHOLD
    areas = result.mesh.cell_measures
    dim = result.mesh.dim
    mesh_block = {"n_elements": result.mesh.n_cells, "n_nodes": result.mesh.n_nodes, "h": result.mesh.h}
    if dim == 3:
        mesh_block["dim"] = 3
    violation = result.constraint_violation
    found = minima(result, fragments)
    almost, steps = almost_solved_steps(result)
    data = {
        "scenario": result.scenario.name,
        "units": units_block(dim),
        "mesh": mesh_block,
        "parameters": to_dict(result.scenario),
        "impact_speed": _impact_speed(result),
        "impulse": _impulse(result),
        "kinetic_energy_before": result.kinetic_energy_before,
        "kinetic_energy_after": result.kinetic_energy_after,
        "objective": result.objective,
        "objective_terms": result.objective_terms,
        "constraint_violation": violation,
        "kkt_residual": result.kkt["total"],
        "kkt": result.kkt,
        "converged": bool(result.converged),
        "iterations": int(result.iterations),
        "conic_iterations": int(result.conic_iterations),
        "wall_time_s": float(result.wall_time_s),
        "q": result.q,
        "start": result.start,
        "starts": result.starts,
        "degraded": degraded_steps(result),
        "moves": moves_block(result),
        "minima": found,
        "minima_spread": found[-1]["gap"] if found else 0.0,
        "ambiguity": ambiguity(found),
        "almost_solved_steps": almost,
        "velocity_steps": steps,
        "history": result.history,
        "energy_balance": energy_balance(result),
        "n_fragments": len(fragments),
        "n_debris": len(fragments) - _pieces(fragments, float(areas.sum())),
        "fragments": fragment_dicts(result, fragments),
        "fragment_threshold": FRAGMENT_THRESHOLD,
        f"damaged_{_measure_key(result.mesh)}_fraction": float(areas[~sound].sum() / areas.sum()),
        "regime": regime(result),
        "warnings": list(result.problem.warnings),
    }
    if temp is not None:
        data["thermal"] = thermal_summary(result, temp, damaged_below=FRAGMENT_THRESHOLD)
        hottest = data["thermal"]["hottest"]
        hot = hottest_cells(temp.T_rise)
        if hot[0] != hottest["cell"]:  # pragma: no cover - both are the first largest rise
            raise AssertionError("thermal_summary's hottest cell is not the first largest rise")
        hottest["tied"] = [{"cell": int(c), "centroid": [float(v) for v in result.mesh.cell_centroids[c]]}
                           for c in hot[1:]]
    return data


def _finite(obj):
    """Refuse NaN/inf anywhere in the summary (JSON would write them as invalid tokens)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError("the summary holds NaN or inf; refusing to write it")
    if isinstance(obj, np.generic):
        return _finite(obj.item())
    return obj


def vtu_field_data(data: dict) -> dict:
    """What ``result.vtu`` carries as field data (ParaView's "Field Data"): the scenario's
    name, ``J``, the impact speed (mm/s), the applied impulse (N s per mm of depth), the
    KKT residual, the number of pieces and whether the run converged."""
    return {
        "scenario": data["scenario"],
        "J": data["objective"],
        "impact_speed": data["impact_speed"],
        "impulse": data["impulse"],
        "kkt_residual": data["kkt_residual"],
        "n_fragments": data["n_fragments"],
        "converged": bool(data["converged"]),
    }


def title_tag(name: str, data: dict) -> str:
    """``name, |U-| = 12.5 m/s, fractured, 7 piece(s)`` (with the impulse when there is one)."""
    speed = f"|U-| = {data['impact_speed'] / 1000.0:.4g} m/s"
    if data.get("impulse"):
        speed += f", impulse {data['impulse']:.4g} N s/mm"
    return f"{name}, {speed}, {data['regime']['regime']}, {data['n_fragments']} piece(s)"


def write_outputs(result: Result, out_dir: str | Path, line_heights=None) -> dict:
    """Write ``summary.json``, ``result.vtu``, ``lines.csv`` (``U+`` along the horizontal
    lines ``y = line_heights``, default 1/4 and 3/4 of the height of the body's bounding
    box) and the PNG pictures (``damage``, ``velocity``, ``divergence``, ``fragments``,
    ``lines``; ``temperature`` and the cell fields ``T_plus``, ``T_rise`` with a
    ``[thermal]`` table) to ``out_dir``; return the summary and the written paths. A 3-D
    result writes :data:`OUTPUT_FILES_3D` (:func:`_write_outputs_3d`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if result.mesh.dim == 3:
        return _write_outputs_3d(result, out, line_heights)
    fragments, fragment_id = find_fragments(result.mesh, result.beta, result.U_plus, FRAGMENT_THRESHOLD)
    temp = temperature_of(result)
    data = _finite(summary(result, fragments, temp))
    thermal_fields = {} if temp is None else {"T_plus": temp.T_plus, "T_rise": temp.T_rise}
    pressure = result.pressure
    contact = np.zeros(result.mesh.n_nodes)
    np.add.at(contact, result.problem.contact_nodes, result.contact_reaction)
    write_vtu(
        out / "result.vtu",
        result.mesh,
        point_data={
            "U_plus": result.U_plus,
            "beta_plus": result.beta,
            "U_before": result.U_before,
            "beta_before": result.beta_before,
            "contact_reaction": contact,
        },
        cell_data={
            "div_U_plus": result.div_U_plus,
            "strain_rate_norm": result.strain_rate_norm,
            "pressure": pressure,
            "fragment_id": fragment_id,
            **thermal_fields,
        },
        field_data=vtu_field_data(data),
    )
    tag = title_tag(result.scenario.name, data)
    heights = default_heights(result.mesh) if line_heights is None else tuple(float(y) for y in line_heights)
    x, along = sample_lines(result.mesh, result.U_plus, heights)
    atomic_write_text(out / "lines.csv", lines_csv_text(x, along, heights))
    drawn = Conditions.of(result.scenario)
    opening = OPENING * result.problem.velocity_scale() / result.mesh.h
    paths = {
        "summary": out / "summary.json",
        "vtu": out / "result.vtu",
        "damage": plot_damage(out / "damage.png", result.mesh, result.beta, f"Damage after the collision — {tag}",
                              conditions=drawn),
        "velocity": plot_velocity(out / "velocity.png", result.mesh, result.U_plus, f"Velocity after — {tag}",
                                  conditions=drawn),
        "divergence": plot_divergence(
            out / "divergence.png",
            result.mesh,
            result.div_U_plus,
            f"div U+ (opening fractures > 0) — {tag}",
            opening,
            conditions=drawn,
        ),
        "fragments": plot_fragments(
            out / "fragments.png", result.mesh, fragment_id, data["fragments"], f"Pieces and their velocities — {tag}",
            conditions=drawn,
        ),
        "lines_csv": out / "lines.csv",
        "lines": plot_lines(out / "lines.png", x, along, heights, f"Velocity along horizontal lines — {tag}"),
    }
    if temp is not None:
        before = data["thermal"]["T_before"]
        shown = (f"T- = {before['max']:.5g} K" if before["max"] == before["min"]
                 else f"T- from {before['min']:.5g} to {before['max']:.5g} K")
        paths["temperature"] = plot_temperature(
            out / "temperature.png", result.mesh, temp.T_rise,
            f"Temperature rise T+ − T- (C = {temp.thermal.heat_capacity / 1e6:.4g} J/(kg K)) — {tag}",
            hottest_cells(temp.T_rise), conditions=drawn, label=f"T+ − T- (K), {shown}",
        )
    atomic_write_text(paths["summary"], json.dumps(data, indent=2) + "\n")
    return {"summary": data, "paths": paths}


def _write_outputs_3d(result: Result, out: Path, line_heights=None) -> dict:
    """:func:`write_outputs` of a 3-D result: ``summary.json``; ``result.vtu`` with
    hexahedra (the 2-D run's fields, ``U_plus`` and ``U_before`` as 3-vectors, and the
    cell field ``stress``: :func:`stress_tensor_cells`); ``lines.csv`` and ``lines.png``
    (``U+`` along ``x`` at the heights ``y = line_heights`` and mid-depth ``z``);
    ``damage.png`` and ``fragments.png`` (the outer surface coloured by β+ and by piece);
    ``damage_sections.png`` and ``velocity_sections.png`` (β+ and ``|U+|`` on the three
    mid-planes); ``temperature.png`` (the rise on the mid-planes, the hottest cells
    ringed) with a ``[thermal]`` table."""
    mesh = result.mesh
    U_plus = _U_plus(result)
    fragments, fragment_id = find_fragments(mesh, result.beta, U_plus, FRAGMENT_THRESHOLD)
    temp = temperature_of(result)
    data = _finite(summary(result, fragments, temp))
    thermal_fields = {} if temp is None else {"T_plus": temp.T_plus, "T_rise": temp.T_rise}
    contact = np.zeros(mesh.n_nodes)
    np.add.at(contact, result.problem.contact_nodes, result.contact_reaction)
    write_vtu(
        out / "result.vtu",
        mesh,
        point_data={
            "U_plus": U_plus,
            "beta_plus": result.beta,
            "U_before": _U_before(result),
            "beta_before": result.beta_before,
            "contact_reaction": contact,
        },
        cell_data={
            "div_U_plus": result.div_U_plus,
            "strain_rate_norm": _strain_rate_norm(result),
            "pressure": result.pressure,
            "stress": stress_tensor_cells(result),
            "fragment_id": fragment_id,
            **thermal_fields,
        },
        field_data=vtu_field_data(data),
    )
    tag = title_tag(result.scenario.name, data)
    heights = default_heights(mesh) if line_heights is None else tuple(float(y) for y in line_heights)
    x, along = sample_lines(mesh, U_plus, heights)
    depth = mid_depth(mesh)
    atomic_write_text(out / "lines.csv", lines_csv_text(x, along, heights, depth))
    drawn = outlines_of(result.scenario)
    speed = np.linalg.norm(U_plus, axis=1) / 1000.0
    paths = {
        "summary": out / "summary.json",
        "vtu": out / "result.vtu",
        "damage": plot_surface_damage(out / "damage.png", mesh, result.beta, f"Damage after the collision — {tag}",
                                      outlines=drawn),
        "fragments": plot_surface_pieces(out / "fragments.png", mesh, fragment_id, data["fragments"],
                                         f"Pieces and their velocities — {tag}", outlines=drawn),
        "damage_sections": plot_sections(out / "damage_sections.png", mesh, result.beta,
                                         f"Damage on the mid-planes — {tag}", DAMAGE_LABEL, cmap="RdYlBu",
                                         vmin=0.0, vmax=1.0),
        "velocity_sections": plot_sections(out / "velocity_sections.png", mesh, speed,
                                           f"Velocity after on the mid-planes — {tag}", "|U+| (m/s)", vmin=0.0),
        "lines_csv": out / "lines.csv",
        "lines": plot_lines(out / "lines.png", x, along, heights,
                            f"Velocity along lines at mid-depth z = {depth:g} mm — {tag}"),
    }
    if temp is not None:
        before = data["thermal"]["T_before"]
        shown = (f"T- = {before['max']:.5g} K" if before["max"] == before["min"]
                 else f"T- from {before['min']:.5g} to {before['max']:.5g} K")
        paths["temperature"] = plot_sections(
            out / "temperature.png", mesh, temp.T_rise,
            f"Temperature rise T+ − T- (C = {temp.thermal.heat_capacity / 1e6:.4g} J/(kg K)) on the mid-planes — {tag}",
            f"T+ − T- (K), {shown}", cmap="inferno", vmin=0.0,
            marks=mesh.cell_centroids[hottest_cells(temp.T_rise)],
        )
    atomic_write_text(paths["summary"], json.dumps(data, indent=2) + "\n")
    return {"summary": data, "paths": paths}
