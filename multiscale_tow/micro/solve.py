"""``solve(scene)``: the incremental, implicit micro solve of a scene.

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

from .. import packing
from ..scene import Scene
from .model import Model, build_model
from .newton import NewtonOptions, frozen_descent, newton
from .problem import PlateProblem
from .result import DatasetParts, make_parts

__all__ = ["solve", "solve_parts", "sensitivity"]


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
    model = model or build_model(scene)
    prob = PlateProblem(model)
    opts = NewtonOptions(tolerance=scene.solver.tolerance,
                         max_iterations=scene.solver.max_iterations,
                         line_search=scene.solver.line_search,
                         stability=scene.solver.stability,
                         method=scene.solver.method,
                         linear_solver=scene.solver.linear_solver,
                         projected=scene.solver.descent.startswith("projected"),
                         keep_projection=scene.solver.descent == "projected_kept")
    linear_solver = opts.linear_solver
    n_inc = scene.loading.increments
    strains = np.linspace(0.0, scene.loading.final_strain, n_inc + 1)
    want_pos = "positions" in scene.output.fields
    records = [None] * (n_inc + 1)
    positions = np.full((n_inc + 1, model.n, 2), np.nan) if want_pos else None
    u = model.X.ravel().copy()
    prob.apply_prescribed(u)

    status, message = "completed", "all increments converged"
    fallbacks = []          # increments retried with SuperLU after the LDLᵀ path failed
    switched = []           # increments at which the other method took over
    methods = []            # ... and the method that did, "increment:method"
    rupture_strain = np.nan
    bar = _progress(n_inc, progress)
    u_prev, t_prev = None, None
    disordered = _disordered(scene)
    # snap-throughs: a step in which the plate's work exceeds the stored energy gained
    # (by more than solver.snap_tolerance of the work) crossed a fold, where the start's
    # minimum vanished. The branch the packing lands on then depends on where in the step
    # the fold was: such a step is halved (solver.snap_refinement times at most), so the
    # jump starts within a fixed strain of the fold whatever the increment count
    # (counted on every frictionless disordered packing: one gradient per sub-step)
    snap_tol = scene.solver.snap_tolerance
    count_snaps = disordered and prob.friction is None and prob.plate_friction is None
    snap_step = (scene.loading.final_strain / n_inc / 2 ** scene.solver.snap_refinement
                 if scene.solver.snap_refinement > 0 and count_snaps else np.inf)
    state_done = None        # (energy, force, thickness) of the last converged state
    state_before = None      # ... and the one before it, if no snap lies between them
    snap_energy = 0.0
    t_done = 0.0
    for n, target in enumerate(strains):
        sub, cut = 0, 0
        snaps = 0
        tried = {opts.method}   # the methods that this increment has failed with
        step = target - t_done
        iters = 0
        failed = None
        while True:
            t_try = min(t_done + step, target) if n else 0.0
            saved, u_saved = prob.save(), u.copy()
            prob.set_strain(t_try)
            if scene.solver.predictor == "tangent" and n:
                # the first-order continuation of the last minimum (the tangent's response
                # to the plate's motion): descent from there stays on that minimum's
                # branch while it exists, where from the plate's jump alone (constant
                # predictor) it can fall into a neighbouring one
                u_start = u.copy()
                prob.apply_prescribed(u)
                trial = _tangent_start(prob, u_start, u, opts)
                if trial is not None:
                    prob.apply_prescribed(trial)
                    if prob.energy(trial) <= prob.energy(u):
                        u[:] = trial
            elif u_prev is not None and scene.solver.predictor == "secant" and t_done > t_prev:
                step_u = (u - u_prev) * ((t_try - t_done) / (t_done - t_prev))
                if disordered:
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
            prob.apply_prescribed(u)
            refine = state_done is not None and t_try - t_done > snap_step * (1 + 1e-9)
            run_opts = opts
            if refine and opts.method == "minimise":
                # stop the descent as soon as it falls below the stable path's energy
                run_opts = replace(opts, energy_floor=_energy_floor(
                    model, prob, state_done, snap_tol, state_before))
            if run_opts.method == "minimise" and not prob.frictionless:
                # descent at frozen normal forces, refrozen until they settle
                rep = frozen_descent(prob, u, run_opts)
            else:
                rep = newton(prob, u, run_opts)
            iters += rep.iterations
            # energy, plate force and thickness of the converged state: the snap test
            # below and the bookkeeping of an accepted step use the same evaluation
            state = _plate_state(model, prob, u) if rep.converged and count_snaps else None
            if rep.snapped or (rep.converged and refine and _snapped(
                    state_done, state, snap_tol, state_before)):
                u[:] = u_saved
                prob.restore(saved)
                step = (t_try - t_done) / 2
                continue
            if (rep.converged and opts.method == "newton" and rep.negative_eigenvalues > 0
                    and _switch_method(prob, opts, tried)):
                # Newton's method converged to an unstable equilibrium (a saddle of the
                # energy). A quasi-static path passes only through stable ones: energy
                # descent from the last stable state finds the minimum the packing
                # settles in at this load (Newton's path would go on from the saddle
                # along a branch the tow cannot follow). Recorded like a stall.
                u[:] = u_saved
                prob.restore(saved)
                opts = _other_method(scene, opts, tried, n, switched, methods)
                cut, step = 0, target - t_done
                continue
            if rep.converged:
                broken = _rupture(scene, model, prob, u)
                if broken is not None and np.isnan(rupture_strain):
                    rupture_strain = _rupture_strain(scene, model, prob, u_saved, u,
                                                     t_done, t_try)
                if broken is not None and scene.coating.on_rupture == "break":
                    prob.rods = prob.rods.take(~broken)
                    u[:] = u_saved
                    prob.restore(saved[:2] + (prob.rods,) + saved[3:])
                    continue  # re-solve the same step without the broken rods
                if count_snaps:
                    before = state_done
                    if state_done is not None:
                        released = _released(state_done, state, state_before)
                        if released > snap_tol * _work(state_done, state, state_before):
                            snaps += 1
                            snap_energy += released
                            before = None            # a jump: no smooth curve through it
                    state_before, state_done = before, state
                u_prev, t_prev, t_done = u_saved, t_done, t_try
                if prob.friction is not None:
                    x_now = u.reshape(-1, 2)
                    prob.friction.commit(prob.pairs(x_now), x_now)
                if prob.plate_friction is not None:
                    prob.commit_plate_friction(u)
                sub += 1
                if broken is not None:   # on_rupture = "stop"
                    failed = ("stopped", f"coating ruptured at strain {t_try:.4g}")
                if t_done >= target - 1e-15 or failed:
                    break
                step = min(2 * step, target - t_done)
                continue
            u[:] = u_saved
            prob.restore(saved)
            cut += 1
            if (cut > scene.solver.max_cutbacks or n == 0) and _fall_back(prob, opts):
                # the LDLᵀ path failed: retry the increment with SuperLU (other
                # ordering and rounding) before giving up
                opts = replace(opts, linear_solver="superlu")
                fallbacks.append(n)
                cut, step = 0, target - t_done
                continue
            if (cut > scene.solver.max_cutbacks or n == 0) and _switch_method(prob, opts,
                                                                              tried):
                # Newton's method stalls on loose packings (an indefinite tangent,
                # contacts that come and go): energy descent from here on, recorded.
                # Descent can stall too (a near-free filament on a belt rod at its kink:
                # the energy is flat, the residual stays just above the tolerance), where
                # Newton's method, driving the residual, then solves the increment
                opts = _other_method(scene, opts, tried, n, switched, methods)
                cut, step = 0, target - t_done
                continue
            if cut > scene.solver.max_cutbacks or n == 0:
                detail = (f"increment {n} (strain {target:.4g}) did not converge after "
                          f"{cut - 1} cut-backs: {rep.message}")
                why = loose_packing(model, prob, u) if disordered else ""
                failed = ("failed", f"{why}; {detail}" if why else detail)
                break
            step /= 2
        if failed and failed[0] == "failed":
            rec = _record(model, prob, u, rep, iters, sub, cut, converged=False)
            # the state kept is the last converged sub-step, not this increment's strain:
            # keep the diagnostics, blank the physics
            for key in ("force", "bottom_force", "max_coating_stress", "max_coating_strain",
                        "width", "thickness", "volume_fraction", "core_volume_fraction",
                        "stress_xx", "stress_yy",
                        "stress_xy", "core_stress_xx", "core_stress_yy", "energy",
                        "symmetry_deviation"):
                rec[key] = np.nan
            records[n] = rec
            status, message = failed
            break
        records[n] = _record(model, prob, u, rep, iters, sub, cut, converged=True)
        records[n]["snap_throughs"] = snaps
        records[n]["snap_dissipation"] = snap_energy
        if opts.linear_solver != linear_solver:
            # SuperLU took over that increment only: the next goes back to the LDLᵀ
            opts = replace(opts, linear_solver=linear_solver)
        if want_pos:
            positions[n] = u.reshape(-1, 2)
        if bar is not None:
            bar.update(1)
        stop = failed[1] if failed else _requested_stop(scene, records[n])
        if stop:
            status, message = "stopped", stop
            break
    if bar is not None:
        bar.close()
    if status == "failed":
        warnings.warn(f"micro solve failed: {message}", RuntimeWarning, stacklevel=2)
    ds = make_parts(scene, model, strains, records, positions,
                    status=status, message=message, rupture_strain=rupture_strain,
                    wall_time=time.perf_counter() - t0)
    kind = getattr(getattr(prob, "factoriser", None), "kind", "superlu")
    ds.attrs["linear_solver"] = ("qdldl" if fallbacks or kind in ("auto", "qdldl")
                                 else "superlu")
    # increments that the LDLᵀ path could not solve and SuperLU then did (or not)
    ds.attrs["superlu_fallback_increments"] = ",".join(map(str, fallbacks))
    # the increment from which energy descent replaced Newton's method ("" = never)
    ds.attrs["method_switch_increment"] = ",".join(map(str, switched))
    ds.attrs["method_switches"] = ",".join(methods)     # e.g. "1:minimise,24:newton"
    ds.attrs["method_used"] = opts.method
    return ds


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


def _plate_state(model, prob, u):
    """(stored energy [J/m], plate force [N/m], thickness [m]) of the full tow at ``u``."""
    x = u.reshape(-1, 2)
    energy, blocks = model.element_terms(x, prob.pairs(x), prob.rods, tangent=False)
    g = model.gradient(blocks).reshape(-1, 2)
    share = 4.0 if model.quarter else 1.0
    return share * energy, _plate_force(model, prob, g), _thickness(model, prob)


def _plate_force(model, prob, g):
    """Compressive plate force [N/m] of the full tow from the gradient (N, 2)."""
    return -float(g[prob.on_top, 1].sum()) * (2.0 if model.quarter else 1.0)


def _thickness(model, prob):
    return 2 * prob.top if model.quarter else prob.top - prob.bottom


def _work(s0, s1, before=None):
    """The plates' work [J/m] from state s0 to s1: the integral of the plate force
    over the approach, of the parabola through ``before``, s0 and s1 (error O(h⁴):
    a compacting tow's force can double over a 1 % step, where the trapezoidal rule's
    O(h³) error reads as a few per cent of dissipation), or trapezoidal without
    ``before``."""
    h1 = s0[2] - s1[2]
    if before is None or not before[2] > s0[2]:
        return 0.5 * (s0[1] + s1[1]) * h1
    h0 = before[2] - s0[2]
    return h1 * (-before[1] * h1 * h1 / (6 * h0 * (h0 + h1))
                 + s0[1] * (3 * h0 + h1) / (6 * h0)
                 + s1[1] * (3 * h0 + 2 * h1) / (6 * (h0 + h1)))


def _released(s0, s1, before=None):
    """Plate work minus the stored energy gained [J/m]: what a step dissipated."""
    return _work(s0, s1, before) - (s1[0] - s0[0])


def _snapped(s0, s1, tol, before=None):
    """True when the converged step from state ``s0`` to ``s1`` released more than
    ``tol`` of the plate work (or any energy while the plate does next to none)."""
    return (_released(s0, s1, before)
            > tol * max(abs(_work(s0, s1, before)), 1e-9 * abs(s1[0])))


def _energy_floor(model, prob, s0, tol, before=None):
    """The lowest energy [model units] a stable path from state ``s0`` reaches at the
    current plate position, less ``tol`` of the work: the start's energy plus its force
    times the approach, plus half the secant stiffness of the plate force from
    ``before`` to ``s0`` (if it rose: a compacting tow stiffens) times the approach
    squared over 2."""
    share = 4.0 if model.quarter else 1.0
    gap = s0[2] - _thickness(model, prob)
    stiffness = 0.0
    if before is not None and before[2] > s0[2]:
        stiffness = max((s0[1] - before[1]) / (before[2] - s0[2]), 0.0)
    work = s0[1] * gap + 0.25 * stiffness * gap * gap
    return (s0[0] + work - tol * max(abs(work), 1e-9 * abs(s0[0]))) / share


def _record(model, prob, u, rep, iters, substeps, cutbacks, converged):
    x = u.reshape(-1, 2)
    d = model.d
    pairs = prob.pairs(x)
    # one pass for the energy and the gradient (the reactions, friction's included)
    energy, blocks = model.element_terms(x, pairs, prob.rods, tangent=False,
                                         friction=prob.friction)
    g = model.gradient(blocks).reshape(-1, 2)
    rec = {}                      # the outputs of the increment, by variable name
    share = 4.0 if model.quarter else 1.0     # modelled share of the full tow
    rec["force"] = _plate_force(model, prob, g)
    rec["bottom_force"] = (float(g[prob.on_bottom, 1].sum()) if not model.quarter
                              else rec["force"])
    thickness = _thickness(model, prob)
    if model.quarter:
        width = 2 * float((x[:, 0]).max() + d / 2)
        rec["plate_contacts"] = int(np.sum(np.where(model.on_x[prob.on_top], 1, 2)))
    else:
        width = float(x[:, 0].max() - x[:, 0].min() + d)
        rec["plate_contacts"] = int(prob.on_top.sum())
    rec["thickness"], rec["width"] = thickness, width
    area = packing.envelope_area(width, thickness, model.scene.tow.shape)
    df = model.scene.tow.fiber_diameter      # Vf counts the fibres, not their envelopes
    rec["volume_fraction"] = model.full_count * np.pi * df * df / 4 / area
    r, s, _, dphi = model.pair_terms(pairs, x, energy=False)[:4]
    touching = model.in_contact(s, dphi, beyond_round_off=True)
    rec["contacts"] = int(round(share * float(pairs.w[touching].sum())))
    vir = model.virial(x, pairs, prob.rods, friction=prob.friction)
    # the plate contacts' branch (contact point at the plate), as in the core below
    # with window 1 everywhere: by equilibrium, stress_yy · area = −F · thickness
    g_y, top, bot = g[:, 1], prob.on_top, prob.on_bottom
    vir[1] += float(np.sum(g_y[top] * (prob.top - x[top, 1])))
    if not model.quarter:
        vir[1] -= float(np.sum(g_y[bot] * (x[bot, 1] - prob.bottom)))
    if prob.die:
        # the walls' branch likewise (contact point at the wall): in a die
        # stress_xx · area = −(wall force) · width
        g_x, right, left = g[:, 0], prob.on_right, prob.on_left
        vir[0] += float(np.sum(g_x[right] * (prob.right - x[right, 0])))
        if left.any():
            vir[0] -= float(np.sum(g_x[left] * (x[left, 0] - prob.left)))
    rec["stress_xx"], rec["stress_yy"], rec["stress_xy"] = vir * share / area
    # the core: a tent window over the central strip, through the whole thickness;
    # its plate contacts are included (contact point at the plate)
    h = core_half_width(model)
    win = model.core_window(h)
    core = model.virial(x, pairs, prob.rods, window=win, friction=prob.friction)
    top = prob.on_top
    core[1] += float(np.sum(win[top] * g[top, 1] * (prob.top - x[top, 1])))
    if model.quarter:
        core_area = 0.5 * h * prob.top
    else:
        core[1] -= float(np.sum(win[prob.on_bottom] * g[prob.on_bottom, 1]
                                * (x[prob.on_bottom, 1] - prob.bottom)))
        core_area = h * (prob.top - prob.bottom)
    rec["core_stress_xx"], rec["core_stress_yy"] = core[0] / core_area, core[1] / core_area
    # fibre volume fraction of the core strip (|x − x_c| < h, plate to plate): the
    # material-level Vf that goes with the core stress (the envelope's Vf assumes an
    # ellipse, which a compressed tow is not)
    xc = 0.0 if model.quarter else 0.5 * (model.X[:, 0].max() + model.X[:, 0].min())
    inside = np.abs(x[:, 0] - xc) < h
    fibre = np.pi * df * df / 4 * float(np.sum(1.0 / model.mult[inside]))
    strip = h * prob.top if model.quarter else 2 * h * (prob.top - prob.bottom)
    rec["core_volume_fraction"] = fibre / strip
    if prob.rods.size:
        eps = model.rod_terms(prob.rods, x)[5]
        rec["max_coating_strain"] = float(eps.max())
        rec["max_coating_stress"] = float(model.scene.coating.modulus * max(eps.max(), 0.0))
    else:
        rec["max_coating_strain"] = rec["max_coating_stress"] = np.nan
    rec["coating_rods"] = int(prob.rods.size)
    rec["energy"] = share * energy
    rec["converged"] = int(converged)
    rec["newton_iterations"] = int(iters)
    rec["residual"] = float(rep.residual)
    rec["substeps"] = int(substeps)
    rec["cutbacks"] = int(cutbacks)
    rec["negative_eigenvalues"] = int(rep.negative_eigenvalues)
    rec["stable"] = int(rep.negative_eigenvalues == 0) if rep.negative_eigenvalues >= 0 else -1
    rec["sticking_contacts"] = rec["slipping_contacts"] = 0
    rec["friction_dissipation"] = 0.0
    for fr in (prob.friction, prob.plate_friction):    # filament and plate contacts
        if fr is None:
            continue
        rec["sticking_contacts"] += int(round(share * fr.sticking))
        rec["slipping_contacts"] += int(round(share * fr.slipping))
        rec["friction_dissipation"] += share * fr.dissipation
        if fr.slipping > 0:
            # the tangent of a slipping contact is not symmetric: no inertia to count
            rec["stable"] = rec["negative_eigenvalues"] = -1
    rec["symmetry_deviation"] = _asymmetry(model, x)
    rec["snap_throughs"], rec["snap_dissipation"] = 0, 0.0    # set by the caller
    return rec


def _fall_back(prob, opts):
    """True when the increment was solved with qdldl (so SuperLU is left to try)."""
    factor = getattr(prob, "factoriser", None)
    return (opts.linear_solver != "superlu" and factor is not None
            and factor.kind in ("auto", "qdldl"))


#: a load-carrying network of frictionless discs is rigid from about 4 neighbours per
#: filament (isostatic in 2D; 3 with the stick springs of reference pairs); a packing
#: whose network has fewer, or many filaments carrying nothing, rearranges
RIGID_COORDINATION = 3.0
RATTLER_FRACTION = 0.15
#: wavy law: a packing whose pairs start this close to line contact (in waviness heights),
#: more than this fraction of them, is diagnosed as dense
DENSE_GAP = 0.1
DENSE_FRACTION = 0.2


def loose_packing(model, prob, u):
    """A physical diagnosis of a failed increment on a disordered packing ("" if none).

    With wavy contacts, a packing most of whose neighbour pairs start in near line
    contact is *dense* (no bending room). Otherwise it counts, at the last converged state, the filaments that carry no load (fewer than two
    loaded pairs, not held by a plate or wall: rattlers) and the mean number of loaded
    neighbours of the others. A loose network has no static equilibrium path to follow:
    its filaments rearrange, which a quasi-static solve cannot do reliably.
    """
    if model.wavy is not None and model.bonded.size:
        # a dense packing: the packer had no room for the gap at rest, pairs start in
        # near line contact (their stiffness grows as 1/gap⁴): near-rigid chains
        b = model.bonded
        g0 = model.wavy.rest_gap(np.linalg.norm(b.sj * model.X[b.j] - model.X[b.i], axis=1))
        tight = float(np.mean(g0 < DENSE_GAP * model.wavy.height))
        if tight > DENSE_FRACTION:
            return (f"dense packing: {100 * tight:.0f} % of the neighbour pairs start within "
                    f"{DENSE_GAP:g} of the waviness height of line contact, so the tow is a "
                    "network of near-rigid chains with no bending room. Start from a looser "
                    "packing (tow.volume_fraction 0.5-0.6) and compress it to the Vf wanted "
                    "(loading.lateral = 'die' keeps the width)")
    x = u.reshape(-1, 2)
    pairs = prob.pairs(x)
    _, s, _, dphi, _ = model.pair_terms(pairs, x, energy=False)
    scale = float(np.abs(dphi).max()) if dphi.size else 0.0
    if scale <= 0:
        return ("loose packing: no filament pair carries load, the plate presses a pile "
                f"that does not hold together. Raise tow.volume_fraction{_remedies(model, prob)}")
    loaded = np.abs(dphi) > 1e-6 * scale
    counts = (np.bincount(pairs.i[loaded], minlength=model.n)
              + np.bincount(pairs.j[loaded], minlength=model.n))
    held = prob.on_top | prob.on_bottom | prob.on_left | prob.on_right
    rattlers = (counts < 2) & ~held
    frac = float(rattlers.mean())
    z = float(counts[~rattlers].mean()) if (~rattlers).any() else 0.0
    if frac < RATTLER_FRACTION and z >= RIGID_COORDINATION:
        return ""
    return (f"loose packing: {100 * frac:.0f} % of the filaments carry no load and the "
            f"others have {z:.2f} loaded neighbours each (a rigid network needs about "
            f"{RIGID_COORDINATION:g}), so the tow rearranges instead of following a static "
            f"equilibrium path. Raise tow.volume_fraction (a jammed packing)"
            f"{_remedies(model, prob)}")


def _remedies(model, prob):
    """', add a coating, friction … or a die': those of them the scene has not got."""
    scene = model.scene
    have = {"a coating": prob.rods.size > 0 or scene.coating.thickness > 0,
            "friction (contact.friction)": prob.friction is not None,
            "a die (loading.lateral = 'die')": getattr(prob, "die", False)}
    missing = [k for k, v in have.items() if not v]
    if not missing:
        return ""
    return ", add " + (missing[0] if len(missing) == 1
                       else ", ".join(missing[:-1]) + " or " + missing[-1])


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


def core_half_width(model):
    """Half-width [m] of the core strip: a quarter of the tow's reference half-width."""
    X = model.X[:, 0]
    half = X.max() + model.d / 2 if model.quarter else 0.5 * (X.max() - X.min()) + model.d / 2
    return max(0.25 * half, model.d)


