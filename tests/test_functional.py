"""Each term of ``J`` (SPEC §1, ``percussion.functional``: the functions by name are views
of the term objects of ``percussion.functional.terms``) against a closed form worked out
by hand, on a small distorted quadrilateral mesh (the terms' other parts: test_terms).

The mesh is 3 × 2 cells, none of them a parallelogram, with a straight bottom edge
(``y = 0``, part of it on an obstacle) and a straight, slanted top edge (struck by a
percussion). Areas, centroid and second moments of the body come from the polygon of
its boundary (shoelace-type formulas), never from the finite-element operators. The
fields are uniform or linear in ``x``: Q1 interpolates a linear field exactly on any
quadrilateral, and the Jacobian determinant of a bilinear map is linear in ``ξ, η``, so
the 2×2 Gauss rule integrates ``(linear)² · detJ`` exactly: the discrete terms must equal
the closed forms to rounding. Every number is non-round, so that no factor hides.

Mutations checked: each made in ``src/`` (a scratch copy), the tests run and seen to
fail, the change undone.

- ``functional.terms.Contact.value``: ``λs/2`` → ``λs/4``: test_contact_term_* (both), test_objective_*
- ``functional.terms.Kinetic.value`` × 1.01: test_kinetic_energy_* (both), test_objective_*
- ``functional.terms.Cohesion.value``: ``2w`` → ``w``: test_cohesion (both), test_objective_*
- ``functional.terms.DamageGradient.value``: ``k`` → ``2k``: test_damage_gradient_*, test_objective_*
- ``functional.terms.ConcaveDissipation.value``: exponent ``r`` → ``r + 0.01``: test_concave_*,
  test_objective_*
- ``functional.terms.NortonHoffDissipation.value``: ``(β- + β)/2`` → ``β``: test_plastic_* (all four),
  test_objective_*
- ``functional.terms.ExternalWork.value``: sign flipped: test_external_work_*, test_objective_*
- ``functional.terms.DamageViscosity.value``: ``c`` → ``c/2``: test_damage_viscosity (both),
  test_objective_*
- ``operators.strain_rate``: ``√2 Exy`` → ``Exy``: test_concave_*, test_plastic_*,
  test_objective_*
- ``operators.vector_mass``/``scalar_mass`` × 1.01: test_kinetic_energy_*,
  test_damage_viscosity, test_objective_*
- ``operators.facet_mass_local`` lumped (``ℓ/2`` on the diagonal): test_contact_term_of_a_linear_velocity,
  test_objective_* (a uniform field cannot tell)
- ``operators.facet_load``: ``0.6 ℓ`` per node instead of ``ℓ/2``: test_external_work_*,
  test_objective_*
- ``discrete``: contact mass assembled with ``2 λs``: test_contact_term_* (both), test_objective_*
"""

import numpy as np
import pytest

from conftest import make
from percussion import functional as F
from percussion.discrete import discretize
from percussion.mesh import from_arrays

# 3 x 2 distorted cells: bottom row on y = 0, top row on the line y = 24.7 + 0.173 x
ROWS = [
    [(0.0, 0.0), (13.7, 0.0), (31.1, 0.0), (47.3, 0.0)],
    [(-1.9, 11.3), (15.2, 12.6), (29.4, 10.1), (48.8, 13.9)],
    [(x, 24.7 + 0.173 * x) for x in (-0.6, 16.9, 30.2, 46.1)],
]
NODES = np.array([p for row in ROWS for p in row])
CELLS = np.array([[4 * j + i, 4 * j + i + 1, 4 * j + i + 5, 4 * j + i + 4] for j in range(2) for i in range(3)])
# the boundary, counter-clockwise: bottom row, right side, top row back, left side
OUTLINE = NODES[[0, 1, 2, 3, 7, 11, 10, 9, 8, 4]]

CONTACT_LENGTH = 31.1  # the obstacle covers the bottom edge from x = 0 to x = 31.1
TOP_A, TOP_B = np.array(ROWS[2][0]), np.array(ROWS[2][-1])
TOP_LENGTH = float(np.linalg.norm(TOP_B - TOP_A))

RHO, MU, LAM, R, Q, C, K, W = 2.3e-3, 37.0, 5.3, 0.37, 1.3, 11.0, 0.7, 2.9
LAMBDA_S = 0.83
V_BEFORE = np.array([3.1, -7.3])
BETA_BEFORE = 0.91
IMPULSE = np.array([0.61, -2.3])

SCENARIO = {
    "name": "distorted",
    "geometry": {"kind": "rectangle", "length": 1.0, "height": 1.0},  # replaced by the mesh below
    "mesh": {"nx": 1, "ny": 1},
    "material": {"rho": RHO, "mu": MU, "lambda": LAM, "r": R, "q": Q, "c": C, "k": K, "w": W},
    "obstacles": [{"segment": [[0.0, 0.0], [CONTACT_LENGTH, 0.0]], "normal": [0.0, 1.0], "lambda_s": LAMBDA_S}],
    "percussions": [{"segment": [TOP_A.tolist(), TOP_B.tolist()], "impulse": IMPULSE.tolist()}],
    "before": {"velocity": V_BEFORE.tolist(), "damage": BETA_BEFORE},
    "solver": {"q_path": [Q]},
}


