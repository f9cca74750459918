"""Scenarios (stage 1 of the data flow): geometry, material, obstacles, state before.

A scenario is plain data, read from TOML (see ``scenarios/*.toml`` for the built-ins).
Units are the paper's: N, mm, s (velocities in mm/s).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .mesh import QuadMesh, read, rectangle

Segment = tuple[tuple[float, float], tuple[float, float]]


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names the file, the key and the rule."""


@dataclass(frozen=True)
class Geometry:
    kind: str = "rectangle"  # "rectangle" | "mesh" (later "annulus")
    length: float | None = None
    height: float | None = None
    origin: tuple[float, float] = (0.0, 0.0)
    file: str | None = None  # kind = "mesh": path relative to the scenario file


@dataclass(frozen=True)
class MeshSpec:
    nx: int | None = None
    ny: int | None = None


@dataclass(frozen=True)
class Material:
    """Paper eq. 14-15: density coefficient ``rho``, dissipation ``mu, lam`` with
    exponents ``q`` (convex, in [1, 2]) and ``r`` (concave, in (0, 1)), damage
    viscosity ``c``, damage diffusion ``k`` and cohesion ``w``."""

    rho: float
    mu: float
    lam: float
    r: float
    q: float
    c: float
    k: float
    w: float


@dataclass(frozen=True)
class Obstacle:
    """A flat rigid obstacle face: boundary nodes within ``gap`` of ``segment`` touch it.
    ``normal`` is the obstacle's unit normal pointing toward the body (eq. 16: ``lambda_s``)."""

    segment: Segment
    normal: tuple[float, float]
    lambda_s: float
    gap: float = 0.0


@dataclass(frozen=True)
class Clamp:
    """Boundary nodes on ``segment`` have ``U+ = 0``."""

    segment: Segment


@dataclass(frozen=True)
class Percussion:
    """External surface percussion (impulse per unit length of boundary) on ``segment``."""

    segment: Segment
    impulse: tuple[float, float]


@dataclass(frozen=True)
class Before:
    """State before the collision: rigid velocity ``velocity + angular_velocity × (x − centroid)``
    and damage ``beta_before`` (a number, or later a previous result file)."""

    velocity: tuple[float, float] = (0.0, 0.0)
    angular_velocity: float = 0.0
    damage: float = 1.0


@dataclass(frozen=True)
class SolverSettings:
    q_path: tuple[float, ...] = (2.0, 1.5, 1.2, 1.1, 1.05, 1.01)
    tolerance: float = 1e-6
    max_iterations: int = 60


@dataclass(frozen=True)
class Scenario:
    name: str
    geometry: Geometry
    mesh: MeshSpec
    material: Material
    obstacles: tuple[Obstacle, ...] = ()
    clamped: tuple[Clamp, ...] = ()
    percussions: tuple[Percussion, ...] = ()
    before: Before = field(default_factory=Before)
    solver: SolverSettings = field(default_factory=SolverSettings)
    base_dir: Path | None = None  # folder of the TOML file, for relative paths

    def build_mesh(self) -> QuadMesh:
        g = self.geometry
        if g.kind == "rectangle":
            return rectangle(g.length, g.height, self.mesh.nx, self.mesh.ny, origin=g.origin)
        if g.kind == "mesh":
            path = Path(g.file)
            if not path.is_absolute() and self.base_dir is not None:
                path = self.base_dir / path
            return read(path)
        raise ScenarioError(f"geometry.kind = {g.kind!r} is not supported (use 'rectangle' or 'mesh')")

    def velocity_before(self, mesh: QuadMesh) -> np.ndarray:
        """Nodal rigid velocity ``U-(x) = v + ω e_z × (x − x_c)``, shape ``(n, 2)``,
        ``x_c`` the area centroid of the body."""
        a = mesh.cell_areas
        centroid = (a[:, None] * mesh.cell_centroids).sum(axis=0) / a.sum()
        d = mesh.nodes - centroid
        omega = self.before.angular_velocity
        v = np.asarray(self.before.velocity, dtype=float)
        return v[None, :] + omega * np.column_stack([-d[:, 1], d[:, 0]])
