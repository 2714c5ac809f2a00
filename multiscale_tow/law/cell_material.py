"""The transverse tow material identified from periodic-cell tests, and its check.

Two cell tests identify the two transverse functions of
:class:`~multiscale_tow.law.transverse.TransverseMaterial`, with no whole-tow factor
and no assumed shear ratio:

* the **biaxial** cell (``loading.path = "biaxial"``, F = diag(1, 1 − ε_b, 1 − ε_b),
  β = 0) carries σ_xx = σ_yy = −pc(Jt) at Jt = (1 − ε_b)²: a law of target ``"core"``
  fitted to it is pc against ε_b;
* the **uniaxial** cell (F = diag(1, 1, 1 − ε_u), Jt = 1 − ε_u) carries
  σ_xx − σ_yy = μ(Jt) (1/Jt² − 1): a law of target ``"cell_shear"`` fitted to it is μ
  against ε_u (:func:`~multiscale_tow.law.data.cell_shear_modulus`).

A third, the **pure-shear** cell (F = diag(1, 1/(1 − ε), 1 − ε), Jt = 1), carries the
deviator σ_xx − σ_yy = 2 (μ(1) + ν β) sinh γ (γ = 2 ln(1/(1 − ε)), β = cosh γ − 1): a law
of target ``"cell_pure_shear"`` fitted to it gives μ(1) and the shear stiffening ν
(:func:`shear_from_cells`). Without it, μ(1) = 0 (the uniaxial law's p(0) = 0) and
ν = 0, and the material carries no shear at constant area.

:func:`material_from_cells` builds the Hermite tables from the laws;
:func:`check_cells` compares what the material predicts on a cell path with the cells'
replicate means: the mean stress (σ_xx + σ_yy)/2 = −pc + μ' β of the uniaxial and
pure-shear cells is fitted by no law (pc, μ and ν predict it).
:func:`tangent_eigenvalues` is the stability check of the material's Jaumann tangent
along the three paths.

The cell's axes (x, y) are the material's transverse axes (2, 3); the fibres lie along
the material's 1, out of the cell's plane. Stresses are Cauchy stresses, tension
positive [Pa].
"""
from __future__ import annotations

import warnings

import numpy as np
import xarray as xr

from ..micro.cell import PATHS, cell_stretch
from .data import cell_loading, stack_points
from .law import LawError

__all__ = ["material_from_cells", "shear_from_cells", "check_cells",
           "tangent_eigenvalues", "cell_gradient", "material_law", "law_material",
           "fit_material", "material_text", "carried_laws",
           "RELATIVE_FLOOR", "SHEAR_DEGREE"]

#: a relative error is not reported where the micro stress is below this fraction of
#: its curve's largest magnitude (the error of a near-zero stress is no measure)
RELATIVE_FLOOR = 1e-3
#: the degree of μ(Jt) − μ(1) in 1 − Jt fitted to the uniaxial cell's secant modulus
#: (``shear_from_cells``). Measured at the two held-out points of
#: ``studies/cell_material.py`` (docs/cell.md): with degree 2 the tangent is positive
#: definite on all three paths and the pure-shear cells' mean pressure (−μ'(1) β, not
#: fitted) is 0.3-0.7 times the micro's at the dense point; with degree 3 it is 4.5-11
#: times, and the tangent is indefinite on the pure-shear path from 2-3 % strain
SHEAR_DEGREE = 2
#: a law's tangent at strain 0 above this many times the chord of the first knot
#: interval is taken as unbounded (a power law with n < 1), and the chord used instead
CHORD_LIMIT = 10.0


def cell_gradient(path, strain):
    """F (..., 3, 3) of a cell ``path`` at ``strain`` in the material's axes: fibre
    along 1, the cell's x and y along 2 and 3.

    >>> cell_gradient("shear", 0.5).diagonal().tolist()
    [1.0, 2.0, 0.5]
    """
    strain = np.asarray(strain, float)
    F = np.zeros(strain.shape + (3, 3))
    F[..., 0, 0] = 1.0
    lx, ly = np.vectorize(lambda e: cell_stretch(path, float(e)))(strain)
    F[..., 1, 1], F[..., 2, 2] = lx, ly
    return F


