import pytest

from multiscale_tow.sweep.design import Design


@pytest.fixture(scope="module")
def small_random_tow():
    """The default design's physics (random wavy AS4 tow in a die, 1 % steps) on a
    62-filament tow; with seed 3 Newton's method meets a saddle at increment 13."""
    design = Design.default()
    scene = design.scene(design.design_points()[3])
    return scene.replace({"tow.semi_axes": [0.06e-3, 0.02e-3], "tow.seed": 3,
                          "loading.increments": 25, "loading.final_strain": 0.25})
