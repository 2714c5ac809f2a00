"""studies/bench_peers.py: the plain scipy descent finds the project's equilibria where
the packing has only one to go to, and the table says what each code did."""
import math

import numpy as np
import pytest

from tests.conftest import load_study


@pytest.fixture(scope="module")
def runs():
    mod = load_study("bench_peers")
    scene = mod.cell_size.die(40, 0).replace({"loading.final_strain": 0.03,
                                              "loading.increments": 3})
    return mod, mod.this_code(scene), mod.scipy_descent(scene)


def test_bounds_and_kinematic_contact_give_the_same_plate_force(runs):
    # two independent descents of one energy: L-BFGS-B with the plates and walls as
    # bounds, Newton with the kinematic active set; at 1-3 % strain a 40-filament bed
    # has one equilibrium near its start, so both must find it
    _, this, scipy = runs
    assert this["complete"] and scipy["complete"]
    assert scipy["strain"] == pytest.approx(this["strain"], abs=1e-12)
    # L-BFGS-B's line search stalls on the energy's round-off before the project's
    # test (1e-5 of the largest force) passes everywhere: measured 4.0e-4, 9.8e-5 and
    # 4.1e-5 at 1 / 2 / 3 %; the residual is a loose filament's, the plate force is
    # within 3.5e-5 of Newton's
    assert max(scipy["residual"]) <= 1e-3
    f_this, f_scipy = np.array(this["force"][1:]), np.array(scipy["force"][1:])
    assert np.all(f_this > 0.1)
    np.testing.assert_allclose(f_scipy, f_this, rtol=1e-4)


def test_a_time_limit_stops_the_descent_and_says_how_far_it_got():
    mod = load_study("bench_peers")
    scene = mod.cell_size.die(40, 0).replace({"loading.final_strain": 0.03,
                                              "loading.increments": 3})
    out = mod.scipy_descent(scene, time_limit=0.0)
    assert not out["complete"] and out["strain"] == [0.0]


def test_the_table_gives_each_case_and_the_seed_mean(runs):
    mod, this, scipy = runs
    row = {"filaments": 40, "seed": 0, "this": this, "scipy": scipy}
    short = dict(scipy, strain=scipy["strain"][:2], force=scipy["force"][:2],
                 complete=False)
    text = mod.table([row, dict(row, seed=1, scipy=short)])
    lines = text.splitlines()
    assert len(lines) == 5
    assert "(to 1%)" in lines[3]
    # strains neither run reached show as –, never as a number
    assert "nan" not in text
    assert lines[4].startswith("| 40 | mean of 2 |")
    assert lines[2].count("–") == 2 * len([e for e in mod.STRAINS if e > 0.03])


def test_only_a_full_tow_in_a_die_is_accepted():
    mod = load_study("bench_peers")
    with pytest.raises(ValueError, match="die"):
        mod.scipy_descent(mod.cell_size.cell(40, 0))
    assert math.isnan(mod._at({"strain": [0.0, 0.01], "force": [0.0, 1.0]}, 0.05))
