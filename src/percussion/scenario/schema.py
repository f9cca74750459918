"""The scenario's schema: one job, to say which keys a scenario has and how each is read.

Holds the converters of TOML values (``_float``, ``_point``, ``_segment``, ``_vector``
(2 or 3 numbers), ``_polygon``, ``_components``, ...), each of which checks its value's
type and shape (whether a vector needs 2 or 3 numbers is checked with the scenario's
dimension, :func:`~.checks._check_dimension`); the range rules; :class:`_Key` and
:class:`_Section` and the table of sections :data:`_SECTIONS` (key name, converter,
required or not, range, field of the data class); and the geometry kinds with the keys
each requires or refuses. :mod:`.checks` applies it.
"""

from __future__ import annotations

import importlib.util
import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .messages import _Context, _entries, _is_bool, _leaf, _type_name, show
from .model import (
    Before,
    Clamp,
    Geometry,
    Material,
    MeshSpec,
    Obstacle,
    Percussion,
    Polygon,
    ScenarioError,
    Segment,
    Thermal,
)
from .shapes import polygon_defect
from .settings import FACTORIZATIONS, KERNELS, STARTS, VELOCITY_SOLVERS, ClarabelSettings, DamageSettings, InteriorPointSettings, SolverSettings


_Convert = Callable[[_Context, str, Any], Any]


def _wrong_type(ctx: _Context, path: str, value: Any, expected: str) -> ScenarioError:
    got = _type_name(value)
    return ctx.error(path, f"{path} = {show(value)} has the wrong type: expected {expected}, got {got}")


def _wrong_shape(ctx: _Context, path: str, value: Sequence, expected: str) -> ScenarioError:
    got = _entries(len(value))
    return ctx.error(path, f"{path} = {show(value)} has the wrong shape: expected {expected}, got {got}")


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
        raise ctx.error(path, f"{path} = {show(value)} is not finite: {_leaf(path)} must be a finite number")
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


def _vector(ctx: _Context, path: str, value: Any) -> tuple[float, ...]:
    """A vector of 2 (2-D) or 3 (3-D) numbers; which of the two the scenario needs is
    checked with its dimension (:func:`~.checks._check_dimension`)."""
    expected = "[x, y] (2 numbers, 2-D) or [x, y, z] (3 numbers, 3-D)"
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(ctx, path, value, expected)
    if len(value) not in (2, 3):
        raise _wrong_shape(ctx, path, value, expected)
    return tuple(_float(ctx, f"{path}[{i}]", x) for i, x in enumerate(value))


def _vector_3(ctx: _Context, path: str, value: Any) -> tuple[float, float, float]:
    expected = "[x, y, z] (3 numbers)"
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(ctx, path, value, expected)
    if len(value) != 3:
        raise _wrong_shape(ctx, path, value, expected)
    return tuple(_float(ctx, f"{path}[{i}]", x) for i, x in enumerate(value))


def _unit_vector(ctx: _Context, path: str, value: Any) -> tuple[float, ...]:
    v = _vector(ctx, path, value)
    norm = math.hypot(*v)
    if norm == 0.0:
        raise ctx.error(path, f"{path} = {show(value)} is the zero vector: {_leaf(path)} must be nonzero")
    if abs(norm - 1.0) <= 4 * np.finfo(float).eps:  # already unit: keep it, so that loading is idempotent
        return v
    return tuple(x / norm for x in v)


def _angular_velocity(ctx: _Context, path: str, value: Any) -> float | tuple[float, float, float]:
    """A number (2-D: rad/s about e_z) or 3 numbers (3-D: the vector ω)."""
    if isinstance(value, (list, tuple)):
        return _vector_3(ctx, path, value)
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise _wrong_type(ctx, path, value, "a number (2-D) or [wx, wy, wz] (3 numbers, 3-D)")
    return _float(ctx, path, value)


def _box_size(ctx: _Context, path: str, value: Any) -> tuple[float, float, float]:
    expected = "[Lx, Ly, Lz] (3 numbers, mm)"
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(ctx, path, value, expected)
    if len(value) != 3:
        raise _wrong_shape(ctx, path, value, expected)
    size = tuple(_float(ctx, f"{path}[{i}]", x) for i, x in enumerate(value))
    for i, side in enumerate(size):
        if not side > 0:
            raise ctx.error(
                path, f"{path} = {show(value)} is out of range: every side of the box must be > 0 "
                      f"({_leaf(path)}[{i}] = {show(side)})"
            )
    return size


