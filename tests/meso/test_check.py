"""The continuum check on the shipped reference cube: a law fitted on the sweep
predicts the plate force at its held-out points; a deliberately wrong law fails."""
import copy
import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from multiscale_tow.cli import main
from multiscale_tow.law.fit import fit
from multiscale_tow.meso.check import check
from multiscale_tow.meso.design_points import CheckError
from tests.law.test_law import held_out_count, usable_points

CUBE = Path(__file__).parents[2] / "data" / "reference_cube.nc"


@pytest.fixture(scope="module")
def cube():
    with xr.open_dataset(CUBE) as c:
        return c.load()


@pytest.fixture(scope="module")
def law(cube):
    return fit(cube, target="core")


@pytest.fixture(scope="module")
def result(law, cube):
    return check(law, cube, "held-out")


def _errors(F_meso, F_micro):
    """The error definitions, computed here from the curves."""
    d = np.abs(F_meso - F_micro)
    return d.max(axis=1) / F_micro.max(axis=1), np.sqrt((d ** 2).sum(1) / (F_micro ** 2).sum(1))


def test_held_out_points_are_predicted(law, cube, result):
    # the count from the cube itself: about 20 % of its usable points
    n_held = held_out_count(usable_points(cube))
    assert result.sizes["point"] == len(law.held_out) == n_held > 0
    assert bool(result.held_out.all())
    # the micro curves are the cube's, point by point
    for k in range(result.sizes["point"]):
        sel = {n: float(result[n].values[k]) for n in law.regressors.names}
        np.testing.assert_array_equal(result.force_micro.values[k], cube.force.sel(sel).values)
    mx, l2 = _errors(result.force_meso.values, result.force_micro.values)
    np.testing.assert_allclose(result.max_relative_force_error.values, mx, rtol=1e-12)
    np.testing.assert_allclose(result.relative_l2_force_error.values, l2, rtol=1e-12)
    assert result.attrs["max_relative_force_error"] == pytest.approx(mx.max(), rel=1e-12)
    # the goal of the check: ≤ 10 % max force error on points the law never saw
    # (measured: 7.4 %, the largest at aspect ratio 8)
    assert result.attrs["max_relative_force_error"] < 0.10
    assert (result.converged_meso == 1).all()
    assert np.all(result.width_error.values < 0.02)


def test_wrong_law_fails_the_check(law, cube):
    stiff = copy.deepcopy(law)
    # the first regression column is the intercept of log θ: log 2 on the modulus
    # parameter doubles the stress of the (toll) law everywhere
    assert law.model in ("toll", "power", "exponential")
    stiff.coefficients = np.array(law.coefficients, float)
    stiff.coefficients[0, 0] += np.log(2.0)
    e = np.linspace(0.01, 0.05, 5)
    at = law.held_out[0]
    np.testing.assert_allclose(stiff.stress(e, **at), 2 * law.stress(e, **at), rtol=1e-12)
    res = check(stiff, cube, 2)
    assert res.sizes["point"] == 2
    assert res.attrs["max_relative_force_error"] > 0.5


def test_check_refuses_a_tow_level_law(cube):
    with pytest.raises(CheckError, match="target 'core'"):
        check(fit(cube, model="toll"), cube)


def test_check_cli(tmp_path, law, result, capsys):
    law_path = tmp_path / "law.json"
    law.to_json(law_path)
    out = tmp_path / "check.nc"
    assert main(["check", str(law_path), str(CUBE), "-o", str(out), "--plots",
                 str(tmp_path), "-q"]) == 0
    captured = capsys.readouterr()
    text = captured.out
    assert "max relative force error" in text
    assert "--identify fits a factor" in captured.err and "run does not use it" in captured.err
    with xr.open_dataset(out) as ds:
        assert ds.attrs["max_relative_force_error"] == pytest.approx(
            result.attrs["max_relative_force_error"], rel=1e-12)
        assert ds.max_relative_force_error.attrs["units"] == "1"
    assert (tmp_path / "check.png").stat().st_size > 10_000
    assert main(["check", str(law_path), str(CUBE), "--points", "none", "-q",
                 "-o", str(tmp_path / "x.nc")]) == 2
    d = json.loads(law_path.read_text())
    d["target"] = "pressure"
    law_path.write_text(json.dumps(d))
    assert main(["check", str(law_path), str(CUBE), "-q", "-o", str(tmp_path / "y.nc")]) == 2
    assert "target 'core'" in capsys.readouterr().err


