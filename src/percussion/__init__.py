"""percussion — the instant of a collision: velocity and damage after impact.

Freddi and Frémond's predictive theory of collisions and fractures, discretized with
Q1–P0 quadrilateral finite elements. Data flow, one module or package per stage:

scenario -> mesh -> operators/discrete -> functional -> solver -> result -> post -> output -> cli
"""

from .api import load, run, solve
from .result import Result
from .scenario import Scenario, ScenarioError

__version__ = "0.1.0"

from .studies import sweep  # noqa: E402  (studies sit on top of everything, __version__ included)
from .studies.reproduction import reproduce  # noqa: E402

__all__ = ["load", "solve", "run", "sweep", "reproduce", "Result", "Scenario", "ScenarioError", "__version__"]
