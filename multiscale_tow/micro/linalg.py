"""Linear algebra of the Newton iteration: factorisation, inertia, the kept direction
of negative curvature.

The factorisation of a symmetric tangent is ``K = L D Lᵀ`` without pivoting, so by
Sylvester's law of inertia the negative entries of ``D`` count the negative
eigenvalues of K on the free dofs (:func:`inertia`, :class:`Factoriser`). Two
factorisers (``solver.linear_solver``):

* ``"qdldl"`` (``"auto"`` when the package is installed): the LDLᵀ of `qdldl` with an
  AMD ordering whose symbolic analysis is kept while the nonzeros stay within the
  structure it was made for (the problem's ``UpperTangent``: its upper triangle, with
  the slots of near-contact pairs kept as stored zeros, so that a closing contact
  needs no new analysis), so a new tangent costs only the numeric factorisation (3 ms
  against SuperLU's 52 ms for the 24,000 dofs of a 12K random tow). With the
  compiled kernels, and where the factor is cheap (``ldl.MAX_WORK``), that numeric
  factorisation is qdldl's algorithm compiled here (:mod:`.ldl`, ``KEPT_LDL``): the
  same factor to the bit, and the inertia without ``qdldl.Solver.factors()``
  building the whole ``L`` to give the pivots;
* ``"superlu"`` (the pure-scipy fallback): SuperLU in the problem's ordering with
  diagonal pivoting (``U``'s diagonal is then ``D``);
* ``"pardiso"`` (opt-in, the ``pardiso`` extra): Intel MKL's supernodal LDLᵀ with a
  nested-dissection ordering and its inertia (:mod:`.pardiso`), its symbolic analysis
  kept like qdldl's: 1.4–1.9× faster on a periodic cell of 4,000 filaments, 1.3–1.7×
  slower on die tows of 250–4,000 filaments. Its factor gives no ``L``; the kept
  direction of negative curvature starts from its negative pivots by its backward
  substitution instead (:meth:`.pardiso.PardisoLDL.negative_direction`).

A tangent that is not symmetric (slipping friction) always goes to SuperLU's LU; a
zero pivot in qdldl falls back to SuperLU too; a perturbed pivot in PARDISO to qdldl's
LDLᵀ of that tangent first, then SuperLU.

:class:`_Curvature` keeps a direction of negative curvature of the exact tangent
between iterations of the projected energy descent, so that an indefinite tangent is
recognised without factorising it (see :mod:`.newton`).

>>> import scipy.sparse as sp
>>> inertia(sp.diags([2.0, -1.0, 3.0], format="csc"))[1]
1
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from . import kernels, ldl
from .kernels import matvec, rmatvec

__all__ = ["Factoriser", "inertia"]


def _factor(mat):
    # the problem orders its matrices (reverse Cuthill-McKee): below ~3000 dofs that
    # order is the fastest to factorise (measured: 1.0 vs 1.6 ms at 1280 dofs); above,
    # minimum degree fills less (5.6 vs 9.2 ms at 4762 dofs, 81 vs 404 ms at 37122)
    spec = "NATURAL" if mat.shape[0] < 3000 else "MMD_AT_PLUS_A"
    return sla.splu(mat, permc_spec=spec, diag_pivot_thresh=0.0,
                    options=dict(SymmetricMode=True))


def inertia(mat):
    """(factor, number of negative eigenvalues) of a symmetric sparse matrix.

    Returns (None, -1) when the factorisation fails; -1 also when SuperLU had to pivot
    off the diagonal (then the count would not be an inertia).
    """
    try:
        lu = _factor(mat)
    except RuntimeError:
        return None, -1
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return lu, -1
    diag = lu.U.diagonal()
    if not np.all(np.isfinite(diag)):
        return None, -1
    return lu, int(np.count_nonzero(diag < 0))


#: qdldl's kept analysis with its numeric factorisation compiled (:mod:`.ldl`), where
#: the kernels are; the same factors to the bit
KEPT_LDL = True


def _qdldl_inertia(solver):
    """``(solver, negative pivots)`` of a qdldl factor, or None where a pivot is zero or
    not finite (no inertia)."""
    nneg = ldl.negative_pivots(solver.factors()[1])
    return None if nneg is None else (solver, nneg)


class Factoriser:
    """Factorise tangents of one problem, reusing qdldl's symbolic analysis while the
    sparsity pattern stays the same. Returns ``(solver, negative pivots)`` like
    :func:`inertia`; ``solver.solve(b)``."""

    def __init__(self, kind="auto"):
        if kind not in ("auto", "qdldl", "superlu", "pardiso"):
            raise ValueError(f"linear solver {kind!r}: choose auto, qdldl, superlu or "
                             "pardiso")
        self.kind = self.requested = kind
        self.kept_ldl = KEPT_LDL
        self._solver = None
        self._key = None
        if kind == "pardiso":
            from . import pardiso
            if not pardiso.available():
                raise ImportError(pardiso.MISSING)
            self._pardiso = pardiso
        elif kind != "superlu":
            try:
                import qdldl
                self._qdldl = qdldl
            except ImportError:
                if kind == "qdldl":
                    raise
                self.kind = "superlu"

    def __call__(self, mat, diag_shift=0.0, symmetric=True):
        """Factorise ``mat + diag_shift·I`` (``mat`` CSC with sorted indices and every
        diagonal entry stored, as the problem builds it, or the problem's
        ``UpperTangent``)."""
        if hasattr(mat, "pattern"):
            return self._upper(mat, diag_shift, symmetric)
        if self.kind == "superlu" or not symmetric:
            return inertia(self._shifted(mat, diag_shift))
        # the upper triangle without the stored zeros (rows and columns of prescribed
        # dofs): qdldl needs only it, and zeros would only add fill to its ordering
        if self._key != (mat.shape, mat.nnz) or not (
                np.array_equal(self._arrays[0], mat.indices)
                and np.array_equal(self._arrays[1], mat.indptr)):
            cols = np.repeat(np.arange(mat.shape[1]), np.diff(mat.indptr))
            self._cols = cols
            self._arrays = (mat.indices.copy(), mat.indptr.copy())
            self._key = (mat.shape, mat.nnz)
        rows, cols = mat.indices, self._cols
        diag = rows == cols
        keep = (rows <= cols) & ((mat.data != 0) | diag)
        up_rows = rows[keep]
        counts = np.bincount(cols[keep], minlength=mat.shape[1])
        up_indptr = np.concatenate([[0], np.cumsum(counts)])
        data = mat.data[keep].copy()
        on_diag = diag[keep]
        if int(on_diag.sum()) != mat.shape[0]:
            return inertia(self._shifted(mat, diag_shift))
        data[on_diag] += diag_shift
        upper = sp.csc_matrix((data, up_rows, up_indptr), shape=mat.shape)
        if self._solver is not None and not (
                np.array_equal(self._up[0], up_rows) and np.array_equal(self._up[1], up_indptr)):
            self._solver = None
        self._up = (up_rows, up_indptr)
        self._struct = None
        done = self._numeric(upper)
        return done if done is not None else inertia(self._shifted(mat, diag_shift))

    def _numeric(self, upper):
        """qdldl's numeric factorisation of ``upper`` (a new solver, or an update of the
        kept symbolic analysis): ``(solver, negative pivots)``, or None (the solver
        dropped) on a zero pivot, a non-finite pivot or a failed factorisation."""
        if self.kind == "pardiso":
            return self._pardiso_numeric(upper)
        try:
            kept = isinstance(self._solver, ldl.KeptLDL)
            if (self._solver is None and self.kept_ldl and kernels.compiled()
                    and ldl.ensure_compiled()):
                # qdldl's analysis; where its factor is cheap enough, its numeric
                # LDLᵀ compiled for the later tangents (the same factor, and the
                # pivots' count without building L: :mod:`.ldl`)
                self._solver, nneg = ldl.analyse(upper, self._qdldl)
                done = None if nneg is None else (self._solver, nneg)
            elif kept and self.kept_ldl:
                nneg = self._solver.factorise(upper.data)
                done = None if nneg is None else (self._solver, nneg)
            else:
                if self._solver is None or kept:
                    self._solver = self._qdldl.Solver(upper, upper=True)
                else:
                    self._solver.update(upper, upper=True)
                done = _qdldl_inertia(self._solver)
        except Exception:              # zero pivot or a failed factorisation
            done = None
        if done is None:
            self._solver = None
        return done

    def _pardiso_numeric(self, upper):
        """:meth:`_numeric` with PARDISO (a new analysis where the solver was dropped).
        Where PARDISO perturbed a pivot its count is no inertia: that tangent is
        factorised by qdldl's LDLᵀ (no pivoting, no perturbation; a symbolic analysis
        of its own), and PARDISO's analysis is kept for the next tangent. (SuperLU,
        which the caller falls back to, took seconds a tangent at 32,000 dofs.)"""
        try:
            if self._solver is None:
                self._solver = self._pardiso.PardisoLDL(upper)
        except RuntimeError:
            return None
        nneg = self._solver.factorise(upper.data)
        if nneg is not None:
            return self._solver, nneg
        if not self._solver.perturbed:
            self._solver = None              # the factorisation failed: analyse again
            return None
        self.perturbed_pivots = getattr(self, "perturbed_pivots", 0) + 1
        try:
            import qdldl
            return _qdldl_inertia(qdldl.Solver(upper, upper=True))
        except Exception:                    # no qdldl, or a zero pivot
            return None

    def _upper(self, T, diag_shift, symmetric):
        """qdldl on an ``UpperTangent``: the symbolic analysis (AMD ordering,
        elimination tree) is kept while the nonzeros stay within the structure it was
        made for; a new nonzero (a contact that closes, a filament that leaves a
        plate) adds to that structure and redoes it. Stored zeros of the structure
        cost some fill; a symbolic analysis costs about 4 numeric factorisations."""
        if self.kind == "superlu" or not symmetric:
            return inertia(self._shifted(T.full(), diag_shift))
        p = T.pattern
        nz = T.data != 0
        nz[p.diag_slot] = True
        st = getattr(self, "_struct", None)
        if st is None or st[0] is not p or (nz & ~st[1]).any():
            mask = nz if st is None or st[0] is not p else (nz | st[1])
            if T.near is not None:
                mask |= T.near()
            self.analyses = getattr(self, "analyses", 0) + 1
            sel = np.flatnonzero(mask)
            counts = np.bincount(p.col[sel], minlength=p.n_dof)
            indptr = np.concatenate([[0], np.cumsum(counts)])
            # the diagonal's place among the kept slots
            pos = np.full(p.nnz, -1, dtype=np.int64)
            pos[sel] = np.arange(len(sel))
            # one matrix object per structure, its values replaced for each tangent
            # (building a csc_matrix validates its arrays: 0.2 ms, a tenth of a small
            # tow's iteration)
            upper = sp.csc_matrix((T.data[sel], p.row[sel], indptr), shape=T.shape)
            st = self._struct = (p, mask, sel, upper, pos[p.diag_slot])
            self._solver = None
        _, _, sel, upper, dpos = st
        data = T.data[sel]
        if diag_shift:
            data[dpos] += diag_shift
        upper.data = data
        done = self._numeric(upper)
        if done is None:
            self._struct = None
            return inertia(self._shifted(T.full(), diag_shift))
        return done

    @staticmethod
    def _shifted(mat, diag_shift):
        if diag_shift == 0.0:
            return mat
        return (mat + diag_shift * sp.eye(mat.shape[0], format="csc")).tocsc()


#: a direction certifies that the exact tangent is indefinite where its Rayleigh
#: quotient is below −this × the stiffness scale (far above the round-off of the
#: factorisation's inertia, which would decide the same way)
CURVATURE_MARGIN = 1e-11

#: candidates tried before the exact tangent is factorised after all: the kept
#: direction, then power iterations on (projected)⁻¹ (negative part)
CURVATURE_TRIES = 3

#: saddle escape (:meth:`_Curvature.escape`): power iterations from the kept direction
#: towards the packing's most unstable mode relative to the projected tangent
ESCAPE_POWER = 1
#: ... and the smallest |μ| its scaling divides by (at most 1 / ESCAPE_FLOOR = 100×)
ESCAPE_FLOOR = 1e-2


def _dot(a, b):
    """a · b without BLAS: OpenBLAS runs a dot product of more than 10,000 entries on
    every core and its threads then spin, which kept a second core busy through the
    random tows' solves (measured: machine load 1.55 instead of 1.0 for one solve, and
    a sweep's workers would share their cores with it)."""
    return float(np.add.reduce(a * b))