def _polygon(ctx: _Context, path: str, value: Any) -> Polygon:
    """A planar convex polygon: at least 3 distinct vertices ``[x, y, z]`` in order
    (:func:`~.shapes.polygon_defect` says what is wrong with one that is not)."""
    expected = "[[x, y, z], ...] (at least 3 vertices)"
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(ctx, path, value, expected)
    if len(value) < 3:
        raise ctx.error(
            path, f"{path} = {show(value)} has too few vertices: a polygon needs at least 3, got {_entries(len(value))}"
        )
    vertices = tuple(_vector_3(ctx, f"{path}[{i}]", p) for i, p in enumerate(value))
    defect = polygon_defect(vertices)
    if defect is not None:
        raise ctx.error(path, f"{path} = {show(value)} {defect}")
    return vertices


_AXES = ("x", "y", "z")


def _components(ctx: _Context, path: str, value: Any) -> tuple[str, ...]:
    """Names of the velocity components a clamp fixes: a non-empty array of distinct names
    among ``"x", "y", "z"`` (``"z"`` only in 3-D: :func:`~.checks._check_dimension`)."""
    expected = 'a non-empty array of component names ("x", "y", "z")'
    if not isinstance(value, (list, tuple)) or not value:
        raise _wrong_type(ctx, path, value, expected) if not isinstance(value, (list, tuple)) else ctx.error(
            path, f"{path} = [] is empty: name the components the clamp fixes, e.g. [\"z\"], or leave "
                  f"{_leaf(path)} out to fix every component"
        )
    names = tuple(_string(ctx, f"{path}[{i}]", x) for i, x in enumerate(value))
    for i, name in enumerate(names):
        if name not in _AXES:
            raise ctx.error(
                f"{path}[{i}]",
                f'{path}[{i}] = {show(name)} is not a component name: they are "x", "y" and (3-D) "z"',
            )
        if name in names[:i]:
            raise ctx.error(path, f"{path} = {show(value)} repeats {show(name)}: name each component once")
    return names


def _segment(ctx: _Context, path: str, value: Any) -> Segment:
    expected = "[[x0, y0], [x1, y1]] (2 points)"
    if not isinstance(value, (list, tuple)):
        raise _wrong_type(ctx, path, value, expected)
    if len(value) != 2:
        raise _wrong_shape(ctx, path, value, expected)
    a, b = _point(ctx, f"{path}[0]", value[0]), _point(ctx, f"{path}[1]", value[1])
    if a == b:
        raise ctx.error(path, f"{path} = {show(value)} is degenerate: its two endpoints must be distinct")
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
            f"{path} = {show(name)} is not a known velocity solver: they are "
            f"{', '.join(map(repr, VELOCITY_SOLVERS))}",
        )
    return name


def _kernels(ctx: _Context, path: str, value: Any) -> str:
    name = _string(ctx, path, value)
    if name not in KERNELS:
        raise ctx.error(
            path, f"{path} = {show(name)} is not a known kernel set: they are {', '.join(map(repr, KERNELS))}"
        )
    return name


def _installed(module: str) -> bool:
    """Whether ``module`` can be imported here (without importing it)."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent package missing, or a module set to None
        return False


def _factorization(ctx: _Context, path: str, value: Any) -> str:
    name = _string(ctx, path, value)
    if name not in FACTORIZATIONS:
        raise ctx.error(
            path,
            f"{path} = {show(name)} is not a known factorization: they are {', '.join(map(repr, FACTORIZATIONS))}",
        )
    if name == "pardiso" and not _installed("pypardiso"):
        raise ctx.error(
            path,
            f'{path} = {show(name)} needs the package pypardiso (Intel MKL PARDISO), which is not installed: '
            'pip install "percussion[pardiso]" (x86-64 only)',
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
                f"{path}[{i}] = {show(name)} is not a known start: starts are {', '.join(map(repr, STARTS))}",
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
_ABSOLUTE: _Rule = (lambda v: v > 0, "must be > 0 (an absolute temperature, in K)")


@dataclass(frozen=True)
class _Key:
    """One TOML key: how to convert it, whether it is required, its range, its field name;
    or, with ``table``, a nested table read into that section's data class."""

    convert: _Convert | None
    required: bool = False
    rule: _Rule | None = None
    attr: str | None = None
    table: "_Section | None" = None


