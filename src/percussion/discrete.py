"""The discrete problem: a scenario on a mesh turned into operators and vectors.

This is stage 3 of the data flow (scenario -> mesh -> **discrete operators** -> solver).
Nothing here depends on the solver; the solver and the functional read these fields.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import operators as op
from .plausibility import check_collision, speed_warning
from .mesh import HexMesh, QuadMesh, build_mesh, contact_nodes, validate_against_mesh, velocity_before
from .mesh.boundary import nodes_on
from .scenario import Material, Scenario, ScenarioError

__all__ = ["DiscreteProblem", "discretize"]


@dataclass(frozen=True, eq=False)
class DiscreteProblem:
    """Operators of the Q1–P0 discretization (paper section 4) on a ``QuadMesh`` (2-D,
    plane strain) or a ``HexMesh`` (3-D). Velocities are interleaved nodal vectors of
    length ``dim·n`` (``dof(node, comp) = dim·node + comp``)."""

    mesh: QuadMesh | HexMesh
    material: Material
    rule: op.GaussRule
    mass: sp.csr_matrix  # ∫ U·V (no rho)
    strain_rate: sp.csr_matrix  # (n_strain n_points, dim n): U -> [Exx, Eyy, √2 Exy] (3-D: 6 rows)
    mean_divergence: sp.csr_matrix  # (m, dim n)
    interpolation: sp.csr_matrix  # (n_points, n): nodal scalar -> Gauss points
    damage_mass: sp.csr_matrix  # (n, n) ∫ β φ
    damage_stiffness: sp.csr_matrix  # (n, n) ∫ grad β · grad φ
    contact_mass: sp.csr_matrix  # (dim n, dim n) Σ_obstacles ∫_∂Ω1 V·(λn n nᵀ + λt (I − n nᵀ)) U
    contact_nodes: np.ndarray  # (n_c,) one row per (node, obstacle) pair
    contact_normals: np.ndarray  # (n_c, dim) outward normal N of the body (= −obstacle normal)
    contact_operator: sp.csr_matrix  # (n_c, dim n): U -> U·N at the contact nodes
    contact_facets: np.ndarray  # (f, 2) edges or (f, 4) faces of contact_mass, obstacle by obstacle
    contact_facet_cells: np.ndarray  # (f,) the cell of each contact facet
    contact_facet_blocks: np.ndarray  # (f, dim, dim) its λn n nᵀ + λt (I − n nᵀ)
    external_load: np.ndarray  # (dim n,) ∫_ΓP P·V
    clamped_dofs: np.ndarray
    free_dofs: np.ndarray
    U_before: np.ndarray  # (dim n,)
    beta_before: np.ndarray  # (n,)
    warnings: tuple[str, ...] = ()  # what the user should know about this setup

    @property
    def n_nodes(self) -> int:
        return self.mesh.n_nodes

    @property
    def dim(self) -> int:
        """2 (plane strain) or 3."""
        return self.mesh.dim

    @property
    def element(self) -> op.Element:
        """The cell element (:data:`~percussion.operators.QUAD4` or :data:`~percussion.operators.HEX8`)."""
        return self.rule.element

    @property
    def n_strain(self) -> int:
        """Length of the strain vector at a Gauss point: 3 in 2-D, 6 in 3-D."""
        return self.rule.element.n_strain

    @property
    def weights(self) -> np.ndarray:
        """Gauss weights ``w_g`` (Jacobian determinants), length ``n_points``."""
        return self.rule.weights

    @property
    def measure(self) -> float:
        """``|Ω|``: the body's area (2-D, per mm of depth) or volume (3-D), ``Σ_g w_g``."""
        return float(self.rule.weights.sum())

    @property
    def area(self) -> float:
        """:attr:`measure` (the area in 2-D; the volume in 3-D)."""
        return self.measure

    @property
    def volume(self) -> float:
        """:attr:`measure` (the volume in 3-D; the area, per mm of depth, in 2-D)."""
        return self.measure

    def strain_rate_at(self, U: np.ndarray) -> np.ndarray:
        """``e = E((U + U-)/2)`` at the Gauss points, shape ``(n_points, n_strain)``
        (``[Exx, Eyy, √2 Exy]`` in plane strain, ``[Exx, Eyy, Ezz, √2 Eyz, √2 Exz, √2 Exy]``
        in 3-D)."""
        return (self.strain_rate @ (0.5 * (U + self.U_before))).reshape(self.rule.n_points, -1)

    def velocity_scale(self) -> float:
        """A velocity scale for nondimensionalization: ``max |U-|`` (over the components),
        or the velocity the external percussion alone would give the whole body, or 1."""
        v = float(np.abs(self.U_before).max(initial=0.0))
        if v > 0:
            return v
        impulse = float(np.linalg.norm(self.external_load.reshape(-1, self.dim).sum(axis=0)))
        if impulse > 0:
            return impulse / (self.material.rho * self.measure)
        return 1.0


