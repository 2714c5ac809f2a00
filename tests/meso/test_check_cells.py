"""The continuum check of a law that carries the material from periodic cells: every
tow is held out, the material is used alone in the finite-strain triangles, and in a
die it carries the uniaxial-strain stress of the material the cells were made of."""
import warnings

import numpy as np
import pytest
import xarray as xr

from multiscale_tow.law.cell_material import material_law
from multiscale_tow.meso.check import check
from multiscale_tow.meso.design_points import CheckError
from multiscale_tow.micro.model import build_model
from multiscale_tow.scene import Scene
from multiscale_tow.sweep.design import apply_factors
from tests.law.test_cell_material import stable_material, three_cell_laws

MODULI = np.array([200e9, 250e9, 300e9])
STRAIN = np.linspace(0.0, 0.12, 5)


def die_scene():
    """A small random tow in a die (about 60 filaments)."""
    return Scene.paper().replace({
        "tow.packing": "random", "tow.shape": "rectangle", "tow.symmetry": "full",
        "tow.semi_axes": [60e-6, 15e-6], "tow.fiber_diameter": 7e-6,
        "tow.volume_fraction": 0.5, "contact.law": "wavy",
        "contact.waviness_height": 1.9369e-6, "contact.waviness_span": 6.779e-4,
        "coating.thickness": 0.0, "loading.lateral": "die"})


def die_cube(base, make, moduli=MODULI):
    """Tows in a die made of ``make(fibre modulus)``: in uniaxial strain the plate
    force is −σyy of F = diag(1, 1, 1 − ε) (fibres along 1) times the die's width, the
    filaments' extent plus a contact diameter."""
    force = np.empty((moduli.size, 2, STRAIN.size))
    width = np.empty_like(force)
    for i, ef in enumerate(moduli):
        scene = apply_factors(base, {"fiber_modulus": ef})
        X = build_model(scene).X
        w = float(np.ptp(X[:, 0])) + scene.contact_diameter
        m = make(ef)
        syy = np.array([m.cauchy(np.diag([1.0, 1.0, 1.0 - e]))[2, 2] for e in STRAIN])
        force[i] = -syy * w
        width[i] = w
    dims = ("fiber_modulus", "replicate", "strain")
    cube = xr.Dataset(
        {"force": (dims, force), "width": (dims, width),
         "converged": (dims, np.ones(force.shape, bool)),
         "status": (dims[:2], np.ones(force.shape[:2], int))},
        coords={"fiber_modulus": moduli, "replicate": [0, 1], "strain": STRAIN})
    cube.attrs["base_scene"] = base.to_toml()
    return cube


@pytest.fixture(scope="module")
def law():
    return material_law(*three_cell_laws(stable_material))


def test_in_a_die_the_material_from_cells_carries_the_cells_material_at_every_tow(
        law, tmp_path, capsys):
    base = die_scene()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = check(law, die_cube(base, stable_material))
    # no tow is in the material's fit: every design point is checked, and held out
    assert ds.sizes["point"] == MODULI.size and bool(ds.held_out.all())
    assert "every design point is held out" in ds.attrs["compared"]
    assert ds.attrs["meso_failed"] == 0 and ds.attrs["tangent_positive_definite"] == 1
    # the fitted laws' own error, no more (measured: 1e-4 of the peak force)
    err = ds.max_relative_force_error.values
    assert np.all(err < 1e-3), err
    assert float(ds.width_error.max()) < 1e-9          # the die holds the width
    np.testing.assert_allclose(ds.shear_modulus_jt1.values,
                               [stable_material(e).shear[0] for e in MODULI], rtol=1e-3)
    from multiscale_tow.cli import main
    from multiscale_tow.micro.result import write_netcdf
    write_netcdf(ds, tmp_path / "check.nc")
    assert main(["describe", str(tmp_path / "check.nc")]) == 0
    out = capsys.readouterr().out
    assert "points all, 3 checked" in out and "no tow is in the material's fit" in out
    # a material twice as stiff in compaction is seen: the check can fail
    from dataclasses import replace

    def stiffer(ef):
        m = stable_material(ef)
        return replace(m, pressure=2 * m.pressure, pressure_slope=2 * m.pressure_slope)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        off = check(law, die_cube(base, stiffer), points=1)
    assert off.sizes["point"] == 1 and float(off.max_relative_force_error[0]) > 0.3


def test_a_tow_outside_the_material_from_cells_is_refused(law):
    cube = die_cube(die_scene(), stable_material, moduli=np.array([250e9, 350e9]))
    with pytest.raises(CheckError, match="outside the material from cells"):
        check(law, cube)
    with pytest.raises(CheckError, match="--identify"):
        check(law, cube, identify_material=True)
    with pytest.raises(CheckError, match="does not apply"):
        check(law, cube, shear_ratio=0.1)
