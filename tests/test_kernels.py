"""The fused Numba kernels of the interior point against its numpy reference.

Each kernel of :class:`percussion.solver.kernels.NumbaKernels` (cones of size 4) and of
:class:`percussion.solver.kernels_general.NumbaKernelsGeneral` (any size: 4, and 7 as in
3-D) is compared with the same method of :class:`percussion.solver.kernel_sets.NumpyKernels`
on random data (cone points strictly inside, random directions, random Newton right-hand
sides) to 1e-12 relative, the cell blocks on a 2-D problem and on a random one of the
3-D shapes (8 points and 24 dofs per cell, 3×3 node blocks); a whole velocity step solved with each kernel set reaches the same objective to
1e-9 relative; the ``kernels`` setting is read, checked and falls back to numpy with a
warning where numba cannot be imported; a function whose cache has nowhere to go is
compiled without one; a division by zero gives ``inf``/``nan`` as in numpy; the
preloading done before the starts' workers are forked compiles what the solver calls.

Mutations checked (each made in ``kernels.py``, or in ``kernel_sets.py`` where its class is
named; the test seen failing; the code restored):
``point_terms`` computing its own ``φ'' = q(q−1) b (p·t)`` instead of calling
``_costs`` → ``test_point_terms_match_numpy[1.01]`` and ``[2.0]`` (``φ`` itself:
``test_point_costs.py``); ``point_terms`` dropping the
``t > rigid`` test → ``test_point_terms_match_numpy``, all three; ``nt_scaling`` with
``γ = √(1 + s̄ᵀz̄)`` (no ½) → ``test_scaling_and_newton_pieces_match_numpy``;
``_apply_w_inv`` with ``p = +w̄1ᵀv1`` → same test; ``recover`` with ``Δz = u + W⁻²Δs`` →
same test; ``complementarity_rhs`` without ``+ σμ`` → same test; ``_cone_step`` without
the ``b < 0`` alternative → ``test_step_lengths_and_cone_checks_match_numpy``;
``max_step`` skipping the ``y`` bounds → same test; ``inside_after`` checking ``s`` only →
same test; ``gap_after`` without the slack part → same test; ``restore_stationarity``
without the margin test → ``test_restore_stationarity_matches_numpy``; ``assemble`` with
``B_ri`` for ``B_rj`` → ``test_cell_blocks_match_numpy``; ``assemble``
skipping the node blocks → same test; ``_ReducedSystem.pos_pair`` keeping the clamped
entries → same test (the SLAB case has clamps); ``kernel_set`` ignoring the setting
(always numba) → ``test_a_velocity_step_reaches_the_same_objective_with_both_kernel_sets``
(``kernels.name`` check); ``_jit`` without the ``RuntimeError`` fallback →
``test_a_kernel_without_a_cache_directory_is_compiled_without_one``; ``_jit`` with
``error_model="python"`` → ``test_kernels_follow_numpy_on_a_division_by_zero``;
in :mod:`percussion.solver.kernels_general`: ``max_step_general`` skipping the ``z``
cones, or ``_cone_step`` the last component → ``test_step_lengths_and_cone_checks_match_numpy[7-general]``;
``restore_stationarity_general`` without the margin test → ``test_restore_stationarity_matches_numpy[7-general]``;
``_dot1`` skipping the last component → ``test_point_terms_match_numpy[7-general-1.01]``;
``recover_general`` with ``Δz = u + W⁻²Δs``, ``cone_residuals_general`` with ``+ Δz0`` →
``test_scaling_and_newton_pieces_match_numpy[7-general]``; ``assemble_general`` skipping the
node blocks → ``test_cell_blocks_match_numpy[hex-…]``; ``NumpyKernels.matrix_values``
taking every chunk's weights from the first cells → ``[hex-chunked-…]``;
``warm_up`` passing read-only ``a``, ``b`` (``np.broadcast_to``), and
``ConeQPSolver.solve`` passing them read-only (its ``np.array`` copies undone) →
``test_preloading_compiles_what_the_solver_calls``.
"""

