"""The transverse material identified from periodic-cell tests: the cell_shear target,
TransverseMaterial.from_cells and the check of the material's form on the cells."""
import json
import warnings

import numpy as np
import pytest
import xarray as xr

from multiscale_tow.law import Law, LawError, fit
from multiscale_tow.law.cell_material import check_cells, tangent_eigenvalues
from multiscale_tow.law.data import prepare
from multiscale_tow.law.export import ExportError
from multiscale_tow.law.export.vumat import read_constants, write_vumat
from multiscale_tow.law.law import Regressors
from multiscale_tow.law.transverse import TransverseMaterial, props

MODULI = np.array([200e9, 225e9, 250e9, 275e9, 300e9])


def known_material(fiber_modulus=250e9):
    """A smooth transversely isotropic tow whose stiffness scales with the fibre
    modulus: pc = A (q + 3 q²) q, μ = B (q + 2 q²) with q = 1 − Jt."""
    t = np.linspace(1.0, 0.5, 11)
    q = 1.0 - t
    a, b = 4e6 * fiber_modulus / 250e9, 1e6 * fiber_modulus / 250e9
    return TransverseMaterial(fiber_modulus * 0.5, 1e5, 0.5, t, a * (q + 3 * q * q) * q,
                              -a * (2 * q + 9 * q * q), b * (q + 2 * q * q),
                              -b * (1 + 4 * q))


def stretch(path, e):
    """The cell's (λx, λy), written out here (independent of micro.cell)."""
    return {"uniaxial": (1.0, 1.0 - e), "biaxial": (1.0 - e, 1.0 - e),
            "shear": (1.0 / (1.0 - e), 1.0 - e)}[path]


def stiffened_material(fiber_modulus=250e9):
    """A tow that carries shear at constant area and stiffens with the distortion:
    μ = B (0.3 + q + 2 q²) (μ(1) = 0.3 B), ν = 5 B, pc as ``known_material``."""
    from dataclasses import replace
    m = known_material(fiber_modulus)
    q = 1.0 - m.knots
    b = 1e6 * fiber_modulus / 250e9
    return replace(m, shear=b * (0.3 + q + 2 * q * q), shear_slope=-b * (1 + 4 * q),
                   shear_stiffening=5 * b)


def cell_cube(path, strain_max=0.25, increments=10, lateral="periodic", replicates=2,
              make=known_material):
    """A cube of cells made of ``make(fibre modulus)`` (``known_material``) over the
    fibre modulus: the stresses are transverse.py's Cauchy stress at
    F = diag(1, λx, λy)."""
    strain = np.linspace(0.0, strain_max, increments + 1)
    sxx = np.empty((MODULI.size, replicates, strain.size))
    syy = np.empty_like(sxx)
    for i, ef in enumerate(MODULI):
        m = make(ef)
        for k, e in enumerate(strain):
            lx, ly = stretch(path, e)
            s = m.cauchy(np.diag([1.0, lx, ly]))
            sxx[i, :, k], syy[i, :, k] = s[1, 1], s[2, 2]
    width = 1e-4 * np.array([stretch(path, e)[0] for e in strain])
    dims = ("fiber_modulus", "replicate", "strain")
    shape = sxx.shape
    cube = xr.Dataset(
        {"stress_xx": (dims, sxx), "stress_yy": (dims, syy),
         "core_stress_xx": (dims, sxx), "core_stress_yy": (dims, syy),
         "width": (dims, np.broadcast_to(width, shape).copy()),
         "force": (dims, -syy * width),
         "volume_fraction": (dims, np.full(shape, 0.5)),
         "converged": (dims, np.ones(shape, bool)),
         "status": (dims[:2], np.ones(shape[:2], int))},
        coords={"fiber_modulus": MODULI, "replicate": np.arange(replicates),
                "strain": strain})
    cube.attrs["base_scene"] = f'[loading]\nlateral = "{lateral}"\npath = "{path}"\n'
    cube.attrs["source"] = f"synthetic {path} cell cube"
    return cube


