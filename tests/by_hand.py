"""Integrals of Q1 fields on meshes of axis-aligned rectangles, worked out by hand.

Independent of ``percussion.operators`` and ``percussion.discrete`` (their shape
functions, Jacobians, dof layout, Gauss-point order and boundary masses): the tests use
these to recompute ``J``, kinetic and contact terms and momentum balances from ``U+``,
``β+`` and the bare mesh (nodes and cells). On a cell ``[x0, x0 + a] × [y0, y0 + b]``
with corner values ``f_c`` (lower-left, lower-right, upper-right, upper-left):

* ``∫ f = ab · mean(f_c)``;
* ``∫ f g = (ab/36) fᵀ [[4,2,1,2],[2,4,2,1],[1,2,4,2],[2,1,2,4]] g``;
* at ``(ξ, η)`` in ``[−1, 1]²``: ``∂f/∂x = ((f1 − f0)(1 − η) + (f2 − f3)(1 + η)) / 2a``,
  ``∂f/∂y = ((f3 − f0)(1 − ξ) + (f2 − f1)(1 + ξ)) / 2b``; the 2×2 Gauss points
  ``ξ, η = ±1/√3`` carry the weight ``ab/4`` each (SPEC §2's rule for ``J``);
* on a boundary edge of length ``ℓ`` (linear trace): ``∫ f = ℓ(f_a + f_b)/2``,
  ``∫ |f|² = ℓ(|f_a|² + f_a·f_b + |f_b|²)/3``.
"""

import numpy as np

_MASS = np.array([[4.0, 2.0, 1.0, 2.0], [2.0, 4.0, 2.0, 1.0], [1.0, 2.0, 4.0, 2.0], [2.0, 1.0, 2.0, 4.0]]) / 36.0
_G = 1.0 / np.sqrt(3.0)


def rectangles(nodes, cells):
    """``(corner_nodes (m, 4), a (m,), b (m,))``: each cell's nodes reordered lower-left,
    lower-right, upper-right, upper-left by their coordinates; fails unless every cell is
    an axis-aligned rectangle."""
    nodes, cells = np.asarray(nodes, float)[:, :2], np.asarray(cells)
    X = nodes[cells]
    lo, hi = X.min(axis=1), X.max(axis=1)
    right = np.isclose(X[..., 0], hi[:, None, 0])
    top = np.isclose(X[..., 1], hi[:, None, 1])
    assert np.all(right | np.isclose(X[..., 0], lo[:, None, 0]))
    assert np.all(top | np.isclose(X[..., 1], lo[:, None, 1]))
    slot = np.where(top, np.where(right, 2, 3), np.where(right, 1, 0))
    assert np.all(np.sort(slot, axis=1) == np.arange(4)), "not a rectangle"
    corner = np.empty_like(cells)
    np.put_along_axis(corner, slot, cells, axis=1)
    a, b = (hi - lo).T
    return corner, a, b


def integral(nodes, cells, f):
    """``∫Ω f`` of a nodal field ``f`` ``(n,)`` or ``(n, k)``."""
    corner, a, b = rectangles(nodes, cells)
    return np.tensordot(a * b, np.asarray(f, float)[corner].mean(axis=1), axes=1)


def integral_of_square(nodes, cells, f):
    """``∫Ω |f|²`` of a nodal field ``f`` ``(n,)`` or ``(n, k)``."""
    corner, a, b = rectangles(nodes, cells)
    fc = np.asarray(f, float)[corner].reshape(len(corner), 4, -1)  # (m, 4, k)
    return float(np.einsum("c,cik,ij,cjk->", a * b, fc, _MASS, fc))


def at_gauss_points(nodes, cells, f):
    """Value, ``∂/∂x`` and ``∂/∂y`` of a nodal scalar field at the 2×2 Gauss points of each
    cell ``(m, 4)``, and the points' weights ``(m, 4)``."""
    corner, a, b = rectangles(nodes, cells)
    f0, f1, f2, f3 = np.asarray(f, float)[corner].T[:, :, None]
    xi = np.array([-_G, _G, _G, -_G])[None, :]
    eta = np.array([-_G, -_G, _G, _G])[None, :]
    value = (f0 * (1 - xi) * (1 - eta) + f1 * (1 + xi) * (1 - eta) + f2 * (1 + xi) * (1 + eta) + f3 * (1 - xi) * (1 + eta)) / 4
    dx = ((f1 - f0) * (1 - eta) + (f2 - f3) * (1 + eta)) / (2 * a[:, None])
    dy = ((f3 - f0) * (1 - xi) + (f2 - f1) * (1 + xi)) / (2 * b[:, None])
    return value, dx, dy, np.repeat((a * b / 4)[:, None], 4, axis=1)


