"""Temperature after the collision from the dissipated work (paper §2.2, last paragraph;
the paper's eq. 14–16; the derivation is ``docs/thermal.md``).

The temperature does not enter the mechanics (paper §2.2); following Frémond, the heat
released by the collision is its **dissipated work**, the work of the interior and
contact percussions minus the change of free energy (the left side of paper eq. 23).
Per unit volume, with ``e = E((U+ + U-)/2)`` and ``[β] = β+ − β-``:

``q = Σ:e + c[β]² + (μ/2q)||e||^q [β] + (k/2)|grad[β]|² + ξ[β]``

* ``Σ:e = λ||e||^r + μ((β-+β+)/2)||e||^q``: the work of the dissipative percussion
  stress, eq. 18 (the pressure ``p`` does no work: ``p div(U+ + U-) = 0``, eq. 22, cell
  by cell in Q1–P0);
* ``c[β]² + (μ/2q)||e||^q [β]``: the work ``B_d [β]`` of the dissipative damage force
  ``B_d = c[β] + (μ/2q)||e||^q`` (eq. 19, the part from the pseudo-potential Φ of
  eq. 15); the second term is ≤ 0 but ``Σ:e`` outweighs it (``q ≥ 0`` for ``q ≥ 1``);
* ``(k/2)|grad[β]|²``: the work of ``H = k grad β+`` (eq. 20) on ``grad[β]`` minus the
  change of ``(k/2)|grad β|²`` (the flux is evaluated at ``β+``, eq. 23);
* ``ξ[β]``: the work of the reaction ``ξ ∈ ∂I(β+)`` of ``β ≥ 0`` (eq. 19 and 23), where
  ``β+ = 0``: from the discrete damage equation, ``ξ_i = −g_i/2`` with ``g = ∂J/∂β``.

Each part is the heat of a term of ``J`` (:meth:`percussion.functional.Term.energy`):
the Norton–Hoff term's ``damage_drive``, the damage viscosity's, the damage gradient's,
the contact term's; ``Σ:e`` is the work of the solver's stress (the multiplier of the
strain-rate terms together) and ``ξ[β]`` that of the damage bound's multiplier.

Not heat: the cohesion ``w(1 − β)`` (eq. 14; ``2w(1 − β)`` in ``J``): its work
``−w[β]`` is exactly the change of the free energy, energy stored in the broken bonds
(new surface), not released as heat. Because the damage equation makes the total work
of the damage forces vanish (eq. 13), ``∫q = D_vol − [∫Ψ]`` with ``D_vol`` of the
energy balance (:mod:`.energy`) and ``Ψ = w(1 − β) + (k/2)|grad β|²``.

At the contacts the heat is the work of ``R = λs(U+ + U-) + r_N N`` (eq. 21):
``λs|U+ + U-|²/2 + r_N N·(U+ + U-)/2`` per unit length, of which the share
``contact_share`` enters the body (the cells on the contact facets) and the rest the
obstacle. Then, per cell ``K`` (Q1–P0: the cell's heat is the sum over its Gauss
points), ``T+ = T- + (Q_K + share Q_contact,K) / (ρ C |K|)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..functional import Functional, stress_work
from ..mesh import contact_nodes
from ..operators import boundary_facets
from ..result import Result
from ..scenario import Thermal
from .energy import energy_balance

__all__ = ["Heat", "Temperature", "heat", "temperature", "thermal_summary", "contact_cells", "HOT_FRACTION"]

HOT_FRACTION = 0.5  # the hottest region: the cells whose rise is at least this share of the largest


@dataclass(frozen=True)
class Heat:
    """Where the collision's dissipated work goes, per cell (N·mm per mm of depth).

    ``volume``: the heat of the volume dissipation ``∫_K q``; ``contact``: all the heat
    dissipated on the cell's contact facets (before ``contact_share``); ``parts``: the
    total of each term of ``q`` (module docstring); ``stored``: the change of the free
    energy ``[∫Ψ]`` (``cohesion``: ``∫w(1 − β)``, ``gradient``: ``∫(k/2)|grad β|²``),
    which is not heat; ``contact_cell``: cells with a contact facet or contact node."""

    volume: np.ndarray
    contact: np.ndarray
    parts: dict
    stored: dict
    contact_cell: np.ndarray


@dataclass(frozen=True)
class Temperature:
    """``T_before``, ``T_plus`` and ``T_rise = T_plus − T_before`` per cell (K), from
    :class:`Heat` with the heat capacity ``C`` and the contact share of ``thermal``."""

    T_before: np.ndarray
    T_plus: np.ndarray
    T_rise: np.ndarray
    heat: Heat
    thermal: Thermal


def _node_cell_weights(problem, nodes: np.ndarray):
    """``W (len(nodes), m)``: the share ``∫_K φ_i / ∫ φ_i`` of each node's support in each cell."""
    import scipy.sparse as sp

    N = problem.interpolation  # (n_gauss m, n)
    m = problem.mesh.n_cells
    per_cell = sp.csr_matrix(
        (problem.weights, (np.repeat(np.arange(m), problem.weights.size // m), np.arange(problem.weights.size))),
        shape=(problem.mesh.n_cells, problem.weights.size),
    ) @ N  # (m, n): ∫_K φ_i
    W = per_cell[:, nodes].T.tocsr()
    total = np.asarray(W.sum(axis=1)).ravel()
    total[total == 0] = 1.0
    return sp.diags(1.0 / total) @ W


def _facets_with_cells(mesh) -> tuple[np.ndarray, np.ndarray]:
    """The boundary facets (edges ``(f, 2)``, faces ``(f, 4)`` in 3-D) and their cells."""
    if mesh.dim == 3:
        return mesh.boundary_facets, mesh.boundary_facet_index // 6
    return boundary_facets(mesh)


def facet_node_shares(nodes: np.ndarray, facets: np.ndarray) -> np.ndarray:
    """``∫_f φ_a`` for each node ``a`` of each facet, ``(f, k)``: ``ℓ/2`` for a 2-node edge;
    for a bilinear 4-node face, the 2×2 Gauss rule of ``φ_a |∂x/∂ξ × ∂x/∂η|`` (``A/4`` on a
    parallelogram)."""
    if facets.shape[1] == 2:
        length = np.linalg.norm(nodes[facets[:, 1]] - nodes[facets[:, 0]], axis=1)
        return np.repeat(0.5 * length[:, None], 2, axis=1)
    g = 1.0 / np.sqrt(3.0)
    ref = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    points = ref * g
    N = 0.25 * (1 + points[:, None, 0] * ref[None, :, 0]) * (1 + points[:, None, 1] * ref[None, :, 1])  # (4, 4)
    dxi = 0.25 * ref[None, :, 0] * (1 + points[:, None, 1] * ref[None, :, 1])
    deta = 0.25 * ref[None, :, 1] * (1 + points[:, None, 0] * ref[None, :, 0])
    X = nodes[facets]  # (f, 4, 3)
    tx, ty = np.einsum("ga,fai->fgi", dxi, X), np.einsum("ga,fai->fgi", deta, X)
    dA = np.linalg.norm(np.cross(tx, ty), axis=2)  # (f, 4 points)
    return np.einsum("fg,ga->fa", dA, N)


def _contact_heat(result: Result, functional: Functional | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, the heat dissipated on its contact facets: the contact term's heat
    (``λs|U+ + U-|²/2``, with ``lambda_n``, ``lambda_t``, per facet) plus each contact
    node's ``r_N N·(U+ + U-)/2`` shared among its contact facets by ``∫_f φ_i``
    (:func:`facet_node_shares`: length in 2-D, area in 3-D; the cells holding the node
    when it has none); and which cells touch a contact."""
    p = result.problem
    mesh = p.mesh
    J = Functional.of(p, result.q) if functional is None else functional
    out = J.term("contact").energy(result.U, result.beta).heat["contact"].copy()
    mean = 0.5 * (result.U + p.U_before).reshape(p.n_nodes, -1)
    touching = np.zeros(mesh.n_cells, dtype=bool)
    touching[p.contact_facet_cells] = True
    facets, owner = _facets_with_cells(mesh)
    reaction_work = result.contact_reaction * np.einsum("ij,ij->i", p.contact_normals, mean[p.contact_nodes])
    row = 0
    for obstacle in result.scenario.obstacles:
        nodes = contact_nodes(mesh, obstacle)
        rows = slice(row, row + nodes.size)
        row += nodes.size
        inside = np.zeros(mesh.n_nodes, dtype=bool)
        inside[nodes] = True
        mine = inside[facets].all(axis=1)
        f, cells = facets[mine], owner[mine]
        share = facet_node_shares(mesh.nodes, f)  # ∫_f φ_i: ℓ/2 on an edge
        work = reaction_work[rows]
        # each node's r_N work onto its facets in proportion to ∫_f φ_i
        local = np.full(mesh.n_nodes, -1)
        local[nodes] = np.arange(nodes.size)
        along = np.zeros(nodes.size)
        for end in range(f.shape[1]):
            np.add.at(along, local[f[:, end]], share[:, end])
        for end in range(f.shape[1]):
            i = local[f[:, end]]
            np.add.at(out, cells, work[i] * share[:, end] / along[i])
        alone = along == 0
        if np.any(alone):  # a node touching the obstacle with no facet: onto the cells holding it
            W = _node_cell_weights(p, nodes[alone])
            out += W.T @ work[alone]
            touching |= np.asarray((W != 0).sum(axis=0)).ravel() > 0
    if row != p.contact_nodes.size:
        raise ValueError("the contact nodes of the scenario's obstacles are not those of the discrete problem")
    return out, touching


def contact_cells(result: Result) -> np.ndarray:
    """Cells with a contact facet or a contact node (where the contact heat goes), ``(m,)``."""
    return _contact_heat(result)[1]


#: the parts of the volume heat: the terms' heat by name (``stress_work`` replaced by the
#: work of the solver's stress) and the damage bound's reaction; a term's new part adds one
VOLUME_PARTS = ("stress_work", "damage_viscosity", "damage_drive", "damage_gradient", "damage_bound_reaction")
#: the stored energies reported: the terms that store free energy
STORED = {"cohesion": "cohesion", "gradient": "damage_gradient"}


def heat(result: Result) -> Heat:
    """The heat released in each cell (module docstring), with ``q`` = ``result.q``."""
    p = result.problem
    m = p.mesh.n_cells
    J = Functional.of(p, result.q)
    energies = {t.name: t.energy(result.U, result.beta) for t in J.terms if t.name not in ("kinetic", "contact")}
    cells = {name: np.zeros(m) for name in VOLUME_PARTS}
    for energy in energies.values():
        for name, per_cell in energy.heat.items():
            cells[name] = cells.get(name, 0.0) + per_cell
    per_cell = lambda a: a.reshape(m, -1).sum(axis=1)  # noqa: E731 - Q1-P0: a cell is its Gauss points
    # Σ:e with the solver's stress: at rigid points the multiplier, which no term gives
    cells["stress_work"] = per_cell(stress_work(p, result.U, result.stress))
    # the reaction of β ≥ 0 where β+ = 0: ξ_i [β]_i = −(g_i / 2)(β+_i − β-_i), g = ∂J/∂β (J = 2 × the
    # physical potentials, so the physical damage force is g/2)
    jump = result.beta - p.beta_before
    g = J.damage_gradient(result.U, result.beta)
    at_zero = np.flatnonzero((result.beta <= 0.0) & (jump < 0.0))
    if at_zero.size:
        cells["damage_bound_reaction"] = _node_cell_weights(p, at_zero).T @ (-0.5 * g[at_zero] * jump[at_zero])
    volume = sum(cells.values())
    contact, touching = _contact_heat(result, J)
    parts = {name: float(np.sum(value)) for name, value in cells.items()}
    # [∫Ψ], Ψ = w(1 − β) + (k/2)|grad β|²: the energy the cohesion and the damage gradient store
    stored = {key: float(np.sum(energies[name].stored)) if name in energies else 0.0 for key, name in STORED.items()}
    return Heat(volume=volume, contact=contact, parts=parts, stored=stored, contact_cell=touching)


def temperature(result: Result, thermal: Thermal, T_before=None) -> Temperature:
    """``T+ = T- + (Q_K + contact_share Q_contact,K) / (ρ C |K|)`` per cell;
    ``T_before``: the cell temperatures before (K; default the uniform
    ``thermal.uniform_temperature_before``)."""
    m = result.mesh.n_cells
    if T_before is None:
        T_before = np.full(m, thermal.uniform_temperature_before)
    T_before = np.asarray(T_before, dtype=float)
    if T_before.shape != (m,) or not np.all(np.isfinite(T_before)) or np.any(T_before <= 0):
        raise ValueError(f"the temperature before must be a cell field of {m} finite absolute temperatures (K) > 0")
    h = heat(result)
    area = result.problem.weights.reshape(m, -1).sum(axis=1)  # the cells' areas (volumes in 3-D)
    rise = (h.volume + thermal.contact_share * h.contact) / (result.problem.material.rho * thermal.heat_capacity * area)
    return Temperature(T_before=T_before, T_plus=T_before + rise, T_rise=rise, heat=h, thermal=thermal)


def _stats(values: np.ndarray, area: np.ndarray) -> dict:
    return {
        "max": float(values.max()),
        "min": float(values.min()),
        "mean": float(values @ area / area.sum()),
    }


def thermal_summary(result: Result, temp: Temperature, damaged_below: float = 0.5) -> dict:
    """``summary.json``'s ``thermal``: the settings, ``T_plus`` and ``T_rise`` (max, min,
    area-weighted mean), the hottest cell and the hottest region (the connected cells
    around it whose rise is at least :data:`HOT_FRACTION` of the largest: their
    bounding box, its area (``volume`` in 3-D), whether they touch a contact and how much of them is damaged: a node
    of the cell with ``β+`` below ``damaged_below``), where the heat comes from, and the check
    ``∫ρC(T+ − T-) + contact heat into the obstacles + [∫Ψ] = D_vol + D_contact`` of the
    energy balance."""
    mesh = result.mesh
    th = temp.thermal
    h = temp.heat
    area = result.problem.weights.reshape(mesh.n_cells, -1).sum(axis=1)
    beta_cell = result.beta[mesh.cells].mean(axis=1)
    beta_low = result.beta[mesh.cells].min(axis=1)
    damaged = beta_low < damaged_below  # a cell of a band: one of its nodes broken
    hot = int(np.argmax(temp.T_rise))
    top = float(temp.T_rise[hot])
    selected = temp.T_rise >= HOT_FRACTION * top if top > 0 else np.zeros(mesh.n_cells, dtype=bool)
    label, n_zones = mesh.components(selected)
    region = label == label[hot] if selected[hot] else np.zeros(mesh.n_cells, dtype=bool)
    xy = mesh.nodes[mesh.cells[region]].reshape(-1, mesh.dim)

    def where(at_contact: bool, is_damaged: bool) -> str:
        names = [n for n, flag in (("contact", at_contact), ("damaged band", is_damaged)) if flag]
        return " and ".join(names) if names else "sound material away from the contacts"

    rc = float(area[region] @ h.contact_cell[region] / area[region].sum()) if region.any() else 0.0
    rd = float(area[region] @ damaged[region] / area[region].sum()) if region.any() else 0.0
    balance = energy_balance(result)
    into_body = float(result.problem.material.rho * th.heat_capacity * (temp.T_rise @ area))
    contact_total = float(h.contact.sum())
    out_of_body = (1.0 - th.contact_share) * contact_total
    stored = sum(h.stored.values())
    dissipated = balance["dissipated_volume"] + balance["dissipated_contact"]
    gap = dissipated - (into_body + out_of_body + stored)
    scale = max(abs(dissipated), abs(stored), 1e-300)
    return {
        "heat_capacity": th.heat_capacity,
        "contact_share": th.contact_share,
        "T_before": _stats(temp.T_before, area),
        "T_plus": _stats(temp.T_plus, area),
        "T_rise": _stats(temp.T_rise, area),
        "hottest": {
            "cell": hot,
            "centroid": [float(v) for v in mesh.cell_centroids[hot]],
            "T_rise": top,
            "T_plus": float(temp.T_plus[hot]),
            "beta_plus_mean": float(beta_cell[hot]),
            "beta_plus_min": float(beta_low[hot]),
            "at_contact": bool(h.contact_cell[hot]),
            "damaged": bool(damaged[hot]),
            "where": where(bool(h.contact_cell[hot]), bool(damaged[hot])),
        },
        "hot_region": {
            "fraction_of_max": HOT_FRACTION,
            "n_cells": int(region.sum()),
            "volume" if mesh.dim == 3 else "area": float(area[region].sum()),
            "bounding_box": [[float(v) for v in xy.min(axis=0)], [float(v) for v in xy.max(axis=0)]]
            if region.any() else [],
            "centroid": [float(v) for v in (area[region] @ mesh.cell_centroids[region]) / area[region].sum()]
            if region.any() else [],
            "contact_fraction": rc,
            "damaged_fraction": rd,
            "where": where(rc > 0, rd >= 0.5),
            "n_hot_zones": int(n_zones),
        },
        "heat": {
            "volume": float(h.volume.sum()),
            "volume_parts": h.parts,
            "contact": contact_total,
            "contact_into_body": th.contact_share * contact_total,
            "contact_into_obstacles": out_of_body,
            "into_body": into_body,
        },
        "stored_energy_change": {**h.stored, "total": stored},
        "check": {
            "heat_into_body": into_body,
            "contact_heat_into_obstacles": out_of_body,
            "stored_energy_change": stored,
            "dissipated": dissipated,
            "discrepancy": gap,
            "relative_discrepancy": gap / scale,
        },
    }