def _provenance(law, role):
    cv = law.cross_validation or {}
    prov = law.provenance or {}
    return {"role": role, "model": law.model, "target": law.target,
            "cv_pointwise_median": cv.get("pointwise_median"),
            "cv_rms_relative_error": cv.get("rms_relative_error"),
            "cv_max_relative_error": cv.get("max_relative_error"),
            "strain_max": float(law.validity["strain"]["max"]),
            "cube": prov.get("source", ""),
            "design_fingerprint": prov.get("design_fingerprint", ""),
            "fitted": prov.get("fitted", "")}


def _check_targets(compaction_law, shear_law, pure_shear_law=None):
    """A :class:`LawError` naming a cell law fitted to another target."""
    pairs = [(compaction_law, "core", "compaction_law"), (shear_law, "cell_shear", "shear_law")]
    if pure_shear_law is not None:
        pairs.append((pure_shear_law, "cell_pure_shear", "pure_shear_law"))
    for law, want, name in pairs:
        if law.target != want:
            raise LawError(f"{name} has target {law.target!r}; a law of target {want!r} is "
                           "needed (fit it with target=" + repr(want) + ")")


def _unmeasured(law, at, vf0, emax, secant, axial_modulus, longitudinal_shear):
    """E1 and GL [Pa], which a transverse cell does not measure, and notes saying how
    each was set (``from_law``'s rules unless given)."""
    from .export import ExportError
    from .law import MESO_SHEAR_RATIO
    from .transverse import _design_fibre_modulus
    notes = []
    if axial_modulus is None:
        ef = at.get("fiber_modulus", _design_fibre_modulus(law))
        if ef is None:
            raise ExportError("no axial modulus: the law has no fibre modulus (a factor or "
                              "the design's [base.fiber] modulus); give axial_modulus [Pa]")
        axial_modulus = float(ef) * vf0
        notes.append(f"assumed (not measured by a transverse cell): E1 = fibre modulus "
                     f"{float(ef):g} Pa x Vf0 {vf0:.4g}")
    else:
        notes.append(f"E1 = {float(axial_modulus):g} Pa (given)")
    if longitudinal_shear is None:
        longitudinal_shear = MESO_SHEAR_RATIO * secant
        notes.append(f"assumed (not measured by a transverse cell): GL = "
                     f"{MESO_SHEAR_RATIO:g} x compaction secant at strain {emax:g}")
    else:
        notes.append(f"GL = {float(longitudinal_shear):g} Pa (given)")
    return float(axial_modulus), float(longitudinal_shear), notes


