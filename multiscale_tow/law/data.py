"""A result cube as the fit sees it: the usable design points, flattened, and the
hold-out.

What is fitted (``target``):

* ``"pressure"`` (default): the plate force per metre over the initial tow width,
  p = F / W₀ [Pa], the quantity a forming code's tow-compression curve needs;
* ``"stress"``: the homogenised (Love–Weber) stress −σ_yy of the micro output [Pa];
* ``"core"``: the Love–Weber stress −σ_yy of the tow's core strip (``core_stress_yy``:
  the central quarter of the width, through the thickness), a material-level stress
  at the local strain ≈ the nominal strain, with the core's −σ_xx beside it. On a
  periodic cell (``loading.lateral = "periodic"``) the core is the whole box: on the
  ``biaxial`` path it is the compaction pressure pc against ε_b, the transverse area
  ratio Jt = (1 − ε_b)²;
* ``"cell_shear"``: the secant transverse shear modulus of the uniaxial-strain test of
  a periodic cell (``loading.path = "uniaxial"``),
  μ(ε) = (σ_xx − σ_yy) / (1/(1 − ε)² − 1) [Pa] at ε > 0 (0 at ε = 0, as a law assumes
  p(0) = 0): for a transversely isotropic material under F = diag(1, 1, 1 − ε) (fibres
  out of the plane), σ_xx − σ_yy = μ(Jt) (1/Jt² − 1) with Jt = 1 − ε exactly, so the
  ratio is the μ of ``law.transverse`` at Jt = 1 − ε. Only a cube whose base scene is
  a periodic uniaxial cell is accepted;
* ``"cell_pure_shear"``: the transverse deviator σ_xx − σ_yy [Pa] of a periodic cell in
  pure shear at constant area (``loading.path = "shear"``), which is 0 at ε = 0 and rises
  with the distortion: for the material of ``law.transverse`` it is
  2 (μ(1) + ν β) sinh γ with γ = 2 ln(1/(1 − ε)), β = cosh γ − 1, from which
  :func:`~multiscale_tow.law.cell_material.material_from_cells` identifies μ(1) and the
  shear stiffening ν. Only a cube whose base scene is a periodic pure-shear cell is
  accepted.

Points that failed, or with any non-converged increment, are excluded and counted;
so are points whose sensitivity check (design ``sensitivity = true``) found a force
spread above 1 %, unless ``include_irreproducible=True`` (a replicated design point is
tested as an ensemble, :func:`ensemble_irreproducible`). Points whose tangent was
indefinite at some increment are counted (``unstable``) and excluded with
``exclude_unstable=True``.

A design point with packing replicates has one row per replicate (``Data.group``
names its point); the fit sees their arithmetic mean (``Data.means``). About 20 % of
the design points are held out (reproducibly, :func:`split`) for the continuum check
and never used in the fit.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .law import LawError

__all__ = ["Data", "TARGETS", "prepare", "cell_loading", "cell_shear_modulus",
           "stack_points", "physics_provenance",
           "ensemble_irreproducible", "split"]

TARGETS = ("pressure", "stress", "core", "cell_shear", "cell_pure_shear")


@dataclass
class Data:
    """The usable design points of a cube, one row each (one per replicate)."""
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
    unstable: np.ndarray | None = None    # (P,) an indefinite tangent at some increment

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
    _check_target(cube, target)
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
    unstable = None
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
    elif target == "cell_shear":
        p = cell_shear_modulus(stacked.core_stress_xx.transpose("point", "strain").values,
                               stacked.core_stress_yy.transpose("point", "strain").values,
                               cube.strain.values.astype(float))
    elif target == "cell_pure_shear":
        p = (stacked.core_stress_xx.transpose("point", "strain").values
             - stacked.core_stress_yy.transpose("point", "strain").values)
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
                group=group[ok], replicates=reps,
                # kept (not excluded) unstable rows: the fit counts those it fits
                unstable=None if unstable is None or exclude_unstable else unstable[ok])


def _check_target(cube, target):
    """Refuse (``LawError``) a cube that is not a sweep cube or lacks the target."""
    if "force" not in cube:
        raise LawError("the cube has no 'force' variable: is it a multiscale_tow sweep cube?")
    if target not in TARGETS:
        raise LawError(f"target = {target!r}; choose one of {', '.join(TARGETS)}")
    if target == "core" and "core_stress_yy" not in cube:
        raise LawError("target = 'core' needs the variable 'core_stress_yy', which this cube "
                       "does not have (it was made by an older multiscale_tow): rerun the sweep")
    if target in ("cell_shear", "cell_pure_shear"):
        want = "uniaxial" if target == "cell_shear" else "shear"
        lateral, path = cell_loading(cube)
        if lateral != "periodic" or path != want:
            raise LawError(
                f"target = {target!r} needs a cube of periodic cells on the {want} path "
                f"(base scene loading.lateral = 'periodic', loading.path = {want!r}); this "
                f"cube's base scene has loading.lateral = {lateral!r}, loading.path = "
                f"{path!r}")
        if "core_stress_xx" not in cube:
            raise LawError(f"target = {target!r} needs the variables 'core_stress_xx' and "
                           "'core_stress_yy', which this cube does not have")


def cell_loading(cube):
    """``(loading.lateral, loading.path)`` of the cube's base scene (its ``base_scene``
    attribute; a periodic cell's path defaults to ``"uniaxial"``, ``None`` for another
    scene); a design factor ``loading.path`` or ``loading.lateral`` gives ``"mixed"``.

    >>> import xarray as xr
    >>> cell_loading(xr.Dataset(attrs={"base_scene": '[loading]\\nlateral = "periodic"'}))
    ('periodic', 'uniaxial')
    """
    import tomllib
    try:
        loading = tomllib.loads(cube.attrs.get("base_scene", "")).get("loading", {})
    except tomllib.TOMLDecodeError as err:
        raise LawError(f"the cube's base_scene attribute is not TOML ({err})") from None
    lateral = loading.get("lateral", "free")       # a base scene leaves out defaults
    path = loading.get("path", "uniaxial" if lateral == "periodic" else None)
    if "loading.lateral" in cube.coords:
        lateral = "mixed"
    if "loading.path" in cube.coords:
        path = "mixed"
    return lateral, path


def cell_shear_modulus(stress_xx, stress_yy, strain):
    """The secant transverse shear modulus of a uniaxial-strain cell test [Pa]:
    (σ_xx − σ_yy) / (1/(1 − ε)² − 1) at each strain (last axis), 0 at ε = 0.

    >>> cell_shear_modulus(np.array([[0.0, -1.0]]), np.array([[0.0, -3.0]]), np.array([0.0, 0.5]))
    array([[0.        , 0.66666667]])
    """
    strain = np.asarray(strain, float)
    distortion = 1.0 / (1.0 - strain) ** 2 - 1.0
    on = strain > 0
    out = np.zeros(np.broadcast(stress_xx, stress_yy).shape)
    sxx, syy = np.asarray(stress_xx), np.asarray(stress_yy)
    out[..., on] = (sxx[..., on] - syy[..., on]) / distortion[on]
    return out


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


def _split(n, seed=0, fraction=0.2):
    """Reproducible hold-out: about ``fraction`` of the points (none below 5 points).

    >>> [a.size for a in _split(10)], [a.size for a in _split(4)]
    ([8, 2], [4, 0])
    """
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    k = int(round(fraction * n)) if n >= 5 else 0
    return np.sort(order[k:]), np.sort(order[:k])


def split(data, seed=0, fraction=0.2):
    """The rows to fit and the rows held out, ``(train, held)``: about ``fraction`` of
    the design points held out (:func:`_split`), every replicate of a point together.

    ``fraction`` may instead be a mapping ``{factor: values}``: the design points held
    out are those whose every named factor takes one of its values (to 1e-9
    relative), e.g. ``{"aspect_ratio": [4.5]}`` holds out a level between the fitted
    ones (:func:`held_by_value`)."""
    groups = np.unique(data.group)
    if isinstance(fraction, dict):
        held = held_by_value(data, groups, fraction)
        return data.rows(groups[~held]), data.rows(groups[held])
    g_train, g_held = _split(len(groups), seed, fraction)
    return data.rows(groups[g_train]), data.rows(groups[g_held])


def held_by_value(data, groups, values):
    """Which of the design points ``groups`` the mapping ``{factor: values}`` holds out
    (a bool per group); a :class:`LawError` names a factor that is not the cube's, a
    value that no point has, or a choice that leaves nothing to fit."""
    first = np.array([np.flatnonzero(data.group == g)[0] for g in groups], int)
    held = np.ones(len(groups), bool)
    for name, wanted in values.items():
        if name not in data.names:
            raise LawError(f"--hold-out {name}: not a factor of the cube (its factors: "
                           f"{', '.join(data.names) or 'none'})")
        col = data.factors[first, data.names.index(name)]
        match = np.zeros(len(groups), bool)
        for v in np.atleast_1d(np.asarray(wanted, float)):
            hit = np.isclose(col, v, rtol=1e-9, atol=0.0)
            if not hit.any():
                levels = ", ".join(f"{x:g}" for x in np.unique(col))
                raise LawError(f"--hold-out {name}={v:g}: no usable design point has that "
                               f"value (its levels: {levels})")
            match |= hit
        held &= match
    if not held.any():
        raise LawError("--hold-out: no design point has all the values asked for")
    if held.all():
        raise LawError("--hold-out: every design point would be held out, none is left "
                       "to fit")
    return held
