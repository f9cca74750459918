"""The checks of a scenario's data: one job, to turn a dict of TOML values into a :class:`Scenario`.

Holds :func:`from_dict` and what it applies: the key, type and range checks of each
table of :data:`~.schema._SECTIONS`, the checks across keys (the geometry kind and the
keys it needs, the two forms of a rectangle's or a box's mesh, the 2-D or 3-D forms of
the obstacles, clamps, percussions and velocities, the continuation path ``q_path``)
and the default ``q_path`` cut off at the material's ``q``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .messages import _Context, _entries, _join, _leaf, _suggest, _type_name, show
from .model import Before, Geometry, Material, MeshSpec, Scenario, Thermal
from .settings import SolverSettings
from .shapes import NORMAL_TOL, SAME_NORMAL, normal_angle, plane_normal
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


def _with_none(cls: type, kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` with None for the fields of ``cls`` that have no default and were not
    given (an obstacle's ``segment`` when it gives a ``polygon``; :func:`_check_dimension`
    says when neither is given)."""
    missing = [f.name for f in dataclasses.fields(cls)
               if f.name not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    return {**kwargs, **dict.fromkeys(missing)}


def _read_section(ctx: _Context, name: str, data: dict) -> Any:
    section = _SECTIONS[name]
    if section.array:
        raw = data.get(name, [])
        if not isinstance(raw, (list, tuple)):
            raise _wrong_type(ctx, name, raw, f"an array of tables ([[{name}]])")
        return tuple(section.cls(**_with_none(section.cls, _read_table(ctx, f"{name}[{i}]", t, section)))
                     for i, t in enumerate(raw))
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
    if geometry.kind == "box":
        _check_mesh_form(ctx, mesh, ("mesh.nx", "mesh.ny", "mesh.nz"), "box")
    if geometry.kind == "annulus" and geometry.thickness is None and mesh.nz is not None:
        raise ctx.error(
            "mesh.nz",
            f'mesh.nz = {show(mesh.nz)} is not used when geometry.kind = "annulus" has no geometry.thickness '
            f"(a flat ring); remove it, or give the ring a thickness",
        )
    origin_dim = {"rectangle": 2, "box": 3}.get(geometry.kind)
    if origin_dim is not None and len(geometry.origin) != origin_dim:
        expected = "[x, y] (2 numbers)" if origin_dim == 2 else "[x, y, z] (3 numbers)"
        raise ctx.error(
            "geometry.origin",
            f"geometry.origin = {show(list(geometry.origin))} has the wrong shape: expected {expected}, got "
            f"{_entries(len(geometry.origin))} (the scenario is {origin_dim}-D: geometry.kind = {kind})",
        )
    if geometry.kind == "annulus" and not geometry.inner_radius < geometry.outer_radius:
        raise ctx.error(
            "geometry.inner_radius",
            f"geometry.inner_radius = {show(geometry.inner_radius)} is out of range: inner_radius must be "
            f"< geometry.outer_radius = {show(geometry.outer_radius)}",
        )


def _check_mesh_form(ctx: _Context, mesh: MeshSpec, counts=("mesh.nx", "mesh.ny"), kind="rectangle") -> None:
    """A rectangle's mesh is given by exactly one of: ``size``, or both ``nx`` and ``ny``;
    a box's by ``size`` or all of ``nx``, ``ny``, ``nz``."""
    if len(counts) == 2:
        forms = "give either mesh.size (the element size, mm) or mesh.nx and mesh.ny (cells along x and y)"
    else:
        forms = "give either mesh.size (the element size, mm) or mesh.nx, mesh.ny and mesh.nz (cells along x, y and z)"
    if mesh.size is not None:
        for p in counts:
            if getattr(mesh, _leaf(p)) is not None:
                raise ctx.error(
                    "mesh.size",
                    f"mesh.size = {show(mesh.size)} and {p} = {show(getattr(mesh, _leaf(p)))} are both given: "
                    f"{forms}, not both",
                )
        return
    for p in counts:
        if getattr(mesh, _leaf(p)) is None:
            raise ctx.error(p, f'{p} is missing: a geometry.kind = "{kind}" needs a mesh: {forms}')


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


_ITEMS = ("obstacles", "clamped", "percussions")
_VECTOR_FORM = {2: "[x, y] (2 numbers)", 3: "[x, y, z] (3 numbers)"}


def _geometry_says(geometry: Geometry) -> str:
    """Why the geometry is 2-D or 3-D, for messages: ``geometry.kind = "box"``."""
    kind = f"geometry.kind = {show(geometry.kind)}"
    if geometry.kind == "annulus":
        return kind + (" with a geometry.thickness" if geometry.thickness is not None else " without a thickness")
    return kind


def _check_dimension(ctx: _Context, geometry: Geometry, parts: dict) -> None:
    """The 2-D and 3-D forms are not mixed: a 2-D scenario (rectangle, flat annulus) gives
    each obstacle, clamp and percussion a ``segment``, 2-vectors (``normal``, ``impulse``,
    ``before.velocity``), a scalar ``angular_velocity`` and clamp components among
    ``x, y``; a 3-D one (box, thick annulus) a ``polygon``, 3-vectors and a 3-vector
    ``angular_velocity``. For a mesh file the items decide (its cells are checked against
    them by :func:`percussion.mesh.validate_against_mesh`). Fills the 3-D defaults of
    ``before.velocity`` and ``angular_velocity`` (zero 3-vectors) in ``parts``."""
    first: dict[int, str] = {}  # dimension -> the first item path that gives it
    for name in _ITEMS:
        for i, item in enumerate(parts[name]):
            p = f"{name}[{i}]"
            if item.segment is not None and item.polygon is not None:
                raise ctx.error(
                    f"{p}.polygon",
                    f"{p}.segment and {p}.polygon are both given: give a segment (2-D) or a polygon (3-D), not both",
                )
            if item.segment is None and item.polygon is None:
                raise ctx.error(
                    f"{p}.segment",
                    f"{p}.segment is missing: each [[{name}]] needs a segment = [[x0, y0], [x1, y1]] (2-D) or a "
                    f"polygon = [[x, y, z], ...] (3-D, at least 3 vertices)",
                )
            first.setdefault(item.dim, p)
    dim = geometry.dim
    if dim is not None:
        says = f"the scenario is {dim}-D: {_geometry_says(geometry)}"
        for name in _ITEMS:
            for i, item in enumerate(parts[name]):
                if item.dim == dim:
                    continue
                p = f"{name}[{i}]"
                if dim == 3:
                    raise ctx.error(
                        f"{p}.segment",
                        f"{p}.segment = {show(item.segment)} is a 2-D segment, but {says}; give "
                        f"{p}.polygon = [[x, y, z], ...] (a planar convex polygon, at least 3 vertices) instead",
                    )
                raise ctx.error(
                    f"{p}.polygon",
                    f"{p}.polygon = {show(item.polygon)} is a 3-D polygon, but {says}; give "
                    f"{p}.segment = [[x0, y0], [x1, y1]] instead",
                )
    elif len(first) > 1:
        raise ctx.error(
            f"{first[3]}.polygon",
            f"{first[2]} gives a segment (2-D) and {first[3]} a polygon (3-D): the obstacles, clamps and "
            f"percussions of a scenario are all segments (2-D) or all polygons (3-D)",
        )
    elif first:
        dim = next(iter(first))
        says = f"the scenario is {dim}-D: {first[dim]} gives a {'polygon' if dim == 3 else 'segment'}"
    for name, key in (("obstacles", "normal"), ("percussions", "impulse")):
        for i, item in enumerate(parts[name]):
            value = getattr(item, key)
            if len(value) != item.dim:
                p = f"{name}[{i}].{key}"
                form = "segment" if item.dim == 2 else "polygon"
                raise ctx.error(
                    p,
                    f"{p} = {show(list(value))} has the wrong shape: expected {_VECTOR_FORM[item.dim]}, got "
                    f"{_entries(len(value))} (it goes with {name}[{i}].{form}, a {item.dim}-D {form})",
                )
    obstacles = list(parts["obstacles"])
    for i, o in enumerate(obstacles):
        if o.polygon is None:
            continue
        angle = normal_angle(o.normal, o.polygon)
        if SAME_NORMAL < angle <= NORMAL_TOL:  # the polygon's own normal, on the side the file gives
            n = plane_normal(o.polygon)
            n = n if float(n @ o.normal) > 0 else -n
            obstacles[i] = dataclasses.replace(o, normal=tuple(float(c) + 0.0 for c in n))
        if angle > NORMAL_TOL:
            n = plane_normal(o.polygon)
            p = f"obstacles[{i}]"
            raise ctx.error(
                f"{p}.normal",
                f"{p}.normal = {show(list(o.normal))} is not normal to {p}.polygon: it is {math.degrees(angle):.3g} "
                f"degrees off the polygon's normal ±{show([float(f'{c:.6g}') + 0.0 for c in n])} (allowed: "
                f"{NORMAL_TOL:g} rad); the normal must be perpendicular to the obstacle's face",
            )
    parts["obstacles"] = tuple(obstacles)
    for i, c in enumerate(parts["clamped"]):
        if c.components is not None and c.dim == 2 and "z" in c.components:
            p = f"clamped[{i}].components"
            raise ctx.error(
                p,
                f'{p} = {show(list(c.components))} names "z", but clamped[{i}] gives a segment (2-D): the '
                f'components of a 2-D scenario are "x" and "y"',
            )
    before = parts["before"]
    if dim is None:  # a mesh file without obstacles, clamps or percussions: the velocity decides
        v = before.get("velocity")
        dim = None if v is None else len(v)
        says = "before.velocity" if dim is None else f"the scenario is {dim}-D: before.velocity has {dim} components"
        if dim is None:
            return
    _check_velocity_dimension(ctx, before, dim, says)
    if dim == 3:
        before.setdefault("velocity", (0.0, 0.0, 0.0))
        before.setdefault("angular_velocity", (0.0, 0.0, 0.0))


def _check_velocity_dimension(ctx: _Context, before: dict, dim: int, says: str) -> None:
    """``before.velocity`` has ``dim`` components; ``before.angular_velocity`` is a number
    (2-D) or a 3-vector (3-D). ``says``: why the scenario is ``dim``-D."""
    v = before.get("velocity")
    if v is not None and len(v) != dim:
        raise ctx.error(
            "before.velocity",
            f"before.velocity = {show(list(v))} has the wrong shape: expected {_VECTOR_FORM[dim]}, got "
            f"{_entries(len(v))} ({says})",
        )
    w = before.get("angular_velocity")
    if w is None:
        return
    if dim == 2 and isinstance(w, tuple):
        raise ctx.error(
            "before.angular_velocity",
            f"before.angular_velocity = {show(list(w))} has the wrong type: expected a number (rad/s, "
            f"counter-clockwise about the centroid), got an array ({says})",
        )
    if dim == 3 and not isinstance(w, tuple):
        raise ctx.error(
            "before.angular_velocity",
            f"before.angular_velocity = {show(w)} has the wrong type: expected [wx, wy, wz] (3 numbers, rad/s), "
            f"got a number ({says}); e.g. [0.0, 0.0, {show(w)}] turns about z",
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
    if parts["geometry"].get("kind") == "box":
        parts["geometry"].setdefault("origin", (0.0, 0.0, 0.0))
    geometry, mesh = Geometry(**parts["geometry"]), MeshSpec(**parts["mesh"])
    _check_geometry(ctx, geometry, mesh)
    material = Material(**parts["material"])
    _check_contact_form(ctx, parts["obstacles"])
    _check_dimension(ctx, geometry, parts)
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

