"""Units of every number ``summary.json`` holds (its ``units`` block).

The scenario's units are N, mm and s. The body is 2-D (plane strain): every integral
over it or its boundary is per mm of depth, so the energies (``J`` and its terms, the
kinetic energies, the dissipations) are N·mm per mm of depth, an applied percussion
``P`` (``percussions.impulse``, ``∫_ΓP P·U dΓ`` is an energy per mm of depth,
:func:`percussion.operators.facet_load`) is an impulse per mm of boundary per mm of
depth, N·s/mm², and its total ``impulse`` N·s per mm of depth. Percussion stresses and
pressures (the multipliers of eq. 18 and 22) are N·s/mm², nodal contact reactions N·s/mm.
Temperatures are K; the heat capacity ``C`` of ``[thermal]`` is mm²/(s²·K) (with ``ρ`` in
N·s²/mm⁴ = tonne/mm³, ``ρC`` is N/(mm²·K), an energy per volume per K):
``C[mm²/(s²·K)] = 1e6 × C[J/(kg·K)]`` (``docs/thermal.md``).

:data:`UNITS` maps summary paths to unit strings (ASCII: ``*`` for the product,
``^`` for powers): a path is a chain of keys joined by ``.``, ``[]`` for "each element
of a list", ``*`` for "any key"; an exact path wins over a ``*`` one. ``"1"`` marks a
dimensionless number (ratios, relative residuals, counts, flags). :func:`unit_of`
finds a path's unit.

A 3-D body (hexahedra) has no depth: its energies are N·mm, the percussion ``P`` an
impulse per mm² of boundary (N·s/mm²), the total ``impulse`` N·s, nodal contact
reactions N·s, and its measures are volumes: :data:`UNITS_3D` (:func:`units_3d`) is
:data:`UNITS` with those units and the 3-D keys (``fragments[].volume``,
``damaged_volume_fraction``, ``regime.zones[].extents``, ``parameters.mesh.nz``, the
polygons, ...) in place of the 2-D ones; ``units_block(3)`` and ``unit_of(path, 3)``
read it.
"""

from __future__ import annotations

__all__ = ["SYSTEM", "SYSTEM_3D", "UNITS", "UNITS_3D", "FIELD_UNITS", "FIELD_UNITS_3D", "units_block", "unit_of",
           "units_3d"]

SYSTEM = (
    "N, mm, s; plane strain: energies, impulses and reactions are per mm of depth "
    "('N*mm per mm of depth' = N*mm/mm); '1' = dimensionless; '[]' = each list element, '*' = any key"
)

ENERGY = "N*mm per mm of depth"
SPEED = "mm/s"
HEAT_CAPACITY = "mm^2/(s^2*K) (= 1e6 x J/(kg*K))"

