"""The continuum check: the meso model, with the fitted law as its material, against
micro results at design points the law was not fitted on.

What is compared: the law is fitted to the core stress of the micro tow
(``target = "core"``: the stress in the central strip at the nominal strain, a
material-level quantity); the check compares the **plate force** of the whole tow
(its outline, its flat top and its shoulders, the load spreading in it), which the
fit never saw. Errors per point: ``max_relative_force_error`` =
max_ε |F_meso − F_micro| / max_ε F_micro (the law's cross-validation uses the same
definition for its pressure), ``relative_l2_force_error`` = ‖F_meso − F_micro‖₂ /
‖F_micro‖₂, ``width_error`` = max_ε |W_meso − W_micro| / W_micro(0).
"""
from __future__ import annotations

import datetime as _dt
import time
import warnings

import numpy as np
import xarray as xr

from ..law.law import Law
from ..scene import Scene
from ..sweep.design import apply_factors
from .design_points import (CheckError, meso_for_scene, micro_mean, point_count,
                            select_points)
from .identify import identified_factor, identify, meso_at, tow_aspect

__all__ = ["check", "error_text", "identification_text", "summary_table"]


#: fit targets usable as the meso material, by ``loading.lateral``, the preferred first:
#: in a die the plate imposes the same strain on every column (uniaxial strain), so the
#: whole tow is the volume element and its pressure is the material's stress
MATERIAL_TARGETS = {"free": ("core",), "die": ("pressure", "core")}


def check(law: Law, cube, points="held-out", *, cells_per_thickness=8, shear_ratio=None,
          lateral_stiffness_ratio=None, identify_material=False, progress=None) -> xr.Dataset:
    """Meso vs micro at the chosen design points; a dataset with per-point errors.

    ``points``: ``"held-out"`` (the points the law records as never fitted), ``"all"``,
    or an integer K (the first K held-out points). A law that carries the material
    identified from periodic cells (``law.transverse_material``) was fitted on no tow:
    every point of ``cube`` is held out, and the meso model is the energy model of
    linear triangles at finite strain (``meso_for_scene(..., finite=True, fem=True)``)
    with that material alone (:func:`_check_cells_material`). ``identify_material``: the meso
    material is the law times the factor :func:`identify` finds through the meso model
    on the fitting points (free-sided tows; a die needs none: there the meso model
    carries the law exactly).
    """
    base = _checkable_scene(law, cube, identify_material)
    if law.transverse_material:
        if identify_material:
            raise CheckError("--identify: the law carries the material identified from "
                             "periodic cells, which is checked alone, with no whole-tow "
                             "factor; check without --identify")
        return _check_cells_material(law, cube, base, points, cells_per_thickness,
                                     shear_ratio, lateral_stiffness_ratio, progress)
    stacked, names, chosen, held = select_points(law, cube, points)
    strains = cube.strain.values.astype(float)
    ident = None
    if identify_material:
        ident = identify(law, cube, cells_per_thickness=cells_per_thickness,
                         shear_ratio=shear_ratio,
                         lateral_stiffness_ratio=lateral_stiffness_ratio)
    # the identified factor at each checked point's own aspect ratio
    factors = [None if ident is None else
               identified_factor(ident, tow_aspect(apply_factors(base, f)))
               for _, f in chosen]
    solved, mat = _solve_points(law, base, stacked, chosen, strains, factors, progress,
                                cells_per_thickness=cells_per_thickness,
                                shear_ratio=shear_ratio,
                                lateral_stiffness_ratio=lateral_stiffness_ratio)
    errors = _errors(solved, [len(rows) for rows, _ in chosen])
    point_factor = np.array([_factor_on(strains, ident, None, values=fac)
                             for fac in factors]).reshape(len(chosen), strains.size)
    data = _variables(solved, errors, chosen, strains, ident, point_factor)
    coords = _coordinates(names, chosen, held, strains)
    attrs = _attributes(law, base, points, errors, mat, ident,
                        cells_per_thickness=cells_per_thickness)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _checkable_scene(law: Law, cube, identify_material) -> Scene:
    """The cube's base scene, once the law, the cube and the tow are known to be
    checkable (a :class:`CheckError` that says why not, otherwise)."""
    if "base_scene" not in cube.attrs:
        raise CheckError("the cube has no 'base_scene' attribute: is it a multiscale_tow "
                         "sweep cube?")
    base = Scene.from_toml_text(cube.attrs["base_scene"], source="cube base_scene")
    die = base.loading.lateral == "die"
    materials = MATERIAL_TARGETS[base.loading.lateral]
    if law.target not in materials:
        raise CheckError(
            f"the law was fitted to target {law.target!r}, a tow-level quantity; the meso "
            "model needs a material law: fit it with target "
            + " or ".join(repr(m) for m in sorted(materials))
            + " (multiscale-tow fit CUBE.nc --target core)")
    if die and base.tow.shape != "rectangle":
        raise CheckError(f"loading.lateral = 'die' with tow.shape = {base.tow.shape!r}: the "
                         "meso model checks a tow in a die only when it is a rectangle "
                         "that fills the die (tow.shape = 'rectangle')")
    if identify_material and die:
        raise CheckError("--identify: a tow in a die needs no identified material (the "
                         "meso model carries the law exactly there, uniaxial strain); "
                         "check without --identify")
    return base