import warnings

import numpy as np
import pytest

from conftest import SMALL_BAR, drawn_damage_and_tangent, make
from test_cones3d import box_velocity_step, random_cone_qp
from percussion.discrete import discretize
from percussion.scenario import InteriorPointSettings, ScenarioError
from percussion.solver import kernel_sets
from percussion.solver.interior_point import ConeQPSolver
from percussion.solver.kernel_sets import NumpyKernels
from percussion.solver.velocity import VelocityStep

kernels = pytest.importorskip("percussion.solver.kernels")
NumbaKernels = kernels.NumbaKernels
from percussion.solver.kernels_general import NumbaKernelsGeneral  # noqa: E402  (after the numba check)

# (cone size, Numba kernel set) pairs compared with numpy: the unrolled 2-D kernels, the
# general ones on the same size, and the general ones on the 3-D cones
KERNEL_SETS = {"4": (4, NumbaKernels), "4-general": (4, NumbaKernelsGeneral), "7-general": (7, NumbaKernelsGeneral)}

NG = 400
RTOL = 1e-12


def interior(rng, n, depth=(0.01, 2.0), k=4):
    """``n`` random points strictly inside the second-order cone of size ``k``, as (k, n),
    with scales spread over six decades."""
    v = rng.normal(size=(k - 1, n)) * 10.0 ** rng.uniform(-3, 3, size=n)
    t = np.linalg.norm(v, axis=0) * (1.0 + rng.uniform(*depth, size=n))
    return np.vstack([t, v])