UNITS: dict[str, str] = {
    # the body and the run
    "mesh.h": "mm",
    "mesh.n_elements": "1",
    "mesh.n_nodes": "1",
    "impact_speed": SPEED,
    "impulse": "N*s/mm (per mm of depth)",
    "kinetic_energy_before": ENERGY,
    "kinetic_energy_after": ENERGY,
    "objective": ENERGY,
    "objective_terms.*": ENERGY,
    "constraint_violation.*": "1",
    "kkt_residual": "1",
    "kkt.*": "1",
    "iterations": "1",
    "conic_iterations": "1",
    "wall_time_s": "s",
    "q": "1",
    "starts[].objective": ENERGY,
    "starts[].kkt_residual": "1",
    "starts[].wall_time_s": "s",
    "starts[].*": "1",
    "starts[].report.*": "1",
    "starts[].report.routes.*": "1",
    "moves.objective_before": ENERGY,
    "moves.objective_after": ENERGY,
    "moves.*": "1",
    "moves.local_solves[].objective_before": ENERGY,
    "moves.local_solves[].objective": ENERGY,
    "moves.local_solves[].floor": "1 (times the velocity scale / h)",
    "moves.local_solves[].wall_time_s": "s",
    "moves.local_solves[].*": "1",
    "starts[].moves[].objective_before": ENERGY,
    "starts[].moves[].objective": ENERGY,
    "starts[].moves[].floor": "1 (times the velocity scale / h)",
    "starts[].moves[].wall_time_s": "s",
    "starts[].moves[].*": "1",
    "minima[].objective": ENERGY,
    "minima[].gap": "1",
    "minima[].n_fragments": "1",
    "minima[].n_pieces_without_debris": "1",
    "minima[].fragments[].area": "mm^2",
    "minima[].fragments[].velocity": SPEED,
    "minima_spread": "1",
    "almost_solved_steps": "1",
    "velocity_steps": "1",
    "history[].objective": ENERGY,
    "history[].time_s": "s",
    "history[].floor": "1 (times the velocity scale / h)",
    "history[].*": "1",
    "energy_balance.*": ENERGY,
    "energy_balance.relative_discrepancy": "1",
    "n_fragments": "1",
    "n_debris": "1",
    "fragments[].id": "1",
    "fragments[].n_cells": "1",
    "fragments[].area": "mm^2",
    "fragments[].centroid": "mm",
    "fragments[].velocity": SPEED,
    "fragments[].angular_velocity": "rad/s",
    "fragments[].fit_residual": "1",
    "fragments[].touches_obstacles": "1 (obstacle indices)",
    "fragments[].reference_obstacle": "1 (obstacle index)",
    "fragments[].normal_velocity": SPEED,
    "fragments[].tangential_velocity": SPEED,
    "fragments[].normal_velocity_range": SPEED,
    "fragments[].speed_range": SPEED,
    "fragments[].contact_normal_velocity": SPEED,
    "fragments[].speed": SPEED,
    "fragments[].rotation_speed": "mm/s (|angular_velocity| times the largest distance from the centroid)",
    "fragments[].reference_speed": "mm/s (the velocity scale the motion labels compare with)",
    "fragment_threshold": "1",
    "damaged_area_fraction": "1",
    "regime.thresholds.*": "1",
    "regime.n_pieces": "1",
    "regime.damaged_area_fraction": "1",
    "regime.band_area_fraction": "1",
    "regime.diffuse_area_fraction": "1",
    "regime.n_bands": "1",
    "regime.n_diffuse": "1",
    "regime.zones[].id": "1",
    "regime.zones[].n_cells": "1",
    "regime.zones[].area": "mm^2",
    "regime.zones[].area_fraction": "1",
    "regime.zones[].extent": "mm",
    "regime.zones[].width_elements": "1 (elements)",
    "regime.zones[].boundary_stretches": "1",
    "regime.zones[].centroid": "mm",
    "regime.zones[].mean_div_U_plus": "1/s",
    # the temperature after the collision ([thermal] only; docs/thermal.md)
    "thermal.heat_capacity": HEAT_CAPACITY,
    "thermal.contact_share": "1",
    "thermal.T_before.*": "K",
    "thermal.T_plus.*": "K",
    "thermal.T_rise.*": "K",
    "thermal.hottest.cell": "1 (cell index)",
    "thermal.hottest.centroid": "mm",
    "thermal.hottest.T_rise": "K",
    "thermal.hottest.T_plus": "K",
    "thermal.hottest.tied[].cell": "1 (cell index)",
    "thermal.hottest.tied[].centroid": "mm",
    "thermal.hottest.*": "1",
    "thermal.hot_region.fraction_of_max": "1",
    "thermal.hot_region.n_cells": "1",
    "thermal.hot_region.area": "mm^2",
    "thermal.hot_region.bounding_box": "mm",
    "thermal.hot_region.centroid": "mm",
    "thermal.hot_region.*": "1",
    "thermal.heat.*": ENERGY,
    "thermal.heat.volume_parts.*": ENERGY,
    "thermal.stored_energy_change.*": ENERGY,
    "thermal.check.*": ENERGY,
    "thermal.check.relative_discrepancy": "1",
    # the scenario (parameters: the resolved TOML)
    "parameters.geometry.*": "mm",
    "parameters.mesh.nx": "1",
    "parameters.mesh.ny": "1",
    "parameters.mesh.size": "mm",
    "parameters.material.rho": "N*s^2/mm^4",
    "parameters.material.mu": "N*s^q/mm^2",
    "parameters.material.lambda": "N*s^r/mm^2",
    "parameters.material.r": "1",
    "parameters.material.q": "1",
    "parameters.material.c": "N/mm^2",
    "parameters.material.k": "N",
    "parameters.material.w": "N/mm^2",
    "parameters.obstacles[].segment": "mm",
    "parameters.obstacles[].normal": "1",
    "parameters.obstacles[].gap": "mm",
    "parameters.obstacles[].lambda_s": "N*s^2/mm^3",
    "parameters.obstacles[].lambda_n": "N*s^2/mm^3",
    "parameters.obstacles[].lambda_t": "N*s^2/mm^3",
    "parameters.clamped[].segment": "mm",
    "parameters.percussions[].segment": "mm",
    "parameters.percussions[].impulse": "N*s/mm^2 (per mm of boundary per mm of depth)",
    "parameters.before.velocity": SPEED,
    "parameters.before.angular_velocity": "rad/s",
    "parameters.before.damage": "1",
    "parameters.solver.*": "1",
    "parameters.thermal.heat_capacity": HEAT_CAPACITY,
    "parameters.thermal.temperature_before": "K",
    "parameters.thermal.contact_share": "1",
    "parameters.solver.interior_point.*": "1",
    "parameters.solver.clarabel.*": "1",
    "parameters.solver.damage.*": "1",
}

