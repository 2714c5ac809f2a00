"""Nothing of the held-out design points enters a law: its file names which points are
held out, and no number in it moves when their data do."""
import json
import warnings

import numpy as np
import pytest
import xarray as xr

from multiscale_tow.law import fit

from test_law import STRAIN, synthetic_cube

PHYSICS = ("force", "stress_yy", "width", "volume_fraction", "coating_rupture_strain")


def replicated_cube(replicates=4, noise=0.05):
    """The synthetic toll cube (3 x 4 design points) with packing replicates that
    scatter by ``noise`` about it, and a coating rupture strain per curve."""
    base = synthetic_cube("toll", noise=0.0)
    rng = np.random.default_rng(7)
    reps = []
    for _ in range(replicates):
        c = base.copy(deep=True)
        c["force"] = c.force * np.exp(noise * rng.standard_normal(c.force.shape))
        c["stress_yy"] = -c.force / 1e-3
        c["coating_rupture_strain"] = (c.status.dims, 0.1 + 0.1 * rng.random(c.status.shape))
        reps.append(c)
    cube = xr.concat(reps, dim="replicate").assign_coords(replicate=np.arange(replicates))
    for v in ("status", "first_unstable_strain"):
        cube[v] = base[v]
    return cube


def disturb_held_out(cube, law):
    """The held-out points' physics changed: forces, stresses, volume fractions and
    rupture strains times 1.7 (times 1 + 0.2 r for replicate r, so their scatter moves
    too) and widths times a factor from 1 to 1.7 along the strain (a constant factor
    would cancel in p = F / W0 and in W / W0)."""
    out = cube.copy(deep=True)
    rep = 1.7 * (1 + 0.2 * xr.DataArray(np.arange(cube.sizes["replicate"]), dims="replicate"))
    along = xr.DataArray(1 + 0.7 * STRAIN / STRAIN.max(), dims="strain",
                         coords={"strain": STRAIN})
    for point in law.held_out:
        sel = dict(aspect_ratio=point["aspect_ratio"], fiber_modulus=point["fiber_modulus"])
        for v in PHYSICS:
            factor = along if v == "width" else rep
            out[v].loc[sel] = (cube[v].loc[sel] * factor).transpose(*cube[v].loc[sel].dims)
    return out


