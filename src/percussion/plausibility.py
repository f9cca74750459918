"""Is the discrete problem a collision, and is its speed plausible? One job: the checks of
the state before against the obstacles and the material, with their rules.

**A collision needs an approach.** At each contact node (one per node and obstacle, see
:class:`~percussion.discrete.DiscreteProblem`) the *approach speed* is ``U-·N``, ``N`` the
body's outward normal there (``= −`` the obstacle's ``normal``): ``> 0`` where the body
moves into the obstacle, ``< 0`` where it moves away, ``0`` where it slides or is at rest.
A node *approaches* when ``U-·N > GRAZING × V`` and *separates* when ``U-·N < −GRAZING ×
V``, with ``V = max |U-|`` over the body (``GRAZING = 1e-6``: within it the body grazes).
When no contact node approaches and nothing else acts (no ``[[percussions]]``, no
``[[clamped]]``), there is no collision and :func:`check_collision` refuses the scenario
(the model would still "collide" and stop the body). When some contact nodes approach and
others separate, each obstacle with separating nodes gets a warning: the model lets those
nodes leave the obstacle, the collision acts where the body approaches.

**Speeds are in mm/s.** :func:`speed_warning` compares the impact speed ``V`` (``max
|U-|``, or the speed the percussion alone gives the body) with the material's speed scales:
``sqrt(4w/ρ)`` (kinetic energy per volume ``ρV²/2`` equal to the cohesion ``2w``),
``μ/(ρ h̄)`` and ``λ/(ρ h̄)`` (the dissipations ``μ||e||``, ``λ||e||^r`` of a strain rate
``V/h̄`` equal to the kinetic energy per volume, ``h̄`` the mean element size); scales of a
zero constant are left out. It warns when ``V`` is below ``SLOW × every scale`` (``SLOW =
1e-3``: three orders of magnitude; nothing can deform or break, the body moves as a
rigid one) **and** ``V < MM_PER_S_SUSPECT = 100``, i.e. the numbers read as an impact
in m/s (1 to 100 m/s) typed where mm/s are expected. A body at rest struck by a
percussion is not checked (no impact speed was typed). The built-ins run at 12.5 and
25 m/s (``V`` at least 0.2 × the smallest scale) and are not warned.

**The damage length against the mesh.** The only length of the functional is that of the
damage gradient ``k|grad β|²`` (paper eq. 14): weighed against the cohesion ``2w(1 − β)``
it gives ``sqrt(k/w)``, against the damage viscosity ``c[β]²`` (eq. 15) ``sqrt(k/c)`` (mm,
with ``k`` in N and ``w, c`` in N/mm²; a zero ``w`` or ``c`` gives no length).
:func:`damage_length_warning` warns when one of them is below the mean element size
``h̄``: the gradient term cannot then spread a band over more than one element, so the
damage bands are one element wide and the damaged area changes with the mesh
(``docs/mesh_objectivity.md``). ``k = 0`` has no damage length at all and is warned the
same way. Every built-in is warned (the printed bar: ``sqrt(k/w) = 0.007 mm`` against
``h̄ = 20 mm``).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "check_collision",
    "speed_warning",
    "speed_scales",
    "damage_lengths",
    "damage_length_warning",
    "GRAZING",
    "SLOW",
    "MM_PER_S_SUSPECT",
]

GRAZING = 1e-6  # |U-·N| at most this × max |U-|: the node grazes (neither approaches nor separates)
SLOW = 1e-3  # V below this × every material speed scale: implausibly slow
MM_PER_S_SUSPECT = 100.0  # mm/s: a speed below this reads as m/s typed where mm/s are expected


def _range(values: np.ndarray) -> str:
    lo, hi = float(values.min()), float(values.max())
    if np.isclose(lo, hi, rtol=1e-9, atol=0.0):
        return f"{hi:.6g} mm/s"
    return f"{lo:.6g} to {hi:.6g} mm/s"


def check_collision(scenario, c_nodes: np.ndarray, c_normals: np.ndarray, c_owner: np.ndarray, U_before: np.ndarray):
    """The rule of the module docstring: raise :class:`~percussion.scenario.ScenarioError`
    when nothing collides; return the warnings (a list of strings) where some contact
    nodes separate. ``c_owner`` is the obstacle index of each contact node row,
    ``c_normals`` their normals ``(n_c, dim)``, ``U_before`` the nodal velocity before,
    ``(n, dim)`` (or interleaved, ``(dim n,)``)."""
    from .scenario import ScenarioError

    U = np.asarray(U_before, dtype=float)
    if U.ndim == 1:
        U = U.reshape(-1, np.shape(c_normals)[1])
    V = float(np.linalg.norm(U, axis=1).max(initial=0.0))
    approach = np.einsum("ij,ij->i", U[c_nodes], c_normals) if c_nodes.size else np.zeros(0)
    tol = GRAZING * V
    approaching, separating = approach > tol, approach < -tol
    n_obstacles = len(scenario.obstacles)
    if not approaching.any():
        if scenario.percussions or scenario.clamped:
            return []
        parts = []
        for i in range(n_obstacles):
            a = approach[c_owner == i]
            if a.size == 0:
                continue
            how = "moving away" if (a < -tol).all() else ("sliding or at rest" if (np.abs(a) <= tol).all() else
                                                            "moving away or sliding")
            parts.append(f"obstacles[{i}]: U-·N = {_range(a)} at its {a.size} contact node(s), {how}")
        origin = "before.velocity"
        if scenario.before.from_result is not None and scenario.before.from_velocity:
            origin = f"the U+ of before.from = {scenario.before.from_result!r} (from_velocity = true)"
        raise ScenarioError(
            f"{scenario.source}: no collision: no contact node approaches its obstacle "
            f"({'; '.join(parts) if parts else 'no contact node'}; U-·N is the velocity before along the body's "
            f"outward normal N = -normal, > 0 toward the obstacle) and no percussion or clamp acts; "
            f"the velocity before comes from {origin}: check its sign and direction (mm/s)"
        )
    warnings = []
    for i in range(n_obstacles):
        mine = c_owner == i
        away = separating & mine
        if away.any():
            warnings.append(
                f"obstacles[{i}]: {int(away.sum())} of {int(mine.sum())} contact node(s) move away from it before the "
                f"collision (U-·N = {_range(approach[away])}, N the body's outward normal): they may leave it, "
                f"the collision acts where the body approaches"
            )
    return warnings


def speed_scales(material, h: float) -> dict[str, float]:
    """The material's nonzero speed scales (mm/s) of the module docstring."""
    rho = material.rho
    scales = {
        "sqrt(4w/rho)": float(np.sqrt(4 * material.w / rho)),
        "mu/(rho h)": material.mu / (rho * h),
        "lambda/(rho h)": material.lam / (rho * h),
    }
    return {k: v for k, v in scales.items() if v > 0}


