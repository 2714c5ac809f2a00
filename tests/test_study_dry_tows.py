"""studies/dry_tows.py: the designs it writes and the table it prints, by hand."""
import math

import pytest

from tests.conftest import load_study


@pytest.mark.parametrize("shape, area_of", [("ellipse", lambda a, b: math.pi * a * b),
                                            ("rectangle", lambda a, b: 4 * a * b)])
def test_the_tow_has_the_area_of_its_filaments_at_vf0_one_half(shape, area_of):
    mod = load_study("dry_tows")
    a, b = mod.semi_axes(1000, shape)
    assert a / b == pytest.approx(4.0, rel=1e-12)
    # 1000 sections of 7 µm at Vf 0.5
    assert area_of(a, b) == pytest.approx(1000 * math.pi * 49e-12 / 4 / 0.5, rel=1e-12)


@pytest.mark.parametrize("kind, shape, lateral", [("ellipse", "ellipse", "free"),
                                                  ("rectangle", "rectangle", "free"),
                                                  ("die", "rectangle", "die")])
def test_each_design_is_a_dry_tow_of_its_kind_over_three_aspect_ratios(kind, shape, lateral):
    from multiscale_tow import packing
    from multiscale_tow.sweep import Design
    mod = load_study("dry_tows")
    design = Design.from_toml_text(mod.design_text(250, kind, 2))
    base = design.base
    assert base.coating.thickness == 0.0
    assert (base.tow.shape, base.loading.lateral) == (shape, lateral)
    assert design.replicates == 2
    assert {k: list(v) for k, v in dict(design.factors).items()} == {
        "aspect_ratio": [3.0, 4.5, 6.0]}
    assert abs(len(packing.filaments(base)) - 250) <= 2


def test_the_table_gives_the_range_the_middle_aspect_and_the_worst_strain():
    mod = load_study("dry_tows")
    point = lambda aspect, err, width, pw: {                         # noqa: E731
        "aspect_ratio": aspect, "micro_standard_error": 0.1, "status": "completed",
        "max_relative_force_error": err, "width_error": width, "pointwise": pw}
    summary = {"ellipse": {1000: [point(3.0, 0.05, 0.01, [0.5, 0.2, 0.1, 0.1, 0.05]),
                                  point(4.5, 0.08, 0.03, [0.4, 0.3, None, 0.1, 0.02])]}}
    text = mod.table(summary)
    assert ("| ellipse | 1000 | 2 | 5.0–8.0 % | 8.0 % | 10.0–10.0 % | 1.00–3.00 % | 50 % "
            "| 30 % | 10 % | 10 % | 5 % |") in text
    failed = {"die": {250: [dict(point(3.0, 0.1, 0.0, [0.1] * 5), status="failed")]}}
    assert "1 meso solves failed" in mod.table(failed)
