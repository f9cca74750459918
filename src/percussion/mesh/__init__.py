"""Meshes (stage 2 of the data flow: scenario -> **mesh** -> operators).

One module per job: :mod:`.quad` (the checked quadrilateral mesh :class:`QuadMesh`,
structured rectangles, mesh files), :mod:`.triangles` (the triangles of a mesh file split
into quadrilaterals), :mod:`.gmsh` (the annulus meshed with gmsh),
:mod:`.build` (a scenario's mesh and its rigid velocity before at the nodes) and
:mod:`.boundary` (the boundary nodes that the scenario's obstacles, clamps and
percussions touch, and the check that they touch the body at all).
"""

from .boundary import contact_nodes, nodes_on_segment, validate_against_mesh
from .build import build_mesh, coarser, velocity_before
from .gmsh import annulus, annulus_divisions
from .hex import HexMesh, box
from .quad import MeshError, QuadMesh, from_arrays, read, rectangle

__all__ = [
    "MeshError",
    "QuadMesh",
    "HexMesh",
    "box",
    "rectangle",
    "from_arrays",
    "read",
    "annulus",
    "annulus_divisions",
    "build_mesh",
    "coarser",
    "velocity_before",
    "nodes_on_segment",
    "contact_nodes",
    "validate_against_mesh",
]
