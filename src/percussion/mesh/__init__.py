"""Meshes (stage 2 of the data flow: scenario -> **mesh** -> operators).

One module per job: :mod:`.quad` (the checked quadrilateral mesh :class:`QuadMesh`,
structured rectangles, 2-D mesh files), :mod:`.hex` (the checked hexahedral mesh
:class:`HexMesh`, structured boxes), :mod:`.files` (a mesh file, 2-D or 3-D by its
cells), :mod:`.triangles` (the triangles of a mesh file split into quadrilaterals),
:mod:`.gmsh` (the annulus meshed with gmsh, flat or thick), :mod:`.prism` (a
quadrilateral mesh extruded into layers of hexahedra),
:mod:`.build` (a scenario's mesh and its rigid velocity before at the nodes) and
:mod:`.boundary` (the boundary nodes that the scenario's obstacles, clamps and
percussions touch, and the check that they touch the body at all).
"""

from .boundary import check_dimension, contact_nodes, nodes_on, nodes_on_polygon, nodes_on_segment, validate_against_mesh
from .build import build_mesh, coarser, velocity_before
from .files import read
from .gmsh import annulus, annulus_divisions, thick_annulus
from .hex import HexMesh, box
from .prism import prism
from .quad import MeshError, QuadMesh, from_arrays, rectangle

__all__ = [
    "MeshError",
    "QuadMesh",
    "HexMesh",
    "box",
    "prism",
    "rectangle",
    "from_arrays",
    "read",
    "annulus",
    "annulus_divisions",
    "thick_annulus",
    "build_mesh",
    "coarser",
    "velocity_before",
    "nodes_on_segment",
    "nodes_on_polygon",
    "nodes_on",
    "contact_nodes",
    "check_dimension",
    "validate_against_mesh",
]
