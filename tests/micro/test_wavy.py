"""The wavy-fibre contact law (contact.law = "wavy"): the pair law against beam theory,
its own derivatives, continuity into the line contact, Gutowski's bundle law on a
square array, and micro solves of random packings."""
import math

import numpy as np
import pytest

from multiscale_tow import Scene, SceneError, solve
from multiscale_tow.micro.forces import WavyContact
from multiscale_tow.sweep.design import Design

D, E, BETA = 7e-6, 234e9, 350.0
H = 0.281 * D
K = math.pi * E / (8 * (1 - 0.2 ** 2))


def law():
    return WavyContact(D, E, H, BETA * H, K)


def test_pair_force_is_a_clamped_beam_with_a_span_proportional_to_the_gap():
    w = law()
    g = np.array([0.05, 0.1, 0.2, 0.27]) * D
    f = -w(D + g, np.full(4, H))[1]
    inertia = math.pi * D ** 4 / 64
    span = BETA * g                                   # L = β a
    p = 192 * E * inertia * (H - g) / span ** 3       # clamped-clamped beam, load at mid-span
    expected = p / span                               # one contact per span
    # the cap g_c only matters close to contact: (g_c / g)^4 < 3e-4 here
    np.testing.assert_allclose(f, expected, rtol=(w.g_c / g.min()) ** 4 + 1e-9)


def test_energy_force_and_tangent_are_consistent():
    w = law()
    for g0 in (H, 0.3 * H):
        s = D + np.linspace(-0.03 * D, 1.3 * H, 200001)
        k_sep = 0.1 * w.k_rest
        phi, dphi, ddphi = w(s, np.full_like(s, g0), k_sep)
        ds = s[1] - s[0]
        inner = slice(10, -10)
        num_f = np.gradient(phi, ds)[inner]
        num_k = np.gradient(dphi, ds)[inner]
        assert np.max(np.abs(num_f - dphi[inner])) < 1e-5 * np.abs(dphi).max()
        assert np.max(np.abs(num_k - ddphi[inner])) < 1e-4 * np.abs(ddphi).max()


def test_force_and_tangent_are_continuous_into_the_line_contact():
    w = law()
    eps = 1e-9 * D
    s = np.array([D - eps, D + eps])
    _, dphi, ddphi = w(s, np.full(2, H))
    assert abs(dphi[0] - dphi[1]) < 1e-6 * abs(dphi[0])
    np.testing.assert_allclose(ddphi, K, rtol=1e-6)
    # below contact: the linear line contact k (g0 - g)
    s = D - np.array([0.01, 0.05]) * D
    np.testing.assert_allclose(-w(s, np.full(2, H))[1], K * (H + np.array([0.01, 0.05]) * D),
                               rtol=1e-12)


def test_a_pair_out_of_range_feels_nothing_and_a_pair_at_rest_carries_no_force():
    w = law()
    far = np.array([D + H + 2 * w.w, D + 2 * H])
    _, f, k = w(far, np.full(2, H))
    assert np.all(f == 0) and np.all(k == 0)
    g0 = np.array([0.1 * H, 0.5 * H, H])
    _, f, k = w(D + g0, g0, 0.1 * w.k_rest)
    # zero to round-off of the force scale K(g0)·g0
    assert np.all(np.abs(f) < 1e-9 * w.bending(g0) * g0)
    assert np.all(k > 0)


@pytest.mark.parametrize("vf", [0.55, 0.6, 0.65, 0.7])
def test_square_array_reproduces_gutowskis_bundle_law(vf):
    w = law()
    va = math.pi / 4                                   # square array of touching discs
    v0 = va * (D / (D + H)) ** 2
    g = D * (math.sqrt(va / vf) - 1)                   # gap of the square array at vf
    f = -w(np.array([D + g]), np.array([H]))[1][0]
    sigma = f / (D + g)                                # one pair per spacing
    gutowski = (3 * math.pi * E / BETA ** 4 * (math.sqrt(vf / v0) - 1)
                / (math.sqrt(va / vf) - 1) ** 4)
    assert sigma == pytest.approx(gutowski, rel=(w.g_c / g) ** 4 * 4 + 1e-6)


