"""Algebra of the second-order cone, vectorized over Gauss points.

A cone quantity is a ``(k, ng)`` array (component-major) of any cone size ``k`` (4 for
the plane strain rates, 7 in 3-D): row 0 the scalar part, rows 1 to ``k − 1`` the vector
part. Holds the Jordan product and its inverse, the determinant
``v0² − ||v1||²``, the largest step to the cone boundary, and the Nesterov–Todd scaling
(Vandenberghe, *The CVXOPT linear and quadratic cone program solvers*, 2010) used by
:mod:`.interior_point`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["dot", "jdet", "jordan", "jordan_solve", "max_step_soc", "max_step_nonneg", "strictly_inside", "NTScaling"]


def dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Point-wise dot product of ``(k, ng)`` arrays."""
    out = u[0] * v[0]
    for i in range(1, u.shape[0]):
        out += u[i] * v[i]
    return out


def jdet(v: np.ndarray) -> np.ndarray:
    """``v0² − ||v1||²`` computed as ``(v0 − ||v1||)(v0 + ||v1||)``."""
    r = np.sqrt(dot(v[1:], v[1:]))
    return (v[0] - r) * (v[0] + r)


def jordan(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Jordan product ``u ∘ v = (uᵀv, u0 v1 + v0 u1)``."""
    out = np.empty_like(u)
    out[0] = dot(u, v)
    out[1:] = u[0] * v[1:] + v[0] * u[1:]
    return out


def jordan_solve(lam: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``x`` with ``lam ∘ x = r``."""
    x = np.empty_like(r)
    x[0] = (lam[0] * r[0] - dot(lam[1:], r[1:])) / jdet(lam)
    x[1:] = (r[1:] - x[0] * lam[1:]) / lam[0]
    return x


def max_step_soc(s: np.ndarray, ds: np.ndarray) -> float:
    """Largest ``α`` with ``s + α ds`` in every cone (``inf`` when unbounded): the
    smallest positive root of ``jdet(s + α ds) = a α² + 2 b α + c``, computed with
    ``s`` and ``ds`` scaled to unit size per cone (no overflow for huge directions)."""
    ns = np.abs(s).max(axis=0)
    nd = np.abs(ds).max(axis=0)
    nd = np.where(nd > 0, nd, 1.0)
    sn, dn = s / ns, ds / nd
    a = jdet(dn)
    b = sn[0] * dn[0] - dot(sn[1:], dn[1:])
    c = jdet(sn)
    disc = b * b - a * c
    ok = (disc >= 0) & ((a < 0) | (b < 0))
    if not np.any(ok):
        return np.inf
    # a step α of the scaled direction is a step α ns/nd of the original one
    return float(np.min((c[ok] / (np.sqrt(disc[ok]) - b[ok])) * ns[ok] / nd[ok]))


def strictly_inside(v: np.ndarray) -> bool:
    return bool(np.all(v[0] > 0) and np.all(jdet(v) > 0))


def max_step_nonneg(s: np.ndarray, ds: np.ndarray) -> float:
    neg = ds < 0
    return float(np.min(-s[neg] / ds[neg])) if np.any(neg) else np.inf


class NTScaling:
    """Nesterov–Todd scaling ``W = η W̄`` of each cone at ``(s, z)``: ``W z = W⁻¹ s = λ``.

    ``W̄ = [[w̄0, w̄1ᵀ], [w̄1, I + w̄1w̄1ᵀ/(1 + w̄0)]]``, ``W̄⁻¹ = J W̄ J``,
    ``W⁻² = η⁻²(2 v vᵀ − J)`` with ``v = J w̄`` and ``J = diag(1, −1, …, −1)``."""

    def __init__(self, s: np.ndarray, z: np.ndarray) -> None:
        ds, dz = np.sqrt(jdet(s)), np.sqrt(jdet(z))
        sb, zb = s / ds, z / dz
        gamma = np.sqrt(0.5 * (1.0 + dot(sb, zb)))
        w = np.empty_like(s)
        w[0] = sb[0] + zb[0]
        w[1:] = sb[1:] - zb[1:]
        w /= 2 * gamma
        self.w = w
        self.eta = np.sqrt(ds / dz)

    def _apply_bar(self, v: np.ndarray) -> np.ndarray:
        w = self.w
        w1v1 = dot(w[1:], v[1:])
        out = np.empty_like(v)
        out[0] = w[0] * v[0] + w1v1
        out[1:] = v[1:] + (v[0] + w1v1 / (1.0 + w[0])) * w[1:]
        return out

    def apply(self, v: np.ndarray) -> np.ndarray:
        """``W v``."""
        return self.eta * self._apply_bar(v)

    def apply_inverse(self, v: np.ndarray) -> np.ndarray:
        """``W⁻¹ v = η⁻¹ J W̄ J v``."""
        Jv = v.copy()
        Jv[1:] *= -1
        out = self._apply_bar(Jv)
        out[1:] *= -1
        return out / self.eta

    def apply_inverse_square(self, v: np.ndarray) -> np.ndarray:
        """``W⁻² v = η⁻²(2 (Jw̄)(Jw̄ · v) − J v)``."""
        w = self.w
        c = 2.0 * (w[0] * v[0] - dot(w[1:], v[1:]))
        out = np.empty_like(v)
        out[0] = c * w[0] - v[0]
        out[1:] = v[1:] - c * w[1:]
        return out / self.eta**2