def strain_rate_norm(nodes, cells, W):
    """``||E(W)||`` (``Exx² + Eyy² + 2Exy²``) at the Gauss points, ``W`` nodal ``(n, 2)``."""
    _, ux, uy, _ = at_gauss_points(nodes, cells, W[:, 0])
    _, vx, vy, _ = at_gauss_points(nodes, cells, W[:, 1])
    return np.sqrt(ux**2 + vy**2 + 2 * (0.5 * (uy + vx)) ** 2)


def edges_on_segment(nodes, cells, segment):
    """Boundary edges (pairs of node indices) with both ends on ``segment``."""
    nodes = np.asarray(nodes, float)[:, :2]
    e = np.stack([cells, np.roll(cells, -1, axis=1)], axis=2).reshape(-1, 2)
    key, count = np.unique(np.sort(e, axis=1), axis=0, return_counts=True)
    boundary = key[count == 1]
    p, q = np.asarray(segment, float)
    d = q - p
    s = (nodes - p) @ d / (d @ d)
    off = np.abs((nodes - p) @ np.array([-d[1], d[0]])) / np.linalg.norm(d)
    tol = 1e-9 * np.ptp(nodes, axis=0).max()
    on = (off <= tol) & (s >= -1e-9) & (s <= 1 + 1e-9)
    return boundary[on[boundary[:, 0]] & on[boundary[:, 1]]]


def edge_integral(nodes, edges, f):
    """``∫ f`` along the edges of a nodal field ``f`` ``(n, k)``."""
    nodes = np.asarray(nodes, float)[:, :2]
    length = np.linalg.norm(nodes[edges[:, 1]] - nodes[edges[:, 0]], axis=1)
    return length @ ((f[edges[:, 0]] + f[edges[:, 1]]) / 2)


def edge_integral_of_square(nodes, edges, f):
    """``∫ |f|²`` along the edges of a nodal field ``f`` ``(n, k)``."""
    nodes = np.asarray(nodes, float)[:, :2]
    length = np.linalg.norm(nodes[edges[:, 1]] - nodes[edges[:, 0]], axis=1)
    fa, fb = f[edges[:, 0]], f[edges[:, 1]]
    return float(length @ ((fa * fa + fa * fb + fb * fb).sum(axis=1) / 3))


def objective(scenario, nodes, cells, U, beta, U_before, beta_before, q):
    """``J(U, β)`` of SPEC §1 from nodal fields ``U, U-`` ``(n, 2)`` and ``β, β-`` ``(n,)``
    on a rectangle mesh: obstacles (``gap = 0``) and percussions found on its boundary."""
    m = scenario.material
    _, bx, by, w = at_gauss_points(nodes, cells, beta)
    b, _, _, _ = at_gauss_points(nodes, cells, (beta_before + beta) / 2)
    t = strain_rate_norm(nodes, cells, (U + U_before) / 2)
    J = m.rho / 2 * integral_of_square(nodes, cells, U - U_before)
    J += np.sum(w * (2 * m.lam / m.r * t**m.r + 2 * m.mu / q * b * t**q))
    J += m.c * integral_of_square(nodes, cells, beta - beta_before) + m.k * np.sum(w * (bx**2 + by**2))
    J += 2 * m.w * integral(nodes, cells, 1 - beta)
    for o in scenario.obstacles:
        J += o.lambda_s / 2 * edge_integral_of_square(nodes, edges_on_segment(nodes, cells, o.segment), U + U_before)
    for p in scenario.percussions:
        J -= np.asarray(p.impulse) @ edge_integral(nodes, edges_on_segment(nodes, cells, p.segment), U)
    return float(J)


def impulse_balance(result):
    """The change of momentum of a solved rectangle-mesh ``result`` and the percussions on
    the body, each computed on its own: ``ρ∫(U+ − U-)``; the external ``∫P`` on the struck
    edges; the obstacles' ``−λs∫(U+ + U-)`` on their edges plus the reactions ``r_N n``
    (the solver's multipliers, ``n = −N`` the obstacle's normal). Returns the three
    2-vectors (clamps, whose reactions have no multiplier, are not counted)."""
    X, cells, s = result.mesh.nodes, result.mesh.cells, result.scenario
    change = s.material.rho * integral(X, cells, result.U_plus - result.U_before)
    one = np.ones((len(X), 1))
    external = sum((np.asarray(p.impulse) * edge_integral(X, edges_on_segment(X, cells, p.segment), one)[0]
                    for p in s.percussions), np.zeros(2))
    obstacles = -(result.contact_reaction[:, None] * result.problem.contact_normals).sum(axis=0)
    for o in s.obstacles:
        obstacles = obstacles - o.lambda_s * edge_integral(X, edges_on_segment(X, cells, o.segment), result.U_plus + result.U_before)
    return change, external, obstacles
