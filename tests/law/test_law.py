"""Law fitting: recovers known laws, honest errors, exact JSON, clear failures."""
import json
import warnings

import numpy as np
import pytest
import xarray as xr

from multiscale_tow.law import Law, LawError, fit
from multiscale_tow.law.law import ValidityWarning

# a strain range long enough for the curve shapes to differ beyond the noise
STRAIN = np.linspace(0, 0.3, 13)
AR = np.array([2.0, 4.0, 8.0])
EF = np.array([230e9, 300e9, 400e9, 600e9])


def synthetic_cube(kind, noise=0.01, seed=0):
    """A cube made from a known law: (aspect_ratio, fiber_modulus, strain)."""
    rng = np.random.default_rng(seed)
    a, e, s = np.meshgrid(AR, EF, STRAIN, indexing="ij")
    width0 = 1e-3
    vf0 = 0.5 * (a / 2) ** 0.1          # packing: fibre fraction grows with aspect ratio
    if kind == "toll":
        ke = 2e3 * (e / 3e11) ** 1.0 * (a / 4) ** 0.3
        n = 4.0 * np.ones_like(a)
        p = ke * (vf0 ** n) * ((1 - s) ** (-n) - 1)
    else:  # power
        p = 5e8 * (e / 3e11) * (a / 4) ** -0.2 * s ** 1.5
    p = p * np.exp(noise * rng.standard_normal(p.shape))
    force = p * width0
    dims = ("aspect_ratio", "fiber_modulus", "strain")
    ones = np.ones_like(force)
    return xr.Dataset(
        {"force": (dims, force, {"units": "N/m"}),
         "width": (dims, width0 * ones * (1 - 0.1 * s), {"units": "m"}),
         "volume_fraction": (dims, vf0 / (1 - s), {"units": "1"}),
         "stress_yy": (dims, -p, {"units": "Pa"}),
         "converged": (dims, ones.astype(np.int8)),
         "status": (dims[:2], np.ones(a.shape[:2], np.int8)),
         "first_unstable_strain": (dims[:2], np.full(a.shape[:2], np.nan))},
        coords={"aspect_ratio": AR, "fiber_modulus": EF, "strain": STRAIN})


def usable_points(cube, spread_limit=0.01):
    """Design points a fit may use, counted here from the cube itself: solved
    (status 1), every increment converged, finite forces, reproducible."""
    st = cube.status.values
    conv = cube.converged.transpose(..., "strain").values.astype(int)
    force = cube.force.transpose(..., "strain").values
    ok = (st == 1) & (conv == 1).all(axis=-1) & np.isfinite(force).all(axis=-1)
    if "force_spread" in cube:
        ok &= ~(cube.force_spread.values > spread_limit)
    return int(ok.sum())


def held_out_count(n):
    """The documented hold-out: about 20 % of the usable points, none below 5."""
    return int(np.floor(0.2 * n + 0.5)) if n >= 5 else 0


@pytest.mark.parametrize("kind", ["toll", "power"])
def test_fit_recovers_the_generating_law_within_its_uncertainty(kind):
    cube = synthetic_cube(kind)
    law = fit(cube)
    assert law.model == kind
    names, cols, coef, se = law.parameter_table()
    # log-linear exponents of the factors (standardised log regressors -> divide by scale)
    reg = law.regressors
    j_ef = 1 + reg.names.index("fiber_modulus")
    j_ar = 1 + reg.names.index("aspect_ratio")
    first = 0  # the first parameter carries the factor dependence in both laws
    exp_ef = coef[first, j_ef] / reg.scale[j_ef - 1]
    exp_ar = coef[first, j_ar] / reg.scale[j_ar - 1]
    se_ef = se[first, j_ef] / reg.scale[j_ef - 1]
    se_ar = se[first, j_ar] / reg.scale[j_ar - 1]
    true_ef, true_ar = (1.0, 0.3) if kind == "toll" else (1.0, -0.2)
    assert abs(exp_ef - true_ef) < 4 * se_ef + 1e-3
    assert abs(exp_ar - true_ar) < 4 * se_ar + 1e-3
    # the exponent n / 1.5 itself
    n_fit = np.exp(coef[1, 0])
    n_true = 4.0 if kind == "toll" else 1.5
    assert abs(np.log(n_fit / n_true)) < 4 * se[1, 0] + 1e-3
    # CV error of the right model is at the noise level (1 %)
    assert law.cross_validation["rms_relative_error"] < 0.03
    assert law.monotone


