"""Every study script runs top to bottom in its reduced setting and saves its figures."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

STUDIES = Path(__file__).resolve().parents[1] / "studies"


@pytest.mark.parametrize("name, figures", [
    ("paper_reproduction", ["fig4_cross_section.png", "fig5_force.png", "variants.png"]),
    ("design_sweep", ["factors.png"]),
    ("law_and_check", ["fit_curves.png", "fit_cv.png", "law.k"]),
    ("performance", ["scaling.png"]),
])
def test_study_runs_in_reduced_setting(tmp_path, name, figures):
    env = dict(os.environ, STUDY_REDUCED="1", STUDY_OUT=str(tmp_path))
    res = subprocess.run([sys.executable, str(STUDIES / f"{name}.py")], env=env,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    for f in figures:
        assert (tmp_path / name / f).stat().st_size > 500, f
