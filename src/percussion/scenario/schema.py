"""The scenario's schema: one job, to say which keys a scenario has and how each is read.

Holds the converters of TOML values (``_float``, ``_point``, ``_segment``, ...), each of
which checks its value's type and shape; the range rules; :class:`_Key` and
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
    ScenarioError,
    Segment,
    Thermal,
)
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


def _unit_vector(ctx: _Context, path: str, value: Any) -> tuple[float, float]:
    x, y = _point(ctx, path, value)
    norm = math.hypot(x, y)
    if norm == 0.0:
        raise ctx.error(path, f"{path} = {show(value)} is the zero vector: {_leaf(path)} must be nonzero")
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
            "lambda_s": _Key(_float, rule=_NON_NEGATIVE),
            "lambda_n": _Key(_float, rule=_NON_NEGATIVE),
            "lambda_t": _Key(_float, rule=_NON_NEGATIVE),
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