def material_from_cells(compaction_law, shear_law, at, units="SI", axial_modulus=None,
                        longitudinal_shear=None, points=33, extrapolate=False,
                        defaults=None, pure_shear_law=None, shear_degree=SHEAR_DEGREE):
    """The :class:`~multiscale_tow.law.transverse.TransverseMaterial` of two cell laws
    at the design point ``at`` (``TransverseMaterial.from_cells``).

    ``compaction_law``: target ``"core"`` fitted to a biaxial cell cube, p(ε_b);
    ``shear_law``: target ``"cell_shear"`` fitted to a uniaxial cell cube, μ(ε_u).

    * ``pc(Jt) = compaction_law(1 − √Jt)``, ``dpc/dJt = −p'(ε_b) / (2 √Jt)``;
    * ``μ(Jt) = shear_law(1 − Jt)``, ``dμ/dJt = −μ'(ε_u)`` (the laws' exact tangents);

    at ``points`` knots evenly from Jt = 1 down to the common validity,
    ``max(1 − ε_u,max, (1 − ε_b,max)²)``; pc(1) = 0 and μ(1) = 0 (the laws' p(0) = 0).
    Where a law's tangent at ε = 0 is unbounded (above ``CHORD_LIMIT`` times the
    chord of the first knot interval: a power law with n < 1), the slope at Jt = 1 is
    that chord (noted).

    Still ASSUMED (a transverse cell measures neither): ``E1 = fibre modulus · Vf0``
    (the fibre modulus from ``at["fiber_modulus"]`` or the compaction law's design,
    Vf0 from its regression), unless ``axial_modulus`` [Pa] is given; ``GL`` = 0.1 ×
    the compaction law's secant at its largest strain (``from_law``'s rule, the meso
    model's shear ratio), unless ``longitudinal_shear`` [Pa] is given. Both are in the
    material's ``notes``; its ``provenance`` names the two laws, their CV errors and
    cubes. Stresses in ``units`` (``law.export.UNITS``).

    With ``pure_shear_law`` (target ``"cell_pure_shear"``, fitted to a pure-shear cell
    cube) the shear part is identified from both shear tests instead
    (:func:`shear_from_cells`): μ(1) and the shear stiffening ν from the pure-shear
    cell, then μ(Jt) = μ(1) + a polynomial of degree ``shear_degree`` in 1 − Jt from
    the uniaxial cell (its secant modulus less ν β); μ(1) > 0 and ν ≥ 0 then make the
    material carry shear at constant area, which the two-law form (μ(1) = 0) cannot."""
    from .export import ExportError, check_at, unit_system
    from .law import ValidityWarning
    from .transverse import TransverseMaterial
    _check_targets(compaction_law, shear_law, pure_shear_law)
    scale, sname, _ = unit_system(units)
    at_b, notes_b = check_at(compaction_law, at, extrapolate, None, defaults)
    at_u, notes_u = check_at(shear_law, at, extrapolate, None, defaults)
    eb = float(compaction_law.validity["strain"]["max"])
    eu = float(shear_law.validity["strain"]["max"])
    jt_min = max(1.0 - eu, (1.0 - eb) ** 2)
    jt = np.linspace(1.0, jt_min, int(points))
    e_b, e_u = 1.0 - np.sqrt(jt), 1.0 - jt
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        p = np.asarray(compaction_law.stress(e_b, **at_b), float)
        dp = np.asarray(compaction_law.tangent(e_b, **at_b), float)
        mu = np.asarray(shear_law.stress(e_u, **at_u), float)
        dmu = np.asarray(shear_law.tangent(e_u, **at_u), float)
        secant = float(compaction_law.stress(eb, **at_b)) / eb
    p[0], mu[0] = 0.0, 0.0
    notes = []
    tables = [("pc", p, dp, e_b)] + ([("mu", mu, dmu, e_u)] if pure_shear_law is None else [])
    for name, v, d, x in tables:
        chord = (v[1] - v[0]) / (x[1] - x[0])
        if not np.isfinite(d[0]) or abs(d[0]) > CHORD_LIMIT * abs(chord):
            # an unbounded tangent at 0 (a power law with n < 1): the table starts
            # with the first interval's chord
            d[0] = chord
            notes.append(f"{name}: the law's tangent at strain 0 is unbounded; the slope "
                         f"at Jt = 1 is the chord to the next knot")
    if not all(np.all(np.isfinite(v)) for v in (p, dp, mu, dmu)):
        raise ExportError(f"a cell law has a non-finite value or slope at {at}: no material")
    if np.any(mu < 0):
        raise ExportError(f"the shear law is negative at {at}: no material")
    vf0 = float(compaction_law._vf0(1, at_b)[0])
    if not 0 < vf0 < 1:
        raise ExportError(f"the compaction law has no initial volume fraction at {at} "
                          f"(Vf0 = {vf0!r}): no material")
    notes = list(dict.fromkeys(notes_b + notes_u)) + notes
    axial_modulus, longitudinal_shear, assumed = _unmeasured(
        compaction_law, at_b, vf0, eb, secant, axial_modulus, longitudinal_shear)
    notes += assumed
    provenance = {"compaction": _provenance(compaction_law, "pc(Jt), biaxial cell"),
                  "shear": _provenance(shear_law, "mu(Jt), uniaxial cell"),
                  "at": dict(at_b, **at_u), "jt_min": jt_min, "units": sname}
    nu = 0.0
    if pure_shear_law is None:
        mu_t, dmu_t = mu, -dmu
        notes.append(f"identified from cells: pc(Jt) = core law of the biaxial cell at "
                     f"1 - sqrt(Jt), mu(Jt) = cell_shear law of the uniaxial cell at "
                     f"1 - Jt, Jt in [{jt_min:.4g}, 1]")
    else:
        at_s, notes_s = check_at(pure_shear_law, at, extrapolate, None, defaults)
        shear = shear_from_cells(shear_law, at_u, pure_shear_law, at_s, jt_min, points,
                                 shear_degree)
        mu_t, dmu_t, nu = shear["mu"](jt), shear["dmu"](jt), shear["nu"]
        if np.any(mu_t < 0):
            raise ExportError(f"the identified shear modulus is negative at {at} "
                              f"(mu(1) {shear['mu0']:.4g} Pa): no material")
        notes = list(dict.fromkeys(notes + notes_s))
        notes.append(f"identified from cells: pc(Jt) = core law of the biaxial cell at "
                     f"1 - sqrt(Jt); mu(1) = {shear['mu0']:.6g} Pa and nu = {nu:.6g} Pa "
                     f"from the pure-shear cell (its deviator 2 (mu(1) + nu beta) sinh "
                     f"gamma, within {100 * shear['pure_shear_residual']:.1f} %), mu(Jt) = "
                     f"mu(1) + a degree-{shear_degree} polynomial in 1 - Jt from the "
                     f"uniaxial cell's secant less nu beta (within "
                     f"{100 * shear['uniaxial_residual']:.1f} %), Jt in [{jt_min:.4g}, 1]")
        provenance["pure_shear"] = _provenance(pure_shear_law, "mu(1) and nu, pure-shear cell")
        provenance["shear_form"] = {k: v for k, v in shear.items() if k not in ("mu", "dmu")}
    return TransverseMaterial(
        axial_modulus * scale, longitudinal_shear * scale, vf0, jt, p * scale,
        -dp / (2.0 * np.sqrt(jt)) * scale, mu_t * scale, dmu_t * scale, sname, tuple(notes),
        provenance, shear_stiffening=nu * scale)


