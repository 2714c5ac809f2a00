"""Fit a transverse-compression law to a result cube, and choose the model.

All coefficients of a law (:mod:`multiscale_tow.law.law`) are fitted at once with
``scipy.optimize.least_squares`` on log-pressure residuals (≈ relative errors) over
every fitted design point and strain > 0, weighted by p / max p of each curve; a design
point with packing replicates enters as its replicates' arithmetic mean (the
ensemble's expected pressure: the log of every replicate would fit their geometric
mean, biased low where the packings scatter). A spline law regresses log p at each
strain knot by weighted linear least squares. The covariance of a parametric law is
the heteroscedasticity-consistent sandwich (HC1), of a spline ``s² (XᵀX)⁻¹`` per knot.

:func:`fit_all` fits every model and scores each by cross-validation
(:mod:`multiscale_tow.law.validation`); :func:`fit` chooses one by the
one-standard-error rule among the laws that rise (:func:`choose`) and records its
errors, hold-out, provenance and lateral behaviour. With ``target="core"`` the law also
records ``lateral["lateral_ratio"]``, the least-squares σxx/σyy of the core, and the
meso model's stated assumptions on the shear and lateral stiffness
(``lateral["shear_ratio"]``, ``lateral["lateral_stiffness_ratio"]``).
"""
from __future__ import annotations

import datetime as _dt
import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .data import Data, prepare, split
from .law import (ALL_MODELS, MESO_SHEAR_RATIO, MONOTONE_SPLINE, SPLINES, Law, LawError,
                  Regressors)
from .models import MODELS
from .validation import (NOISE_LIMIT, check_monotone, cross_validate, fit_rupture,
                         replicate_scatter, replicates_needed, training_score)

__all__ = ["fit", "fit_all", "choose", "select_regressors", "design_points_needed", "FitResult",
           "FIT_REVISION"]

#: the revision of the fitting method, recorded in a law's provenance by ``run``: a law,
#: its exports and its check made by another revision are not reused (2: replicate
#: means, ``monotone_spline`` and the one-standard-error rule; 3: the choice by the
#: pointwise error, regressors chosen for small designs, nothing of the held-out points;
#: 4: a small design is one of fewer than 2 fitted design points a coefficient, not 3;
#: 5: a small design's cross-validation folds may keep as many factors as its law;
#: 6: the choice by the worst strain's pointwise error, not the median over strains;
#: 7: among the laws within one standard error of the best at the worst strain and of
#: as few regressions, the median over strains decides, not the worst strain)
FIT_REVISION = 7
WEIGHT_FLOOR = 1e-3   #: smallest weight (and floor for the spline's log) relative to a curve's peak
#: a regression needs this many fitted design points per coefficient (as many residual
#: degrees of freedom as coefficients), or it keeps only the intercept and the strongest
#: factors. With 3 the default cube (13 fitted points, 5 coefficients) dropped
#: coating_thickness, and its continuum check went from 12.3 % to 37.6 % (measured)
POINTS_PER_COEFFICIENT = 2


