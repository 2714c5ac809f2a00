"""Sweeps: same numbers as separate runs, reproducible designs, resumable, distributable."""
import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from multiscale_tow import solve
from multiscale_tow.sweep import Design, DesignError, SweepError, run

from tests.conftest import small_design

SMALL = small_design("aspect_ratio = [1.5, 2.0]\ncoating_modulus = [1e9, 3e9]")


def test_grid_gives_the_same_numbers_as_separate_micro_runs(tmp_path):
    design = Design.from_toml_text(SMALL)
    cube = run(design, tmp_path / "cube.nc", workers=2, progress=False)
    assert cube.force.dims == ("aspect_ratio", "coating_modulus", "strain")
    assert (cube.status.values == 1).all()
    for point in design.points():
        single = solve(design.scene(point))
        np.testing.assert_array_equal(cube.force.sel(point).values, single.force.values)
        np.testing.assert_array_equal(cube.max_coating_stress.sel(point).values,
                                      single.max_coating_stress.values)
    a, b = design.scene({"aspect_ratio": 2.0, "coating_modulus": 1e9}).tow.semi_axes
    assert a / b == pytest.approx(2.0) and a * b == pytest.approx(0.08e-3 * 0.04e-3)


def test_netcdf_round_trip_has_units_everywhere(tmp_path):
    design = Design.from_toml_text(SMALL)
    run(design, tmp_path / "cube.nc", workers=1, progress=False)
    cube = xr.open_dataset(tmp_path / "cube.nc")
    for name, var in cube.data_vars.items():
        if name != "error_message":
            assert "units" in var.attrs, name
        assert "long_name" in var.attrs, name
    assert list(cube.status.attrs["flag_values"]) == [0, 1, 2]
    assert cube.status.attrs["flag_meanings"] == "not_run done failed"
    for key in ("Conventions", "source", "design", "history", "host"):
        assert key in cube.attrs
    assert cube.force.sel(aspect_ratio=2.0).dims == ("coating_modulus", "strain")


@pytest.mark.parametrize("kind", ["latin_hypercube", "sobol"])
def test_qmc_designs_are_reproducible_and_cover_their_bounds(kind):
    text = f'''
kind = "{kind}"
samples = 64
seed = 7
[factors]
aspect_ratio = {{ min = 2.0, max = 16.0 }}
fiber_modulus = {{ min = 230e9, max = 600e9, log = true }}
'''
    a = Design.from_toml_text(text).points()
    b = Design.from_toml_text(text).points()
    assert a == b
    other = Design.from_toml_text(text.replace("seed = 7", "seed = 8")).points()
    assert a != other
    ar = np.array([p["aspect_ratio"] for p in a])
    ef = np.array([p["fiber_modulus"] for p in a])
    assert ar.min() >= 2.0 and ar.max() <= 16.0
    assert ef.min() >= 230e9 and ef.max() <= 600e9
    # space filling: each eighth of each (log-)range holds a sample
    for v, lo, hi, log in ((ar, 2, 16, False), (ef, 230e9, 600e9, True)):
        u = (np.log(v / lo) / np.log(hi / lo)) if log else (v - lo) / (hi - lo)
        assert len(np.unique(np.floor(u * 8))) == 8


def test_a_point_whose_solve_fails_is_marked_failed_and_the_rest_filled(tmp_path):
    # one Newton iteration: the first increment of that point cannot converge
    text = SMALL.replace("aspect_ratio = [1.5, 2.0]", '"solver.max_iterations" = [1, 50]')
    cube = run(Design.from_toml_text(text), tmp_path / "c.nc", workers=2, progress=False)
    bad = cube.sel({"solver.max_iterations": 1})
    assert (bad.status.values == 2).all()
    assert all("did not converge" in m for m in bad.error_message.values)
    assert np.isnan(bad.force.values).all()
    good = cube.sel({"solver.max_iterations": 50})
    assert (good.status.values == 1).all() and np.isfinite(good.force.values).all()


