"""Scenarios (stage 1 of the data flow): geometry, material, obstacles, state before.

A scenario is plain data, read from TOML (see ``scenarios/*.toml`` for the built-ins)
by :func:`load`, or from a dict by :func:`from_dict`. Every key and value is checked on
the way in; a :class:`ScenarioError` names the source, the key path, the bad value and
the rule. :func:`validate_against_mesh` then checks obstacles, clamps and percussions
against the boundary of the meshed body. Units are the paper's: N, mm, s (velocities
in mm/s).
"""

from __future__ import annotations

import datetime
import difflib
import math
import numbers
import re
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import numpy as np

from .mesh import MeshError, QuadMesh, read, rectangle

__all__ = [
    "ScenarioError",
    "Geometry",
    "MeshSpec",
    "Material",
    "Obstacle",
    "Clamp",
    "Percussion",
    "Before",
    "SolverSettings",
    "Scenario",
    "load",
    "from_dict",
    "to_dict",
    "to_toml",
    "builtin_names",
    "builtin_text",
    "nodes_on_segment",
    "contact_nodes",
    "validate_against_mesh",
]

Segment = tuple[tuple[float, float], tuple[float, float]]


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names the file, the key and the rule."""


@dataclass(frozen=True)
class Geometry:
    """The body: ``kind = "rectangle"`` (``length × height``, lower-left corner ``origin``),
    ``"annulus"`` (ring of radii ``inner_radius < outer_radius`` about ``center``, meshed
    with gmsh) or ``"mesh"`` (a quadrilateral mesh ``file``)."""

    kind: str = "rectangle"
    length: float | None = None
    height: float | None = None
    origin: tuple[float, float] = (0.0, 0.0)
    file: str | None = None  # kind = "mesh": path relative to the scenario file
    center: tuple[float, float] | None = None  # kind = "annulus"
    inner_radius: float | None = None
    outer_radius: float | None = None


@dataclass(frozen=True)
class MeshSpec:
    """Rectangle: ``nx × ny`` cells, or an element size ``size`` (mm) from which
    ``nx = round(length / size)``, ``ny = round(height / size)`` (halves rounded up, at
    least 1). Annulus: the element size ``size``."""

    nx: int | None = None
    ny: int | None = None
    size: float | None = None

    def divisions(self, length: float, height: float) -> tuple[int, int]:
        """``(nx, ny)`` of a ``length × height`` rectangle."""
        if self.size is None:
            return self.nx, self.ny
        return max(1, math.floor(length / self.size + 0.5)), max(1, math.floor(height / self.size + 0.5))


@dataclass(frozen=True)
class Material:
    """Paper eq. 14-15: density coefficient ``rho``, dissipation ``mu, lam`` with
    exponents ``q`` (convex, in [1, 2]) and ``r`` (concave, in (0, 1)), damage
    viscosity ``c``, damage diffusion ``k`` and cohesion ``w``."""

    rho: float
    mu: float
    lam: float
    r: float
    q: float
    c: float
    k: float
    w: float


@dataclass(frozen=True)
class Obstacle:
    """A flat rigid obstacle face: boundary nodes within ``gap`` of ``segment`` touch it.
    ``normal`` is the obstacle's unit normal pointing toward the body (eq. 16: ``lambda_s``)."""

    segment: Segment
    normal: tuple[float, float]
    lambda_s: float
    gap: float = 0.0


@dataclass(frozen=True)
class Clamp:
    """Boundary nodes on ``segment`` have ``U+ = 0``."""

    segment: Segment


@dataclass(frozen=True)
class Percussion:
    """External surface percussion (impulse per unit length of boundary) on ``segment``."""

    segment: Segment
    impulse: tuple[float, float]


@dataclass(frozen=True)
class Before:
    """State before the collision: rigid velocity ``velocity + angular_velocity × (x − centroid)``
    and uniform damage ``damage``; or, for successive collisions, ``from_result``: the
    ``result.vtu`` of an earlier run on the same mesh (TOML key ``from``, relative to the
    scenario file), whose ``β+`` is the damage before and, when ``from_velocity``, whose
    ``U+`` is the velocity before."""

    velocity: tuple[float, float] = (0.0, 0.0)
    angular_velocity: float = 0.0
    damage: float = 1.0
    from_result: str | None = None
    from_velocity: bool = False


STARTS = ("continuation", "direct")
VELOCITY_SOLVERS = ("interior-point", "clarabel")


