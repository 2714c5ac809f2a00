"""Closed-form answers the micro solver must reproduce."""
import numpy as np
import pytest

from multiscale_tow import solve
from multiscale_tow.micro.forces import JohnsonContact, coating_rod
from multiscale_tow.micro.model import Pairs, build_model
from tests.conftest import column_scene

D = 10e-6


@pytest.mark.parametrize("m", [2, 3, 5])
def test_column_between_plates_carries_k_delta_over_n_minus_1(write_csv, m):
    # quarter column of m filaments on x = 0 -> full column of n = 2m - 1 filaments
    path = write_csv([(0.0, j * D) for j in range(m)])
    scene = column_scene(path, m)
    ds = solve(scene)
    n = 2 * m - 1
    h0 = n * D
    delta = ds.strain.values * h0                 # total thickness reduction
    expected = scene.contact_stiffness * delta / (n - 1)
    assert ds.attrs["initial_thickness"] == pytest.approx(h0)
    assert bool(ds.converged.all())
    np.testing.assert_allclose(ds.force.values[1:], expected[1:], rtol=1e-6)


def test_two_filaments_follow_johnson_line_contact(write_csv):
    # quarter (0,0), (0,d) -> full column of 3; each contact takes half the approach
    path = write_csv([(0.0, 0.0), (0.0, D)])
    scene = column_scene(path, 2, **{"contact.law": "johnson"})
    ds = solve(scene)
    e, nu = scene.contact_modulus
    law = JohnsonContact(D, e, nu, 0.0)
    approach_each = ds.strain.values[1:] * 3 * D / 2
    # the forward formula (no inversion) at the computed load gives the approach back
    np.testing.assert_allclose(law.approach(ds.force.values[1:]), approach_each, rtol=1e-6)
    # and the load is far from linear: secant stiffness changes with the load
    secant = ds.force.values[1:] / approach_each
    assert secant[-1] / secant[0] > 1.05


def test_johnson_inverse_matches_the_formula_over_the_range():
    law = JohnsonContact(D, 15e9, 0.3, 0.0)
    p = np.logspace(-2, np.log10(law.p_cap * 0.999), 50)
    delta = law.approach(p)
    p_back, kt, _ = law.load(delta)
    np.testing.assert_allclose(p_back, p, rtol=1e-10)
    # tangent is the derivative of the load
    h = delta * 1e-6
    fd = (law.load(delta + h)[0] - law.load(delta - h)[0]) / (2 * h)
    np.testing.assert_allclose(kt, fd, rtol=1e-5)


@pytest.mark.parametrize("stretch", [1.01, 1.5, 2.0])
def test_single_coating_rod_force_is_eq6_at_large_stretch(stretch):
    e_r, h = 3e9, 10e-6
    s_ref = D
    s = stretch * s_ref
    _, force, _, eps = coating_rod(np.array([s]), np.array([s_ref]), e_r * h)
    green = (s * s - s_ref * s_ref) / (2 * s_ref * s_ref)
    assert eps[0] == pytest.approx(green)
    assert force[0] == pytest.approx(e_r * h * green, rel=1e-12)
    # compressed rod: the paper's belt carries nothing
    _, f_c, _, _ = coating_rod(np.array([0.9 * s_ref]), np.array([s_ref]), e_r * h)
    assert f_c[0] == 0.0


def test_rod_force_on_filaments_through_the_assembly():
    from multiscale_tow import Scene
    scene = Scene.paper().replace({"tow.symmetry": "full"})
    model = build_model(scene, X=np.array([[0.0, 0.0], [D, 0.0]]))
    rod = Pairs(np.array([0]), np.array([1]), np.ones((1, 2)), np.ones(1),
                np.zeros(1, bool), np.array([D]))
    none = Pairs(*(getattr(rod, f)[:0] for f in ("i", "j", "sj", "w", "bonded", "s_ref")))
    x = np.array([[0.0, 0.0], [1.8 * D, 0.0]])
    _, g, _ = model.gradient_and_tangent(x, none, rod, tangent=False)
    eps = (1.8 ** 2 - 1) / 2
    # internal force on filament 0 = -g: pulled towards filament 1 by E_r h ε
    assert -g[0, 0] == pytest.approx(3e9 * 10e-6 * eps)
    assert g[0] + g[1] == pytest.approx(np.zeros(2))


def test_transverse_modulus_sets_the_contact_stiffness(write_csv):
    import math
    from multiscale_tow import Scene
    path = write_csv([(0.0, 0.0), (0.0, D)])
    axial = column_scene(path, 2)
    trans = column_scene(path, 2, **{"fiber.transverse_modulus": 15e9,
                                      "fiber.transverse_poisson_ratio": 0.3})
    assert trans.contact_stiffness == pytest.approx(math.pi * 15e9 / (8 * (1 - 0.09)))
    assert axial.contact_stiffness == pytest.approx(math.pi * 400e9 / (8 * (1 - 0.04)))
    f_a, f_t = solve(axial).force.values[-1], solve(trans).force.values[-1]
    assert f_t / f_a == pytest.approx(trans.contact_stiffness / axial.contact_stiffness,
                                      rel=1e-6)