def test_scene_keys_are_validated():
    base = Scene.paper()
    with pytest.raises(SceneError, match="waviness_height > 0"):
        base.replace({"contact.law": "wavy"})
    with pytest.raises(SceneError, match="needs contact.law = 'wavy'"):
        base.replace({"contact.waviness_height": 1e-6})
    with pytest.raises(SceneError, match="at least 10"):
        base.replace({"contact.law": "wavy", "contact.waviness_height": 2e-6,
                      "contact.waviness_span": 5e-6})
    with pytest.raises(SceneError, match="half a fibre diameter"):
        base.replace({"contact.law": "wavy", "contact.waviness_height": 6e-6,
                      "contact.waviness_span": 1e-3})


def wavy_scene(**changes):
    scene = Scene.paper().replace({
        "tow.fiber_diameter": D, "tow.semi_axes": [0.1e-3, 0.03e-3], "tow.packing": "random",
        "tow.volume_fraction": 0.5, "tow.symmetry": "full", "fiber.modulus": E,
        "contact.law": "wavy", "contact.waviness_height": H,
        "contact.waviness_span": BETA * H, "coating.thickness": 1e-6,
        "loading.final_strain": 0.1, "loading.increments": 10})
    return scene.replace(changes) if changes else scene


def test_random_wavy_tow_compresses_with_a_stiffening_force():
    ds = solve(wavy_scene())
    assert ds.attrs["status"] == "completed", ds.attrs["message"]
    f = ds.force.values
    assert abs(f[0]) < 1e-9 * f[-1]                    # the reference state is stress-free
    assert np.all(np.diff(f) > 0)
    tangent = np.diff(f)
    assert tangent[-1] > 20 * tangent[0]               # it stiffens (measured: 42x)
    vf = ds.volume_fraction.values
    # the packer fills the ellipse shrunk by d/2; Vf is measured on the outer ellipse
    assert vf[0] == pytest.approx(0.5, abs=0.06) and np.all(np.diff(vf) > 0)
    # bundle pressure scale: kPa, not the GPa of rigid discs (measured: 6.8 kPa at 10 %)
    p = f[-1] / ds.width.values[-1]
    assert 3e3 < p < 15e3


def test_waviness_keys_are_design_factors():
    design = Design.from_toml_text('''
kind = "grid"
[base.contact]
law = "wavy"
waviness_height = 2e-6
waviness_span = 7e-4
[base.tow]
fiber_diameter = 7e-6
[factors]
"contact.waviness_height" = [1.5e-6, 2e-6]
"contact.waviness_span" = [5e-4, 7e-4]
''')
    scenes = [design.scene(p) for p in design.points()]
    assert {s.contact.waviness_height for s in scenes} == {1.5e-6, 2e-6}
    assert {s.contact.waviness_span for s in scenes} == {5e-4, 7e-4}


def test_a_die_holds_the_width_and_its_walls_only_push():
    """loading.lateral = "die": rigid frictionless side walls at the initial width."""
    scene = wavy_scene(**{"loading.lateral": "die", "coating.thickness": 0.0})
    from multiscale_tow.micro.model import build_model
    from multiscale_tow.micro.problem import PlateProblem
    model = build_model(scene)
    ds = solve(scene, model=model)
    assert ds.attrs["status"] == "completed", ds.attrs["message"]
    x = model.X[:, 0]
    w0 = x.max() - x.min() + model.d
    # no filament beyond a wall: the width never exceeds the die's
    assert np.all(ds.width.values <= w0 * (1 + 1e-6))
    # uniaxial strain: Vf grows as 1 / (1 - strain) (the width held)
    vf = ds.volume_fraction.values
    np.testing.assert_allclose(vf * (1 - ds.strain.values) * ds.width.values / w0, vf[0],
                               rtol=1e-6)
    free = solve(wavy_scene(**{"coating.thickness": 0.0}))
    assert free.attrs["status"] == "completed", free.attrs["message"]
    # confined, the same packing carries at least the force of the free tow at every
    # strain (measured: 1.01-1.07 times it; the walls only push)
    assert np.all(ds.force.values[1:] >= free.force.values[1:])
    # both walls of the full tow hold filaments from the start
    prob = PlateProblem(model)
    assert prob.die and np.isfinite(prob.left) and prob.on_left.any() and prob.on_right.any()