@dataclass(frozen=True)
class SolverSettings:
    """``q_path``: the continuation in ``q``; ``tolerance``: relative change of ``J``
    between outer iterations at which a stage stops; ``kkt_tolerance``: the KKT residual
    the final stage must reach to be called converged; ``max_iterations``: outer
    iterations of the final stage; ``starts``: the solver's starting paths
    (``continuation`` along ``q_path``, ``direct`` at the final ``q``), the lowest ``J`` wins;
    ``velocity_solver``: the solver of each velocity step, ``interior-point`` (the
    structured method, Clarabel when it fails) or ``clarabel`` (the general conic solver)."""

    q_path: tuple[float, ...] = (2.0, 1.5, 1.2, 1.1, 1.05, 1.01)
    tolerance: float = 1e-6
    kkt_tolerance: float = 1e-4
    max_iterations: int = 60
    starts: tuple[str, ...] = STARTS
    velocity_solver: str = "interior-point"


@dataclass(frozen=True)
class Scenario:
    name: str
    geometry: Geometry
    mesh: MeshSpec
    material: Material
    obstacles: tuple[Obstacle, ...] = ()
    clamped: tuple[Clamp, ...] = ()
    percussions: tuple[Percussion, ...] = ()
    before: Before = field(default_factory=Before)
    solver: SolverSettings = field(default_factory=SolverSettings)
    base_dir: Path | None = None  # folder of the TOML file, for relative paths
    source: str = field(default="<dict>", compare=False)  # file name, for messages

    def build_mesh(self) -> QuadMesh:
        g = self.geometry
        if g.kind == "rectangle":
            nx, ny = self.mesh.divisions(g.length, g.height)
            return rectangle(g.length, g.height, nx, ny, origin=g.origin)
        if g.kind == "annulus":
            from .meshing import annulus

            return annulus(g.center, g.inner_radius, g.outer_radius, self.mesh.size)
        if g.kind == "mesh":
            path = Path(g.file)
            if not path.is_absolute() and self.base_dir is not None:
                path = self.base_dir / path
            try:
                return read(path)
            except MeshError as exc:
                raise MeshError(f"{self.source}: geometry.file = {g.file!r}: {exc}") from None
        raise ScenarioError(f"geometry.kind = {g.kind!r} is not supported (use 'rectangle', 'annulus' or 'mesh')")

    def result_before_path(self) -> Path | None:
        """The earlier ``result.vtu`` named by ``[before] from``, resolved against the scenario's folder."""
        if self.before.from_result is None:
            return None
        path = Path(self.before.from_result)
        return path if path.is_absolute() or self.base_dir is None else self.base_dir / path

    def velocity_before(self, mesh: QuadMesh) -> np.ndarray:
        """Nodal rigid velocity ``U-(x) = v + ω e_z × (x − x_c)``, shape ``(n, 2)``,
        ``x_c`` the area centroid of the body."""
        a = mesh.cell_areas
        centroid = (a[:, None] * mesh.cell_centroids).sum(axis=0) / a.sum()
        d = mesh.nodes - centroid
        omega = self.before.angular_velocity
        v = np.asarray(self.before.velocity, dtype=float)
        return v[None, :] + omega * np.column_stack([-d[:, 1], d[:, 0]])


# --------------------------------------------------------------------------- messages


@dataclass(frozen=True)
class _Context:
    """Where the values come from: the source name and the key paths set by ``--set``."""

    source: str
    overrides: dict[str, str] = field(default_factory=dict)  # key path -> "KEY=VALUE"

    def error(self, path: str, text: str) -> ScenarioError:
        notes = [o for p, o in self.overrides.items() if path == p or path.startswith((p + ".", p + "["))]
        return ScenarioError(f"{self.source}: {text}" + (f" (from --set {notes[-1]})" if notes else ""))


def _show(value: Any) -> str:
    """A value as TOML text (or its repr), shortened for messages."""
    try:
        text = _toml_value(value)
    except TypeError:
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def _type_name(value: Any) -> str:
    if _is_bool(value):
        return "a boolean"
    if isinstance(value, numbers.Integral):
        return "an integer"
    if isinstance(value, numbers.Real):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, (datetime.date, datetime.time)):
        return "a date/time"
    return f"a value of type {type(value).__name__}"


def _leaf(path: str) -> str:
    """The last key of a path: ``obstacles[0].gap`` -> ``gap``."""
    return re.sub(r"\[\d+\]$", "", path.rsplit(".", 1)[-1])


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _entries(n: int) -> str:
    return f"{n} entr{'y' if n == 1 else 'ies'}"


