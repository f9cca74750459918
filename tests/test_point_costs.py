"""The interior point's point cost ``φ(t) = a t + b t^q`` (percussion.solver.point_costs),
written once for both kernel sets.

``φ``, ``φ′``, ``φ″`` against their closed forms and against finite differences of ``φ``
and ``φ′``; the compiled copy (``kernels._costs``) against the same function evaluated on
Python floats, bit for bit (both take the C library's ``pow``), and against the numpy
evaluation to rounding (numpy's vectorized ``pow`` may differ by an ulp: it does where it
uses AVX-512); the compiled point terms against the compiled ``_costs`` point by point, bit
for bit (one definition), and against the numpy kernel set to rounding.

Mutations checked (each made by hand in ``point_costs.py``, the test seen failing, the code
restored): ``φ′ = a + b p`` (no ``q``) → ``test_the_costs_match_their_closed_forms`` and
``test_the_derivatives_match_finite_differences``; ``φ″`` with ``p·t`` for ``p/t`` → both;
``φ = a t + b p`` → both; the ``q = 1`` branch with ``φ′ = a`` →
``test_the_costs_match_their_closed_forms[1.0]``; ``kernels.point_terms`` computing its own
``φ″ = q (q − 1) b t^(q−2)`` instead of calling ``_costs`` →
``test_both_kernel_sets_give_the_same_point_terms``.
"""

import numpy as np
import pytest

from percussion.solver.kernel_sets import NumpyKernels
from percussion.solver.point_costs import costs, slope

kernels = pytest.importorskip("percussion.solver.kernels")


def _data(n=500, seed=0):
    rng = np.random.default_rng(seed)
    return 10.0 ** rng.uniform(-4, 2, n), rng.uniform(0.0, 3.0, n), rng.uniform(0.1, 5.0, n)


@pytest.mark.parametrize("q", [1.0, 1.01, 1.5, 2.0])
def test_the_costs_match_their_closed_forms(q):
    t, a, b = _data()
    phi, dphi, d2 = costs(t, a, b, q)
    np.testing.assert_allclose(phi, a * t + b * t**q, rtol=1e-14)
    np.testing.assert_allclose(dphi, a + q * b * t ** (q - 1.0), rtol=1e-14)
    np.testing.assert_allclose(d2, q * (q - 1.0) * b * t ** (q - 2.0), rtol=1e-13, atol=0.0)
    assert np.array_equal(slope(t, a, b, q), dphi)


@pytest.mark.parametrize("q", [1.0, 1.01, 1.5, 2.0])
def test_the_derivatives_match_finite_differences(q):
    t, a, b = _data(seed=1)
    h = 1e-6 * t
    up, down = costs(t + h, a, b, q), costs(t - h, a, b, q)
    np.testing.assert_allclose((up[0] - down[0]) / (2 * h), costs(t, a, b, q)[1], rtol=1e-7)
    d2 = costs(t, a, b, q)[2]
    np.testing.assert_allclose((up[1] - down[1]) / (2 * h), d2, rtol=1e-6, atol=1e-9 * np.abs(d2).max())


@pytest.mark.parametrize("q", [1.0, 1.01, 2.0])
def test_the_compiled_costs_are_the_python_ones_bit_for_bit_and_numpys_to_rounding(q):
    t, a, b = _data(n=50, seed=2)
    vectorized = costs(t, a, b, q)
    for g in range(t.size):
        scalar = costs(float(t[g]), float(a[g]), float(b[g]), q)
        assert kernels._costs(t[g], a[g], b[g], q) == tuple(float(v) for v in scalar)
        assert kernels._slope(t[g], a[g], b[g], q) == scalar[1]
    for got, ref in zip(vectorized, zip(*(kernels._costs(t[g], a[g], b[g], q) for g in range(t.size)))):
        np.testing.assert_allclose(np.broadcast_to(got, t.shape), ref, rtol=4e-16, atol=0.0)


@pytest.mark.parametrize("q", [1.0, 1.01, 2.0])
def test_both_kernel_sets_give_the_same_point_terms(q):
    rng = np.random.default_rng(3)
    n = 400
    v = rng.normal(size=(3, n))
    s = np.vstack([np.linalg.norm(v, axis=0) * (1 + rng.uniform(0.01, 2, n)), v])
    w = rng.normal(size=(3, n))
    z = np.vstack([np.linalg.norm(w, axis=0) * (1 + rng.uniform(0.01, 2, n)), w])
    a, b = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    numba_terms = kernels.point_terms(s, z, a, b, q, 1e-11)
    # the compiled point terms take φ′ and φ″ from the compiled _costs: bit for bit
    own = np.array([kernels._costs(s[0, g], a[g], b[g], q) for g in range(n)])  # (n, 3): φ, φ′, φ″
    assert np.array_equal(numba_terms[0], own[:, 1] - z[0])  # r_t = φ′ − z0
    assert np.array_equal(numba_terms[1], own[:, 2])  # φ″
    assert np.array_equal(numba_terms[2], np.maximum(own[:, 1], np.sqrt(z[1] * z[1] + z[2] * z[2] + z[3] * z[3])))  # ž0
    numpy_terms = NumpyKernels.point_terms(s, z, a, b, q, 1e-11)
    for got, ref in zip(numba_terms[:3], numpy_terms[:3]):  # r_t, φ'', ž0 per point, numpy's pow
        np.testing.assert_allclose(np.broadcast_to(got, (n,)), np.broadcast_to(ref, (n,)), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(numba_terms[3:], numpy_terms[3:], rtol=1e-13)  # the sums, in another order
