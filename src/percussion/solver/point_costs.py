"""The interior point's cost of each Gauss point's ``t``, written once for both kernel sets.

The velocity step's cone program (:mod:`.interior_point`) charges each point ``g`` the
convex cost ``φ_g(t) = a_g t + b_g t^q`` of its strain-rate bound ``t_g ≥ ||e_g||``
(``a_g``, ``b_g`` from :meth:`.velocity.VelocityStep.point_costs`: the concave term's
tangent and the Norton–Hoff dissipation). The iteration needs ``φ``, ``φ′`` and ``φ″``
(the objective, the t-stationarity ``φ′(t) = z0`` and the t-row of the Newton matrix).

The functions here are plain arithmetic on floats or numpy arrays: numpy evaluates them
vectorized (:class:`.kernel_sets.NumpyKernels`, :class:`.interior_point.ConeQPSolver`)
and :mod:`.kernels` compiles the same functions with Numba into its fused loops, so both
kernel sets use one definition. (Numba's cache checks the source of the file a cached
kernel is in, not of the functions it calls: after editing this module, delete the
``kernels.*.nbi``/``.nbc`` files of ``__pycache__`` — the comparisons of
``tests/test_kernels.py`` fail on a stale cache.)
"""

from __future__ import annotations

__all__ = ["costs", "slope"]


def costs(t, a, b, q):
    """``(φ(t), φ′(t), φ″(t))`` of ``φ(t) = a t + b t^q``, from one power ``p = t^(q−1)``:

    ``φ = a t + b (p t)``, ``φ′ = a + q b p``, ``φ″ = q (q − 1) b (p / t)``;

    for ``q = 1`` (no power: ``t^0`` would make ``φ″ = 0 · ∞`` at ``t = 0``)
    ``a t + b t``, ``a + b`` and ``0``. ``t``, ``a``, ``b``: floats or arrays of one
    shape, ``t > 0``; ``q ≥ 1`` a float."""
    if q > 1.0:
        p = t ** (q - 1.0)
        return a * t + b * (p * t), a + b * q * p, b * q * (q - 1.0) * (p / t)
    return a * t + b * t, a + b, 0.0 * t


def slope(t, a, b, q):
    """``φ′(t) = a + q b t^(q−1)`` (``a + b`` for ``q = 1``), as :func:`costs` gives it."""
    return costs(t, a, b, q)[1]