def test_a_failed_meso_solve_is_reported_not_averaged(law, cube, result, monkeypatch,
                                                      tmp_path):
    """A meso solve that stops part-way has no error (not the 0 % of the increments it
    did not reach); the table, the summary, the plot and describe say "failed" and
    never "nan"."""
    from multiscale_tow.describe import describe_check
    from multiscale_tow.meso import check as check_module
    from multiscale_tow.meso import design_points
    from multiscale_tow.plots import check_figures
    real, calls = design_points.compress, []

    def compress(*args, **kwargs):
        ds = real(*args, **kwargs)
        calls.append(ds)
        if len(calls) == 2:                 # the second point stops at increment 3
            ds = ds.copy(deep=True)
            ds["converged"][3:] = 0
            ds["force"][3:] = np.nan
            ds.attrs["message"] = "increment 3 (strain 0.015) did not converge"
        return ds

    monkeypatch.setattr(design_points, "compress", compress)
    res = check(law, cube, "held-out")
    assert res.sizes["point"] >= 2 and res.attrs["meso_failed"] == 1
    for name in ("max_relative_force_error", "relative_l2_force_error", "width_error"):
        assert np.isnan(res[name].values[1])
        np.testing.assert_allclose(np.delete(res[name].values, 1),
                                   np.delete(result[name].values, 1), rtol=1e-12)
    assert np.isnan(res.attrs["max_relative_force_error"])
    assert res.attrs["mean_relative_l2_force_error"] == pytest.approx(
        np.delete(result.relative_l2_force_error.values, 1).mean(), rel=1e-12)
    text = check_module.summary_table(res) + "\n" + describe_check(res)
    assert "nan" not in text.lower() and "failed" in text.splitlines()[2]
    assert check_module.error_text(res) == (
        f"max relative force error not measured: 1 of {res.sizes['point']} meso solves "
        "failed (increment 3 (strain 0.015) did not converge)")
    assert check_module.error_text(result).startswith(
        f"max relative force error {100 * result.attrs['max_relative_force_error']:.2f} %")
    assert check_figures(res, tmp_path)[0].stat().st_size > 10_000


@pytest.mark.slow
def test_identification_uses_the_fitting_points_and_scales_exactly(cube, monkeypatch):
    """The meso-identified material: the meso force is homogeneous of degree one in the
    material's pressure (displacement-controlled plate, secant material), so a law
    twice as stiff is identified with exactly half the factor, and checks the same;
    the identification never runs the meso model at a held-out point."""
    from multiscale_tow.meso import identify as identify_module
    small = cube.isel(aspect_ratio=[0, 1], coating_modulus=[0])
    points = 2 * 3 * 2 * 1
    law = fit(small, target="core", model="toll")
    stiff = copy.deepcopy(law)
    stiff.coefficients = np.array(law.coefficients, float)
    stiff.coefficients[0, 0] += np.log(2.0)          # toll: the modulus parameter
    e, at = np.linspace(0.01, 0.05, 5), law.held_out[0]
    np.testing.assert_allclose(stiff.stress(e, **at), 2 * law.stress(e, **at), rtol=1e-12)
    real, seen = identify_module.apply_factors, []

    def apply_factors(base, factors):          # the scene of each meso solve
        seen.append(tuple(sorted(factors.items())))
        return real(base, factors)

    monkeypatch.setattr(identify_module, "apply_factors", apply_factors)
    ident = identify_module.identify(law, small, passes=1)
    held = {tuple(sorted((k, float(v)) for k, v in p.items())) for p in law.held_out}
    assert held and not held & set(seen)
    assert len(set(seen)) == ident["points"] == points - len(held)
    twice = identify_module.identify(stiff, small, passes=1)
    np.testing.assert_allclose(twice["factor"], ident["factor"] / 2, rtol=1e-6)
    assert twice["fit_error"] == pytest.approx(ident["fit_error"], rel=1e-5)
    # the factor moves the meso force towards the micro force at the fitting points
    assert ident["fit_error"] < 0.10



@pytest.mark.slow
def test_identification_says_when_a_fitting_point_fails_in_a_pass(cube, monkeypatch):
    """A fitting point whose meso solve does not converge in a pass before the last is
    left out of that pass's update, with a warning, and counted; the check's
    attributes and its words carry the count (never silent)."""
    from multiscale_tow.meso import check as check_module
    from multiscale_tow.meso import identify as identify_module
    small = cube.isel(aspect_ratio=[0, 1], coating_modulus=[0])
    law = fit(small, target="core", model="toll")
    real, calls = identify_module.meso_at, [0]

    def meso_at(*a, **k):
        ds, extra = real(*a, **k)
        calls[0] += 1
        if calls[0] == 1:                       # the first fitting point, first pass
            ds = ds.copy()
            ds["converged"] = ds.converged * 0
        return ds, extra

    monkeypatch.setattr(identify_module, "meso_at", meso_at)
    monkeypatch.setattr(check_module, "meso_at", meso_at)
    with pytest.warns(RuntimeWarning, match="pass 1 of 2.*did not converge"):
        ident = identify_module.identify(law, small, passes=1)
    assert ident["meso_failures"] == 1
    assert np.isfinite(ident["fit_error"])      # the last pass had every point
    calls[0] = 0
    with pytest.warns(RuntimeWarning, match="did not converge"):
        res = check(law, small, 1, identify_material=True)
    assert res.attrs["identification_meso_failures"] == 1
    assert "1 fitting-point meso solve(s) did not converge" in \
        check_module.identification_text(res)

