"""A quasi-static path passes only through stable equilibria.

Newton's method converges to the nearest equilibrium, a saddle of the energy as
readily as a minimum; energy descent goes to minima. On a disordered packing a
Newton solve that lands on a saddle (negative eigenvalues of the tangent on the free
dofs) hands the increment to descent from the last stable state, recorded in
``method_switches``. Both methods then follow the same path: the stable one.
"""
import warnings

import numpy as np

from multiscale_tow.micro.solve import solve


def test_newton_leaves_a_saddle_for_descent_and_both_methods_agree(small_random_tow):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        newton = solve(small_random_tow.replace({"solver.method": "newton"}))
        descent = solve(small_random_tow.replace({"solver.method": "minimise"}))
    for ds in (newton, descent):
        assert ds.attrs["status"] == "completed"
        assert (ds.negative_eigenvalues.values == 0).all()   # every state a minimum
    switches = newton.attrs["method_switches"].split(",")
    assert switches and switches[0].endswith(":minimise")
    assert descent.attrs["method_switches"] == ""
    f_n, f_d = newton.force.values, descent.force.values
    assert np.max(np.abs(f_n - f_d)) < 1e-4 * np.max(f_d)


def test_a_lattice_keeps_its_saddles_visible():
    # the paper's literal square lattice is a mechanism: Newton's method converges to
    # saddles there, and they stay in the result (first_unstable_strain) instead of
    # being hidden by another method
    from multiscale_tow.scene import Scene
    scene = Scene.paper().replace({"tow.semi_axes": [0.2e-3, 0.05e-3],
                                   "contact.tangential_stiffness_ratio": 0.0,
                                   "loading.increments": 10})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = solve(scene)
    done = ds.converged.values == 1
    assert (ds.negative_eigenvalues.values[done] > 0).any()
    assert ds.attrs["first_unstable_strain"] > 0
    assert ds.attrs["method_switches"] == ""
