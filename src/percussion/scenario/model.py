"""The scenario's data classes (stage 1 of the data flow): one job, to hold the checked input.

Holds :class:`ScenarioError` and the frozen data classes :class:`Geometry`,
:class:`MeshSpec`, :class:`Material`, :class:`Obstacle`, :class:`Clamp`,
:class:`Percussion`, :class:`Before`, :class:`Thermal` and :class:`Scenario` (whose ``solver`` is the
:class:`~.settings.SolverSettings` of :mod:`.settings`). Nothing here reads a file or
knows a mesh. Units are the paper's: N, mm, s (velocities in mm/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .settings import SolverSettings

__all__ = [
    "ScenarioError",
    "Segment",
    "Polygon",
    "Geometry",
    "MeshSpec",
    "Material",
    "Obstacle",
    "Clamp",
    "Percussion",
    "Before",
    "Thermal",
    "Scenario",
]

Segment = tuple[tuple[float, float], tuple[float, float]]
#: a planar convex polygon of a 3-D scenario: its vertices ``[x, y, z]`` in order
Polygon = tuple[tuple[float, float, float], ...]


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names the file, the key and the rule."""


@dataclass(frozen=True)
class Geometry:
    """The body: ``kind = "rectangle"`` (``length × height``, lower-left corner ``origin``),
    ``"annulus"`` (ring of radii ``inner_radius < outer_radius`` about ``center``, meshed
    with gmsh; with a ``thickness``, the thick ring ``0 ≤ z ≤ thickness`` of hexahedra),
    ``"box"`` (3-D: ``size = [Lx, Ly, Lz]`` from the corner ``origin = [x, y, z]``) or
    ``"mesh"`` (a mesh ``file`` of quadrilaterals and/or triangles, the triangles split
    into quadrilaterals, or of hexahedra: :func:`percussion.mesh.read`).

    :attr:`dim` is 3 for a box or a thick ring, 2 for a rectangle or an annulus, and
    None for a mesh file (its cells decide)."""

    kind: str = "rectangle"
    length: float | None = None
    height: float | None = None
    origin: tuple[float, float] = (0.0, 0.0)
    file: str | None = None  # kind = "mesh": path relative to the scenario file
    center: tuple[float, float] | None = None  # kind = "annulus"
    inner_radius: float | None = None
    outer_radius: float | None = None
    size: tuple[float, float, float] | None = None  # kind = "box"
    thickness: float | None = None  # kind = "annulus" in 3-D

    @property
    def dim(self) -> int | None:
        if self.kind == "box" or (self.kind == "annulus" and self.thickness is not None):
            return 3
        if self.kind in ("rectangle", "annulus"):
            return 2
        return None


@dataclass(frozen=True)
class MeshSpec:
    """Rectangle: ``nx × ny`` cells, or an element size ``size`` (mm) from which
    ``nx = round(length / size)``, ``ny = round(height / size)`` (halves rounded up, at
    least 1). Box: ``nx × ny × nz`` or ``size`` likewise. Annulus: the element size
    ``size`` (a thick ring: also through its thickness, or ``nz`` layers)."""

    nx: int | None = None
    ny: int | None = None
    size: float | None = None
    nz: int | None = None

    def divisions(self, length: float, height: float) -> tuple[int, int]:
        """``(nx, ny)`` of a ``length × height`` rectangle."""
        if self.size is None:
            return self.nx, self.ny
        return max(1, math.floor(length / self.size + 0.5)), max(1, math.floor(height / self.size + 0.5))

    def divisions_3d(self, size: tuple[float, float, float]) -> tuple[int, int, int]:
        """``(nx, ny, nz)`` of a box of sides ``size``."""
        if self.size is None:
            return self.nx, self.ny, self.nz
        return tuple(max(1, math.floor(s / self.size + 0.5)) for s in size)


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
    """A flat rigid obstacle face: boundary nodes within ``gap`` of ``segment`` (2-D) or
    of the planar convex ``polygon`` (3-D; ``segment`` is then None) touch it. ``normal``
    is the obstacle's unit normal pointing toward the body (2 or 3 components).

    The contact term is ``lambda_n/2 (U_N + U-_N)² + lambda_t/2 |U_T + U-_T|²`` on the
    contact surface (normal and tangential parts of ``U + U-``); the paper's isotropic
    form (eq. 16), ``lambda_s/2 |U + U-|²``, is ``lambda_n = lambda_t = lambda_s``. Give
    either ``lambda_s`` or both ``lambda_n`` and ``lambda_t`` (checked by
    :func:`~.checks.from_dict`); :attr:`normal_constant` and :attr:`tangential_constant`
    are the two constants whichever form was given."""

    segment: Segment | None
    normal: tuple[float, ...]
    lambda_s: float | None = None
    gap: float = 0.0
    lambda_n: float | None = None
    lambda_t: float | None = None
    polygon: Polygon | None = None

    @property
    def dim(self) -> int:
        """2 for a ``segment``, 3 for a ``polygon``."""
        return 2 if self.polygon is None else 3

    @property
    def normal_constant(self) -> float:
        """``lambda_n``, or ``lambda_s`` in the isotropic form."""
        return self.lambda_s if self.lambda_n is None else self.lambda_n

    @property
    def tangential_constant(self) -> float:
        """``lambda_t``, or ``lambda_s`` in the isotropic form."""
        return self.lambda_s if self.lambda_t is None else self.lambda_t