def _check_cells_material(law, cube, base, points, cells_per_thickness, shear_ratio,
                          lateral_stiffness_ratio, progress):
    """The check of the material from cells: at every point of ``cube`` (all held out:
    no tow is in the material's fit), or the first K, the material at the tow's own
    values of the material's factors (a factor of the design, or of its base scene),
    in the finite-strain energy model, against the replicate means."""
    import dataclasses
    if shear_ratio is not None or lateral_stiffness_ratio is not None:
        raise CheckError("the law carries the material identified from periodic cells: "
                         "its shear is measured, a meso shear or lateral stiffness ratio "
                         "does not apply (leave --shear-ratio out)")
    which = "all" if points in ("held-out", "all") else points
    unfitted = dataclasses.replace(law, held_out=[])
    # the material's tables end at its validity's Jt: a tow is compared up to the plate
    # strain whose uniaxial strain reaches it (a free tow spreads, its Jt stays above)
    count = None if which == "all" else point_count(points)   # refused before any solve
    _, _, every, _ = select_points(unfitted, cube, "all")
    materials = [_cells_material_at(law, apply_factors(base, f)) for _, f in every[:count]]
    jt_min = max(float(m.knots[-1]) for m in materials)
    limit = 1.0 - jt_min
    keep = cube.strain.values <= limit + 1e-12
    if keep.sum() < 2:
        raise CheckError(f"the material from cells is valid to Jt {jt_min:.4g}, a uniaxial "
                         f"strain of {limit:.4g}: the cube has no strain > 0 within it")
    cube = cube.isel(strain=np.flatnonzero(keep))
    # (the same points in the same order: the strains do not decide which are usable)
    stacked, names, chosen, _ = select_points(unfitted, cube, "all")
    chosen = chosen[:count]
    held = [tuple(f.values()) for _, f in chosen]
    strains = cube.strain.values.astype(float)

    def solve_one(k, f):
        ds = meso_for_scene(apply_factors(base, f), materials[k], strains,
                            cells_per_thickness=cells_per_thickness, finite=True, fem=True)
        ds.attrs["cells"] = ds.attrs["triangles"]
        return ds, materials[k]

    solved, mat = _solve_points(law, base, stacked, chosen, strains, None, progress,
                                solve_one=solve_one)
    errors = _errors(solved, [len(rows) for rows, _ in chosen])
    ones = np.ones((len(chosen), strains.size))
    data = _variables(solved, errors, chosen, strains, None, ones)
    data["shear_modulus_jt1"] = ("point", np.array([float(m.shear[0]) for m in materials]),
                                 {"units": "Pa", "long_name": "the material's transverse "
                                  "shear modulus mu at Jt = 1"})
    data["shear_stiffening"] = ("point", np.array([float(m.shear_stiffening)
                                                   for m in materials]),
                                {"units": "Pa", "long_name": "the material's shear "
                                 "stiffening nu"})
    for key in ("material_factor", "material_factor_aspect_exponent", "point_material_factor"):
        data.pop(key)
    coords = _coordinates(names, chosen, held, strains)
    attrs = _attributes(law, base, str(which), errors, None, None,
                        cells_per_thickness=cells_per_thickness)
    carried = law.transverse_material
    attrs.update(
        title="multiscale_tow check: meso (the material from periodic cells) vs micro",
        material="identified from periodic cells (" + str(carried.get("form")) + "), "
                 "no whole-tow factor",
        meso_model="plane-strain linear triangles (P1), finite strain, energy minimisation "
                   "(meso.fem)",
        held_out_points="all: no tow is in the material's fit (periodic cells)",
        compared="plate force and width of the whole tow; the material is fitted to "
                 "periodic cells only, so every design point is held out",
        tangent_positive_definite=int(bool((carried.get("tangent") or {}).get(
            "positive_definite", False))),
        strain_max_checked=float(strains[-1]),
        strain_limit="the material's validity: Jt down to "
                     f"{jt_min:.6g}, a uniaxial strain of {limit:.6g}")
    for key in ("shear_ratio", "lateral_ratio", "lateral_stiffness_ratio"):
        attrs.pop(key)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _cells_material_at(law, scene):
    """The material from cells at a tow's scene: each factor of the material (a
    shorthand of the design or a scene key) at the scene's value; a
    :class:`CheckError` where the tow lies outside the material's validity."""
    from ..law.export import ExportError
    from ..law.transverse import TransverseMaterial
    from ..sweep.design import SHORTHANDS
    at = {}
    for name in _material_factors(law):
        key = SHORTHANDS[name][0] if name in SHORTHANDS else name
        if key is None:
            raise CheckError(f"the material from cells depends on {name!r}, a property of "
                             "a tow's shape, not of its material")
        obj = scene
        try:
            for part in key.split("."):
                obj = getattr(obj, part)
        except AttributeError:
            raise CheckError(f"the material from cells depends on {name!r}, which a tow's "
                             "scene does not have") from None
        at[name] = float(obj)
    try:
        return TransverseMaterial.from_law(law, at)
    except ExportError as exc:
        raise CheckError(f"the tow at {at} is outside the material from cells: {exc}") from None