def test_the_cell_shear_target_is_the_materials_shear_modulus_at_jt_one_minus_strain():
    data = prepare(cell_cube("uniaxial"), target="cell_shear")
    m = known_material(data.factors[0, 0])
    e = data.strain
    np.testing.assert_allclose(data.p[0, 1:], m.shear_at(1.0 - e[1:]), rtol=1e-10)
    assert data.p[0, 0] == 0.0 and data.lateral_p is None


def test_the_core_target_of_a_biaxial_cell_is_the_compaction_pressure():
    data = prepare(cell_cube("biaxial", 0.15), target="core")
    m = known_material(data.factors[0, 0])
    np.testing.assert_allclose(data.p[0], m.pressure_at((1.0 - data.strain) ** 2),
                               rtol=1e-10)


@pytest.mark.parametrize("path, lateral", [("biaxial", "periodic"), ("shear", "periodic"),
                                           ("uniaxial", "die")])
def test_cell_shear_refuses_a_cube_that_is_not_a_periodic_uniaxial_cell(path, lateral):
    with pytest.raises(LawError, match="needs a cube of periodic cells on the uniaxial"):
        prepare(cell_cube(path, lateral=lateral), target="cell_shear")
    cube = cell_cube("uniaxial")
    del cube.attrs["base_scene"]
    with pytest.raises(LawError, match="loading.lateral = .free."):
        prepare(cube, target="cell_shear")


def power_law(target, k, n, emax):
    """p = k ε^n, a law made by hand (exact tangents)."""
    return Law(model="power", target=target, regressors=Regressors((), (), (), ()),
               coefficients=np.log([[k, n]]).T, covariance=np.zeros((2, 2)),
               validity={"strain": {"min": 0.0, "max": emax}},
               vf0={"coefficients": [np.log(0.5)]})


def test_from_cells_reads_pc_at_one_minus_root_jt_and_mu_at_one_minus_jt_with_exact_slopes():
    comp, shear = power_law("core", 3e7, 2.5, 0.2), power_law("cell_shear", 2e6, 1.5, 0.25)
    m = TransverseMaterial.from_cells(comp, shear, {}, axial_modulus=1e11, points=9)
    jt = m.knots
    # common validity: max(1 - 0.25, (1 - 0.2)^2) = 0.75
    assert jt[0] == 1.0 and jt[-1] == pytest.approx(0.75) and jt.size == 9
    eb, eu = 1 - np.sqrt(jt), 1 - jt
    np.testing.assert_allclose(m.pressure, 3e7 * eb ** 2.5, rtol=1e-12)
    np.testing.assert_allclose(m.pressure_slope, -3e7 * 2.5 * eb ** 1.5 / (2 * np.sqrt(jt)),
                               rtol=1e-12)
    np.testing.assert_allclose(m.shear, 2e6 * eu ** 1.5, rtol=1e-12)
    np.testing.assert_allclose(m.shear_slope, -2e6 * 1.5 * eu ** 0.5, rtol=1e-12, atol=1e-6)
    assert m.axial_modulus == 1e11 and m.vf0 == pytest.approx(0.5)
    assert any("GL" in n and "assumed" in n for n in m.notes)
    assert m.provenance["compaction"]["target"] == "core"
    assert m.provenance["shear"]["model"] == "power"


def fitted_laws():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        comp = fit(cell_cube("biaxial", 0.15), target="core")
        shear = fit(cell_cube("uniaxial", 0.25), target="cell_shear")
    return comp, shear


@pytest.fixture(scope="module")
def laws():
    return fitted_laws()


def test_from_cells_reproduces_the_cells_material_at_its_knots(laws):
    comp, shear = laws
    at = {"fiber_modulus": 250e9}
    m = TransverseMaterial.from_cells(comp, shear, at)
    known = known_material(250e9)
    jt = known.knots[known.knots >= m.knots[-1] - 1e-12]
    for got, want in ((m.pressure_at(jt), known.pressure_at(jt)),
                      (m.shear_at(jt), known.shear_at(jt))):
        np.testing.assert_allclose(got, want, atol=0.03 * np.abs(want).max())
    assert m.provenance["compaction"]["cube"] == "synthetic biaxial cell cube"
    assert m.provenance["shear"]["cv_pointwise_median"] is not None
    assert any("E1 = fibre modulus 2.5e+11" in n for n in m.notes)