@dataclass(frozen=True)
class Clamp:
    """Boundary nodes on ``segment`` (2-D) or on the planar ``polygon`` (3-D) have the
    ``components`` of ``U+`` named (``"x"``, ``"y"``, ``"z"``) zero; ``components = None``:
    every component."""

    segment: Segment | None = None
    polygon: Polygon | None = None
    components: tuple[str, ...] | None = None

    @property
    def dim(self) -> int:
        return 2 if self.polygon is None else 3


@dataclass(frozen=True)
class Percussion:
    """External surface percussion on ``segment`` (2-D: ``impulse`` in N s/mm², per mm of
    boundary and per mm of depth) or on the planar ``polygon`` (3-D: ``impulse`` a 3-vector
    in N s/mm² per mm² of surface)."""

    segment: Segment | None = None
    impulse: tuple[float, ...] = (0.0, 0.0)
    polygon: Polygon | None = None

    @property
    def dim(self) -> int:
        return 2 if self.polygon is None else 3


@dataclass(frozen=True)
class Before:
    """State before the collision: rigid velocity ``velocity + angular_velocity e_z × (x − x_c)``
    (3-D: ``velocity`` and ``angular_velocity`` 3-vectors, ``v + ω × (x − x_c)``)
    (``x_c``: the area-weighted mean of the cells' vertex averages, see
    :func:`percussion.mesh.velocity_before`) and uniform damage ``damage``; or, for
    successive collisions, ``from_result``: the ``result.vtu`` of an earlier run on the
    same mesh (TOML key ``from``, relative to the scenario file), whose ``β+`` is the
    damage before and, when ``from_velocity``, whose ``U+`` is the velocity before."""

    velocity: tuple[float, ...] = (0.0, 0.0)
    angular_velocity: float | tuple[float, float, float] = 0.0
    damage: float = 1.0
    from_result: str | None = None
    from_velocity: bool = False


@dataclass(frozen=True)
class Thermal:
    """The optional ``[thermal]`` table: the temperature after the collision from the
    dissipated work (``docs/thermal.md``), ``T+ = T- + q / (rho heat_capacity)`` per cell
    with ``q`` the heat per unit volume of the cell.

    ``heat_capacity``: the specific heat capacity ``C`` in mm²/(s²·K) (N·mm per tonne per
    K, with ``rho`` in N·s²/mm⁴ = tonne/mm³): ``C[mm²/(s²·K)] = 1e6 × C[J/(kg·K)]``
    (concrete, 880 J/(kg·K): 8.8e8); ``temperature_before``: the uniform temperature
    ``T-`` before the collision, K (None: :data:`DEFAULT_TEMPERATURE`, or the earlier
    result's ``T_plus`` with ``before.from``); ``contact_share``: the share of the heat
    dissipated at the contacts that enters the body, in [0, 1] (the rest goes into the
    obstacles)."""

    heat_capacity: float
    temperature_before: float | None = None
    contact_share: float = 0.5

    #: ``T-`` (K) when neither ``temperature_before`` nor an earlier result gives it: 20 °C
    DEFAULT_TEMPERATURE = 293.15

    @property
    def uniform_temperature_before(self) -> float:
        """``temperature_before``, or :data:`DEFAULT_TEMPERATURE` when not given."""
        return self.DEFAULT_TEMPERATURE if self.temperature_before is None else self.temperature_before


@dataclass(frozen=True)
class Scenario:
    """A checked scenario: the body, its mesh, its material, what stops or strikes it,
    its state before the collision, the solver settings and, optionally, the
    ``[thermal]`` table (None: no temperature computed). ``description``: one line saying
    what the scenario is (``percussion scenarios`` lists it); not a parameter of the
    collision, so it is left out of equality and of ``to_dict``."""

    name: str
    geometry: Geometry
    mesh: MeshSpec
    material: Material
    obstacles: tuple[Obstacle, ...] = ()
    clamped: tuple[Clamp, ...] = ()
    percussions: tuple[Percussion, ...] = ()
    before: Before = field(default_factory=Before)
    solver: SolverSettings = field(default_factory=SolverSettings)
    thermal: Thermal | None = None
    description: str | None = field(default=None, compare=False)
    base_dir: Path | None = None  # folder of the TOML file, for relative paths
    source: str = field(default="<dict>", compare=False)  # file name, for messages

    def result_before_path(self) -> Path | None:
        """The earlier ``result.vtu`` named by ``[before] from``, resolved against the scenario's folder."""
        if self.before.from_result is None:
            return None
        path = Path(self.before.from_result)
        return path if path.is_absolute() or self.base_dir is None else self.base_dir / path
