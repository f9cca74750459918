"""Energy balance of the collision (the second law, docs/thermal.md).

Dotting the discrete momentum balance with ``(U+ + U-)/2`` gives, exactly,

``K- + W_ext = K+ + D_vol + D_contact``

with the kinetic energies ``K∓ = ½∫ρ|U∓|²``, the volume dissipation
``D_vol = ∫ Σ : E((U+ + U-)/2)`` (the pressure does no work: ``p div = 0``), the contact
dissipation ``D_contact = ∫∂Ω1 λs |U+ + U-|²/2 + Σ r_N N·(U+ + U-)/2`` and the work of the
external percussion ``W_ext = ∫ΓP P·(U+ + U-)/2``. ``D_vol ≥ 0`` always. ``D_contact ≥ 0``
where the contact nodes approach the obstacle before the collision (``N·U- ≥ 0``, as in
every first impact): a reaction ``r_N > 0`` holds ``N·U+ = 0`` and works
``r_N N·U-/2 ≥ 0``. At a node already leaving the obstacle before (``N·U- < 0``: a later
collision with the velocity of an earlier result, ``before.from`` with ``from_velocity``)
that work is negative, and ``D_contact`` may be. With no external percussion and every
contact node approaching, ``K+ ≤ K-``. The discrepancy measures how well the balance
holds.

The parts come from the terms of ``J`` (:mod:`percussion.functional.terms`): the contact
term's work and the external term's supplied work; the volume dissipation is the work of
the solver's stress (the multiplier of the strain-rate terms together, which no term's
formula gives at a rigid point) and ``r_N``'s work is the contact multiplier's.
"""

from __future__ import annotations

import numpy as np

from ..functional import Functional, stress_work
from ..result import Result

__all__ = ["energy_balance"]


def energy_balance(result: Result) -> dict:
    """``K- + W_ext = K+ + D_vol + D_contact`` at ``result`` (module docstring)."""
    p = result.problem
    U = result.U
    mean = 0.5 * (U + p.U_before)
    J = Functional.of(p, result.q)
    volume = float(np.sum(stress_work(p, U, result.stress)))
    contact = J.term("contact").energy(U, result.beta).work + float(result.contact_reaction @ (p.contact_operator @ mean))
    external = J.term("external_work").energy(U, result.beta).supplied
    before, after = result.kinetic_energy_before, result.kinetic_energy_after
    gap = before + external - after - volume - contact
    scale = max(before + abs(external), after, 1e-300)
    return {
        "kinetic_energy_before": before,
        "kinetic_energy_after": after,
        "dissipated_volume": volume,
        "dissipated_contact": contact,
        "external_work": external,
        "discrepancy": gap,
        "relative_discrepancy": gap / scale,
    }
