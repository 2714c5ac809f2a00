"""Pieces of the main job checked against hand calculations: the nonlinearity ratio of
the report, and the material law's target (core stress, or the pressure in a die)."""
import numpy as np
import pytest
import xarray as xr

from multiscale_tow import Scene
from multiscale_tow.pipeline import material_target, nonlinearity


def _cube(p_of_strain, replicates=None, width0=2e-3):
    strain = np.linspace(0.0, 0.1, 21)
    ar = np.array([2.0, 4.0])
    p = np.stack([k * p_of_strain(strain) for k in (1.0, 3.0)])     # (aspect, strain)
    dims = ("aspect_ratio", "strain")
    coords = {"aspect_ratio": ar, "strain": strain}
    if replicates is not None:
        # replicate r scales the point's curve by replicates[r]: the mean scales by
        # their mean, which the ratio does not see
        p = p[:, None, :] * np.asarray(replicates)[None, :, None]
        dims = ("aspect_ratio", "replicate", "strain")
        coords["replicate"] = np.arange(len(replicates))
    shape = p.shape
    return xr.Dataset({"force": (dims, p * width0),
                       "width": (dims, np.full(shape, width0) * (1 + 0.05 * strain)),
                       "converged": (dims, np.ones(shape, np.int8)),
                       "volume_fraction": (dims, 0.5 / (1 - np.broadcast_to(strain, shape))),
                       "status": (dims[:-1], np.ones(shape[:-1], np.int8))}, coords=coords)


def test_a_straight_line_has_ratio_one_and_a_parabola_nine():
    lin = nonlinearity(_cube(lambda e: 1e6 * e))
    assert lin["points"] == 2 and lin["median"] == pytest.approx(1.0, rel=1e-12)
    # p = e²: (0.05² − 0.04²) / (0.01² − 0) = 9, on the initial width (not the current)
    par = nonlinearity(_cube(lambda e: 1e8 * e * e))
    assert par["median"] == pytest.approx(9.0, rel=1e-9)
    assert par["min"] == pytest.approx(9.0, rel=1e-9) and par["max"] == pytest.approx(9.0, rel=1e-9)


def test_the_ratio_is_taken_of_the_replicate_mean():
    # replicate curves e² and e³ (scaled): the ratio of their mean, not the mean ratio
    strain = np.linspace(0.0, 0.1, 21)
    c = _cube(lambda e: e * e, replicates=[1.0, 1.0])
    c["force"][:, 1, :] = (strain ** 3 * 100) * 2e-3 * np.array([1.0, 3.0])[:, None]
    mean = lambda e: 0.5 * (e * e + 100 * e ** 3)                       # noqa: E731
    expected = (mean(0.05) - mean(0.04)) / (mean(0.01) - mean(0.0))
    assert nonlinearity(c)["median"] == pytest.approx(expected, rel=1e-9)


def test_a_cube_short_of_five_percent_has_no_ratio():
    c = _cube(lambda e: e).sel(strain=slice(0, 0.04))
    assert nonlinearity(c) == {"points": 0, "median": None, "min": None, "max": None}


def test_the_material_law_of_a_die_is_its_pressure():
    free = xr.Dataset(attrs={"base_scene": Scene.paper().to_toml()})
    die = xr.Dataset(attrs={"base_scene": Scene.paper().replace(
        {"loading.lateral": "die"}).to_toml()})
    assert material_target(free) == "core" and material_target(die) == "pressure"
