"""How good a fitted law is: cross-validated errors, rupture, monotonicity, scatter.

Errors are honest: the points held out for the continuum check are never used, and the
remaining points are scored by k-fold cross-validation over design points
(leave-one-point-out up to 10 points): each fold is fitted without its points and
predicts them. A point's error curve is ``|p_law − p_micro| / max p_micro`` over its
strains (p_micro: the replicate mean of a design point); ``rms_relative_error`` and
``max_relative_error`` are the RMS and the maximum over all held-out points and
strains > 0, ``rms_standard_error`` the standard error of the RMS. The pointwise
(local) error ``|p_law − p_micro| / p_micro`` is summarised per strain
(:func:`local_error_summary`) and scored (:func:`pointwise_score`): the median over
the strains ≥ 2 % (where the reference's own standard error is below 5 %, when
replicates give it) of the median over the held-out curves; this score chooses the law.

Beside the errors: the coating rupture strain as a log-linear function of the factors
(:func:`fit_rupture`), whether a law rises on every fitted point
(:func:`check_monotone`), and the seed-to-seed scatter of the pressure over packing
replicates (:func:`replicate_scatter`).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .law import ValidityWarning

__all__ = ["cross_validate", "local_error_summary", "local_error_text", "fit_rupture",
           "check_monotone", "replicate_scatter", "pointwise_score", "training_score",
           "replicates_needed", "DIVERGED", "SCORE_FROM", "NOISE_LIMIT"]

DIVERGED = 10.0       #: a cross-validated RMS error above this (1,000 %) is reported as diverged
SCORE_FROM = 0.02     #: smallest strain the pointwise score counts (the onset is round-off)
NOISE_LIMIT = 0.05    #: a strain counts where the reference's relative standard error is below
BOOTSTRAP_DRAWS = 200  #: resamples of the held-out curves for the score's standard error


# -- cross-validation -----------------------------------------------------------------
def cross_validate(data, train, fit_law, seed=0):
    """The cross-validated scores of one way of fitting on the rows ``train`` of
    ``data``: ``fit_law(rows)`` is the law fitted on ``rows``. Each fold (design points,
    every replicate of a point together, :func:`_folds`) is fitted without its points
    and predicts them. Returns the scores (fractions; ``None`` where the fit diverged),
    with ``local`` the pointwise summary."""
    errs, local, noise = [], [], []
    tg = np.unique(data.group[train])
    folds = ([data.rows(f) for f in _folds(tg, seed)] if len(tg) > 1 else [])
    for fold in folds:
        rest = np.setdiff1d(train, fold)
        if len(rest) == 0:
            continue
        fe = _fold_errors(fit_law(rest), data, fold)
        errs.append(fe.curve)
        local.append(fe.local)
        noise.append(fe.noise)
    e = np.concatenate(errs) if errs else np.full((1, data.strain.size), np.nan)
    e = e[:, data.strain > 0]
    with np.errstate(all="ignore"):
        rms, mx = float(np.sqrt(np.nanmean(e ** 2))), float(np.nanmax(e))
    diverged = not (np.isfinite(rms) and rms <= DIVERGED and np.isfinite(mx))
    scores = {"rms_relative_error": None if diverged else rms,
              "max_relative_error": None if diverged else mx,
              "rms_standard_error": None if diverged else _rms_standard_error(e),
              "diverged": bool(diverged),
              "folds": len(folds)}
    if not diverged:
        local = np.concatenate(local) if local else np.zeros((0, data.strain.size))
        noise = np.concatenate(noise) if noise else None
        scores["local"] = local_error_summary(local, data.strain, noise)
        scores.update(pointwise_score(local, data.strain, noise, seed))
    return scores


def _score_columns(strain, noise):
    """The strains the pointwise score counts, and in words which: ≥ SCORE_FROM, and
    where replicates give the reference's standard error (median over the curves),
    only those below NOISE_LIMIT (all ≥ SCORE_FROM where none is)."""
    cols = strain >= SCORE_FROM - 1e-12
    if noise is None or not np.isfinite(noise).any():
        return cols, "strain >= 2 % (no replicates: no reference standard error)"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        se = np.nanmedian(noise, axis=0)
    quiet = cols & (se < NOISE_LIMIT)
    if quiet.any():
        return quiet, "strain >= 2 % where the reference's standard error < 5 %"
    return cols, ("strain >= 2 % (the reference's standard error is >= 5 % at every "
                  "strain: all of them)")


def _strain_medians(e):
    """The median over the curves (rows) of ``e`` at each strain (NaN where none)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(e, axis=0)