class _Curvature:
    """A direction of negative curvature of the exact tangent, kept between iterations.

    The projected descent factorises the exact tangent ``K`` only to learn whether it
    is definite, and where it is not (most iterations of a compacting random packing)
    factorises the projected one ``Kp`` for the step. ``K = Kp − N``, ``N`` the
    elements' negative parts, positive semidefinite; a vector ``v`` with
    ``vᵀ K v < 0`` proves ``K`` indefinite without factorising it, and the step is then
    ``Kp``'s, as it would have been. The candidates: the last iteration's direction,
    then power iterations ``v ← Kp⁻¹ N v`` (their Rayleigh quotient ``vᵀNv / vᵀKp v``
    grows to its largest, and exceeds 1 exactly where ``K`` is indefinite). Without a
    certificate ``K`` is factorised, and its inertia decides as before; where it is
    indefinite, its factor gives the next direction: ``z = P (I + L)⁻ᵀ s`` with ``s``
    the indicator of the negative pivots, ``zᵀ K z = Σ dᵢ < 0``. The decisions, and so
    the steps, are those of factorising ``K`` first (tested); a kept direction costs a
    matrix-vector product, a power iteration a triangular solve more.
    """

    def __init__(self, scale, escape=False):
        self.scale = scale
        self.escape_on = escape  # scale the projected step along the unstable mode
        self.v = None           # unit direction, in dof order
        self.certified = self.factorised = 0     # counts (read by the tests)
        self.escaped = 0        # projected steps scaled along an unstable mode
        self._upper = None      # (pattern, csc matrix of its upper triangle)

    def _upper_times(self, T, v):
        """``U v``, U the upper triangle of an upper tangent (one matrix object per
        pattern, its values replaced)."""
        p = T.pattern
        if self._upper is None or self._upper[0] is not p:
            self._upper = (p, sp.csc_matrix((T.data, p.row, p.indptr), shape=T.shape))
        U = self._upper[1]
        U.data = T.data
        return matvec(U, v)

    def _times(self, T, v, Uv=None, shift=0.0):
        """``(K + shift I) v`` of an upper tangent (``Uv``: ``U v`` if known)."""
        if Uv is None:
            Uv = self._upper_times(T, v)
        return Uv + rmatvec(self._upper[1], v) - (T.data[T.pattern.diag_slot] - shift) * v

    def escape(self, lu, K, Kp, shift, rhs, step, v, power=ESCAPE_POWER):
        """The projected step ``step`` (``lu`` the factor of ``Kp + shift I``, ``rhs``
        the right-hand side, all in the tangent's order) with its component along the
        packing's unstable mode scaled up, starting from a direction ``v`` of negative
        curvature of ``K`` (tangent order; ``power`` iterations ``v ← Kp⁻¹ N v``, or
        none where ``lu`` is not that factor any more).

        The projected tangent drops the negative part ``N`` of every element, so in a
        mode where ``vᵀ K v = μ vᵀ Kp v`` with ``μ < 0`` (a saddle the packing leaves)
        the descent's step grows only by ``1 + |μ|`` an iteration, where ``|μ|`` is a
        few hundredths: the escape from a saddle then takes tens of iterations. The
        step's component along ``v`` (in the inner product of ``Kp``) is divided by
        ``|μ|`` (at least ``ESCAPE_FLOOR``): the step of ``Kp`` with its curvature
        along ``v`` replaced by ``|vᵀ K v|``, a positive definite rank-one change, so
        the step still descends (``gᵀ step`` only falls) and the line search and the
        step cap still hold it."""
        if not self.escape_on or v is None:
            return step
        for _ in range(power):
            w = v - lu.solve(self._times(K, v))
            norm = np.sqrt(_dot(w, w))
            if not np.isfinite(norm) or norm == 0:
                return step
            v = w / norm
        a = _dot(v, self._times(K, v))
        b = _dot(v, self._times(Kp, v)) + shift * _dot(v, v)
        if not (a < 0 < b) or -a >= b:
            return step
        mu = max(-a / b, ESCAPE_FLOOR)
        return step + ((1.0 / mu - 1.0) * _dot(v, rhs) / b) * v

    def _quadratic(self, T, v, shift, Uv=None):
        """vᵀ (K + shift I) v of an upper tangent (``Uv``: ``U v`` if known)."""
        if Uv is None:
            Uv = self._upper_times(T, v)
        d = T.data[T.pattern.diag_slot]
        return 2.0 * _dot(v, Uv) - _dot((d - shift) * v, v)

    def _negative(self, T, v, shift, Uv=None):
        return (self._quadratic(T, v, shift, Uv)
                < -CURVATURE_MARGIN * self.scale * _dot(v, v))

    def start(self, lu, perm):
        """The direction from the factor of an indefinite exact tangent (qdldl's, or
        PARDISO's ``negative_direction``)."""
        if hasattr(lu, "negative_direction"):
            z = lu.negative_direction()
            norm = np.sqrt(_dot(z, z)) if z is not None else 0.0
            if not np.isfinite(norm) or norm == 0:
                return
            self.v = np.empty_like(z)
            self.v[perm] = z / norm
            return
        if not hasattr(lu, "factors"):
            return
        L, d, p = lu.factors()
        t = np.where(d < 0, d, 0.0)         # D s
        b = np.empty_like(t)
        b[p] = t + L @ t                    # P (I + L) D s
        z = lu.solve(b)
        norm = np.sqrt(_dot(z, z))
        if not np.isfinite(norm) or norm == 0:
            return
        self.v = np.empty_like(z)
        self.v[perm] = z / norm

    def step(self, factor, K, Kp, shift, rhs, perm):
        """``(step, tangent, projected)`` in the tangent's order, or ``(None, K,
        False)``: take the usual path (exact tangent first)."""
        v = self.v[perm]
        Uv = self._upper_times(K, v)
        found = self._negative(K, v, shift, Uv)
        if not found and np.array_equal(Kp.data, K.data):
            self.v = None                  # nothing projected: K is Kp
            return None, K, False
        lu, nneg = factor(Kp, shift)
        if lu is None or nneg != 0:
            return None, K, False
        step = lu.solve(rhs)
        if not found:
            # power iterations v ← Kp⁻¹ N v = v − Kp⁻¹ K v (N = Kp − K)
            for _ in range(CURVATURE_TRIES - 1):
                w = v - lu.solve(self._times(K, v, Uv, shift))
                norm = np.sqrt(_dot(w, w))
                if not np.isfinite(norm) or norm == 0:
                    break
                v = w / norm
                Uv = self._upper_times(K, v)
                if self._negative(K, v, shift, Uv):
                    found = True
                    break
        if found:
            self.certified += 1
            self.v[perm] = v
            return self._counted(self.escape(lu, K, Kp, shift, rhs, step, v), step), Kp, True
        # no certificate: the exact tangent's inertia decides (the escape's power
        # iteration first, while ``lu`` is still the projected tangent's factor)
        escaped = self.escape(lu, K, Kp, shift, rhs, step, v)
        self.factorised += 1
        luK, nnegK = factor(K, shift)
        if luK is not None and nnegK == 0:
            self.v = None
            return luK.solve(rhs), K, False
        if luK is not None and nnegK > 0:
            self.start(luK, perm)
        else:
            self.v = None
        if escaped is step and self.v is not None:
            escaped = self.escape(None, K, Kp, shift, rhs, step, self.v[perm], power=0)
        return self._counted(escaped, step), Kp, True

    def _counted(self, escaped, step):
        """``escaped``, counted where the escape scaled the step."""
        if escaped is not step:
            self.escaped += 1
        return escaped
