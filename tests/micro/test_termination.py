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


def test_factorisers_agree():
    """qdldl's LDLᵀ (the default when installed) and SuperLU (the pure-scipy fallback)
    give the same path: same forces to round-off, same inertia everywhere."""
    base = Scene.paper().replace({"tow.semi_axes": [0.2e-3, 0.05e-3], "tow.symmetry": "full",
                                  "loading.increments": 10})
    a = solve(base.replace({"solver.linear_solver": "qdldl"}))
    b = solve(base.replace({"solver.linear_solver": "superlu"}))
    np.testing.assert_allclose(a.force.values, b.force.values, rtol=1e-9)
    np.testing.assert_array_equal(a.negative_eigenvalues.values, b.negative_eigenvalues.values)
    # the same indefinite matrices: a perturbed literal lattice (no stick stiffness)
    from multiscale_tow.micro.model import build_model
    from multiscale_tow.micro.linalg import Factoriser, inertia
    from multiscale_tow.micro.problem import PlateProblem
    lit = base.replace({"contact.tangential_stiffness_ratio": 0.0})
    model = build_model(lit)
    prob = PlateProblem(model)
    rng = np.random.default_rng(3)
    fac = Factoriser("qdldl")
    for _ in range(3):
        u = (model.X + rng.normal(scale=0.02 * model.d, size=model.X.shape)).ravel()
        prob.set_strain(0.01)
        prob.apply_prescribed(u)
        _, g, K = prob.evaluate(u)
        shift = 1e-9 * prob.stiffness_scale
        ref = inertia(Factoriser._shifted(K, shift))[1]
        solver, nneg = fac(K, shift)
        assert nneg == ref and nneg > 0
        # and both solve the same system: to round-off in its residual, and to what
        # its conditioning allows in the solution (the shifted mechanism has a
        # condition number of 3.7e9: eps × cond = 4e-7; measured differences 8e-8 to
        # 1e-6 of the largest entry, depending on the CPU's BLAS kernels)
        Ks = Factoriser._shifted(K, shift)
        x = solver.solve(g)
        y = inertia(Ks)[0].solve(g)
        for z in (x, y):
            assert np.linalg.norm(Ks @ z - g) <= 1e-7 * np.linalg.norm(g)
        np.testing.assert_allclose(x, y, rtol=0, atol=2e-5 * np.abs(y).max())