def test_from_cells_refuses_laws_of_other_targets(laws):
    comp, shear = laws
    with pytest.raises(LawError, match="shear_law has target 'core'"):
        TransverseMaterial.from_cells(comp, comp, {"fiber_modulus": 250e9})
    with pytest.raises(LawError, match="compaction_law has target 'cell_shear'"):
        TransverseMaterial.from_cells(shear, shear, {"fiber_modulus": 250e9})


@pytest.mark.parametrize("path", ["uniaxial", "shear", "biaxial"])
def test_check_cells_finds_no_error_on_cells_made_of_the_material(path):
    cube = cell_cube(path, 0.15 if path == "biaxial" else 0.25)
    def material(at):
        return known_material(at["fiber_modulus"])
    ds = check_cells(material, cube)
    assert ds.attrs["path"] == path and ds.micro_stress_xx.dims == ("fiber_modulus", "strain")
    for key in ("mean_pressure", "deviator"):
        err = ds[f"relative_error_{key}"].values
        assert np.nanmax(np.abs(err), initial=0.0) < 1e-10
    assert all("units" in ds[v].attrs for v in ds.data_vars)
    # the uniaxial mean stress is −pc + μ'β, not fitted by either cell law
    if path == "uniaxial":
        assert np.isfinite(ds.relative_error_mean_pressure.values[:, 1:]).all()
    with pytest.raises(LawError, match="cube's cells are on the"):
        check_cells(material, cube, path="biaxial" if path != "biaxial" else "shear")


def test_the_material_of_the_cells_is_exported_as_it_is_and_its_tangent_checked(laws, tmp_path):
    comp, shear = laws
    at = {"fiber_modulus": 250e9}
    m = TransverseMaterial.from_cells(comp, shear, at, units="mm-s-tonne")
    deck = write_vumat(comp, tmp_path / "tow.inp", at, material=m)[0]
    assert read_constants(deck)["constants"] == pytest.approx(props(m)[0], rel=1e-15)
    with pytest.raises(ExportError, match="needs Pa"):
        write_vumat(comp, tmp_path / "si.inp", at, units="SI", material=m)
    ev = tangent_eigenvalues(known_material())
    assert ev.eigenvalue_min.attrs["units"] == "Pa"
    # strictly positive once compacted (at Jt = 1 a dry packing has no transverse
    # stiffness) on the uniaxial and biaxial paths
    assert bool(ev.positive_definite.sel(path=["uniaxial", "biaxial"]).isel(
        step=slice(1, None)).all())
    # not on the pure-shear path (Jt = 1): with mu(1) = 0 and mu'(1) != 0 the distortion
    # makes a pressure mu' beta that no shear stiffness resists
    assert not bool(ev.positive_definite.sel(path="shear").any())


def test_an_unbounded_tangent_at_zero_starts_the_table_with_the_chord():
    comp, shear = power_law("core", 3e7, 2.5, 0.2), power_law("cell_shear", 2e6, 0.5, 0.25)
    m = TransverseMaterial.from_cells(comp, shear, {}, axial_modulus=1e11, points=5)
    chord = (m.shear[1] - m.shear[0]) / (m.knots[1] - m.knots[0])
    assert m.shear_slope[0] == pytest.approx(chord, rel=1e-12)
    assert m.shear_slope[1] == pytest.approx(-2e6 * 0.5 / np.sqrt(1 - m.knots[1]), rel=1e-12)
    assert any(n.startswith("mu: the law's tangent at strain 0 is unbounded") for n in m.notes)


