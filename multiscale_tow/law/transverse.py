"""A finite-strain transversely isotropic tow material built on a compaction law.

The material (fibre direction ``a0``, unit, in the reference configuration; by default
``e1``): with ``C = FᵀF``, ``I1 = tr C``, ``I3 = det C = J²``, ``I4 = a0·C a0``,
``I5 = a0·C² a0``, the fibre stretch ``lf = √I4``, the transverse area ratio
``Jt = J / lf``, the fibre volume fraction ``Vf = Vf0 / Jt``, the transverse distortion
``x = (I1 I4 − I5) / (2 √(I3 I4))`` (``cosh ln(l2/l3)`` for a transverse stretch
``diag(1, l2, l3)``), ``β = x − 1 ≥ 0`` and the longitudinal shear
``s = I5 / I4² − 1 ≥ 0``, the energy per unit reference volume is

    W = (E1/8) (I4 − 1)² + Wc(Jt) + μ(Jt) β + (ν/2) β² + (GL/2) s

with ``Wc' = −pc``: ``pc(Jt)`` is the compaction pressure (``pc = 0`` for ``Jt ≥ 1``, a dry
tow carries no transverse tension, ``Wc(1) = 0``), ``μ(Jt)`` the transverse shear
modulus (for ``Jt > 1`` continued as ``μ(1) exp(μ'(1) (Jt − 1)/μ(1))``, the same value and
slope at 1, or held at ``μ(1) = 0``) and ν (``shear_stiffening``, a constant, 0 by
default) the stiffening of the transverse shear with the distortion itself: at constant
area the shear modulus is μ + ν β (the periodic cells' pure shear,
:mod:`multiscale_tow.law.cell_material`). pc and μ are tables: knots ``Jt_k`` descending
from 1, values and slopes, evaluated by cubic Hermite interpolation (the last cubic
continued below the last knot); ``Wc`` is the exact integral of the Hermite ``pc``.

Stresses follow from ``S = 2 ∂W/∂C``; pushed forward,
``τ = 2 [W1 b + W3 I3 1 + W4 a⊗a + W5 (a⊗ba + ba⊗a)]`` with ``b = FFᵀ``, ``a = F a0``
and ``Wk = ∂W/∂Ik``. The Jaumann-rate tangent (Abaqus/Standard's ``DDSDDE``) is the
derivative of the Kirchhoff stress along ``F̂ = F + (h/2)(e_i e_jᵀ + e_j e_iᵀ) F``,
divided by ``J``, taken by the complex step (``h`` imaginary, 1e-30): exact to rounding.
The Fortran subroutines (``data/vumat_tow.f``, ``data/umat_tow_fs.f``) evaluate the
same formulas; this module is their reference.

Compaction by ``F = diag(1, 1, λ)`` (``λ = 1 − ε``) gives ``Jt = λ``,
``β = (1 − λ)² / (2λ)`` and

    σ33 = −pc(λ) + μ'(λ) (1 − λ)² / (2λ) − (μ(λ) + ν β) (1/λ² − 1) / 2

and in-plane principal stretches (λ2, λ3), ``γ = ln(λ2/λ3)``, ``β = cosh γ − 1``:
the mean transverse pressure is ``pc(Jt) − μ'(Jt) β`` and the transverse deviator
``σ22 − σ33 = 2 (μ + ν β) sinh γ / Jt``.

>>> m = TransverseMaterial.linear(axial_modulus=1e3, longitudinal_shear=1.0, vf0=0.5,
...                               bulk=10.0, shear=2.0)
>>> F = np.diag([1.0, 1.0, 0.9])
>>> round(float(m.cauchy(F)[2, 2]), 9)     # -pc(0.9) - mu (1/0.81 - 1)/2 = -1 - 0.2345679
-1.234567901
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

__all__ = ["TransverseMaterial", "VOIGT_UMAT", "VOIGT_VUMAT", "plate_calibration", "props",
           "from_props"]

#: tensor components of Abaqus/Standard (UMAT) and Abaqus/Explicit (VUMAT), 0-based
VOIGT_UMAT = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
VOIGT_VUMAT = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (2, 0))
#: imaginary step of the complex-step tangent
COMPLEX_STEP = 1e-30


def _hermite(t, y, d, x):
    """Cubic Hermite through (t, y, d) at x (t descending; the end cubics continued):
    value, derivative and the integral from t[0] to x."""
    xr = np.real(x)
    k = np.clip(np.searchsorted(-t, -xr, side="right") - 1, 0, len(t) - 2)
    h = t[k + 1] - t[k]
    y0, y1, d0, d1 = y[k], y[k + 1], d[k], d[k + 1]
    slope = (y1 - y0) / h
    tt = (d0 + d1 - 2 * slope) / h
    c0, c1 = tt / h, (slope - d0) / h - tt
    s = x - t[k]
    hh = t[1:] - t[:-1]
    # the exact integral of each whole interval, summed up to the interval of x
    sl = (y[1:] - y[:-1]) / hh
    ta = (d[:-1] + d[1:] - 2 * sl) / hh
    a0, a1 = ta / hh, (sl - d[:-1]) / hh - ta
    whole = (((a0 / 4 * hh + a1 / 3) * hh + d[:-1] / 2) * hh + y[:-1]) * hh
    before = np.concatenate([[0.0], np.cumsum(whole)])[k]
    value = ((c0 * s + c1) * s + d0) * s + y0
    deriv = (3 * c0 * s + 2 * c1) * s + d0
    integral = before + (((c0 / 4 * s + c1 / 3) * s + d0 / 2) * s + y0) * s
    return value, deriv, integral


@dataclass(frozen=True, eq=False)
class TransverseMaterial:
    """The tow material's constants (stresses in one consistent unit, ``stress_unit``).

    ``knots`` (K,) are values of Jt descending from 1; ``pressure``/``pressure_slope``
    are pc and dpc/dJt there, ``shear``/``shear_slope`` μ and dμ/dJt; ``axial_modulus``
    is E1, ``longitudinal_shear`` GL, ``vf0`` the initial fibre volume fraction,
    ``shear_stiffening`` ν (≥ 0, the distortion energy's (ν/2) β²);
    ``notes`` are lines for an export's header, ``provenance`` where the tables came
    from (``from_cells``: the two laws, their CV errors and cubes).
    """
    axial_modulus: float
    longitudinal_shear: float
    vf0: float
    knots: np.ndarray
    pressure: np.ndarray
    pressure_slope: np.ndarray
    shear: np.ndarray
    shear_slope: np.ndarray
    stress_unit: str = "Pa"
    notes: tuple = ()
    provenance: dict = field(default_factory=dict)
    shear_stiffening: float = 0.0

    def __post_init__(self):
        for name in ("knots", "pressure", "pressure_slope", "shear", "shear_slope"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), float))
        t = self.knots
        if t.ndim != 1 or t.size < 2 or t[0] != 1.0 or np.any(np.diff(t) >= 0):
            raise ValueError("knots: Jt values descending from exactly 1, at least 2")
        for name in ("pressure", "pressure_slope", "shear", "shear_slope"):
            v = getattr(self, name)
            if v.shape != t.shape or not np.all(np.isfinite(v)):
                raise ValueError(f"{name}: {t.size} finite values needed (one per knot)")
        if self.pressure[0] != 0.0:
            raise ValueError(f"pressure at Jt = 1 must be 0, got {self.pressure[0]!r}")
        if np.any(self.shear < 0):
            raise ValueError("shear: the transverse shear modulus must be >= 0")
        for name in ("axial_modulus", "longitudinal_shear", "shear_stiffening"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} = {getattr(self, name)!r}: finite and >= 0")
        if not 0 < self.vf0 < 1:
            raise ValueError(f"vf0 = {self.vf0!r}: between 0 and 1")

    @classmethod
    def linear(cls, axial_modulus, longitudinal_shear, vf0, bulk, shear, jt_min=0.8):
        """pc = bulk (1 − Jt), μ = shear (constant): a hand-checkable material."""
        t = np.array([1.0, jt_min])
        return cls(axial_modulus, longitudinal_shear, vf0, t, bulk * (1 - t),
                   -bulk * np.ones(2), shear * np.ones(2), np.zeros(2))

    # the tables ---------------------------------------------------------------------
    def _pc(self, jt):
        v, d, i = _hermite(self.knots, self.pressure, self.pressure_slope, jt)
        on = np.real(jt) <= 1.0
        return np.where(on, v, 0.0), np.where(on, d, 0.0), np.where(on, -i, 0.0)

    def _mu(self, jt):
        v, d, _ = _hermite(self.knots, self.shear, self.shear_slope, jt)
        on = np.real(jt) <= 1.0
        mu1, s1 = float(self.shear[0]), float(self.shear_slope[0])
        if mu1 > 0:
            # beyond Jt = 1 (tension) μ continues as μ(1) exp(μ'(1) (Jt − 1) / μ(1)):
            # the same value and slope at Jt = 1, so that the stress of a distorted state
            # has no jump there, and μ > 0 on
            tail = mu1 * np.exp(s1 * (jt - 1.0) / mu1)
            return np.where(on, v, tail), np.where(on, d, s1 / mu1 * tail)
        return np.where(on, v, mu1), np.where(on, d, 0.0)

    def pressure_at(self, jt):
        """pc(Jt) [stress]: the compaction pressure (0 for Jt ≥ 1)."""
        return self._pc(np.asarray(jt, float))[0]

    def shear_at(self, jt):
        """μ(Jt) [stress]: the transverse shear modulus."""
        return self._mu(np.asarray(jt, float))[0]

    # kinematics ---------------------------------------------------------------------
    @staticmethod
    def _a0(a0):
        return np.array([1.0, 0.0, 0.0]) if a0 is None else np.asarray(a0, float)

    def _invariants(self, F, a0):
        C = np.swapaxes(F, -1, -2) @ F
        Ca = C @ a0
        i1 = np.trace(C, axis1=-2, axis2=-1)
        i3 = _det(F) ** 2
        i4 = Ca @ a0
        i5 = np.sum(Ca * Ca, axis=-1)
        return C, i1, i3, i4, i5

    def _partials(self, F, a0):
        """(W, W1, W3, W4, W5, J) at F (complex F allowed: the complex step)."""
        C, i1, i3, i4, i5 = self._invariants(F, a0)
        J = _det(F)
        lf = np.sqrt(i4)
        jt = J / lf
        r = np.sqrt(i3 * i4)
        x = (i1 * i4 - i5) / (2 * r)
        s = i5 / i4 ** 2 - 1
        pc, _, wc = self._pc(jt)
        mu, dmu = self._mu(jt)
        e1, gl, nu = self.axial_modulus, self.longitudinal_shear, self.shear_stiffening
        w = e1 / 8 * (i4 - 1) ** 2 + wc + mu * (x - 1) + nu / 2 * (x - 1) ** 2 + gl / 2 * s
        wj = -pc + dmu * (x - 1)              # ∂W/∂Jt
        mu = mu + nu * (x - 1)                # ∂W/∂x: the shear modulus at this distortion
        w1 = mu * i4 / (2 * r)
        w3 = wj * jt / (2 * i3) - mu * x / (2 * i3)
        w4 = (e1 / 4 * (i4 - 1) - wj * jt / (2 * i4) + mu * (i1 / (2 * r) - x / (2 * i4))
              - gl * i5 / i4 ** 3)
        w5 = -mu / (2 * r) + gl / (2 * i4 ** 2)
        return w, w1, w3, w4, w5, J

    def state(self, F, a0=None):
        """(lf, Vf, Jt, a): the fibre stretch, volume fraction, transverse area ratio
        and the current unit fibre direction F a0 / |F a0|."""
        F, a0 = np.asarray(F, float), self._a0(a0)
        a = F @ a0
        lf = np.sqrt(np.sum(a * a, axis=-1))
        jt = np.linalg.det(F) / lf
        return lf, self.vf0 / jt, jt, a / lf[..., None]

    # stresses -----------------------------------------------------------------------
    def energy(self, F, a0=None):
        """W [stress]: energy per unit reference volume."""
        return self._partials(np.asarray(F, float), self._a0(a0))[0]

    def kirchhoff(self, F, a0=None):
        """τ = J σ (..., 3, 3) [stress]."""
        F = np.asarray(F)
        a0 = self._a0(a0)
        _, w1, w3, w4, w5, _ = self._partials(F, a0)
        b = F @ np.swapaxes(F, -1, -2)
        a = F @ a0
        ba = b @ a[..., None]
        aa = a[..., :, None] * a[..., None, :]
        aba = a[..., :, None] * ba[..., None, :, 0]
        e = lambda v: np.asarray(v)[..., None, None]        # noqa: E731
        return 2 * (e(w1) * b + e(w3 * _i3(F)) * np.eye(3) + e(w4) * aa
                    + e(w5) * (aba + np.swapaxes(aba, -1, -2)))

    def cauchy(self, F, a0=None):
        """σ (..., 3, 3) [stress]: tension positive."""
        F = np.asarray(F, float)
        return self.kirchhoff(F, a0) / np.linalg.det(F)[..., None, None]

    def pk2(self, F, a0=None):
        """S = F⁻¹ τ F⁻ᵀ (..., 3, 3) [stress]."""
        F = np.asarray(F, float)
        Fi = np.linalg.inv(F)
        return Fi @ self.kirchhoff(F, a0) @ np.swapaxes(Fi, -1, -2)

    def tangent(self, F, a0=None, order=VOIGT_UMAT):
        """The Jaumann-rate tangent (..., 6, 6) [stress], ``DDSDDE`` of a finite-strain
        UMAT: column (ij) is dτ/dh / J along F̂ = F + (h/2)(e_i e_jᵀ + e_j e_iᵀ) F
        (engineering shear), rows the Cauchy components, both in ``order``."""
        F = np.asarray(F, float)
        J = np.linalg.det(F)
        out = np.empty(F.shape[:-2] + (6, 6))
        for col, (i, j) in enumerate(order):
            E = np.zeros((3, 3))
            E[i, j] += 0.5
            E[j, i] += 0.5
            tau = self.kirchhoff(F + 1j * COMPLEX_STEP * (E @ F), a0)
            for row, (k, m) in enumerate(order):
                out[..., row, col] = tau[..., k, m].imag / COMPLEX_STEP / J
        return out

    # the tables from cell laws ---------------------------------------------------------
    @classmethod
    def from_cells(cls, compaction_law, shear_law, at, units="SI", axial_modulus=None,
                   longitudinal_shear=None, points=33, extrapolate=False, defaults=None,
                   pure_shear_law=None, shear_degree=None):
        """The material identified from periodic-cell laws: pc(Jt) from the biaxial
        cell's ``core`` law at ε_b = 1 − √Jt, μ(Jt) from the uniaxial cell's
        ``cell_shear`` law at ε_u = 1 − Jt, and with ``pure_shear_law`` (the pure-shear
        cell's ``cell_pure_shear`` law) μ(1) and the shear stiffening ν from it; E1 and
        GL still assumed. :func:`multiscale_tow.law.cell_material.material_from_cells`
        says how."""
        from .cell_material import SHEAR_DEGREE, material_from_cells
        return material_from_cells(
            compaction_law, shear_law, at, units, axial_modulus, longitudinal_shear, points,
            extrapolate, defaults, pure_shear_law,
            SHEAR_DEGREE if shear_degree is None else shear_degree)

    # the tables from a law ------------------------------------------------------------
    @classmethod
    def from_law(cls, law, at, units="SI", shear_ratio=None, axial_modulus=None,
                 longitudinal_shear=None, points=33, extrapolate=False, defaults=None):
        """The material of a plate-compression law ``p(ε)`` at the design point ``at``,
        built so that plate compaction, ``F = diag(1, 1, λ)`` with the fibres along 1,
        gives the law back: ``σ33 = −p(1 − λ)``.

        ASSUMPTIONS, until a law carries identified transverse and axial constants:

        * a **constant** transverse shear modulus (the distortion energy ``μ β`` in
          the distortion invariant alone, as Charmetant and Boisse's forming
          materials), ``μ = shear_ratio · μ_max`` (default ``law.lateral
          ["shear_ratio"]``, else ``MESO_SHEAR_RATIO`` = 0.1), where
          ``μ_max = min(p'(0), min_ε p(ε) / a(ε))`` over the table's strains, with
          ``a(λ) = (1/λ² − 1)/2`` the distortion stress of plate compaction per unit
          μ: the largest constant μ that leaves the compaction pressure ≥ 0;
        * ``pc(Jt) = p(1 − Jt) − μ a(Jt)``, ``dpc/dJt = −p'(1 − Jt) + μ / Jt³``
          (exact): the compaction pressure is the law less the distortion stress it
          carries in plate compaction, so that ``σ33 = −pc − μ a = −p`` (exactly at
          the knots, and to the interpolation of ``μ a`` between them);
        * ``GL = shear_ratio · p(ε_max) / ε_max`` (the secant at the validity's end);
        * ``E1 = fibre modulus · Vf0``: the fibre modulus from ``at["fiber_modulus"]``
          or the law's design (``[base.fiber] modulus``), Vf0 from the law's Vf0
          regression; else ``axial_modulus`` [Pa] must be given.

        ``shear_ratio`` must lie in [0, 1); the compaction pressure must rise with
        compaction (``dpc/dJt ≤ 0`` at the knots), else an ``ExportError`` says where.
        Knots: the spline laws' own strain knots (the Hermite table is then the law's
        PCHIP exactly), else ``points`` knots evenly from Jt = 1 to 1 − ε_max.
        Stresses in ``units`` (``law.export.UNITS``).

        A law that carries the material identified from periodic cells
        (``law.transverse_material``, :func:`.cell_material.material_law`) gives that
        material instead, with none of the assumptions above but E1 and GL
        (:func:`.cell_material.law_material`)."""
        from .export import ExportError, check_at, unit_system as _units
        from .law import MESO_SHEAR_RATIO, SPLINES, ValidityWarning
        if law.transverse_material:
            if shear_ratio is not None:
                raise ExportError("the law carries the material identified from periodic "
                                  "cells, whose shear modulus is measured: a shear ratio "
                                  "does not apply to it (leave --shear-ratio out)")
            from .cell_material import law_material
            return law_material(law, at, units, axial_modulus, longitudinal_shear, points,
                                extrapolate, defaults)
        scale, sname, _ = _units(units)
        at, notes = check_at(law, at, extrapolate, None, defaults)
        emax = float(law.validity["strain"]["max"])
        if law.model in SPLINES:
            eps = np.concatenate([[0.0], np.asarray(law.knots, float)])
        else:
            eps = np.linspace(0.0, emax, int(points))
        ratio = float(shear_ratio if shear_ratio is not None else
                      (law.lateral or {}).get("shear_ratio", MESO_SHEAR_RATIO))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ValidityWarning)
            p = np.asarray(law.stress(eps, **at), float)
            dp = np.asarray(law.tangent(eps, **at), float)
            secant = float(law.stress(emax, **at)) / emax
        p[0] = 0.0
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(dp))):
            raise ExportError(f"the law has a non-finite pressure or slope at {at} "
                              "(a power law with n < 1 has no slope at 0): no material")
        vf0 = float(law._vf0(1, at)[0])
        if not 0 < vf0 < 1:
            raise ExportError(f"the law has no initial volume fraction at {at} "
                              f"(Vf0 = {vf0!r}): no material")
        if axial_modulus is None:
            ef = at.get("fiber_modulus", _design_fibre_modulus(law))
            if ef is None:
                raise ExportError("no axial modulus: the law has no fibre modulus (a "
                                  "factor or the design's [base.fiber] modulus); give "
                                  "axial_modulus [Pa]")
            axial_modulus = float(ef) * vf0
            notes = notes + [f"E1 = fibre modulus {float(ef):g} Pa x Vf0 {vf0:.4g}"]
        gl = ratio * secant if longitudinal_shear is None else float(longitudinal_shear)
        mu, pc, dpc, mu_max = plate_calibration(eps, p, dp, ratio)
        notes = notes + [f"assumed: mu = {ratio:g} x {mu_max:.6g} Pa "
                         "(constant; the largest that keeps pc >= 0), GL = "
                         f"{ratio:g} x secant at strain {emax:g}, pc(Jt) = p(1 - Jt) - "
                         "mu (1/Jt^2 - 1)/2 (plate compaction gives the law)"]
        lam = 1.0 - eps
        return cls(axial_modulus * scale, gl * scale, vf0, lam, pc * scale, dpc * scale,
                   np.full(lam.shape, mu * scale), np.zeros(lam.shape), sname, tuple(notes))


def plate_calibration(eps, p, dp, shear_ratio):
    """``(μ, pc, dpc/dJt, μ_max)`` of :meth:`TransverseMaterial.from_law` at the
    strains ``eps`` (the first 0) of a law's pressure ``p`` and slope ``dp`` [stress]:
    the constant shear modulus ``shear_ratio · μ_max`` and the compaction pressure at
    ``Jt = 1 − ε`` with which plate compaction gives ``σ33 = −p``.

    >>> e = np.array([0.0, 0.1, 0.2])
    >>> mu, pc, _, _ = plate_calibration(e, 1e3 * e, np.full(3, 1e3), 0.5)
    >>> lam = 1 - e
    >>> bool(np.allclose(pc + mu * (1 / lam ** 2 - 1) / 2, 1e3 * e))   # σ33 = −p
    True
    """
    from .export import ExportError
    ratio = float(shear_ratio)
    if not (np.isfinite(ratio) and 0.0 <= ratio < 1.0):
        raise ExportError(f"shear ratio {ratio!r}: the transverse shear modulus is that "
                          "fraction of the largest one the law admits, in [0, 1)")
    lam = 1.0 - eps
    a = (1.0 / lam ** 2 - 1.0) / 2.0
    mu_max = float(min(dp[0], np.min(p[1:] / a[1:])))
    if not mu_max > 0:
        raise ExportError("the law's slope at strain 0 is 0 (or its pressure is not "
                          "positive): no constant transverse shear modulus leaves its "
                          "plate compaction pressure >= 0 at small strain, so no "
                          "finite-strain material is written")
    mu = ratio * mu_max
    pc = p - mu * a
    pc[0] = 0.0
    dpc = -dp + mu / lam ** 3
    rising = dpc <= 0
    if not rising.all():
        bad = ", ".join(f"{e:g}" for e in eps[~rising][:5])
        raise ExportError(f"with shear ratio {ratio:g} the compaction pressure falls as "
                          f"the tow compacts at strain {bad} (the law's slope is below "
                          "the distortion stiffness mu/Jt^3 there): give a smaller "
                          "--shear-ratio")
    return mu, pc, dpc, mu_max


def _design_fibre_modulus(law):
    import tomllib
    text = (law.provenance or {}).get("design", "")
    try:
        return tomllib.loads(text).get("base", {}).get("fiber", {}).get("modulus")
    except (tomllib.TOMLDecodeError, TypeError):
        return None


def _det(F):
    return (F[..., 0, 0] * (F[..., 1, 1] * F[..., 2, 2] - F[..., 1, 2] * F[..., 2, 1])
            - F[..., 0, 1] * (F[..., 1, 0] * F[..., 2, 2] - F[..., 1, 2] * F[..., 2, 0])
            + F[..., 0, 2] * (F[..., 1, 0] * F[..., 2, 1] - F[..., 1, 1] * F[..., 2, 0]))


def _i3(F):
    return _det(F) ** 2


def props(material):
    """The subroutines' constants: ``[E1, GL, Vf0, K, Jt_1..K, pc_1..K, dpc_1..K,
    mu_1..K, dmu_1..K]`` (NPROPS = 4 + 5K), then ``nu`` where the material has a shear
    stiffening (NPROPS = 5 + 5K), and their labels."""
    m, k = material, material.knots.size
    values = [m.axial_modulus, m.longitudinal_shear, m.vf0, float(k)]
    labels = ["E1", "GL", "Vf0", "K"]
    for name, arr in (("Jt", m.knots), ("pc", m.pressure), ("dpc/dJt", m.pressure_slope),
                      ("mu", m.shear), ("dmu/dJt", m.shear_slope)):
        values += [float(v) for v in arr]
        labels += [f"{name} {i + 1}" for i in range(k)]
    if m.shear_stiffening:
        values.append(float(m.shear_stiffening))
        labels.append("nu")
    return values, labels


def from_props(values, stress_unit="?"):
    """The material of a constants list written by ``props``."""
    v = np.asarray(values, float)
    k = int(round(v[3]))
    t = v[4:4 + 5 * k].reshape(5, k)
    nu = float(v[4 + 5 * k]) if v.size > 4 + 5 * k else 0.0
    return TransverseMaterial(v[0], v[1], v[2], *t, stress_unit=stress_unit,
                              shear_stiffening=nu)
