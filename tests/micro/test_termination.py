import pytest
"""Early termination and coating rupture: recorded, and the run says why it stopped."""
import numpy as np

from multiscale_tow import Scene, solve

SMALL = {"tow.semi_axes": [0.2e-3, 0.05e-3], "loading.increments": 20}


def test_stop_at_force_stops_once_reached():
    full = solve(Scene.paper().replace(SMALL))
    target = float(full.force[8])
    ds = solve(Scene.paper().replace(dict(SMALL, **{"loading.stop_at_force": target})))
    assert ds.attrs["status"] == "stopped" and "stop_at_force" in ds.attrs["message"]
    done = ds.converged.values == 1
    assert done.sum() == 9 and np.isnan(ds.force.values[~done]).all()
    np.testing.assert_allclose(ds.force.values[done], full.force.values[:9])


def test_coating_rupture_strain_is_recorded_and_stops_the_run():
    free = solve(Scene.paper().replace(SMALL))
    strength = 0.5 * float(free.max_coating_stress[-1])
    k = int(np.argmax(free.max_coating_stress.values > strength))
    e, c = free.strain.values, free.max_coating_stress.values
    # the strength is reached between increments k − 1 and k: linear interpolation
    first = e[k - 1] + (strength - c[k - 1]) / (c[k] - c[k - 1]) * (e[k] - e[k - 1])
    ds = solve(Scene.paper().replace(dict(SMALL, **{"coating.strength": strength})))
    assert ds.attrs["coating_rupture_strain"] == pytest.approx(first, rel=1e-9)
    assert e[k - 1] < ds.attrs["coating_rupture_strain"] <= e[k]
    assert ds.attrs["status"] == "stopped" and "ruptured" in ds.attrs["message"]


def test_broken_rods_are_removed_and_the_run_goes_on():
    free = solve(Scene.paper().replace(SMALL))
    strength = 0.5 * float(free.max_coating_stress[-1])
    ds = solve(Scene.paper().replace(dict(SMALL, **{"coating.strength": strength,
                                                    "coating.on_rupture": "break"})))
    assert ds.attrs["status"] == "completed" and bool(ds.converged.all())
    rods = ds.coating_rods.values
    assert rods[-1] < rods[0] and (np.diff(rods) <= 0).all()
    # the remaining rods all stay below the strength
    assert (ds.max_coating_stress.values <= strength * (1 + 1e-9)).all()


def test_stop_at_coating_stress_records_why():
    free = solve(Scene.paper().replace(SMALL))
    limit = float(free.max_coating_stress[12])
    ds = solve(Scene.paper().replace(dict(SMALL, **{"loading.stop_at_coating_stress": limit})))
    assert ds.attrs["status"] == "stopped" and "stop_at_coating_stress" in ds.attrs["message"]
    assert int(ds.converged.sum()) == 13
