"""The ``--set KEY=VALUE`` overrides: one job, to apply them to a scenario's raw TOML data.

Holds :func:`_apply_override` (one ``KEY=VALUE`` on the data read from the file, before
it is checked), the key-path parser :func:`_parse_key` (``obstacles[0].gap``, checked
against the schema), the value parser :func:`_parse_value` (a TOML value, or the bare
text for a string key) and :func:`_drop_replaced_mesh_form` (``mesh.size`` and
``mesh.nx, mesh.ny`` replace each other).
"""

from __future__ import annotations

import re
import tomllib
from typing import Any

from .messages import _suggest
from .model import ScenarioError
from .schema import _SECTIONS, _TOP_KEYS, _string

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
        table = section.keys[key_name].table
        if table is not None and key_index is None and len(deeper) == 1 and deeper[0][1] is None:
            # one key of a nested table, e.g. solver.interior_point.tolerance
            if deeper[0][0] not in table.keys:
                hint = _suggest(deeper[0][0], list(table.keys))
                raise ScenarioError(f"{where}: unknown key {path}.{key_name}.{deeper[0][0]}; {hint}")
        elif key_index is not None or deeper:
            what = "a table" if table is not None else "a value"
            raise ScenarioError(f"{where}: {path}.{key_name} is {what}; set it whole, e.g. {path}.{key_name}=...")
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
    spec = section.keys[leaf] if leaf is not None else None
    if spec is not None and len(rest) == 2:  # a key of a nested table
        spec = spec.table.keys[rest[1][0]]
    is_string = top in ("name", "description") or (spec is not None and spec.convert is _string)
    value = _parse_value(item, text.strip(), is_string)
    if index is None and leaf is None:
        data[top] = value
        return {top: item}
    if not section.array:
        table = data.setdefault(top, {})
        if len(rest) == 2:  # [top.leaf] key = value
            inner = table.setdefault(leaf, {}) if isinstance(table, dict) else None
            if isinstance(inner, dict):  # else from_dict reports the malformed table
                inner[rest[1][0]] = value
            return {f"{top}.{leaf}.{rest[1][0]}": item}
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


def _drop_replaced_contact_form(data: dict, notes: dict[str, str]) -> None:
    """``--set obstacles.lambda_n=... --set obstacles.lambda_t=...`` replaces the file's
    ``lambda_s`` of those obstacles and ``--set obstacles.lambda_s=...`` their
    ``lambda_n, lambda_t``: the two forms of the contact constants exclude each other."""
    tables = data.get("obstacles")
    if not isinstance(tables, list):
        return
    for i, table in enumerate(tables):
        if not isinstance(table, dict):
            continue
        iso = f"obstacles[{i}].lambda_s" in notes
        split = f"obstacles[{i}].lambda_n" in notes or f"obstacles[{i}].lambda_t" in notes
        if split and not iso:
            table.pop("lambda_s", None)
        elif iso and not split:
            table.pop("lambda_n", None)
            table.pop("lambda_t", None)


def _drop_replaced_damage(data: dict, notes: dict[str, str]) -> None:
    """``--set before.from=...`` replaces the file's uniform ``before.damage`` (the damage
    before is then the earlier result's ``β+``), unless ``before.damage`` is set too."""
    before = data.get("before")
    if isinstance(before, dict) and "before.from" in notes and "before.damage" not in notes:
        before.pop("damage", None)


def _drop_replaced_mesh_form(data: dict, notes: dict[str, str]) -> None:
    """``--set mesh.size=...`` replaces the file's ``mesh.nx, mesh.ny`` (and a box's
    ``mesh.nz``) and ``--set mesh.nx=...`` (or ``ny``, or a box's ``nz``) the file's
    ``mesh.size``: the two forms of a rectangle's or a box's mesh exclude each other. A
    thick annulus' ``mesh.nz`` (its layers) goes with its ``mesh.size`` and stays."""
    mesh = data.get("mesh")
    if not isinstance(mesh, dict):
        return
    geometry = data.get("geometry")
    box = isinstance(geometry, dict) and geometry.get("kind") == "box"
    counts = ("nx", "ny", "nz") if box else ("nx", "ny")
    sized = "mesh.size" in notes
    counted = any(f"mesh.{k}" in notes for k in counts)
    if sized and not counted:
        for k in counts:
            mesh.pop(k, None)
    elif counted and not sized:
        mesh.pop("size", None)