def shear_from_cells(shear_law, at_u, pure_shear_law, at_s, jt_min, points=33,
                     degree=SHEAR_DEGREE):
    """The shear part of the material, μ(Jt) + ν β, from the two shear tests of the
    cells at ``points`` strains each [Pa]:

    * pure shear at constant area (Jt = 1, γ = 2 ln(1/(1 − ε)), β = cosh γ − 1): the
      form's deviator is 2 (μ(1) + ν β) sinh γ, so M = d / (2 sinh γ) of the
      ``cell_pure_shear`` law d is a straight line in β: μ(1) and ν by least squares
      relative to M (ν ≥ 0, μ(1) ≥ 0);
    * uniaxial strain (Jt = 1 − ε, β = (1 − Jt)² / (2 Jt)): the form's secant modulus
      (σxx − σyy) / (1/Jt² − 1) is μ(Jt) + ν β, so the ``cell_shear`` law less ν β is
      μ(Jt): fitted as μ(1) + Σ c_k (1 − Jt)^k, k = 1..``degree``, by least squares
      relative to the secant, from a tenth of the strain range (a law passes through
      p(0) = 0, which is no modulus) down to ``jt_min``.

    Returns a dict: ``mu0``, ``nu``, ``coefficients`` (c_1..c_degree), ``degree``, the
    largest relative residuals of the two fits (``pure_shear_residual``,
    ``uniaxial_residual``), and the callables ``mu(jt)`` and ``dmu(jt)`` (dμ/dJt)."""
    from .export import ExportError
    from .law import ValidityWarning
    es_max = float(pure_shear_law.validity["strain"]["max"])
    es = np.linspace(0.0, es_max, int(points))[1:]
    # (the secant from a tenth of the range on: a law through p(0) = 0 is no modulus
    # near 0, where the cells' secant tends to μ(1) > 0)
    eu = np.linspace(0.1 * (1.0 - jt_min), 1.0 - jt_min, int(points))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        d = np.asarray(pure_shear_law.stress(es, **at_s), float)
        secant = np.asarray(shear_law.stress(eu, **at_u), float)
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(secant))):
        raise ExportError("a shear law of the cells is not finite at this point: no material")
    gamma = 2.0 * np.log(1.0 / (1.0 - es))
    beta_s = np.cosh(gamma) - 1.0
    m = d / (2.0 * np.sinh(gamma))
    w = 1.0 / np.maximum(np.abs(m), 1e-300)
    A = np.stack([np.ones_like(beta_s), beta_s], axis=1)
    mu0, nu = np.linalg.lstsq(A * w[:, None], m * w, rcond=None)[0]
    if nu < 0:                               # no softening with the distortion
        nu = 0.0
        mu0 = float(np.sum(w * w * m) / np.sum(w * w))
    if mu0 < 0:
        mu0 = 0.0
        nu = max(float(np.sum(w * w * beta_s * m) / np.sum(w * w * beta_s ** 2)), 0.0)
    mu0, nu = float(mu0), float(nu)
    res_s = float(np.max(np.abs(mu0 + nu * beta_s - m) * w))
    jt_u = 1.0 - eu
    beta_u = (1.0 - jt_u) ** 2 / (2.0 * jt_u)
    y = secant - nu * beta_u - mu0
    wu = 1.0 / np.maximum(np.abs(secant), 1e-300)
    X = np.stack([eu ** k for k in range(1, int(degree) + 1)], axis=1)
    coef = np.linalg.lstsq(X * wu[:, None], y * wu, rcond=None)[0]
    res_u = float(np.max(np.abs(X @ coef - y) * wu))
    powers = np.arange(1, int(degree) + 1)

    def mu(jt):
        x = 1.0 - np.asarray(jt, float)
        return mu0 + (x[..., None] ** powers) @ coef

    def dmu(jt):
        x = 1.0 - np.asarray(jt, float)
        return -((powers * x[..., None] ** (powers - 1)) @ coef)

    return {"mu0": mu0, "nu": nu, "coefficients": [float(c) for c in coef],
            "degree": int(degree), "pure_shear_residual": res_s,
            "uniaxial_residual": res_u, "mu": mu, "dmu": dmu}


