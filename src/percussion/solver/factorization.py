"""Sparse factorizations of the interior point's reduced Newton matrix.

Every interior-point iteration (:mod:`.interior_point`) factors the reduced matrix

``K = P + Σ_c K_c + Σ_j K_j`` (SPD in exact arithmetic; the velocity unknowns' pattern),

whose sparsity pattern is fixed for a velocity step: the ordering and the symbolic
analysis are done once, each iteration refactors numerically and back-substitutes twice
(predictor and corrector). The matrix arrives as the values array of a fixed
upper-triangular CSC pattern. Two implementations, chosen by
``InteriorPointSettings.factorization`` (:data:`~percussion.scenario.settings.FACTORIZATIONS`;
the default, ``"auto"``, is PARDISO from ``pardiso_min_unknowns`` unknowns where MKL is
installed — a core dependency on x86-64 —, at any size in 3-D, and qdldl otherwise,
:func:`resolve`):

* :class:`QdldlFactorization` (``"qdldl"``): qdldl's simplicial LDLᵀ with an
  AMD ordering (Apache-2.0, a core dependency). No pivoting, so the numerically singular
  matrices of rigid zones at the end of a run (diagonal ratios 1e12–1e15) are factored
  with the tiny or negative pivots they have; the interior point's step control copes.
* :class:`PardisoFactorization` (``"pardiso"``): Intel MKL PARDISO's supernodal Cholesky
  (matrix type 2, METIS nested-dissection ordering, no iterative refinement, sequential
  MKL), through ``pypardiso`` (BSD-3, which brings MKL under the Intel Simplified
  Software License; x86-64 only, where it is a core dependency).
  About 2× qdldl's speed at 32,000 elements and 3× at 128,000
  (``docs/performance.md``). A matrix PARDISO rejects as not positive definite is
  factored by qdldl instead (:attr:`PardisoFactorization.fallbacks` counts them), so the
  method sees the same behaviour as with qdldl where Cholesky cannot go.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import os

import numpy as np
import qdldl
import scipy.sparse as sp

__all__ = [
    "FactorizationUnavailable",
    "PardisoFactorization",
    "QdldlFactorization",
    "check_factorization",
    "factorization",
    "pardiso_available",
    "resolve",
]


class FactorizationUnavailable(RuntimeError):
    """The factorization asked for cannot be loaded here (its package is not installed)."""


class QdldlFactorization:
    """qdldl's LDLᵀ of the matrix with upper-triangular CSC pattern ``(indices, indptr)``;
    the AMD ordering and the elimination tree are computed at the first
    :meth:`factorize` and reused by the next ones."""

    name = "qdldl"

    def __init__(self, indices: np.ndarray, indptr: np.ndarray, n: int) -> None:
        self.indices, self.indptr, self.n = indices, indptr, n
        self._solver: qdldl.Solver | None = None

    def factorize(self, data: np.ndarray) -> None:
        A = sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
        if self._solver is None:
            self._solver = qdldl.Solver(A, upper=True)
        else:
            self._solver.update(A, upper=True)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        return self._solver.solve(rhs)


# MKL PARDISO's parameters (1-based numbering of the MKL manual, iparm(1) … iparm(64))
_PARDISO_SPD = 2  # matrix type: real symmetric positive definite
_IPARM = {
    1: 1,  # the values below, not PARDISO's defaults
    2: 2,  # fill-in reducing ordering: METIS nested dissection
    8: 0,  # no iterative refinement (the interior point needs none: docs/solver.md)
    18: -1,  # report the number of nonzeros of the factor
    27: 0,  # no matrix checker
    35: 1,  # zero-based indices
}
_MKL_THREADING_SEQUENTIAL = 1


def _mkl_rt_path() -> str | None:
    """The ``mkl_rt`` library of the installed ``mkl`` wheel (pypardiso's dependency), read
    from the wheel's record of its files; ``None`` where there is no such wheel or file.
    pypardiso, left to itself, searches every folder under ``sys.prefix`` for it (about
    3 s of CPU time in a virtual environment with the test dependencies)."""
    try:
        dist = importlib.metadata.distribution("mkl")
    except importlib.metadata.PackageNotFoundError:
        return None
    found = [dist.locate_file(f) for f in dist.files or () if "mkl_rt" in f.name]
    found = sorted((p for p in found if os.path.isfile(p)), key=lambda p: len(str(p)))
    return str(found[0].resolve()) if found else None


def _load_mkl():
    """The ``mkl_rt`` library pypardiso loads, with MKL set to its sequential threading
    layer: one thread per start, as for BLAS (:func:`percussion.solver.solve`), and no
    OpenMP runtime in processes that fork. pypardiso is told where the library is
    (:func:`_mkl_rt_path`, through its ``PYPARDISO_MKL_RT``, for the time of the import
    only) unless the environment already says; otherwise it finds the library itself."""
    told = "PYPARDISO_MKL_RT" not in os.environ and _mkl_rt_path()
    if told:
        os.environ["PYPARDISO_MKL_RT"] = told
    try:
        try:
            import pypardiso
        except ImportError as exc:
            raise FactorizationUnavailable(
                "solver.interior_point.factorization = 'pardiso' needs the package pypardiso (Intel MKL PARDISO): "
                'pip install "percussion[pardiso]"'
            ) from exc
        try:
            lib = pypardiso.PyPardisoSolver().libmkl
        except (ImportError, OSError) as exc:
            raise FactorizationUnavailable(f"pypardiso is installed but MKL's library cannot be loaded: {exc}") from exc
    finally:
        if told:
            del os.environ["PYPARDISO_MKL_RT"]
    lib.MKL_Set_Threading_Layer.argtypes = [ctypes.c_int]
    lib.MKL_Set_Threading_Layer(_MKL_THREADING_SEQUENTIAL)
    i32, f64 = ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_double)
    lib.pardiso.argtypes = [ctypes.POINTER(ctypes.c_int64), i32, i32, i32, i32, i32, f64, i32, i32, i32, i32, i32, i32,
                            f64, f64, i32]
    lib.pardiso.restype = None
    return lib


_MKL = None


def check_factorization(name: str) -> None:
    """Raise :class:`FactorizationUnavailable`, with what to install, where the
    factorization ``name`` cannot be used here (before any start is run)."""
    global _MKL
    if name == "pardiso" and _MKL is None:
        _MKL = _load_mkl()


def pardiso_available() -> bool:
    """Whether :class:`PardisoFactorization` can be used in this environment."""
    try:
        check_factorization("pardiso")
    except FactorizationUnavailable:
        return False
    return True


class PardisoFactorization:
    """MKL PARDISO's Cholesky of the matrix with upper-triangular CSC pattern
    ``(indices, indptr)``: the pattern is turned once into the upper-triangular CSR
    PARDISO reads (``perm`` maps the values array into it), the analysis (phase 11) is
    made at the first :meth:`factorize`, every call refactors numerically (phase 22) and
    :meth:`solve` back-substitutes (phase 33). Where phase 22 fails (a pivot that is not
    positive: the matrix is numerically singular), qdldl factors that matrix and solves
    with it until the next :meth:`factorize`. :meth:`close` (or the garbage collector)
    releases PARDISO's memory."""

    name = "pardiso"

    def __init__(self, indices: np.ndarray, indptr: np.ndarray, n: int) -> None:
        check_factorization(self.name)
        self._lib = _MKL
        self.n = n
        # upper CSC -> upper CSR: transpose the pattern, carrying each entry's position
        order = sp.csc_matrix((np.arange(indices.size, dtype=np.float64) + 1.0, indices, indptr), shape=(n, n)).tocsr()
        order.sort_indices()
        self._perm = order.data.astype(np.int64) - 1
        self._ia = order.indptr.astype(np.int32)
        self._ja = order.indices.astype(np.int32)
        self._a = np.empty(indices.size)
        self._pt = np.zeros(64, dtype=np.int64)  # PARDISO's handle, opaque
        self._iparm = np.zeros(64, dtype=np.int32)
        for k, v in _IPARM.items():
            self._iparm[k - 1] = v
        self._analysed = False
        self._fallback = QdldlFactorization(indices, indptr, n)
        self._use_fallback = False
        self.fallbacks = 0  # matrices PARDISO rejected, factored by qdldl instead

    def _call(self, phase: int, b: np.ndarray | None = None) -> tuple[int, np.ndarray]:
        """One call of ``pardiso`` (one matrix, one right-hand side ``b``, which only
        phase 33 reads): its error code and the solution."""
        i32 = ctypes.c_int32
        b = np.zeros(self.n) if b is None else b
        x = np.zeros(self.n)
        error = i32(0)
        p_i32, p_f64 = ctypes.POINTER(i32), ctypes.POINTER(ctypes.c_double)
        self._lib.pardiso(
            self._pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
            ctypes.byref(i32(1)), ctypes.byref(i32(1)), ctypes.byref(i32(_PARDISO_SPD)), ctypes.byref(i32(phase)),
            ctypes.byref(i32(self.n)), self._a.ctypes.data_as(p_f64), self._ia.ctypes.data_as(p_i32),
            self._ja.ctypes.data_as(p_i32), None, ctypes.byref(i32(1)), self._iparm.ctypes.data_as(p_i32),
            ctypes.byref(i32(0)), b.ctypes.data_as(p_f64), x.ctypes.data_as(p_f64), ctypes.byref(error),
        )
        return error.value, x

    def factorize(self, data: np.ndarray) -> None:
        np.take(data, self._perm, out=self._a)
        if not self._analysed:
            error, _ = self._call(11)
            if error != 0:
                raise RuntimeError(f"MKL PARDISO's analysis failed (error {error})")
            self._analysed = True
        error, _ = self._call(22)
        self._use_fallback = error != 0
        if self._use_fallback:  # -4: a pivot that is not positive
            self.fallbacks += 1
            self._fallback.factorize(data)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        if self._use_fallback:
            return self._fallback.solve(rhs)
        error, x = self._call(33, np.ascontiguousarray(rhs, dtype=np.float64))
        if error != 0:
            return np.full(self.n, np.nan)  # the interior point reports a singular system
        return x

    @property
    def factor_nonzeros(self) -> int:
        """Nonzeros of the Cholesky factor (after the first factorization)."""
        return int(self._iparm[17])

    def close(self) -> None:
        """Release PARDISO's memory (phase −1); the object cannot factor afterwards."""
        if self._analysed and self._lib is not None:
            self._call(-1)
            self._analysed = False

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: nothing left to release
            pass


def resolve(name: str, n: int, pardiso_min_unknowns: int, dim: int = 2) -> str:
    """The factorization ``name`` stands for on a matrix of ``n`` unknowns of a problem in
    ``dim`` dimensions: ``"auto"`` is ``"pardiso"`` where MKL PARDISO can be loaded (a core
    dependency on x86-64) and, in 2-D, ``n ≥ pardiso_min_unknowns`` (below, qdldl is as
    fast and needs no MKL); in 3-D at any size (a hexahedron couples 81 nodes, and
    qdldl's simplicial factor fills in far more: 1.4× PARDISO's time at 192 unknowns,
    4.6× at 1,536, 27× at 10,125, ``benchmarks/bench_kernels.py``); ``"qdldl"``
    otherwise. Any other name stands for itself."""
    if name != "auto":
        return name
    return "pardiso" if (dim == 3 or n >= pardiso_min_unknowns) and pardiso_available() else "qdldl"


def factorization(name: str, indices: np.ndarray, indptr: np.ndarray, n: int):
    """The factorization ``name`` (``"qdldl"`` or ``"pardiso"``: ``"auto"`` is resolved
    first, :func:`resolve`) of the pattern ``(indices, indptr)``;
    :class:`FactorizationUnavailable` where ``"pardiso"`` cannot be loaded."""
    if name == "qdldl":
        return QdldlFactorization(indices, indptr, n)
    if name == "pardiso":
        return PardisoFactorization(indices, indptr, n)
    raise ValueError(f"unknown factorization {name!r}; known: 'qdldl', 'pardiso' ('auto' is resolved first)")
