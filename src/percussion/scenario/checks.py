"""The checks of a scenario's data: one job, to turn a dict of TOML values into a :class:`Scenario`.

Holds :func:`from_dict` and what it applies: the key, type and range checks of each
table of :data:`~.schema._SECTIONS`, the checks across keys (the geometry kind and the
keys it needs, the two forms of a rectangle's mesh, the continuation path ``q_path``)
and the default ``q_path`` cut off at the material's ``q``.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .messages import _Context, _join, _leaf, _suggest, _type_name, show
from .model import Before, Geometry, Material, MeshSpec, Scenario, Thermal
from .settings import SolverSettings
from .schema import _KINDS, _REQUIRED, _SECTIONS, _TOP_KEYS, _USED_BY, _Section, _description, _string, _wrong_type

__all__ = ["from_dict"]


def _check_keys(ctx: _Context, path: str, data: dict, valid: Sequence[str]) -> None:
    for key in data:
        if key not in valid:
            p = _join(path, str(key))
            raise ctx.error(p, f"unknown key {p}; {_suggest(str(key), valid)}")


def _read_table(ctx: _Context, path: str, data: Any, section: _Section) -> dict[str, Any]:
    """Check one table's keys and values; returns the data class's keyword arguments."""
    header = f"[[{_leaf(path)}]]" if section.array else f"[{path}]"
    if not isinstance(data, dict):
        raise _wrong_type(ctx, path, data, f"a table ({header})")
    _check_keys(ctx, path, data, list(section.keys))
    out: dict[str, Any] = {}
    for key, spec in section.keys.items():
        p = _join(path, key)
        if key not in data:
            if spec.required:
                needed = ", ".join(k for k, s in section.keys.items() if s.required)
                raise ctx.error(p, f"{p} is missing: {'each ' if section.array else ''}{header} requires {needed}")
            continue
        if spec.table is not None:  # a nested table, e.g. [solver.interior_point]
            out[spec.attr or key] = spec.table.cls(**_read_table(ctx, p, data[key], spec.table))
            continue
        value = spec.convert(ctx, p, data[key])
        if spec.rule is not None and not spec.rule[0](value):
            raise ctx.error(p, f"{p} = {show(data[key])} is out of range: {key} {spec.rule[1]}")
        out[spec.attr or key] = value
    return out


def _read_section(ctx: _Context, name: str, data: dict) -> Any:
    section = _SECTIONS[name]
    if section.array:
        raw = data.get(name, [])
        if not isinstance(raw, (list, tuple)):
            raise _wrong_type(ctx, name, raw, f"an array of tables ([[{name}]])")
        return tuple(section.cls(**_read_table(ctx, f"{name}[{i}]", t, section)) for i, t in enumerate(raw))
    if name not in data and section.required:
        raise ctx.error(name, f"{name} is missing: the scenario needs a [{name}] table")
    if name not in data and section.optional:
        return None
    return _read_table(ctx, name, data.get(name, {}), section)


def _check_geometry(ctx: _Context, geometry: Geometry, mesh: MeshSpec) -> None:
    if geometry.kind not in _KINDS:
        close = difflib.get_close_matches(geometry.kind, _KINDS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        kinds = ", ".join(map(show, _KINDS[:-1])) + f" or {show(_KINDS[-1])}"
        raise ctx.error(
            "geometry.kind",
            f"geometry.kind = {show(geometry.kind)} is not a known kind: kind must be {kinds}{hint}",
        )

    def value(p: str) -> Any:
        return getattr(geometry if p.startswith("geometry.") else mesh, _leaf(p))

    kind = show(geometry.kind)
    for p in _REQUIRED[geometry.kind]:
        if value(p) is None:
            raise ctx.error(p, f"{p} is missing: it is required when geometry.kind = {kind}")
    for p, kinds in _USED_BY.items():
        if geometry.kind not in kinds and value(p) is not None:
            raise ctx.error(p, f"{p} = {show(value(p))} is not used when geometry.kind = {kind}; remove it")
    if geometry.kind == "rectangle":
        _check_mesh_form(ctx, mesh)
    if geometry.kind == "annulus" and not geometry.inner_radius < geometry.outer_radius:
        raise ctx.error(
            "geometry.inner_radius",
            f"geometry.inner_radius = {show(geometry.inner_radius)} is out of range: inner_radius must be "
            f"< geometry.outer_radius = {show(geometry.outer_radius)}",
        )


def _check_mesh_form(ctx: _Context, mesh: MeshSpec) -> None:
    """A rectangle's mesh is given by exactly one of: ``size``, or both ``nx`` and ``ny``."""
    forms = "give either mesh.size (the element size, mm) or mesh.nx and mesh.ny (cells along x and y)"
    if mesh.size is not None:
        for p in ("mesh.nx", "mesh.ny"):
            if getattr(mesh, _leaf(p)) is not None:
                raise ctx.error(
                    "mesh.size",
                    f"mesh.size = {show(mesh.size)} and {p} = {show(getattr(mesh, _leaf(p)))} are both given: "
                    f"{forms}, not both",
                )
        return
    for p in ("mesh.nx", "mesh.ny"):
        if getattr(mesh, _leaf(p)) is None:
            raise ctx.error(p, f'{p} is missing: a geometry.kind = "rectangle" needs a mesh: {forms}')