def material_law(compaction_law, shear_law, pure_shear_law=None, shear_degree=SHEAR_DEGREE):
    """The compaction law of the biaxial cells carrying the whole material identified
    from cells: a copy of ``compaction_law`` whose ``transverse_material`` holds the
    shear laws (as law files hold them), the form (``"three cells"`` with a pure-shear
    law, else ``"two laws"``), ``shear_degree``, and ``tangent``: the check of the
    material's Jaumann tangent (:func:`tangent_eigenvalues`, the three cell paths to
    the tables' end) at the corners and the centre of the factors' common validity.
    ``tangent["positive_definite"]`` is whether it is positive definite at every one of
    those strains and points; a material whose tangent is not is still written, and
    says so. The law file of this law (``schema_version`` 2) is all a forming export or
    the continuum check needs: ``TransverseMaterial.from_law`` of it is the cells'
    material (:func:`law_material`)."""
    import dataclasses
    _check_targets(compaction_law, shear_law, pure_shear_law)
    if compaction_law.transverse_material:
        raise LawError("compaction_law already carries a material from cells")
    degree = int(shear_degree)
    if degree < 1:
        raise LawError(f"shear_degree {shear_degree!r}: a degree of at least 1 is needed")
    carried = {"source": "periodic cells",
               "form": "three cells" if pure_shear_law is not None else "two laws",
               "shear_law": shear_law.to_dict(),
               "pure_shear_law": None if pure_shear_law is None else pure_shear_law.to_dict(),
               "shear_degree": degree}
    law = dataclasses.replace(compaction_law, transverse_material=carried)
    carried["tangent"] = _tangent_check(
        law, [x for x in (compaction_law, shear_law, pure_shear_law) if x is not None])
    return law


