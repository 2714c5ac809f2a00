"""The command line: the default run writes a netCDF with units, and plots."""
import subprocess
import sys

import xarray as xr


def test_micro_cli_writes_netcdf_and_plots(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('[tow]\nsemi_axes = [0.1e-3, 0.04e-3]\n[loading]\nincrements = 5\n')
    out = tmp_path / "r.nc"
    res = subprocess.run([sys.executable, "-m", "multiscale_tow.cli", "micro", str(scene),
                          "-o", str(out), "--plots", str(tmp_path / "plots"), "-q"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    ds = xr.open_dataset(out)
    for name, var in ds.data_vars.items():
        assert "units" in var.attrs and "long_name" in var.attrs, name
    assert ds.strain.size == 6 and ds.strain.values[0] == 0.0
    assert "x" in ds and ds.x.dims == ("strain", "filament")
    assert "[tow]" in ds.attrs["scene"] and ds.attrs["source"].startswith("multiscale_tow")
    for f in ("fig4_cross_section.png", "fig5_force.png", "fig6_coating.png"):
        assert (tmp_path / "plots" / f).stat().st_size > 1000


def test_bad_scene_exits_with_message(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('[fiber]\nmodulus = -1.0\n')
    res = subprocess.run([sys.executable, "-m", "multiscale_tow.cli", "micro", str(scene)],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "fiber.modulus" in res.stderr


# -- refusals: one line, exit 2, no traceback, nothing written -------------------------
import json  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from multiscale_tow.cli import EXIT_FAILED_POINTS, build_parser, main  # noqa: E402
from multiscale_tow.law import fit  # noqa: E402
from tests.law.test_law import synthetic_cube  # noqa: E402

GOOD_AT = "aspect_ratio=4,fiber_modulus=3e11"


@pytest.fixture(scope="module")
def law_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("law") / "law.json"
    fit(synthetic_cube("toll"), model="toll").to_json(path)
    return path


def _refused(capsys, argv, *words, out=None):
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("multiscale-tow: error: "), err
    for w in words:
        assert w in lines[0], (w, lines[0])
    if out is not None:
        assert not out.exists(), f"partial output {out}"
    return lines[0]


def test_export_refuses_bad_factors_with_one_line(law_file, tmp_path, capsys):
    out = tmp_path / "x.k"
    base = ["export", str(law_file), "--format", "lsdyna", "-o", str(out)]
    _refused(capsys, base + ["--at", "aspection_ratio=4,fiber_modulus=3e11"],
             "aspection_ratio", "aspect_ratio, fiber_modulus", out=out)
    _refused(capsys, base + ["--at", "aspect_ratio=abc,fiber_modulus=3e11"],
             "'abc' is not a number", out=out)
    _refused(capsys, base + ["--at", "aspect_ratio"], "NAME=VALUE", out=out)
    _refused(capsys, base + ["--at", "aspect_ratio=100,fiber_modulus=3e11"],
             "aspect_ratio = 100", "validity", "--extrapolate", out=out)
    _refused(capsys, base + ["--at", "aspect_ratio=4"], "fiber_modulus not given",
             "--at-defaults middle", out=out)
    _refused(capsys, base, "not given", out=out)                          # no --at at all
    _refused(capsys, base + ["--at", GOOD_AT, "--at", "aspect_ratio=2,fiber_modulus=3e11"],
             "--vary", out=out)
    _refused(capsys, base + ["--at", GOOD_AT, "--vary", "aspect_ratio"],
             "several design points", out=out)
    _refused(capsys, base + ["--at", GOOD_AT, "--band"], "scatter", out=out)
    _refused(capsys, base + ["--at", GOOD_AT, "--strain-max", "0.9"], "strain_max", out=out)
    csv = tmp_path / "x.csv"
    _refused(capsys, ["export", str(law_file), "--format", "csv", "-o", str(csv), "--at",
                      GOOD_AT, "--at", "aspect_ratio=2,fiber_modulus=3e11", "--vary",
                      "aspect_ratio"], "one design point", out=csv)
    assert not list(tmp_path.iterdir())


def test_export_middle_and_extrapolate_on_request(law_file, tmp_path, capsys):
    out = tmp_path / "m.csv"
    assert main(["export", str(law_file), "--format", "csv", "-o", str(out), "--at",
                 "aspect_ratio=4", "--at-defaults", "middle"]) == 0
    law = json.loads(law_file.read_text())
    lo, hi = (law["validity"]["fiber_modulus"][k] for k in ("min", "max"))
    assert f"fiber_modulus not given: the middle of its fitted range, {(lo + hi) / 2:g}" \
        in out.read_text()
    out = tmp_path / "e.k"
    assert main(["export", str(law_file), "--format", "lsdyna", "-o", str(out), "--at",
                 "aspect_ratio=10,fiber_modulus=3e11", "--extrapolate"]) == 0
    assert "EXTRAPOLATED: aspect_ratio = 10" in out.read_text()
    assert "EXTRAPOLATED" in capsys.readouterr().err


def test_lsdyna_cli_ascending_materials(law_file, tmp_path):
    out = tmp_path / "t.k"
    assert main(["export", str(law_file), "--format", "lsdyna", "-o", str(out),
                 "--at", "aspect_ratio=8,fiber_modulus=3e11",
                 "--at", "aspect_ratio=2,fiber_modulus=3e11", "--vary", "aspect_ratio"]) == 0
    titles = [ln for ln in out.read_text().splitlines() if ln.startswith("tow aspect_ratio")]
    assert titles[0].startswith("tow aspect_ratio=2 ") and titles[1].startswith(
        "tow aspect_ratio=8 ")


def test_bad_files_are_refused_with_one_line(law_file, tmp_path, capsys):
    text = tmp_path / "notes.txt"
    text.write_text("this is not a law\n")
    out = tmp_path / "o.csv"
    _refused(capsys, ["export", str(text), "--format", "csv", "--at", GOOD_AT, "-o",
                      str(out)], "not JSON", out=out)
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({"model": "toll", "validity": {}}))
    _refused(capsys, ["export", str(partial), "--format", "csv", "--at", GOOD_AT, "-o",
                      str(out)], "missing keys", out=out)
    broken = json.loads(law_file.read_text())
    del broken["parameters"]["regressors"]
    partial.write_text(json.dumps(broken))
    _refused(capsys, ["export", str(partial), "--format", "csv", "--at", GOOD_AT, "-o",
                      str(out)], "not a law file", out=out)
    newer = json.loads(law_file.read_text())
    newer["schema_version"] = 99
    partial.write_text(json.dumps(newer))
    _refused(capsys, ["export", str(partial), "--format", "csv", "--at", GOOD_AT, "-o",
                      str(out)], "schema_version 99", out=out)
    law_out = tmp_path / "law.json"
    _refused(capsys, ["fit", str(text), "-o", str(law_out)], "not a result cube",
             "netCDF", out=law_out)
    _refused(capsys, ["fit", str(tmp_path / "missing.nc"), "-o", str(law_out)],
             "no such file", out=law_out)
    chk = tmp_path / "c.nc"
    _refused(capsys, ["check", str(law_file), str(text), "-o", str(chk), "-q"],
             "not a result cube", out=chk)
    _refused(capsys, ["check", str(text), str(text), "-o", str(chk), "-q"], "not JSON",
             out=chk)
    _refused(capsys, ["describe", str(text)], "not")
    _refused(capsys, ["run", "a.toml", "--design", "b.toml"], "two designs")


def test_refusal_in_a_fresh_process_has_no_traceback(tmp_path):
    bad = tmp_path / "law.json"
    bad.write_text("{ not json")
    res = subprocess.run([sys.executable, "-m", "multiscale_tow.cli", "export", str(bad),
                          "--format", "csv", "--at", "a=1", "-o", str(tmp_path / "o.csv")],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.strip().count("\n") == 0 and "not JSON" in res.stderr
    assert not (tmp_path / "o.csv").exists()


# -- exit status, counts, describe, help ----------------------------------------------
def test_sweep_with_a_failed_point_exits_3_and_keeps_the_cube(tmp_path, capsys,
                                                            monkeypatch, design_file):
    # one Newton iteration: the first increment cannot converge -> that point fails
    # (a valid scene: invalid ones are refused before any work)
    design = design_file('"solver.max_iterations" = [1, 50]', increments=2,
                         final_strain=0.01)
    cube = tmp_path / "c.nc"
    assert EXIT_FAILED_POINTS == 3
    args = ["sweep", str(design), "-o", str(cube), "--workers", "1", "-q"]
    assert main(args) == 3
    assert cube.exists() and "exit status 3" in capsys.readouterr().err
    assert main(["describe", str(cube)]) == 0
    text = capsys.readouterr().out
    assert "points: 1 done, 1 failed, 0 not run" in text
    assert "factor solver.max_iterations" in text
    assert "force [N/m]" in text and "design file:" in text and "| [factors]" in text
    # a resume keeps the failed point; --retry-failed runs it (and only it) again
    calls = tmp_path / "calls.log"
    monkeypatch.setenv("MULTISCALE_TOW_SWEEP_LOG", str(calls))
    assert main(args) == 3 and not calls.exists()
    assert "--retry-failed runs them again" in capsys.readouterr().err
    assert main(args + ["--retry-failed"]) == 3
    assert calls.read_text().split() == ["0"]
    assert "retrying 1 failed point(s)" in capsys.readouterr().err


def test_fit_prints_counts_that_add_up(tmp_path, capsys):
    cube = synthetic_cube("toll")                  # 3 x 4 = 12 points
    cube["status"][0, 0] = 2                        # one failed
    cube["converged"][1, 1, 5] = 0                  # one with a non-converged increment
    path = tmp_path / "c.nc"
    cube.to_netcdf(path)
    assert main(["fit", str(path), "-o", str(tmp_path / "l.json"), "--model", "toll"]) == 0
    err = capsys.readouterr().err
    # 12 - 2 = 10 usable; round(0.2 * 10) = 2 held out; 8 fitted
    assert "8 fitted, 2 held out, 2 excluded (1 failed, 0 not run, 1 not converged" in err
    assert "of 12 points" in err


def test_describe_law_and_check(law_file, tmp_path, capsys):
    assert main(["describe", str(law_file)]) == 0
    out = capsys.readouterr().out
    for words in ("schema_version 2", "model: toll", "target: pressure", "validity: strain",
                  "cross-validation", "scatter: none", "provenance:", "rigid-disc contacts"):
        assert words in out, words
    d = json.loads(law_file.read_text())
    d["scatter"] = {"replicates": 3, "max_relative_std": 0.04, "strain": [0, 0.3],
                    "relative_std": [0, 0.04]}
    withsc = tmp_path / "s.json"
    withsc.write_text(json.dumps(d))
    assert main(["describe", str(withsc)]) == 0
    assert "scatter: 3 replicates, largest relative std 0.04" in capsys.readouterr().out
    import xarray as xr
    chk = xr.Dataset(
        {"force_meso": (("point", "strain"), np.ones((2, 3)), {"units": "N/m"}),
         "max_relative_force_error": ("point", [0.05, 0.074], {"units": "1"}),
         "relative_l2_force_error": ("point", [0.03, 0.04], {"units": "1"}),
         "width_error": ("point", [0.001, 0.002], {"units": "1"}),
         "meso_wall_time": ("point", [0.3, 0.3], {"units": "s"})},
        coords={"aspect_ratio": ("point", [2.0, 8.0]), "held_out": ("point", [True, True]),
                "strain": [0, 0.01, 0.02]},
        attrs={"max_relative_force_error": 0.074, "mean_relative_l2_force_error": 0.035,
               "max_width_error": 0.002, "points": "held-out", "points_checked": 2,
               "meso_failed": 0, "law_model": "toll", "law_target": "core"})
    chk.to_netcdf(tmp_path / "chk.nc")
    assert main(["describe", str(tmp_path / "chk.nc")]) == 0
    out = capsys.readouterr().out
    assert "max relative force error: 7.40 %" in out and "0 meso solve(s) failed" in out


def test_every_option_has_help_and_run_takes_a_positional_design():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, p in sub.choices.items():
        for action in p._actions:
            assert action.help, f"{name} {action.option_strings or action.dest}: no help"
    assert parser.parse_args(["run", "d.toml"]).design == "d.toml"
    assert parser.parse_args(["run", "--design", "d.toml"]).design_option == "d.toml"
    assert parser.parse_args(["sweep", "d.toml"]).design == "d.toml"


def test_run_exits_3_when_the_sweep_had_failed_points(tmp_path, monkeypatch, capsys,
                                                       design_file):
    """``run``'s status comes from the cube it made (the pipeline itself is stubbed:
    its own tests run it)."""
    import multiscale_tow.pipeline as pipeline
    cube = synthetic_cube("toll")
    cube.attrs.update(points_done=11, points_failed=1, points_not_run=0)
    path = tmp_path / "cube.nc"
    cube.to_netcdf(path)
    seen = {}

    def fake(design, outdir, workers=None, progress=None, retry_failed=False,
             force=False):
        seen["design"], seen["retry_failed"], seen["force"] = design, retry_failed, force
        return {"cube.nc": path, "report.md": tmp_path / "report.md"}, {}
    monkeypatch.setattr(pipeline, "run_pipeline", fake)
    design = design_file("aspect_ratio = [2.0, 3.0]")
    assert main(["run", str(design), "-o", str(tmp_path), "-q"]) == EXIT_FAILED_POINTS
    assert "1 design point(s) failed" in capsys.readouterr().err
    assert seen["design"] is not None and not seen["retry_failed"] and not seen["force"]
    cube.attrs.update(points_done=12, points_failed=0)
    path.unlink()
    cube.to_netcdf(path)
    assert main(["run", "--design", str(design), "-o", str(tmp_path), "-q",
                 "--retry-failed", "--force"]) == 0
    assert seen["retry_failed"] and seen["force"]


def test_run_exits_1_when_a_meso_solve_of_its_check_failed(tmp_path, monkeypatch, capsys,
                                                           design_file):
    """Every point solved but the continuum check has no error to give: exit status 1
    with the reason (the pipeline itself is stubbed: its own tests run it)."""
    import multiscale_tow.pipeline as pipeline
    cube = synthetic_cube("toll")
    cube.attrs.update(points_done=12, points_failed=0, points_not_run=0)
    cube.to_netcdf(tmp_path / "cube.nc")
    chk = xr.Dataset({"meso_status": ("point", np.array(
        ["converged", "increment 1 (strain 0.005) did not converge"]))},
        attrs={"meso_failed": 1, "points_checked": 2, "points": "held-out",
               "max_relative_force_error": np.nan})
    chk.to_netcdf(tmp_path / "check.nc")
    monkeypatch.setattr(pipeline, "run_pipeline", lambda *a, **k: (
        {"cube.nc": tmp_path / "cube.nc", "check.nc": tmp_path / "check.nc",
         "report.md": tmp_path / "report.md"}, {}))
    design = design_file("aspect_ratio = [2.0, 3.0]")
    assert main(["run", str(design), "-o", str(tmp_path), "-q"]) == 1
    err = capsys.readouterr().err
    assert ("max relative force error not measured: 1 of 2 meso solves failed (increment 1 "
            "(strain 0.005) did not converge): exit status 1") in err


def test_a_netcdf_that_is_not_a_cube_is_refused(tmp_path, capsys):
    import xarray as xr
    other = tmp_path / "other.nc"
    xr.Dataset({"temperature": ("time", [1.0, 2.0])}).to_netcdf(other)
    out = tmp_path / "l.json"
    _refused(capsys, ["fit", str(other), "-o", str(out)], "not a multiscale_tow result cube",
             out=out)
    half = tmp_path / "half.nc"
    synthetic_cube("toll").drop_vars("converged").to_netcdf(half)
    _refused(capsys, ["fit", str(half), "-o", str(out)], "lacks converged", out=out)
    _refused(capsys, ["describe", str(other)], "not one multiscale_tow writes")


def test_fit_counts_with_packing_replicates():
    """Counts are of curves (rows); the held-out list names design points, each with
    its replicates."""
    from multiscale_tow.describe import fit_counts
    from tests.law.test_export import power_law
    law = power_law(scatter={"replicates": 3, "strain": [0, 0.05],
                             "relative_std": [0, 0.1]})
    law.excluded = {"points": 36, "failed": 2, "not_run": 0, "not_converged": 1,
                    "used": 33}
    law.held_out = [{"aspect_ratio": 2.0}, {"aspect_ratio": 8.0}]
    # 2 held-out design points x 3 replicates = 6 curves; 33 - 6 = 27 fitted; 3 excluded
    assert fit_counts(law).startswith(
        "27 fitted, 6 held out, 3 excluded (2 failed, 0 not run, 1 not converged")
    assert "of 36 curves (3 packing replicates per design point; 2 design points held out)" \
        in fit_counts(law)
    law.excluded["held_out"] = 5            # the fit's own row count wins where given
    assert fit_counts(law).startswith("28 fitted, 5 held out")
    # a replicated sensitivity design: the design points' flag, and the packings counted
    law.excluded.update(irreproducible=3, irreproducible_design_points=1,
                        packings_above_spread_limit=7)
    text = fit_counts(law)
    assert "3 not reproducible" in text
    assert ("sensitivity: 1 design points whose replicate mean a rerun moves beyond its "
            "standard error, 7 packings above 1 % (kept)") in text


def test_impossible_levels_and_string_factors_are_refused_before_any_work(
        tmp_path, capsys, monkeypatch, design_file):
    calls = tmp_path / "calls.log"
    monkeypatch.setenv("MULTISCALE_TOW_SWEEP_LOG", str(calls))
    bad = design_file('"contact.law" = ["linear", "wavy"]', "bad.toml")
    cube = tmp_path / "c.nc"
    _refused(capsys, ["sweep", str(bad), "-o", str(cube), "-q"], "design point 1",
             "contact.law = 'wavy'", "waviness_height", out=cube)
    assert not calls.exists() and not (tmp_path / "c.nc.parts").exists()
    # string levels sweep (test_sweep), but run would fit a law to them: refused first
    text = design_file('"contact.law" = ["linear", "johnson"]', "text.toml")
    _refused(capsys, ["run", str(text), "-o", str(tmp_path / "out"), "-q"],
             "'contact.law' has string levels", "multiscale-tow sweep")
    assert not calls.exists() and not (tmp_path / "out").exists()
    # describe and fit of a cube with string coordinates: one line each, no traceback
    import xarray as xr
    c = synthetic_cube("toll")
    name = c.force.dims[0]
    c = c.assign_coords({name: [f"level{i}" for i in range(c.sizes[name])]})
    c.attrs.update(design_fingerprint="0", design="[factors]")
    path = tmp_path / "s.nc"
    c.to_netcdf(path)
    assert main(["describe", str(path)]) == 0
    assert f"factor {name}: {c.sizes[name]} values ('level0'" in capsys.readouterr().out
    _refused(capsys, ["fit", str(path), "-o", str(tmp_path / "l.json")],
             f"factor {name!r} has string levels", "one cube per level",
             out=tmp_path / "l.json")
    assert xr.open_dataset(path)[name].dtype.kind in "US"


def test_a_law_file_of_schema_version_1_is_still_read(law_file, tmp_path):
    """A law written before the material from cells (version 1, no
    ``transverse_material``) reads as the same law."""
    from multiscale_tow.law.law import Law
    d = json.loads(law_file.read_text())
    assert d.pop("transverse_material", "absent") is None
    d["schema_version"] = 1
    old = tmp_path / "v1.json"
    old.write_text(json.dumps(d))
    a, b = Law.from_json(law_file), Law.from_json(old)
    assert not b.transverse_material
    at = {n: a.validity[n]["min"] for n in a.regressors.names}
    np.testing.assert_array_equal(a.stress(np.linspace(0, 0.04, 5), **at),
                                  b.stress(np.linspace(0, 0.04, 5), **at))
    assert main(["describe", str(old)]) == 0


def test_a_missing_output_folder_is_named_in_one_line(law_file, tmp_path, capsys):
    out = tmp_path / "no" / "such" / "law.csv"
    line = _refused(capsys, ["export", str(law_file), "--format", "csv", "--at", GOOD_AT,
                             "-o", str(out)], str(out), "does not exist",
                    str(tmp_path / "no" / "such"), out=out)
    assert "Errno" not in line
