"""Load stepping and Newton's method for non-smooth, possibly indefinite energies.

This module knows no physics. A *problem* supplies

* ``set_load(t)``: prescribe the load parameter (here: the plate position);
* ``evaluate(u)``: energy, gradient (all dofs) and tangent (all dofs, prescribed
  rows and columns replaced by a positive diagonal), in the order ``ordering``
  (an attribute: the tangent's row i is dof ``ordering[i]``);
* ``energy(u)``: the energy alone (line search);
* ``free``: boolean mask of the free dofs;
* ``update_constraints(u, g, release)``: update an active set (plate contact),
  writing prescribed values into ``u``; returns True when it changed;
* ``save()`` / ``restore(state)``: copy and reset everything history-dependent.

Globalisation (documented choice): the Newton step solves ``(K + λ k I) du = −g`` on
the free dofs. λ starts tiny (1e-10, which only makes the zero-stiffness modes of
loose filaments solvable: their residual is zero, so their step is zero) and grows
tenfold when the factorisation fails; it shrinks again after good steps. The step is
capped at ``max_step`` per dof and accepted by a back-tracking (Armijo) line search
on a merit function. Two methods:

* ``"newton"`` (default): the merit is ½|g|², so Newton's method heads for the
  nearest equilibrium, stable or not; the inertia below says which.
* ``"minimise"``: the merit is the energy and λ also grows until the shifted
  tangent is positive definite, so every step descends and the iteration leaves
  unstable equilibria. Near a saddle it converges only linearly. With ``projected``
  (``solver.descent = "projected"``, the scene's default) an indefinite tangent is
  first replaced by the problem's ``projected_tangent(u)``: each element's stiffness
  with its negative eigenvalues set to zero, positive semidefinite by construction
  and the exact tangent wherever no element is compressed or softening. A shift that
  makes the whole tangent definite must exceed its most negative eigenvalue and damps
  every soft mode with it; the projection keeps the stiff ones. Measured: the 12K
  random tow's descent took 376 iterations instead of 696, the default design's
  packings 20–25 % fewer. With ``keep_projection`` (``solver.descent =
  "projected_kept"``), once the exact tangent was indefinite in an increment, the
  projected one is used directly until the residual has fallen tenfold
  (``REPROJECT_RESIDUAL``), without asking the exact one. It is not the default: it
  changes which equilibrium a packing that snaps through ends in (measured on the
  default design's die packings: 1 of 6 replicates of a point ended 25 % of its peak
  force away, and the replicate means of the 16 points moved by up to 7 % of their
  peaks), where the forces of the 5K–24K random tows of the benchmarks agreed to 6
  digits; and since the kept direction below it saves nothing (12K random tow: 538
  factorisations against the default's 418).

  The default order of the two factorisations is kept, in effect, while one of them
  is saved: where the exact tangent was indefinite at the last iteration, a kept
  direction of negative curvature is tried on the new one first (``_Curvature``: one
  matrix-vector product, or power iterations on the projected factor). Where it
  certifies ``vᵀ K v < 0`` the exact tangent is not factorised, because its inertia
  would have said indefinite; otherwise it is, and decides as before. The steps, and
  so the equilibria, are those of factorising the exact tangent first (tested to
  round-off on whole paths). Measured on the 12K random tow: 418 factorisation
  calls instead of 667 (24K: 511 instead of 904), 250 of 253 tries certified.

On the paper scene with the default stick stiffness both give the same force at
4.3 % strain to 5 digits. On the literal paper model (no stick stiffness, a
mechanism) neither converges reliably: Newton stalls at the bifurcations of the
symmetric path from ~0.2 % strain, the descent stalls at saddles; the run then
stops with a message.

The shift changes the path to the solution, never the solution: convergence is
judged on the unshifted residual.

The factorisation of a symmetric tangent is ``K = L D Lᵀ`` without pivoting, so by
Sylvester's law of inertia the negative entries of ``D`` count the negative
eigenvalues of K on the free dofs; at every converged state that count is reported
(``negative_eigenvalues``). Two factorisers (``solver.linear_solver``):

* ``"qdldl"`` (``"auto"`` when the package is installed): the LDLᵀ of `qdldl` with an
  AMD ordering whose symbolic analysis is kept while the nonzeros stay within the
  structure it was made for (the problem's ``UpperTangent``: its upper triangle, with
  the slots of near-contact pairs kept as stored zeros, so that a closing contact
  needs no new analysis), so a new tangent costs only the numeric factorisation (3 ms
  against SuperLU's 52 ms for the 24,000 dofs of a 12K random tow);
* ``"superlu"`` (the pure-scipy fallback): SuperLU in the problem's ordering with
  diagonal pivoting (``U``'s diagonal is then ``D``).

A tangent that is not symmetric (slipping friction) always goes to SuperLU's LU; a
zero pivot in qdldl falls back to SuperLU too.

A problem whose forces are a potential's gradient only while some of its parameters
are held fixed (Coulomb friction: the slip limits μN) supplies ``freeze(u)`` and
``thaw()``; :func:`frozen_descent` then descends with them frozen at the current state,
updates them and descends again until the residual with the live parameters passes
(a fixed point).

An increment whose Newton iteration fails is retried with half the load step, up to
``max_cutbacks`` halvings; after that the path stops with a message and everything
computed so far is kept.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

__all__ = ["NewtonOptions", "StepReport", "newton", "frozen_descent", "inertia"]


@dataclass(frozen=True)
class NewtonOptions:
    tolerance: float = 1e-5        # max |residual| / max |force|
    max_iterations: int = 25
    line_search: bool = True
    stability: bool = True
    shift0: float = 1e-10          # initial λ (relative to the stiffness scale)
    max_step: float = 0.25         # largest step per dof, in units of problem.length
    stability_shift: float = 1e-9  # eigenvalues below −shift·k count as negative
    method: str = "newton"         # newton: equilibrium path | minimise: energy descent
    linear_solver: str = "auto"    # auto | qdldl | superlu
    nonmonotone: int = 5           # full steps are accepted against the worst of this many merits
    energy_floor: float = -np.inf  # minimise: stop ("snapped") once the energy falls below
    projected: bool = False        # minimise: step with the projected tangent where indefinite
    keep_projection: bool = False  # projected: keep it within an increment (REPROJECT_RESIDUAL)


@dataclass
class StepReport:
    converged: bool
    iterations: int
    residual: float                  # max |free residual| / force scale
    message: str = ""
    negative_eigenvalues: int = -1   # −1: not computed
    energy: float = np.nan
    snapped: bool = False            # minimise: the energy fell below ``energy_floor``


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


class Factoriser:
    """Factorise tangents of one problem, reusing qdldl's symbolic analysis while the
    sparsity pattern stays the same. Returns ``(solver, negative pivots)`` like
    :func:`inertia`; ``solver.solve(b)``."""

    def __init__(self, kind="auto"):
        if kind not in ("auto", "qdldl", "superlu"):
            raise ValueError(f"linear solver {kind!r}: choose auto, qdldl or superlu")
        self.kind = self.requested = kind
        self._solver = None
        self._key = None
        if kind != "superlu":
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
        try:
            if self._solver is None:
                self._solver = self._qdldl.Solver(upper, upper=True)
            else:
                self._solver.update(upper, upper=True)
            d = self._solver.factors()[1]
        except Exception:              # zero pivot or a failed factorisation
            self._solver = None
            return None
        if not np.all(np.isfinite(d)) or np.any(d == 0):
            self._solver = None
            return None
        return self._solver, int(np.count_nonzero(d < 0))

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


def newton(problem, u, opts: NewtonOptions) -> StepReport:
    """Solve the current load step from ``u`` (modified in place).

    ``method = "minimise"`` descends the energy; ``"newton"`` drives the residual to
    zero (any equilibrium). Returns a ``StepReport``; ``converged`` is never set
    without the residual test passing.
    """
    k = problem.stiffness_scale
    shift = opts.shift0
    factor = getattr(problem, "factoriser", None)
    if factor is None or factor.requested != opts.linear_solver:
        factor = problem.factoriser = Factoriser(opts.linear_solver)
    symmetric = getattr(problem, "symmetric", True)
    need_energy = opts.method == "minimise"
    evaluate = problem.evaluate
    # a problem whose symmetric tangent also comes as its upper triangle says so
    upper = getattr(problem, "upper", getattr(problem, "symmetric", False))
    if upper:
        # the upper triangle is all the LDLᵀ needs (SuperLU gets the whole matrix)
        def evaluate(v, energy=True):
            return problem.evaluate(v, energy=energy, upper=True)
    # (the projection needs a symmetric problem: frictionless, or friction frozen)
    project = (getattr(problem, "projected_tangent", None)
               if getattr(problem, "symmetric", False) else None)
    energy, g, K = evaluate(u, energy=need_energy)
    # minimise, projected: the residual at which the exact tangent was last found
    # indefinite (0: not yet in this increment)
    indefinite_at = 0.0
    # (not with friction: on the literal lattice held by friction alone the shortcut
    # led the frozen descent to another equilibrium, at half the plate force)
    shortcut = opts.keep_projection and getattr(problem, "frictionless", False)
    # minimise, projected, qdldl on the upper tangent: the kept direction of negative
    # curvature of the exact tangent (``_Curvature``), carried from one increment to
    # the next on the problem
    curvature = None
    if (KEEP_CURVATURE and need_energy and opts.projected and not shortcut
            and project is not None and upper and factor.kind != "superlu"):
        curvature = getattr(problem, "curvature", None)
        if curvature is None:
            curvature = problem.curvature = _Curvature(problem.stiffness_scale)
    res = np.inf
    history = []      # merits of the last iterations (non-monotone line search)
    for it in range(1, opts.max_iterations + 1):
        if problem.update_constraints(u, g, release=False):
            energy, g, K = evaluate(u, energy=need_energy)
        free = problem.free
        res, res_abs, gf = _residual(g, free, problem.force_floor)
        if not np.isfinite(res):
            return StepReport(False, it, res, "the residual is not finite (NaN or inf)")
        # the floor is the round-off of the force sums (problem.force_floor)
        if res <= opts.tolerance or res_abs <= problem.force_floor:
            if problem.update_constraints(u, g, release=True):
                energy, g, K = evaluate(u, energy=need_energy)
                continue
            report = StepReport(True, it - 1, res, energy=energy if need_energy else np.nan)
            if opts.stability and free.any():
                report.negative_eigenvalues = factor(K, opts.stability_shift * k,
                                                     symmetric)[1]
            return report
        if not free.any():
            return StepReport(True, it - 1, res)
        if need_energy and energy < opts.energy_floor:
            # below the energy that a stable path can reach at this load: the start's
            # minimum has vanished and the packing snaps through (the caller refines)
            return StepReport(False, it, res, "snap-through (energy below the stable "
                              "path's)", energy=energy, snapped=True)
        projected = False
        step = None
        if shortcut and indefinite_at > 0 and res > REPROJECT_RESIDUAL * indefinite_at:
            # the exact tangent was indefinite earlier in this increment, and the
            # residual has not fallen tenfold since: it is not factorised again only to
            # be replaced (measured on random tows of 5K filaments: 1.93 factorisations
            # an iteration without, 1.38 with; 7 % more iterations, 7 % less time)
            K, projected = project(u), True
        elif curvature is not None and curvature.v is not None:
            # the exact tangent was indefinite at the last iteration: where a kept
            # direction still has negative curvature, the projected step is the one
            # the loop below would take, found with one factorisation instead of two
            step, K, projected = curvature.step(factor, K, project(u), shift * k,
                                                -gf[problem.ordering], problem.ordering)
        if step is None:
            for _ in range(30):
                lu, nneg = factor(K, shift * k, symmetric)
                if lu is not None and (nneg == 0 or (opts.method == "newton" and nneg >= 0)):
                    break
                if need_energy and opts.projected and not projected and project is not None:
                    # indefinite: the element-wise positive part of the tangent gives a
                    # Newton-like descent step, where a shift large enough to make the
                    # whole tangent definite damps the soft modes to a crawl
                    if curvature is not None and nneg > 0:
                        curvature.start(lu, problem.ordering)
                    K, projected, indefinite_at = project(u), True, res
                    continue
                shift = max(shift * 10, 1e-8)
            else:
                return StepReport(False, it, res, "the tangent could not be factorised "
                                  "by any shift")
            if curvature is not None and not projected:
                curvature.v = None
            step = lu.solve(-gf[problem.ordering])
        perm = problem.ordering
        du = np.empty_like(gf)
        du[perm] = step
        du[~free] = 0.0
        if not np.all(np.isfinite(du)):
            return StepReport(False, it, res, "the linear solve returned NaN")
        big = np.max(np.abs(du))
        cap = opts.max_step * problem.length
        shrink = min(1.0, cap / big) if big > 0 else 1.0
        du *= shrink
        limit = getattr(problem, "step_limit", None)
        if limit is not None:
            # stop the step where a free filament reaches a plate: it joins the active
            # set there instead of being snapped back from deep past the plate
            alpha = limit(u, du)
            if alpha < 1.0:
                du *= alpha
                shrink *= alpha
        if opts.method == "minimise":
            slope = float(np.add.reduce(g * du))
            merit0 = energy
        else:
            merit0 = 0.5 * float(np.add.reduce(gf * gf))
            slope = -2 * merit0 * shrink
        history = (history + [merit0])[-opts.nonmonotone:]
        ref = max(history)
        # the full step is tried with a complete evaluation, reused when accepted
        trial = u + du
        e_t, g_t, K_t = evaluate(trial, energy=need_energy)
        merit_t = e_t if need_energy else 0.5 * float(np.sum(np.where(free, g_t, 0.0) ** 2))
        if not opts.line_search or merit_t <= ref + 1e-4 * slope + 1e-14 * abs(merit0):
            u[:] = trial
            energy, g, K = e_t, g_t, K_t
            shift = max(shift / 10, opts.shift0)
            continue
        alpha = 0.5
        for _ in range(30):
            trial = u + alpha * du
            if need_energy:
                merit_t = problem.energy(trial)
            else:
                merit_t = 0.5 * float(np.sum(np.where(free, problem.gradient(trial), 0.0) ** 2))
            if merit_t <= merit0 + 1e-4 * alpha * slope + 1e-14 * abs(merit0):
                break
            alpha *= 0.5
        else:
            shift = max(shift * 10, 1e-6)
            continue
        u += alpha * du
        energy, g, K = evaluate(u, energy=need_energy)
    return StepReport(False, opts.max_iterations, res,
                      f"no convergence in {opts.max_iterations} Newton iterations "
                      f"(residual {res:.3g} of the force scale)")


#: energy descent with the projection: order the two factorisations by a kept
#: direction of negative curvature (``_Curvature``); off, the exact tangent is always
#: factorised first (the same steps, one factorisation more where it is indefinite)
KEEP_CURVATURE = True

#: a direction certifies that the exact tangent is indefinite where its Rayleigh
#: quotient is below −this × the stiffness scale (far above the round-off of the
#: factorisation's inertia, which would decide the same way)
CURVATURE_MARGIN = 1e-11

#: candidates tried before the exact tangent is factorised after all: the kept
#: direction, then power iterations on (projected)⁻¹ (negative part)
CURVATURE_TRIES = 3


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

    def __init__(self, scale):
        self.scale = scale
        self.v = None           # unit direction, in dof order
        self.certified = self.factorised = 0     # counts (read by the tests)
        self._upper = None      # (pattern, csc matrix of its upper triangle)

    def _upper_times(self, T, v):
        """``U v``, U the upper triangle of an upper tangent (one matrix object per
        pattern, its values replaced)."""
        p = T.pattern
        if self._upper is None or self._upper[0] is not p:
            self._upper = (p, sp.csc_matrix((T.data, p.row, p.indptr), shape=T.shape))
        U = self._upper[1]
        U.data = T.data
        return U @ v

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
        """The direction from the factor of an indefinite exact tangent (qdldl)."""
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
            U = self._upper[1]
            d = K.data[K.pattern.diag_slot]
            for _ in range(CURVATURE_TRIES - 1):
                Kv = Uv + U.T @ v - (d - shift) * v
                w = v - lu.solve(Kv)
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
            return step, Kp, True
        # no certificate: the exact tangent's inertia decides
        self.factorised += 1
        luK, nnegK = factor(K, shift)
        if luK is not None and nnegK == 0:
            self.v = None
            return luK.solve(rhs), K, False
        if luK is not None and nnegK > 0:
            self.start(luK, perm)
        else:
            self.v = None
        return step, Kp, True


#: energy descent with the projection: once the exact tangent was indefinite, the
#: projected one is taken directly until the residual falls below this fraction of
#: the residual at which it was found indefinite; then the exact one is tried again
REPROJECT_RESIDUAL = 0.1

#: a failed projected descent whose residual ended below this (of the force scale) had
#: stalled near an equilibrium: it is tried again with the shifted tangent
STALL_RESIDUAL = 1e-2


def frozen_descent(problem, u, opts: NewtonOptions, passes: int = 40) -> StepReport:
    """Energy descent for a problem that is a potential's only with its state-dependent
    parameters frozen (``problem.freeze(u)`` / ``problem.thaw()``): descend with them
    frozen at ``u``, refreeze at the result, and repeat until the residual with the live
    parameters passes ``opts.tolerance`` (at most ``passes`` times; every pass's
    iterations count against ``opts.max_iterations``). ``converged`` is set only by
    that live test.

    With ``opts.projected`` the passes step with the projected tangent; where that
    fails, the step starts again from ``u`` with the shifted tangent alone. Measured on
    the compaction study's dry AS4 tows with μ = 0.2: the projection shortens the wavy
    tows' solves (8.1–16.0 s against 11.7–20.3 s), but the rigid discs of seed 0
    stalled with it at 14 % (400 iterations at a residual of 9e-5) and complete without
    it.
    """
    if not opts.projected:
        return _frozen_passes(problem, u, opts, passes)
    start = u.copy()
    state = problem.save() if hasattr(problem, "save") else None
    rep = _frozen_passes(problem, u, opts, passes)
    if rep.converged or not rep.residual < STALL_RESIDUAL:
        # (no fallback where nothing converged at all: a pile that carries no load, its
        # residual the whole force scale, fails the same way without the projection)
        return rep
    u[:] = start
    if state is not None:
        problem.restore(state)
    again = _frozen_passes(problem, u, replace(opts, projected=False), passes)
    again.iterations += rep.iterations
    return again


def _frozen_passes(problem, u, opts, passes):
    used = 0
    res = _residual(problem.gradient(u), problem.free, problem.force_floor)[0]
    exact = False
    rep = None
    for _ in range(passes):
        problem.freeze(u)
        # inexact passes: the frozen problem is solved only as far as the live
        # residual of the last pass asks (a tenth of it), to the tolerance once the
        # live residual stops halving per pass
        inner = opts.tolerance if exact else max(opts.tolerance, 0.1 * res)
        before = res
        try:
            rep = newton(problem, u, replace(opts, tolerance=inner, max_iterations=max(
                opts.max_iterations - used, 1)))
        finally:
            problem.thaw()
        used += rep.iterations
        if not rep.converged:
            rep.iterations = used
            return rep
        g = problem.gradient(u)
        if problem.update_constraints(u, g, release=True):
            res = _residual(problem.gradient(u), problem.free, problem.force_floor)[0]
            continue                    # the active set changed: another pass
        res, res_abs, _ = _residual(g, problem.free, problem.force_floor)
        exact = exact or res > 0.5 * before
        if res <= opts.tolerance or res_abs <= problem.force_floor:
            rep.iterations, rep.residual = used, res
            return rep
        if used >= opts.max_iterations:
            break
    return StepReport(False, used, res, "the friction forces did not settle: the "
                      f"residual with the live normal forces is {res:.3g} of the force "
                      f"scale after {used} descent iterations")


def _residual(g, free, floor):
    """(max |free residual| / force scale, max |free residual|, the free residual): the
    convergence measure of :func:`newton`, the force scale being the largest force (at
    least ``floor``)."""
    gf = np.where(free, g, 0.0)
    scale = max(float(np.max(np.abs(g))) if g.size else 0.0, floor)
    res_abs = float(np.max(np.abs(gf))) if gf.size else 0.0
    return res_abs / scale, res_abs, gf
