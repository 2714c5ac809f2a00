"""qdldl's numeric LDLᵀ as a compiled loop, for the many factorisations of one structure.

The descent factorises hundreds of tangents of one sparsity structure
(:class:`.linalg.Factoriser` keeps qdldl's symbolic analysis while the nonzeros stay
within it). Through qdldl's Python interface each factorisation costs more around
the arithmetic than in it on a tow of a few hundred filaments: the inertia needs the
pivots ``D``, and ``qdldl.Solver.factors()`` builds the whole factor ``L`` as a new
scipy matrix to give them (measured under line_profiler on the default design's die
tows: 0.15 ms of the 0.27 ms a factorisation took in qdldl's calls).

:class:`KeptLDL` takes qdldl's analysis (its AMD order and its first factor) and
then runs the same algorithm itself, compiled by numba: the upper triangle of
``P A Pᵀ`` in the order qdldl builds it (CSparse's ``symperm``), the elimination
tree and column counts, and QDLDL's up-looking factorisation and triangular solves,
the same operations in the same order, so its ``L``, ``D`` and solutions are qdldl's
to the bit (``tests/micro/test_ldl.py`` compares them on tangents of random tows).
The count of negative pivots then comes with the factorisation.

Only with the compiled kernels (:func:`.kernels.compiled`); otherwise the factoriser
calls qdldl as before.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["KeptLDL", "analyse", "ensure_compiled", "negative_pivots", "MAX_WORK"]


def _symperm(n, Ap, Ai, pinv, Cp, Ci, amap):
    """The upper triangle of ``P A Pᵀ`` (A's upper triangle in CSC, ``pinv`` the
    inverse order), its entries in the order of CSparse's ``cs_symperm`` (the columns
    of A in turn): ``Cp``, ``Ci`` and ``amap`` (A's entry p goes to C's ``amap[p]``,
    −1 for an entry below the diagonal)."""
    w = np.zeros(n, np.int64)
    for j in range(n):
        j2 = pinv[j]
        for p in range(Ap[j], Ap[j + 1]):
            i = Ai[p]
            if i <= j:
                w[max(pinv[i], j2)] += 1
    Cp[0] = 0
    for j in range(n):
        Cp[j + 1] = Cp[j] + w[j]
        w[j] = Cp[j]
    for j in range(n):
        j2 = pinv[j]
        for p in range(Ap[j], Ap[j + 1]):
            i = Ai[p]
            if i > j:
                amap[p] = -1
                continue
            i2 = pinv[i]
            c = max(i2, j2)
            q = w[c]
            w[c] += 1
            Ci[q] = min(i2, j2)
            amap[p] = q


def _etree(n, Ap, Ai, parent, Lnz):
    """QDLDL's elimination tree and column counts of an upper triangle; the total
    count, or −1 where an entry is below the diagonal."""
    work = np.empty(n, np.int64)
    for j in range(n):
        parent[j] = -1
        Lnz[j] = 0
    for j in range(n):
        work[j] = j
        for p in range(Ap[j], Ap[j + 1]):
            i = Ai[p]
            if i > j:
                return -1
            while work[i] != j:
                if parent[i] == -1:
                    parent[i] = j
                Lnz[i] += 1
                work[i] = j
                i = parent[i]
    total = 0
    for j in range(n):
        total += Lnz[j]
    return total


def _factor(n, Ap, Ai, Ax, Lp, Li, Lx, D, Dinv, Lnz, parent):
    """QDLDL's numeric factorisation (``QDLDL_factor``) of the permuted upper
    triangle: the number of negative pivots, or −1 at a pivot that is zero or not
    finite (where qdldl has no inertia either). The inner update reads its indices
    as unsigned, so that numba adds no test for negative ones."""
    marked = np.zeros(n, np.bool_)
    y_idx = np.empty(n, np.int64)
    elim = np.empty(n, np.int64)
    next_space = np.empty(n, np.int64)
    y = np.zeros(n)
    Lp[0] = 0
    for i in range(n):
        Lp[i + 1] = Lp[i] + Lnz[i]
        next_space[i] = Lp[i]
        D[i] = 0.0
    negative = 0
    for k in range(n):
        n_y = 0
        for p in range(Ap[k], Ap[k + 1]):
            b = Ai[p]
            if b == k:
                D[k] = Ax[p]
                continue
            y[b] = Ax[p]
            if not marked[b]:
                marked[b] = True
                elim[0] = b
                n_e = 1
                nxt = parent[b]
                while nxt != -1 and nxt < k:
                    if marked[nxt]:
                        break
                    marked[nxt] = True
                    elim[n_e] = nxt
                    n_e += 1
                    nxt = parent[nxt]
                while n_e:
                    n_e -= 1
                    y_idx[n_y] = elim[n_e]
                    n_y += 1
        for m in range(n_y - 1, -1, -1):
            c = y_idx[m]
            t = next_space[c]
            yc = y[c]
            for j in range(Lp[c], t):
                y[np.uint64(Li[j])] -= Lx[np.uint64(j)] * yc
            Li[t] = k
            Lx[t] = yc * Dinv[c]
            D[k] -= yc * Lx[t]
            next_space[c] += 1
            y[c] = 0.0
            marked[c] = False
        if D[k] == 0.0 or not np.isfinite(D[k]):
            return -1
        if D[k] < 0.0:
            negative += 1
        Dinv[k] = 1.0 / D[k]
    return negative


def _solve(n, Lp, Li, Lx, Dinv, P, b, x):
    """``x = A⁻¹ b`` from the factor, as ``QDLDL_solve`` between qdldl's permutations."""
    w = np.empty(n)
    for i in range(n):
        w[i] = b[P[i]]
    for i in range(n):
        v = w[i]
        for j in range(Lp[i], Lp[i + 1]):
            w[Li[j]] -= Lx[j] * v
    for i in range(n):
        w[i] *= Dinv[i]
    for i in range(n - 1, -1, -1):
        v = w[i]
        for j in range(Lp[i], Lp[i + 1]):
            v -= Lx[j] * w[Li[j]]
        w[i] = v
    for i in range(n):
        x[P[i]] = w[i]


