"""Scenarios (stage 1 of the data flow): geometry, material, obstacles, state before
(and, optionally, ``[thermal]``).

A scenario is plain data, read from TOML (``percussion/scenarios/*.toml`` are the
built-ins) by :func:`load`, or from a dict by :func:`from_dict`. Every key and value is
checked on the way in; a :class:`ScenarioError` names the source, the key path, the bad
value and the rule. Nothing here knows a mesh: the checks of obstacles, clamps and
percussions against the meshed body are :func:`percussion.mesh.validate_against_mesh`.
Units are the paper's: N, mm, s (velocities in mm/s).

One module per job: :mod:`.model` (the data classes), :mod:`.schema` (the keys and their
converters), :mod:`.checks` (``from_dict``), :mod:`.messages` (the wording of errors),
:mod:`.shapes` (the planar convex polygons of a 3-D scenario),
:mod:`.settings` (every tolerance of the solver, the ``[solver]`` table),
:mod:`.overrides` (``--set KEY=VALUE``), :mod:`.toml_io` (``load``, ``to_dict``,
``to_toml``) and :mod:`.builtin` (the built-in scenarios).
"""

from .builtin import builtin_names, builtin_text
from .checks import from_dict
from .model import (
    Before,
    Clamp,
    Geometry,
    Material,
    MeshSpec,
    Obstacle,
    Percussion,
    Scenario,
    ScenarioError,
    Thermal,
)
from .settings import ClarabelSettings, DamageSettings, InteriorPointSettings, SolverSettings
from .toml_io import load, to_dict, to_toml

__all__ = [
    "ScenarioError",
    "Geometry",
    "MeshSpec",
    "Material",
    "Obstacle",
    "Clamp",
    "Percussion",
    "Before",
    "Thermal",
    "SolverSettings",
    "InteriorPointSettings",
    "ClarabelSettings",
    "DamageSettings",
    "Scenario",
    "load",
    "from_dict",
    "to_dict",
    "to_toml",
    "builtin_names",
    "builtin_text",
]
