"""The built-in scenarios: one job, to name them and give their text.

Holds :func:`builtin_names` (in the paper's order, :data:`_PAPER_ORDER`),
:func:`builtin_text` and the folder they are read from: the package data
``percussion/scenarios/<name>.toml``.
"""

from __future__ import annotations

import difflib
from importlib.resources import files
from importlib.resources.abc import Traversable

from .model import ScenarioError

__all__ = ["builtin_names", "builtin_text"]


def _builtin_dir() -> Traversable:
    return files("percussion") / "scenarios"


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

