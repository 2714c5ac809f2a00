"""``solve(scene)``: the incremental, implicit micro solve of a scene.

The plate displacement is stepped by :func:`multiscale_tow.stepping.step_through`;
this module says what one step of a filament packing is (predictors, Newton's method
or energy descent, snap-through refinement, coating rupture, the switch to the other
method or linear solver), :mod:`.observables` what a converged increment measures.

>>> from multiscale_tow import Scene, solve
>>> scene = Scene.paper().replace({"tow.semi_axes": [0.1e-3, 0.05e-3],
...                                "loading.increments": 5})
>>> ds = solve(scene)
>>> bool(ds.converged.all()), ds.force.attrs["units"]
(True, 'N/m')
"""
from __future__ import annotations

import sys
import time
import warnings

from dataclasses import replace

import numpy as np

from ..scene import Scene
from ..stepping import CONVERGED, FAILED, HALVE, RESTART, RETRY, Attempt, step_through
from . import observables, snaps
from .diagnose import loose_packing
from .model import Model, build_model
from .newton import NewtonOptions, frozen_descent, newton
from .cell import CellProblem
from .problem import PlateProblem
from .result import DatasetParts, make_parts

__all__ = ["solve", "solve_parts"]

#: what a failed increment keeps of its record: the state is the last converged
#: sub-step, not the increment's strain, so the physics is blanked
_PHYSICS = ("force", "bottom_force", "max_coating_stress", "max_coating_strain", "width",
            "thickness", "volume_fraction", "core_volume_fraction", "stress_xx", "stress_yy",
            "stress_xy", "core_stress_xx", "core_stress_yy", "energy", "symmetry_deviation")


def solve(scene: Scene, *, progress: bool | None = None, model: Model | None = None):
    """Compress the scene's tow and return the result as an ``xarray.Dataset``.

    The plate displacement is applied in ``loading.increments`` equal steps up to
    ``loading.final_strain``; each step is solved by Newton's method
    (``micro.newton``), halving the step on failure up to ``solver.max_cutbacks``
    times. A run that cannot go on stops with ``ds.attrs["status"]`` saying why
    and keeps every increment it computed (the rest are NaN, ``converged = 0``).
    """
    return solve_parts(scene, progress=progress, model=model).to_dataset()


def solve_parts(scene: Scene, *, progress: bool | None = None,
                model: Model | None = None) -> DatasetParts:
    """:func:`solve`, with the result as :class:`~.result.DatasetParts` (plain arrays:
    ``micro.result.write_netcdf`` writes them without importing xarray)."""
    t0 = time.perf_counter()
    kind = _CellSteps if scene.loading.lateral == "periodic" else _PlateSteps
    steps = kind(scene, model or build_model(scene), progress)
    report = step_through(steps.strains, steps, max_cutbacks=scene.solver.max_cutbacks,
                          load_name="strain")
    status, message = report.status, report.message
    if report.failed is not None:
        message = steps.fail(report.failed, report.detail)
    if steps.bar is not None:
        steps.bar.close()
    if status == "failed":
        warnings.warn(f"micro solve failed: {message}", RuntimeWarning, stacklevel=2)
    ds = make_parts(scene, steps.model, steps.strains, steps.records, steps.positions,
                    status=status, message=message, rupture_strain=steps.rupture_strain,
                    wall_time=time.perf_counter() - t0)
    kind = getattr(getattr(steps.prob, "factoriser", None), "kind", "superlu")
    ds.attrs["linear_solver"] = ("pardiso" if kind == "pardiso" else "qdldl"
                                 if steps.fallbacks or kind in ("auto", "qdldl")
                                 else "superlu")
    # increments that the LDLᵀ path could not solve and SuperLU then did (or not)
    ds.attrs["superlu_fallback_increments"] = ",".join(map(str, steps.fallbacks))
    # the increments at which the other method took over (absent: never)
    if steps.switched:
        ds.attrs["method_switch_increment"] = ",".join(map(str, steps.switched))
    ds.attrs["method_switches"] = ",".join(steps.methods)   # e.g. "1:minimise,24:newton"
    ds.attrs["method_used"] = steps.opts.method
    if scene.solver.saddle_escape:
        # the projected steps scaled along a saddle's unstable mode
        ds.attrs["saddle_escapes"] = getattr(getattr(steps.prob, "curvature", None),
                                             "escaped", 0)
    return ds