def close(got, want, rtol=RTOL):
    """Equal to ``rtol`` relative to the largest entry of each array (or the number)."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape
    scale = max(float(np.abs(want).max(initial=0.0)), 1e-300)
    assert np.abs(got - want).max(initial=0.0) <= rtol * scale, float(np.abs(got - want).max() / scale)


@pytest.fixture(params=list(KERNEL_SETS))
def data(request):
    """Random cone data of one size and the Numba kernel set for it:
    ``(rng, s, z, a, b, numba)``."""
    k, numba = KERNEL_SETS[request.param]
    rng = np.random.default_rng(7)
    s, z = interior(rng, NG, k=k), interior(rng, NG, k=k)
    a, b = rng.uniform(0.0, 2.0, NG), rng.uniform(0.1, 2.0, NG)
    return rng, s, z, a, b, numba


@pytest.mark.parametrize("q", [1.01, 2.0, 1.0])
def test_point_terms_match_numpy(data, q):
    rng, s, z, a, b, NumbaKernels = data
    s[0, :20] = 1e-13  # rigid points, below settings.rigid (and outside the cone: not checked here),
    z[1:, :20] *= 1e6  # where ||z1|| > φ'(t) by far: their residual must not count
    ref = NumpyKernels.point_terms(s, z, a, b, q, 1e-11)
    got = NumbaKernels.point_terms(s, z, a, b, q, 1e-11)
    for g, r in zip(got, ref):
        close(g, np.broadcast_to(r, np.shape(g)) if np.ndim(r) == 0 and np.ndim(g) else r)


def test_scaling_and_newton_pieces_match_numpy(data):
    rng, s, z, a, b, NumbaKernels = data
    d2 = rng.uniform(0.0, 1e3, NG)
    ref, got = NumpyKernels.scaling(s, z, d2), NumbaKernels.scaling(s, z, d2)
    nt, lam, kappa, _, c_rank, _ = ref
    for g, r in zip(got, (nt.w, nt.eta, lam, kappa, c_rank)):
        close(g, r)
    k = s.shape[0]
    R2, R3, de = rng.normal(size=NG), rng.normal(size=(k, NG)), rng.normal(size=(k - 1, NG))
    u_ref, we_ref = NumpyKernels.reduce_rhs(ref, R2, R3)
    u, we = NumbaKernels.reduce_rhs(got, R2, R3)
    close(u, u_ref), close(we, we_ref)
    ds_ref, dz_ref = NumpyKernels.recover(ref, R2, u_ref, de)
    ds, dz = NumbaKernels.recover(got, R2, u, de)
    close(ds, ds_ref), close(dz, dz_ref)
    for g, r in zip(NumbaKernels.cone_residuals(got, d2, R2, R3, ds, dz), NumpyKernels.cone_residuals(ref, d2, R2, R3, ds, dz)):
        close(g, r)
    close(NumbaKernels.complementarity_rhs(got), NumpyKernels.complementarity_rhs(ref))
    close(NumbaKernels.complementarity_rhs(got, ds, dz, 0.37), NumpyKernels.complementarity_rhs(ref, ds, dz, 0.37))


def test_step_lengths_and_cone_checks_match_numpy(data):
    rng, s, z, a, b, NumbaKernels = data
    k = s.shape[0]
    ds, dz = rng.normal(size=(k, NG)) * np.abs(s).max(axis=0), rng.normal(size=(k, NG)) * np.abs(z).max(axis=0)
    ds[:, :5] = 0.0  # no direction at some points
    dz[:, 5:10] = z[:, 5:10]  # rays that stay inside
    # into the negative cone (a > 0, b < 0), decisive: short steps
    ds[:, 10:15] = -100.0 * (s[:, 10:15] + interior(rng, 5, k=k) * np.abs(s[:, 10:15]).max(axis=0))
    dz[:, 15:20] = -300.0 * (z[:, 15:20] + interior(rng, 5, k=k) * np.abs(z[:, 15:20]).max(axis=0))
    sl, y = rng.uniform(0.1, 1.0, 50), rng.uniform(0.1, 1.0, 50)
    dsl, dy = rng.normal(size=50), rng.normal(size=50)
    args = (s, ds, z, dz, sl, dsl, y, dy)
    alpha = NumpyKernels.max_step(*args)
    assert 0 < alpha < np.inf
    close(NumbaKernels.max_step(*args), alpha)
    # each bound decides in turn
    for k in range(4):
        cut = list(args)
        cut[2 * k + 1] = args[2 * k + 1] * 1e6
        close(NumbaKernels.max_step(*cut), NumpyKernels.max_step(*cut))
    assert NumbaKernels.max_step(s, s, z, z, sl, sl, y, y) == NumpyKernels.max_step(s, s, z, z, sl, sl, y, y) == np.inf
    for step in (0.5 * alpha, 0.999 * alpha, 1.0, 2.0 * alpha, 10.0):
        close(NumbaKernels.gap_after(*args, step), NumpyKernels.gap_after(*args, step))
    for step in (0.5 * alpha, 0.999 * alpha, 1.01 * alpha, 1e3 * alpha):
        inside = NumpyKernels.inside_after(s, ds, z, dz, step)
        assert NumbaKernels.inside_after(s, ds, z, dz, step) == inside
    # z alone leaves its cone: both checks look at both variables
    dz_out = np.zeros_like(dz)
    dz_out[1, 3] = 10 * z[0, 3]
    assert not NumbaKernels.inside_after(s, np.zeros_like(ds), z, dz_out, 1.0)
    assert NumbaKernels.inside_after(s, np.zeros_like(ds), z, dz_out, 0.01)


def test_restore_stationarity_matches_numpy(data):
    rng, s, z, a, b, NumbaKernels = data
    z[0, :30] = np.linalg.norm(z[1:, :30], axis=0) * (1 + 1e-12)  # at the boundary, φ' small: left alone
    a[:30], b[:30] = 0.0, 1e-300
    ref, got = z.copy(), z.copy()
    NumpyKernels.restore_stationarity(s, ref, a, b, 1.01, 1e-8)
    NumbaKernels.restore_stationarity(s, got, a, b, 1.01, 1e-8)
    close(got, ref)
    assert np.any(got[0] != z[0]) and np.all(got[0, :30] == z[0, :30]) and np.all(ref[0, :30] == z[0, :30])


SLAB = make(
    SMALL_BAR,
    mesh={"nx": 12, "ny": 3},
    clamped=[{"segment": [[0.0, 0.0], [0.0, 200.0]]}],
)


@pytest.mark.parametrize(
    "case, numba",
    [("bar", NumbaKernels), ("slab", NumbaKernels), ("bar", NumbaKernelsGeneral), ("slab", NumbaKernelsGeneral),
     ("hex", NumbaKernelsGeneral), ("hex-chunked", NumbaKernelsGeneral), ("hex-mesh", NumbaKernelsGeneral)],
)
def test_cell_blocks_match_numpy(case, numba, monkeypatch):
    """The values of the reduced matrix (cell blocks, node blocks, clamped rows), both ways:
    on 2-D problems (8×8 cell blocks, 2×2 node blocks), on a random one of the 3-D
    shapes (24×24, 3×3, every entry of ``E_g`` nonzero; numpy forms those blocks by
    chunks of cells: 3 and 1 here) and on the velocity step of a hexahedral box (``E_g``
    with the zeros of a strain rate, which the general kernel skips)."""
    if case == "hex-mesh":
        qp = box_velocity_step()[1].qp
    elif case.startswith("hex"):
        if case == "hex-chunked":
            monkeypatch.setattr(kernel_sets, "_CHUNK", 3)
        qp = random_cone_qp(6)[0]
    else:
        qp = VelocityStep(discretize(SLAB if case == "slab" else make(SMALL_BAR, mesh={"nx": 12, "ny": 3})), 1.01).qp
    solver = ConeQPSolver(qp, InteriorPointSettings(kernels="numpy"))
    rng = np.random.default_rng(11)
    ng, nl = solver.ng, solver.qp.h.size
    s, z = interior(rng, ng, k=solver.cone), interior(rng, ng, k=solver.cone)
    d2 = rng.uniform(0.0, 10.0, ng)
    D = rng.uniform(0.0, 1e3, nl)
    ref = NumpyKernels(solver).matrix_values(NumpyKernels.scaling(s, z, d2), D)
    got = numba(solver).matrix_values(numba.scaling(s, z, d2), D)
    close(got, ref)
    assert np.count_nonzero(ref) > solver.system.n  # the blocks are there
    if case != "slab":  # contact nodes: their blocks are there
        assert solver.system.pos_node.size and np.all(ref[solver.system.pos_node[solver.system.pos_node >= 0]] != 0)


def test_strain_columns_of_a_hexahedron():
    """The dofs each 3-D strain-rate component reads on a hexahedral mesh (dof
    ``3 node + component``): ``Exx`` the 8 ``x`` dofs, ``Eyy`` the ``y``, ``Ezz`` the
    ``z``, ``√2 Eyz`` the ``y`` and ``z`` ones, ``√2 Exz`` ``x`` and ``z``, ``√2 Exy``
    ``x`` and ``y``; a random block reads every dof."""
    from percussion.solver.kernels_general import strain_columns

    count, cols = strain_columns(box_velocity_step()[1].qp.E_local)
    x, y, z = np.arange(0, 24, 3), np.arange(1, 24, 3), np.arange(2, 24, 3)
    expected = [x, y, z, np.sort(np.r_[y, z]), np.sort(np.r_[x, z]), np.sort(np.r_[x, y])]
    assert count.tolist() == [8, 8, 8, 16, 16, 16]
    for k, e in enumerate(expected):
        assert cols[k, :count[k]].tolist() == e.tolist()
    count, _ = strain_columns(random_cone_qp(6)[0].E_local)
    assert count.tolist() == [24] * 6
    E = np.zeros((2, 1, 2, 4))  # a column read in one cell only is read
    E[0, 0, 0, 1] = E[1, 0, 0, 3] = E[1, 0, 1, 0] = 1.0
    count, cols = strain_columns(E)
    assert count.tolist() == [2, 1] and cols[0, :2].tolist() == [1, 3] and cols[1, 0] == 0


@pytest.mark.parametrize(
    "scenario, q, floor",
    [(make(SMALL_BAR), 1.01, 1e-2), (make(SMALL_BAR), 1.01, 1e-10), (make(SMALL_BAR), 2.0, 1e-4), (SLAB, 1.01, 1e-6)],
)
def test_a_velocity_step_reaches_the_same_objective_with_both_kernel_sets(scenario, q, floor):
    """The same velocity step (damage and tangent drawn as in
    ``test_velocity_step_matches_clarabel``) solved to 1e-9 with each kernel set."""
    p = discretize(scenario)
    step = VelocityStep(p, q)
    beta, tangent = drawn_damage_and_tangent(p, floor)
    a, b = step.point_costs(beta, tangent)
    out = {}
    for name in ("numpy", "numba"):
        solver = ConeQPSolver(step.qp, InteriorPointSettings(kernels=name))
        assert solver.kernels.name == name
        out[name] = solver.solve(a, b, p.U_before / step.V)
    ref, got = out["numpy"], out["numba"]
    assert got.status is ref.status
    assert got.objective == pytest.approx(ref.objective, rel=1e-9)
    assert max(got.primal_residual, got.dual_residual, got.gap) <= 1e-6
    np.testing.assert_allclose(got.x, ref.x, atol=1e-5)


def test_the_general_kernels_take_the_unrolled_kernels_path_on_2d_cones():
    """A 2-D velocity step (cones of size 4) solved with the kernels for any cone size in
    place of the unrolled ones: the same iterations and the same point to rounding
    (:func:`kernel_set` gives the unrolled ones for size 4, the general ones otherwise)."""
    p = discretize(make(SMALL_BAR))
    step = VelocityStep(p, 1.01)
    beta, tangent = drawn_damage_and_tangent(p, 1e-6)
    a, b = step.point_costs(beta, tangent)
    solver = ConeQPSolver(step.qp, InteriorPointSettings(kernels="numba"))
    assert type(solver.kernels) is NumbaKernels
    ref = solver.solve(a, b, p.U_before / step.V)
    solver.kernels = NumbaKernelsGeneral(solver)
    got = solver.solve(a, b, p.U_before / step.V)
    assert got.iterations == ref.iterations and got.status is ref.status
    assert got.objective == pytest.approx(ref.objective, rel=1e-12)
    np.testing.assert_allclose(got.x, ref.x, atol=1e-9 * np.abs(ref.x).max())
    assert type(ConeQPSolver(random_cone_qp(0)[0]).kernels) is NumbaKernelsGeneral


def test_the_kernels_setting_is_read_and_checked():
    s = make(SMALL_BAR, solver={"interior_point": {"kernels": "numpy"}})
    assert s.solver.interior_point.kernels == "numpy"
    assert InteriorPointSettings().kernels == "numba"
    with pytest.raises(ScenarioError, match=r'solver\.interior_point\.kernels = "cuda" is not a known kernel set.*numpy'):
        make(SMALL_BAR, solver={"interior_point": {"kernels": "cuda"}})
    with pytest.raises(ValueError, match=r"InteriorPointSettings\.kernels: 'cuda' is not a known kernel set; known: numba, numpy"):
        InteriorPointSettings(kernels="cuda")


def test_without_numba_the_numpy_kernels_run_with_a_warning(monkeypatch):
    p = discretize(make(SMALL_BAR, mesh={"nx": 8, "ny": 2}))
    qp = VelocityStep(p, 1.01).qp
    monkeypatch.setitem(__import__("sys").modules, "percussion.solver.kernels", None)  # import fails
    monkeypatch.setattr(kernel_sets, "_FALLBACK_WARNED", False)
    with pytest.warns(RuntimeWarning, match="numba kernels unavailable"):
        solver = ConeQPSolver(qp)
    assert solver.kernels.name == "numpy"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per process
        assert ConeQPSolver(qp).kernels.name == "numpy"


def test_a_kernel_without_a_cache_directory_is_compiled_without_one(monkeypatch):
    """Where numba finds no writable cache directory (a read-only install, no
    NUMBA_CACHE_DIR, no writable home) it refuses ``cache=True`` at decoration: the kernel
    is compiled in the process instead."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # renamed in numba 0.61
    monkeypatch.setattr(impl, "_locator_classes", [])

    def twice(x):
        return 2.0 * x

    f = kernels._jit(twice)
    assert f(1.5) == 3.0
    assert isinstance(f._cache, caching.NullCache)


