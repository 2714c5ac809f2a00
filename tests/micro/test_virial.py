"""The tow-averaged Love-Weber stress balances the plates exactly.

By equilibrium, the integral of the stress over a body equals the moment of the
external forces on it: ∫σ_yy dA = Σ y_c F_y over the plate contacts. The plates push
with F (per metre) at y = top and y = bottom, so ∫σ_yy dA = −F (top − bottom) = −F T,
the contact points being on the plates (the plate-contact branch of the Love-Weber
sum). Without that branch the sum ends at the centres of the filaments touching the
plates and gives −F (T − d): the ``stress`` target was biased by (T − d)/T.

The envelope area A of ``stress_yy`` is read back from ``volume_fraction``
(N π d²/4 / A), so the check does not depend on the envelope's shape.
"""
import warnings

import numpy as np
import pytest

from multiscale_tow import Scene, solve
from multiscale_tow.micro.model import build_model


def _integral_and_moment(scene):
    model = build_model(scene)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = solve(scene, model=model)
    assert ds.attrs["status"] == "completed" and bool(ds.converged.all())
    d = scene.tow.fiber_diameter
    area = model.full_count * np.pi * d * d / 4 / ds.volume_fraction.values
    integral = ds.stress_yy.values * area                 # ∫σ_yy dA [N]
    moment = -ds.force.values * ds.thickness.values       # −F T [N]
    return ds, integral[1:], moment[1:]


@pytest.mark.parametrize("case", ["paper quarter", "random full tow", "random tow in a die"])
def test_tow_averaged_stress_times_area_is_minus_force_times_thickness(case):
    if case == "paper quarter":
        scene = Scene.paper().replace({"loading.increments": 5})
    else:
        scene = Scene.paper().replace({
            "tow.packing": "random", "tow.symmetry": "full", "tow.volume_fraction": 0.6,
            "tow.semi_axes": [0.2e-3, 0.1e-3], "tow.seed": 3,
            "loading.final_strain": 0.03, "loading.increments": 5})
        if case.endswith("die"):      # frictionless side walls push along x only
            scene = scene.replace({"loading.lateral": "die"})
    # the identity holds at equilibrium: to the residual's tolerance (at the default
    # 1e-5 of the force scale the die's random tow balanced to 1.7e-6), so the check
    # is made on a tight one
    scene = scene.replace({"solver.tolerance": 1e-8})
    ds, integral, moment = _integral_and_moment(scene)
    assert (moment < 0).all()
    np.testing.assert_allclose(integral, moment, rtol=1e-6)
    # the old sum (without the plate branch) is off by far more: d / T per cent-ish
    d = scene.tow.fiber_diameter
    biased = moment * (ds.thickness.values[1:] - d) / ds.thickness.values[1:]
    assert np.all(np.abs(biased - moment) > 1e3 * 1e-6 * np.abs(moment))