_COMPILED = False


def ensure_compiled():
    """Compile the loops (numba, once) and return True; the caller checks that the
    kernels are in use."""
    global _COMPILED, _symperm, _etree, _factor, _solve
    if not _COMPILED:
        import numba
        _symperm = numba.njit(cache=True)(_symperm)
        _etree = numba.njit(cache=True)(_etree)
        _factor = numba.njit(cache=True, error_model="numpy")(_factor)
        _solve = numba.njit(cache=True)(_solve)
        _COMPILED = True
    return _COMPILED


#: the compiled loop is a tenth slower than qdldl's C in the arithmetic, and saves the
#: calls around it; above this many multiply-adds a factorisation (Σ of the squared
#: column counts of L) qdldl's own calls are faster. Measured: die tows of 250–4,000
#: filaments (at most 6e6) and a cell of 1,000 (median 5e6, at most 1e7) factorise
#: faster compiled, a cell of 4,000 (1e7–3e7) 7 % slower
MAX_WORK = 1e7


def analyse(upper, qdldl):
    """qdldl's analysis and first factor of ``upper``: ``(solver, negative pivots)``,
    the solver a :class:`KeptLDL` where the factor is cheap enough (``MAX_WORK``) for
    it to be faster than qdldl's own calls, else qdldl's ``Solver``; the count is None
    at a pivot that is zero or not finite."""
    solver = qdldl.Solver(upper, upper=True)
    factors = solver.factors()
    counts = np.diff(factors[0].indptr).astype(float)
    if float(counts @ counts) > MAX_WORK:
        return solver, negative_pivots(factors[1])
    kept = KeptLDL(upper, factors=factors)
    return kept, kept.first


