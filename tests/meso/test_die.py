"""The meso model of a rectangular tow in a die (``loading.lateral = "die"``): rigid
frictionless side walls hold u_x = 0 on the tow's sides, so the plate's compression
is uniaxial strain and the continuum must carry exactly the law's pressure; the wall
carries the law's lateral stress."""
import numpy as np
import pytest

from multiscale_tow.meso.material import Material
from multiscale_tow.meso.mesh import polygon_mesh
from multiscale_tow.meso.solve import compress

A, N, LAM = 3e6, 2.5, 0.3          # p = A e^N [Pa]; σxx / σyy under uniaxial strain


def _material():
    return Material(lambda e: A * np.asarray(e) ** N,
                    lambda e: A * N * np.asarray(e) ** (N - 1),
                    lateral_stiffness_ratio=1.0, lateral_ratio=LAM, shear_ratio=0.2,
                    floor_strain=1e-4)


def _rectangle(right, top, cells=6):
    return polygon_mesh(np.array([[0, 0], [right, 0], [right, top], [0, top]]), top / cells)


def test_a_rectangle_in_a_die_carries_the_law_exactly():
    right, top = 2e-4, 5e-5
    eps = np.linspace(0.0, 0.25, 11)
    ds = compress(_rectangle(right, top), _material(), eps, top=top, wall=right)
    assert ds.attrs["status"] == "completed" and ds.attrs["lateral"] == "die"
    p = A * eps ** N
    # full tow: width 2 right, thickness 2 top (the small-strain model keeps the areas)
    np.testing.assert_allclose(ds.force.values, 2 * right * p, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(ds.wall_force.values, 2 * top * LAM * p, rtol=1e-8, atol=1e-12)
    # balance: the symmetry plane y = 0 carries what the plate pushes
    np.testing.assert_allclose(ds.bottom_force.values, ds.force.values, rtol=1e-8, atol=1e-12)
    # the width is held by the wall and the plate touches the whole top
    np.testing.assert_allclose(ds.width.values, 2 * right, rtol=1e-12)
    np.testing.assert_allclose(ds.contact_width.values[1:], 2 * right, rtol=1e-12)


def test_without_the_wall_the_same_rectangle_spreads_and_carries_less():
    right, top = 2e-4, 5e-5
    eps = np.linspace(0.0, 0.1, 6)
    free = compress(_rectangle(right, top), _material(), eps, top=top)
    die = compress(_rectangle(right, top), _material(), eps, top=top, wall=right)
    assert free.attrs["lateral"] == "free"
    assert np.all(free.width.values[1:] > 2 * right)
    assert np.all(free.force.values[1:] < die.force.values[1:])
    np.testing.assert_array_equal(free.wall_force.values, 0.0)


def test_a_wall_off_the_mesh_is_refused():
    with pytest.raises(ValueError, match="no boundary face"):
        compress(_rectangle(2e-4, 5e-5), _material(), [0.0, 0.01], wall=3e-4)


DIE_DESIGN = """
kind = "grid"
replicates = 2
[base.tow]
semi_axes = [0.06e-3, 0.025e-3]
fiber_diameter = 7e-6
packing = "random"
volume_fraction = 0.5
symmetry = "full"
shape = "rectangle"
[base.contact]
law = "wavy"
waviness_height = 1.94e-6
waviness_span = 6.78e-4
[base.coating]
thickness = 0.0
[base.solver]
method = "minimise"
max_iterations = 100
[base.loading]
lateral = "die"
final_strain = 0.1
increments = 5
[factors]
fiber_modulus = [200e9, 250e9, 300e9, 350e9, 400e9]
"""


def test_the_check_of_a_die_cube_predicts_the_plate_force_from_the_pressure_law(tmp_path):
    """End to end on a die cube: the pressure law is the material, the meso rectangle
    carries it exactly, so the meso force is law × die width at every strain and the
    check's error is the law's, against the replicate mean, at points it never saw."""
    import warnings

    from multiscale_tow.law.fit import fit
    from multiscale_tow.meso.check import check
    from multiscale_tow.meso.design_points import CheckError
    from multiscale_tow.sweep import Design, run
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cube = run(Design.from_toml_text(DIE_DESIGN), tmp_path / "c.nc", workers=1,
                   progress=False)
        law = fit(cube)                     # target pressure
        ds = check(law, cube, points="all")
    assert cube.attrs["points_failed"] == 0
    assert ds.sizes["point"] == 5 and (ds.converged_meso == 1).all()
    eps = ds.strain.values
    for k in range(5):
        E = float(ds.fiber_modulus[k])
        sel = cube.sel(fiber_modulus=E)
        np.testing.assert_allclose(ds.force_micro.values[k],
                                   sel.force.mean("replicate").values, rtol=1e-12)
        # the die's width: the filaments' initial extent (the same for both seeds' walls
        # to within a diameter; the meso model takes the point's own scene)
        width = float(ds.width_meso.values[k, 0])
        np.testing.assert_allclose(ds.force_meso.values[k],
                                   width * law.stress(eps, fiber_modulus=E), rtol=1e-7,
                                   atol=1e-9 * float(ds.force_meso.values[k].max()))
    err = np.abs(ds.force_meso.values - ds.force_micro.values).max(1) \
        / ds.force_micro.values.max(1)
    np.testing.assert_allclose(ds.max_relative_force_error.values, err, rtol=1e-12)
    # a law of another tow-level target is still refused for a die cube
    law_s = fit(cube, target="stress", model="power")
    with pytest.raises(CheckError, match="'core' or 'pressure'"):
        check(law_s, cube)
    # an identified material is refused in a die (the meso model carries the law there)
    with pytest.raises(CheckError, match="needs no identified material"):
        check(law, cube, identify_material=True)


def test_a_die_tow_at_finite_strain_with_a_laws_material_carries_the_law():
    """``meso_for_scene(..., finite=True)`` on a die scene (a random packing's
    rectangle) with the material of a fitted law: the finite-strain plate force is
    the law's pressure × the die's width at every strain (no belt in a die)."""
    from multiscale_tow.law import fit
    from multiscale_tow.law.transverse import TransverseMaterial
    from multiscale_tow.meso.design_points import meso_for_scene
    from multiscale_tow.sweep import Design
    from tests.law.test_law import synthetic_cube
    law = fit(synthetic_cube("toll"), model="toll")
    at = {"aspect_ratio": 4.0, "fiber_modulus": 3e11}
    scene = Design.from_toml_text(DIE_DESIGN).base.replace({"coating.thickness": 1e-6,
                                                             "coating.modulus": 3e9})
    strains = np.linspace(0.0, law.validity["strain"]["max"], 6)
    ds = meso_for_scene(scene, TransverseMaterial.from_law(law, at), strains, finite=True)
    assert ds.attrs["status"] == "completed" and ds.attrs["belt_stiffness"] == 0.0
    np.testing.assert_allclose(ds.width, ds.width[0], rtol=1e-12)
    np.testing.assert_allclose(ds.force[1:], float(ds.width[0]) * law.stress(strains[1:], **at),
                               rtol=1e-5)