def fit_material(biaxial, uniaxial, pure_shear=None, shear_degree=SHEAR_DEGREE, model=None):
    """The law of :func:`material_law` fitted to cell cubes: target ``"core"`` on the
    biaxial cells' cube (``model`` or the choice of the fit), ``"cell_shear"`` on the
    uniaxial cells' and ``"cell_pure_shear"`` on the pure-shear cells' (each the
    fit's choice of model); a :class:`LawError` names a cube of the wrong loading."""
    from .fit import fit
    lateral, path = cell_loading(biaxial)
    if (lateral, path) != ("periodic", "biaxial"):
        raise LawError("the compaction of the material from cells is fitted to a cube of "
                       "periodic cells on the biaxial path (loading.lateral = 'periodic', "
                       f"loading.path = 'biaxial'); this cube's base scene has "
                       f"loading.lateral = {lateral!r}, loading.path = {path!r}")
    compaction = fit(biaxial, model=model, target="core")
    shear = fit(uniaxial, target="cell_shear")
    pure = None if pure_shear is None else fit(pure_shear, target="cell_pure_shear")
    return material_law(compaction, shear, pure, shear_degree)


def material_text(law):
    """One line on the material a law carries ('' for a plate-compression law)."""
    carried = law.transverse_material
    if not carried:
        return ""
    t = carried.get("tangent") or {}
    pts = t.get("points") or []
    bad = [p for p in pts if not p["positive_definite"]]
    shear = carried["shear_law"]
    pure = carried.get("pure_shear_law")
    text = (f"transverse material from {carried.get('source', 'periodic cells')} "
            f"({carried.get('form')}): shear law {shear.get('model')} (cell_shear)"
            + (f", pure-shear law {pure.get('model')} (cell_pure_shear)" if pure else "")
            + f", mu(Jt) degree {carried.get('shear_degree')}; ")
    if not pts:
        return text + "tangent not checked"
    if not bad:
        return text + (f"tangent positive definite on the 3 cell paths at all {len(pts)} "
                       "points checked (the corners and the centre of the validity)")
    where = "; ".join(", ".join(f"{k} {v:g}" for k, v in p["at"].items()) + " ("
                      + ", ".join(p["paths_not_positive_definite"]) + ")" for p in bad)
    return text + (f"tangent NOT positive definite at {len(bad)} of {len(pts)} points "
                   f"checked: {where}")


def law_material(law, at, units="SI", axial_modulus=None, longitudinal_shear=None,
                 points=33, extrapolate=False, defaults=None):
    """The :class:`~multiscale_tow.law.transverse.TransverseMaterial` that a law made
    by :func:`material_law` carries, at the design point ``at``."""
    shear, pure = carried_laws(law)
    return material_from_cells(law, shear, at, units, axial_modulus, longitudinal_shear,
                               points, extrapolate, defaults, pure,
                               int(law.transverse_material.get("shear_degree", SHEAR_DEGREE)))


def carried_laws(law):
    """``(shear_law, pure_shear_law or None)``: the laws that a law made by
    :func:`material_law` carries beside its own compaction."""
    carried = law.transverse_material
    if not carried:
        raise LawError("the law carries no material from cells (a plate-compression law: "
                       "TransverseMaterial.from_law builds its calibrated material)")
    from .law import Law
    pure = carried.get("pure_shear_law")
    return (Law.from_dict(carried["shear_law"]),
            None if pure is None else Law.from_dict(pure))