def _vector(values) -> str:
    """``[a, b]`` or ``[a, b, c]`` for messages."""
    return "[" + ", ".join(f"{float(x):g}" for x in np.atleast_1d(values)) + "]"


def _velocity_shown(scenario: Scenario, given: bool) -> str:
    """How the velocity before was given, for messages."""
    b = scenario.before
    if given:
        if b.from_result is not None and b.from_velocity:
            return f"the velocity before (U+ of before.from = {b.from_result!r})"
        return "the velocity before"
    shown = f"before.velocity = {_vector(b.velocity)}"
    omega = b.angular_velocity
    if np.ndim(omega) == 0:
        return shown + (f" with angular_velocity = {omega:g}" if omega else "")
    return shown + (f" with angular_velocity = {_vector(omega)}" if np.any(np.asarray(omega) != 0) else "")


_COMPONENTS = ("x", "y", "z")


def _clamp_components(scenario: Scenario, i: int, clamp, dim: int) -> np.ndarray:
    """The indices of the velocity components that ``clamped[i]`` holds (``"x"`` → 0, ...)."""
    named = _COMPONENTS[:dim]
    unknown = [c for c in clamp.components if c not in named]
    if unknown:
        raise ScenarioError(
            f"{scenario.source}: clamped[{i}].components = {list(clamp.components)}: {unknown[0]!r} is not a "
            f"velocity component of this {dim}-D body (use {', '.join(map(repr, named))})"
        )
    return np.array(sorted({named.index(c) for c in clamp.components}), dtype=np.int64)


