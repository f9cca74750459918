"""The cases of a sweep: ``--vary 'KEY=V1;V2;...'`` parsed, checked and multiplied out.

Every value is checked exactly as ``run --set KEY=VALUE`` checks it (the same
:func:`percussion.load` of the scenario with the override), before anything runs; a bad
value is named by its place in its ``--vary`` (``--vary material.rho, value 4 of 5
('abc'): ...``). Every combination of the varied values is one :class:`Case`, checked
whole (its resolved parameters are what identifies it in the output folder), with a
folder name a person can read: ``velocity=0,-1562.5__rho=3e-05``.

Nothing here runs a solver or knows Dask; :mod:`.sweep` runs the cases.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import tomli_w

from ..api import load
from ..scenario import ScenarioError, builtin_names, to_dict
from ..scenario.overrides import _parse_key, _parse_value

__all__ = ["toml_value", "Case", "Vary", "parse_vary", "plan_cases", "scenario_source", "case_name", "split_values"]

MAX_NAME = 120  # characters of a case folder's name (longer ones are cut and get a hash)
_UNSAFE = re.compile(r"[^A-Za-z0-9._,=+\-]")


@dataclass(frozen=True)
class Vary:
    """One ``--vary``: the key and its values, each as typed (TOML text) and as parsed."""

    key: str
    texts: tuple[str, ...]
    values: tuple[Any, ...]


@dataclass
class Case:
    """One combination of the varied values: ``values`` ``{key: parsed value}`` in the order
    of the ``--vary`` options, ``texts`` the same as typed, ``overrides`` every ``KEY=VALUE``
    given to ``run --set`` (the sweep's ``--set`` first), ``parameters`` the resolved
    scenario (``to_dict``) and ``name`` its folder's name."""

    name: str
    values: dict[str, Any]
    texts: dict[str, str]
    overrides: list[str]
    parameters: dict = field(repr=False)


def split_values(text: str) -> list[str]:
    """``'[0,-1000];[0,-1562.5]'`` -> ``['[0,-1000]', '[0,-1562.5]']``: split at the ``;``
    outside TOML strings (a ``;`` inside ``"..."`` or ``'...'`` stays); each part stripped."""
    parts, current, quote = [], [], None
    i = 0
    while i < len(text):
        ch = text[i]
        if quote:
            current.append(ch)
            if ch == "\\" and quote == '"' and i + 1 < len(text):
                current.append(text[i + 1])
                i += 1
            elif ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
            current.append(ch)
        elif ch == ";":
            parts.append("".join(current).strip())
            current = []
        else:
            current.append(ch)
        i += 1
    parts.append("".join(current).strip())
    return parts


def scenario_source(source: str | Path) -> str:
    """A built-in's name as it is, a file as its absolute path (the cases run in other
    processes, maybe on other machines that share the file system, from another folder)."""
    text = str(source)
    if text in builtin_names():
        return text
    path = Path(text)
    return str(path.resolve()) if path.is_file() else text


def toml_value(value: Any) -> str:
    """A Python value as compact TOML text on one line (``[0, -1562.5]``, ``3e-05``,
    ``true``, ``"text"``; a table as ``{ a = 1 }``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)):
        return json.dumps(value) if not isinstance(value, float) or math.isfinite(value) else (
            "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf"))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    return tomli_w.dumps({"v": value}).partition("=")[2].strip()


def _normalized(obj):
    return json.loads(json.dumps(obj))


def parse_vary(items: Iterable[str] | Mapping[str, Sequence[Any]], source: str, sets: Sequence[str]) -> list[Vary]:
    """The ``--vary`` options, each value checked with the scenario and the sweep's
    ``--set`` as ``run --set`` checks it. ``items``: ``'KEY=V1;V2;...'`` strings, or a
    mapping ``{key: [values]}`` (a ``str`` value is TOML text as on the command line, any
    other value is written as TOML). Raises :class:`ScenarioError` naming the ``--vary``,
    the value's place and the problem."""
    if isinstance(items, Mapping):
        pairs = [
            (str(key), [v if isinstance(v, str) else toml_value(v) for v in values], f"{key}=...")
            for key, values in items.items()
        ]
    else:
        pairs = []
        for item in items:
            key, sep, text = str(item).partition("=")
            if not sep or not key.strip():
                raise ScenarioError(f"--vary {item}: expected KEY=V1;V2;..., e.g. --vary 'material.rho=3e-5;3e-6'")
            pairs.append((key.strip(), split_values(text), str(item)))
    if not pairs:
        raise ScenarioError("nothing to vary: give at least one --vary 'KEY=V1;V2;...'")
    set_keys = {s.partition("=")[0].strip() for s in sets}
    out: list[Vary] = []
    seen: set[str] = set()
    for key, texts, item in pairs:
        if key in seen:
            raise ScenarioError(f"--vary {key} is given twice: give all its values in one --vary, separated by ';'")
        if key in set_keys:
            raise ScenarioError(f"--vary {key}: the key is also given to --set; give it to one of them")
        seen.add(key)
        try:
            _parse_key(key, key)
        except ScenarioError as exc:
            raise ScenarioError(f"--vary {key}: {str(exc).removeprefix(f'--set {key}: ')}") from None
        if not texts or texts == [""]:
            raise ScenarioError(f"--vary {item}: no values; give them separated by ';', e.g. {key}=1;2;3")
        values, identities = [], {}
        for i, text in enumerate(texts, start=1):
            where = f"--vary {key}, value {i} of {len(texts)} ({text!r})"
            if not text:
                raise ScenarioError(f"{where}: empty value (two ';' in a row, or one at the end?)")
            override = f"{key}={text}"
            try:
                scenario = load(source, [*sets, override])
            except ScenarioError as exc:
                message = str(exc).removeprefix(f"--set {override}: ")
                raise ScenarioError(f"{where}: {message}") from None
            identity = json.dumps(to_dict(scenario), sort_keys=True)
            if identity in identities:
                j = identities[identity]
                raise ScenarioError(f"{where}: gives the same scenario as value {j} ({texts[j - 1]!r}); give each value once")
            identities[identity] = i
            values.append(_parse_value(override, text, is_string=False) if _is_toml(text) else text)
        out.append(Vary(key, tuple(texts), tuple(values)))
    return out


def _is_toml(text: str) -> bool:
    try:
        _parse_value("", text, is_string=False)
        return True
    except ScenarioError:
        return False


def _value_label(value: Any) -> str:
    """``[0, -1562.5]`` -> ``0,-1562.5``; ``3e-05`` -> ``3e-05``; strings as they are."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, (list, tuple)):
        return ",".join(_value_label(v) for v in value)
    if isinstance(value, dict):
        return ",".join(f"{k}-{_value_label(v)}" for k, v in value.items())
    return str(value)


def _labels(keys: Sequence[str]) -> dict[str, str]:
    """The short name of each varied key in folder names: its last part (``rho``), the
    whole key where two keys share the last part."""
    last = {k: k.split(".")[-1] for k in keys}
    counts: dict[str, int] = {}
    for v in last.values():
        counts[v] = counts.get(v, 0) + 1
    return {k: (v if counts[v] == 1 else k) for k, v in last.items()}


def case_name(values: Mapping[str, Any], labels: Mapping[str, str] | None = None) -> str:
    """The folder name of a case: ``label=value`` joined by ``__``, characters other than
    letters, digits and ``._,=+-`` replaced by ``_``; cut to :data:`MAX_NAME` characters
    with a hash of the whole appended when longer."""
    labels = labels or _labels(list(values))
    name = "__".join(f"{labels[k]}={_value_label(v)}" for k, v in values.items())
    name = _UNSAFE.sub("_", name).lstrip(".") or "case"
    if len(name) > MAX_NAME:
        digest = hashlib.sha1(name.encode()).hexdigest()[:8]
        name = f"{name[: MAX_NAME - 9]}~{digest}"
    return name


def plan_cases(source: str, vary: Sequence[Vary], sets: Sequence[str]) -> list[Case]:
    """Every combination of the varied values (the first ``--vary`` varies slowest), each
    checked whole with :func:`percussion.load`. Names that coincide after the character
    replacement get a hash of their values appended."""
    labels = _labels([v.key for v in vary])
    cases: list[Case] = []
    for combo in itertools.product(*(range(len(v.values)) for v in vary)):
        values = {v.key: v.values[i] for v, i in zip(vary, combo)}
        texts = {v.key: v.texts[i] for v, i in zip(vary, combo)}
        overrides = [*sets, *(f"{k}={t}" for k, t in texts.items())]
        try:
            scenario = load(source, overrides)
        except ScenarioError as exc:
            together = ", ".join(f"{k}={t}" for k, t in texts.items())
            raise ScenarioError(f"--vary: the case {together}: {exc}") from None
        cases.append(Case(case_name(values, labels), values, texts, overrides, _normalized(to_dict(scenario))))
    names: dict[str, int] = {}
    for c in cases:
        names[c.name] = names.get(c.name, 0) + 1
    for c in cases:
        if names[c.name] > 1:
            digest = hashlib.sha1(json.dumps(c.texts, sort_keys=True).encode()).hexdigest()[:8]
            c.name = f"{c.name[: MAX_NAME - 9]}~{digest}"
    return cases