def _median_of_medians(e):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.nanmedian(_strain_medians(e)))


def pointwise_score(local, strain, noise=None, seed=0):
    """The scores of a law's pointwise errors ``local`` (curves, strains) on the
    held-out curves, over the counted strains (:func:`_score_columns`): the largest
    over those strains of the median over the curves (``pointwise_worst``, the score
    that admits a law: a forming code reads every strain), the median over them of
    that median (``pointwise_median``, which chooses among the admitted laws of as few
    regressions), the largest over strains and curves
    (``pointwise_max``), and the standard errors of the first two by a bootstrap over
    the curves (NaN with fewer than two).

    >>> e = np.array([[0.0, 0.1, 0.2], [0.0, 0.3, 0.4]])
    >>> s = pointwise_score(e, np.array([0.0, 0.02, 0.04]))
    >>> [round(s[k], 6) for k in ("pointwise_worst", "pointwise_median", "pointwise_max")]
    [0.3, 0.25, 0.4]
    """
    cols, basis = _score_columns(strain, noise)
    e = local[:, cols]
    if e.size == 0 or not np.isfinite(e).any():
        return {"pointwise_worst": None, "pointwise_median": None, "pointwise_max": None,
                "pointwise_worst_standard_error": None, "pointwise_standard_error": None,
                "pointwise_strains": []}
    # the per-strain medians once, of the curves and of each bootstrap draw of them
    by_strain = _strain_medians(e)
    worst, med = float(np.nanmax(by_strain)), float(np.nanmedian(by_strain))
    se = se_worst = float("nan")
    if e.shape[0] >= 2:
        rng = np.random.default_rng(seed + 2)
        draws = rng.integers(0, e.shape[0], (BOOTSTRAP_DRAWS, e.shape[0]))
        drawn = np.array([_strain_medians(e[d]) for d in draws])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            se = float(np.std(np.nanmedian(drawn, axis=1), ddof=1))
            se_worst = float(np.std(np.nanmax(drawn, axis=1), ddof=1))
    return {"pointwise_worst": worst, "pointwise_median": med,
            "pointwise_max": float(np.nanmax(e)),
            "pointwise_worst_standard_error": se_worst, "pointwise_standard_error": se,
            "pointwise_strains": strain[cols].tolist(), "pointwise_basis": basis}


def training_score(law, data, rows, strains):
    """The pointwise median (as :func:`pointwise_score`) of ``law`` on the design points
    it was fitted on (rows ``rows``), at ``strains``: its misfit, which more design
    points do not remove."""
    fe = _fold_errors(law, data, np.asarray(rows))
    cols = np.isin(np.round(data.strain, 12), np.round(np.asarray(strains, float), 12))
    e = fe.local[:, cols]
    return _median_of_medians(e) if e.size and np.isfinite(e).any() else None


def _folds(idx, seed=0, k=10):
    """Leave-one-point-out up to k points, else k folds of shuffled points."""
    if len(idx) <= k:
        return [np.array([i]) for i in idx]
    rng = np.random.default_rng(seed + 1)
    return np.array_split(rng.permutation(idx), k)


def _predict(law, data, idx):
    fac = {n: data.factors[idx, j] for j, n in enumerate(data.names)}
    out = np.empty((len(idx), data.strain.size))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        for r, i in enumerate(idx):
            out[r] = law.stress(data.strain, **{k: v[r] for k, v in fac.items()})
    return out


@dataclass(frozen=True)
class FoldErrors:
    """The errors of a law on the design points of one fold, one row per point."""
    curve: np.ndarray    # (points, strains) |p_law - p_micro| / max p_micro
    local: np.ndarray    # (points, strains) |p_law - p_micro| / p_micro (NaN: p_micro <= 0)
    noise: np.ndarray    # (points, strains) standard error of each mean over it (NaN: one row)


