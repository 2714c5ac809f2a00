"""The quarter model is the full model restricted to mirror-symmetric motion."""
import numpy as np
import pytest

from multiscale_tow import Scene, solve


# the square lattice is a mechanism: its symmetric path is unstable (see test_paper)
@pytest.mark.parametrize("law", ["linear", "johnson"])
def test_quarter_reproduces_full_model_on_the_symmetric_path(law):
    base = Scene.paper().replace({"tow.semi_axes": [0.1e-3, 0.05e-3],
                                  "tow.packing": "hexagonal", "contact.law": law, "loading.final_strain": 0.02,
                                  "loading.increments": 8, "solver.method": "newton",
                                  "solver.tolerance": 1e-9,
                                  "output.fields": ["force", "coating", "positions"]})
    quarter = solve(base)
    full = solve(base.replace({"tow.symmetry": "full"}))
    assert bool(quarter.converged.all()) and bool(full.converged.all())
    # the full model stayed on the symmetric path (newton heads for the nearest equilibrium)
    assert float(full.symmetry_deviation.max()) < 1e-9 * 10e-6
    assert full.attrs["filaments_full_tow"] == quarter.attrs["filaments_full_tow"]
    for name in ("force", "max_coating_stress", "width", "stress_yy", "stress_xx", "energy"):
        # absolute floor: a round-off fraction of the largest stress / value
        atol = 1e-9 * float(np.abs(full[name if name != "stress_xx" else "stress_yy"]).max())
        np.testing.assert_allclose(quarter[name].values[1:], full[name].values[1:],
                                   rtol=1e-6, atol=atol, err_msg=name)
    np.testing.assert_array_equal(quarter.contacts.values, full.contacts.values)


def test_full_solution_is_mirror_symmetric_and_reactions_balance():
    scene = Scene.paper().replace({"tow.semi_axes": [0.1e-3, 0.05e-3],
                                   "tow.packing": "hexagonal", "tow.symmetry": "full",
                                   "loading.final_strain": 0.03, "loading.increments": 6,
                                   "output.fields": ["force", "positions"]})
    ds = solve(scene)
    x, y = ds.x.values[-1], ds.y.values[-1]
    pts = np.stack([x, y], 1)
    from scipy.spatial import cKDTree
    for sign in ([-1, 1], [1, -1]):
        dist, _ = cKDTree(pts).query(pts * sign)
        assert dist.max() < 1e-6 * 10e-6
    # top and bottom plates carry the same force (force balance of the tow)
    np.testing.assert_allclose(ds.bottom_force.values[1:], ds.force.values[1:], rtol=1e-6)
    assert float(ds.force[-1]) > 0