def test_in_a_die_the_lateral_stress_is_the_wall_force_over_the_thickness():
    """The tow-averaged stress_xx includes the walls' branch (contact point at the
    wall), as stress_yy includes the plates': by the virial theorem
    stress_xx · width · thickness = −(wall force) · width. The wall force is summed here
    from the internal forces of the filaments at the walls, recomputed from the
    written positions."""
    from multiscale_tow.micro.model import Pairs, build_model
    scene = wavy_scene(**{"loading.lateral": "die", "coating.thickness": 0.0,
                          "tow.shape": "rectangle", "output.fields": ["force", "positions"]})
    model = build_model(scene)
    ds = solve(scene, model=model)
    assert ds.attrs["status"] == "completed", ds.attrs["message"]
    d = model.d
    right, left = model.X[:, 0].max() + d / 2, model.X[:, 0].min() - d / 2
    for n in range(1, ds.sizes["strain"]):
        x = np.stack([ds.x.values[n], ds.y.values[n]], axis=1)
        pairs = Pairs.concat([model.bonded,
                              model.candidates(x, model.interaction_range + 0.5 * d)])
        _, blocks = model.element_terms(x, pairs, model.rods, tangent=False)
        g = model.gradient(blocks).reshape(-1, 2)
        at_right = x[:, 0] + d / 2 >= right - 1e-9 * d
        at_left = x[:, 0] - d / 2 <= left + 1e-9 * d
        wall = -float(g[at_right, 0].sum())              # compressive, right wall
        assert wall == pytest.approx(float(g[at_left, 0].sum()), rel=1e-3)
        if wall <= 1e-3 * float(ds.force[n]):
            continue
        thickness = float(ds.thickness[n])
        assert float(ds.stress_xx[n]) == pytest.approx(-wall / thickness, rel=1e-3)


def test_the_meso_check_refuses_an_elliptical_tow_in_a_die():
    import xarray as xr
    from multiscale_tow.law.law import Law, Regressors
    from multiscale_tow.meso.check import check
    from multiscale_tow.meso.design_points import CheckError
    law = Law(model="power", target="core", regressors=Regressors((), (), (), ()),
              coefficients=np.log([[2e6, 1.5]]).T, covariance=np.zeros((2, 2)),
              validity={"strain": {"min": 0.0, "max": 0.05}})
    # the meso model holds the whole side at the wall: a tow that first spreads into
    # the die's empty corners has no continuum model here
    cube = xr.Dataset(attrs={"base_scene": wavy_scene(**{"loading.lateral": "die"}).to_toml()})
    with pytest.raises(CheckError, match="tow.shape = 'rectangle'"):
        check(law, cube)
    # a rectangle with free sides passes the scene's test (the meso model meshes it as
    # its rectangle, tests/meso/test_fem.py) and goes on to the cube's, which this
    # empty cube fails
    cube = xr.Dataset(attrs={"base_scene": wavy_scene(**{"tow.shape": "rectangle"}).to_toml()})
    with pytest.raises((CheckError, AttributeError, KeyError)) as err:
        check(law, cube)
    assert "tow.shape" not in str(err.value)