def _options(scene):
    """The Newton options of the scene's ``solver`` table."""
    s = scene.solver
    if s.linear_solver == "pardiso":
        from . import pardiso
        if not pardiso.available():
            from ..scene import SceneError
            raise SceneError(pardiso.MISSING)
    return NewtonOptions(tolerance=s.tolerance, max_iterations=s.max_iterations,
                         line_search=s.line_search, stability=s.stability, method=s.method,
                         linear_solver=s.linear_solver,
                         projected=s.descent.startswith("projected"),
                         keep_projection=s.descent == "projected_kept",
                         release_residual=s.release_residual,
                         escape=s.saddle_escape)


class _PlateSteps:
    """The plate compression of one scene as :class:`multiscale_tow.stepping.Steps`:
    the state ``u`` (and the problem's plates, rods and friction), the records.

    Snap-throughs: a step in which the plate's work exceeds the stored energy gained
    (by more than ``solver.snap_tolerance`` of the work) crossed a fold, where the
    start's minimum vanished. The branch the packing lands on then depends on where in
    the step the fold was: such a step is halved (``solver.snap_refinement`` times at
    most), so the jump starts within a fixed strain of the fold whatever the increment
    count (counted on every frictionless disordered packing: one gradient per sub-step).
    """

    problem = PlateProblem                   #: the solve state's class
    measure = staticmethod(observables.record)   #: what a converged increment measures

    def __init__(self, scene, model, progress):
        self.scene, self.model = scene, model
        self.prob = prob = self.problem(model)
        self.opts = _options(scene)
        self.linear_solver = self.opts.linear_solver
        n_inc = scene.loading.increments
        self.strains = np.linspace(0.0, scene.loading.final_strain, n_inc + 1)
        self.records = [None] * (n_inc + 1)
        self.positions = (np.full((n_inc + 1, model.n, 2), np.nan)
                          if "positions" in scene.output.fields else None)
        self.u = model.X.ravel().copy()
        prob.apply_prescribed(self.u)
        self.u_prev = self.saved = self.u_saved = self.rep = None
        self.fallbacks = []     # increments retried with SuperLU after the LDLᵀ path failed
        self.switched = []      # increments at which the other method took over
        self.methods = []       # ... and the method that did, "increment:method"
        self.rupture_strain = np.nan
        self.bar = _progress(n_inc, progress)
        self.disordered = _disordered(scene)
        self.snap_tol = scene.solver.snap_tolerance
        self.count_snaps = (self.disordered and prob.friction is None
                            and prob.plate_friction is None)
        self.snap_step = (scene.loading.final_strain / n_inc / 2 ** scene.solver.snap_refinement
                          if scene.solver.snap_refinement > 0 and self.count_snaps else np.inf)
        self.state_done = None   # (energy, force, thickness) of the last converged state
        self.state_before = None  # ... and the one before it, if no snap lies between them
        self.snap_energy = 0.0
        self._begin(0)

    def _begin(self, n):
        """Increment ``n`` starts: its counters."""
        self.n, self.snaps, self.iters = n, 0, 0
        self.tried = {self.opts.method}   # the methods that this increment has failed with

    def predict(self, prev, done, load):
        """Save the state, move the plate to ``load`` and put the predictor's start."""
        prob, u, predictor = self.prob, self.u, self.scene.solver.predictor
        self.saved, self.u_saved = prob.save(), u.copy()
        prob.set_strain(load)
        if predictor == "tangent" and self.n:
            # the first-order continuation of the last minimum (the tangent's response
            # to the plate's motion): descent from there stays on that minimum's
            # branch while it exists, where from the plate's jump alone (constant
            # predictor) it can fall into a neighbouring one
            u_start = u.copy()
            prob.apply_prescribed(u)
            trial = _tangent_start(prob, u_start, u, self.opts)
            if trial is not None:
                prob.apply_prescribed(trial)
                if prob.energy(trial) <= prob.energy(u):
                    u[:] = trial
        elif prev is not None and predictor == "secant" and done > prev:
            step_u = (u - self.u_prev) * ((load - done) / (done - prev))
            if self.disordered:
                # a rearranging packing moves erratically: the extrapolation can push
                # filaments into each other or past a plate or wall (then snapped
                # back deep into their neighbours). Keep it only when it lowers the
                # energy of the start.
                prob.apply_prescribed(u)
                e_const = prob.energy(u)
                trial = u + step_u
                prob.apply_prescribed(trial)
                if prob.energy(trial) <= e_const:
                    u[:] = trial
            else:
                u += step_u

    def solve(self, done, load):
        """One sub-step from the predicted start: Newton's method or energy descent."""
        prob, u, opts = self.prob, self.u, self.opts
        prob.apply_prescribed(u)
        refine = self.state_done is not None and load - done > self.snap_step * (1 + 1e-9)
        run_opts = opts
        if refine and opts.method == "minimise":
            # stop the descent as soon as it falls below the stable path's energy
            run_opts = replace(opts, energy_floor=snaps.energy_floor(
                self.model, prob, self.state_done, self.snap_tol, self.state_before))
        if run_opts.method == "minimise" and not prob.frictionless:
            # descent at frozen normal forces, refrozen until they settle
            rep = frozen_descent(prob, u, run_opts)
        else:
            rep = newton(prob, u, run_opts)
        self.iters += rep.iterations
        self.rep = rep
        # energy, plate force and thickness of the converged state: the snap test
        # and the bookkeeping of an accepted step use the same evaluation
        state = (observables.plate_state(self.model, prob, u)
                 if rep.converged and self.count_snaps else None)
        if rep.snapped or (rep.converged and refine and snaps.snapped(
                self.state_done, state, self.snap_tol, self.state_before)):
            self._restore()
            return Attempt(HALVE)
        if (rep.converged and opts.method == "newton" and rep.negative_eigenvalues > 0
                and _switch_method(prob, opts, self.tried)):
            # Newton's method converged to an unstable equilibrium (a saddle of the
            # energy). A quasi-static path passes only through stable ones: energy
            # descent from the last stable state finds the minimum the packing
            # settles in at this load (Newton's path would go on from the saddle
            # along a branch the tow cannot follow). Recorded like a stall.
            self._restore()
            self._switch()
            return Attempt(RESTART)
        if rep.converged:
            return self._accept(done, load, state)
        self._restore()
        return Attempt(FAILED, message=rep.message)

    def _restore(self):
        self.u[:] = self.u_saved
        self.prob.restore(self.saved)

    def _accept(self, done, load, state):
        """A converged sub-step: coating rupture, snap counting, friction commits."""
        scene, model, prob, u = self.scene, self.model, self.prob, self.u
        broken = _rupture(scene, model, prob, u)
        if broken is not None and np.isnan(self.rupture_strain):
            self.rupture_strain = _rupture_strain(scene, model, prob, self.u_saved, u,
                                                  done, load)
        if broken is not None and scene.coating.on_rupture == "break":
            prob.rods = prob.rods.take(~broken)
            u[:] = self.u_saved
            prob.restore(self.saved[:2] + (prob.rods,) + self.saved[3:])
            return Attempt(RETRY)  # re-solve the same step without the broken rods
        if self.count_snaps:
            self._count_snap(state)
        self.u_prev = self.u_saved
        if prob.friction is not None:
            x_now = u.reshape(-1, 2)
            prob.friction.commit(prob.pairs(x_now), x_now)
        if prob.plate_friction is not None:
            prob.commit_plate_friction(u)
        # on_rupture = "stop"
        stop = f"coating ruptured at strain {load:.4g}" if broken is not None else ""
        return Attempt(CONVERGED, stop=stop)

    def _count_snap(self, state):
        """Count a snap-through into ``state`` and keep it as the last converged one."""
        last = before = self.state_done
        if last is not None:
            released = snaps.released(last, state, self.state_before)
            if released > self.snap_tol * snaps.work(last, state, self.state_before):
                self.snaps += 1
                self.snap_energy += released
                before = None            # a jump: no smooth curve through it
        self.state_before, self.state_done = before, state

    def rescue(self, n):
        """Cut-backs ran out: SuperLU after the LDLᵀ path, else the other method."""
        if _fall_back(self.prob, self.opts):
            # the LDLᵀ path failed: retry the increment with SuperLU (other
            # ordering and rounding) before giving up
            self.opts = replace(self.opts, linear_solver="superlu")
            self.fallbacks.append(n)
            return True
        if _switch_method(self.prob, self.opts, self.tried):
            # Newton's method stalls on loose packings (an indefinite tangent,
            # contacts that come and go): energy descent from here on, recorded.
            # Descent can stall too (a near-free filament on a belt rod at its kink:
            # the energy is flat, the residual stays just above the tolerance), where
            # Newton's method, driving the residual, then solves the increment
            self._switch()
            return True
        return False

    def _switch(self):
        self.opts = _other_method(self.scene, self.opts, self.tried, self.n,
                                  self.switched, self.methods)

    def record(self, inc):
        """A converged increment: its record, positions, progress; a stop requested."""
        rec = self.measure(self.model, self.prob, self.u, self.rep, self.iters,
                           inc.substeps, inc.cutbacks, converged=True)
        rec["snap_throughs"] = self.snaps
        rec["snap_dissipation"] = self.snap_energy
        self.records[inc.index] = rec
        if self.opts.linear_solver != self.linear_solver:
            # SuperLU took over that increment only: the next goes back to the LDLᵀ
            self.opts = replace(self.opts, linear_solver=self.linear_solver)
        if self.positions is not None:
            self.positions[inc.index] = self.u.reshape(-1, 2)
        if self.bar is not None:
            self.bar.update(1)
        self._begin(inc.index + 1)
        return _requested_stop(self.scene, rec)

    def fail(self, inc, detail):
        """The increment given up: its record keeps the diagnostics, not the physics;
        returns the message (a diagnosis of the packing first, if it has one)."""
        why = loose_packing(self.model, self.prob, self.u) if self.disordered else ""
        rec = self.measure(self.model, self.prob, self.u, self.rep, self.iters,
                           inc.substeps, inc.cutbacks, converged=False)
        for key in _PHYSICS:
            rec[key] = np.nan
        self.records[inc.index] = rec
        return f"{why}; {detail}" if why else detail