def _material_factors(law):
    """The factors the material from cells depends on (its three laws')."""
    from ..law.cell_material import carried_laws
    laws = [x for x in (law, *carried_laws(law)) if x is not None]
    return sorted(set().union(*(x.regressors.names for x in laws)))


def _solve_points(law, base, stacked, chosen, strains, factors, progress, solve_one=None,
                  **options):
    """The meso solve at every checked point (times the identified factor of
    ``factors``, when given; ``solve_one(k, factors)`` instead where given), beside the
    replicate mean of its micro results: a dict of per-point arrays, and the material
    of the last point."""
    n, m = len(chosen), strains.size
    F_mi, F_me = np.full((n, m), np.nan), np.full((n, m), np.nan)
    W_mi, W_me, C_me = (np.full((n, m), np.nan) for _ in range(3))
    conv = np.zeros((n, m), np.int8)
    wall, cells, status = np.zeros(n), np.zeros(n, np.int32), []
    F_sd = np.full((n, m), np.nan)
    for k, (rows, f) in enumerate(chosen):
        t0 = time.perf_counter()
        ds, mat = (solve_one(k, f) if solve_one is not None else
                   meso_at(law, base, f, strains, factors[k], **options))
        # the law stands for the ensemble: the micro force is the mean of the replicates
        F_mi[k], W_mi[k], F_sd[k] = micro_mean(stacked, rows)
        F_me[k], W_me[k], C_me[k] = ds.force.values, ds.width.values, ds.contact_width.values
        conv[k] = ds.converged.values
        cells[k] = ds.attrs["cells"]
        status.append(ds.attrs["message"])
        wall[k] = time.perf_counter() - t0
        if progress is not None:
            progress(k + 1, n)
    solved = dict(F_mi=F_mi, F_me=F_me, W_mi=W_mi, W_me=W_me, C_me=C_me, conv=conv,
                  wall=wall, cells=cells, status=status, F_sd=F_sd)
    return solved, mat