def _suggest(word: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f"did you mean {close[0]!r}?" if close else f"valid keys: {', '.join(choices)}"


# ------------------------------------------------------------------------- converters

_Convert = Callable[[_Context, str, Any], Any]


def _wrong_type(ctx: _Context, path: str, value: Any, expected: str) -> ScenarioError:
    got = _type_name(value)
    return ctx.error(path, f"{path} = {_show(value)} has the wrong type: expected {expected}, got {got}")


def _wrong_shape(ctx: _Context, path: str, value: Sequence, expected: str) -> ScenarioError:
    got = _entries(len(value))
    return ctx.error(path, f"{path} = {_show(value)} has the wrong shape: expected {expected}, got {got}")


def _string(ctx: _Context, path: str, value: Any) -> str:
    if not isinstance(value, str):
        raise _wrong_type(ctx, path, value, "a string")
    return value


def _float(ctx: _Context, path: str, value: Any) -> float:
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise _wrong_type(ctx, path, value, "a number")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise ctx.error(path, f"{path} = {_show(value)} is not finite: {_leaf(path)} must be a finite number")
    return x


def _bool(ctx: _Context, path: str, value: Any) -> bool:
    if not _is_bool(value):
        raise _wrong_type(ctx, path, value, "true or false")
    return bool(value)


def _int(ctx: _Context, path: str, value: Any) -> int:
    """An integer, or an integral float (``4.0``); never a boolean."""
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise _wrong_type(ctx, path, value, "an integer")
    if not isinstance(value, numbers.Integral) and not float(value).is_integer():
        raise _wrong_type(ctx, path, value, "an integer")
    return int(value)


def _point(ctx: _Context, path: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(ctx, path, value, "[x, y] (2 numbers)")
    if len(value) != 2:
        raise _wrong_shape(ctx, path, value, "[x, y] (2 numbers)")
    return _float(ctx, f"{path}[0]", value[0]), _float(ctx, f"{path}[1]", value[1])


def _unit_vector(ctx: _Context, path: str, value: Any) -> tuple[float, float]:
    x, y = _point(ctx, path, value)
    norm = math.hypot(x, y)
    if norm == 0.0:
        raise ctx.error(path, f"{path} = {_show(value)} is the zero vector: {_leaf(path)} must be nonzero")
    if abs(norm - 1.0) <= 4 * np.finfo(float).eps:  # already unit: keep it, so that loading is idempotent
        return x, y
    return x / norm, y / norm


def _segment(ctx: _Context, path: str, value: Any) -> Segment:
    expected = "[[x0, y0], [x1, y1]] (2 points)"
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(ctx, path, value, expected)
    if len(value) != 2:
        raise _wrong_shape(ctx, path, value, expected)
    a, b = _point(ctx, f"{path}[0]", value[0]), _point(ctx, f"{path}[1]", value[1])
    if a == b:
        raise ctx.error(path, f"{path} = {_show(value)} is degenerate: its two endpoints must be distinct")
    return a, b


def _floats(ctx: _Context, path: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(ctx, path, value, "an array of numbers")
    if not value:
        raise ctx.error(path, f"{path} = [] is empty: {_leaf(path)} needs at least one entry")
    return tuple(_float(ctx, f"{path}[{i}]", x) for i, x in enumerate(value))


def _velocity_solver(ctx: _Context, path: str, value: Any) -> str:
    name = _string(ctx, path, value)
    if name not in VELOCITY_SOLVERS:
        raise ctx.error(
            path,
            f"{path} = {_show(name)} is not a known velocity solver: they are "
            f"{', '.join(map(repr, VELOCITY_SOLVERS))}",
        )
    return name


def _starts(ctx: _Context, path: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise _wrong_type(ctx, path, value, f"a non-empty array of start names ({', '.join(map(repr, STARTS))})")
    names = tuple(_string(ctx, f"{path}[{i}]", x) for i, x in enumerate(value))
    for i, name in enumerate(names):
        if name not in STARTS:
            raise ctx.error(
                f"{path}[{i}]",
                f"{path}[{i}] = {_show(name)} is not a known start: starts are {', '.join(map(repr, STARTS))}",
            )
    return names


# ----------------------------------------------------------------------------- schema

_Rule = tuple[Callable[[Any], bool], str]
_POSITIVE: _Rule = (lambda v: v > 0, "must be > 0")
_NON_NEGATIVE: _Rule = (lambda v: v >= 0, "must be >= 0")
_AT_LEAST_ONE: _Rule = (lambda v: v >= 1, "must be >= 1")
_OPEN_UNIT: _Rule = (lambda v: 0 < v < 1, "must be in (0, 1)")
_CLOSED_UNIT: _Rule = (lambda v: 0 <= v <= 1, "must be in [0, 1]")
_EXPONENT_Q: _Rule = (lambda v: 1 <= v <= 2, "must be in [1, 2]")


@dataclass(frozen=True)
class _Key:
    """One TOML key: how to convert it, whether it is required, its range, its field name."""

    convert: _Convert
    required: bool = False
    rule: _Rule | None = None
    attr: str | None = None


@dataclass(frozen=True)
class _Section:
    """A TOML table (``[name]``) or array of tables (``[[name]]``) and its data class."""

    cls: type
    keys: dict[str, _Key]
    array: bool = False
    required: bool = False


_SECTIONS: dict[str, _Section] = {
    "geometry": _Section(
        Geometry,
        {
            "kind": _Key(_string),
            "length": _Key(_float, rule=_POSITIVE),
            "height": _Key(_float, rule=_POSITIVE),
            "origin": _Key(_point),
            "file": _Key(_string),
            "center": _Key(_point),
            "inner_radius": _Key(_float, rule=_POSITIVE),
            "outer_radius": _Key(_float, rule=_POSITIVE),
        },
        required=True,
    ),
    "mesh": _Section(
        MeshSpec,
        {
            "nx": _Key(_int, rule=_AT_LEAST_ONE),
            "ny": _Key(_int, rule=_AT_LEAST_ONE),
            "size": _Key(_float, rule=_POSITIVE),
        },
    ),
    "material": _Section(
        Material,
        {
            "rho": _Key(_float, True, _POSITIVE),
            "mu": _Key(_float, True, _NON_NEGATIVE),
            "lambda": _Key(_float, True, _NON_NEGATIVE, attr="lam"),
            "r": _Key(_float, True, _OPEN_UNIT),
            "q": _Key(_float, True, _EXPONENT_Q),
            "c": _Key(_float, True, _NON_NEGATIVE),
            "k": _Key(_float, True, _NON_NEGATIVE),
            "w": _Key(_float, True, _NON_NEGATIVE),
        },
        required=True,
    ),
    "obstacles": _Section(
        Obstacle,
        {
            "segment": _Key(_segment, True),
            "normal": _Key(_unit_vector, True),
            "lambda_s": _Key(_float, True, _NON_NEGATIVE),
            "gap": _Key(_float, rule=_NON_NEGATIVE),
        },
        array=True,
    ),
    "clamped": _Section(Clamp, {"segment": _Key(_segment, True)}, array=True),
    "percussions": _Section(
        Percussion, {"segment": _Key(_segment, True), "impulse": _Key(_point, True)}, array=True
    ),
    "before": _Section(
        Before,
        {
            "velocity": _Key(_point),
            "angular_velocity": _Key(_float),
            "damage": _Key(_float, rule=_CLOSED_UNIT),
            "from": _Key(_string, attr="from_result"),
            "from_velocity": _Key(_bool),
        },
    ),
    "solver": _Section(
        SolverSettings,
        {
            "q_path": _Key(_floats),
            "tolerance": _Key(_float, rule=_POSITIVE),
            "kkt_tolerance": _Key(_float, rule=_POSITIVE),
            "max_iterations": _Key(_int, rule=_AT_LEAST_ONE),
            "starts": _Key(_starts),
            "velocity_solver": _Key(_velocity_solver),
        },
    ),
}
_TOP_KEYS = ["name", *_SECTIONS]
_KINDS = ("rectangle", "mesh", "annulus")
# the keys each geometry kind requires (a rectangle also needs a mesh form, see _check_mesh_form)
_REQUIRED = {
    "rectangle": ("geometry.length", "geometry.height"),
    "mesh": ("geometry.file",),
    "annulus": ("geometry.center", "geometry.inner_radius", "geometry.outer_radius", "mesh.size"),
}
# the kinds that use each kind-specific key (any other kind refuses it)
_USED_BY = {
    "geometry.length": ("rectangle",),
    "geometry.height": ("rectangle",),
    "geometry.file": ("mesh",),
    "geometry.center": ("annulus",),
    "geometry.inner_radius": ("annulus",),
    "geometry.outer_radius": ("annulus",),
    "mesh.nx": ("rectangle",),
    "mesh.ny": ("rectangle",),
    "mesh.size": ("rectangle", "annulus"),
}


# --------------------------------------------------------------------------- from_dict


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
        value = spec.convert(ctx, p, data[key])
        if spec.rule is not None and not spec.rule[0](value):
            raise ctx.error(p, f"{p} = {_show(data[key])} is out of range: {key} {spec.rule[1]}")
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
    return _read_table(ctx, name, data.get(name, {}), section)


def _check_geometry(ctx: _Context, geometry: Geometry, mesh: MeshSpec) -> None:
    if geometry.kind not in _KINDS:
        close = difflib.get_close_matches(geometry.kind, _KINDS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        kinds = ", ".join(map(_show, _KINDS[:-1])) + f" or {_show(_KINDS[-1])}"
        raise ctx.error(
            "geometry.kind",
            f"geometry.kind = {_show(geometry.kind)} is not a known kind: kind must be {kinds}{hint}",
        )

    def value(p: str) -> Any:
        return getattr(geometry if p.startswith("geometry.") else mesh, _leaf(p))

    kind = _show(geometry.kind)
    for p in _REQUIRED[geometry.kind]:
        if value(p) is None:
            raise ctx.error(p, f"{p} is missing: it is required when geometry.kind = {kind}")
    for p, kinds in _USED_BY.items():
        if geometry.kind not in kinds and value(p) is not None:
            raise ctx.error(p, f"{p} = {_show(value(p))} is not used when geometry.kind = {kind}; remove it")
    if geometry.kind == "rectangle":
        _check_mesh_form(ctx, mesh)
    if geometry.kind == "annulus" and not geometry.inner_radius < geometry.outer_radius:
        raise ctx.error(
            "geometry.inner_radius",
            f"geometry.inner_radius = {_show(geometry.inner_radius)} is out of range: inner_radius must be "
            f"< geometry.outer_radius = {_show(geometry.outer_radius)}",
        )


def _check_mesh_form(ctx: _Context, mesh: MeshSpec) -> None:
    """A rectangle's mesh is given by exactly one of: ``size``, or both ``nx`` and ``ny``."""
    forms = "give either mesh.size (the element size, mm) or mesh.nx and mesh.ny (cells along x and y)"
    if mesh.size is not None:
        for p in ("mesh.nx", "mesh.ny"):
            if getattr(mesh, _leaf(p)) is not None:
                raise ctx.error(
                    "mesh.size",
                    f"mesh.size = {_show(mesh.size)} and {p} = {_show(getattr(mesh, _leaf(p)))} are both given: "
                    f"{forms}, not both",
                )
        return
    for p in ("mesh.nx", "mesh.ny"):
        if getattr(mesh, _leaf(p)) is None:
            raise ctx.error(p, f'{p} is missing: a geometry.kind = "rectangle" needs a mesh: {forms}')


def _default_q_path(q: float) -> tuple[float, ...]:
    """The default continuation path, cut off at the material's ``q``."""
    return (*(e for e in SolverSettings.q_path if e > q), q)


def _check_q_path(ctx: _Context, path: tuple[float, ...], q: float) -> None:
    for i, e in enumerate(path):
        if not 1 <= e <= 2:
            p = f"solver.q_path[{i}]"
            raise ctx.error(p, f"{p} = {_show(e)} is out of range: q_path entries must be in [1, 2]")
    for i in range(1, len(path)):
        if path[i] > path[i - 1]:
            raise ctx.error(
                "solver.q_path",
                f"solver.q_path = {_show(list(path))} increases at entry {i} ({_show(path[i - 1])} -> "
                f"{_show(path[i])}): q_path must be non-increasing",
            )
    if abs(path[-1] - q) > 1e-12:
        fixed = [*(e for e in path if e > q), q]
        raise ctx.error(
            "solver.q_path",
            f"solver.q_path = {_show(list(path))} ends at {_show(path[-1])}, not at material.q = {_show(q)}: "
            f"the last entry of q_path must equal material.q, e.g. solver.q_path = {_show(fixed)}",
        )


def _from_dict(data: Any, ctx: _Context, base_dir: Path | None) -> Scenario:
    if not isinstance(data, dict):
        raise ctx.error("", f"a scenario must be a table of keys, got {_type_name(data)}")
    _check_keys(ctx, "", data, _TOP_KEYS)
    if "name" not in data:
        raise ctx.error("name", 'name is missing: the scenario needs a name, e.g. name = "falling-bar"')
    name = _string(ctx, "name", data["name"])
    parts = {key: _read_section(ctx, key, data) for key in _SECTIONS}
    geometry, mesh = Geometry(**parts["geometry"]), MeshSpec(**parts["mesh"])
    _check_geometry(ctx, geometry, mesh)
    material = Material(**parts["material"])
    solver = parts["solver"]
    solver.setdefault("q_path", _default_q_path(material.q))
    _check_q_path(ctx, solver["q_path"], material.q)
    return Scenario(
        name=name,
        geometry=geometry,
        mesh=mesh,
        material=material,
        obstacles=parts["obstacles"],
        clamped=parts["clamped"],
        percussions=parts["percussions"],
        before=Before(**parts["before"]),
        solver=SolverSettings(**solver),
        base_dir=base_dir,
        source=ctx.source,
    )


def from_dict(data: dict, source: str = "<dict>", base_dir: Path | str | None = None) -> Scenario:
    """A checked :class:`Scenario` from a dict with the TOML key names.

    Missing optional keys take their defaults; a missing ``solver.q_path`` is the default
    path cut off at ``material.q``. Raises :class:`ScenarioError` on the first bad key.
    """
    return _from_dict(data, _Context(source), None if base_dir is None else Path(base_dir))


# ------------------------------------------------------------------------------ load


def _builtin_dir() -> Traversable:
    return files(__package__) / "scenarios"


# the built-ins in the order of the paper's section 4, the default (falling-bar) first
_PAPER_ORDER = ("falling-bar", "falling-bar-light", "annular-disk", "slab-impact")


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (``scenarios/<name>.toml``): those of the paper in
    its order (falling bar, light bar, annular disk, slab), then any others sorted."""
    names = {p.name.removesuffix(".toml") for p in _builtin_dir().iterdir() if p.name.endswith(".toml")}
    return [n for n in _PAPER_ORDER if n in names] + sorted(names.difference(_PAPER_ORDER))


def _unknown_builtin(name: str) -> ScenarioError:
    names = builtin_names()
    close = difflib.get_close_matches(name, names, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    return ScenarioError(
        f"unknown scenario {name!r}: it is neither a built-in nor a file; {hint}built-ins: {', '.join(names)}"
    )


def builtin_text(name: str) -> str:
    """The raw TOML text of a built-in scenario, comments included."""
    if name not in builtin_names():
        raise _unknown_builtin(name)
    return (_builtin_dir() / f"{name}.toml").read_text(encoding="utf-8")


def _read_source(source: str | Path) -> tuple[str, str, Path | None]:
    """``(TOML text, name for messages, base_dir)`` of a built-in name or a file path."""
    if str(source) in builtin_names():
        resource = _builtin_dir() / f"{source}.toml"
        base_dir = resource.parent if isinstance(resource, Path) else None
        return resource.read_text(encoding="utf-8"), f"{source}.toml", base_dir
    path = Path(source)
    if path.is_file():
        try:
            return path.read_text(encoding="utf-8"), str(source), path.resolve().parent
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"{source}: cannot read the scenario file: {exc}") from None
    if path.suffix or len(path.parts) > 1:
        what = "is a directory, not a TOML file" if path.is_dir() else "does not exist"
        raise ScenarioError(f"scenario file {str(source)!r} {what}; built-ins: {', '.join(builtin_names())}")
    raise _unknown_builtin(str(source))


_KEY_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?")


def _parse_key(item: str, key: str) -> list[tuple[str, int | None]]:
    """``obstacles[0].gap`` -> ``[("obstacles", 0), ("gap", None)]``, checked against the schema."""
    where = f"--set {item}"
    parts = []
    for text in key.split("."):
        m = _KEY_PART.fullmatch(text.strip())
        if m is None:
            raise ScenarioError(f"{where}: {key!r} is not a key path like material.rho or obstacles[0].gap")
        parts.append((m[1], None if m[2] is None else int(m[2])))
    (top, index), rest = parts[0], parts[1:]
    if top not in _TOP_KEYS:
        raise ScenarioError(f"{where}: unknown key {top}; {_suggest(top, _TOP_KEYS)}")
    section = _SECTIONS.get(top)
    if index is not None and (section is None or not section.array):
        raise ScenarioError(f"{where}: {top} is not an array of tables; write it without [{index}]")
    if rest and section is None:
        raise ScenarioError(f"{where}: {top} is a value, not a table")
    if rest:
        path = top if index is None else f"{top}[{index}]"
        (key_name, key_index), deeper = rest[0], rest[1:]
        if key_name not in section.keys:
            hint = _suggest(key_name, list(section.keys))
            raise ScenarioError(f"{where}: unknown key {path}.{key_name}; {hint}")
        if key_index is not None or deeper:
            raise ScenarioError(f"{where}: {path}.{key_name} is a value; set it whole, e.g. {path}.{key_name}=...")
    return parts


def _parse_value(item: str, text: str, is_string: bool) -> Any:
    """A ``--set`` value as TOML; a string field takes the raw text when it is not a TOML string."""
    try:
        doc = tomllib.loads("v = " + text)
    except tomllib.TOMLDecodeError:
        doc = {}
    if is_string and not isinstance(doc.get("v"), str):
        return text
    if len(doc) != 1:
        raise ScenarioError(
            f"--set {item}: {text!r} is not a valid value; write numbers as 3e-6, arrays as [0, -6250], "
            'strings in double quotes ("...")'
        )
    return doc["v"]


def _apply_override(data: dict, item: str, label: str) -> dict[str, str]:
    """Apply one ``KEY=VALUE`` to the raw TOML data; returns the key paths it set."""
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise ScenarioError(f"--set {item}: expected KEY=VALUE, e.g. material.rho=3e-6")
    parts = _parse_key(item, key.strip())
    (top, index), rest = parts[0], parts[1:]
    section = _SECTIONS.get(top)
    leaf = rest[0][0] if rest else None
    is_string = top == "name" or (leaf is not None and section.keys[leaf].convert is _string)
    value = _parse_value(item, text.strip(), is_string)
    if index is None and leaf is None:
        data[top] = value
        return {top: item}
    if not section.array:
        table = data.setdefault(top, {})
        if isinstance(table, dict):  # else from_dict reports the malformed table
            table[leaf] = value
        return {f"{top}.{leaf}": item}
    tables = data.setdefault(top, [])
    if not isinstance(tables, list):
        return {}  # from_dict reports the malformed array
    if index is not None and index >= len(tables):
        have = {0: "", 1: f" ({top}[0])"}.get(len(tables), f" ({top}[0] to {top}[{len(tables) - 1}])")
        raise ScenarioError(
            f"--set {item}: {top}[{index}] does not exist: {label} has {len(tables)} [[{top}]]{have}"
        )
    if not tables:
        raise ScenarioError(f"--set {item}: {label} has no [[{top}]] to set {leaf} on")
    if leaf is None:
        tables[index] = value
        return {f"{top}[{index}]": item}
    indices = range(len(tables)) if index is None else [index]
    for i in indices:
        if isinstance(tables[i], dict):  # else from_dict reports the malformed table
            tables[i][leaf] = value
    return {f"{top}[{i}].{leaf}": item for i in indices}


def load(source: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read and check a scenario: a built-in name (see :func:`builtin_names`) or a TOML file.

    ``overrides`` are ``KEY=VALUE`` strings applied before checking, e.g. ``material.q=1.2``,
    ``obstacles[0].gap=1`` (one obstacle) or ``obstacles.gap=1`` (every obstacle); VALUE is a
    TOML value (a bare word is accepted for string keys). ``mesh.size=...`` replaces the
    file's ``mesh.nx, mesh.ny`` and ``mesh.nx=...``/``mesh.ny=...`` the file's ``mesh.size``.
    """
    text, label, base_dir = _read_source(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{label}: TOML syntax error: {exc}") from None
    notes: dict[str, str] = {}
    for item in overrides:
        notes.update(_apply_override(data, item, label))
    _drop_replaced_mesh_form(data, notes)
    return _from_dict(data, _Context(label, notes), base_dir)


def _drop_replaced_mesh_form(data: dict, notes: dict[str, str]) -> None:
    """``--set mesh.size=...`` replaces the file's ``mesh.nx, mesh.ny`` and ``--set mesh.nx=...``
    (or ``ny``) the file's ``mesh.size``: the two forms of a rectangle's mesh exclude each other."""
    mesh = data.get("mesh")
    if not isinstance(mesh, dict):
        return
    sized = "mesh.size" in notes
    counted = "mesh.nx" in notes or "mesh.ny" in notes
    if sized and not counted:
        mesh.pop("nx", None)
        mesh.pop("ny", None)
    elif counted and not sized:
        mesh.pop("size", None)


# ---------------------------------------------------------------------- to_dict / TOML


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, (tuple, list)) else value


def _section_dict(obj: Any, section: _Section) -> dict[str, Any]:
    return {
        key: _plain(v) for key, spec in section.keys.items() if (v := getattr(obj, spec.attr or key)) is not None
    }


def to_dict(scenario: Scenario) -> dict[str, Any]:
    """The fully resolved scenario with the TOML key names (JSON-serializable, no ``base_dir``)."""
    out: dict[str, Any] = {"name": scenario.name}
    for name, section in _SECTIONS.items():
        value = getattr(scenario, name)
        out[name] = [_section_dict(v, section) for v in value] if section.array else _section_dict(value, section)
    return out


def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _toml_string(key)


def _toml_value(value: Any) -> str:
    if _is_bool(value):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        x = float(value)
        if math.isnan(x):
            return "nan"
        return repr(x) if math.isfinite(x) else ("inf" if x > 0 else "-inf")
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (datetime.date, datetime.time)):
        return value.isoformat()
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _toml_lines(table: dict[str, Any], prefix: str) -> list[str]:
    lines = [
        f"{_toml_key(k)} = {_toml_value(v)}"
        for k, v in table.items()
        if not isinstance(v, dict) and not _is_table_array(v)
    ]
    for k, v in table.items():
        name = _join(prefix, _toml_key(k))
        if isinstance(v, dict):
            lines += ["", f"[{name}]", *_toml_lines(v, name)]
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{name}]]", *_toml_lines(item, name)]
    return lines


def to_toml(scenario: Scenario) -> str:
    """:func:`to_dict` as TOML text; :func:`load` reads it back to an equal scenario."""
    lines = ["# percussion scenario, fully resolved (units: N, mm, s)", *_toml_lines(to_dict(scenario), "")]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ checks on the mesh

_TAU = 1e-9  # slack on the projection parameter along an obstacle segment


def _default_tol(mesh: QuadMesh) -> float:
    lo, hi = mesh.bounding_box
    return 1e-9 * float(np.hypot(*(hi - lo)))


def _distance_to_segment(points: np.ndarray, segment: Segment) -> np.ndarray:
    a, b = np.asarray(segment, dtype=float)
    ab = b - a
    s = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * ab), axis=1)