def test_a_loose_packing_stops_with_a_physical_reason():
    """A tow below the bundle's onset (Vf 0.40 < V0 0.5: most pairs out of range) with a
    thin belt rearranges: the run must say so, not just "did not converge"."""
    import warnings
    from multiscale_tow.micro.model import build_model
    from multiscale_tow.micro.problem import PlateProblem
    from multiscale_tow.micro.diagnose import loose_packing
    def diagnosis_at_rest(scene):
        model = build_model(scene)
        prob = PlateProblem(model)
        u = model.X.ravel().copy()
        prob.apply_prescribed(u)
        return loose_packing(model, prob, u)

    scene = wavy_scene(**{"tow.volume_fraction": 0.40, "coating.thickness": 0.0})
    why = diagnosis_at_rest(scene)
    assert why.startswith("loose packing") and "loading.lateral" in why
    assert "a coating" in why and "contact.friction" in why
    # the remedies offered are those the scene has not got
    why = diagnosis_at_rest(scene.replace({"contact.friction": 0.2,
                                           "loading.lateral": "die"}))
    assert why.startswith("loose packing") and "add a coating" in why
    assert "contact.friction" not in why and "loading.lateral" not in why
    # and a well-packed one is not diagnosed as loose once compressed
    ds = solve(wavy_scene(**{"output.fields": ["force", "positions"]}))
    assert ds.attrs["status"] == "completed"
    dense = wavy_scene()
    model = build_model(dense)
    prob = PlateProblem(model)
    prob.set_strain(float(ds.strain[-1]))
    x = np.stack([ds.x.values[-1], ds.y.values[-1]], axis=1)
    prob.update_constraints(x.ravel().copy(), np.zeros(x.size), release=False)
    assert loose_packing(model, prob, x.ravel().copy()) == ""


def test_a_dense_wavy_packing_is_diagnosed_before_it_is_solved():
    """Vf0 0.70 packed with no gap at rest (as the packer did before it tried a ladder of
    gaps, or a packing from a file): most neighbour pairs start in near line contact; the
    diagnosis says so and what to do instead."""
    from multiscale_tow import packing
    from multiscale_tow.micro.model import build_model
    from multiscale_tow.micro.problem import PlateProblem
    from multiscale_tow.micro.diagnose import loose_packing
    scene = wavy_scene(**{"tow.volume_fraction": 0.70})
    a, b = scene.tow.semi_axes
    X = packing.random(a, b, D, 0.70, scene.tow.seed, quarter=False, min_gap=0.0)
    model = build_model(scene, X)
    prob = PlateProblem(model)
    u = model.X.ravel().copy()
    prob.apply_prescribed(u)
    why = loose_packing(model, prob, u)
    assert why.startswith("dense packing") and "tow.volume_fraction" in why
    # the AS4 packing at Vf0 0.5 keeps its gap at rest: not dense
    model = build_model(wavy_scene())
    b = model.bonded
    g0 = model.wavy.rest_gap(np.linalg.norm(b.sj * model.X[b.j] - model.X[b.i], axis=1))
    assert g0.min() >= 0.3 * H * (1 - 1e-6)


def test_a_free_random_tow_completes_a_30_percent_compaction():
    # Vf 0.5 -> 0.7 needs ~30 % thickness reduction; a free (no die) full
    # random tow of 250 filaments with the default design's physics gets there, every
    # increment converged (studies/large_compaction.py runs 28 such cases)
    from tests.conftest import load_study
    mod = load_study("large_compaction")
    scene = mod.scene(250, 0.5, 2)
    assert scene.loading.lateral != "die" and scene.loading.final_strain == 0.3
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = solve(scene)
    assert ds.attrs["status"] == "completed"
    assert (ds.converged.values == 1).all()
    assert ds.volume_fraction.values[-1] > 0.7 > ds.volume_fraction.values[0] + 0.15
    f = ds.force.values
    assert f[-1] > 10 * f[5] > 0                       # it stiffens as it compacts