def _errors(solved, replicates):
    """The per-point errors of the meso force and width against the micro ones (NaN
    where the meso solve failed) and the noise of the micro reference."""
    F_mi, F_me, F_sd = solved["F_mi"], solved["F_me"], solved["F_sd"]
    W_mi, W_me = solved["W_mi"], solved["W_me"]
    dF = np.abs(F_me - F_mi)
    peak = np.nanmax(np.abs(F_mi), axis=1)
    max_err = np.nanmax(dF, axis=1) / peak
    l2 = np.sqrt(np.nansum(dF ** 2, axis=1) / np.nansum(F_mi ** 2, axis=1))
    w_err = np.nanmax(np.abs(W_me - W_mi), axis=1) / W_mi[:, 0]
    # a failed meso run has no error: not 0 % over the increments it did not reach
    converged = (solved["conv"] == 1).all(axis=1)
    max_err[~converged], l2[~converged], w_err[~converged] = np.nan, np.nan, np.nan
    # the noise of the reference: the standard error of a replicate mean (std / √N),
    # at its largest over the strains, relative to the peak force (NaN: one replicate)
    n_rep = np.array(replicates, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # all-NaN: one replicate
        sem = np.nanmax(F_sd / np.sqrt(n_rep)[:, None], axis=1) / peak
    sem[n_rep < 2] = np.nan
    return dict(max_err=max_err, l2=l2, w_err=w_err, converged=converged, sem=sem)


def _coordinates(names, chosen, held, strains):
    """The check's coordinates: the point (its factors, whether it was held out) and
    the strain."""
    pc = {"point": ("point", np.arange(len(chosen)))}
    for j, name in enumerate(names):
        pc[name] = ("point", np.array([f[name] for _, f in chosen]))
    pc["held_out"] = ("point", np.array([tuple(f.values()) in held for _, f in chosen]))
    return dict(pc, strain=("strain", strains, {"units": "1", "long_name":
                "transverse strain: thickness reduction / initial thickness"}))


def _variables(solved, errors, chosen, strains, ident, point_factor):
    """The check's data variables, with units and long names."""
    F_mi, F_me, F_sd, W_mi, W_me, C_me, conv, wall, cells, status = (
        solved[k] for k in ("F_mi", "F_me", "F_sd", "W_mi", "W_me", "C_me", "conv", "wall",
                            "cells", "status"))
    max_err, l2, w_err, sem = (errors[k] for k in ("max_err", "l2", "w_err", "sem"))
    S = ("point", "strain")
    return {
        "force_micro": (S, F_mi, {"units": "N/m", "long_name": "micro plate force, full tow "
                                  "(mean over the point's packing replicates)"}),
        "force_micro_std": (S, F_sd, {"units": "N/m", "long_name": "standard deviation of "
                                      "the micro plate force over the replicates (ddof 1)"}),
        "replicates": ("point", np.array([len(rows) for rows, _ in chosen], np.int32),
                       {"units": "1", "long_name": "packing replicates averaged"}),
        "force_meso": (S, F_me, {"units": "N/m", "long_name": "meso plate force, full tow"}),
        "width_micro": (S, W_mi, {"units": "m", "long_name": "micro tow width"}),
        "width_meso": (S, W_me, {"units": "m", "long_name": "meso tow width"}),
        "contact_width_meso": (S, C_me, {"units": "m", "long_name": "meso plate contact width"}),
        "converged_meso": (S, conv, {"units": "1", "long_name": "meso increment converged"}),
        "max_relative_force_error": ("point", max_err, {"units": "1", "long_name":
                                     "max |F_meso - F_micro| / max F_micro"}),
        "relative_l2_force_error": ("point", l2, {"units": "1", "long_name":
                                    "||F_meso - F_micro||_2 / ||F_micro||_2"}),
        "micro_standard_error": ("point", sem, {"units": "1", "long_name":
                                 "max over the strains of the standard error of the "
                                 "replicate-mean micro force (std / sqrt(replicates)), "
                                 "relative to its peak: the noise of the reference"}),
        "width_error": ("point", w_err, {"units": "1", "long_name":
                        "max |W_meso - W_micro| / W_micro(0)"}),
        "meso_wall_time": ("point", wall, {"units": "s", "long_name": "meso solve time"}),
        "meso_cells": ("point", cells, {"units": "1", "long_name": "cells of the meso mesh"}),
        "meso_status": ("point", np.array(status, dtype=str)),
        "material_factor": ("strain", _factor_on(strains, ident, "factor"), {
            "units": "1", "long_name": "factor on the law's pressure in the meso material, "
            "identified through the meso model on the fitting points, at the reference "
            "aspect ratio (1: the law itself)"}),
        "material_factor_aspect_exponent": (
            "strain", _factor_on(strains, ident, "aspect_exponent", 0.0), {
                "units": "1", "long_name": "d log(material factor) / d log(aspect ratio) "
                "of the identified factor (0: the law itself, or one aspect ratio)"}),
        "point_material_factor": (S, point_factor, {
            "units": "1", "long_name": "the factor on the law's pressure in this point's "
            "meso material (material_factor at its aspect ratio)"}),
    }


def _attributes(law, base, points, errors, mat, ident, *, cells_per_thickness):
    """The check's global attributes: its summary errors and how it was made."""
    max_err, l2, w_err, sem, solved = (
        errors[k] for k in ("max_err", "l2", "w_err", "sem", "converged"))
    n = max_err.size
    failed = int(np.sum(~np.isfinite(max_err)))
    attrs = {
        "title": "multiscale_tow check: meso (fitted law) vs micro",
        "Conventions": "CF-1.8",
        "history": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        + " multiscale_tow.meso.check",
        # unknown (NaN) as soon as one meso solve failed: never a plausible number
        # without a converged run behind it (per-point values and meso_failed say more)
        "max_relative_force_error": float(np.max(max_err)) if failed == 0 else np.nan,
        # over the converged meso solves (NaN when none converged)
        "mean_relative_l2_force_error": float(np.mean(l2[solved])) if solved.any() else np.nan,
        "max_width_error": float(np.max(w_err[solved])) if solved.any() else np.nan,
        "max_micro_standard_error": (float(np.nanmax(sem)) if np.isfinite(sem).any()
                                     else np.nan),
        "points": str(points), "points_checked": n, "meso_failed": failed,
        "law_model": law.model, "law_target": law.target,
        "cells_per_thickness": cells_per_thickness,
        "shear_ratio": float(getattr(mat, "shear_ratio", np.nan)),
        "lateral_ratio": float(getattr(mat, "lateral_ratio", np.nan)),
        "lateral_stiffness_ratio": float(getattr(mat, "lateral_stiffness_ratio", np.nan)),
        "compared": "plate force of the whole tow (not fitted); the law is fitted to the "
                    "core stress",
        "identified": int(ident is not None),
        "lateral": base.loading.lateral,
    }
    if ident is not None:
        attrs.update(identification_points=ident["points"],
                     identification_passes=ident["passes"],
                     identification_fit_error=ident["fit_error"],
                     identification_meso_failures=int(ident.get("meso_failures", 0)),
                     identification_aspect_reference=ident["aspect_reference"],
                     identification_aspect_range=np.array(ident["aspect_range"]))
    return attrs


def _factor_on(strains, ident, key, default=1.0, values=None):
    """An identified term (``ident[key]``, or ``values``) at every strain, held below
    the first positive one; ``default`` without an identification."""
    if ident is None:
        return np.full(strains.size, default)
    pos = strains > 0
    return np.interp(strains, strains[pos], ident[key] if values is None else values)


def error_text(ds) -> str:
    """The check's outcome in words: its max relative force error over the points, or,
    when a meso solve failed, that it was not measured and why (never "nan %")."""
    a = ds.attrs
    n = int(a["points_checked"])
    failed = int(a.get("meso_failed", 0))
    err = a["max_relative_force_error"]
    if failed == 0 and np.isfinite(err):
        return f"max relative force error {100 * err:.2f} % on {n} points ({a['points']})"
    why = [str(m) for m in ds.meso_status.values if "converged" not in str(m)]
    return (f"max relative force error not measured: {failed} of {n} meso solves failed"
            + (f" ({why[0]})" if why else ""))


def identification_text(ds) -> str:
    """How the meso material of an identified check was made, in words ("" when the
    law itself was the material)."""
    a = ds.attrs
    if not int(a.get("identified", 0)):
        return ""
    fit_err = float(a["identification_fit_error"])
    failures = int(a.get("identification_meso_failures", 0))
    fac = (ds.point_material_factor.values if "point_material_factor" in ds
           else ds.material_factor.values)
    lo, hi = np.asarray(a.get("identification_aspect_range", (1.0, 1.0)), float)
    of = ("strain and of the tow's aspect ratio" if hi > lo * (1 + 1e-9) else "strain")
    return (f"the law times a factor of {of} ({np.nanmin(fac):.3g}–{np.nanmax(fac):.3g} "
            f"at the checked points, `point_material_factor`) identified through the "
            f"meso model on the "
            f"{a['identification_points']} fitting points only "
            f"({a['identification_passes']} passes; "
            + (f"the fitting points then within {100 * fit_err:.2f} %" if np.isfinite(fit_err)
               else "a meso solve at a fitting point failed in the last pass")
            + (f"; {failures} fitting-point meso solve(s) did not converge and were left "
               "out of their pass)" if failures else ")"))


def _cell(v, width):
    """A percentage cell of the summary table; a failed meso solve has none."""
    return f"{100 * v:{width - 1}.2f}%" if np.isfinite(v) else f"{'failed':>{width}s}"


def summary_table(ds) -> str:
    """A plain-text table of a check dataset, one row per point."""
    names = [c for c in ds.coords if ds[c].dims == ("point",) and c not in ("point", "held_out")]
    head = " ".join(f"{n:>18s}" for n in names) + f" {'held out':>8s} {'max F err':>10s} " \
        f"{'L2 F err':>9s} {'W err':>7s} {'time [s]':>8s}"
    lines = [head]
    for k in range(ds.sizes["point"]):
        vals = " ".join(f"{float(ds[n].values[k]):18.4g}" for n in names)
        lines.append(f"{vals} {str(bool(ds.held_out.values[k])):>8s} "
                     f"{_cell(ds.max_relative_force_error.values[k], 10)} "
                     f"{_cell(ds.relative_l2_force_error.values[k], 9)} "
                     f"{_cell(ds.width_error.values[k], 7)} {ds.meso_wall_time.values[k]:8.2f}")
    lines.append(error_text(ds))
    return "\n".join(lines)