def test_the_cell_pure_shear_target_is_the_deviator_of_a_pure_shear_cell():
    cube = cell_cube("shear", make=stiffened_material)
    data = prepare(cube, target="cell_pure_shear")
    sxx = cube.core_stress_xx.stack(point=("fiber_modulus", "replicate")).transpose(
        "point", "strain").values
    syy = cube.core_stress_yy.stack(point=("fiber_modulus", "replicate")).transpose(
        "point", "strain").values
    np.testing.assert_array_equal(data.p, sxx - syy)
    # 2 (mu(1) + nu beta) sinh gamma, written out from the form
    e = cube.strain.values
    g = 2 * np.log(1 / (1 - e))
    b = 1e6 * MODULI[0] / 250e9
    np.testing.assert_allclose(data.p[0], 2 * (0.3 * b + 5 * b * (np.cosh(g) - 1)) * np.sinh(g),
                               rtol=1e-12, atol=1e-9 * b)
    for path, lateral in (("uniaxial", "periodic"), ("shear", "die")):
        with pytest.raises(LawError, match="'cell_pure_shear' needs a cube of periodic cells"):
            prepare(cell_cube(path, lateral=lateral), target="cell_pure_shear")


@pytest.fixture(scope="module")
def stiffened_laws():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return (fit(cell_cube("biaxial", 0.15, make=stiffened_material), target="core"),
                fit(cell_cube("uniaxial", 0.25, make=stiffened_material), target="cell_shear"),
                fit(cell_cube("shear", 0.25, make=stiffened_material),
                    target="cell_pure_shear"))


def test_the_shear_of_a_stiffened_material_is_identified_back_from_its_cells(stiffened_laws):
    """Laws fitted to the three cells of a known material with μ(1) > 0 and ν > 0
    give back μ(1), ν and μ(Jt), and the material predicts the pure-shear cells (mean
    pressure and deviator) that the two-law form (μ(1) = 0, ν = 0) misses."""
    comp, shear, pure = stiffened_laws
    at = {"fiber_modulus": 250e9}
    m = TransverseMaterial.from_cells(comp, shear, at, pure_shear_law=pure)
    known = stiffened_material(250e9)
    form = m.provenance["shear_form"]
    assert form["mu0"] == pytest.approx(known.shear[0], rel=0.01)
    assert m.shear_stiffening == pytest.approx(known.shear_stiffening, rel=0.01)
    jt = m.knots
    np.testing.assert_allclose(m.shear_at(jt), known.shear_at(jt), rtol=0.01)
    assert form["pure_shear_residual"] < 0.03 and form["uniaxial_residual"] < 0.02
    assert any("from the pure-shear cell" in n for n in m.notes)
    assert m.provenance["pure_shear"]["target"] == "cell_pure_shear"
    cube = cell_cube("shear", make=stiffened_material)
    new = check_cells(lambda a: TransverseMaterial.from_cells(comp, shear, a,
                                                              pure_shear_law=pure), cube)
    old = check_cells(lambda a: TransverseMaterial.from_cells(comp, shear, a), cube)
    err = lambda ds, k: float(np.nanmax(np.abs(ds[f"relative_error_{k}"].values)))  # noqa: E731
    assert err(new, "deviator") < 0.03 and err(new, "mean_pressure") < 0.1
    assert err(old, "deviator") > 0.5
    # its tangent is positive definite on the compaction paths (on pure shear it is
    # where ν β outgrows the pressure μ'(1) β that a distortion makes at Jt = 1)
    ev = tangent_eigenvalues(m)
    assert bool(ev.positive_definite.sel(path=["uniaxial", "biaxial"]).isel(
        step=slice(1, None)).all())


def test_a_pure_shear_law_of_another_target_is_refused(stiffened_laws):
    comp, shear, pure = stiffened_laws
    with pytest.raises(LawError, match="pure_shear_law has target 'cell_shear'"):
        TransverseMaterial.from_cells(comp, shear, {"fiber_modulus": 250e9},
                                      pure_shear_law=shear)


def test_the_study_identifies_and_checks_a_material_from_three_small_cell_sweeps(tmp_path,
                                                                                capsys):
    import runpy
    study = runpy.run_path(str(__import__("pathlib").Path(__file__).parents[2]
                               / "studies" / "cell_material.py"))
    study["main"](["--filaments", "40", "--replicates", "1", "--strain", "0.2",
                   "--increments", "8", "--biaxial-strain", "0.12", "--biaxial-increments",
                   "6", "--moduli", "200e9", "250e9", "300e9", "--fractions", "0.45", "0.55",
                   "--out", str(tmp_path)])
    text = capsys.readouterr().out
    assert "## pure-shear cell" in text and "## Tangent of the material" in text
    assert (tmp_path / "tow_cells.inp").exists() and (tmp_path / "check_shear.nc").exists()