def _asymmetry(model, x):
    """Largest distance [m] between a filament's mirror image and its reference partner."""
    if model.quarter:
        return 0.0
    part = _partners(model)
    dev = 0.0
    # about the centroid: a free rigid translation (frictionless plates) is no asymmetry
    xc = x - x.mean(0) * (1.0, 0.0)
    for sign, idx in part:
        dev = max(dev, float(np.max(np.abs(xc * sign - xc[idx]))))
    return dev


def _partners(model):
    cached = getattr(model, "_partners_cache", None)
    if cached is None:
        from scipy.spatial import cKDTree
        tree = cKDTree(model.X)
        cached = []
        for sign in (np.array([-1.0, 1.0]), np.array([1.0, -1.0])):
            dist, idx = tree.query(model.X * sign)
            if np.all(dist < 1e-6 * model.d):
                cached.append((sign, idx))
        model._partners_cache = cached
    return cached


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


def sensitivity(scene: Scene, ds=None, *, model: Model | None = None,
                tolerance_factor: float = 0.01, increments_factor: int = 2,
                threshold: float = 0.01):
    """Rerun a scene with a tighter tolerance and another increment count, and with the
    other Newton method (with friction: the other predictor); report the spread of
    the force.

    Returns ``(spread, runs)``: ``spread`` is the largest relative difference of the
    force curve [1] between the runs (on the coarsest strain grid, by interpolation,
    relative to the largest force); ``runs`` maps a label to each dataset. A spread
    above ``threshold`` (1 %) means the result depends on the algorithm: it is not a
    tow property.
    """
    model = model or build_model(scene)
    ds = ds if ds is not None else solve(scene, model=model)
    other = "minimise" if scene.solver.method == "newton" else "newton"
    variants = {
        "tighter tolerance": {"solver.tolerance": scene.solver.tolerance * tolerance_factor},
        "more increments": {"loading.increments": scene.loading.increments * increments_factor},
        f"method {other}": {"solver.method": other},
    }
    if scene.contact.friction > 0:
        # with friction the predictor is varied instead (as since issue 7, whose
        # friction study measured it so; the descent at frozen normal forces that
        # friction can use since session 8 is what a failed Newton increment switches
        # to anyway)
        del variants[f"method {other}"]
        pred = "constant" if scene.solver.predictor == "secant" else "secant"
        variants[f"predictor {pred}"] = {"solver.predictor": pred}
    runs = {"base": ds}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for label, changes in variants.items():
            runs[label] = solve(scene.replace(changes), model=model)
    strain = ds.strain.values
    ref = ds.force.values
    scale = np.nanmax(np.abs(ref)) if np.isfinite(ref).any() else np.nan
    spread = 0.0
    for run in runs.values():
        if run.attrs["status"] == "failed" or ds.attrs["status"] == "failed":
            return np.inf, runs
        f = np.interp(strain, run.strain.values, run.force.values)
        spread = max(spread, float(np.nanmax(np.abs(f - ref)) / scale))
    return spread, runs