@pytest.mark.parametrize("factors, words", [
    ("aspect_ratio = [2.0, 0.5]", ["design point 1", "aspect_ratio = 0.5", "semi_axes"]),
    ('"contact.law" = ["linear", "wavy"]',
     ["design point 1", "contact.law = 'wavy'", "waviness_height"]),
    ('coating_thickness = [5e-6, "thick"]',
     ["design point 1", "coating_thickness = 'thick'", "must be a number"]),
    ('"tow.packing" = ["square", "diamond"]', ["tow.packing = 'diamond'", "'hexagonal'"]),
])
def test_a_level_that_makes_an_impossible_scene_is_refused_before_any_work(
        tmp_path, monkeypatch, factors, words):
    text = small_design(factors)
    with pytest.raises(DesignError) as err:
        Design.from_toml_text(text)
    for w in words:
        assert w in str(err.value), w
    assert "\n" not in str(err.value)
    # a design made in code is checked again when it runs: nothing is solved or written
    import dataclasses
    good = Design.from_toml_text(small_design("aspect_ratio = [2.0]"))
    bad = dataclasses.replace(good, factors=(("aspect_ratio", (2.0, 0.5)),))
    calls = tmp_path / "calls.log"
    monkeypatch.setenv("MULTISCALE_TOW_SWEEP_LOG", str(calls))
    with pytest.raises(DesignError, match="design point 1 .aspect_ratio = 0.5."):
        run(bad, tmp_path / "c.nc", workers=1, progress=False)
    assert not calls.exists() and not (tmp_path / "c.nc.parts").exists()


def test_string_levels_are_string_coordinates_and_the_fit_refuses_them(tmp_path):
    """Contact law and packing as grid factors: string coordinates of the cube, stored
    by netCDF, each point the same as its own solve; no law is a function of them."""
    from multiscale_tow.law import LawError, fit
    design = Design.from_toml_text(small_design(
        '"contact.law" = ["linear", "johnson"]\n"tow.packing" = ["square", "hexagonal"]',
        increments=2, final_strain=0.01))
    out = tmp_path / "c.nc"
    cube = run(design, out, workers=2, progress=False)
    assert cube.force.dims == ("contact.law", "tow.packing", "strain")
    assert (cube.status.values == 1).all()
    back = xr.open_dataset(out)
    assert list(back["contact.law"].values) == ["linear", "johnson"]
    assert list(back["tow.packing"].values) == ["square", "hexagonal"]
    point = {"contact.law": "johnson", "tow.packing": "hexagonal"}
    single = solve(design.scene(point))
    np.testing.assert_array_equal(back.force.sel(point).values, single.force.values)
    assert not np.array_equal(back.force.sel({"contact.law": "linear",
                                              "tow.packing": "hexagonal"}).values,
                              single.force.values)
    with pytest.raises(LawError) as err:
        fit(back)
    msg = str(err.value)
    assert "'contact.law'" in msg and "'linear', 'johnson'" in msg
    assert "numeric factors" in msg and "one cube per level" in msg and "\n" not in msg


