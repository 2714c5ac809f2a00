"""The main job on a tiny design: every artefact listed in the index, reused on rerun."""
import re
import subprocess
import sys

from tests.conftest import small_design

TINY = small_design("aspect_ratio = [1.5, 2.0, 3.0]\nfiber_modulus = [230e9, 400e9]")


def test_run_produces_every_artefact_and_reuses_them(tmp_path):
    design = tmp_path / "d.toml"
    design.write_text(TINY)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "multiscale_tow.cli", "run", "--design", str(design),
           "-o", str(out), "--workers", "2", "-q"]
    first = subprocess.run(cmd, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    report = (out / "report.md").read_text()
    links = set(re.findall(r"\]\(([^)]+)\)", report))
    assert {"cube.nc", "law.json", "law.csv", "law.k", "law.inp", "fit_curves.png",
            "fit_cv.png", "sweep_force.png"} <= links
    for name in links:
        assert (out / name).stat().st_size > 0, name
    mtimes = {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.is_file()}
    second = subprocess.run(cmd, capture_output=True, text=True)
    assert second.returncode == 0, second.stderr
    assert "nothing to do" in second.stderr and "reusing" in second.stderr
    for name, t in mtimes.items():
        if name != "report.md":
            assert (out / name).stat().st_mtime_ns == t, name