def _check_contact_form(ctx: _Context, obstacles) -> None:
    """Each obstacle gives exactly one form of its contact constants: ``lambda_s``
    (isotropic), or ``lambda_n`` and ``lambda_t`` (normal and tangential)."""
    forms = "give either lambda_s (isotropic contact) or lambda_n and lambda_t (normal and tangential)"
    for i, o in enumerate(obstacles):
        p = f"obstacles[{i}]"
        split = [k for k in ("lambda_n", "lambda_t") if getattr(o, k) is not None]
        if o.lambda_s is not None and split:
            raise ctx.error(
                f"{p}.lambda_s",
                f"{p}.lambda_s = {show(o.lambda_s)} and {p}.{split[0]} = {show(getattr(o, split[0]))} are both "
                f"given: {forms}, not both",
            )
        if o.lambda_s is None and not split:
            raise ctx.error(f"{p}.lambda_s", f"{p}.lambda_s is missing: each [[obstacles]] needs a contact constant: {forms}")
        if len(split) == 1:
            other = "lambda_t" if split[0] == "lambda_n" else "lambda_n"
            raise ctx.error(
                f"{p}.{other}",
                f"{p}.{other} is missing: {p}.{split[0]} = {show(getattr(o, split[0]))} needs {other} as well "
                f"({forms})",
            )


def _default_q_path(q: float) -> tuple[float, ...]:
    """The default continuation path, cut off at the material's ``q``."""
    return (*(e for e in SolverSettings.q_path if e > q), q)


def _check_q_path(ctx: _Context, path: tuple[float, ...], q: float) -> None:
    for i, e in enumerate(path):
        if not 1 <= e <= 2:
            p = f"solver.q_path[{i}]"
            raise ctx.error(p, f"{p} = {show(e)} is out of range: q_path entries must be in [1, 2]")
    for i in range(1, len(path)):
        if path[i] > path[i - 1]:
            raise ctx.error(
                "solver.q_path",
                f"solver.q_path = {show(list(path))} increases at entry {i} ({show(path[i - 1])} -> "
                f"{show(path[i])}): q_path must be non-increasing",
            )
    if abs(path[-1] - q) > 1e-12:
        fixed = [*(e for e in path if e > q), q]
        raise ctx.error(
            "solver.q_path",
            f"solver.q_path = {show(list(path))} ends at {show(path[-1])}, not at material.q = {show(q)}: "
            f"the last entry of q_path must equal material.q, e.g. solver.q_path = {show(fixed)}",
        )


def _from_dict(data: Any, ctx: _Context, base_dir: Path | None) -> Scenario:
    if not isinstance(data, dict):
        raise ctx.error("", f"a scenario must be a table of keys, got {_type_name(data)}")
    _check_keys(ctx, "", data, _TOP_KEYS)
    if "name" not in data:
        raise ctx.error("name", 'name is missing: the scenario needs a name, e.g. name = "falling-bar"')
    name = _string(ctx, "name", data["name"])
    description = _description(ctx, "description", data["description"]) if "description" in data else None
    parts = {key: _read_section(ctx, key, data) for key in _SECTIONS}
    geometry, mesh = Geometry(**parts["geometry"]), MeshSpec(**parts["mesh"])
    _check_geometry(ctx, geometry, mesh)
    material = Material(**parts["material"])
    _check_contact_form(ctx, parts["obstacles"])
    if "from_result" in parts["before"] and "damage" in parts["before"]:
        raise ctx.error(
            "before.damage",
            f"before.damage = {show(parts['before']['damage'])} and before.from = {show(parts['before']['from_result'])} "
            f"are both given: with before.from the damage before is the earlier result's beta+; remove one",
        )
    solver = parts["solver"]
    solver.setdefault("q_path", _default_q_path(material.q))
    _check_q_path(ctx, solver["q_path"], material.q)
    settings = SolverSettings(**solver)
    if settings.floor_min > settings.floor_start:
        raise ctx.error(
            "solver.floor_min",
            f"solver.floor_min = {show(settings.floor_min)} is above solver.floor_start = "
            f"{show(settings.floor_start)}: the tangent floor falls from floor_start to floor_min",
        )
    if "coarse" in settings.coarse_starts:
        i = settings.coarse_starts.index("coarse")
        raise ctx.error(
            f"solver.coarse_starts[{i}]",
            f"solver.coarse_starts[{i}] = \"coarse\" is not allowed: the coarse start's coarser problem is solved "
            f"by the other starts",
        )
    for i, floor in enumerate(settings.move_floors):
        if not floor > 0:
            raise ctx.error(
                f"solver.move_floors[{i}]",
                f"solver.move_floors[{i}] = {show(floor)} must be > 0: a move's local solve starts its tangent "
                f"floor there",
            )
    thermal = parts["thermal"]
    return Scenario(
        name=name,
        geometry=geometry,
        mesh=mesh,
        material=material,
        obstacles=parts["obstacles"],
        clamped=parts["clamped"],
        percussions=parts["percussions"],
        before=Before(**parts["before"]),
        solver=settings,
        thermal=None if thermal is None else Thermal(**thermal),
        description=description,
        base_dir=base_dir,
        source=ctx.source,
    )


def from_dict(data: dict, source: str = "<dict>", base_dir: Path | str | None = None) -> Scenario:
    """A checked :class:`Scenario` from a dict with the TOML key names.

    Missing optional keys take their defaults; a missing ``solver.q_path`` is the default
    path cut off at ``material.q``. Raises :class:`ScenarioError` on the first bad key.
    """
    return _from_dict(data, _Context(source), None if base_dir is None else Path(base_dir))