class _CellSteps(_PlateSteps):
    """The deformation path of a periodic cell (:mod:`.cell`) as stepping steps: at
    each load the box moves and the centres with it (the affine map is the
    predictor), then the packing relaxes; no snap-through refinement (its test is
    the plate's work)."""

    problem = CellProblem
    measure = staticmethod(observables.cell_record)

    def __init__(self, scene, model, progress):
        super().__init__(scene, model, progress)
        self.count_snaps, self.snap_step = False, np.inf

    def predict(self, prev, done, load):
        prob, u = self.prob, self.u
        self.saved, self.u_saved = prob.save(), u.copy()
        prob.set_strain(load)
        u[:] = prob.affine(u, done, load)


def _tangent_start(prob, u0, u1, opts):
    """``u1`` (``u0`` with the plate's new position prescribed) plus the free dofs'
    linearised response, ``K_ff du = −K_fp (u1 − u0)``, with ``K`` at ``u0`` (the
    coupling by a directional difference of the gradient). None where the tangent is
    not positive definite (no continuation to follow) or there is nothing to move."""
    free = prob.free
    dp = u1 - u0
    if not free.any() or not np.any(dp):
        return None
    symmetric = getattr(prob, "symmetric", True)
    _, _, K = prob.evaluate(u0, energy=False, upper=symmetric)
    eps = 1e-3
    b = (prob.gradient(u0 + eps * dp) - prob.gradient(u0)) / eps
    factor = getattr(prob, "factoriser", None)
    if factor is None:
        return None
    lu, nneg = factor(K, opts.stability_shift * prob.stiffness_scale, symmetric)
    if lu is None or nneg != 0:
        return None
    perm = prob.ordering
    du = np.zeros_like(u0)
    du[perm] = lu.solve(-np.where(free, b, 0.0)[perm])
    du[~free] = 0.0
    return u1 + du if np.all(np.isfinite(du)) else None