def test_killed_sweep_resumes_without_recomputing(tmp_path, design_file):
    design = design_file("aspect_ratio = [1.5, 2.0]\ncoating_modulus = [1e9, 2e9, 3e9, 4e9]",
                         increments=12)
    out = tmp_path / "cube.nc"
    log = tmp_path / "calls.log"
    env = dict(os.environ, MULTISCALE_TOW_SWEEP_LOG=str(log))
    cmd = [sys.executable, "-m", "multiscale_tow.cli", "sweep", str(design), "-o", str(out),
           "--workers", "1", "-q"]
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE)
    parts = tmp_path / "cube.nc.parts"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("point_*.nc"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = sorted(int(p.stem.split("_")[1]) for p in parts.glob("point_*.nc"))
    assert 2 <= len(done_before) < 8 and not out.exists()
    log.write_text("")
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    recomputed = [int(x) for x in log.read_text().split()]
    assert not set(recomputed) & set(done_before)
    assert sorted(recomputed + done_before) == list(range(8))
    resumed = xr.open_dataset(out)
    straight = run(Design.from_toml(design), tmp_path / "straight.nc", workers=1,
                   progress=False)
    np.testing.assert_array_equal(resumed.force.values, straight.force.values)
    # a finished sweep does nothing and says so
    log.write_text("")
    again = subprocess.run(cmd, env=env, capture_output=True, text=True)
    assert again.returncode == 0 and "nothing to do" in again.stderr
    assert log.read_text() == ""


def test_changed_design_is_refused_unless_forced(tmp_path):
    out = tmp_path / "c.nc"
    run(Design.from_toml_text(SMALL), out, workers=1, progress=False)
    changed = Design.from_toml_text(SMALL.replace("3e9", "5e9"))
    with pytest.raises(SweepError, match="--force"):
        run(changed, out, workers=1, progress=False)
    cube = run(changed, out, workers=1, progress=False, force=True)
    assert list(cube.coating_modulus.values) == [1e9, 5e9]


def test_dask_local_cluster_gives_the_same_cube_as_the_process_pool(tmp_path):
    pytest.importorskip("dask.distributed")
    design = Design.from_toml_text(SMALL)
    pool = run(design, tmp_path / "pool.nc", workers=2, progress=False)
    dask = run(design, tmp_path / "dask.nc", workers=2, scheduler="local", progress=False)
    for name in ("force", "max_coating_stress", "width", "converged"):
        np.testing.assert_array_equal(pool[name].values, dask[name].values)


@pytest.mark.parametrize("text, words", [
    ('kind = "cube"\n[factors]\na = [1]', ["kind"]),
    ('[factors]\ncolour = [1, 2]', ["colour", "shorthand"]),
    ('kind = "sobol"\nsamples = 4\n[factors]\naspect_ratio = [1, 2]', ["range"]),
    ('[factors]\n"loading.increments" = [4, 8]', ["strain grid"]),
    ('kind = "grid"', ["[factors]"]),
])
def test_bad_designs_raise_clear_errors(text, words):
    with pytest.raises(DesignError) as err:
        Design.from_toml_text(text)
    for w in words:
        assert w in str(err.value)


def test_sensitivity_design_records_the_force_spread(tmp_path):
    text = "sensitivity = true\n" + SMALL
    cube = run(Design.from_toml_text(text), tmp_path / "s.nc", workers=2, progress=False)
    spread = cube.force_spread.values
    assert np.isfinite(spread).all() and (spread < 0.01).all()
    plain = run(Design.from_toml_text(SMALL), tmp_path / "p.nc", workers=2, progress=False)
    assert np.isnan(plain.force_spread.values).all()


def test_failed_points_are_kept_on_resume_and_run_again_with_retry_failed(
        tmp_path, monkeypatch):
    """A point that failed for a passing reason (here a simulated out-of-memory kill of
    point 0) stays failed on a plain resume and is solved by --retry-failed."""
    from multiscale_tow.sweep import runner
    design = Design.from_toml_text(SMALL)
    out = tmp_path / "c.nc"
    real = runner.run_point

    def flaky(index, point, design):
        if index == 0:
            return index, None, "MemoryError: simulated", 0.0
        return real(index, point, design)
    monkeypatch.setattr(runner, "run_point", flaky)
    first = run(design, out, workers=1, progress=False)
    assert [int(s) for s in first.status.values.ravel()] == [2, 1, 1, 1]
    monkeypatch.setattr(runner, "run_point", real)
    calls = tmp_path / "calls.log"
    monkeypatch.setenv("MULTISCALE_TOW_SWEEP_LOG", str(calls))
    said = []
    again = run(design, out, workers=1, progress=False, log=said.append)
    assert not calls.exists() and int(again.attrs["points_failed"]) == 1
    assert "1 of them failed: --retry-failed runs them again" in said[-1]
    retried = run(design, out, workers=1, progress=False, retry_failed=True,
                  log=said.append)
    assert calls.read_text().split() == ["0"]          # only the failed point ran
    assert "retrying 1 failed point(s)" in " ".join(said)
    assert (retried.status.values == 1).all()
    straight = run(design, tmp_path / "s.nc", workers=1, progress=False)
    np.testing.assert_array_equal(retried.force.values, straight.force.values)
    # and nothing is left to retry
    calls.write_text("")
    run(design, out, workers=1, progress=False, retry_failed=True, log=said.append)
    assert calls.read_text() == "" and "nothing to do" in said[-1]


# -- fingerprints: the package version and the content of every input file -----------
SCENE_FILE = """
[tow]
filaments = "column.csv"
semi_axes = [0.1e-3, 0.1e-3]
[coating]
thickness = 0.0
[loading]
final_strain = 0.01
increments = 2
"""


def _column(path, m, gap=1.0):
    d = 10e-6
    np.savetxt(path, [(0.0, gap * j * d) for j in range(m)], delimiter=",", header="x,y",
               comments="")


@pytest.fixture
def file_design(tmp_path, design_file):
    (tmp_path / "scene.toml").write_text(SCENE_FILE)
    _column(tmp_path / "column.csv", 4)
    _column(tmp_path / "other.csv", 3)
    return design_file(name="design.toml", text='base = "scene.toml"\n[factors]\n'
                       '"tow.filaments" = ["column.csv", "other.csv"]\n')


def test_fingerprint_holds_the_version_and_the_input_files(file_design, monkeypatch,
                                                           design_file):
    import multiscale_tow._version
    tmp = file_design.parent
    first = Design.from_toml(file_design)
    assert set(first.input_files()) == {"base", "tow.filaments = column.csv",
                                        "tow.filaments = other.csv"}
    import hashlib
    assert first.input_files()["tow.filaments = other.csv"] == hashlib.sha256(
        (tmp / "other.csv").read_bytes()).hexdigest()
    fp = first.fingerprint
    # the same content written again: the same design
    (tmp / "other.csv").write_bytes((tmp / "other.csv").read_bytes())
    assert Design.from_toml(file_design).fingerprint == fp
    # a factor level's CSV changed (one filament moved): another design
    _column(tmp / "other.csv", 3, gap=1.001)
    assert Design.from_toml(file_design).fingerprint != fp
    _column(tmp / "other.csv", 3)
    assert Design.from_toml(file_design).fingerprint == fp
    # the base scene file changed
    (tmp / "scene.toml").write_text(SCENE_FILE + "\n# reviewed\n")
    assert Design.from_toml(file_design).fingerprint != fp
    (tmp / "scene.toml").write_text(SCENE_FILE)
    # the base scene's own CSV (no factor names it)
    design_file(name="design.toml", text='base = "scene.toml"\n[factors]\n'
                'fiber_modulus = [230e9, 300e9]\n')
    d = Design.from_toml(file_design)
    assert set(d.input_files()) == {"base", "tow.filaments = column.csv"}
    fp2 = d.fingerprint
    _column(tmp / "column.csv", 4, gap=1.001)
    assert Design.from_toml(file_design).fingerprint != fp2
    # another package version
    _column(tmp / "column.csv", 4)
    monkeypatch.setattr(multiscale_tow._version, "__version__", "99.0")
    assert Design.from_toml(file_design).fingerprint != fp2


def test_a_changed_csv_or_version_under_existing_parts_is_refused_unless_forced(
        file_design, monkeypatch):
    import multiscale_tow._version
    tmp = file_design.parent
    out = tmp / "c.nc"
    first = run(Design.from_toml(file_design), out, workers=1, progress=False)
    assert (first.status.values == 1).all()
    _column(tmp / "other.csv", 3, gap=1.001)
    with pytest.raises(SweepError, match=r"tow.filaments = other.csv changed.*--force"):
        run(Design.from_toml(file_design), out, workers=1, progress=False)
    cube = run(Design.from_toml(file_design), out, workers=1, progress=False, force=True)
    assert cube.attrs["design_fingerprint"] == Design.from_toml(file_design).fingerprint
    assert not np.array_equal(cube.force.values[1], first.force.values[1])
    np.testing.assert_array_equal(cube.force.values[0], first.force.values[0])
    monkeypatch.setattr(multiscale_tow._version, "__version__", "99.0")
    with pytest.raises(SweepError, match=r"multiscale_tow .* -> 99.0"):
        run(Design.from_toml(file_design), out, workers=1, progress=False)


def test_a_key_added_later_keeps_the_fingerprint_at_its_old_value(monkeypatch):
    """contact.waviness_envelope came after designs were first fingerprinted: at 1 (the
    results from before it; solver.release_residual at 0 likewise) a design's
    fingerprint is the one it had then, so a sweep
    made before it resumes; another value is another design. The absent
    fiber.transverse_modulus / transverse_poisson_ratio hash as the 0 / -1 that scene
    texts held for them before they could be left out.

    The expected value is a literal: data/wavy_design.toml's fingerprint under
    multiscale_tow 0.1.0, the sha256 of its key with the scene text as 0.1.0 wrote it
    (no waviness_envelope line; transverse_modulus = 0.0 and
    transverse_poisson_ratio = -1.0 after poisson_ratio), computed once and pasted."""
    import multiscale_tow._version
    from multiscale_tow.sweep import design as design_module
    wavy = Design.from_toml(Path(design_module.__file__).parents[1] / "data"
                            / "wavy_design.toml")
    text = wavy.base.to_toml()
    assert "waviness_envelope = 1.0" in text
    assert "transverse_modulus" not in text and "transverse_poisson_ratio" not in text
    monkeypatch.setattr(multiscale_tow._version, "__version__", "0.1.0")
    # solver.release_residual came later too: 0 is the solver of 0.1.0, the default
    # (1e-2) is another path, so another design
    before = dataclasses.replace(wavy, base=wavy.base.replace({"solver.release_residual": 0.0}))
    assert before.fingerprint == "bc477eba57000186"
    assert wavy.fingerprint != before.fingerprint
    wavy = before
    # solver.saddle_escape came later: off (the default) is the solver before it
    escaping = dataclasses.replace(wavy, base=wavy.base.replace({"solver.saddle_escape": True}))
    assert escaping.fingerprint != wavy.fingerprint
    wider = dataclasses.replace(wavy, base=wavy.base.replace(
        {"contact.waviness_envelope": 1.03}))
    assert wider.fingerprint != wavy.fingerprint