def test_held_out_points_are_reproducible_and_not_fitted():
    cube = synthetic_cube("toll")
    a, b = fit(cube, model="toll"), fit(cube, model="toll")
    n = AR.size * EF.size                      # the synthetic grid, all points solved
    assert a.held_out == b.held_out and len(a.held_out) == held_out_count(n) == 2
    assert a.excluded["used"] == n == usable_points(cube)


def test_json_round_trip_is_exact_and_has_the_contract_keys(tmp_path):
    law = fit(synthetic_cube("power"))
    text = law.to_json(tmp_path / "law.json")
    d = json.loads(text)
    for key in ("model", "parameters", "covariance", "validity", "cross_validation",
                "held_out", "provenance"):
        assert key in d
    for key in ("rms_relative_error", "max_relative_error"):
        assert 0 <= d["cross_validation"][key] < 1
    assert set(d["validity"]) == {"strain", "aspect_ratio", "fiber_modulus"}
    back = Law.from_json(tmp_path / "law.json")
    assert back.to_json() == text
    f = dict(aspect_ratio=5.0, fiber_modulus=3.3e11)
    np.testing.assert_array_equal(back.stress(STRAIN, **f), law.stress(STRAIN, **f))


def test_outside_validity_warns_or_raises():
    law = fit(synthetic_cube("power"), model="power")
    with pytest.warns(ValidityWarning):
        law.stress(0.02, aspect_ratio=20.0, fiber_modulus=3e11)
    with pytest.raises(LawError):
        law.stress(0.02, strict=True, aspect_ratio=4.0, fiber_modulus=3e11 * 10)


def test_tangent_is_the_derivative_of_the_stress():
    for model in ("power", "toll", "spline", "exponential"):
        law = fit(synthetic_cube("toll"), model=model)
        e = np.linspace(0.005, 0.045, 9)
        f = dict(aspect_ratio=4.0, fiber_modulus=3e11)
        h = 1e-6
        fd = (law.stress(e + h, **f) - law.stress(e - h, **f)) / (2 * h)
        np.testing.assert_allclose(law.tangent(e, **f), fd, rtol=1e-4)


def test_bad_cubes_and_models_raise_clear_errors():
    cube = synthetic_cube("toll")
    with pytest.raises(LawError, match="force"):
        fit(cube.drop_vars("force"))
    failed = cube.copy()
    failed["status"] = failed.status * 0 + 2
    with pytest.raises(LawError, match="no usable design point"):
        fit(failed)
    with pytest.raises(LawError, match="unknown model"):
        fit(cube, model="magic")


def test_non_converged_points_are_excluded_and_counted():
    cube = synthetic_cube("toll")
    conv = cube.converged.values.copy()
    conv[0, 0, 5] = 0
    cube["converged"] = (cube.converged.dims, conv)
    law = fit(cube, model="toll")
    assert law.excluded["not_converged"] == 1
    assert law.excluded["used"] == AR.size * EF.size - 1 == usable_points(cube)