def _fall_back(prob, opts):
    """True when the increment was solved with qdldl or PARDISO (so SuperLU is left to
    try)."""
    factor = getattr(prob, "factoriser", None)
    return (opts.linear_solver != "superlu" and factor is not None
            and factor.kind in ("auto", "qdldl", "pardiso"))


#: iterations of energy descent when it takes over: a rearranging packing (a snap-through,
#: the plate force dropping from 58 to 13 N/m in one increment at Vf0 0.70) needed 146,
#: and descent converges only linearly near the end; 100 ran out, then both methods
#: failed the increment
DESCENT_ITERATIONS = 400


def _switch_method(prob, opts, tried=()):
    """True when one method failed an increment on a disordered packing (random, from a
    file, or wavy contacts) and the other (Newton's method or energy descent) has not
    tried it yet (with friction the descent is :func:`.newton.frozen_descent`); not on a
    lattice, where a failure is the paper's mechanism and must stay visible."""
    other = "minimise" if opts.method == "newton" else "newton"
    return _disordered(prob.model.scene) and other not in tried


def _other_method(scene, opts, tried, n, switched, methods):
    """The options with the other method (descent gets ``DESCENT_ITERATIONS``), the
    switch at increment ``n`` recorded in ``tried``, ``switched`` and ``methods``."""
    other = "minimise" if opts.method == "newton" else "newton"
    iters_other = scene.solver.max_iterations
    if other == "minimise":
        iters_other = max(DESCENT_ITERATIONS, 16 * iters_other)
    tried.add(other)
    switched.append(n)
    methods.append(f"{n}:{other}")
    return replace(opts, method=other, max_iterations=iters_other)


