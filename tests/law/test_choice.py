"""The choice of a law by its pointwise cross-validated error, and what a small design
supports: the regressors kept, the replicates and design points that 5 % needs."""
import warnings

import numpy as np
import pytest
import xarray as xr

from multiscale_tow.law import fit
from multiscale_tow.law.validation import pointwise_score

from test_law import STRAIN, synthetic_cube


def test_the_score_is_the_median_over_quiet_strains_of_the_median_over_curves():
    strain = np.array([0.0, 0.01, 0.02, 0.03, 0.04])
    local = np.array([[9.0, 0.5, 0.10, 0.02, 0.30],
                      [9.0, 0.5, 0.20, 0.04, 0.10],
                      [9.0, 0.5, 0.60, 0.06, 0.20]])
    # no replicates: every strain >= 2 %; medians 0.2, 0.04, 0.2 -> 0.2; max 0.6
    s = pointwise_score(local, strain)
    assert s["pointwise_median"] == pytest.approx(0.2)
    assert s["pointwise_max"] == pytest.approx(0.6)
    assert s["pointwise_strains"] == [0.02, 0.03, 0.04]
    # the reference's standard error (median over curves) 8 % at strain 0.02: left out
    noise = np.tile([0.5, 0.5, 0.08, 0.01, 0.02], (3, 1))
    s = pointwise_score(local, strain, noise)
    assert s["pointwise_strains"] == [0.03, 0.04]
    assert s["pointwise_median"] == pytest.approx((0.04 + 0.2) / 2)
    assert s["pointwise_max"] == pytest.approx(0.3)
    assert 0 < s["pointwise_standard_error"] < 0.2
    # noise above 5 % everywhere: all strains >= 2 % again, and it says so
    s = pointwise_score(local, strain, noise + 0.1)
    assert s["pointwise_strains"] == [0.02, 0.03, 0.04]
    assert "every strain" in s["pointwise_basis"]


def test_the_fit_records_and_chooses_by_the_pointwise_score():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = fit(synthetic_cube("toll"))
    cv = law.cross_validation
    for name, sc in cv["all_models"].items():
        loc = sc["local"]
        # independent: the median and the largest of the per-strain medians of the
        # summary (no replicates: every strain >= 2 %, here every strain > 0)
        assert sc["pointwise_median"] == pytest.approx(np.median(loc["median"]), rel=1e-12)
        assert sc["pointwise_worst"] == pytest.approx(max(loc["median"]), rel=1e-12)
        assert sc["pointwise_max"] == pytest.approx(max(loc["max"]), rel=1e-12)
    best = min(cv["all_models"], key=lambda m: cv["all_models"][m]["pointwise_worst"])
    assert law.model == "toll"                 # the generating law: within 1 SE of the best
    assert (cv["pointwise_worst"] <= cv["all_models"][best]["pointwise_worst"]
            + cv["all_models"][best]["pointwise_worst_standard_error"])
    assert cv["pointwise_worst"] < 0.016       # 1 % log-normal noise on the data (1.28 %)


def test_a_law_far_off_at_some_strains_loses_to_one_right_at_every_strain():
    """The score is the worst strain's: a law with the lower median over strains but
    90 % off at one strain is not chosen over one that is 16 % off at its worst, even
    with fewer regressions (the dense die cube's power law against its spline)."""
    from multiscale_tow.law.fit import choose

    def score(worst, median):
        return {"monotone": True, "pointwise_worst": worst, "pointwise_median": median,
                "pointwise_worst_standard_error": 0.02, "pointwise_max": worst}
    scores = {"power": score(0.96, 0.137), "spline": score(0.165, 0.147)}
    assert choose(scores, ["power", "spline"], 19) == "spline"
    # within one standard error of each other the fewer regressions win again
    scores["power"] = score(0.18, 0.137)
    assert choose(scores, ["power", "spline"], 19) == "power"
    # and between laws of as many regressions whose worst strains are within one
    # standard error, the median over strains decides (not a 0.02-point difference
    # at the worst strain: the main job's compaction law from its biaxial cells)
    two = {"spline": score(0.2668, 0.0697), "monotone_spline": score(0.2670, 0.0483)}
    assert choose(two, ["spline", "monotone_spline"], 14) == "monotone_spline"


def small_cube(noise=0.01):
    """2 x 2 x 2 design points: only fiber_modulus acts (aspect_ratio by 2 %)."""
    rng = np.random.default_rng(3)
    ar, ef, ct = [2.0, 8.0], [230e9, 600e9], [1e-6, 3e-6]
    a, e, c, s = np.meshgrid(ar, ef, ct, STRAIN, indexing="ij")
    p = 5e8 * (e / 3e11) * (a / 4) ** 0.015 * s ** 1.5
    p = p * np.exp(noise * rng.standard_normal(p.shape))
    dims = ("aspect_ratio", "fiber_modulus", "coating_thickness", "strain")
    ones = np.ones_like(p)
    return xr.Dataset(
        {"force": (dims, p * 1e-3), "width": (dims, 1e-3 * ones),
         "volume_fraction": (dims, 0.5 / (1 - s)), "converged": (dims, ones.astype(np.int8)),
         "status": (dims[:3], np.ones(a.shape[:3], np.int8))},
        coords={"aspect_ratio": ar, "fiber_modulus": ef, "coating_thickness": ct,
                "strain": STRAIN})