def negative_pivots(d):
    """The number of negative pivots in ``d``, or None where one is zero or not finite
    (then the factor gives no inertia)."""
    if not np.all(np.isfinite(d)) or np.any(d == 0):
        return None
    return int(np.count_nonzero(d < 0))


class KeptLDL:
    """The LDLᵀ of symmetric matrices of one structure (``upper``: the upper triangle
    in CSC, every diagonal entry stored), qdldl's analysis and factors.

    Construction takes qdldl's factorisation of ``upper`` (``factors``, as
    ``qdldl.Solver.factors`` gives them, or made here): its AMD order and first factor,
    ``first`` the negative pivots, or None where a pivot is zero or not finite;
    :meth:`factorise` then factorises the matrix of that structure with new values.

    >>> import scipy.sparse as sp
    >>> A = sp.triu(sp.csc_matrix([[4.0, 1.0, 0.0], [1.0, -3.0, 1.0], [0.0, 1.0, 2.0]]),
    ...             format="csc")
    >>> if ensure_compiled():
    ...     f = KeptLDL(A)
    ...     print(f.first, f.factorise(2 * A.data))
    ... else:
    ...     print(1, 1)
    1 1
    """

    def __init__(self, upper, qdldl=None, factors=None):
        if factors is None:
            if qdldl is None:
                import qdldl
            factors = qdldl.Solver(upper, upper=True).factors()
        L, d, p = factors
        n = self.n = upper.shape[0]
        self.P = np.asarray(p, dtype=np.int64)
        pinv = np.empty(n, np.int64)
        pinv[self.P] = np.arange(n)
        self.Cp = np.empty(n + 1, np.int64)
        self.Ci = np.empty(upper.nnz, np.int64)
        self.amap = np.empty(upper.nnz, np.int64)
        _symperm(n, upper.indptr.astype(np.int64), upper.indices.astype(np.int64), pinv,
                 self.Cp, self.Ci, self.amap)
        self.Ci = self.Ci[:self.Cp[n]]
        self.parent = np.empty(n, np.int64)
        self.Lnz = np.empty(n, np.int64)
        total = _etree(n, self.Cp, self.Ci, self.parent, self.Lnz)
        if total != L.nnz:
            raise RuntimeError(f"the elimination tree counts {total} entries of L, qdldl "
                               f"{L.nnz}")
        self._keep = np.flatnonzero(self.amap >= 0)
        self._to = self.amap[self._keep]
        self.Cx = np.zeros(len(self.Ci))
        self.Lp = np.asarray(L.indptr, dtype=np.int64).copy()
        self.Li = np.asarray(L.indices, dtype=np.int64).copy()
        self.Lx = np.asarray(L.data, dtype=float).copy()
        self.D = np.asarray(d, dtype=float).copy()
        self.Dinv = np.empty(n)
        self.first = negative_pivots(self.D)
        if self.first is not None:
            np.divide(1.0, self.D, out=self.Dinv)

    def factorise(self, data):
        """The number of negative pivots of the matrix with ``data`` (in ``upper``'s
        order), or None at a pivot that is zero or not finite."""
        self.Cx[self._to] = data[self._keep]
        neg = _factor(self.n, self.Cp, self.Ci, self.Cx, self.Lp, self.Li, self.Lx,
                      self.D, self.Dinv, self.Lnz, self.parent)
        return None if neg < 0 else int(neg)

    def solve(self, b):
        """x with A x = b, A the last matrix factorised."""
        x = np.empty(self.n)
        _solve(self.n, self.Lp, self.Li, self.Lx, self.Dinv, self.P,
               np.ascontiguousarray(b, dtype=float), x)
        return x

    def factors(self):
        """``(L, d, p)`` as ``qdldl.Solver.factors`` gives them: the strictly lower
        factor (CSC), the pivots and the order."""
        L = sp.csc_matrix((self.Lx.copy(), self.Li.copy(), self.Lp.copy()),
                          shape=(self.n, self.n))
        return L, self.D.copy(), self.P.copy()
