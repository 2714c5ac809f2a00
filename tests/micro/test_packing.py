"""Packings: counts, non-overlap, target volume fraction, reproducibility, outline."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from multiscale_tow import Scene, SceneError, packing, solve

D = 10e-6


def test_paper_quarter_has_640_filaments_on_the_planes():
    q = packing.square(0.8e-3, 0.1e-3, D, quarter=True)
    assert len(q) == 640
    full, owner, sign = packing.mirror(q, D)
    assert len(full) == len(packing.square(0.8e-3, 0.1e-3, D, quarter=False)) == 2381


@pytest.mark.parametrize("vf", [0.5, 0.6, 0.65])
def test_random_packing_reaches_its_volume_fraction_without_overlap(vf):
    a, b = 0.4e-3, 0.1e-3
    x = packing.random(a, b, D, vf, seed=3, quarter=False)
    dist, _ = cKDTree(x).query(x, k=2)
    assert dist[:, 1].min() >= D
    assert len(x) * np.pi * D ** 2 / 4 / (np.pi * a * b) == pytest.approx(vf, rel=0.01)
    assert np.all((x[:, 0] / (a - D / 2)) ** 2 + (x[:, 1] / (b - D / 2)) ** 2 <= 1 + 1e-9)
    again = packing.random(a, b, D, vf, seed=3, quarter=False)
    np.testing.assert_array_equal(x, again)
    assert not np.array_equal(x, packing.random(a, b, D, vf, seed=4, quarter=False))


def test_quarter_random_packing_keeps_clear_of_the_mirror_images():
    x = packing.random(0.3e-3, 0.1e-3, D, 0.6, seed=0, quarter=True)
    full, _, _ = packing.mirror(x, D)
    dist, _ = cKDTree(full).query(full, k=2)
    assert dist[:, 1].min() >= D


@pytest.mark.parametrize("aspect", [1.0, 2.0, 8.0, 20.0, 50.0])
@pytest.mark.parametrize("kind", ["square", "hexagonal"])
def test_outline_is_found_for_every_aspect_ratio(aspect, kind):
    b = 0.05e-3 if aspect < 20 else 0.02e-3
    a = aspect * b
    x = getattr(packing, kind)(a, b, D, quarter=False)
    loop = packing.boundary_loop(x, D)
    # every filament of the convex hull is on the belt, consecutive belt filaments
    # are neighbours (at most one lattice diagonal apart)
    from scipy.spatial import ConvexHull
    if len(x) > 3 and np.linalg.matrix_rank(x - x.mean(0)) == 2:
        assert set(ConvexHull(x).vertices) <= set(loop)
    step = np.linalg.norm(x[loop] - x[np.roll(loop, -1)], axis=1)
    assert step.max() <= 2.01 * D


def test_random_tow_compresses_with_every_increment_converged():
    scene = Scene.paper().replace({"tow.packing": "random", "tow.symmetry": "full",
                                   "tow.semi_axes": [0.3e-3, 0.1e-3],
                                   "loading.increments": 10})
    ds = solve(scene)
    assert ds.attrs["status"] == "completed" and bool(ds.converged.all())
    assert (np.diff(ds.force.values) > 0).all()


def test_volume_fraction_beyond_the_packer_is_refused():
    with pytest.raises(SceneError, match="volume_fraction"):
        Scene.paper().replace({"tow.packing": "random", "tow.volume_fraction": 0.78})
