"""The main job on a tiny design: every artefact listed in the index, reused on rerun."""
import re
import subprocess
import sys

from tests.conftest import rerun_reuses, small_design

TINY = small_design("aspect_ratio = [1.5, 2.0, 3.0]\nfiber_modulus = [230e9, 400e9]")


def test_run_produces_every_artefact_and_reuses_them(tmp_path, design_file):
    design = design_file(text=TINY)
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
    # free sides: the core law is checked as it is, with no whole-tow factor
    import xarray as xr
    with xr.open_dataset(out / "check.nc") as chk:
        assert chk.attrs["lateral"] == "free" and int(chk.attrs["identified"]) == 0
        assert bool((chk.material_factor == 1).all())
    assert "the core law is the material as it is" in report
    rerun_reuses(cmd, out, "nothing to do", "reusing")


def _mtimes(out):
    return {p.name: p.stat().st_mtime_ns for p in out.iterdir() if p.is_file()}


def test_run_reuses_work_only_of_the_same_fingerprint_and_complete_stages(
        tmp_path, monkeypatch):
    """Laws, exports and the check are reused only when made from the design's
    fingerprint (factors, scene, package version, input files); an upgrade is refused
    under the old parts unless forced, and then nothing stale is kept."""
    import json

    import pytest

    import multiscale_tow._version
    from multiscale_tow.law import Law
    from multiscale_tow.pipeline import run_pipeline
    from multiscale_tow.sweep import Design, SweepError
    design = Design.from_toml_text(TINY)
    out = tmp_path / "out"
    run_pipeline(design, out, workers=2, progress=False)
    stamps = json.loads((out / ".reuse.json").read_text())
    assert stamps["exports"]["design_fingerprint"] == design.fingerprint
    assert Law.from_json(out / "law.json").provenance["design_fingerprint"] \
        == design.fingerprint
    before, old = _mtimes(out), design.fingerprint
    # an interrupted export stage (its stamp missing): exports redone, laws reused
    del stamps["exports"]
    (out / ".reuse.json").write_text(json.dumps(stamps))
    run_pipeline(design, out, workers=2, progress=False)
    after = _mtimes(out)
    assert after["law.json"] == before["law.json"]
    assert after["check.nc"] == before["check.nc"]
    assert after["law.k"] != before["law.k"] and after["law.csv"] != before["law.csv"]
    # a law made by an older fitting method (another FIT_REVISION) is fitted again,
    # and its exports and check are made again with it; the cube is kept
    law_json = json.loads((out / "law.json").read_text())
    assert law_json["provenance"]["fit_revision"] >= 2
    law_json["provenance"]["fit_revision"] = 1
    (out / "law.json").write_text(json.dumps(law_json))
    run_pipeline(design, out, workers=2, progress=False)
    refit = _mtimes(out)
    assert refit["cube.nc"] == after["cube.nc"]
    for name in ("law.json", "law.k", "check.nc"):
        assert refit[name] != after[name], name
    after = refit
    # an upgrade: the old parts are refused, with the reason; --force redoes everything
    monkeypatch.setattr(multiscale_tow._version, "__version__", "99.0")
    new = Design.from_toml_text(TINY)
    assert new.fingerprint != old
    with pytest.raises(SweepError, match=r"-> 99.0.*--force"):
        run_pipeline(new, out, workers=2, progress=False)
    run_pipeline(new, out, workers=2, progress=False, force=True)
    forced = _mtimes(out)
    for name in ("cube.nc", "law.json", "material.json", "law.k", "check.nc"):
        assert forced[name] != after[name], name
    for name in ("law.json", "material.json"):
        assert Law.from_json(out / name).provenance["design_fingerprint"] \
            == new.fingerprint
    assert json.loads((out / ".reuse.json").read_text())["check"]["design_fingerprint"] \
        == new.fingerprint
