"""Shared scenarios for the solver tests (small meshes: CI on 2 cores)."""

import contextlib
import copy

import numpy as np
import pytest

from percussion.functional import strain_rate_norm
from percussion.post.energy import energy_balance
from percussion.scenario import from_dict

BLOCK = {
    "name": "block",
    "geometry": {"kind": "rectangle", "length": 100.0, "height": 50.0},
    "mesh": {"nx": 6, "ny": 3},
    "material": {"rho": 1e-3, "mu": 1e4, "lambda": 0.0, "r": 0.5, "q": 1.0, "c": 1000.0, "k": 0.1, "w": 1e12},
    "obstacles": [{"segment": [[0.0, 0.0], [100.0, 0.0]], "normal": [0.0, 1.0], "lambda_s": 1.0}],
    "before": {"velocity": [0.0, -1000.0]},
    "solver": {"q_path": [1.0], "tolerance": 1e-7, "max_iterations": 30},
}

SMALL_BAR = {
    "name": "small-bar",
    "geometry": {"kind": "rectangle", "length": 4000.0, "height": 200.0},
    "mesh": {"nx": 40, "ny": 4},
    "material": {"rho": 3e-5, "mu": 500.0, "lambda": 100.0, "r": 0.5, "q": 1.01, "c": 1000.0, "k": 0.1, "w": 2000.0},
    "obstacles": [
        {"segment": [[x0, 0.0], [x1, 0.0]], "normal": [0.0, 1.0], "lambda_s": 100.0}
        for x0, x1 in [(0.0, 160.0), (1920.0, 2080.0), (3840.0, 4000.0)]
    ],
    "before": {"velocity": [0.0, -12500.0]},
    "solver": {"q_path": [2.0, 1.2, 1.01], "tolerance": 1e-6, "max_iterations": 40},
}


# The falling bar's material (SPEC §4, printed values) as a TOML table, for tests that
# write scenario files.
BAR_MATERIAL_TOML = """\
[material]
rho = 3e-5
mu = 500.0
lambda = 100.0
r = 0.5
q = 1.01
c = 1000.0
k = 0.1
w = 2000.0
"""

# the three supports of the falling bar (SPEC §4) with h̄-wide faces, as TOML
BAR_OBSTACLES_TOML = """\
[[obstacles]]
segment = [[0.0, 0.0], [200.0, 0.0]]
normal = [0.0, 1.0]
lambda_s = 100.0

[[obstacles]]
segment = [[1800.0, 0.0], [2200.0, 0.0]]
normal = [0.0, 1.0]
lambda_s = 100.0

[[obstacles]]
segment = [[3800.0, 0.0], [4000.0, 0.0]]
normal = [0.0, 1.0]
lambda_s = 100.0
"""


# a 20 x 2 bar on the three supports at 1.5625 m/s (it rebounds whole), as a TOML file, for
# the tests that run the command line on a scenario file
TINY_BAR_TOML = f"""
name = "tiny-bar"
[geometry]
kind = "rectangle"
length = 4000.0
height = 200.0
[mesh]
nx = 20
ny = 2
{BAR_MATERIAL_TOML}{BAR_OBSTACLES_TOML}[before]
velocity = [0.0, -1562.5]
[solver]
q_path = [2.0, 1.01]
"""


def make(base: dict, **changes):
    """A scenario from ``base`` with ``section={key: value}`` changes."""
    data = copy.deepcopy(base)
    for section, values in changes.items():
        if isinstance(values, dict):
            data.setdefault(section, {}).update(values)
        else:
            data[section] = values
    return from_dict(data)


def drawn_damage_and_tangent(p, floor: float):
    """A damage field and a tangent for one velocity step of problem ``p``, the same in
    every test that compares two solvers of that step: 20 % of the nodes damaged by up
    to 0.6 (seed 3), the tangent ``max(||e(U-)||, floor V/h̄)``."""
    rng = np.random.default_rng(3)
    beta = np.clip(p.beta_before - rng.uniform(0, 0.6, p.n_nodes) * (rng.uniform(size=p.n_nodes) < 0.2), 0, 1)
    tangent = np.maximum(strain_rate_norm(p, p.U_before), floor * p.velocity_scale() / p.mesh.h)
    return beta, tangent


def check_invariants(result, tol=1e-6):
    """What every solution satisfies: no energy created (K+ ≤ K- + work of the external
    percussion, both dissipations ≥ 0), constraints met."""
    e = energy_balance(result)
    scale = e["kinetic_energy_before"] + abs(e["external_work"])
    assert e["kinetic_energy_after"] <= e["kinetic_energy_before"] + e["external_work"] + 1e-9 * scale
    # at rigid points Σ is a multiplier and e is interior-point noise: Σ:e there is noise too
    p = result.problem
    t = np.linalg.norm(p.strain_rate_at(result.U), axis=1)
    rigid = t <= 1e-6 * p.velocity_scale() / p.mesh.h
    noise = float(p.weights[rigid] @ (np.linalg.norm(result.stress[rigid], axis=1) * t[rigid]))
    assert e["dissipated_volume"] >= -1e-9 * scale - noise and e["dissipated_contact"] >= -1e-9 * scale
    for name, value in result.constraint_violation.items():
        assert value <= tol, f"{name} violated by {value}"
    assert np.all(np.isfinite(result.U)) and np.all(np.isfinite(result.beta))


@pytest.fixture
def small_bar():
    return make(SMALL_BAR)


# ------------------------------------------------------- solved once for the whole session
#
# The small cases that several test files solve, each solved once per session and shared.
# A shared result is read-only: its arrays are frozen (an in-place change raises), so one
# test cannot change what another one checks; a test that needs to change a result takes
# ``copy.deepcopy`` of it.


def frozen(result):
    """``result`` with the arrays it holds (``U``, ``beta``, the multipliers, each start's
    end point) made read-only."""
    def freeze(value):
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
        elif isinstance(value, (tuple, list)):
            for v in value:
                freeze(v)
        elif isinstance(value, dict):
            for v in value.values():
                freeze(v)

    for name in ("U", "beta", "stress", "pressure", "contact_reaction", "T_before", "start_states"):
        freeze(getattr(result, name))
    return result


@pytest.fixture(scope="session")
def small_bar_solved():
    """``solve(make(SMALL_BAR))``: the small bar with the default starts (it breaks)."""
    from percussion import solve

    return frozen(solve(make(SMALL_BAR)))


@pytest.fixture(scope="session")
def small_bar_direct_solved():
    """``solve(make(SMALL_BAR, solver={"starts": ["direct"]}))``: the small bar solved
    straight at q = 1.01 (a path that is symmetric up to rounding)."""
    from percussion import solve

    return frozen(solve(make(SMALL_BAR, solver={"starts": ["direct"]})))


@contextlib.contextmanager
def held_lock(path, holder: str = "pid 1 on elsewhere"):
    """``flock`` held on ``path`` (which names ``holder``) while the block runs, as
    another sweep or calibration into the same folder would hold it."""
    import fcntl

    with open(path, "a+") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held.write(holder + "\n")
        held.flush()
        yield