def _validity_points(laws):
    """The corners and the centre of the factors' common validity (their intersection)."""
    import itertools
    names = sorted(set().union(*(law.regressors.names for law in laws)))
    ranges = []
    for n in names:
        lo = max(float(law.validity[n]["min"]) for law in laws if n in law.validity)
        hi = min(float(law.validity[n]["max"]) for law in laws if n in law.validity)
        if lo > hi:
            raise LawError(f"the cell laws' validities of {n!r} do not overlap")
        ranges.append((lo, hi))
    corners = [dict(zip(names, c)) for c in itertools.product(*ranges)]
    return corners + ([{n: 0.5 * (lo + hi) for n, (lo, hi) in zip(names, ranges)}]
                      if names else [])


def _tangent_check(law, laws):
    rows = []
    for at in _validity_points(laws) or [{}]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ev = tangent_eigenvalues(law_material(law, at, defaults="middle"))
        rows.append({"at": {k: float(v) for k, v in at.items()},
                     "positive_definite": bool(ev.positive_definite.all()),
                     "smallest_eigenvalue_Pa": float(ev.eigenvalue_min.min()),
                     "paths_not_positive_definite": [
                         str(p) for p in ev.path.values
                         if not bool(ev.positive_definite.sel(path=p).all())]})
    return {"positive_definite": all(r["positive_definite"] for r in rows),
            "checked": "the symmetric part of the Jaumann tangent on the uniaxial, "
                       "biaxial and pure-shear paths, 25 strains each to the tables' "
                       "end, at the corners and the centre of the factors' validity",
            "points": rows}


def tangent_eigenvalues(material, strain_max=None, points=25):
    """The smallest and largest eigenvalue of the symmetric part of the material's
    Jaumann tangent (``material.tangent``) along each cell path (``path`` × ``strain``),
    in the material's stress unit. The uniaxial and biaxial paths run to the tables'
    end (``strain_max`` default: the strain at which Jt reaches the last knot), the
    shear path to the uniaxial path's strain; ``positive_definite`` says where the
    smallest is > 0."""
    jt_min = float(material.knots[-1])
    ends = {"uniaxial": 1.0 - jt_min, "biaxial": 1.0 - np.sqrt(jt_min), "shear": 1.0 - jt_min}
    lo, hi = [], []
    grid = np.linspace(0.0, 1.0, int(points))
    for path in PATHS:
        strain = grid * (ends[path] if strain_max is None else strain_max)
        K = material.tangent(cell_gradient(path, strain))
        ev = np.linalg.eigvalsh(0.5 * (K + np.swapaxes(K, -1, -2)))
        lo.append(ev[:, 0])
        hi.append(ev[:, -1])
    unit = material.stress_unit
    ds = xr.Dataset(
        {"eigenvalue_min": (("path", "step"), np.array(lo), {"units": unit, "long_name":
          "smallest eigenvalue of the symmetric part of the Jaumann tangent"}),
         "eigenvalue_max": (("path", "step"), np.array(hi), {"units": unit, "long_name":
          "largest eigenvalue of the symmetric part of the Jaumann tangent"})},
        coords={"path": list(PATHS), "strain": (("path", "step"), np.array(
            [grid * (ends[p] if strain_max is None else strain_max) for p in PATHS]),
            {"units": "1", "long_name": "cell path strain"})})
    ds["positive_definite"] = ds.eigenvalue_min > 0
    ds.positive_definite.attrs.update(units="1", long_name="smallest eigenvalue > 0")
    return ds


def _replicate_means(cube):
    """The cube's force and stresses, each design point's mean over its usable
    replicates (status 1, every increment converged)."""
    ok = cube.converged.astype(bool).all("strain")
    if "status" in cube:
        ok &= cube.status == 1
    out = xr.Dataset({k: cube[k].where(ok) for k in ("force", "stress_xx", "stress_yy")})
    return out.mean("replicate", keep_attrs=True) if "replicate" in out.dims else out