def test_a_small_design_keeps_the_intercept_and_the_factor_that_acts():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = fit(small_cube(), model="power")
    sp = law.support
    # 8 points, 2 held out: 6 fitted < 2 x 4 coefficients -> at most max(6 // 2, 2) - 1
    # = 2 factors, the acting one among them
    assert sp["fitted_design_points"] == 6 and sp["coefficients_all_factors"] == 4
    assert sp["saturated"] and sp["coefficients"] == 1 + len(law.regressors.names) <= 3
    assert "fiber_modulus" in law.regressors.names
    assert len(sp["factors_dropped"]) == 3 - len(law.regressors.names) >= 1
    assert sp["design_points"]["design_points_for_all_factors"] == 8
    # the exponent of fiber_modulus is still recovered (1 by construction)
    j = 1 + law.regressors.names.index("fiber_modulus")
    assert law.coefficients[0, j] / law.regressors.scale[j - 1] == pytest.approx(1.0, abs=0.03)


def test_the_support_line_states_the_rule_the_fit_applied():
    """``describe``'s and ``fit``'s support line: the points a coefficient the rule asks
    for (the fit's own constant), and the factor it dropped."""
    from multiscale_tow.describe import support_text
    from multiscale_tow.law.fit import POINTS_PER_COEFFICIENT
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = fit(small_cube(), model="power")
    text = support_text(law)
    assert "6 fitted design points" in text
    assert f"fewer than {POINTS_PER_COEFFICIENT} points per coefficient" in text
    assert POINTS_PER_COEFFICIENT == 2
    for name in law.support["factors_dropped"]:
        assert name in text


def test_a_small_design_is_cross_validated_with_as_many_factors_as_its_law_keeps():
    """Two factors act (the pressure doubles from aspect 2 to 8 and scales with the
    fibre modulus), the coating does not: the law of the 6 fitted points keeps both,
    and so must each leave-one-point-out fold of 5, or the score would be that of a
    one-factor law (each fold missing one of the two factors by up to a factor 2)."""
    cube = small_cube(noise=0.005)
    a = cube.aspect_ratio
    cube["force"] = cube.force * (a / 4) ** (0.5 - 0.015)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = fit(cube, model="power")
    assert set(law.regressors.names) == {"aspect_ratio", "fiber_modulus"}
    assert law.support["saturated"] and law.support["factors_dropped"] == ["coating_thickness"]
    # the data are the power law with 0.5 % noise: a fold with both factors predicts
    # its point to about that; folds of a single factor missed by 71 % (median)
    assert law.cross_validation["pointwise_median"] < 0.02
    assert law.cross_validation["pointwise_max"] < 0.05


def test_a_design_with_three_points_per_coefficient_keeps_every_factor():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = fit(synthetic_cube("power"), model="power")
    # 12 points, 2 held out: 10 fitted >= 2 x 3 coefficients
    assert not law.support["saturated"] and law.support["factors_dropped"] == []
    assert set(law.regressors.names) == {"aspect_ratio", "fiber_modulus"}


def test_the_replicates_needed_follow_from_the_measured_scatter():
    base = synthetic_cube("toll", noise=0.0)
    reps = []
    for f in (0.8, 1.0, 1.2):          # std/mean = 0.2 at every point and strain
        c = base.copy(deep=True)
        c["force"] = c.force * f
        reps.append(c)
    cube = xr.concat(reps, dim="replicate").assign_coords(replicate=[0, 1, 2])
    for v in ("status", "first_unstable_strain", "width", "volume_fraction"):
        cube[v] = base[v]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = fit(cube, model="toll")
    rep = law.support["replicates"]
    # SE = s / sqrt(n) <= 5 %: n >= (0.2 / 0.05)^2 = 16
    assert rep["median_relative_std"] == pytest.approx(0.2, rel=1e-9)
    assert rep["replicates_needed"] == 16 and rep["replicates"] == 3


def test_the_design_points_needed_scale_the_excess_of_the_cv_over_the_misfit():
    """An exponential law on power-law data: a misfit r on the fitted points that more
    points do not remove, and a CV error above it."""
    cube = synthetic_cube("power", noise=0.02)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = fit(cube, model="exponential")
    pts = law.support["design_points"]
    # the misfit, computed here: the law against each fitted point's curve
    held = {(p["aspect_ratio"], p["fiber_modulus"]) for p in law.held_out}
    errs = []
    for a in cube.aspect_ratio.values:
        for e in cube.fiber_modulus.values:
            if (a, e) in held:
                continue
            truth = cube.force.sel(aspect_ratio=a, fiber_modulus=e).values / 1e-3
            pred = law.stress(STRAIN, aspect_ratio=a, fiber_modulus=e)
            errs.append(np.abs(pred - truth)[1:] / truth[1:])
    r = float(np.median(np.median(errs, axis=0)))
    assert pts["fitted_misfit"] == pytest.approx(r, rel=1e-9)
    assert pts["cv_pointwise_median"] <= 0.05            # reached: the points it has
    assert pts["design_points_needed"] == 10
    # the scaling, by hand: 4 + 9 (0.08² - 0.03²) / (0.05² - 0.03²) = 34.94
    from multiscale_tow.law.fit import design_points_needed
    assert design_points_needed(0.08, 0.03, 13, 4) == 35
    assert design_points_needed(0.08, 0.06, 13, 4) is None     # misfit above 5 %