def test_real_cube_from_a_sweep_gives_a_monotone_law_with_cv_errors(tmp_path):
    from multiscale_tow.sweep import Design, run
    from tests.conftest import small_design
    design = Design.from_toml_text(small_design(
        "aspect_ratio = [1.5, 2.0, 3.0]\nfiber_modulus = [230e9, 400e9]", 5, 0.04))
    cube = run(design, tmp_path / "c.nc", workers=2, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        law = fit(cube)
    assert law.monotone
    cv = law.cross_validation
    assert np.isfinite(cv["rms_relative_error"]) and cv["max_relative_error"] >= cv["rms_relative_error"]
    n = usable_points(cube)
    assert law.excluded["used"] == n and len(law.held_out) == held_out_count(n)


def test_irreproducible_points_are_left_out_unless_asked():
    cube = synthetic_cube("toll")
    spread = np.zeros(cube.status.shape)
    spread[1, 2] = 0.05                      # this point's force depends on the algorithm
    cube["force_spread"] = (cube.status.dims, spread)
    law = fit(cube, model="toll")
    n = AR.size * EF.size
    assert law.excluded["irreproducible"] == 1
    assert law.excluded["used"] == n - 1 == usable_points(cube)
    kept = fit(cube, model="toll", include_irreproducible=True)
    assert kept.excluded["used"] == n == usable_points(cube, spread_limit=np.inf)


def test_the_shipped_reference_cube_gives_a_monotone_toll_law():
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / "data" / "reference_cube.nc"
    cube = xr.open_dataset(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        law = fit(cube)
    n = usable_points(cube)
    assert law.monotone and law.excluded["used"] == n
    assert len(law.held_out) == held_out_count(n)
    scores = law.cross_validation["all_models"]
    best = min(v["rms_relative_error"] for v in scores.values() if v["rms_relative_error"])
    assert law.cross_validation["rms_relative_error"] == best < 0.1


def test_fit_reads_a_latin_hypercube_cube(tmp_path):
    from multiscale_tow.sweep import Design, run
    design = Design.from_toml_text('''
kind = "latin_hypercube"
samples = 6
seed = 3
[base.tow]
semi_axes = [0.1e-3, 0.04e-3]
[base.loading]
increments = 4
[factors]
fiber_modulus = { min = 230e9, max = 600e9, log = true }
''')
    cube = run(design, tmp_path / "lhs.nc", workers=2, progress=False, log=lambda m: None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        law = fit(cube, model="power")
    assert law.regressors.names == ("fiber_modulus",)
    assert law.excluded["used"] == usable_points(cube)
    # the same tow with a stiffer fibre is stiffer (a power law in the modulus)
    lo, hi = law.validity["fiber_modulus"]["min"], law.validity["fiber_modulus"]["max"]
    assert law.stress(0.03, fiber_modulus=hi) > law.stress(0.03, fiber_modulus=lo)


def test_core_target_is_a_material_law_of_the_square_lattice():
    """Target 'core' fits −core_stress_yy; on the square lattice the core σxx/σyy
    (lateral_ratio) is ~0 (columns carry the load) and the core stiffness is the
    contact stiffness per filament, k = π E_f L / (8 (1 − ν²)) per unit area."""
    from pathlib import Path
    import xarray as xr
    from multiscale_tow.law import fit
    from multiscale_tow.law.data import prepare
    with xr.open_dataset(Path(__file__).parents[2] / "data" / "reference_cube.nc") as cube:
        cube = cube.load()
    data = prepare(cube, target="core")
    np.testing.assert_array_equal(data.p, -cube.core_stress_yy.stack(
        point=[d for d in cube.force.dims if d != "strain"]).transpose("point", "strain").values)
    law = fit(cube, target="core")
    assert law.target == "core"
    assert abs(law.lateral["lateral_ratio"]) < 0.01
    assert law.lateral["shear_ratio"] > 0 and law.lateral["lateral_stiffness_ratio"] == 1.0
    # initial modulus of the core against the series springs of one column: n rows in
    # the quarter, the top filament moves with the plate (kinematic contact), so n − 1
    # contacts plus half of the one with the mirror image carry the n·d of height
    sel = dict(aspect_ratio=4.0, coating_thickness=2.5e-6, fiber_modulus=400e9,
               coating_modulus=1e9)
    k = np.pi * 400e9 / (8 * (1 - 0.2 ** 2))
    n = round(float(cube.thickness.sel(sel).isel(strain=0)) / 2 / 10e-6)
    p1 = -float(cube.core_stress_yy.sel(sel).isel(strain=1))
    e1 = float(cube.strain[1])
    assert p1 / e1 == pytest.approx(k * n / (n - 0.5), rel=0.03)
    with pytest.raises(LawError, match="target"):
        prepare(cube, target="bogus")


def test_rupture_strain_is_a_law_output(tmp_path):
    """A cube whose coating ruptures: the law carries a regression of the rupture
    strain on the factors that reproduces the cube's rupture strains, and survives
    the JSON round trip; points without rupture are counted as censored."""
    from multiscale_tow.sweep import Design, run
    design = Design.from_toml_text("""
kind = "grid"
[base.tow]
semi_axes = [0.2e-3, 0.05e-3]
[base.coating]
strength = 2e6
on_rupture = "break"
[base.loading]
increments = 10
[factors]
aspect_ratio = [2.0, 2.5, 3.0, 4.0, 8.0]
coating_thickness = [2e-6, 5e-6, 10e-6]
""")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cube = run(design, tmp_path / "c.nc", workers=1, progress=False)
        law = fit(cube)
    rup = cube.coating_rupture_strain
    assert np.isnan(rup.sel(aspect_ratio=8.0)).all() and np.isfinite(rup.sel(aspect_ratio=2.0)).all()
    r = law.rupture
    # only the fitted points enter the rupture fit: the held-out ones are left out
    held = {(p["aspect_ratio"], p["coating_thickness"]) for p in law.held_out}
    assert held
    fitted = np.array([[(a, h) not in held for h in rup.coating_thickness.values]
                       for a in rup.aspect_ratio.values])
    assert r["points_censored"] == int((np.isnan(rup.values) & fitted).sum()) > 0
    assert r["points_ruptured"] == int((np.isfinite(rup.values) & fitted).sum())
    assert r["rms_log_error"] < 0.1
    for a in (2.0, 3.0):
        for h in (2e-6, 10e-6):
            pred = law.rupture_strain(aspect_ratio=a, coating_thickness=h)
            assert pred == pytest.approx(float(rup.sel(aspect_ratio=a, coating_thickness=h)),
                                         rel=0.15)
    again = Law.from_json(law.to_json())
    assert again.rupture_strain(aspect_ratio=2.0, coating_thickness=5e-6) == \
        law.rupture_strain(aspect_ratio=2.0, coating_thickness=5e-6)


def test_the_best_law_is_the_best_that_rises():
    """A forming code needs a loading curve that rises: a cube whose curves dip between
    two strains is followed exactly by the spline (CV error ~0) but the spline then
    falls there, so the lowest-CV law that rises everywhere is chosen."""
    cube = synthetic_cube("toll", noise=0.0)
    f = cube.force.values.copy()
    f[..., 9] = 0.5 * (f[..., 8] + f[..., 7])          # below the strain before it
    cube["force"].values[:] = f
    law = fit(cube)
    scores = law.cross_validation["all_models"]
    assert scores["spline"]["monotone"] is False
    assert scores["spline"]["rms_relative_error"] < 1e-9
    rising = {m: s["rms_relative_error"] for m, s in scores.items() if s["monotone"]}
    assert law.model == min(rising, key=rising.get) and law.monotone
    # asked for by name, the falling spline is given, and says so
    named = fit(cube, model="spline")
    assert named.model == "spline" and named.monotone is False


def test_the_monotone_spline_rises_where_the_data_fall_and_follows_them_elsewhere():
    """The spline of the increments between knots: where a curve falls (the dipping
    cube above) it rises anyway, at the floor; elsewhere it is the data; its sum of
    increments is the data's where they rise (a monotone cube, to round-off)."""
    clean = synthetic_cube("toll", noise=0.0)
    law = fit(clean, model="monotone_spline", hold_out=0)
    assert law.monotone and law.cross_validation["rms_relative_error"] < 1e-6
    cube = clean.copy(deep=True)
    f = cube.force.values.copy()
    f[..., 9] = 0.5 * (f[..., 8] + f[..., 7])          # below the strain before it
    cube["force"].values[:] = f
    dipping = fit(cube, model="monotone_spline", hold_out=0)
    assert dipping.monotone
    dense = np.linspace(0, STRAIN.max(), 400)[1:]
    for a in AR:
        for e in EF:
            assert np.all(np.diff(dipping.stress(dense, aspect_ratio=a, fiber_modulus=e)) > 0)
            assert np.all(dipping.tangent(dense, aspect_ratio=a, fiber_modulus=e) > 0)
            truth = cube.force.sel(aspect_ratio=a, fiber_modulus=e).values / 1e-3
            pred = dipping.stress(STRAIN, aspect_ratio=a, fiber_modulus=e)
            np.testing.assert_allclose(pred[1:9], truth[1:9], rtol=1e-9)
    again = Law.from_json(dipping.to_json())
    np.testing.assert_array_equal(again.stress(dense, aspect_ratio=AR[0], fiber_modulus=EF[0]),
                                  dipping.stress(dense, aspect_ratio=AR[0], fiber_modulus=EF[0]))


def _point_of(law_factors):
    return (int(np.flatnonzero(AR == law_factors["aspect_ratio"])[0]),
            int(np.flatnonzero(EF == law_factors["fiber_modulus"])[0]))


def test_pointwise_error_is_the_leave_one_out_error_at_each_strain():
    # power laws fitted to toll curves: a misfit that differs from strain to strain
    cube = synthetic_cube("toll", noise=0.0)
    law = fit(cube, model="power")
    loc = law.cross_validation["local"]
    assert loc["strain"] == STRAIN[1:].tolist()
    held = {_point_of(h) for h in law.held_out}
    train = [(i, j) for i in range(AR.size) for j in range(EF.size) if (i, j) not in held]
    assert len(train) == 10          # leave-one-point-out over the fitted points
    errors = []
    for i, j in train:
        # the same fit without point (i, j) and the held-out points (marked failed)
        sub = cube.copy(deep=True)
        status = sub.status.values.copy()
        for k, m in held | {(i, j)}:
            status[k, m] = 0
        sub["status"] = (sub.status.dims, status)
        other = fit(sub, model="power", hold_out=0)
        truth = cube.force.values[i, j] / cube.width.values[i, j, 0]
        pred = other.stress(STRAIN, aspect_ratio=AR[i], fiber_modulus=EF[j])
        errors.append(np.abs(pred - truth)[1:] / truth[1:])
    errors = np.array(errors)
    np.testing.assert_allclose(loc["median"], np.median(errors, axis=0), rtol=1e-5)
    np.testing.assert_allclose(loc["max"], np.max(errors, axis=0), rtol=1e-5)
    # relative to the pressure at the same strain, the small strains are the worst here
    assert loc["median"][0] > 3 * law.cross_validation["rms_relative_error"]


def test_the_pointwise_error_of_the_generating_law_is_zero():
    law = fit(synthetic_cube("toll", noise=0.0), model="toll")
    assert max(law.cross_validation["local"]["max"]) < 1e-6


def test_pointwise_error_comes_with_the_held_out_means_standard_error():
    base = synthetic_cube("toll", noise=0.0)
    reps = []
    for k, f in enumerate([0.9, 1.0, 1.1]):     # replicates scaled by a known factor
        c = base.copy(deep=True)
        c["force"] = c.force * f
        reps.append(c)
    cube = xr.concat(reps, dim="replicate").assign_coords(replicate=[0, 1, 2])
    for v in ("status", "first_unstable_strain", "width", "volume_fraction"):
        cube[v] = base[v]
    law = fit(cube, model="toll")
    assert law.scatter["replicates"] == 3
    # mean = the base curve; std over (0.9, 1.0, 1.1) = 0.1 of it; SE = 0.1 / sqrt 3
    se = law.cross_validation["local"]["mean_standard_error"]
    np.testing.assert_allclose(se, 0.1 / np.sqrt(3), rtol=1e-9)
    # the law is fitted to the replicate means, which are the generating curves here:
    # no pointwise error (the geometric mean would be 0.99666 of them)
    loc = law.cross_validation["local"]
    assert max(loc["max"]) < 1e-6


@pytest.mark.parametrize("model", ["toll", "power", "spline"])
def test_an_ensemble_law_is_the_arithmetic_replicate_mean(model):
    """Packings that scatter widely (here by 0.2 and 1.8 times the generating curve):
    the law is their mean pressure, which a forming code needs, not the geometric mean
    (0.6 of it) that a fit to the log of every replicate would give."""
    base = synthetic_cube("toll" if model != "power" else "power", noise=0.0)
    reps = []
    for f in (0.2, 1.8):
        c = base.copy(deep=True)
        c["force"] = c.force * f
        reps.append(c)
    cube = xr.concat(reps, dim="replicate").assign_coords(replicate=[0, 1])
    for v in ("status", "first_unstable_strain", "width", "volume_fraction"):
        cube[v] = base[v]
    law = fit(cube, model=model, hold_out=0)
    for a in AR:
        for e in EF:
            truth = base.force.sel(aspect_ratio=a, fiber_modulus=e).values / 1e-3
            pred = law.stress(STRAIN, aspect_ratio=a, fiber_modulus=e)
            np.testing.assert_allclose(pred[1:], truth[1:], rtol=1e-6)
    assert law.cross_validation["rms_relative_error"] < 1e-6


def test_replicates_are_grouped_whatever_the_order_of_the_cube_dimensions():
    base = synthetic_cube("toll", noise=0.02)
    reps = [base.copy(deep=True) for _ in range(3)]
    for k, c in enumerate(reps):
        c["force"] = c.force * (1 + 0.05 * (k - 1))
    first = xr.concat(reps, dim="replicate").assign_coords(replicate=[0, 1, 2])
    for v in ("status", "first_unstable_strain", "width", "volume_fraction"):
        first[v] = base[v]
    last = first.transpose("aspect_ratio", "fiber_modulus", "replicate", "strain")
    a, b = fit(first, model="toll"), fit(last, model="toll")
    assert a.held_out == b.held_out
    np.testing.assert_allclose(a.coefficients, b.coefficients, rtol=1e-9)
    assert a.scatter["max_relative_std"] == pytest.approx(0.05, rel=1e-9)


def test_the_choice_is_the_simplest_law_within_one_standard_error():
    """The one-standard-error rule on the pointwise CV score: a spline (one regression
    per knot) is chosen over a two-parameter law only when its score is lower by more
    than its standard error; a law that does not rise is never chosen while one rises."""
    from multiscale_tow.law.fit import choose

    def score(median, se, monotone=True):
        return {"pointwise_worst": median, "pointwise_worst_standard_error": se,
                "pointwise_median": median / 2, "pointwise_standard_error": se / 2,
                "pointwise_max": 3 * median, "monotone": monotone,
                # the error relative to each curve's peak no longer chooses
                "rms_relative_error": 1.0 - median}
    models = ["power", "toll", "spline", "monotone_spline"]
    scores = {"power": score(0.0455, 0.004), "toll": score(0.0348, 0.004),
              "spline": score(0.0314, 0.005, monotone=False),
              "monotone_spline": score(0.0346, 0.006)}
    assert choose(scores, models, 30) == "toll"            # 3.48 within 3.46 + 0.6
    scores["toll"] = score(0.0420, 0.004)
    assert choose(scores, models, 30) == "monotone_spline"  # 4.20 beyond 3.46 + 0.6
    scores["monotone_spline"] = score(0.0346, float("nan"))
    assert choose(scores, models, 30) == "monotone_spline"  # no standard error: the lowest
    # a cube whose spline resolves better than its standard error keeps the spline
    free = {"power": score(0.0186, 0.0009), "toll": score(0.0146, 0.0007),
            "spline": score(0.0095, 0.0013), "monotone_spline": score(0.0095, 0.0023)}
    assert choose(free, models, 20) == "spline"