_PRELOAD = """
import numpy as np
from percussion.discrete import discretize
from percussion.scenario import InteriorPointSettings
from percussion.solver import kernels
from percussion.solver.interior_point import ConeQPSolver
from percussion.solver.kernel_sets import preload_kernels
from percussion.solver.velocity import VelocityStep
from conftest import SMALL_BAR, make

names = [n for n in kernels.__all__ if n not in ("NumbaKernels", "warm_up")]
preload_kernels(InteriorPointSettings())
before = {n: len(getattr(kernels, n).signatures) for n in names}
p = discretize(make(SMALL_BAR, mesh={"nx": 8, "ny": 2}))
step = VelocityStep(p, 1.01)
ConeQPSolver(step.qp).solve(*step.point_costs(p.beta_before, np.full(p.rule.n_points, 1e3)), p.U_before / step.V)
after = {n: len(getattr(kernels, n).signatures) for n in names}
print(before == after and min(before.values()) == 1, before, after)
"""


_PRELOAD_GENERAL = """
import numpy as np
from percussion.scenario import InteriorPointSettings
from percussion.solver import kernels_general
from percussion.solver.interior_point import ConeQPSolver
from percussion.solver.kernel_sets import preload_kernels
from test_cones3d import random_cone_qp

names = [n for n in kernels_general.__all__ if n not in ("NumbaKernelsGeneral", "strain_columns", "warm_up_general")]
preload_kernels(InteriorPointSettings(), 7)
before = {n: len(getattr(kernels_general, n).signatures) for n in names}
qp, a, b = random_cone_qp(0)
ConeQPSolver(qp).solve(a, b, np.zeros(qp.P.shape[0]))
after = {n: len(getattr(kernels_general, n).signatures) for n in names}
print(before == after and min(before.values()) == 1, before, after)
"""


@pytest.mark.slow
@pytest.mark.parametrize("script", [_PRELOAD, _PRELOAD_GENERAL], ids=["cones of 4", "cones of 7"])
def test_preloading_compiles_what_the_solver_calls(script):
    """``preload_kernels`` (called before the starts' workers are forked) compiles every
    kernel for the very argument types the solver passes: a solve afterwards compiles
    nothing more (in a fresh process, so that no other test's compilations count); for
    the 2-D cones the unrolled kernels, for the 3-D ones the general kernels."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    tests = str(Path(__file__).parent)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([tests, os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True).stdout
    assert out.startswith("True"), out


def test_kernels_follow_numpy_on_a_division_by_zero(data):
    """A point on its cone's boundary to rounding (``det λ = 0``) gives ``inf``/``nan`` as
    in numpy, which the iteration detects, not a ``ZeroDivisionError``."""
    rng, s, z, a, b, NumbaKernels = data
    sc = NumbaKernels.scaling(s, z, np.zeros(NG))
    lam = sc[2]
    lam[1:, 0] = 0.0
    lam[0, 0] = 0.0
    out = NumbaKernels.complementarity_rhs(sc)
    assert not np.all(np.isfinite(out[:, 0])) and np.all(np.isfinite(out[:, 1:]))