def discretize(scenario: Scenario, mesh: QuadMesh | HexMesh | None = None, beta_before=None, U_before=None) -> DiscreteProblem:
    """Assemble every operator of ``scenario`` on ``mesh`` (built from the scenario if not
    given; a ``QuadMesh`` or a ``HexMesh``). ``beta_before`` (nodal, ``(n,)``) and
    ``U_before`` (nodal, ``(n, dim)``) replace the scenario's uniform damage and rigid
    velocity before the collision."""
    mesh = build_mesh(scenario) if mesh is None else mesh
    if mesh.unused_nodes.size:
        raise ScenarioError(
            f"{scenario.source}: the mesh has {mesh.unused_nodes.size} node(s) that no cell uses "
            f"(e.g. node {int(mesh.unused_nodes[0])}); remove them"
        )
    validate_against_mesh(scenario, mesh)
    warnings = []
    if mesh.n_pieces > 1:
        warnings.append(f"the mesh has {mesh.n_pieces} disconnected pieces")
    n, dim = mesh.n_nodes, mesh.dim
    rule = op.gauss_rule(mesh)
    nodes = mesh.nodes
    facets, facet_cells = op.boundary_facets(mesh)

    def within(node_set: np.ndarray) -> np.ndarray:
        """The boundary facets all of whose nodes are in ``node_set``."""
        inside = np.zeros(n, dtype=bool)
        inside[node_set] = True
        return inside[facets].all(axis=1)

    def facets_within(node_set: np.ndarray) -> np.ndarray:
        return facets[within(node_set)]

    contact_mass = sp.csr_matrix((dim * n, dim * n))
    c_nodes, c_normals, c_owner = [], [], []
    c_facets = [np.zeros((0, facets.shape[1]), dtype=np.int64)]
    c_facet_cells, c_blocks = [np.zeros(0, dtype=np.int64)], [np.zeros((0, dim, dim))]
    for i, obstacle in enumerate(scenario.obstacles):
        touching = contact_nodes(mesh, obstacle)
        if len(facets_within(touching)) == 0:
            surface = "element edge" if dim == 2 else "element face"
            warnings.append(
                f"obstacles[{i}] touches {touching.size} node(s) but no {surface}: its contact term "
                f"(lambda_s, lambda_n, lambda_t) acts on no contact surface (refine the mesh or widen the obstacle)"
            )
        c_nodes.append(touching)
        c_owner.append(np.full(touching.size, i))
        c_normals.append(np.broadcast_to(-np.asarray(obstacle.normal, float), (touching.size, dim)))
        # the facet mass ∫ N_a N_b times λn n nᵀ + λt (I − n nᵀ) per node block (λn = λt = λs:
        # the isotropic λs ∫ U·V)
        normal = np.asarray(obstacle.normal, dtype=float)
        normal = normal / np.linalg.norm(normal)
        nn = np.outer(normal, normal)
        block = obstacle.normal_constant * nn + obstacle.tangential_constant * (np.eye(dim) - nn)
        contact_mass = contact_mass + sp.kron(op.facet_mass(nodes, facets_within(touching), n), block, format="csr")
        mine = within(touching)
        c_facets.append(facets[mine])
        c_facet_cells.append(facet_cells[mine])
        c_blocks.append(np.broadcast_to(block, (int(mine.sum()), dim, dim)))
    c_nodes = np.concatenate(c_nodes) if c_nodes else np.zeros(0, dtype=np.int64)
    c_normals = np.concatenate(c_normals) if c_normals else np.zeros((0, dim))
    c_owner = np.concatenate(c_owner) if c_owner else np.zeros(0, dtype=np.int64)
    rows = np.repeat(np.arange(c_nodes.size), dim)
    cols = (dim * c_nodes[:, None] + np.arange(dim)[None, :]).ravel()
    contact_operator = sp.csr_matrix((c_normals.ravel(), (rows, cols)), shape=(c_nodes.size, dim * n))

    load = np.zeros(dim * n)
    for percussion in scenario.percussions:
        struck = facets_within(nodes_on(mesh, percussion))
        load += op.facet_load(nodes, struck, percussion.impulse, n)

    clamped = np.zeros(dim * n, dtype=bool)
    for i, clamp in enumerate(scenario.clamped):
        held = facets_within(nodes_on(mesh, clamp))
        components = np.arange(dim) if clamp.components is None else _clamp_components(scenario, i, clamp, dim)
        clamped[(dim * np.unique(held)[:, None] + components[None, :]).ravel()] = True

    if beta_before is None:
        beta_before = np.full(n, float(scenario.before.damage))
    beta_before = np.asarray(beta_before, dtype=float)
    if beta_before.shape != (n,) or not np.all((beta_before >= 0) & (beta_before <= 1)):
        raise ScenarioError("the damage before the collision must be a nodal field with values in [0, 1]")

    U_before_given = U_before is not None
    if U_before is None:
        U_before = velocity_before(scenario, mesh)
    U_before = np.asarray(U_before, dtype=float)
    if U_before.shape != (n, dim) or not np.all(np.isfinite(U_before)):
        raise ScenarioError(f"the velocity before the collision must be a finite nodal field of shape ({n}, {dim})")
    warnings += check_collision(scenario, c_nodes, c_normals, c_owner, U_before)
    speed = float(np.linalg.norm(U_before, axis=1).max(initial=0.0))
    slow = speed_warning(scenario.material, mesh.h, speed, _velocity_shown(scenario, given=U_before_given))
    if slow is not None:
        warnings.append(slow)
    U_before = U_before.ravel()
    return DiscreteProblem(
        mesh=mesh,
        material=scenario.material,
        rule=rule,
        mass=op.vector_mass(rule),
        strain_rate=op.strain_rate(rule),
        mean_divergence=op.mean_divergence(rule),
        interpolation=rule.interpolation(),
        damage_mass=op.scalar_mass(rule),
        damage_stiffness=op.stiffness(rule),
        contact_mass=contact_mass.tocsr(),
        contact_nodes=c_nodes,
        contact_normals=c_normals,
        contact_operator=contact_operator,
        contact_facets=np.concatenate(c_facets),
        contact_facet_cells=np.concatenate(c_facet_cells),
        contact_facet_blocks=np.concatenate(c_blocks),
        external_load=load,
        clamped_dofs=np.nonzero(clamped)[0],
        free_dofs=np.nonzero(~clamped)[0],
        U_before=U_before,
        beta_before=beta_before,
        warnings=tuple(warnings),
    )
