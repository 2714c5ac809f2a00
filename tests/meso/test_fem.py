"""The meso model as an energy of linear triangles (meso.fem): its derivatives, and
homogeneous plate compressions against the material's own stress."""
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from multiscale_tow.law.transverse import TransverseMaterial
from multiscale_tow.meso.fem import TriangleTow, compress_fem
from multiscale_tow.meso.mesh import polygon_triangles


def stiffened():
    """A material with every term of the form live: pc linear, μ(Jt) rising, ν > 0."""
    m = TransverseMaterial.linear(axial_modulus=1e6, longitudinal_shear=1e3, vf0=0.5,
                                  bulk=1e4, shear=2e3, jt_min=0.7)
    t = m.knots
    return replace(m, shear=2e3 * (1 + 5 * (1 - t)), shear_slope=np.full(t.size, -1e4),
                   shear_stiffening=3e4)


def rectangle(w=3.0, h=1.0, size=0.2):
    return polygon_triangles(np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]), size)


def test_the_gradient_and_the_hessian_are_the_energys_derivatives():
    xy, tri = polygon_triangles(np.array([[0, 0], [2.0, 0], [1.8, 1.0], [0, 1.2]]), 0.4)
    tow = TriangleTow(xy, tri, stiffened(), belt_stiffness=5e3)
    rng = np.random.default_rng(3)
    u = 0.03 * rng.standard_normal(2 * len(xy))
    u[0::2][tow.on_x] = 0.0
    u[1::2][tow.on_y] = 0.0
    # compress it, so that every triangle is compacted and the belt partly taut
    u[1::2] += -0.05 * xy[:, 1]
    g, K = tow.gradient_and_hessian(u)
    h = 1e-7
    eye = np.eye(u.size)
    num_g = np.array([(tow.energy(u + h * e) - tow.energy(u - h * e)) / (2 * h) for e in eye])
    num_K = np.array([(tow.gradient_and_hessian(u + h * e, False)[0]
                       - tow.gradient_and_hessian(u - h * e, False)[0]) / (2 * h) for e in eye])
    np.testing.assert_allclose(num_g, g, atol=1e-6 * np.abs(g).max())
    np.testing.assert_allclose(num_K, K.toarray(), atol=1e-6 * np.abs(K).max())
    np.testing.assert_allclose(K.toarray(), K.toarray().T, atol=1e-12 * np.abs(K).max())


def test_a_die_gives_the_materials_uniaxial_strain_stress_on_any_mesh():
    m = stiffened()
    xy, tri = rectangle()
    eps = np.linspace(0.0, 0.2, 5)
    ds = compress_fem(xy, tri, m, eps, wall=3.0)
    assert ds.attrs["status"] == "completed" and ds.converged.all()
    sig = np.array([m.cauchy(np.diag([1.0, 1.0 - e, 1.0]))[1, 1] for e in eps])
    # the full tow is 6 wide (the quarter 3)
    np.testing.assert_allclose(ds.force.values, -sig * 6.0, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ds.width.values, 6.0, rtol=1e-12)


def test_free_sides_give_the_materials_uniaxial_stress_state():
    """Frictionless plates on a free rectangle: the homogeneous state with σxx = 0,
    λx found here by a root of the material's stress, is what the triangles carry."""
    m = stiffened()
    xy, tri = rectangle()
    eps = np.array([0.0, 0.05, 0.1, 0.15])
    ds = compress_fem(xy, tri, m, eps)
    assert ds.attrs["status"] == "completed"
    for e, f, w in zip(eps[1:], ds.force.values[1:], ds.width.values[1:]):
        ly = 1.0 - e
        # (the fibres along the material's 1, out of the plane: x, y are its 2, 3)
        lx = brentq(lambda x: m.cauchy(np.diag([1.0, x, ly]))[1, 1], 1.0, 1.5)
        sig = m.cauchy(np.diag([1.0, lx, ly]))
        assert w == pytest.approx(6.0 * lx, rel=1e-8)
        assert f == pytest.approx(-sig[2, 2] * 6.0 * lx, rel=1e-7)


def test_a_belt_holds_a_free_tow_in_and_stiffens_it():
    m = stiffened()
    # (a sloped top: nodes reach the plate one by one, and triangles at the free side
    # cross Jt = 1 while distorted, where the material's stress must not jump)
    xy, tri = polygon_triangles(np.array([[0.0, 0.0], [3.0, 0.0], [2.6, 0.7], [1.5, 1.0],
                                          [0.0, 1.0]]), 0.25)
    eps = np.linspace(0.0, 0.1, 6)
    free = compress_fem(xy, tri, m, eps)
    belt = compress_fem(xy, tri, m, eps, belt_stiffness=2e4)
    assert free.attrs["status"] == belt.attrs["status"] == "completed"
    assert np.all(np.diff(belt.force.values) > 0)
    assert np.all(belt.force.values[1:] > free.force.values[1:])
    assert np.all(belt.width.values[1:] < free.width.values[1:])


def test_bad_input_is_refused():
    xy, tri = rectangle()
    with pytest.raises(ValueError, match="increasing"):
        compress_fem(xy, tri, stiffened(), [0.1, 0.05])
    with pytest.raises(ValueError, match="no vertex"):
        compress_fem(xy, tri, stiffened(), [0.0, 0.1], wall=2.05)


def test_a_free_rectangular_tow_is_the_rectangle_that_envelops_its_filaments():
    """``meso_for_scene`` of a free rectangular random tow with no belt: the continuum
    is the rectangle of the filaments' extent plus a contact diameter, so frictionless
    plates give the material's homogeneous uniaxial-stress state on that width (found
    here from the filaments' extent and a root of the material's stress)."""
    from multiscale_tow.meso.design_points import meso_for_scene
    from multiscale_tow.micro.model import build_model
    from multiscale_tow.scene import Scene
    scene = Scene.paper().replace({
        "tow.packing": "random", "tow.shape": "rectangle", "tow.symmetry": "full",
        "tow.semi_axes": [60e-6, 15e-6], "tow.fiber_diameter": 7e-6,
        "tow.volume_fraction": 0.5, "contact.law": "wavy",
        "contact.waviness_height": 1.9369e-6, "contact.waviness_span": 6.779e-4,
        "coating.thickness": 0.0, "loading.lateral": "free"})
    m = stiffened()
    eps = np.array([0.0, 0.05, 0.1])
    ds = meso_for_scene(scene, m, eps, finite=True, fem=True, cells_per_thickness=4)
    assert ds.attrs["status"] == "completed"
    X = build_model(scene).X
    d = scene.contact_diameter
    width0 = X[:, 0].max() - X[:, 0].min() + d
    assert ds.width.values[0] == pytest.approx(width0, rel=1e-12)
    for e, f, w in zip(eps[1:], ds.force.values[1:], ds.width.values[1:]):
        lx = brentq(lambda x: m.cauchy(np.diag([1.0, x, 1.0 - e]))[1, 1], 1.0, 1.5)
        sig = m.cauchy(np.diag([1.0, lx, 1.0 - e]))
        assert w == pytest.approx(width0 * lx, rel=1e-8)
        assert f == pytest.approx(-sig[2, 2] * width0 * lx, rel=1e-7)