def _fold_errors(law, data, fold):
    """Errors of a law on held-out rows: against each design point's replicate mean (the
    law stands for the ensemble; the seed-to-seed scatter is reported on its own)."""
    groups, first = np.unique(data.group[fold], return_index=True)
    rows = [data.p[fold][data.group[fold] == g] for g in groups]
    truth = np.array([r.mean(axis=0) for r in rows])
    pred = _predict(law, data, fold[first])
    # the standard error of each held-out mean, relative to it (NaN without replicates)
    with np.errstate(all="ignore"):
        noise = np.array([r.std(axis=0, ddof=1) / np.sqrt(len(r)) if len(r) > 1
                          else np.full(r.shape[1], np.nan) for r in rows]) / truth
    return FoldErrors(_curve_errors(pred, truth), _local_errors(pred, truth), noise)


def _local_errors(pred, truth):
    """Pointwise relative errors |p_law − p_micro| / p_micro (NaN where the micro
    pressure is not positive)."""
    with np.errstate(all="ignore"):
        return np.where(truth > 0, np.abs(pred - truth) / truth, np.nan)


def local_error_summary(local, strain, noise=None):
    """Per strain > 0: the median and the largest pointwise relative error over the
    held-out curves of the cross-validation (None where no curve has a positive
    pressure); with replicates also the median relative standard error of those
    curves (the replicate means) themselves."""
    pos = np.flatnonzero(strain > 0)

    def per_strain(a, reduce):
        cols = [a[:, k][np.isfinite(a[:, k])] if a.size else np.zeros(0) for k in pos]
        return [float(reduce(c)) if c.size else None for c in cols]
    out = {"strain": strain[pos].tolist(), "median": per_strain(local, np.median),
           "max": per_strain(local, np.max)}
    se = per_strain(noise, np.median) if noise is not None else []
    if any(v is not None for v in se):
        out["mean_standard_error"] = se
    out["definition"] = ("|p_law - p_micro| / p_micro at each strain, over the held-out "
                         "curves of the cross-validation (p_micro: the replicate mean); "
                         "mean_standard_error: the median over those curves of the "
                         "replicate mean's standard error (std / sqrt(N)) over the mean")
    return out


def local_error_text(law, picks=4):
    """The pointwise cross-validated error in one line, at ``picks`` strains spread over
    the validity (median / max over the held-out curves), or '' if there is none."""
    loc = (law.cross_validation or {}).get("local") or {}
    strain = loc.get("strain") or []
    if not strain:
        return ""
    at = sorted({int(round(i)) for i in np.linspace(0, len(strain) - 1, picks)})
    parts = [f"{strain[i]:g}: {_pct_or(loc['median'][i])} / {_pct_or(loc['max'][i])}"
             for i in at]
    text = ("pointwise error |p_law - p_micro| / p_micro of the cross-validation "
            "(median / max), by strain: " + "; ".join(parts))
    se = loc.get("mean_standard_error")
    if se:
        text += ("; the held-out replicate means' own standard error (median): "
                 + " / ".join(_pct_or(se[i]) for i in at))
    return text


def _pct_or(v):
    return "n/a" if v is None else f"{100 * v:.3g} %"


def _curve_errors(pred, truth):
    scale = np.nanmax(np.abs(truth), axis=1, keepdims=True)
    return np.abs(pred - truth) / scale


def _rms_standard_error(e):
    """Standard error of a cross-validated RMS error from its held-out curves (rows of
    ``e``): of their mean squared errors, std / √n, through the square root (delta
    method); NaN with fewer than two curves."""
    mse = np.nanmean(e ** 2, axis=1)
    mse = mse[np.isfinite(mse)]
    if mse.size < 2:
        return float("nan")
    rms = float(np.sqrt(mse.mean()))
    return float(mse.std(ddof=1) / np.sqrt(mse.size) / (2 * max(rms, 1e-300)))


# -- beside the errors -------------------------------------------------------------------
def _relative_std(data, g):
    """std/mean of the pressure over the replicates of design point ``g`` per strain
    (ddof = 1; NaN where the mean is not positive), or None with fewer than two."""
    rows = data.rows([g])
    if len(rows) < 2:
        return None
    p = data.p[rows]
    mean = p.mean(axis=0)
    with np.errstate(all="ignore"):
        return np.where(mean > 0, p.std(axis=0, ddof=1) / mean, np.nan)


