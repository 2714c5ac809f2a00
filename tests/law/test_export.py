"""Exports: every writer has a reader that gets the numbers back; exact card layout."""
import numpy as np
import pytest

from multiscale_tow.law import fit
from multiscale_tow.law.export import (UNITS, read_abaqus, read_csv, read_lsdyna, table,
                                       write_abaqus, write_csv, write_lsdyna)
from tests.law.test_law import synthetic_cube

AT = {"aspect_ratio": 4.0, "fiber_modulus": 3e11}


@pytest.fixture(scope="module")
def law():
    return fit(synthetic_cube("toll"), model="toll")


@pytest.mark.parametrize("units", list(UNITS))
def test_csv_round_trip(law, tmp_path, units):
    path, side = write_csv(law, tmp_path / "law.csv", AT, units=units, points=11)
    header, e, p = read_csv(path)
    strain, truth = table(law, AT, points=11)
    np.testing.assert_array_equal(e, strain)
    np.testing.assert_allclose(p, truth * UNITS[units][0], rtol=1e-15)
    assert UNITS[units][1] in header and side.exists()


@pytest.mark.parametrize("units", list(UNITS))
def test_lsdyna_round_trip_and_table(law, tmp_path, units):
    ats = [dict(AT, aspect_ratio=v) for v in (2.0, 4.0, 8.0)]
    path = write_lsdyna(law, tmp_path / "law.k", ats, units=units, points=11,
                        vary="aspect_ratio")[0]
    deck = read_lsdyna(path)
    assert sorted(deck["curves"]) == [1001, 1002, 1003]
    for at, lcid in zip(ats, (1001, 1002, 1003)):
        strain, truth = table(law, at, points=11)
        e, p = deck["curves"][lcid]
        np.testing.assert_allclose(e, strain, atol=1e-15)
        np.testing.assert_allclose(p, truth * UNITS[units][0], rtol=1e-11)
    assert deck["tables"][1000] == [(2.0, 1001), (4.0, 1002), (8.0, 1003)]
    assert deck["materials"][0]["lcid"] == 1000


def test_lsdyna_card_layout_is_exact(law, tmp_path):
    path = write_lsdyna(law, tmp_path / "one.k", [AT], points=3, mat057=False)[0]
    lines = path.read_text().splitlines()
    i = lines.index("*DEFINE_CURVE_TITLE")
    card = [ln for ln in lines[i + 2:] if not ln.startswith("$")]
    # card 1: 8 fields of 10 characters
    assert card[0] == ("      1001" "         0" "         1" "         1"
                       "         0" "         0" "         0" "         0")
    # data: two 20-character fields
    assert card[1] == "  0.000000000000E+00  0.000000000000E+00"
    assert all(len(ln) == 40 for ln in card[1:4])
    assert float(card[3][:20]) == pytest.approx(law.validity["strain"]["max"])
    assert all(len(ln) <= 80 for ln in lines)
    assert lines[0] == "*KEYWORD" and lines[-1] == "*END"


@pytest.mark.parametrize("units", ["SI", "mm-s-tonne"])
def test_abaqus_round_trip(law, tmp_path, units):
    path = write_abaqus(law, tmp_path / "law.inp", AT, units=units, points=11)[0]
    out = read_abaqus(path)
    assert out["keywords"][0] == "*MATERIAL, NAME=TOW"
    assert out["keywords"][1].startswith("*HYPERFOAM") and "TEST DATA INPUT" in out["keywords"][1]
    strain, truth = table(law, AT, points=11)
    data = out["uniaxial"]
    np.testing.assert_allclose(data[:, 1], -strain[1:], rtol=1e-12)     # compression < 0
    np.testing.assert_allclose(data[:, 0], -truth[1:] * UNITS[units][0], rtol=1e-12)
    n_const = int(next(k for k in out["keywords"] if k.startswith("*USER MATERIAL"))
                  .split("=")[1])
    assert len(out["constants"]) == n_const and out["depvar"] == 1
    # data lines carry numbers only; parameters live on keyword lines
    body = [ln for ln in path.read_text().splitlines() if not ln.startswith("*")]
    assert all("=" not in ln for ln in body)
    assert all(len(ln.split(",")) <= 8 for ln in body)
    # the constants reproduce the law: log parameters at the factors
    th = np.exp(out["constants"][:2])
    vf0 = law._vf0(1, AT)[0]
    p_uel = th[0] * vf0 ** th[1] * ((1 - strain) ** (-th[1]) - 1)
    np.testing.assert_allclose(p_uel, truth, rtol=1e-10)


def test_lsdyna_deck_is_read_by_an_independent_parser(law, tmp_path):
    dyna = pytest.importorskip("ansys.dyna.core")
    ats = [dict(AT, aspect_ratio=v) for v in (2.0, 8.0)]
    path = write_lsdyna(law, tmp_path / "law.k", ats, units="mm-s-tonne", points=11,
                        vary="aspect_ratio")[0]
    deck = dyna.Deck()
    deck.loads(path.read_text())
    kws = list(deck.all_keywords)
    kinds = [type(k).__name__ for k in kws]
    assert kinds == ["DefineTable2D", "DefineCurve", "DefineCurve", "MatLowDensityFoam"]
    for kw, at in zip(kws[1:3], ats):
        strain, truth = table(law, at, points=11)
        np.testing.assert_allclose(kw.curves["a1"].values, strain, atol=1e-15)
        np.testing.assert_allclose(kw.curves["o1"].values, truth * 1e-6, rtol=1e-11)
    assert int(kws[0].tbid) == 1000 and int(kws[-1].lcid) == 1000
