"""A fitted transverse-compression law: its regressors, its evaluation, its JSON schema.

A law gives the pressure p(ε, factors) [Pa] (compression positive) at the transverse
strain ε [1]. Its parameters depend on the design factors through a log-linear
regression, ``log θ_k = c_k0 + Σ_j c_kj g_j(f_j)``, with ``g_j = log f_j`` for positive
factors (a power law in each factor) and the standardised value otherwise
(:class:`Regressors`); a spline law regresses log p at strain knots instead and joins
them by PCHIP (:func:`knot_values`). ``Law.to_dict`` is the JSON layout of a law file
(``schema_version`` 2); ``Law.from_dict`` reads it back, and reads versions 0 and 1.

Version 2 added ``transverse_material``: null for a plate-compression law, and for the
compaction law of periodic cells the shear laws that complete the finite-strain
transverse material identified from cells, with the check of its tangent
(:func:`multiscale_tow.law.cell_material.material_law`).
"""
from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.interpolate import PchipInterpolator

from .models import MODELS

__all__ = ["Law", "LawError", "ValidityWarning", "Regressors", "ALL_MODELS", "SPLINES",
           "knot_values", "SCHEMA_VERSION"]

#: the layout ``Law.to_dict`` writes (2: ``transverse_material`` added)
SCHEMA_VERSION = 2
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


#: stated shear stiffness C66/C22 of the meso material (``law.lateral["shear_ratio"]``)
MESO_SHEAR_RATIO = 0.1


# -- regression of parameters on factors ---------------------------------------------
@dataclass(frozen=True)
class Regressors:
    """The regressors of a law: ``g_j(f_j)`` per factor, centred and scaled on the
    fitted points (``log`` for positive factors, ``std`` otherwise); factors with a
    single level are left out.

    >>> reg = Regressors.from_factors(["a", "b"], np.array([[1.0, 2.0], [4.0, 2.0]]))
    >>> reg.names, reg.kinds
    (('a',), ('log',))
    >>> reg.matrix({"a": np.array([1.0, 4.0])}, 2).tolist()
    [[1.0, -1.0], [1.0, 1.0]]
    """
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
    support: dict = field(default_factory=dict)   # what the fitted points support, and need
    #: the material identified from periodic cells, of which this law is the compaction
    #: part (``cell_material.material_law``); empty for a plate-compression law
    transverse_material: dict = field(default_factory=dict)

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
        """The law as JSON-ready data; ``schema_version`` 2 is this layout."""
        names, cols, coef, se = self.parameter_table()
        return {
            "schema_version": SCHEMA_VERSION,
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
            "support": self.support,
            "transverse_material": self.transverse_material or None,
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
        if not isinstance(version, int) or version > SCHEMA_VERSION:
            raise LawError(f"schema_version {version!r}: this multiscale_tow reads law files "
                           f"up to version {SCHEMA_VERSION} (upgrade multiscale_tow)")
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
                   scatter=d.get("scatter", {}) or {}, support=d.get("support", {}) or {},
                   transverse_material=d.get("transverse_material") or {})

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

