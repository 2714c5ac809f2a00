"""The symmetric indefinite LDLᵀ of Intel MKL's PARDISO, for large tangents
(``solver.linear_solver = "pardiso"``, the ``pardiso`` extra).

PARDISO (``mtype = -2``: real symmetric indefinite) orders the matrix by nested
dissection (METIS), factorises it by supernodes with Bunch–Kaufman pivoting inside
them and reports the inertia: the number of negative eigenvalues (``iparm(23)``).
Where it had to perturb a pivot (``iparm(14) > 0``) the factor is of a nearby matrix
and its count is not an inertia; :meth:`PardisoLDL.factorise` then says so, and the
factoriser takes qdldl's LDLᵀ (no pivoting, so nothing perturbed) for that tangent, and
SuperLU where qdldl meets a zero pivot too. (SuperLU alone, as before, took seconds a
tangent on a 16,000-filament cell at 25 % strain, where PARDISO perturbed pivots over
and over.)

The symbolic analysis (ordering and the supernodes' structure) is kept per structure
like qdldl's; a new tangent of that structure costs one numeric factorisation. On the
8,000-dof tangent of a 4,000-filament periodic cell at 30 % strain it took 8.3 ms
against qdldl's 24.9 ms, and the whole cell's solve 80 s against 153 s (same forces to
the digits printed; 108 s against 149 s in fresh processes; ``docs/benchmarks.md``).
On die tows of 250–4,000 filaments it is 1.3–1.7 times slower than qdldl (their
tangents factorise as bands with little fill), so ``"auto"`` stays qdldl: a result
then does not depend on which libraries are installed.

The projected energy descent keeps a direction of negative curvature of the exact
tangent (:class:`.linalg._Curvature`), so that an indefinite tangent is recognised
without factorising it. qdldl's factor ``L`` starts that direction; PARDISO gives no
``L``, but its backward substitution (phase 333) of the indicator of the negative
pivots (``pardiso_getdiag``) is such a direction wherever those pivots are 1 × 1
(:meth:`PardisoLDL.negative_direction`; the descent checks ``vᵀ K v < 0`` before it
trusts one). With it the 4,000-filament cell factorises 3,332 times instead of 5,393
(qdldl: 3,303), with the same steps.

The library comes from the ``mkl`` wheel: at the path in ``PYPARDISO_MKL_RT``, else in
the environment's library folder, else where ``pypardiso`` finds it. It runs on one
thread unless ``MKL_NUM_THREADS`` says otherwise, so that a sweep's workers do not
share their cores, and so that a solve is reproducible: with two threads the
4,000-filament cell's path changed from run to run (the factor's sums in another
order), and it took 0.87–0.91 of the time of one thread (``docs/benchmarks.md``).

>>> import scipy.sparse as sp
>>> if available():
...     upper = sp.triu(sp.diags([2.0, -1.0, 3.0]), format="csc")
...     print(PardisoLDL(upper).factorise(upper.data))
... else:
...     print(1)
1
"""
from __future__ import annotations

import ctypes
import glob
import os
import sys

import numpy as np
import scipy.sparse as sp

__all__ = ["PardisoLDL", "available", "MISSING"]

#: what a scene that asks for PARDISO without the library is told
MISSING = ("solver.linear_solver = 'pardiso' needs Intel MKL's PARDISO: pip install "
           "'multiscale_tow[pardiso]' (the mkl and pypardiso wheels, x86-64 only)")

_PARDISO = None        # the library's pardiso function, once loaded
_LIB = None            # the library


def _library_paths():
    """Where MKL's runtime library may be: ``PYPARDISO_MKL_RT``, then the environment's
    own library folder (where the ``mkl`` wheel puts it)."""
    env = os.environ.get("PYPARDISO_MKL_RT")
    if env:
        yield env
    for pattern in ("lib/libmkl_rt.so*", "lib/libmkl_rt*.dylib", "Library/bin/mkl_rt*.dll"):
        yield from sorted(glob.glob(os.path.join(sys.prefix, pattern)), key=len)


def _open_library():
    """MKL's runtime library: from :func:`_library_paths`, else as ``pypardiso`` finds
    it (its import searches the environment's whole tree, about 1 s); None without."""
    for path in _library_paths():
        try:
            return ctypes.CDLL(path)
        except OSError:
            continue
    try:
        import pypardiso
        return pypardiso.PyPardisoSolver().libmkl
    except (ImportError, OSError):
        return None


def _load():
    """The ``pardiso`` entry of MKL's runtime library (loaded once), or None."""
    global _PARDISO, _LIB
    if _PARDISO is None:
        lib = _open_library()
        if lib is None or not hasattr(lib, "pardiso"):
            return None
        fn = lib.pardiso
        fn.restype = None
        if "MKL_NUM_THREADS" not in os.environ:
            lib.MKL_Set_Num_Threads(ctypes.c_int(1))
        _PARDISO, _LIB = fn, lib
    return _PARDISO


def available():
    """Whether MKL's PARDISO can be loaded."""
    return _load() is not None


_INT = ctypes.POINTER(ctypes.c_int32)
_DOUBLE = ctypes.POINTER(ctypes.c_double)