def test_a_law_file_carries_the_material_of_three_cells_and_gives_it_back(stiffened_laws,
                                                                         tmp_path):
    """material_law: the biaxial cells' law carries the shear laws in its file
    (schema_version 2); TransverseMaterial.from_law of the file read back is the
    material from_cells builds of the three laws, array for array."""
    from multiscale_tow.law.cell_material import material_law
    comp, shear, pure = stiffened_laws
    law = material_law(comp, shear, pure)
    assert not comp.transverse_material            # the law given is not changed
    path = tmp_path / "material.json"
    law.to_json(path)
    d = json.loads(path.read_text())
    assert d["schema_version"] == 2
    assert d["transverse_material"]["form"] == "three cells"
    assert d["transverse_material"]["shear_law"]["target"] == "cell_shear"
    back = Law.from_json(path)
    for ef in (200e9, 250e9, 300e9):
        at = {"fiber_modulus": ef}
        got = TransverseMaterial.from_law(back, at)
        want = TransverseMaterial.from_cells(comp, shear, at, pure_shear_law=pure)
        for name in ("knots", "pressure", "pressure_slope", "shear", "shear_slope"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
        assert got.shear_stiffening == want.shear_stiffening > 0
    # a plate-compression law writes the key, empty, and reads as before
    plain = json.loads(comp.to_json())
    assert plain["schema_version"] == 2 and plain["transverse_material"] is None
    with pytest.raises(ExportError, match="shear ratio does not apply"):
        TransverseMaterial.from_law(back, {"fiber_modulus": 250e9}, shear_ratio=0.1)


def stable_material(fiber_modulus=250e9):
    """``stiffened_material`` with a compaction stiffness at Jt = 1 and less
    stiffening: pc = A (0.5 + q + 3 q²) q, ν = B / 2; its tangent is positive definite
    on all three cell paths (checked here on the material itself)."""
    from dataclasses import replace
    m = stiffened_material(fiber_modulus)
    q = 1.0 - m.knots
    a, b = 4e6 * fiber_modulus / 250e9, 1e6 * fiber_modulus / 250e9
    return replace(m, pressure=a * (0.5 + q + 3 * q * q) * q,
                   pressure_slope=-a * (0.5 + 2 * q + 9 * q * q), shear_stiffening=0.5 * b)


def three_cell_laws(make):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return (fit(cell_cube("biaxial", 0.15, make=make), target="core"),
                fit(cell_cube("uniaxial", 0.25, make=make), target="cell_shear"),
                fit(cell_cube("shear", 0.25, make=make), target="cell_pure_shear"))


def test_the_law_states_where_the_tangent_of_its_material_is_positive_definite(
        stiffened_laws, laws):
    """Cells of a material whose tangent is positive definite on the three paths give a
    law that says so; cells of one that is not on pure shear (the stiffened material),
    and the two-law form (μ(1) = 0), give laws that say where it is not."""
    from multiscale_tow.law.cell_material import material_law, material_text
    # the materials themselves, as the independent reference
    assert bool(tangent_eigenvalues(stable_material()).positive_definite.all())
    assert not bool(tangent_eigenvalues(stiffened_material()).positive_definite.sel(
        path="shear").all())
    good = material_law(*three_cell_laws(stable_material))
    checked = good.transverse_material["tangent"]
    # the fibre modulus's range: its two ends and its middle
    assert sorted(p["at"]["fiber_modulus"] for p in checked["points"]) == [200e9, 250e9,
                                                                           300e9]
    assert checked["positive_definite"]
    assert all(p["smallest_eigenvalue_Pa"] > 0 for p in checked["points"])
    assert "tangent positive definite on the 3 cell paths at all 3 points" in \
        material_text(good)
    stiff = material_law(*stiffened_laws).transverse_material["tangent"]
    assert not stiff["positive_definite"]
    assert all("shear" in p["paths_not_positive_definite"] for p in stiff["points"])
    two = material_law(*laws)
    bad = two.transverse_material["tangent"]
    # (on pure shear at every point; at Jt = 1 the compaction paths may have a zero
    # eigenvalue too, a dry packing's)
    assert all("shear" in p["paths_not_positive_definite"] for p in bad["points"])
    assert "NOT positive definite at 3 of 3 points" in material_text(two)
    with pytest.raises(LawError, match="shear_law has target 'core'"):
        material_law(laws[0], laws[0])


def test_fit_with_cell_cubes_writes_the_material_and_refuses_what_does_not_fit(tmp_path,
                                                                               capsys):
    from multiscale_tow.cli import main
    cubes = {}
    for path, e in (("biaxial", 0.15), ("uniaxial", 0.25), ("shear", 0.25)):
        cubes[path] = tmp_path / f"{path}.nc"
        cell_cube(path, e, make=stable_material).to_netcdf(cubes[path])
    out = tmp_path / "material.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["fit", str(cubes["biaxial"]), "--uniaxial-cells", str(cubes["uniaxial"]),
                   "--pure-shear-cells", str(cubes["shear"]), "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 0 and "tangent positive definite on the 3 cell paths" in err
    law = Law.from_json(out)
    assert law.target == "core" and law.transverse_material["form"] == "three cells"
    for args, words in (
            ([str(cubes["uniaxial"]), "--uniaxial-cells", str(cubes["uniaxial"])],
             "periodic cells on the biaxial path"),
            ([str(cubes["biaxial"]), "--pure-shear-cells", str(cubes["shear"])],
             "give both"),
            ([str(cubes["biaxial"]), "--uniaxial-cells", str(cubes["shear"])],
             "needs a cube of periodic cells on the uniaxial path"),
            ([str(cubes["biaxial"]), "--uniaxial-cells", str(cubes["uniaxial"]),
              "--target", "pressure"], "leave --target out"),
            ([str(cubes["biaxial"]), "--shear-degree", "3"], "give --uniaxial-cells")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert main(["fit", *args, "-o", str(tmp_path / "no.json")]) == 2
        assert words in capsys.readouterr().err
        assert not (tmp_path / "no.json").exists()


def test_the_forming_exports_of_a_law_file_write_the_material_it_carries(stiffened_laws,
                                                                          tmp_path, capsys):
    """export --format vumat / umat-fs of a law carrying the material from cells writes
    that material's constants (those of from_cells of its three laws, NPROPS 5 + 5K);
    the formats that write a plate-compaction curve refuse it, and nothing is written."""
    from multiscale_tow.cli import main
    from multiscale_tow.law.cell_material import material_law
    comp, shear, pure = stiffened_laws
    path = tmp_path / "material.json"
    material_law(comp, shear, pure).to_json(path)
    want = TransverseMaterial.from_cells(comp, shear, {"fiber_modulus": 250e9},
                                         units="mm-s-tonne", pure_shear_law=pure)
    for fmt in ("vumat", "umat-fs"):
        deck = tmp_path / f"{fmt}.inp"
        assert main(["export", str(path), "--format", fmt, "--at", "fiber_modulus=250e9",
                     "-o", str(deck)]) == 0
        got = read_constants(deck)["constants"]
        assert len(got) == 5 + 5 * want.knots.size
        assert got == pytest.approx(props(want)[0], rel=1e-15)
    assert "from the pure-shear cell" in deck.read_text()
    capsys.readouterr()
    for fmt in ("lsdyna", "abaqus", "lsdyna-ti"):
        out = tmp_path / f"{fmt}.k"
        assert main(["export", str(path), "--format", fmt, "--at", "fiber_modulus=250e9",
                     "-o", str(out)]) == 2
        assert "writes a plate-compaction curve" in capsys.readouterr().err
        assert not out.exists()
    assert main(["export", str(path), "--format", "vumat", "--shear-ratio", "0.2", "--at",
                 "fiber_modulus=250e9", "-o", str(tmp_path / "g.inp")]) == 2
    assert "shear ratio does not apply" in capsys.readouterr().err
