"""studies/stress_matrix.py: its cases and scenes, friction and its refusal."""
import pytest

from tests.conftest import load_study


def test_cases_cover_the_issue_ranges_and_friction_reaches_the_scene():
    mod = load_study("stress_matrix")
    todo = mod.cases(120)
    assert len(todo) == 120
    assert {c["symmetry"] for c in todo} == {"quarter", "full"}
    assert min(c["volume_fraction"] for c in todo) == 0.45
    assert max(c["volume_fraction"] for c in todo) == 0.70
    assert {c["final_strain"] for c in todo} == {0.05, 0.2}
    assert mod.scene_of(todo[0]).contact.friction == 0.0
    rough = mod.scene_of(dict(todo[0], friction=0.2))
    assert rough.contact.friction == 0.2 and rough.contact.law == "wavy"


def test_a_bad_friction_is_refused_in_one_line(capsys):
    mod = load_study("stress_matrix")
    with pytest.raises(SystemExit) as exc:
        mod.main(["--friction", "-1", "--cases", "1", "--out", "unused.json"])
    assert exc.value.code == 2
    assert "contact.friction" in capsys.readouterr().err