@dataclass(frozen=True)
class _Section:
    """A TOML table (``[name]``) or array of tables (``[[name]]``) and its data class;
    an ``optional`` table that is absent is None in the scenario (no default object) and
    is left out of ``to_dict``."""

    cls: type
    keys: dict[str, _Key]
    array: bool = False
    required: bool = False
    optional: bool = False


_SECTIONS: dict[str, _Section] = {
    "geometry": _Section(
        Geometry,
        {
            "kind": _Key(_string),
            "length": _Key(_float, rule=_POSITIVE),
            "height": _Key(_float, rule=_POSITIVE),
            "origin": _Key(_vector),
            "file": _Key(_string),
            "center": _Key(_point),
            "inner_radius": _Key(_float, rule=_POSITIVE),
            "outer_radius": _Key(_float, rule=_POSITIVE),
            "size": _Key(_box_size),
            "thickness": _Key(_float, rule=_POSITIVE),
        },
        required=True,
    ),
    "mesh": _Section(
        MeshSpec,
        {
            "nx": _Key(_int, rule=_AT_LEAST_ONE),
            "ny": _Key(_int, rule=_AT_LEAST_ONE),
            "nz": _Key(_int, rule=_AT_LEAST_ONE),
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
            "segment": _Key(_segment),
            "polygon": _Key(_polygon),
            "normal": _Key(_unit_vector, True),
            "lambda_s": _Key(_float, rule=_NON_NEGATIVE),
            "lambda_n": _Key(_float, rule=_NON_NEGATIVE),
            "lambda_t": _Key(_float, rule=_NON_NEGATIVE),
            "gap": _Key(_float, rule=_NON_NEGATIVE),
        },
        array=True,
    ),
    "clamped": _Section(
        Clamp, {"segment": _Key(_segment), "polygon": _Key(_polygon), "components": _Key(_components)}, array=True
    ),
    "percussions": _Section(
        Percussion,
        {"segment": _Key(_segment), "polygon": _Key(_polygon), "impulse": _Key(_vector, True)},
        array=True,
    ),
    "before": _Section(
        Before,
        {
            "velocity": _Key(_vector),
            "angular_velocity": _Key(_angular_velocity),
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
            "stage_tolerance": _Key(_float, rule=_POSITIVE),
            "kkt_tolerance": _Key(_float, rule=_POSITIVE),
            "max_iterations": _Key(_int, rule=_AT_LEAST_ONE),
            "stage_max_iterations": _Key(_int, rule=_AT_LEAST_ONE),
            "floor_start": _Key(_float, rule=_POSITIVE),
            "floor_min": _Key(_float, rule=_POSITIVE),
            "floor_factor": _Key(_float, rule=_OPEN_UNIT),
            "hold_tolerance": _Key(_float, rule=_POSITIVE),
            "hold_max_iterations": _Key(_int, rule=_AT_LEAST_ONE),
            "jump": _Key(_float, rule=_POSITIVE),
            "kkt_rigid": _Key(_float, rule=_POSITIVE),
            "moves": _Key(_int, rule=_NON_NEGATIVE),
            "move_workers": _Key(_int, rule=_NON_NEGATIVE),
            "move_floors": _Key(_floats),
            "move_tolerance": _Key(_float, rule=_POSITIVE),
            "move_residual": _Key(_float, rule=_POSITIVE),
            "move_threshold": _Key(_float, rule=_OPEN_UNIT),
            "move_mirror": _Key(_bool),
            "starts": _Key(_starts),
            "coarse_starts": _Key(_starts),
            "velocity_solver": _Key(_velocity_solver),
            "interior_point": _Key(
                None,
                table=_Section(
                    InteriorPointSettings,
                    {
                        "tolerance": _Key(_float, rule=_POSITIVE),
                        "rough_tolerance": _Key(_float, rule=_POSITIVE),
                        "almost_tolerance": _Key(_float, rule=_POSITIVE),
                        "stall_window": _Key(_int, rule=_AT_LEAST_ONE),
                        "max_iterations": _Key(_int, rule=_AT_LEAST_ONE),
                        "step_fraction": _Key(_float, rule=_OPEN_UNIT),
                        "backtrack_factor": _Key(_float, rule=_OPEN_UNIT),
                        "backtrack_tries": _Key(_int, rule=_AT_LEAST_ONE),
                        "cold_shift": _Key(_float, rule=_POSITIVE),
                        "cold_dual_floor": _Key(_float, rule=_POSITIVE),
                        "warm_shift": _Key(_float, rule=_POSITIVE),
                        "warm_shift_min": _Key(_float, rule=_POSITIVE),
                        "warm_shift_gain": _Key(_float, rule=_POSITIVE),
                        "refinement": _Key(_int, rule=_NON_NEGATIVE),
                        "retry_refinement": _Key(_int, rule=_NON_NEGATIVE),
                        "rigid": _Key(_float, rule=_NON_NEGATIVE),
                        "balance": _Key(_float, rule=_POSITIVE),
                        "sigma_min": _Key(_float, rule=_CLOSED_UNIT),
                        "boundary_margin": _Key(_float, rule=_POSITIVE),
                        "kernels": _Key(_kernels),
                        "factorization": _Key(_factorization),
                        "pardiso_min_unknowns": _Key(_int, rule=_AT_LEAST_ONE),
                    },
                ),
            ),
            "clarabel": _Key(
                None,
                table=_Section(
                    ClarabelSettings,
                    {"tolerance": _Key(_float, rule=_POSITIVE), "max_iterations": _Key(_int, rule=_AT_LEAST_ONE)},
                ),
            ),
            "damage": _Key(
                None,
                table=_Section(
                    DamageSettings,
                    {
                        "max_active_set_iterations": _Key(_int, rule=_AT_LEAST_ONE),
                        "stationarity": _Key(_float, rule=_POSITIVE),
                        "projected_tolerance": _Key(_float, rule=_POSITIVE),
                        "max_projected_iterations": _Key(_int, rule=_AT_LEAST_ONE),
                    },
                ),
            ),
        },
    ),
    # the temperature after the collision (docs/thermal.md); absent: none computed
    "thermal": _Section(
        Thermal,
        {
            "heat_capacity": _Key(_float, True, _POSITIVE),  # C, mm^2/(s^2 K) = 1e6 x J/(kg K)
            "temperature_before": _Key(_float, rule=_ABSOLUTE),  # T-, K (absolute)
            "contact_share": _Key(_float, rule=_CLOSED_UNIT),
        },
        optional=True,
    ),
}
_TOP_KEYS = ["name", "description", *_SECTIONS]


