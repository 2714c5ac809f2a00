"""The designs shipped in the package load, and every point of them is a valid scene."""
from pathlib import Path

import pytest

import multiscale_tow
from multiscale_tow.packing import filaments
from multiscale_tow.sweep.design import Design

DATA = Path(multiscale_tow.__file__).parent / "data"
SHIPPED = sorted(DATA.glob("*_design.toml"))


def test_the_package_ships_its_designs():
    names = {p.name for p in SHIPPED}
    assert {"default_design.toml", "lattice_design.toml", "wavy_design.toml",
            "dense_die_design.toml"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_design_points_are_scenes(path):
    design = Design.from_toml(path)
    design.check_points()                     # raises on an impossible point
    points = design.points()
    assert len(points) == len(design.design_points()) * max(design.replicates, 1)
    # the first point's tow can be packed as the file says (packing at its Vf)
    scene = design.scene(points[0])
    x = filaments(scene)
    assert len(x) > 10


def test_the_dense_die_design_is_what_its_comment_says():
    design = Design.from_toml(DATA / "dense_die_design.toml")
    assert design.replicates == 40 and len(design.design_points()) == 8
    scene = design.scene(design.design_points()[0])
    assert scene.tow.volume_fraction == 0.55 and scene.loading.lateral == "die"
    assert 230 <= len(filaments(scene)) <= 270        # "about 250 filaments"