def test_a_dry_wavy_tow_with_friction_completes_a_30_percent_compaction():
    """Coulomb friction at the fibres' crossings (contact.friction = 0.2) on a dry random
    wavy tow in a die, to 30 %. Newton's method stalls on such packings (without it, all
    three seeds of the compaction study stopped at 6–14 %, "did not converge"); energy
    descent at frozen normal forces, refrozen until they settle, completes every
    increment. Friction acts where the wavy law pushes (above d, where the line
    contact's s < d never comes), it dissipates, and the plate reactions balance."""
    from tests.conftest import load_study
    scene = load_study("compaction").scene(0, semi_axes=(0.1e-3, 0.04e-3)).replace(
        {"contact.friction": 0.2})
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = solve(scene)
    assert ds.attrs["status"] == "completed", ds.attrs["message"]
    assert (ds.converged.values == 1).all()
    assert "minimise" in ds.attrs["method_switches"]        # the switch is recorded
    assert ds.volume_fraction.values[-1] > 0.7
    contacts = ds.contacts.values
    frictional = ds.sticking_contacts.values + ds.slipping_contacts.values
    assert contacts[-1] > contacts[1] > 0                 # pushing pairs, not s < d
    assert frictional[-1] > 0 and ds.slipping_contacts.values.max() > 0
    assert np.all(frictional <= contacts)
    diss = ds.friction_dissipation.values
    assert np.all(np.diff(diss) >= 0) and diss[-1] > 0
    f = ds.force.values
    assert np.abs(f - ds.bottom_force.values).max() < 1e-4 * f.max()
    assert f[-1] > 10 * f[5] > 0


def test_the_section_envelope_is_a_wider_contact_geometry_with_the_fibres_own_bending():
    """contact.waviness_envelope = s: the sections touch, are packed and meet the plates
    at s d, the fibre bends as itself and Vf counts the fibres. Compared with a scene
    built the other way (the key off): fibres of diameter s d, with the axial modulus
    E / s⁴ (the same E I) and the contact modulus kept by the transverse pair, packed
    at Vf s² — the same forces, and Vf lower by s²."""
    s = 1.04
    env = wavy_scene(**{"contact.waviness_envelope": s, "coating.thickness": 0.0,
                        "loading.increments": 6})
    assert env.contact_diameter == pytest.approx(s * D, rel=1e-15)
    other = env.replace({"contact.waviness_envelope": 1.0, "tow.fiber_diameter": s * D,
                         "fiber.modulus": E / s ** 4, "fiber.transverse_modulus": E,
                         "tow.volume_fraction": 0.5 * s * s})
    a, b = solve(env, progress=False), solve(other, progress=False)
    for ds in (a, b):
        assert ds.attrs["status"] == "completed", ds.attrs["message"]
    assert a.attrs["filaments_modelled"] == b.attrs["filaments_modelled"]
    np.testing.assert_allclose(a.force.values, b.force.values, rtol=1e-9,
                               atol=1e-12 * float(np.abs(b.force).max()))
    np.testing.assert_allclose(a.width.values, b.width.values, rtol=1e-12)
    np.testing.assert_allclose(a.volume_fraction.values * s * s, b.volume_fraction.values,
                               rtol=1e-12)
    assert a.volume_fraction.values[0] == pytest.approx(0.5, abs=0.06)
    # and a wider envelope stiffens the bundle at the same fibre Vf
    plain = solve(env.replace({"contact.waviness_envelope": 1.0}), progress=False)
    assert a.force.values[-1] > 1.2 * plain.force.values[-1]


def test_a_filament_file_is_checked_at_the_envelope_and_says_so(tmp_path):
    """Filaments given by a file touch at the envelope's diameter: fibres closer than
    s d (but not than d) are refused, and the message names the envelope."""
    from multiscale_tow.micro.model import build_model
    path = tmp_path / "f.csv"
    np.savetxt(path, [[0.0, 0.0], [1.02 * D, 0.0], [0.0, 1.5 * D]], delimiter=",")
    scene = wavy_scene(**{"tow.filaments": str(path)})
    build_model(scene)                                   # 1.02 d apart: they fit
    with pytest.raises(SceneError, match=r"< the sections' envelope diameter "
                       r"\(1\.05 × the fibre's"):
        build_model(scene.replace({"contact.waviness_envelope": 1.05}))


def test_the_envelope_key_is_validated():
    with pytest.raises(SceneError, match="needs contact.law = 'wavy'"):
        Scene.paper().replace({"contact.waviness_envelope": 1.05})
    with pytest.raises(SceneError, match="waviness_envelope"):
        wavy_scene(**{"contact.waviness_envelope": 2.0})
    with pytest.raises(SceneError, match="with contact.waviness_envelope"):
        wavy_scene(**{"contact.waviness_envelope": 1.3, "tow.volume_fraction": 0.7})
