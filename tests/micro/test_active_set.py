"""The plates' and walls' active set: what lets go early (``solver.release_residual``)."""
import numpy as np
import pytest

from multiscale_tow import Scene, SceneError, solve
from multiscale_tow.micro.solve import _options
from multiscale_tow.sweep.design import Design


def _die_tow(**changes):
    """The default design's base scene (random wavy tow in a die) at 156 filaments, to
    20 % in 10 increments (seed 3)."""
    return Design.default().base.replace(dict({
        "tow.semi_axes": [0.1e-3, 0.03e-3], "tow.seed": 3, "loading.final_strain": 0.2,
        "loading.increments": 10}, **changes))


def test_releasing_near_the_equilibrium_reaches_it_in_fewer_iterations():
    """Letting go of what a plate or wall pulls once the residual is below 1e-2 of the
    force scale (the default), instead of only at convergence, ends at the same
    equilibria on this packing with fewer Newton iterations. (Measured on 8 such
    packings, 104-156 filaments, seeds 0-3: fewer iterations on every one, the same
    forces to 1e-5 of the peak on 6 and to 4e-5 on one; one ended in another
    minimum.)"""
    late = solve(_die_tow(**{"solver.release_residual": 0.0}), progress=False)
    early = solve(_die_tow(), progress=False)
    assert late.attrs["status"] == early.attrs["status"] == "completed"
    assert bool(late.converged.all()) and bool(early.converged.all())
    a, b = late.force.values, early.force.values
    # (measured: 9.2e-8 of the peak, the solver's tolerance is 1e-5 of the force scale)
    assert np.max(np.abs(a - b)) <= 1e-6 * np.max(np.abs(a))
    assert int(early.newton_iterations.sum()) < int(late.newton_iterations.sum())


def test_the_release_residual_is_the_scenes_and_held_to_its_range():
    scene = Scene.paper()
    assert scene.solver.release_residual == 1e-2
    assert _options(scene).release_residual == 1e-2
    assert _options(scene.replace({"solver.release_residual": 0.0})).release_residual == 0.0
    for bad in (-1e-3, 1.5):
        with pytest.raises(SceneError, match="release_residual"):
            scene.replace({"solver.release_residual": bad})
    # at 0 (the solver before the key) a scene's identity text leaves it out
    assert "release_residual" not in scene.replace(
        {"solver.release_residual": 0.0}).to_toml(identity=True)
    assert "release_residual" in scene.to_toml(identity=True)