# -- the regressors the data support -----------------------------------------------------
def select_regressors(data, rows, points=None):
    """The regressors of a law fitted on ``rows`` (:class:`Regressors`), and in words
    what was kept. Every factor with more than one level, while the fitted design points
    number at least ``POINTS_PER_COEFFICIENT`` per coefficient of one regression; else
    the intercept and at most ``max(n // POINTS_PER_COEFFICIENT, 2) − 1`` factors: the
    set with the lowest leave-one-point-out pointwise error of log-linear regressions of
    log p at each strain ≥ 2 % (:func:`_loo_knot_error`; replicates averaged), fewer
    factors on a tie.

    ``points`` is the ``n`` of that rule where it is not the number of design points
    in ``rows``: a cross-validation fold passes the count of the law it scores, so that
    the fold chooses among as many factors as that law may keep (with its own n − 1
    points a fold of a 6-point fit would keep one factor where the law keeps two)."""
    full = Regressors.from_factors(data.names, data.factors[rows])
    mean, mrows = data.means(rows)
    n, k = (len(mrows) if points is None else int(points)), 1 + len(full.names)
    info = {"fitted_design_points": int(n), "coefficients_all_factors": int(k),
            "rule": f"all factors while fitted design points >= {POINTS_PER_COEFFICIENT} x "
                    "coefficients of one regression; else the intercept and the set of at "
                    "most max(n // 2, 2) - 1 factors with the lowest leave-one-out pointwise error "
                    "of log p regressed at each strain >= 2 %"}
    keep = max(n // POINTS_PER_COEFFICIENT, 2) - 1     # one factor at least
    if n >= POINTS_PER_COEFFICIENT * k or keep >= len(full.names):
        return full, dict(info, coefficients=k, factors_dropped=[], saturated=False)
    X = full.matrix({nm: mean.factors[mrows, j] for j, nm in enumerate(mean.names)},
                    len(mrows))
    p = mean.p[mrows][:, mean.strain >= 0.02 - 1e-12]
    logp = np.log(np.maximum(p, WEIGHT_FLOOR * p.max(axis=1, keepdims=True)))
    sets = [c for size in range(keep + 1)
            for c in itertools.combinations(range(len(full.names)), size)]
    err = [_loo_knot_error(X[:, [0] + [j + 1 for j in c]], logp) for c in sets]
    chosen = sets[int(np.argmin(err))]
    reg = Regressors(*(tuple(v[j] for j in chosen) for v in
                       (full.names, full.kinds, full.centre, full.scale)))
    dropped = [nm for j, nm in enumerate(full.names) if j not in chosen]
    return reg, dict(info, coefficients=1 + len(chosen), factors_dropped=dropped,
                     saturated=True)


def _loo_knot_error(X, logp):
    """The leave-one-out pointwise error of least-squares regressions of ``logp``
    (points, strains) on ``X``: the median over strains of the median over points of
    |exp(Δ) − 1|, Δ the deleted residual r / (1 − h) (h: the leverage)."""
    coef, *_ = np.linalg.lstsq(X, logp, rcond=None)
    h = np.einsum("ij,jk,ik->i", X, np.linalg.pinv(X.T @ X), X)
    with np.errstate(all="ignore"):
        d = (logp - X @ coef) / (1 - h)[:, None]
    e = np.abs(np.expm1(np.where(np.isfinite(d), d, np.inf)))
    return float(np.median(np.median(e, axis=0)))


# -- fitting one model ----------------------------------------------------------------
def _fit_parametric(model, data, idx, reg):
    m = MODELS[model]
    X = reg.matrix({n: data.factors[idx, j] for j, n in enumerate(data.names)}, len(idx))
    mask = data.strain > 0
    eps = data.strain[mask]
    p = data.p[idx][:, mask]
    good = p > 0
    npar = len(m.params)
    eps_all = np.broadcast_to(eps, p.shape)[good]
    rows = np.broadcast_to(np.arange(len(idx))[:, None], p.shape)[good]
    logp = np.log(p[good])
    vf0 = data.vf0[idx][rows]
    # log residuals weighted by p / max p of the curve: to first order the error the
    # cross-validation scores (|Δp| / max p), so the near-zero onset of a disordered
    # tow does not dominate the fit (a floor keeps every strain in it)
    weight = np.maximum((p / np.max(p, axis=1, keepdims=True))[good], WEIGHT_FLOOR)

    def resid(c):
        coef = c.reshape(npar, -1)
        th = np.exp(X @ coef.T)[rows]
        with np.errstate(all="ignore"):
            pm = m.stress(eps_all, th, vf0)
        return weight * np.where(pm > 0, np.log(np.maximum(pm, 1e-300)) - logp, 50.0)

    best = None
    for start in _starts(model, data, idx):
        c0 = np.zeros((npar, X.shape[1]))
        c0[:, 0] = np.log(start)
        # bounded log-coefficients keep degenerate fits (e.g. an exponential on a
        # concave curve, B -> 0 with A -> inf) finite
        c0 = np.clip(c0, -45, 45)
        sol = least_squares(resid, c0.ravel(), method="trf", x_scale="jac", max_nfev=300,
                            bounds=(-50, 50))
        if best is None or sol.cost < best.cost:
            best = sol
    # the weights are not the inverse noise of the data, so the covariance is the
    # heteroscedasticity-consistent sandwich (HC1), not s² (JᵀJ)⁻¹
    J, r = best.jac, best.fun
    n, k = J.shape
    bread = np.linalg.pinv(J.T @ J)
    meat = (J * (r * r)[:, None]).T @ J
    cov = bread @ meat @ bread * (n / max(n - k, 1))
    return best.x.reshape(npar, -1), cov


def _starts(model, data, idx):
    pmax = float(np.nanmax(data.p[idx]))
    emax = float(data.strain.max())
    if model == "power":
        return [(pmax / emax, 1.0), (pmax / emax ** 0.5, 0.5)]
    if model == "exponential":
        return [(pmax / 1.718, 1.0 / emax), (pmax / 147.4, 5.0 / emax)]
    vf0 = float(np.nanmean(data.vf0[idx]))
    return [(pmax / (vf0 ** 5 * ((1 - emax) ** -5 - 1)), 5.0),
            (pmax / (vf0 * ((1 - emax) ** -1 - 1)), 1.0)]


def _fit_spline(data, idx, reg, increments=False):
    X = reg.matrix({n: data.factors[idx, j] for j, n in enumerate(data.names)}, len(idx))
    mask = data.strain > 0
    raw = data.p[idx][:, mask]
    if increments:
        # monotone_spline: the rise of p from the knot before (a mean that falls there,
        # a rearranging packing, counts as the floor below)
        raw = np.diff(raw, axis=1, prepend=0.0)
    peak = np.max(raw, axis=1, keepdims=True)
    # a curve that is still ~0 at a knot (a loose tow before it carries load) has no log:
    # floor it at WEIGHT_FLOOR of its peak, and weight each knot's regression like the
    # parametric fits (p / max p)
    p = np.maximum(raw, WEIGHT_FLOOR * peak)
    w = np.maximum(raw / peak, WEIGHT_FLOOR)
    coef = np.empty((X.shape[1], p.shape[1]))
    for k in range(p.shape[1]):
        coef[:, k] = np.linalg.lstsq(X * w[:, k:k + 1], np.log(p[:, k]) * w[:, k],
                                     rcond=None)[0]
    res = np.log(p) - X @ coef
    dof = max(res.shape[0] - X.shape[1], 1)
    s2 = (res ** 2).sum(0) / dof
    inv = np.linalg.pinv(X.T @ X)
    cov = np.zeros((coef.size, coef.size))
    r = X.shape[1]
    for k in range(coef.shape[1]):
        cov[k * r:(k + 1) * r, k * r:(k + 1) * r] = s2[k] * inv
    return coef.T, cov


def _make_law(model, data, idx, reg):
    # an ensemble's law is fitted to its design points' replicate means
    mean, rows = data.means(idx)
    if model in SPLINES:
        coef, cov = _fit_spline(mean, rows, reg, increments=model == MONOTONE_SPLINE)
        knots = data.strain[data.strain > 0]
    else:
        coef, cov = _fit_parametric(model, mean, rows, reg)
        knots = None
    X = reg.matrix({n: data.factors[idx, j] for j, n in enumerate(data.names)}, len(idx))
    vf_coef, *_ = np.linalg.lstsq(X, np.log(data.vf0[idx]), rcond=None)
    validity = {"strain": {"min": 0.0, "max": float(data.strain.max())}}
    for j, n in enumerate(data.names):
        validity[n] = {"min": float(data.factors[idx, j].min()),
                       "max": float(data.factors[idx, j].max())}
    return Law(model=model, target="", regressors=reg, coefficients=coef, covariance=cov,
               validity=validity, knots=knots, vf0={"coefficients": vf_coef.tolist()})


# -- every model, and the choice ----------------------------------------------------------
@dataclass(frozen=True)
class FitResult:
    """Every model fitted to one cube (:func:`fit_all`)."""
    laws: dict            # model name -> Law fitted on the rows ``train``
    scores: dict          # model name -> its cross-validated scores
    data: Data            # the cube's usable points
    train: np.ndarray     # rows of ``data`` fitted (and cross-validated)
    held: np.ndarray      # rows of ``data`` held out (never used)


def fit_all(cube, models=ALL_MODELS, target="pressure", exclude_unstable=False,
            include_irreproducible=False,
            hold_out=0.2, seed=0) -> FitResult:
    """Fit every model, each scored by cross-validation on the rows it is fitted on."""
    for m in models:
        if m not in ALL_MODELS:
            raise LawError(f"unknown model {m!r}; choose one of {', '.join(ALL_MODELS)}")
    data = prepare(cube, target, exclude_unstable, include_irreproducible)
    # hold out and cross-validate design points, every replicate of a point together
    train, held = split(data, seed, hold_out)
    reg, info = select_regressors(data, train)
    scores, laws = {}, {}
    points = info["fitted_design_points"]
    for m in models:
        def fit_law(rows, m=m):
            # each fold chooses its own regressors (the choice is part of the fit),
            # among as many factors as the law fitted on every point may keep
            return _make_law(m, data, rows, select_regressors(data, rows, points)[0])
        scores[m] = cross_validate(data, train, fit_law, seed)
        laws[m] = _make_law(m, data, train, reg)
    return FitResult(laws, scores, data, train, held)


def _regressions(model, n_knots):
    """The number of log-linear regressions of a model, for the one-standard-error
    rule: a spline has one per strain knot, a parametric law one per parameter."""
    return n_knots if model in SPLINES else len(MODELS[model].params)


def choose(scores, models, n_knots):
    """The model ``fit`` picks: among the laws that rise (all, where none does), the one
    with the fewest regressions whose pointwise CV score (``pointwise_worst``, the
    worst strain's median error over the held-out curves:
    :func:`~multiscale_tow.law.validation.pointwise_score`) is within one standard
    error of the lowest (the one-standard-error rule of cross-validation: a difference
    the held-out curves cannot resolve does not buy a law with more parameters); among
    those of as few regressions, the lowest median over strains (``pointwise_median``:
    their worst strains are already within one standard error of the best), then the
    lowest score, then the lowest largest pointwise error.

    >>> scores = {"power": {"monotone": True, "pointwise_worst": 0.9,
    ...                     "pointwise_worst_standard_error": 0.05, "pointwise_median": 0.10},
    ...           "spline": {"monotone": True, "pointwise_worst": 0.16,
    ...                      "pointwise_worst_standard_error": 0.02, "pointwise_median": 0.15}}
    >>> choose(scores, ["power", "spline"], n_knots=20)
    'spline'
    """
    rising = [m for m in models if scores[m]["monotone"]] or list(models)
    score = {m: scores[m].get("pointwise_worst") for m in rising
             if scores[m].get("pointwise_worst") is not None}
    if not score:
        return rising[0]
    best = min(score, key=score.get)
    se = scores[best].get("pointwise_worst_standard_error")
    limit = score[best] + (se if se is not None and np.isfinite(se) else 0.0)
    near = [m for m in score if score[m] <= limit]
    return min(near, key=lambda m: (_regressions(m, n_knots),
                                    scores[m].get("pointwise_median") or 0.0, score[m],
                                    scores[m].get("pointwise_max") or 0.0))


def fit(cube, model=None, target="pressure", exclude_unstable=False, hold_out=0.2, seed=0,
        include_irreproducible=False):
    """The best law for a cube or the one named.

    The best is chosen among the laws that increase monotonically over the fitted
    points (a forming code needs a loading curve that rises; only when none does, among
    all, with ``monotone = False``) by the one-standard-error rule (:func:`choose`): the
    simplest whose cross-validated pointwise error is within a standard error of the
    lowest. Nothing of the held-out points enters the law file but which they are."""
    models = ALL_MODELS if model is None else (model,)
    res = fit_all(cube, models, target, exclude_unstable, include_irreproducible,
                  hold_out, seed)
    laws, scores, data, train, held = res.laws, res.scores, res.data, res.train, res.held
    for m in models:
        scores[m]["monotone"] = bool(check_monotone(laws[m], data, train))
    best = model or choose(scores, models, int(np.sum(data.strain > 0)))
    law = laws[best]
    law.target = target
    law.cross_validation = dict(scores[best], model=best, scheme=(
        "leave-one-point-out" if len(np.unique(data.group[train])) <= 10
        else "10-fold over design points"), error_definition=(
        "|p_law - p_micro| / max(p_micro) per held-out curve, strain > 0"),
        choice=("pointwise_worst: the largest over pointwise_strains of the median over "
                "the held-out curves of |p_law - p_micro| / p_micro; the rising law with "
                "the fewest regressions within one pointwise_worst_standard_error "
                "(bootstrap over the curves) of the lowest, then the lowest "
                "pointwise_median"),
        all_models=scores)
    # one entry per held-out design point (its replicates share the factor values)
    first = held[np.unique(data.group[held], return_index=True)[1]] if len(held) else held
    law.held_out = [{n: float(data.factors[i, j]) for j, n in enumerate(data.names)}
                    for i in first]
    counts = dict(data.counts)
    if data.unstable is not None and "unstable" in counts:
        counts["unstable"] = int(data.unstable[train].sum())   # of the fitted points only
    law.excluded = dict(counts, held_out=int(len(held)),
                        held_out_design_points=len(law.held_out))
    law.provenance = dict(data.provenance, fitted=_dt.datetime.now(_dt.timezone.utc)
                          .isoformat(timespec="seconds"))
    law.lateral = _lateral(data, train)
    law.monotone = scores[best]["monotone"]
    law.rupture = fit_rupture(data, law.regressors, train)
    law.scatter = replicate_scatter(data, train)
    law.support = _support(law, data, train, scores[best])
    return law


def design_points_needed(cv, misfit, n, k, goal=NOISE_LIMIT):
    """The fitted design points N that bring a CV error ``cv`` (at ``n`` points, ``k``
    coefficients per regression) to ``goal``, its excess over the ``misfit`` scaled as
    (n − k)/(N − k); ``n`` where it is there already, None where the misfit is not
    below the goal (or unknown).

    >>> design_points_needed(0.08, 0.03, 13, 4)      # 4 + 9 (0.0064 - 0.0009) / 0.0016
    35
    """
    if cv is None or misfit is None:
        return None
    if cv <= goal:
        return int(n)
    if misfit >= goal or n <= k:
        return None
    return int(np.ceil(k + (n - k) * (cv ** 2 - misfit ** 2) / (goal ** 2 - misfit ** 2)))


def _support(law, data, train, score):
    """What the fitted points support (:func:`select_regressors`) and what would bring
    the reference's noise and the cross-validation to 5 %: the replicates
    (:func:`~multiscale_tow.law.validation.replicates_needed`) and the design points.

    The design points are an estimate: the CV error e at n points with k coefficients
    per regression, and the law's misfit r on its own fitted points, scaled as the
    excess of a least-squares prediction error, ``e(N)² = r² + (e² − r²)(n − k)/(N − k)``;
    where r ≥ 5 % no number of points brings the CV there."""
    _, info = select_regressors(data, train)
    out = dict(info, replicates=replicates_needed(data, train))
    cv = score.get("pointwise_median")
    r = (training_score(law, data, train, score.get("pointwise_strains") or [])
         if cv is not None else None)
    n, k, goal = info["fitted_design_points"], info["coefficients"], NOISE_LIMIT
    points = {"cv_pointwise_median": cv, "fitted_misfit": r, "for_cv": goal,
              "definition": "N with r^2 + (e^2 - r^2) (n - k) / (N - k) <= 0.05^2 (e: the "
                            "CV pointwise median at n fitted points, r: the law's misfit "
                            "on them, k: coefficients per regression); null where r >= 5 %"}
    points["design_points_needed"] = design_points_needed(cv, r, n, k, goal)
    points["design_points_for_all_factors"] = POINTS_PER_COEFFICIENT * info[
        "coefficients_all_factors"]
    out["design_points"] = points
    return out


def _lateral(data, train):
    """The lateral behaviour of the fitted rows ``train``: the width, and for the core
    target the ratio of the stresses and the meso model's stated assumptions."""
    # lateral behaviour: W/W0 − 1 = c ε, least squares through the origin, over the
    # fitted points only (nothing of the held-out points enters the law)
    wr = data.width_ratio[train]
    e = np.broadcast_to(data.strain, wr.shape)
    c = float(np.sum(e * (wr - 1)) / max(np.sum(e * e), 1e-300))
    per = (np.sum(e * (wr - 1), 1) / np.maximum(np.sum(e * e, 1), 1e-300))
    lateral = {"model": "linear", "width_strain_per_strain": c,
               "std_over_points": float(per.std()),
               "definition": "W/W0 - 1 = width_strain_per_strain * strain"}
    if data.lateral_p is not None:
        # σxx = λ σyy in the core (nearly uniaxial strain there), least squares
        lp, pp = data.lateral_p[train], data.p[train]
        lam = float(np.sum(lp * pp) / max(np.sum(pp * pp), 1e-300))
        lateral.update(
            lateral_ratio=lam,
            lateral_ratio_definition="core sigma_xx / sigma_yy, least squares over the "
                                     "fitted points and strains (the meso model's C12/C22)",
            lateral_stiffness_ratio=1.0, shear_ratio=MESO_SHEAR_RATIO,
            meso_assumptions="C11/C22 = 1 (filaments touch sideways as they do "
                             "through the thickness), C66/C22 = shear_ratio: not measured "
                             "by plate compression; multiscale-tow check --shear-ratio "
                             "overrides it")
    return lateral
