"""Fit a transverse-compression law to a result cube, with cross-validated errors.

What is fitted (``target``):

* ``"pressure"`` (default): the plate force per metre over the initial tow width,
  p = F / W₀ [Pa], the quantity a forming code's tow-compression curve needs;
* ``"stress"``: the homogenised (Love–Weber) stress −σ_yy of the micro output [Pa];
* ``"core"``: the Love–Weber stress −σ_yy of the tow's core strip (``core_stress_yy``:
  the central quarter of the width, through the thickness), a material-level stress
  at the local strain ≈ the nominal strain. This is the law the meso model uses as its
  material (``multiscale-tow check``): the plate force it predicts is then not fitted.
  With this target the law also records ``lateral["lateral_ratio"]``, the least-squares
  σxx/σyy of the core, and the meso model's stated assumptions on the shear and
  lateral stiffness (``lateral["shear_ratio"]``, ``lateral["lateral_stiffness_ratio"]``).

Parameters depend on the design factors through a log-linear regression,
``log θ_k = c_k0 + Σ_j c_kj g_j(f_j)``, with ``g_j = log f_j`` for positive factors
(a power law in each factor) and the standardised value otherwise; factors with a
single level are left out. All coefficients are fitted at once with
``scipy.optimize.least_squares`` on log-pressure residuals (≈ relative errors) over
every design point and strain > 0; a design point with packing replicates enters as
its replicates' arithmetic mean (the ensemble's expected pressure: the log of every
replicate would fit their geometric mean, biased low where the packings scatter).
Uncertainties are the Gauss–Newton covariance ``s² (JᵀJ)⁻¹``.

Errors are honest: about 20 % of the points are held out (reproducibly) for the
continuum check and never used; the remaining points are scored by k-fold
cross-validation over design points (leave-one-point-out up to 10 points): each
fold is fitted without its points and predicts them. A point's error curve is
``|p_law − p_micro| / max p_micro`` over its strains; ``rms_relative_error`` and
``max_relative_error`` are the RMS and the maximum over all held-out points and
strains.

Points that failed, or with any non-converged increment, are excluded and counted;
so are points whose sensitivity check (design ``sensitivity = true``) found a force
spread above 1 %, unless ``include_irreproducible=True``.
Points whose tangent was indefinite at some increment are counted (``unstable``)
and excluded with ``exclude_unstable=True``.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.optimize import least_squares

from .models import MODELS

__all__ = ["Law", "LawError", "fit", "fit_all", "prepare"]

SPLINE = "spline"
#: the spline of log-linear regressions of the *increments* of p between the knots:
#: rising at every factor value by construction (their sum through PCHIP)
MONOTONE_SPLINE = "monotone_spline"
SPLINES = (SPLINE, MONOTONE_SPLINE)
ALL_MODELS = tuple(MODELS) + SPLINES
SPLINE_FORMULAS = {
    SPLINE: "log p at strain knots, log-linear in the factors, PCHIP in strain",
    MONOTONE_SPLINE: "log of the increments of p between strain knots, log-linear in the "
                     "factors; p at a knot is their sum, PCHIP in strain (rises everywhere)",
}


class LawError(ValueError):
    """A cube that cannot be fitted, or a bad model name."""


class ValidityWarning(UserWarning):
    """A law evaluated outside the range it was fitted on."""


# -- data ---------------------------------------------------------------------------
@dataclass
class Data:
    names: list[str]              # factor names
    factors: np.ndarray           # (P, F) factor values per point
    strain: np.ndarray            # (S,)
    p: np.ndarray                 # (P, S) pressure [Pa]
    vf0: np.ndarray               # (P,)
    width_ratio: np.ndarray       # (P, S) W / W0
    counts: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    lateral_p: np.ndarray | None = None   # (P, S) core −σxx [Pa] (target "core")
    rupture: np.ndarray | None = None     # (P,) coating rupture strain (NaN: none)
    group: np.ndarray | None = None       # (P,) design point of each row (replicates share it)
    replicates: int = 0                   # packing replicates per design point (0: none)

    def rows(self, groups):
        """Rows of the given design points (every replicate)."""
        return np.flatnonzero(np.isin(self.group, groups))

    def means(self, idx):
        """The design points of rows ``idx``, one row each: their replicates' arithmetic
        mean pressure (the ensemble's expected pressure, what the cross-validation and
        the check compare with), and ``idx`` itself where each point has one row.

        Returns ``(data, rows)``: a Data and its row indices to fit. Fitting the log of
        every replicate instead fits their geometric mean, which lies below the
        arithmetic one by about exp(σ²/2) where the packings scatter (σ: the std of log
        p): 22 % at 20 % strain on free random wavy tows (40 replicates), a bias more
        replicates do not remove."""
        idx = np.asarray(idx)
        groups, inverse = np.unique(self.group[idx], return_inverse=True)
        if len(groups) == len(idx):
            return self, idx
        inverse = np.asarray(inverse).ravel()
        count = np.bincount(inverse, minlength=len(groups)).astype(float)

        def mean(a):
            out = np.zeros((len(groups),) + a.shape[1:])
            np.add.at(out, inverse, a[idx])
            return out / count.reshape((-1,) + (1,) * (a.ndim - 1))
        first = idx[np.unique(inverse, return_index=True)[1]]
        return Data(names=self.names, factors=self.factors[first], strain=self.strain,
                    p=mean(self.p), vf0=mean(self.vf0), width_ratio=mean(self.width_ratio),
                    counts=self.counts, provenance=self.provenance,
                    lateral_p=None if self.lateral_p is None else mean(self.lateral_p),
                    group=groups, replicates=self.replicates), np.arange(len(groups))


TARGETS = ("pressure", "stress", "core")
#: the revision of the fitting method, recorded in a law's provenance by ``run``: a law,
#: its exports and its check made by another revision are not reused (2: session 9,
#: replicate means, ``monotone_spline`` and the one-standard-error rule)
FIT_REVISION = 2
WEIGHT_FLOOR = 1e-3   #: smallest weight (and floor for the spline's log) relative to a curve's peak
DIVERGED = 10.0       #: a cross-validated RMS error above this (1,000 %) is reported as diverged
MESO_SHEAR_RATIO = 0.1   #: stated shear stiffness C66/C22 of the meso material
SPREAD_LIMIT = 0.01   #: largest force spread of a point used in a fit


#: an ensemble's mean is irreproducible when a rerun moves it by more than this many
#: standard errors of the paired shift (and by more than SPREAD_LIMIT of its peak):
#: 3 keeps the family-wise rate of false flags near 5 % over ~20 independent
#: comparisons (two-sided, Bonferroni: 0.05 / 20 = 0.0025 -> 3.0 σ), the order of the
#: strains × reruns of one point once their correlation is counted
ENSEMBLE_Z = 3.0


def ensemble_irreproducible(force, variant_force, group, ok, z=ENSEMBLE_Z,
                            limit=SPREAD_LIMIT):
    """Which design points of a replicated cube are not reproducible (bool per group).

    ``force`` (rows, strain) the replicates' forces, ``variant_force`` (rows, variant,
    strain) the sensitivity reruns' forces, ``group`` the design point of each row,
    ``ok`` the rows in use. The rerun of each replicate shifts it by ``d``; the point's
    mean shifts by ``mean(d)`` with the standard error ``std(d)/√R`` (paired: the same
    packings). A point is flagged where, at some strain and rerun, the shift exceeds
    both ``limit`` of its mean curve's peak and ``z`` standard errors; a rerun that did
    not complete flags its point (nothing confirms it). Fewer than two usable
    replicates cannot be tested: not flagged.

    >>> f = np.array([[0.0, 1.0], [0.0, 1.2], [0.0, 0.8]])
    >>> noisy = f[:, None, :] + np.array([0.0, 0.05, -0.05])[:, None, None]   # no shift
    >>> shifted = f[:, None, :] + 0.1                                             # 10 %
    >>> g, ok = np.zeros(3, int), np.ones(3, bool)
    >>> ensemble_irreproducible(f, noisy, g, ok).tolist(), ensemble_irreproducible(f, shifted, g, ok).tolist()
    ([False], [True])
    """
    groups = np.asarray(group)
    flagged = np.zeros(int(groups.max()) + 1 if groups.size else 0, bool)
    for g in np.unique(groups):
        rows = np.flatnonzero((groups == g) & ok)
        if rows.size < 2:
            continue
        base, var = force[rows], variant_force[rows]
        if not np.isfinite(var).all():
            flagged[g] = True
            continue
        d = var - base[:, None, :]
        shift = d.mean(axis=0)
        se = d.std(axis=0, ddof=1) / np.sqrt(rows.size)
        peak = float(np.abs(base.mean(axis=0)).max())
        flagged[g] = bool(np.any((np.abs(shift) > limit * peak) & (np.abs(shift) > z * se)))
    return flagged


def stack_points(cube):
    """The cube with its design points on one dimension ``point``, and the names of
    the factors (the grid's dimensions, or the coordinates of a ``sample`` design)."""
    # replicates last: the rows of one design point are then consecutive (``prepare``
    # groups them so), whatever the order of the cube's dimensions (a cube joined
    # along ``replicate`` with xarray.concat has it first)
    dims = [d for d in cube.force.dims if d not in ("strain", "replicate")]
    dims += ["replicate"] if "replicate" in cube.force.dims else []
    stacked = cube.stack(point=dims) if dims else cube.expand_dims("point")
    if "sample" in dims:
        names = [n for n in cube.coords if cube[n].dims == ("sample",) and n != "sample"]
    else:
        names = [d for d in dims if d != "replicate"]   # replicates are seeds, not factors
    return stacked, names


def prepare(cube, target="pressure", exclude_unstable=False,
            include_irreproducible=False) -> Data:
    """Flatten a cube into fit data: usable points only, with counts of the rest."""
    if "force" not in cube:
        raise LawError("the cube has no 'force' variable: is it a multiscale_tow sweep cube?")
    if target not in TARGETS:
        raise LawError(f"target = {target!r}; choose one of {', '.join(TARGETS)}")
    if target == "core" and "core_stress_yy" not in cube:
        raise LawError("target = 'core' needs the variable 'core_stress_yy', which this cube "
                       "does not have (it was made by an older multiscale_tow): rerun the sweep")
    stacked, names = stack_points(cube)
    text = [n for n in names if stacked[n].dtype.kind not in "fiub"]
    if text:
        levels = ", ".join(repr(str(v)) for v in dict.fromkeys(cube[text[0]].values))
        raise LawError(f"factor {text[0]!r} has string levels ({levels}): a law is a "
                       "function of numeric factors; sweep one cube per level (the "
                       "factor set in the design's [base]) and fit each")
    n_points = stacked.sizes["point"]
    status = stacked.status.values if "status" in stacked else np.ones(n_points)
    conv = stacked.converged.transpose("point", "strain").values.astype(int)
    force = stacked.force.transpose("point", "strain").values
    ok = (status == 1) & (conv == 1).all(axis=1) & np.isfinite(force).all(axis=1)
    counts = {"points": int(n_points), "failed": int((status == 2).sum()),
              "not_run": int((status == 0).sum()),
              "not_converged": int(((status == 1) & ~(conv == 1).all(axis=1)).sum())}
    # the replicates are stacked last (``stack_points``): rows of one design point are
    # consecutive
    reps = int(cube.sizes.get("replicate", 0))
    group = np.arange(n_points) // reps if reps else np.arange(n_points)
    if "force_spread" in stacked:
        # not reproducible (force depends on the algorithm by more than 1 %): not a tow
        # property, left out unless the user insists
        bad = (stacked.force_spread.values > SPREAD_LIMIT) & ok
        if reps >= 2 and "sensitivity_force" in stacked:
            # an ensemble: its replicate mean is what the law sees, so the design point
            # is tested, not each packing (leaving out the packings that rearranged
            # would bias the mean towards those that did not)
            counts["packings_above_spread_limit"] = int(bad.sum())
            variant = stacked.sensitivity_force.transpose("point", "variant", "strain").values
            flagged = ensemble_irreproducible(force, variant, group, ok)
            counts["irreproducible_design_points"] = int(flagged.sum())
            bad = flagged[group] & ok
        counts["irreproducible"] = int(bad.sum())
        if not include_irreproducible:
            ok &= ~bad
    if "first_unstable_strain" in stacked:
        unstable = np.isfinite(stacked.first_unstable_strain.values) & ok
        counts["unstable"] = int(unstable.sum())
        if exclude_unstable:
            ok &= ~unstable
    counts["used"] = int(ok.sum())
    if not ok.any():
        raise LawError(f"no usable design point in the cube ({counts}): all failed, did "
                       "not converge (or were unstable, with exclude_unstable=True)")
    factors = np.stack([stacked[n].values for n in names], axis=1) if names else np.zeros((n_points, 0))
    width = stacked.width.transpose("point", "strain").values
    lateral = None
    if target == "pressure":
        p = force / width[:, :1]
    elif target == "stress":
        p = -stacked.stress_yy.transpose("point", "strain").values
    else:
        p = -stacked.core_stress_yy.transpose("point", "strain").values
        lateral = -stacked.core_stress_xx.transpose("point", "strain").values[ok]
    vf0 = stacked.volume_fraction.transpose("point", "strain").values[:, 0]
    prov = {k: cube.attrs.get(k, "") for k in ("source", "history", "design_fingerprint",
                                               "design")}
    prov.update(physics_provenance(cube))
    return Data(names=list(names), factors=factors[ok].astype(float),
                strain=cube.strain.values.astype(float), p=p[ok], vf0=vf0[ok],
                width_ratio=width[ok] / width[ok][:, :1], counts=counts, provenance=prov,
                lateral_p=lateral,
                rupture=(stacked.coating_rupture_strain.values[ok].astype(float)
                         if "coating_rupture_strain" in stacked else None),
                group=group[ok], replicates=reps)


def physics_provenance(cube) -> dict:
    """What the micro model's contacts were: the law, its waviness, and what follows."""
    law = cube.attrs.get("contact_law", "")
    if not law:
        # an older cube: its base scene says
        import tomllib
        try:
            law = tomllib.loads(cube.attrs.get("base_scene", "")).get(
                "contact", {}).get("law", "linear")
        except tomllib.TOMLDecodeError:
            law = "unknown"
    out = {"contact_law": law}
    if law == "wavy":
        wav = {}
        for key, units in (("waviness_height", "m"), ("waviness_span", "m"),
                           ("waviness_envelope", "1")):
            coord = f"contact.{key}"
            if coord in cube.coords:
                vals = np.asarray(cube[coord].values, float)
                wav[key] = {"min": float(vals.min()), "max": float(vals.max()),
                            "units": units, "design_factor": True}
            elif key in cube.attrs:
                wav[key] = {"value": float(cube.attrs[key]), "units": units}
        out["waviness"] = wav
        out["physics"] = ("wavy-fibre contacts: bending of the fibre between contacts "
                          "(Gutowski's beam geometry), then the line contact")
    else:
        out["physics"] = ("rigid-disc contacts: no fibre bending, expected far stiffer "
                          "than a dry tow (orders of magnitude)")
    return out


# -- regression of parameters on factors ---------------------------------------------
@dataclass(frozen=True)
class Regressors:
    names: tuple[str, ...]
    kinds: tuple[str, ...]      # "log" | "std"
    centre: tuple[float, ...]
    scale: tuple[float, ...]

    @classmethod
    def from_factors(cls, names, values):
        keep, kinds, centre, scale = [], [], [], []
        for j, n in enumerate(names):
            v = values[:, j]
            if np.ptp(v) == 0:
                continue
            if (v > 0).all():
                g = np.log(v)
                kinds.append("log")
            else:
                g = v
                kinds.append("std")
            keep.append(n)
            centre.append(float(g.mean()))
            scale.append(float(g.std()) or 1.0)
        return cls(tuple(keep), tuple(kinds), tuple(centre), tuple(scale))

    def matrix(self, factors: dict[str, np.ndarray], n: int) -> np.ndarray:
        cols = [np.ones(n)]
        for name, kind, c, s in zip(self.names, self.kinds, self.centre, self.scale):
            v = np.broadcast_to(np.asarray(factors[name], float), (n,))
            g = np.log(v) if kind == "log" else v
            cols.append((g - c) / s)
        return np.stack(cols, axis=1)

    def to_json(self):
        return {"names": list(self.names), "kinds": list(self.kinds),
                "centre": list(self.centre), "scale": list(self.scale)}

    @classmethod
    def from_json(cls, d):
        return cls(tuple(d["names"]), tuple(d["kinds"]), tuple(d["centre"]), tuple(d["scale"]))


# -- the law --------------------------------------------------------------------------
@dataclass
class Law:
    """A fitted law: ``stress(strain, **factors)`` [Pa] and ``tangent`` [Pa].

    >>> import numpy as np
    >>> law = Law(model="power", target="pressure", regressors=Regressors((), (), (), ()),
    ...           coefficients=np.log([[2e6, 1.5]]).T, covariance=np.zeros((2, 2)),
    ...           validity={"strain": {"min": 0.0, "max": 0.05}})
    >>> round(float(law.stress(0.04)), 3)
    16000.0
    """
    model: str
    target: str
    regressors: Regressors
    coefficients: np.ndarray          # (n_params, 1 + n_regressors), log parameters
    covariance: np.ndarray            # of the flattened coefficients
    validity: dict
    knots: np.ndarray | None = None   # spline baseline: strain knots
    cross_validation: dict = field(default_factory=dict)
    held_out: list = field(default_factory=list)
    provenance: dict = field(default_factory=dict)
    lateral: dict = field(default_factory=dict)
    excluded: dict = field(default_factory=dict)
    vf0: dict = field(default_factory=dict)   # regression of the initial Vf (toll)
    monotone: bool = True
    rupture: dict = field(default_factory=dict)   # regression of the coating rupture strain
    scatter: dict = field(default_factory=dict)   # seed-to-seed scatter (replicate cubes)

    # evaluation ---------------------------------------------------------------------
    def _check(self, strain, factors, strict):
        msgs = []
        lo, hi = self.validity["strain"]["min"], self.validity["strain"]["max"]
        if np.any(strain < lo - 1e-12) or np.any(strain > hi + 1e-12):
            msgs.append(f"strain outside [{lo}, {hi}]")
        for name in self.regressors.names:
            if name not in factors:
                raise LawError(f"the law depends on {name!r}: give it as a keyword")
            v = np.asarray(factors[name], float)
            rng = self.validity[name]
            if np.any(v < rng["min"] * (1 - 1e-9)) or np.any(v > rng["max"] * (1 + 1e-9)):
                msgs.append(f"{name} outside [{rng['min']}, {rng['max']}]")
        if msgs:
            text = "law evaluated outside its validity range: " + "; ".join(msgs)
            if strict:
                raise LawError(text)
            warnings.warn(text, ValidityWarning, stacklevel=4)

    def _theta(self, n, factors):
        X = self.regressors.matrix(factors, n)
        return np.exp(X @ self.coefficients.T)

    def _vf0(self, n, factors):
        if not self.vf0:
            return np.full(n, np.nan)
        X = self.regressors.matrix(factors, n)
        return np.exp(X @ np.asarray(self.vf0["coefficients"]))

    def stress(self, strain, strict=False, **factors):
        """Transverse pressure [Pa] (compression positive) at ``strain`` [1]."""
        return self._evaluate(strain, factors, strict, derivative=False)

    def tangent(self, strain, strict=False, **factors):
        """dp/dε [Pa] at ``strain``."""
        return self._evaluate(strain, factors, strict, derivative=True)

    def _evaluate(self, strain, factors, strict, derivative):
        strain, shape = _flat(strain)
        self._check(strain, factors, strict)
        if self.model in SPLINES:
            return _spline_eval(self, strain, factors, derivative).reshape(shape)
        n = strain.size
        model = MODELS[self.model]
        fn = model.tangent if derivative else model.stress
        return fn(strain, self._theta(n, factors), self._vf0(n, factors)).reshape(shape)

    def rupture_strain(self, **factors):
        """Strain of first coating rupture predicted from the factors (NaN if the cube
        had too few ruptured points to fit it; see ``law.rupture``)."""
        if not self.rupture.get("coefficients"):
            return np.nan
        n = max(np.size(v) for v in factors.values()) if factors else 1
        X = self.regressors.matrix(factors, n)
        out = np.exp(X @ np.asarray(self.rupture["coefficients"], float))
        return out if n > 1 else float(out[0])

    def width_ratio(self, strain):
        """W/W₀ predicted by the lateral law (linear in strain)."""
        return 1.0 + self.lateral.get("width_strain_per_strain", 0.0) * np.asarray(strain)

    def parameter_table(self):
        names = (["knot %g" % k for k in self.knots] if self.model in SPLINES
                 else list(MODELS[self.model].params))
        se = np.sqrt(np.clip(np.diag(self.covariance), 0, None)).reshape(self.coefficients.shape)
        cols = ["intercept"] + [f"{k}({n})" for n, k in zip(self.regressors.names,
                                                            self.regressors.kinds)]
        return names, cols, self.coefficients, se

    # JSON -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The law as JSON-ready data; ``schema_version`` 1 is this layout."""
        names, cols, coef, se = self.parameter_table()
        return {
            "schema_version": 1,
            "model": self.model,
            "target": self.target,
            "formula": (MODELS[self.model].formula if self.model in MODELS else
                        SPLINE_FORMULAS[self.model]),
            "units": {"stress": "Pa", "strain": "1"},
            "parameters": {"names": names, "regressor_columns": cols,
                           "log_coefficients": coef.tolist(), "standard_errors": se.tolist(),
                           "regressors": self.regressors.to_json(),
                           "knots": None if self.knots is None else self.knots.tolist()},
            "covariance": self.covariance.tolist(),
            "validity": self.validity,
            "cross_validation": self.cross_validation,
            "held_out": self.held_out,
            "provenance": self.provenance,
            "lateral": self.lateral,
            "excluded": self.excluded,
            "vf0": self.vf0,
            "monotone": self.monotone,
            "rupture": self.rupture,
            "scatter": self.scatter,
        }

    def to_json(self, path=None):
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            from pathlib import Path
            Path(path).write_text(text)
        return text

    @classmethod
    def from_dict(cls, d):
        version = d.get("schema_version", 0)     # 0: written before the key existed
        if not isinstance(version, int) or version > 1:
            raise LawError(f"schema_version {version!r}: this multiscale_tow reads law files "
                           "up to version 1 (upgrade multiscale_tow)")
        missing = {"model", "parameters", "covariance", "validity", "cross_validation",
                   "held_out", "provenance"} - set(d)
        if missing:
            raise LawError(f"not a law file: missing keys {sorted(missing)}")
        p = d["parameters"]
        return cls(model=d["model"], target=d.get("target", "pressure"),
                   regressors=Regressors.from_json(p["regressors"]),
                   coefficients=np.array(p["log_coefficients"], float),
                   covariance=np.array(d["covariance"], float), validity=d["validity"],
                   knots=None if p.get("knots") is None else np.array(p["knots"], float),
                   cross_validation=d["cross_validation"], held_out=d["held_out"],
                   provenance=d["provenance"], lateral=d.get("lateral", {}),
                   excluded=d.get("excluded", {}), vf0=d.get("vf0", {}),
                   monotone=d.get("monotone", True), rupture=d.get("rupture", {}),
                   scatter=d.get("scatter", {}) or {})

    @classmethod
    def from_json(cls, text_or_path):
        from pathlib import Path
        text = str(text_or_path)
        if not text.lstrip().startswith("{"):
            text = Path(text_or_path).read_text()
        return cls.from_dict(json.loads(text))


def _flat(strain):
    a = np.asarray(strain, dtype=float)
    return a.ravel(), a.shape


def knot_values(law, logs):
    """p at the knots [Pa] from the regressions' values ``logs`` (..., K): exp of them
    (``spline``), or the running sum of their exp (``monotone_spline``: increments)."""
    vals = np.exp(logs)
    return np.cumsum(vals, axis=-1) if law.model == MONOTONE_SPLINE else vals


def _spline_eval(law, strain, factors, derivative):
    """PCHIP through p at the knots, one curve per distinct factor set."""
    logp = law.regressors.matrix(factors, strain.size) @ law.coefficients.T   # (n, K)
    rows, inv = np.unique(logp, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    knots = np.concatenate([[0.0], law.knots])
    out = np.empty(strain.size)
    for r, lp in enumerate(rows):
        curve = PchipInterpolator(knots, np.concatenate([[0.0], knot_values(law, lp)]))
        sel = inv == r
        out[sel] = curve(strain[sel], nu=int(derivative))
    return out


# -- fitting --------------------------------------------------------------------------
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


def _predict(law, data, idx):
    fac = {n: data.factors[idx, j] for j, n in enumerate(data.names)}
    out = np.empty((len(idx), data.strain.size))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        for r, i in enumerate(idx):
            out[r] = law.stress(data.strain, **{k: v[r] for k, v in fac.items()})
    return out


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
    return _curve_errors(pred, truth), _local_errors(pred, truth), noise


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


def _split(n, seed=0, fraction=0.2):
    """Reproducible hold-out: about ``fraction`` of the points (none below 5 points)."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    k = int(round(fraction * n)) if n >= 5 else 0
    return np.sort(order[k:]), np.sort(order[:k])


def _folds(idx, seed=0, k=10):
    """Leave-one-point-out up to k points, else k folds of shuffled points."""
    if len(idx) <= k:
        return [np.array([i]) for i in idx]
    rng = np.random.default_rng(seed + 1)
    return np.array_split(rng.permutation(idx), k)


def fit_all(cube, models=ALL_MODELS, target="pressure", exclude_unstable=False,
            include_irreproducible=False,
            hold_out=0.2, seed=0):
    """Fit every model; returns (laws by name, CV scores by name, data, train, held)."""
    for m in models:
        if m not in ALL_MODELS:
            raise LawError(f"unknown model {m!r}; choose one of {', '.join(ALL_MODELS)}")
    data = prepare(cube, target, exclude_unstable, include_irreproducible)
    # hold out and cross-validate design points, every replicate of a point together
    groups = np.unique(data.group)
    g_train, g_held = _split(len(groups), seed, hold_out)
    train, held = data.rows(groups[g_train]), data.rows(groups[g_held])
    reg = Regressors.from_factors(data.names, data.factors[train])
    scores, laws = {}, {}
    for m in models:
        errs, local, noise = [], [], []
        tg = np.unique(data.group[train])
        folds = ([data.rows(f) for f in _folds(tg, seed)] if len(tg) > 1 else [])
        for fold in folds:
            rest = np.setdiff1d(train, fold)
            if len(rest) == 0:
                continue
            law = _make_law(m, data, rest, Regressors.from_factors(data.names, data.factors[rest]))
            err, loc, se = _fold_errors(law, data, fold)
            errs.append(err)
            local.append(loc)
            noise.append(se)
        e = np.concatenate(errs) if errs else np.full((1, data.strain.size), np.nan)
        e = e[:, data.strain > 0]
        with np.errstate(all="ignore"):
            rms, mx = float(np.sqrt(np.nanmean(e ** 2))), float(np.nanmax(e))
        diverged = not (np.isfinite(rms) and rms <= DIVERGED and np.isfinite(mx))
        scores[m] = {"rms_relative_error": None if diverged else rms,
                     "max_relative_error": None if diverged else mx,
                     "rms_standard_error": None if diverged else _rms_standard_error(e),
                     "diverged": bool(diverged),
                     "folds": len(folds)}
        if not diverged:
            scores[m]["local"] = local_error_summary(
                np.concatenate(local) if local else np.zeros((0, data.strain.size)),
                data.strain, np.concatenate(noise) if noise else None)
        laws[m] = _make_law(m, data, train, reg)
    return laws, scores, data, train, held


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


def _regressions(model, n_knots):
    """The number of log-linear regressions of a model, for the one-standard-error
    rule: a spline has one per strain knot, a parametric law one per parameter."""
    return n_knots if model in SPLINES else len(MODELS[model].params)


def choose(scores, models, n_knots):
    """The model ``fit`` picks: among the laws that rise (all, where none does), the one
    with the fewest regressions whose CV RMS error is within one standard error of the
    lowest (the one-standard-error rule of cross-validation: a difference the held-out
    curves cannot resolve does not buy a law with more parameters); ties by the error."""
    rising = [m for m in models if scores[m]["monotone"]] or list(models)
    rms = {m: scores[m]["rms_relative_error"] for m in rising
           if scores[m]["rms_relative_error"] is not None}
    if not rms:
        return rising[0]
    best = min(rms, key=rms.get)
    se = scores[best].get("rms_standard_error")
    limit = rms[best] + (se if se is not None and np.isfinite(se) else 0.0)
    near = [m for m in rms if rms[m] <= limit]
    return min(near, key=lambda m: (_regressions(m, n_knots), rms[m]))


def fit(cube, model=None, target="pressure", exclude_unstable=False, hold_out=0.2, seed=0,
        include_irreproducible=False):
    """The best law for a cube or the one named.

    The best is chosen among the laws that increase monotonically over the fitted
    points (a forming code needs a loading curve that rises; only when none does, among
    all, with ``monotone = False``) by the one-standard-error rule (:func:`choose`): the
    simplest whose cross-validated RMS error is within a standard error of the
    lowest."""
    models = ALL_MODELS if model is None else (model,)
    laws, scores, data, train, held = fit_all(cube, models, target, exclude_unstable,
                                              include_irreproducible, hold_out, seed)
    for m in models:
        scores[m]["monotone"] = bool(check_monotone(laws[m], data, train))
    best = model or choose(scores, models, int(np.sum(data.strain > 0)))
    law = laws[best]
    law.target = target
    law.cross_validation = dict(scores[best], model=best, scheme=(
        "leave-one-point-out" if len(train) <= 10 else "10-fold over design points"), error_definition=(
        "|p_law - p_micro| / max(p_micro) per held-out curve, strain > 0"),
        all_models=scores)
    # one entry per held-out design point (its replicates share the factor values)
    first = held[np.unique(data.group[held], return_index=True)[1]] if len(held) else held
    law.held_out = [{n: float(data.factors[i, j]) for j, n in enumerate(data.names)}
                    for i in first]
    law.excluded = dict(data.counts, held_out=int(len(held)),
                        held_out_design_points=len(law.held_out))
    law.provenance = dict(data.provenance, fitted=_dt.datetime.now(_dt.timezone.utc)
                          .isoformat(timespec="seconds"))
    # lateral behaviour: W/W0 − 1 = c ε, least squares through the origin, over the
    # fitted points only (nothing of the held-out points enters the law)
    wr = data.width_ratio[train]
    e = np.broadcast_to(data.strain, wr.shape)
    c = float(np.sum(e * (wr - 1)) / max(np.sum(e * e), 1e-300))
    per = (np.sum(e * (wr - 1), 1) / np.maximum(np.sum(e * e, 1), 1e-300))
    law.lateral = {"model": "linear", "width_strain_per_strain": c,
                   "std_over_points": float(per.std()),
                   "definition": "W/W0 - 1 = width_strain_per_strain * strain"}
    if data.lateral_p is not None:
        # σxx = λ σyy in the core (nearly uniaxial strain there), least squares
        lp, pp = data.lateral_p[train], data.p[train]
        lam = float(np.sum(lp * pp) / max(np.sum(pp * pp), 1e-300))
        law.lateral.update(
            lateral_ratio=lam,
            lateral_ratio_definition="core sigma_xx / sigma_yy, least squares over the "
                                     "fitted points and strains (the meso model's C12/C22)",
            lateral_stiffness_ratio=1.0, shear_ratio=MESO_SHEAR_RATIO,
            meso_assumptions="C11/C22 = 1 (filaments touch sideways as they do "
                             "through the thickness), C66/C22 = shear_ratio: not measured "
                             "by plate compression; multiscale-tow check --shear-ratio "
                             "overrides it")
    law.monotone = scores[best]["monotone"]
    law.rupture = fit_rupture(data, law.regressors, train)
    law.scatter = replicate_scatter(data)
    return law


def replicate_scatter(data) -> dict:
    """Seed-to-seed scatter of the pressure: per strain, the largest (over design points)
    relative standard deviation of the replicates; ``max_relative_std`` its maximum over
    the strains of ``validity`` (strain > 0). Empty without replicates."""
    if data.replicates < 2:
        return {}
    rel = np.full(data.strain.size, np.nan)
    points = 0
    for g in np.unique(data.group):
        rows = data.rows([g])
        if len(rows) < 2:
            continue
        points += 1
        p = data.p[rows]
        mean = p.mean(axis=0)
        with np.errstate(all="ignore"):
            r = np.where(mean > 0, p.std(axis=0, ddof=1) / mean, np.nan)
        rel = np.fmax(rel, r)
    if points == 0:
        return {}
    pos = data.strain > 0
    rel[~pos] = np.nan          # at zero strain the pressure is round-off: no scatter
    return {"replicates": int(data.replicates), "max_relative_std": float(np.nanmax(rel[pos])),
            "design_points": int(points), "strain": data.strain.tolist(),
            "relative_std": [None if not np.isfinite(v) else float(v) for v in rel],
            "definition": "per strain: the largest over design points of std/mean of the "
                          "pressure over packing replicates (ddof = 1); max_relative_std: "
                          "its maximum over the strains > 0 of validity; null at strain 0"}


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
    return 1 + len(reg.names)


def check_monotone(law, data, idx):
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
