"""studies/path_sensitivity.py: the replicate-mean spread, checked by hand."""
import math

from tests.conftest import load_study


def _module():
    return load_study("path_sensitivity")


def _row(base, variant, status="completed"):
    return {"curves": {"base": base, "more increments": variant},
            "status": {"base": "completed", "more increments": status}}


def test_mean_spread_is_the_variant_mean_against_the_base_mean():
    mod = _module()
    # each packing moves by 0.3 and -0.1 at the last strain (15 % and 2.5 % of its own
    # peak); the means move by 0.1 of a mean peak of 3
    rows = [_row([0.0, 1.0, 2.0], [0.0, 1.0, 2.3]), _row([0.0, 2.0, 4.0], [0.0, 2.0, 3.9])]
    assert math.isclose(mod.mean_spread(rows), 0.1 / 3.0, rel_tol=1e-12)
    # opposite moves cancel in the mean
    rows = [_row([0.0, 1.0, 2.0], [0.0, 1.0, 2.2]), _row([0.0, 1.0, 2.0], [0.0, 1.0, 1.8])]
    assert mod.mean_spread(rows) < 1e-12


def test_a_failed_run_makes_the_spread_infinite():
    mod = _module()
    rows = [_row([0.0, 1.0], [0.0, 1.0]), _row([0.0, 1.0], [0.0, 1.0], status="failed")]
    assert mod.mean_spread(rows) == float("inf")