def polygon_moments(P):
    """Area, centroid and second moments ``S = ∫ x xᵀ`` of a counter-clockwise polygon."""
    x, y = P[:, 0], P[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = cross.sum() / 2
    centroid = np.array([((x + x1) * cross).sum(), ((y + y1) * cross).sum()]) / (6 * area)
    sxx = (cross * (x * x + x * x1 + x1 * x1)).sum() / 12
    syy = (cross * (y * y + y * y1 + y1 * y1)).sum() / 12
    sxy = (cross * (x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y)).sum() / 24
    return area, centroid, np.array([[sxx, sxy], [sxy, syy]])


AREA, CENTROID, SECOND = polygon_moments(OUTLINE)


def integral_of_square(a, G):
    """``∫Ω |a + G x|²`` for a constant vector (or scalar) ``a`` and matrix (or row) ``G``."""
    a, G = np.atleast_1d(a), np.atleast_2d(G)
    return float(a @ a * AREA + 2 * a @ G @ CENTROID * AREA + np.trace(G.T @ G @ SECOND))


@pytest.fixture(scope="module")
def problem():
    return discretize(make(SCENARIO), mesh=from_arrays(NODES, CELLS))


def linear(a, G):
    """Nodal interleaved vector (or nodal scalar) of the field ``a + G x``."""
    values = np.atleast_1d(a)[None, :] + NODES @ np.atleast_2d(G).T
    return values.ravel() if values.shape[1] > 1 else values[:, 0]


# a velocity gradient with all four entries different: e has a shear part
A = np.array([[0.137, -0.291], [0.083, -0.052]])
B0 = np.array([1.7, 2.9])
GRAD_BETA, BETA0 = np.array([-0.0043, 0.0117]), 0.64  # β in [0.44, 0.93] on the body


def mean_strain_rate_velocity():
    """``U`` with ``(U + U-)/2 = B0 + A x``: ``e = sym A`` everywhere."""
    return 2 * linear(B0, A) - np.tile(V_BEFORE, NODES.shape[0])


def strain_rate_norm_by_hand():
    e = 0.5 * (A + A.T)
    return np.sqrt(e[0, 0] ** 2 + e[1, 1] ** 2 + 2 * e[0, 1] ** 2)


def test_the_mesh_is_distorted_and_its_moments_are_the_polygons(problem):
    X = NODES[CELLS]
    assert np.all(np.abs(X[:, 0] + X[:, 2] - X[:, 1] - X[:, 3]).max(axis=1) > 0.3)  # no parallelogram
    assert problem.area == pytest.approx(AREA, rel=1e-13)
    assert problem.contact_nodes.tolist() == [0, 1, 2]


def test_kinetic_energy_of_a_uniform_velocity_change(problem):
    dU = np.array([-4.37, 2.21])
    U = problem.U_before + np.tile(dU, NODES.shape[0])
    assert F.kinetic(problem, U) == pytest.approx(RHO / 2 * dU @ dU * AREA, rel=1e-12)


def test_kinetic_energy_of_a_linear_velocity_change(problem):
    U = problem.U_before + linear(B0, A)
    assert F.kinetic(problem, U) == pytest.approx(RHO / 2 * integral_of_square(B0, A), rel=1e-12)


@pytest.mark.parametrize("uniform", [True, False], ids=["uniform", "linear"])
def test_cohesion(problem, uniform):
    """``∫ 2w(1 − β)``: for a linear ``β``, its value at the centroid times the area."""
    beta = np.full(NODES.shape[0], 0.58) if uniform else linear(BETA0, GRAD_BETA)
    at_centroid = 0.58 if uniform else BETA0 + GRAD_BETA @ CENTROID
    assert F.cohesion(problem, beta) == pytest.approx(2 * W * (1 - at_centroid) * AREA, rel=1e-12)


@pytest.mark.parametrize("uniform", [True, False], ids=["uniform", "linear"])
def test_damage_viscosity(problem, uniform):
    """``∫ c(β − β-)²`` with ``β- = 0.91``."""
    beta = np.full(NODES.shape[0], 0.58) if uniform else linear(BETA0, GRAD_BETA)
    expected = C * (0.58 - BETA_BEFORE) ** 2 * AREA if uniform else C * integral_of_square(BETA0 - BETA_BEFORE, GRAD_BETA)
    assert F.damage_viscosity(problem, beta) == pytest.approx(expected, rel=1e-12)


def test_damage_gradient_of_a_linear_damage(problem):
    assert F.damage_gradient(problem, linear(BETA0, GRAD_BETA)) == pytest.approx(K * GRAD_BETA @ GRAD_BETA * AREA, rel=1e-12)
    assert F.damage_gradient(problem, np.full(NODES.shape[0], 0.3)) == pytest.approx(0.0, abs=1e-15)


def test_concave_dissipation_of_a_uniform_strain_rate(problem):
    """``(2λ/r)||e||^r |Ω|``, ``e = E((U + U-)/2) = sym A``, ``||e||² = exx² + eyy² + 2exy²``."""
    U = mean_strain_rate_velocity()
    t = strain_rate_norm_by_hand()
    np.testing.assert_allclose(F.strain_rate_norm(problem, U), t, rtol=1e-12)
    assert F.concave_dissipation(problem, U) == pytest.approx(2 * LAM / R * t**R * AREA, rel=1e-12)


@pytest.mark.parametrize("q", [Q, 1.83])
@pytest.mark.parametrize("uniform", [True, False], ids=["uniform", "linear"])
def test_plastic_dissipation_of_a_uniform_strain_rate(problem, q, uniform):
    """``(2μ/q)((β- + β)/2)||e||^q``: the mean damage at the centroid for a linear ``β``."""
    U = mean_strain_rate_velocity()
    t = strain_rate_norm_by_hand()
    beta = np.full(NODES.shape[0], 0.58) if uniform else linear(BETA0, GRAD_BETA)
    at_centroid = 0.58 if uniform else BETA0 + GRAD_BETA @ CENTROID
    expected = 2 * MU / q * (BETA_BEFORE + at_centroid) / 2 * t**q * AREA
    assert F.plastic_dissipation(problem, U, beta, q) == pytest.approx(expected, rel=1e-12)


def test_contact_term_of_a_uniform_velocity(problem):
    """``λs/2 |U + U-|² × 31.1`` (the obstacle's facets)."""
    u = np.array([-0.47, 5.9])
    U = np.tile(u, NODES.shape[0])
    s = u + V_BEFORE
    assert F.contact(problem, U) == pytest.approx(LAMBDA_S / 2 * s @ s * CONTACT_LENGTH, rel=1e-12)


def test_contact_term_of_a_linear_velocity(problem):
    """``U + U- = s0 + s1 x`` on ``y = 0``: ``λs/2 (|s0|² L + s0·s1 L² + |s1|² L³/3)``."""
    U = linear(B0, A)
    s0, s1, L = B0 + V_BEFORE, A[:, 0], CONTACT_LENGTH
    expected = LAMBDA_S / 2 * (s0 @ s0 * L + s0 @ s1 * L**2 + s1 @ s1 * L**3 / 3)
    assert F.contact(problem, U) == pytest.approx(expected, rel=1e-12)


def test_external_work_of_a_known_percussion(problem):
    """``−∫ P·U`` on the top edge: ``−P·u L`` for a uniform ``u``, ``−P·U(midpoint) L`` for a linear one."""
    u = np.array([2.3, 1.1])
    assert F.external_work(problem, np.tile(u, NODES.shape[0])) == pytest.approx(-IMPULSE @ u * TOP_LENGTH, rel=1e-12)
    middle = B0 + A @ (TOP_A + TOP_B) / 2
    assert F.external_work(problem, linear(B0, A)) == pytest.approx(-IMPULSE @ middle * TOP_LENGTH, rel=1e-12)


def test_objective_is_the_sum_of_the_closed_forms(problem):
    """``J`` at a linear ``U`` (uniform ``e``) and a linear ``β``, every term by hand."""
    U = mean_strain_rate_velocity()
    beta = linear(BETA0, GRAD_BETA)
    t = strain_rate_norm_by_hand()
    at_centroid = BETA0 + GRAD_BETA @ CENTROID
    dU_a, dU_G = 2 * B0 - 2 * V_BEFORE, 2 * A  # U − U- = 2(B0 + A x) − 2U-
    s0, s1, L = 2 * B0, 2 * A[:, 0], CONTACT_LENGTH  # U + U- = 2(B0 + A x) on y = 0
    expected = (
        RHO / 2 * integral_of_square(dU_a, dU_G)
        + 2 * LAM / R * t**R * AREA
        + 2 * MU / Q * (BETA_BEFORE + at_centroid) / 2 * t**Q * AREA
        + C * integral_of_square(BETA0 - BETA_BEFORE, GRAD_BETA)
        + K * GRAD_BETA @ GRAD_BETA * AREA
        + 2 * W * (1 - at_centroid) * AREA
        + LAMBDA_S / 2 * (s0 @ s0 * L + s0 @ s1 * L**2 + s1 @ s1 * L**3 / 3)
        - IMPULSE @ (2 * (B0 + A @ (TOP_A + TOP_B) / 2) - V_BEFORE) * TOP_LENGTH
    )
    assert F.objective(problem, U, beta) == pytest.approx(expected, rel=1e-12)