def law_text(cube, tmp_path, name, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = fit(cube, **kw)
    law.provenance["fitted"] = "fixed"          # the one thing that differs: the time
    path = tmp_path / name
    law.to_json(path)
    return law, path.read_bytes()


@pytest.mark.parametrize("model", [None, "toll"])
def test_the_law_file_does_not_move_when_the_held_out_points_do(tmp_path, model):
    cube = replicated_cube()
    law, text = law_text(cube, tmp_path, "a.json", model=model)
    assert len(law.held_out) == 2                       # 20 % of 12 design points
    moved = disturb_held_out(cube, law)
    # the disturbance is real: the held-out points' pressures and scatter changed
    assert not np.allclose(moved.force.values, cube.force.values)
    again, text_moved = law_text(moved, tmp_path, "b.json", model=model)
    assert again.held_out == law.held_out
    assert text_moved == text


def test_a_disturbed_fitted_point_moves_the_law(tmp_path):
    """The same disturbance of a fitted point changes the file: the test above can fail."""
    cube = replicated_cube()
    law, text = law_text(cube, tmp_path, "a.json", model="toll")
    held = {(p["aspect_ratio"], p["fiber_modulus"]) for p in law.held_out}
    fitted = next({"aspect_ratio": a, "fiber_modulus": e} for a in cube.aspect_ratio.values
                  for e in cube.fiber_modulus.values if (a, e) not in held)
    law.held_out = [fitted]
    _, text_moved = law_text(disturb_held_out(cube, law), tmp_path, "b.json", model="toll")
    d, m = json.loads(text), json.loads(text_moved)
    assert d["scatter"] != m["scatter"]
    assert d["parameters"] != m["parameters"]
    assert d["rupture"] != m["rupture"]


def test_the_scatter_is_that_of_the_fitted_points_only():
    """An independent count: std/mean over the replicates of each fitted design point,
    the largest per strain."""
    cube = replicated_cube()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = fit(cube, model="toll")
    held = {(p["aspect_ratio"], p["fiber_modulus"]) for p in law.held_out}
    p = (cube.force / cube.width.isel(strain=0)).transpose(
        "aspect_ratio", "fiber_modulus", "replicate", "strain").values
    rel = []
    for i, a in enumerate(cube.aspect_ratio.values):
        for j, e in enumerate(cube.fiber_modulus.values):
            if (a, e) not in held:
                with np.errstate(all="ignore"):
                    rel.append(p[i, j].std(axis=0, ddof=1) / p[i, j].mean(axis=0))
    expected = np.max(rel, axis=0)
    assert law.scatter["design_points"] == 10
    np.testing.assert_allclose(law.scatter["relative_std"][1:], expected[1:], rtol=1e-12)
    assert law.scatter["relative_std"][0] is None


# -- held out by a factor's value (fit --hold-out FACTOR=VALUE) ----------------------
def test_a_level_held_out_by_value_is_never_fitted_and_is_all_that_is_held_out():
    """``hold_out={"aspect_ratio": [4]}``: exactly the 4 points of the middle aspect
    level are held out, and the law is the one fitted on the other 8 points alone
    (the same law as a fit of the cube without that level)."""
    cube = replicated_cube()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        law = fit(cube, model="toll", hold_out={"aspect_ratio": [4.0]})
    held = sorted((p["aspect_ratio"], p["fiber_modulus"]) for p in law.held_out)
    assert held == [(4.0, e) for e in (230e9, 300e9, 400e9, 600e9)]
    assert law.excluded["held_out_design_points"] == 4
    assert law.excluded["held_out"] == 4 * cube.sizes["replicate"]
    # the held-out level's data move nothing in the law
    moved = cube.copy(deep=True)
    moved["force"] = moved.force.where(moved.aspect_ratio != 4.0, moved.force * 1.7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        again = fit(moved, model="toll", hold_out={"aspect_ratio": [4.0]})
    np.testing.assert_array_equal(np.asarray(again.coefficients),
                                  np.asarray(law.coefficients))
    # and two factors must both match: aspect 4 or 8 with the 230 GPa fibre
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        both = fit(cube, model="toll", hold_out={"aspect_ratio": [4.0, 8.0],
                                                 "fiber_modulus": [230e9]})
    assert sorted((p["aspect_ratio"], p["fiber_modulus"]) for p in both.held_out) == [
        (4.0, 230e9), (8.0, 230e9)]


@pytest.mark.parametrize("values, words", [
    ({"coating_thickness": [1e-6]}, ["not a factor", "aspect_ratio"]),
    ({"aspect_ratio": [5.0]}, ["aspect_ratio=5", "2, 4, 8"]),
    ({"aspect_ratio": [2.0, 4.0, 8.0]}, ["every design point"]),
])
def test_a_hold_out_by_value_that_cannot_be_met_is_refused(values, words):
    from multiscale_tow.law.law import LawError
    with pytest.raises(LawError) as err:
        fit(replicated_cube(), model="toll", hold_out=values)
    for w in words:
        assert w in str(err.value)


def test_the_hold_out_option_goes_through_the_command_line(tmp_path, capsys):
    from multiscale_tow.cli import main
    cube = tmp_path / "cube.nc"
    replicated_cube().to_netcdf(cube)
    out = tmp_path / "law.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        assert main(["fit", str(cube), "--model", "toll", "--hold-out", "aspect_ratio=8",
                     "-o", str(out)]) == 0
    law = json.loads(out.read_text())
    assert sorted(p["aspect_ratio"] for p in law["held_out"]) == [8.0] * 4
    for argv, word in ((["--hold-out", "aspect_ratio"], "FACTOR=VALUE"),
                       (["--hold-out", "aspect_ratio=x"], "FACTOR=VALUE"),
                       (["--hold-out", "aspect_ratio=3"], "no usable design point"),
                       (["--hold-out", "aspect_ratio=8", "--uniaxial-cells", str(cube)],
                        "fitted on no tow")):
        bad = tmp_path / "bad.json"
        rc = main(["fit", str(cube), "--model", "toll", *argv, "-o", str(bad)])
        err = capsys.readouterr().err
        assert rc == 2 and word in err and "Traceback" not in err, err
        assert not bad.exists()