class PardisoLDL:
    """The LDLᵀ of symmetric matrices of one structure, given by their upper triangle
    in CSC (``upper``: sorted indices, every diagonal entry stored).

    ``factorise(data)`` factorises the matrix of that structure with the values
    ``data`` (in ``upper``'s order) and returns its number of negative eigenvalues, or
    None where PARDISO perturbed a pivot (``perturbed`` then True: the analysis still
    serves) or failed; ``solve(b)`` solves with the last
    factor. The structure is analysed on construction (no values are factorised)."""

    def __init__(self, upper):
        fn = _load()
        if fn is None:
            raise ImportError(MISSING)
        self._fn = fn
        n = self.n = upper.shape[0]
        # PARDISO reads the upper triangle by rows: the CSR of the same triangle, and
        # where each of its entries is in the CSC data
        at = sp.csc_matrix((np.arange(upper.nnz, dtype=float), upper.indices, upper.indptr),
                           shape=upper.shape).tocsr()
        at.sort_indices()
        self._order = at.data.astype(np.int64)
        self._ia = at.indptr.astype(np.int32)
        self._ja = at.indices.astype(np.int32)
        self._a = np.zeros(upper.nnz)
        self._pt = np.zeros(64, dtype=np.int64)      # PARDISO's handle
        iparm = self._iparm = np.zeros(64, dtype=np.int32)
        iparm[0] = 1            # the values below, not the defaults
        iparm[1] = 2            # nested dissection (METIS)
        iparm[9] = 8            # perturb pivots below 1e-8 (then: not an inertia)
        iparm[4] = 2            # return the fill-reducing ordering in perm
        iparm[20] = 1           # Bunch–Kaufman 1×1 and 2×2 pivots
        iparm[34] = 1           # zero-based indices
        iparm[55] = 1           # the factor's diagonal readable (pardiso_getdiag)
        self._perm = np.zeros(n, dtype=np.int32)
        self._zeros = np.zeros(n)
        self._analysed = False
        if self._call(11, self._zeros) is None:
            raise RuntimeError("PARDISO's symbolic analysis failed")
        self._analysed = True
        # factor position k holds the matrix's row perm[k]: a vector over the pivots
        # goes to the matrix's order by this
        self._from_pivots = np.argsort(self._perm)
        self._getdiag = getattr(_LIB, "pardiso_getdiag", None)

    def _call(self, phase, b):
        """One PARDISO call of ``phase`` with right-hand side ``b``: x, or None on an
        error."""
        x = np.zeros_like(b)
        err = ctypes.c_int32(0)
        one = ctypes.c_int32(1)
        self._fn(self._pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), ctypes.byref(one),
                 ctypes.byref(one), ctypes.byref(ctypes.c_int32(-2)),
                 ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(self.n)),
                 self._a.ctypes.data_as(_DOUBLE), self._ia.ctypes.data_as(_INT),
                 self._ja.ctypes.data_as(_INT), self._perm.ctypes.data_as(_INT),
                 ctypes.byref(one), self._iparm.ctypes.data_as(_INT),
                 ctypes.byref(ctypes.c_int32(0)), b.ctypes.data_as(_DOUBLE),
                 x.ctypes.data_as(_DOUBLE), ctypes.byref(err))
        return x if err.value == 0 else None

    def factorise(self, data):
        """The number of negative eigenvalues of the matrix with ``data``, or None."""
        np.take(data, self._order, out=self._a)
        self.perturbed = False
        if not np.all(np.isfinite(self._a)) or self._call(22, self._zeros) is None:
            return None
        if self._iparm[13] > 0:                     # perturbed pivots: no inertia
            self.perturbed = True
            return None
        return int(self._iparm[22])

    def solve(self, b):
        """x with A x = b, A the last matrix factorised."""
        b = np.ascontiguousarray(b, dtype=float)
        x = self._call(33, b)
        if x is None:
            return np.full_like(b, np.nan)
        return x

    def negative_direction(self):
        """A direction of negative curvature of the last matrix factorised where it
        is indefinite (else None), from its factor ``P A Pᵀ = L D Lᵀ``: the backward
        substitution (phase 333) of the indicator of the negative pivots, ``z = Pᵀ L⁻ᵀ
        s``, for which ``zᵀ A z = sᵀ D s < 0`` where the pivots are 1 × 1 (a 2 × 2
        pivot adds its off-diagonal term: the caller checks ``zᵀ A z``)."""
        if self._getdiag is None:
            return None
        df, da = np.zeros(self.n), np.zeros(self.n)
        err = ctypes.c_int32(0)
        self._getdiag(self._pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
                      df.ctypes.data_as(_DOUBLE), da.ctypes.data_as(_DOUBLE),
                      ctypes.byref(ctypes.c_int32(1)), ctypes.byref(err))
        if err.value != 0 or not (df < 0).any():
            return None
        return self._call(333, np.where(df < 0, 1.0, 0.0)[self._from_pivots])

    def __del__(self):
        if getattr(self, "_analysed", False):
            try:
                self._call(-1, self._zeros)      # release PARDISO's memory
            except Exception:                    # (the library gone at exit)
                pass
