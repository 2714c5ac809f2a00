"""Newton's method and energy descent for one equilibrium of a non-smooth, possibly
indefinite energy, at a load the caller has already applied.

This module knows no physics, and no load stepping (the increments, predictors and
cut-backs are :mod:`multiscale_tow.stepping`'s; the problem's own method, e.g.
``PlateProblem.set_strain``, applies a load before :func:`newton` is called). A
*problem* supplies

* ``evaluate(u, energy=True, upper=False)``: energy, gradient (all dofs) and tangent
  (all dofs, prescribed rows and columns replaced by a positive diagonal), in the
  order ``ordering`` (an attribute: the tangent's row i is dof ``ordering[i]``);
* ``energy(u)``: the energy alone (line search); ``gradient(u)``: the gradient alone;
* ``free``: boolean mask of the free dofs;
* ``update_constraints(u, g, release)``: update an active set (plate contact),
  writing prescribed values into ``u``; returns True when it changed;
* ``force_floor`` (the round-off of a force), ``stiffness_scale`` and ``length``
  (a stiffness and a length of the problem: the shift's and the step cap's units);
* optionally ``step_limit(u, du)`` (the largest fraction of a step before a
  constraint is passed), ``projected_tangent(u)`` (energy descent's positive
  semidefinite tangent), ``symmetric``, ``upper``, ``frictionless``, a
  ``factoriser`` and a kept ``curvature`` direction (:mod:`.linalg`);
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

  With ``escape`` (``solver.saddle_escape``, off by default) the projected step is
  also scaled along the packing's unstable mode (``_Curvature.escape``). A packing
  that leaves a saddle does so along a mode where ``vᵀ K v = μ vᵀ Kp v`` with ``μ``
  a few hundredths below zero; the projected step grows only by ``1 + |μ|`` an
  iteration there, so each escape took tens of iterations (measured on a
  1,000-filament cell: in 438 of its 1,273 iterations the energy released grew from
  one iteration to the next, by 5–20 %, until the packing fell into the next
  minimum). One power iteration from the kept direction finds the mode; dividing the
  step's component along it by ``|μ|`` (at most 100×) is the step of ``Kp`` with its
  curvature there replaced by ``|vᵀ K v|``, still a descent. Measured: a third fewer
  iterations on cells of 1,000 and 4,000 filaments, a twelfth on the default
  design's die tows, other minima at 30 % strain (a path change, like any other).

On the paper scene with the default stick stiffness both give the same force at
4.3 % strain to 5 digits. On the literal paper model (no stick stiffness, a
mechanism) neither converges reliably: Newton stalls at the bifurcations of the
symmetric path from ~0.2 % strain, the descent stalls at saddles; the run then
stops with a message.

The shift changes the path to the solution, never the solution: convergence is
judged on the unshifted residual.

The active set (plates and walls, ``update_constraints``) adds a filament as soon as
it passes a plate; one that a plate pulls is released at convergence, and with
``release_residual`` (``solver.release_residual``, default 1e-2) already once the
residual is below that fraction of the force scale: the iteration then goes on to the
equilibrium of the new active set instead of converging on the old one first and
starting again. The converged state meets the same conditions either way (the release
test at convergence still runs). Measured on the default design's die packings of
about 250 filaments (seeds 0-2): 780 / 762 / 557 iterations against 837 / 950 / 617,
the same forces at 5 / 10 / 20 / 30 % strain to 6 digits; at about 1,000 filaments 16-25 %
fewer iterations, where two seeds of three end in other minima at 30 % (+14 % and −5 % force):
the path sensitivity of such packings (``micro --sensitivity``).

The factorisation of a symmetric tangent is ``K = L D Lᵀ`` without pivoting, so by
Sylvester's law of inertia the negative entries of ``D`` count the negative
eigenvalues of K on the free dofs; at every converged state that count is reported
(``negative_eigenvalues``). The factorisers (``solver.linear_solver``: qdldl with a
kept symbolic analysis, or SuperLU), the inertia and the kept direction of negative
curvature are in :mod:`.linalg`.

A problem whose forces are a potential's gradient only while some of its parameters
are held fixed (Coulomb friction: the slip limits μN) supplies ``freeze(u)`` and
``thaw()``; :func:`frozen_descent` then descends with them frozen at the current state,
updates them and descends again until the residual with the live parameters passes
(a fixed point).

A solve that fails says so (:class:`StepReport`: ``converged``, ``message``); the
caller's load stepping then retries with half the load step, up to
``solver.max_cutbacks`` halvings, and after that stops the path with a message,
keeping everything computed so far.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import kernels
from .linalg import Factoriser, _Curvature

__all__ = ["NewtonOptions", "StepReport", "newton", "frozen_descent"]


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
    release_residual: float = 0.0  # below this residual the active set also releases (0: at convergence only)
    escape: bool = False           # projected: scale the step along the unstable mode (saddle escape)


@dataclass
class StepReport:
    converged: bool
    iterations: int
    residual: float                  # max |free residual| / force scale
    message: str = ""
    negative_eigenvalues: int = -1   # −1: not computed
    energy: float = np.nan
    snapped: bool = False            # minimise: the energy fell below ``energy_floor``


def newton(problem, u, opts: NewtonOptions) -> StepReport:
    """Solve the current load step from ``u`` (modified in place).

    ``method = "minimise"`` descends the energy; ``"newton"`` drives the residual to
    zero (any equilibrium). Returns a ``StepReport``; ``converged`` is never set
    without the residual test passing.
    """
    run = _Iteration(problem, u, opts)
    for it in range(1, opts.max_iterations + 1):
        report = run.convergence(it)
        if report is _AGAIN:
            continue
        if report is not None:
            return report
        step = run.descent_step()
        if step is None:
            return StepReport(False, it, run.res, "the tangent could not be factorised "
                              "by any shift")
        scaled = run.scaled_step(step)
        if scaled is None:
            return StepReport(False, it, run.res, "the linear solve returned NaN")
        run.line_search(*scaled)
    return StepReport(False, opts.max_iterations, run.res,
                      f"no convergence in {opts.max_iterations} Newton iterations "
                      f"(residual {run.res:.3g} of the force scale)")


#: :meth:`_Iteration.convergence`: the active set changed where the residual passed;
#: the iteration starts again at the new state
_AGAIN = object()


class _Iteration:
    """One call of :func:`newton`: the iterate's evaluation (energy, gradient, tangent)
    and what the globalisation carries from one iteration to the next (the shift λ, the
    merits of the non-monotone line search, the projected descent's memory)."""

    def __init__(self, problem, u, opts):
        self.problem, self.u, self.opts = problem, u, opts
        self.k = problem.stiffness_scale
        self.shift = opts.shift0
        factor = getattr(problem, "factoriser", None)
        if factor is None or factor.requested != opts.linear_solver:
            factor = problem.factoriser = Factoriser(opts.linear_solver)
        self.factor = factor
        self.symmetric = getattr(problem, "symmetric", True)
        self.need_energy = opts.method == "minimise"
        # a problem whose symmetric tangent also comes as its upper triangle says so
        # (the upper triangle is all the LDLᵀ needs; SuperLU gets the whole matrix)
        self.upper = getattr(problem, "upper", getattr(problem, "symmetric", False))
        # (the projection needs a symmetric problem: frictionless, or friction frozen)
        self.project = (getattr(problem, "projected_tangent", None)
                        if getattr(problem, "symmetric", False) else None)
        self.take(u)
        # minimise, projected: the residual at which the exact tangent was last found
        # indefinite (0: not yet in this increment)
        self.indefinite_at = 0.0
        # (not with friction: on the literal lattice held by friction alone the
        # shortcut led the frozen descent to another equilibrium, at half the plate
        # force)
        self.shortcut = opts.keep_projection and getattr(problem, "frictionless", False)
        # minimise, projected, qdldl on the upper tangent: the kept direction of
        # negative curvature of the exact tangent (``_Curvature``), carried from one
        # increment to the next on the problem
        self.curvature = None
        if (KEEP_CURVATURE and self.need_energy and opts.projected and not self.shortcut
                and self.project is not None and self.upper and factor.kind != "superlu"):
            curvature = getattr(problem, "curvature", None)
            if curvature is None:
                curvature = problem.curvature = _Curvature(problem.stiffness_scale)
            curvature.escape_on = opts.escape
            self.curvature = curvature
        self.res = np.inf
        self.history = []      # merits of the last iterations (non-monotone line search)

    def evaluate(self, v):
        """Energy (minimise), gradient and tangent at ``v``."""
        if self.upper:
            return self.problem.evaluate(v, energy=self.need_energy, upper=True)
        return self.problem.evaluate(v, energy=self.need_energy)

    def take(self, v):
        """Make the evaluation at ``v`` the iterate's."""
        self.energy, self.g, self.K = self.evaluate(v)

    def convergence(self, it):
        """The active set, then the convergence test at the iterate: a finished
        ``StepReport``, ``_AGAIN`` (released constraints changed the state), or None
        (take a step)."""
        problem, opts, u = self.problem, self.opts, self.u
        if opts.release_residual > 0:
            # near an equilibrium the constraints that pull are let go already: the
            # descent then goes on from here to the equilibrium of the new active set,
            # instead of converging on the old one first and starting again
            early = _residual(self.g, problem.free, problem.force_floor)[0]
            if (opts.tolerance < early <= opts.release_residual
                    and problem.update_constraints(u, self.g, release=True)):
                self.take(u)
        if problem.update_constraints(u, self.g, release=False):
            self.take(u)
        free = self.free = problem.free
        res, res_abs, self.gf = _residual(self.g, free, problem.force_floor)
        self.res = res
        if not np.isfinite(res):
            return StepReport(False, it, res, "the residual is not finite (NaN or inf)")
        # the floor is the round-off of the force sums (problem.force_floor)
        if res <= opts.tolerance or res_abs <= problem.force_floor:
            if problem.update_constraints(u, self.g, release=True):
                self.take(u)
                return _AGAIN
            report = StepReport(True, it - 1, res,
                                energy=self.energy if self.need_energy else np.nan)
            if opts.stability and free.any():
                report.negative_eigenvalues = self.factor(
                    self.K, opts.stability_shift * self.k, self.symmetric)[1]
            return report
        if not free.any():
            return StepReport(True, it - 1, res)
        if self.need_energy and self.energy < opts.energy_floor:
            # below the energy that a stable path can reach at this load: the start's
            # minimum has vanished and the packing snaps through (the caller refines)
            return StepReport(False, it, res, "snap-through (energy below the stable "
                              "path's)", energy=self.energy, snapped=True)
        return None

    def descent_step(self):
        """The step in the tangent's order: the shifted tangent's (λ grown until it
        factorises, and for the descent until it is definite), or the projected
        tangent's where the exact one is indefinite; None where no shift serves."""
        problem, opts, u = self.problem, self.opts, self.u
        projected = False
        step = None
        if (self.shortcut and self.indefinite_at > 0
                and self.res > REPROJECT_RESIDUAL * self.indefinite_at):
            # the exact tangent was indefinite earlier in this increment, and the
            # residual has not fallen tenfold since: it is not factorised again only to
            # be replaced (measured on random tows of 5K filaments: 1.93 factorisations
            # an iteration without, 1.38 with; 7 % more iterations, 7 % less time)
            self.K, projected = self.project(u), True
        elif self.curvature is not None and self.curvature.v is not None:
            # the exact tangent was indefinite at the last iteration: where a kept
            # direction still has negative curvature, the projected step is the one
            # the loop below would take, found with one factorisation instead of two
            step, self.K, projected = self.curvature.step(
                self.factor, self.K, self.project(u), self.shift * self.k,
                -self.gf[problem.ordering], problem.ordering)
        if step is not None:
            return step
        exact = self.K
        for _ in range(30):
            lu, nneg = self.factor(self.K, self.shift * self.k, self.symmetric)
            if lu is not None and (nneg == 0 or (opts.method == "newton" and nneg >= 0)):
                break
            if (self.need_energy and opts.projected and not projected
                    and self.project is not None):
                # indefinite: the element-wise positive part of the tangent gives a
                # Newton-like descent step, where a shift large enough to make the
                # whole tangent definite damps the soft modes to a crawl
                if self.curvature is not None and nneg > 0:
                    self.curvature.start(lu, problem.ordering)
                self.K, projected, self.indefinite_at = self.project(u), True, self.res
                continue
            self.shift = max(self.shift * 10, 1e-8)
        else:
            return None
        if self.curvature is not None and not projected:
            self.curvature.v = None
        rhs = -self.gf[problem.ordering]
        step = lu.solve(rhs)
        if projected and self.curvature is not None and self.curvature.v is not None:
            step = self.curvature._counted(self.curvature.escape(
                lu, exact, self.K, self.shift * self.k, rhs, step,
                self.curvature.v[problem.ordering]), step)
        return step

    def scaled_step(self, step):
        """``(du, shrink)``: the step in dof order, zero on the prescribed dofs, capped
        at ``max_step`` per dof and stopped where a filament reaches a plate (``shrink``
        the factor applied); None where the step is not finite."""
        problem = self.problem
        perm = problem.ordering
        du = np.empty_like(self.gf)
        du[perm] = step
        du[~self.free] = 0.0
        if not np.all(np.isfinite(du)):
            return None
        big = np.max(np.abs(du))
        cap = self.opts.max_step * problem.length
        shrink = min(1.0, cap / big) if big > 0 else 1.0
        du *= shrink
        limit = getattr(problem, "step_limit", None)
        if limit is not None:
            # stop the step where a free filament reaches a plate: it joins the active
            # set there instead of being snapped back from deep past the plate
            alpha = limit(self.u, du)
            if alpha < 1.0:
                du *= alpha
                shrink *= alpha
        return du, shrink

    def line_search(self, du, shrink):
        """Move the iterate along ``du``: the full step where its merit passes the
        non-monotone Armijo test (its evaluation reused), else the first of the halved
        steps that passes the monotone one; where none does, λ grows and the iterate
        stays."""
        problem, opts, u, free = self.problem, self.opts, self.u, self.free
        if opts.method == "minimise":
            slope = float(np.add.reduce(self.g * du))
            merit0 = self.energy
        else:
            merit0 = 0.5 * float(np.add.reduce(self.gf * self.gf))
            slope = -2 * merit0 * shrink
        self.history = (self.history + [merit0])[-opts.nonmonotone:]
        ref = max(self.history)
        # the full step is tried with a complete evaluation, reused when accepted
        trial = u + du
        e_t, g_t, K_t = self.evaluate(trial)
        merit_t = (e_t if self.need_energy
                   else 0.5 * float(np.sum(np.where(free, g_t, 0.0) ** 2)))
        if not opts.line_search or merit_t <= ref + 1e-4 * slope + 1e-14 * abs(merit0):
            u[:] = trial
            self.energy, self.g, self.K = e_t, g_t, K_t
            self.shift = max(self.shift / 10, opts.shift0)
            return
        alpha = 0.5
        for _ in range(30):
            trial = u + alpha * du
            if self.need_energy:
                merit_t = problem.energy(trial)
            else:
                merit_t = 0.5 * float(np.sum(np.where(free, problem.gradient(trial), 0.0) ** 2))
            if merit_t <= merit0 + 1e-4 * alpha * slope + 1e-14 * abs(merit0):
                break
            alpha *= 0.5
        else:
            self.shift = max(self.shift * 10, 1e-6)
            return
        u += alpha * du
        self.take(u)


#: energy descent with the projection: order the two factorisations by a kept
#: direction of negative curvature (``_Curvature``); off, the exact tangent is always
#: factorised first (the same steps, one factorisation more where it is indefinite)
KEEP_CURVATURE = True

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
    if kernels.compiled() and g.size:
        gf = np.empty_like(g)
        scale, res_abs = kernels._residual(g, free, gf)
        scale = max(scale, floor)
        return res_abs / scale, res_abs, gf
    gf = np.where(free, g, 0.0)
    scale = max(float(np.max(np.abs(g))) if g.size else 0.0, floor)
    res_abs = float(np.max(np.abs(gf))) if gf.size else 0.0
    return res_abs / scale, res_abs, gf
