"""Error messages of the scenario checks: one job, to say where a bad value is and what it is.

Holds :class:`_Context` (the source name and the ``--set`` items, which makes a
:class:`~percussion.scenario.model.ScenarioError` name both), :func:`show` (a value on
one line as it reads in TOML, shortened) and the small wording helpers of the messages.
"""

from __future__ import annotations

import datetime
import difflib
import math
import numbers
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .model import ScenarioError

__all__ = ["show"]


@dataclass(frozen=True)
class _Context:
    """Where the values come from: the source name and the key paths set by ``--set``."""

    source: str
    overrides: dict[str, str] = field(default_factory=dict)  # key path -> "KEY=VALUE"

    def error(self, path: str, text: str) -> ScenarioError:
        notes = [o for p, o in self.overrides.items() if path == p or path.startswith((p + ".", p + "["))]
        return ScenarioError(f"{self.source}: {text}" + (f" (from --set {notes[-1]})" if notes else ""))

def show(value: Any) -> str:
    """A value as TOML text on one line (or its repr), shortened for messages."""
    try:
        text = _inline(value)
    except TypeError:
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _inline(value: Any) -> str:
    """``value`` written as an inline TOML value (arrays and tables on one line)."""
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
        return _quoted(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_inline(v) for v in value) + "]"
    if isinstance(value, dict):
        keys = (k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _quoted(k) for k in value)
        return "{" + ", ".join(f"{k} = {_inline(v)}" for k, v in zip(keys, value.values())) + "}"
    if isinstance(value, (datetime.date, datetime.time)):
        return value.isoformat()
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def _quoted(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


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
    """The closest key (difflib's ratio of at least 0.6; ties go to the key listed first,
    e.g. ``lambda`` -> ``lambda_s`` before ``lambda_n``, ``lambda_t``), or the valid keys."""
    scored = [(difflib.SequenceMatcher(None, word, c).ratio(), -i, c) for i, c in enumerate(choices)]
    close = [t for t in scored if t[0] >= 0.6]
    return f"did you mean {max(close)[2]!r}?" if close else f"valid keys: {', '.join(choices)}"

