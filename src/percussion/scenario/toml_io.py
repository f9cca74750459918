"""Scenarios in TOML: one job, to read a scenario from its file and write one back.

Holds :func:`load` (a built-in name or a TOML file, with ``--set`` overrides, checked by
:func:`~.checks.from_dict`), :func:`to_dict` (the fully resolved scenario with the TOML
key names) and :func:`to_toml` (that dict written by ``tomli-w``; :func:`load` reads it
back to an equal scenario).
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import tomli_w

from .builtin import _builtin_dir, _unknown_builtin, builtin_names
from .checks import _from_dict
from .messages import _Context
from .model import Scenario, ScenarioError
from .overrides import _apply_override, _drop_replaced_contact_form, _drop_replaced_damage, _drop_replaced_mesh_form
from .schema import _SECTIONS, _Section

__all__ = ["load", "to_dict", "to_toml"]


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
    _drop_replaced_contact_form(data, notes)
    _drop_replaced_damage(data, notes)
    return _from_dict(data, _Context(label, notes), base_dir)



def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, (tuple, list)) else value


def _section_dict(obj: Any, section: _Section) -> dict[str, Any]:
    return {
        key: _section_dict(v, spec.table) if spec.table is not None else _plain(v)
        for key, spec in section.keys.items()
        if (v := getattr(obj, spec.attr or key)) is not None
    }


def to_dict(scenario: Scenario) -> dict[str, Any]:
    """The fully resolved scenario with the TOML key names (JSON-serializable, no ``base_dir``):
    the parameters of the collision, so without the ``description``."""
    out: dict[str, Any] = {"name": scenario.name}
    for name, section in _SECTIONS.items():
        value = getattr(scenario, name)
        if value is None and section.optional:  # an absent optional table ([thermal]) stays absent
            continue
        out[name] = [_section_dict(v, section) for v in value] if section.array else _section_dict(value, section)
    if scenario.before.from_result is not None:  # the damage before is the earlier result's
        out["before"].pop("damage", None)
    return out



def to_toml(scenario: Scenario) -> str:
    """:func:`to_dict` as TOML text, with the ``description``; :func:`load` reads it back to an
    equal scenario."""
    data = to_dict(scenario)
    if scenario.description is not None:
        data = {"name": data.pop("name"), "description": scenario.description, **data}
    return "# percussion scenario, fully resolved (units: N, mm, s)\n" + tomli_w.dumps(data)