def nodes_on_segment(mesh: QuadMesh, segment: Segment, tol: float | None = None) -> np.ndarray:
    """Boundary nodes (sorted indices) within ``tol`` of the finite segment;
    ``tol`` defaults to 1e-9 × the mesh diameter."""
    tol = _default_tol(mesh) if tol is None else tol
    nodes = mesh.boundary_nodes
    return nodes[_distance_to_segment(mesh.nodes[nodes], segment) <= tol]


def contact_nodes(mesh: QuadMesh, obstacle: Obstacle) -> np.ndarray:
    """Boundary nodes (sorted indices) facing the obstacle: projection parameter along the
    segment in [0, 1] and signed distance along the normal in [0, gap] (both up to a tolerance)."""
    tol = _default_tol(mesh)
    a, b = np.asarray(obstacle.segment, dtype=float)
    n = np.asarray(obstacle.normal, dtype=float)
    n = n / np.linalg.norm(n)
    nodes = mesh.boundary_nodes
    x = mesh.nodes[nodes] - a
    s = x @ (b - a) / ((b - a) @ (b - a))
    d = x @ n
    keep = (s >= -_TAU) & (s <= 1 + _TAU) & (d >= -tol) & (d <= obstacle.gap + tol)
    return nodes[keep]


def _inward_normal_sum(mesh: QuadMesh, nodes: np.ndarray) -> np.ndarray:
    """Sum of the inward normals (scaled by length) of the boundary facets at ``nodes``."""
    facets = mesh.boundary_facets[np.isin(mesh.boundary_facets, nodes).any(axis=1)]
    t = mesh.nodes[facets[:, 1]] - mesh.nodes[facets[:, 0]]
    return np.column_stack([-t[:, 1], t[:, 0]]).sum(axis=0)  # the body is on the left of each facet