def _disordered(scene):
    """A random packing, one from a file, or wavy contacts (not a stick-bonded lattice)."""
    t = scene.tow
    return t.packing == "random" or bool(t.filaments) or scene.contact.law == "wavy"


def _rupture(scene, model, prob, u):
    """Rods whose stress exceeds ``coating.strength`` (a mask), or None."""
    strength = scene.coating.strength
    if strength <= 0 or not prob.rods.size:
        return None
    eps = model.rod_terms(prob.rods, u.reshape(-1, 2))[5]
    over = scene.coating.modulus * eps > strength
    return over if over.any() else None


def _rupture_strain(scene, model, prob, u0, u1, t0, t1):
    """Strain where the largest coating stress reaches the strength: linear
    interpolation between the last state below it (u0 at t0) and the first above."""
    E = scene.coating.modulus
    s0 = E * max(float(model.rod_terms(prob.rods, u0.reshape(-1, 2))[5].max()), 0.0)
    s1 = E * float(model.rod_terms(prob.rods, u1.reshape(-1, 2))[5].max())
    if not s1 > s0 or t1 <= t0:
        return t1
    return float(t0 + (scene.coating.strength - s0) / (s1 - s0) * (t1 - t0))


def _requested_stop(scene, rec):
    lim = scene.loading.stop_at_coating_stress
    if lim > 0 and rec["max_coating_stress"] >= lim:
        return f"max coating stress reached loading.stop_at_coating_stress = {lim:g} Pa"
    lim = scene.loading.stop_at_force
    if lim > 0 and rec["force"] >= lim:
        return f"force reached loading.stop_at_force = {lim:g} N/m"
    return ""


def _progress(total, progress):
    if progress is None:
        progress = sys.stderr.isatty()
    if not progress:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total + 1, desc="increments", unit="inc", leave=False)
