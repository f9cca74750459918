"""3-D problems for the tests: a 2-D scenario extruded into a prism, and its discrete problem.

:func:`prism_scenario` turns the scenario of a 2-D body into that of its prism of depth
``depth`` (:func:`percussion.mesh.prism.prism`): each segment of an obstacle, clamp or
percussion becomes the rectangle it sweeps (a planar polygon), normals and impulses get
``z = 0``, the velocity before ``v_z = 0`` and the angular velocity ``ω e_z``; so that a
plane-strain field of the 2-D problem is a field of the 3-D one.
"""

from dataclasses import replace

from conftest import make
from percussion.discrete import discretize
from percussion.scenario.model import Before, Clamp, Geometry, Obstacle, Percussion


def swept(segment, depth):
    """The rectangle ``segment × [0, depth]`` as a polygon (its vertices in order)."""
    (ax, ay), (bx, by) = segment
    return ((ax, ay, 0.0), (bx, by, 0.0), (bx, by, depth), (ax, ay, depth))


def prism_scenario(data, depth: float, **changes):
    """The scenario of the prism of depth ``depth`` of the 2-D body of ``data`` (a 2-D
    scenario, or a scenario dict with ``make``'s ``changes``)."""
    sc = make(data, **changes) if isinstance(data, dict) else data
    obstacles = tuple(
        Obstacle(None, (*o.normal, 0.0), o.lambda_s, o.gap, o.lambda_n, o.lambda_t, swept(o.segment, depth))
        for o in sc.obstacles
    )
    clamped = tuple(Clamp(polygon=swept(c.segment, depth), components=c.components) for c in sc.clamped)
    percussions = tuple(Percussion(impulse=(*p.impulse, 0.0), polygon=swept(p.segment, depth)) for p in sc.percussions)
    b = sc.before
    before = Before((*b.velocity, 0.0), (0.0, 0.0, float(b.angular_velocity)), b.damage)
    return replace(sc, geometry=Geometry(kind="box", size=(1.0, 1.0, depth)), obstacles=obstacles, clamped=clamped,
                   percussions=percussions, before=before)


def discretize3d(scenario, mesh, **kwargs):
    """:func:`discretize` of a 3-D scenario on the given mesh (a prism)."""
    return discretize(scenario, mesh=mesh, **kwargs)