def check_cells(material, cube, path=None, floor=RELATIVE_FLOOR):
    """What ``material`` predicts on the cells of ``cube``, beside their replicate means.

    ``material``: a :class:`~multiscale_tow.law.transverse.TransverseMaterial` (stress
    in Pa) used at every design point of the cube, or a callable ``at -> material``
    (``at``: the point's factor values by name). ``path``: the cube's cell path (read
    from its ``base_scene``; refused if another is given). Returns a Dataset over the
    cube's design dimensions and ``strain``: the micro and predicted ``stress_xx``,
    ``stress_yy``, the mean pressure ``mean_pressure`` = −(σxx + σyy)/2 and the
    deviator ``deviator`` = σxx − σyy [Pa], and the relative errors
    (predicted − micro) / |micro| of the last two, NaN where |micro| is below ``floor``
    of its curve's largest magnitude (and at ε = 0)."""
    lateral, own = cell_loading(cube)
    if lateral != "periodic" or own not in PATHS:
        raise LawError("check_cells needs a cube of periodic cells on one path (base scene "
                       f"loading.lateral = 'periodic'); this cube has loading.lateral = "
                       f"{lateral!r}, loading.path = {own!r}")
    if path is not None and path != own:
        raise LawError(f"path = {path!r}, but the cube's cells are on the {own!r} path")
    stacked, names = stack_points(_replicate_means(cube))
    strain = cube.strain.values.astype(float)
    F = cell_gradient(own, strain)
    pts = stacked.point
    pred = np.full((pts.size, strain.size, 2), np.nan)
    for i in range(pts.size):
        at = {n: float(stacked[n].values[i]) for n in names} if names else {}
        m = material(at) if callable(material) and not hasattr(material, "cauchy") else material
        if m.stress_unit != "Pa":
            raise LawError(f"the material's stresses are in {m.stress_unit}; build it in "
                           "SI units (Pa) to compare with the cells")
        s = m.cauchy(F)
        pred[i, :, 0], pred[i, :, 1] = s[:, 1, 1], s[:, 2, 2]
    micro = np.stack([stacked[f"stress_{k}"].transpose("point", "strain").values
                      for k in ("xx", "yy")], axis=-1)
    out = {}
    units = {"units": "Pa"}
    for tag, v in (("micro", micro), ("predicted", pred)):
        xx, yy = v[..., 0], v[..., 1]
        for key, val, long in (
                ("stress_xx", xx, "cell stress sigma_xx (tension positive)"),
                ("stress_yy", yy, "cell stress sigma_yy (tension positive)"),
                ("mean_pressure", -(xx + yy) / 2, "mean pressure -(sigma_xx + sigma_yy)/2"),
                ("deviator", xx - yy, "stress deviator sigma_xx - sigma_yy")):
            src = ("replicate mean of the micro cells" if tag == "micro"
                   else "the transverse material at the cell path's F")
            out[f"{tag}_{key}"] = (("point", "strain"), val,
                                   dict(units, long_name=f"{long}: {src}"))
    for key in ("mean_pressure", "deviator"):
        m_, p_ = out[f"micro_{key}"][1], out[f"predicted_{key}"][1]
        scale = np.nanmax(np.abs(m_), axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.where((np.abs(m_) > floor * scale) & (strain > 0), (p_ - m_) / np.abs(m_),
                           np.nan)
        out[f"relative_error_{key}"] = (("point", "strain"), rel, {
            "units": "1", "long_name": f"(predicted - micro) / |micro| of the {key}; NaN "
            f"where |micro| < {floor:g} x its curve's largest"})
    ds = xr.Dataset(out, coords={"point": pts, "strain": cube.strain})
    ds = ds.unstack("point") if names and "point" in ds.indexes else ds.squeeze("point", drop=True)
    ds = ds.transpose(..., "strain")
    ds.attrs.update(path=own, floor=floor, definition=(
        "predicted: sigma of law.transverse.TransverseMaterial.cauchy at F = diag(1, "
        "lambda_x, lambda_y) (fibre out of plane); micro: the mean over the usable "
        "replicates of each design point"))
    return ds