@pytest.mark.slow
def test_identification_follows_a_confinement_that_depends_on_the_tow_shape(cube):
    """Free tows of another shape are confined otherwise, and the core law does not
    know the shape: micro forces multiplied by (α/α_ref)^0.5 (α the aspect ratio) are
    identified with an aspect exponent 0.5 above the unscaled cube's and the same
    factor at α_ref, the held-out point gets the factor of its own α, and a fitting
    point's error stays as small. The scaling is exact, so is the identification
    (measured: 4e-12 on the exponent, 7e-12 on the factor, 2e-4 check error)."""
    from multiscale_tow.meso import identify as identify_module
    small = cube.isel(aspect_ratio=[0, 2], coating_modulus=[0])
    assert small.aspect_ratio.values.tolist() == [2.0, 8.0]
    law = fit(small, target="core", model="toll")
    plain = identify_module.identify(law, small, passes=1)
    # the reference aspect ratio: the geometric mean of the fitting points' 2 and 8
    assert plain["aspect_reference"] == pytest.approx(4.0, rel=1e-12)
    alpha = small.aspect_ratio / 4.0
    scaled = small.copy()
    scaled["force"] = small.force * alpha ** 0.5
    shaped = identify_module.identify(law, scaled, passes=1)
    assert plain["aspect_range"] == pytest.approx((2.0, 8.0), rel=1e-12)
    np.testing.assert_allclose(shaped["aspect_exponent"], plain["aspect_exponent"] + 0.5,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(shaped["factor"], plain["factor"], rtol=1e-9)
    assert shaped["fit_error"] == pytest.approx(plain["fit_error"], rel=1e-6)
    # the checked point's material factor: the check's identification (more passes than
    # the one above), its factor times (α / 4)^exponent at the point's own α, by hand
    res = check(law, scaled, 1, identify_material=True)
    at = float(res.aspect_ratio[0])
    base = identify_module.Scene.from_toml_text(scaled.attrs["base_scene"])
    own = identify_module.tow_aspect(identify_module.apply_factors(base, {"aspect_ratio": at}))
    assert own == pytest.approx(at, rel=1e-9)
    expected = (res.material_factor.values[1:]
                * (at / 4.0) ** res.material_factor_aspect_exponent.values[1:])
    np.testing.assert_allclose(res.point_material_factor.values[0, 1:], expected, rtol=1e-9)
    assert res.attrs["max_relative_force_error"] < 1e-3


def test_the_identified_factor_is_held_at_the_fitting_points_shapes():
    """A tow flatter (or rounder) than every fitting point gets the factor of the
    nearest fitting shape, not an extrapolation; inside, log r is linear in log α."""
    from multiscale_tow.meso.identify import identified_factor
    ident = {"factor": np.array([1.0, 2.0]), "aspect_exponent": np.array([0.5, -1.0]),
             "aspect_reference": 4.0, "aspect_range": (2.0, 8.0)}
    np.testing.assert_allclose(identified_factor(ident, 4.0), [1.0, 2.0], rtol=1e-15)
    np.testing.assert_allclose(identified_factor(ident, 8.0), [2 ** 0.5, 1.0], rtol=1e-14)
    np.testing.assert_allclose(identified_factor(ident, 20.0), identified_factor(ident, 8.0))
    np.testing.assert_allclose(identified_factor(ident, 1.0), [2 ** -0.5, 4.0], rtol=1e-14)


def test_the_aspect_ratio_of_a_tow_given_filament_by_filament(tmp_path):
    """tow.filaments (a CSV of centres): the aspect ratio is the filaments' extent,
    each a fibre diameter wide, for a full tow and for a quarter."""
    from multiscale_tow.meso.identify import Scene, tow_aspect
    d = 10e-6
    full = [(i * d, j * d) for i in range(6) for j in range(2)]          # 6 d x 2 d
    (tmp_path / "full.csv").write_text("x,y\n" + "\n".join(f"{x},{y}" for x, y in full))
    quarter = [(i * d, j * d) for i in range(4) for j in range(2)]       # half: 3.5 d x 1.5 d
    (tmp_path / "quarter.csv").write_text("\n".join(f"{x},{y}" for x, y in quarter))
    base = Scene.paper()
    scene = base.replace({"tow.filaments": str(tmp_path / "full.csv"),
                          "tow.symmetry": "full"})
    assert tow_aspect(scene) == pytest.approx(6 / 2, rel=1e-12)
    scene = base.replace({"tow.filaments": str(tmp_path / "quarter.csv")})
    assert tow_aspect(scene) == pytest.approx(3.5 / 1.5, rel=1e-12)
    assert tow_aspect(base) == pytest.approx(base.tow.semi_axes[0] / base.tow.semi_axes[1])