def _description(ctx: _Context, path: str, value: Any) -> str:
    """The top-level ``description``: one line of text, not blank."""
    text = _string(ctx, path, value)
    if not text.strip():
        raise ctx.error(path, f"{path} = {show(value)} is blank: give one line saying what the scenario is, or leave it out")
    if "\n" in text or "\r" in text:
        raise ctx.error(path, f"{path} = {show(value)} has a line break: the description is one line "
                              f"(put more in a # comment)")
    return text.strip()
_KINDS = ("rectangle", "mesh", "annulus", "box")
# the keys each geometry kind requires (a rectangle and a box also need a mesh form, see _check_mesh_form)
_REQUIRED = {
    "rectangle": ("geometry.length", "geometry.height"),
    "mesh": ("geometry.file",),
    "annulus": ("geometry.center", "geometry.inner_radius", "geometry.outer_radius", "mesh.size"),
    "box": ("geometry.size",),
}
# the kinds that use each kind-specific key (any other kind refuses it)
_USED_BY = {
    "geometry.length": ("rectangle",),
    "geometry.height": ("rectangle",),
    "geometry.file": ("mesh",),
    "geometry.center": ("annulus",),
    "geometry.inner_radius": ("annulus",),
    "geometry.outer_radius": ("annulus",),
    "geometry.size": ("box",),
    "geometry.thickness": ("annulus",),
    "mesh.nx": ("rectangle", "box"),
    "mesh.ny": ("rectangle", "box"),
    "mesh.nz": ("box", "annulus"),  # an annulus only with a thickness (_check_geometry)
    "mesh.size": ("rectangle", "annulus", "box"),
}

