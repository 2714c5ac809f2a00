"""Stress tests over the valid input space: finite, converged or stopped with a message,
balanced, independent of filament order and of the coordinate origin."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from multiscale_tow import Scene, SceneError, packing, solve

D = 10e-6
SETTINGS = dict(max_examples=12, deadline=None,
                suppress_health_check=[HealthCheck.too_slow], derandomize=True)


def check_result(ds):
    done = ds.converged.values == 1
    if ds.attrs["status"] == "failed":
        assert ds.attrs["message"]             # a clear message, never a silent number
    assert done[0]
    for name in ("force", "width", "thickness", "stress_yy", "energy"):
        assert np.all(np.isfinite(ds[name].values[done])), name
    assert np.all(np.isnan(ds.force.values[~done]))
    return done


@settings(**SETTINGS)
@given(ratio=st.floats(0, 5), aspect=st.floats(1.0, 50.0),
       stiff=st.sampled_from([1.0, 1e2, 1e5]),
       packing_=st.sampled_from(["square", "hexagonal"]),
       law=st.sampled_from(["linear", "johnson"]),
       increments=st.sampled_from([1, 3, 10]))
def test_random_valid_scenes_are_finite_converged_and_balanced(ratio, aspect, stiff,
                                                              packing_, law, increments):
    b = 0.03e-3
    scene = Scene.paper().replace({
        "tow.semi_axes": [aspect * b, b], "tow.packing": packing_, "tow.symmetry": "full",
        "coating.thickness": ratio * D, "coating.modulus": 400e9 / stiff,
        "contact.law": law, "loading.increments": increments,
        "loading.final_strain": 0.03})
    ds = solve(scene)
    done = check_result(ds)
    # force balance: the two plates carry the same force
    np.testing.assert_allclose(ds.bottom_force.values[done][1:], ds.force.values[done][1:],
                               rtol=1e-4)
    # energy balance (elastic, frictionless): stored energy = plate work (trapezoid)
    if done.all() and increments >= 10:
        h0 = ds.attrs["initial_thickness"]
        work = np.cumsum(np.diff(ds.strain.values) * h0 * 0.5 *
                         (ds.force.values[1:] + ds.force.values[:-1]))
        np.testing.assert_allclose(ds.energy.values[-1], work[-1], rtol=0.05)


def _csv_scene(tmp_path, pts, name="f.csv", **extra):
    path = tmp_path / name
    np.savetxt(path, pts, delimiter=",")
    changes = {"tow.filaments": str(path), "tow.symmetry": "full",
               "tow.semi_axes": [0.2e-3, 0.05e-3], "loading.increments": 5,
               "loading.final_strain": 0.03}
    changes.update(extra)
    return Scene.paper().replace(changes)


def test_results_do_not_depend_on_filament_order_or_origin(tmp_path):
    pts = packing.hexagonal(0.1e-3, 0.04e-3, D, quarter=False)
    base = solve(_csv_scene(tmp_path, pts))
    rng = np.random.default_rng(0)
    shuffled = solve(_csv_scene(tmp_path, pts[rng.permutation(len(pts))], "g.csv"))
    moved = solve(_csv_scene(tmp_path, pts + [3.7e-4, -1.1e-4], "h.csv"))
    for other in (shuffled, moved):
        assert bool(other.converged.all())
        for name in ("force", "max_coating_stress", "width", "contacts"):
            np.testing.assert_allclose(other[name].values, base[name].values, rtol=1e-6,
                                       atol=1e-9 * float(np.nanmax(base[name].values)),
                                       err_msg=name)


def test_jittered_lattice_converges(tmp_path):
    pts = packing.square(0.1e-3, 0.05e-3, D, quarter=False) * 1.02
    pts += np.random.default_rng(1).uniform(-0.009, 0.009, pts.shape) * D
    ds = solve(_csv_scene(tmp_path, pts))
    check_result(ds)
    assert bool(ds.converged.all())


@pytest.mark.parametrize("vf", [0.5, 0.65])
def test_random_packings_at_their_densest(vf):
    scene = Scene.paper().replace({"tow.packing": "random", "tow.volume_fraction": vf,
                                   "tow.symmetry": "full", "tow.semi_axes": [0.2e-3, 0.08e-3],
                                   "loading.increments": 10})
    ds = solve(scene)
    check_result(ds)
    assert bool(ds.converged.all())


def test_huge_increment_is_cut_back_or_reported():
    ds = solve(Scene.paper().replace({"tow.semi_axes": [0.1e-3, 0.05e-3],
                                      "loading.increments": 1, "loading.final_strain": 0.2}))
    check_result(ds)
    assert ds.attrs["status"] in ("completed", "failed")
    if ds.attrs["status"] == "completed":
        assert int(ds.substeps[-1]) >= 1


@pytest.mark.parametrize("b", [10e-6, 14e-6])
def test_single_row_and_single_filament_tows_fail_with_a_clear_message(b):
    for a in (b, 0.2e-3):
        scene = Scene.paper().replace({"tow.semi_axes": [a, b]})
        with pytest.raises(SceneError, match="two filament layers"):
            solve(scene)
