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


def _tree_pairs(x, dia):
    """The pairs at most ``dia`` apart from a fresh k-d tree, in lexicographic order."""
    p = cKDTree(x).query_pairs(dia, output_type="ndarray").reshape(-1, 2)
    p = p[np.lexsort((p[:, 1], p[:, 0]))]
    r = x[p[:, 1]] - x[p[:, 0]]
    return p, r, np.linalg.norm(r, axis=1)


def test_the_packers_verlet_list_finds_what_a_fresh_tree_finds():
    rng = np.random.default_rng(7)
    x = rng.uniform(0, 30 * D, size=(400, 2))
    near = packing._NearPairs(1.1 * D, skin=0.25 * D)
    rebuilt = 0
    for step in range(40):
        # small moves (the list is kept) and, now and then, one past half the skin
        x += rng.normal(scale=(0.3 if step % 7 == 6 else 0.01) * D, size=x.shape)
        at = near.at
        dia = D * (0.8 + 0.3 * rng.uniform())
        got = near(x, dia)
        rebuilt += near.at is not at
        for a, b in zip(got, _tree_pairs(x, dia)):
            np.testing.assert_array_equal(a, b)
    assert 5 <= rebuilt < 40          # both paths were taken
    with pytest.raises(ValueError):
        near(x, 1.2 * D)


def test_the_packers_verlet_list_sees_a_diagonal_approach():
    """Two centres moving diagonally towards each other, each by 0.45 skins in x and in
    y (less than half the skin per component, more in length), close 1.27 skins: the
    list is rebuilt and their pair found (the largest component as the bound kept it,
    and missed the pair)."""
    skin, radius = 0.25 * D, 1.1 * D
    x = np.array([[0.0, 0.0], [1.0, 1.0]]) * (radius + 1.05 * skin) / np.sqrt(2)
    x = np.vstack([x, [[50 * D, 0.0], [0.0, 50 * D]]])
    near = packing._NearPairs(radius, skin)
    assert len(near(x, radius)[0]) == 0
    step = 0.45 * skin * np.array([1.0, 1.0])
    x[0] += step
    x[1] -= step
    pairs, _, s = near(x, radius)
    np.testing.assert_array_equal(pairs, [[0, 1]])
    assert s[0] < radius


@pytest.mark.parametrize("case", [(0.25e-3, 0.06e-3, 0.6, 3, False), (0.2e-3, 0.1e-3, 0.7, 1, True)])
def test_the_packer_is_the_plain_relaxation_with_a_tree_each_sweep(monkeypatch, case):
    a, b, vf, seed, quarter = case
    fast = packing.random(a, b, 7e-6, vf, seed=seed, quarter=quarter)
    monkeypatch.setattr(packing, "_NearPairs", lambda radius, skin: _tree_pairs)
    np.testing.assert_array_equal(fast, packing.random(a, b, 7e-6, vf, seed=seed,
                                                       quarter=quarter))


@pytest.mark.parametrize("x", [
    [[0.0, 0.0], [1.02, 0.0], [0.0, 1.5]],
    [[0.0, 0.0], [0.0, 1.5], [1.02, 0.0]],
    [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
    [[0.0, 0.0], [1.0, 0.0], [0.5, 0.8], [1.5, 0.8]],
    [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, 2.0]],
])
def test_the_outline_of_a_few_filaments_is_their_hull_counter_clockwise(x):
    """3–5 filaments off one line (a tow given by a file): qhull's point at infinity
    must not enter the outline, which is the convex hull, counter-clockwise."""
    from scipy.spatial import ConvexHull
    x = 1e-5 * np.array(x)
    loop = packing.boundary_loop(x, 1e-5)
    assert sorted(loop) == sorted(ConvexHull(x).vertices)
    p = x[loop]
    area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    assert area > 0


@pytest.mark.parametrize("h", [-0.2, 0.1, 0.3, 0.45])
def test_the_covered_fraction_of_a_cut_disc_is_its_circular_segment(h):
    """A unit disc cut by a window edge at a distance h from its centre covers the
    segment r² acos(h/r) − h √(r² − h²), whichever edge (x or y) cuts it."""
    import math
    r = 0.5
    segment = r * r * math.acos(h / r) - h * math.sqrt(r * r - h * h)
    area = 2 * (2 - h)
    by_y = packing.covered_fraction([[0.0, 0.0]], 1.0, (-1, h), (1, 2)) * area
    by_x = packing.covered_fraction([[0.0, 0.0]], 1.0, (h, -1), (2, 1)) * area
    assert by_y == pytest.approx(segment, rel=5e-5)
    assert by_x == pytest.approx(segment, rel=1e-5)


def test_the_covered_fraction_of_a_square_lattice_is_its_volume_fraction():
    """Whole periods of a square lattice of pitch p cover π d² / (4 p²) of a window,
    wherever the window's edges cut the discs (here through their centres)."""
    p = 1.3
    g = np.arange(-5, 6) * p
    x = np.array([(a, b) for a in g for b in g])
    got = packing.covered_fraction(x, 1.0, (-2 * p, -3 * p), (2 * p, p))
    assert got == pytest.approx(np.pi / (4 * p * p), rel=1e-6)


def test_a_random_bed_between_walls_is_denser_inside_than_on_average():
    """The packer keeps centres d/2 from the walls of a rectangle: the bed's interior
    (3 d inside them) is denser than its nominal volume fraction."""
    d, a, b = 7e-6, 0.2e-3, 0.05e-3
    x = packing.random(a, b, d, 0.5, seed=0, quarter=False, shape="rectangle")
    nominal = packing.covered_fraction(x, d, (-a, -b), (a, b))
    assert nominal == pytest.approx(len(x) * np.pi * d * d / 4 / (4 * a * b), rel=1e-9)
    inside = packing.covered_fraction(x, d, (-a + 3 * d, -b + 3 * d), (a - 3 * d, b - 3 * d))
    assert inside > 1.03 * nominal


def test_the_covered_fraction_refuses_an_empty_window():
    with pytest.raises(ValueError, match="upper > lower"):
        packing.covered_fraction([[0.0, 0.0]], 1.0, (0, 0), (0, 1))
