"""studies/cell_size.py: the die tow without its belt, its interior Vf0 and the table's
ratios, checked against the rows by hand."""
import json
import math

import pytest

from tests.conftest import load_study


def _row(kind, n, seed, p, vf=None):
    row = {"kind": kind, "target": n, "seed": seed, "status": "completed", "wall_s": 1.0,
           "pressure_kPa": {f"{e:.2f}": v for e, v in zip((0.05, 0.10, 0.20, 0.30), p)}}
    if vf is not None:
        row["interior_vf0"] = vf
    return row


def test_the_table_gives_each_kind_its_ratio_to_the_next():
    mod = load_study("cell_size")
    rows = [_row("cell", 250, 0, [1, 2, 4, 8]), _row("cell", 250, 1, [3, 2, 4, 8]),
            _row("dry", 250, 0, [4, 4, 4, 4], 0.56), _row("dry", 250, 1, [4, 4, 4, 4], 0.58),
            _row("die", 250, 0, [8, 8, 8, 80], 0.56), _row("die", 250, 1, [8, 8, 8, 40], 0.58)]
    text = mod.table(rows)
    # the wall layer by hand: b = 34.68 µm, (1 - 0.5 / 0.57) * 0.8 b / 7 µm = 0.487
    assert "| dry | 250 | 2 | 4 ± 0 % | 4 ± 0 % | 4 ± 0 % | 4 ± 0 % | 0.570 | 0.49 |" in text
    assert "| cell | 250 | 2 | 2 ± 71 % | 2 ± 0 % | 4 ± 0 % | 8 ± 0 % | – | – | – |" in text
    assert "dry / cell at 250 (walls and plates): 5% 2.00, 10% 2.00, 20% 1.00, 30% 0.50" in text
    assert "die / dry at 250 (belt): 5% 2.00, 10% 2.00, 20% 2.00, 30% 15.00" in text
    assert "die / cell at 250 (walls, plates and belt): 5% 4.00" in text


def test_the_dry_tow_is_the_die_tow_without_its_belt_on_the_same_packing(tmp_path):
    mod = load_study("cell_size")
    die, dry = mod.die(250, 3), mod.dry(250, 3)
    assert die.coating.thickness == 0.5e-6 and dry.coating.thickness == 0.0
    assert die.replace({"coating.thickness": 0.0}).to_dict() == dry.to_dict()
    # the interior is measured on the packing, not assumed: 2 diameters inside the walls
    # the bed is denser than its nominal 0.5 (the walls leave a sparse layer)
    vf = mod.interior_vf0(dry)
    assert 0.52 < vf < 0.62


def test_a_small_run_writes_rows_with_the_interior_of_the_die_tows(tmp_path):
    mod = load_study("cell_size")
    out = tmp_path / "rows.json"
    mod.main(["--sizes", "250", "--seeds", "1", "--kinds", "die", "dry", "--out", str(out)])
    rows = json.loads(out.read_text())
    assert [r["kind"] for r in rows] == ["die", "dry"]
    assert all(r["status"] == "completed" and r["converged"] == 31 for r in rows)
    assert rows[0]["interior_vf0"] == rows[1]["interior_vf0"]
    # at the end the interior is at least as dense as the whole (0.5 / 0.7)
    assert all(r["interior_vf_end"] > 0.5 / 0.7 for r in rows)
    assert math.isfinite(rows[1]["pressure_kPa"]["0.30"])
    # the belt only adds: tension-only rods on the same packing
    assert rows[0]["pressure_kPa"]["0.30"] >= rows[1]["pressure_kPa"]["0.30"]


def test_the_belt_figure_is_drawn(tmp_path):
    pytest.importorskip("matplotlib")
    mod = load_study("cell_size")
    path = tmp_path / "belt.png"
    mod.belt_figure(path, n=100)
    assert path.stat().st_size > 10_000


def test_one_seed_has_a_mean_and_no_scatter():
    mod = load_study("cell_size")
    text = mod.table([_row("cell", 16000, 0, [0.3, 0.9, 7.0, 140.0]),
                      _row("cell", 4000, 0, [0.29, 0.88, 7.25, 144.0]),
                      _row("cell", 4000, 1, [0.29, 0.88, 7.25, 144.0])])
    assert "nan" not in text
    assert "| cell | 16000 | 1 | 0.3 | 0.9 | 7 | 140 | – | – | – |" in text
    # the mean's move from 4,000 to 16,000, by hand: 0.3 / 0.29 - 1 = 3.4 %
    assert "cell mean 4000 -> 16000: 5% 3.4 %, 10% 2.3 %, 20% 3.4 %, 30% 2.8 %" in text
