"""The starts: the paths the solver takes to a stationary point of ``J``, one object each.

The problem is non-convex, so the minimizer found depends on the path. Each start is one
run of :func:`~.continuation.run_continuation` from the initial :class:`SolverState` the
start sets up (:meth:`Start.initial`):

* :class:`Continuation` (``"continuation"``) — the paper's path: ``q`` from
  ``q_path[0]`` (2) down to the material's ``q``, each stage warm-started from the
  previous one;
* :class:`Direct` (``"direct"``) — straight at the material's ``q`` from ``U = U-``,
  ``β = β-``;
* :class:`Convex` (``"convex"``) — the problem without the concave term at ``q = 1``
  first, then the full problem at the material's ``q`` from its solution, the tangent
  floor started again;
* :class:`Homotopy` (``"homotopy"``) — as ``"direct"``, the floor held at each level
  until ``J`` settles (graduated non-convexity: the floor smooths the concave term);
* :class:`Coarse` (``"coarse"``) — the problem on a mesh of twice the element size first
  (solved by the ``coarse_starts``, by default ``"direct"``, without moves), its solution
  prolonged onto this mesh (:func:`percussion.transfer.interpolate`), then as
  ``"direct"`` from there (:meth:`Coarse.prepare`); it runs only when the caller gives
  the coarse problem (``percussion.solve`` does, for a rectangle or an annulus).

Each start is registered once, under its name; the names are
:data:`~percussion.scenario.settings.STARTS`, where the settings check the starts they
are given (the scenario layer knows the names, not the objects). :func:`start` looks a
start up; :func:`starts_to_run` drops the starts that would repeat another one's path on
a given problem (:meth:`Start.runs_as`).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import ClassVar

import numpy as np

from ..discrete import DiscreteProblem
from ..functional import Functional
from ..scenario.settings import STARTS, SolverSettings
from ..transfer import interpolate
from .checkpoint import SolverState

__all__ = [
    "Coarse",
    "Continuation",
    "Convex",
    "Direct",
    "Homotopy",
    "Start",
    "start",
    "start_state",
    "starts_to_run",
]


class Start:
    """One starting path: its ``name``, the initial state it sets up, and where on a given
    problem it runs as another start (or not at all)."""

    name: ClassVar[str]

    def initial(self, state: SolverState, q_path: tuple[float, ...]) -> SolverState:
        """``state`` (``U = U-``, ``β = β-``, the floor at ``floor_start``) set up to run
        this start along the continuation ``q_path`` (its last entry the material's ``q``)."""
        raise NotImplementedError

    def runs_as(self, problem: DiscreteProblem, others: frozenset[str], q_path: tuple[float, ...],
                coarse: DiscreteProblem | None) -> str | None:
        """The start that runs for this one on ``problem`` next to the starts ``others``
        (given the coarse problem ``coarse``, or ``None``): its own name, or ``None`` where
        one of ``others`` already runs its path, or another start's name where it cannot
        run as itself."""
        return self.name

    def __repr__(self) -> str:
        return f"<start {self.name!r}>"


_REGISTRY: dict[str, Start] = {}


def _register(cls: type[Start]) -> type[Start]:
    """Register one instance of ``cls`` under ``cls.name`` (one of :data:`STARTS`)."""
    if cls.name not in STARTS or cls.name in _REGISTRY:
        raise RuntimeError(f"start {cls.name!r}: not one of STARTS {STARTS}, or registered twice")
    _REGISTRY[cls.name] = cls()
    return cls


@_register
class Continuation(Start):
    """Along the whole ``q_path``: ``q`` from ``q_path[0]`` down to the material's."""

    name = "continuation"

    def initial(self, state, q_path):
        return replace(state, q_path=tuple(q_path))


@_register
class Direct(Start):
    """Straight at the material's ``q``; the continuation's path when ``q_path`` has one
    entry (it then adds nothing to ``"continuation"``)."""

    name = "direct"

    def initial(self, state, q_path):
        return replace(state, q_path=(q_path[-1],))

    def runs_as(self, problem, others, q_path, coarse):
        return None if len(q_path) == 1 and "continuation" in others else self.name


@_register
class Convex(Start):
    """The problem without the concave term at ``q = 1`` (one convex stage), then the full
    problem at the material's ``q`` from its solution, the floor started again."""

    name = "convex"

    def initial(self, state, q_path):
        return replace(state, q_path=(1.0, q_path[-1]), convex_stages=1)


@_register
class Homotopy(Start):
    """Straight at the material's ``q``, the tangent floor held at each level until ``J``
    settles."""

    name = "homotopy"

    def initial(self, state, q_path):
        return replace(state, q_path=(q_path[-1],), hold_floor=True)

    def same_as_direct(self, problem: DiscreteProblem) -> bool:
        """Whether on ``problem`` the held floor changes nothing, so that this start is
        ``"direct"`` again: when ``J`` has no concave term the floor, which smooths that
        term, has nothing to hold."""
        return not Functional.has_concave_term(problem.material)

    def runs_as(self, problem, others, q_path, coarse):
        return None if self.same_as_direct(problem) and {"direct", "continuation"} & others else self.name


@_register
class Coarse(Start):
    """The problem on the coarser mesh first, its solution prolonged, then straight at the
    material's ``q``. Without a coarse problem it is ``"direct"`` (alone) or nothing (next
    to other starts)."""

    name = "coarse"

    def initial(self, state, q_path):
        return replace(state, q_path=(q_path[-1],), from_coarse=True)

    def runs_as(self, problem, others, q_path, coarse):
        if coarse is not None:
            return self.name
        return None if others else "direct"

    @staticmethod
    def prepare(problem: DiscreteProblem, settings: SolverSettings, state: SolverState,
                coarse: DiscreteProblem) -> SolverState:
        """The state of a coarse start before its coarse solve (``state.from_coarse``),
        made ready: the coarse problem solved by the starts ``settings.coarse_starts`` (one
        after the other, no moves; by default ``direct`` alone, a quarter of the cost of
        one start on a rectangle), its ``U+, β+`` prolonged onto ``problem``'s nodes (``β``
        within ``[0, β-]``, the clamped degrees of freedom at zero). The start's wall time
        counts the coarse solve."""
        from . import solve_problem  # the coarse problem is solved as any problem is

        t0 = time.perf_counter()
        best, _, _ = solve_problem(coarse, replace(settings, starts=settings.coarse_starts, moves=0), workers=1)
        nodes = problem.mesh.nodes
        U = interpolate(coarse.mesh, best.U.reshape(-1, problem.dim), nodes).ravel()
        U[problem.clamped_dofs] = 0.0
        beta = np.clip(interpolate(coarse.mesh, best.beta, nodes), 0.0, problem.beta_before)
        return replace(state, U=U, beta=beta, from_coarse=False, elapsed_s=time.perf_counter() - t0)


if tuple(_REGISTRY) != STARTS:  # every name of the settings has its object, in the same order
    raise RuntimeError(f"registered starts {tuple(_REGISTRY)} differ from STARTS {STARTS}")


def start(name: str) -> Start:
    """The start registered under ``name`` (one of :data:`STARTS`)."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown start {name!r}; known starts: {', '.join(STARTS)}") from None


def start_state(name: str, state: SolverState, q_path: tuple[float, ...]) -> SolverState:
    """The initial ``state`` set up for start ``name`` (:meth:`Start.initial`)."""
    return start(name).initial(state, tuple(q_path))


def starts_to_run(names, problem: DiscreteProblem, q_path: tuple[float, ...],
                  coarse: DiscreteProblem | None) -> list[str]:
    """The starts that run for ``names`` on ``problem`` (in their order, each once): each
    start as :meth:`Start.runs_as` says, given the others asked for."""
    names = list(dict.fromkeys(names))
    q_path = tuple(q_path)
    runs = (start(name).runs_as(problem, frozenset(names) - {name}, q_path, coarse) for name in names)
    return list(dict.fromkeys(name for name in runs if name is not None))