def replicates_needed(data, rows, limit=NOISE_LIMIT):
    """How many packing replicates bring the reference's standard error (std/√n of a
    design point's mean, relative to it) below ``limit`` at every strain ≥ 2 %: per
    strain, the median over the design points of ``rows`` of the relative std s gives
    n = ⌈(s / limit)²⌉; the largest over the strains, and where. Empty without
    replicates."""
    rel = [r for g in np.unique(data.group[rows]) if (r := _relative_std(data, g)) is not None]
    if data.replicates < 2 or not rel:
        return {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = np.nanmedian(np.array(rel), axis=0)
    cols = (data.strain >= SCORE_FROM - 1e-12) & np.isfinite(s)
    if not cols.any():
        return {}
    need = np.ceil((s[cols] / limit) ** 2)
    k = int(np.argmax(need))
    return {"replicates": int(data.replicates), "for_standard_error": limit,
            "replicates_needed": int(max(need[k], 2)),
            "at_strain": float(data.strain[cols][k]),
            "median_relative_std": float(s[cols][k]),
            "definition": "n = ceil((s / 0.05)^2), s: the median over the fitted design "
                          "points of std/mean over replicates, at the strain >= 2 % that "
                          "needs the most"}


def replicate_scatter(data, rows=None) -> dict:
    """Seed-to-seed scatter of the pressure over the design points of ``rows`` (the
    fitted ones; default all): per strain, the largest (over design points) relative
    standard deviation of the replicates; ``max_relative_std`` its maximum over the
    strains of ``validity`` (strain > 0). Empty without replicates."""
    if data.replicates < 2:
        return {}
    rel = np.full(data.strain.size, np.nan)
    points = 0
    groups = np.unique(data.group if rows is None else data.group[rows])
    for g in groups:
        r = _relative_std(data, g)
        if r is None:
            continue
        points += 1
        rel = np.fmax(rel, r)
    if points == 0:
        return {}
    pos = data.strain > 0
    rel[~pos] = np.nan          # at zero strain the pressure is round-off: no scatter
    return {"replicates": int(data.replicates), "max_relative_std": float(np.nanmax(rel[pos])),
            "design_points": int(points), "strain": data.strain.tolist(),
            "relative_std": [None if not np.isfinite(v) else float(v) for v in rel],
            "definition": "per strain: the largest over design points of std/mean of the "
                          "pressure over packing replicates (ddof = 1), fitted design points "
                          "only; max_relative_std: its maximum over the strains > 0 of "
                          "validity; null at strain 0"}


def fit_rupture(data, reg, idx=None):
    """Coating rupture strain as a log-linear function of the factors.

    Points whose coating did not rupture within the cube's strains are censored
    (rupture beyond the last strain): they are counted, not fitted. Needs more ruptured
    points than coefficients; the fit error is the RMS of the log residuals (≈ relative).
    """
    e = data.rupture
    if e is None:
        return {}
    use = np.zeros(len(e), bool)
    use[np.arange(len(e)) if idx is None else idx] = True   # the fitted points only
    done = use & np.isfinite(e) & (e > 0)
    out = {"model": "log-linear in the factors, like the law's parameters",
           "points_ruptured": int(done.sum()), "points_censored": int((use & ~done).sum()),
           "censored_means": f"no rupture up to strain {float(data.strain.max()):g}",
           "coefficients": None}
    if done.sum() <= reg_size(reg):
        out["note"] = "too few ruptured points to fit"
        return out
    X = reg.matrix({n: data.factors[done, j] for j, n in enumerate(data.names)},
                   int(done.sum()))
    y = np.log(e[done])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ coef
    out.update(coefficients=coef.tolist(), rms_log_error=float(np.sqrt(np.mean(res ** 2))),
               max_log_error=float(np.abs(res).max()))
    return out


def reg_size(reg):
    """The number of coefficients of one log-linear regression on ``reg``."""
    return 1 + len(reg.names)


def check_monotone(law, data, idx):
    """Whether ``law`` rises at every fitted row ``idx``: a positive tangent and an
    increasing pressure on 199 strains up to the cube's largest."""
    dense = np.linspace(0, data.strain.max(), 200)[1:]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        for i in idx:
            fac = {n: data.factors[i, j] for j, n in enumerate(data.names)}
            if not np.all(law.tangent(dense, **fac) > 0):
                return False
            if not np.all(np.diff(law.stress(dense, **fac)) > 0):
                return False
    return True