# fields of result.vtu and the pictures, for the README and the VTU's field data
FIELD_UNITS: dict[str, str] = {
    "U_plus": SPEED,
    "U_before": SPEED,
    "beta_plus": "1",
    "beta_before": "1",
    "contact_reaction": "N*s/mm (nodal, per mm of depth)",
    "div_U_plus": "1/s",
    "strain_rate_norm": "1/s",
    "pressure": "N*s/mm^2",
    "fragment_id": "1",
    "T_plus": "K",
    "T_rise": "K (T_plus - T_before)",
}


SYSTEM_3D = (
    "N, mm, s; 3-D body: energies N*mm, impulses N*s, percussions per mm^2 of boundary; "
    "'1' = dimensionless; '[]' = each list element, '*' = any key"
)
ENERGY_3D = "N*mm"

# the keys whose name says "area" in 2-D and "volume" in 3-D
_AREA_KEYS = {
    "minima[].fragments[].area": ("minima[].fragments[].volume", "mm^3"),
    "fragments[].area": ("fragments[].volume", "mm^3"),
    "damaged_area_fraction": ("damaged_volume_fraction", "1"),
    "regime.damaged_area_fraction": ("regime.damaged_volume_fraction", "1"),
    "regime.band_area_fraction": ("regime.band_volume_fraction", "1"),
    "regime.diffuse_area_fraction": ("regime.diffuse_volume_fraction", "1"),
    "regime.zones[].area": ("regime.zones[].volume", "mm^3"),
    "regime.zones[].area_fraction": ("regime.zones[].volume_fraction", "1"),
    "thermal.hot_region.area": ("thermal.hot_region.volume", "mm^3"),
}


def units_3d() -> dict[str, str]:
    """:data:`UNITS` for a 3-D body (module docstring)."""
    out = {}
    for key, unit in UNITS.items():
        key, unit = _AREA_KEYS.get(key, (key, unit))
        out[key] = ENERGY_3D if unit == ENERGY else unit
    out.update({
        "mesh.dim": "1",
        "impulse": "N*s",
        "regime.zones[].extents": "mm",
        "regime.zones[].encircles": "1",
        "parameters.mesh.nz": "1",
        "parameters.geometry.*": "mm",
        "parameters.obstacles[].polygon": "mm",
        "parameters.clamped[].polygon": "mm",
        "parameters.clamped[].components": "1",
        "parameters.percussions[].polygon": "mm",
        "parameters.percussions[].impulse": "N*s/mm^2 (per mm^2 of boundary)",
    })
    return out


UNITS_3D: dict[str, str] = units_3d()
FIELD_UNITS_3D: dict[str, str] = {
    **FIELD_UNITS,
    "contact_reaction": "N*s (nodal)",
    "stress": "N*s/mm^2 (cell mean; symmetric tensor xx, yy, zz, xy, yz, xz)",
}


def unit_of(path: str, dim: int = 2) -> str | None:
    """The unit of a summary path (``fragments[].velocity``) of a ``dim``-D result: the
    exact entry, else the entry with the last key replaced by ``*``; None when
    :data:`UNITS` (:data:`UNITS_3D`) has neither."""
    units = UNITS_3D if dim == 3 else UNITS
    if path in units:
        return units[path]
    head, _, _ = path.rpartition(".")
    return units.get(f"{head}.*" if head else "*")


def units_block(dim: int = 2) -> dict:
    """``summary.json``'s ``units``: ``system`` (the conventions) and ``keys`` (:data:`UNITS`,
    :data:`UNITS_3D` for ``dim = 3``) and ``fields`` (those of ``result.vtu``)."""
    if dim == 3:
        return {"system": SYSTEM_3D, "keys": dict(UNITS_3D), "fields": dict(FIELD_UNITS_3D)}
    return {"system": SYSTEM, "keys": dict(UNITS), "fields": dict(FIELD_UNITS)}