def speed_warning(material, h: float, V: float, shown: str) -> str | None:
    """The warning of the module docstring for impact speed ``V`` (mm/s), or None;
    ``shown`` is how the speed was given (e.g. ``before.velocity = [0.5, -1.0]``, or three
    components in 3-D)."""
    scales = speed_scales(material, h)
    if not scales or not 0 < V < MM_PER_S_SUSPECT or V >= SLOW * min(scales.values()):
        return None
    listed = ", ".join(f"{k} = {v:.3g}" for k, v in scales.items())
    return (
        f"velocities are in mm/s: {shown} is {V:.3g} mm/s, more than {1 / SLOW:.0f} times below every speed "
        f"scale of the material ({listed} mm/s): the body can only move rigidly; did you mean m/s "
        f"(multiply by 1000)?"
    )


def damage_lengths(material) -> dict[str, float]:
    """The damage lengths (mm) of the module docstring, ``{"sqrt(k/w)": ..., "sqrt(k/c)": ...}``,
    for the nonzero ``w`` and ``c``."""
    constants = {"sqrt(k/w)": material.w, "sqrt(k/c)": material.c}
    return {name: float(np.sqrt(material.k / v)) for name, v in constants.items() if v > 0}


def damage_length_warning(material, h: float) -> str | None:
    """The warning of the module docstring when a damage length is below the mean element
    size ``h`` (mm), or None."""
    below = {name: v for name, v in damage_lengths(material).items() if v < h}
    if not below:
        return None
    if material.k == 0:
        what = f"k = 0: the damage has no length (no gradient term) to set against the mean element size {h:.3g} mm"
    else:
        lengths = " and ".join(f"{name} = {v:.2g} mm" for name, v in below.items())
        what = (f"the damage length{'s' if len(below) > 1 else ''} {lengths} {'are' if len(below) > 1 else 'is'} "
                f"below the mean element size {h:.3g} mm")
    return (
        f"{what}: the damage bands will be one element wide, and the damaged area will change with the mesh "
        f"(docs/mesh_objectivity.md)"
    )