def validate_against_mesh(scenario: Scenario, mesh: QuadMesh) -> None:
    """Check the obstacles, clamps and percussions against the boundary of ``mesh``.

    Raises :class:`ScenarioError` when nothing stops or strikes the body, when an obstacle
    touches no boundary node or its normal points away from the body, or when a clamp or
    percussion segment covers no boundary facet.
    """
    src = scenario.source
    if not (scenario.obstacles or scenario.clamped or scenario.percussions):
        raise ScenarioError(
            f"{src}: nothing stops or strikes the body: add an [[obstacles]], [[clamped]] or [[percussions]] entry"
        )
    tol = _default_tol(mesh)
    boundary = mesh.nodes[mesh.boundary_nodes]
    for i, obstacle in enumerate(scenario.obstacles):
        touching = contact_nodes(mesh, obstacle)
        if touching.size == 0:
            nearest = float(_distance_to_segment(boundary, obstacle.segment).min())
            raise ScenarioError(
                f"{src}: obstacles[{i}] (segment {_show(_plain(obstacle.segment))}, "
                f"normal {_show(list(obstacle.normal))}, gap {_show(obstacle.gap)}) touches no boundary node "
                f"of the body; increase its gap or move it (the nearest boundary node is {nearest:.6g} mm away)"
            )
        d = (mesh.nodes[touching] - obstacle.segment[0]) @ np.asarray(obstacle.normal)
        closest = touching[d <= d.min() + tol]
        if _inward_normal_sum(mesh, closest) @ np.asarray(obstacle.normal) <= 0:
            flipped = [0.0 - c for c in obstacle.normal]
            raise ScenarioError(
                f"{src}: obstacles[{i}].normal = {_show(list(obstacle.normal))} points away from the body: "
                f"the normal must point from the obstacle toward the body (flip it to {_show(flipped)}?)"
            )
    facets = mesh.boundary_facets
    for name, items in (("clamped", scenario.clamped), ("percussions", scenario.percussions)):
        for i, item in enumerate(items):
            on = nodes_on_segment(mesh, item.segment)
            if not np.isin(facets, on).all(axis=1).any():
                raise ScenarioError(
                    f"{src}: {name}[{i}] (segment {_show(_plain(item.segment))}) covers no boundary facet of "
                    f"the body: it must run along the boundary over at least one element edge"
                )
