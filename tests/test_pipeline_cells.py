"""``run`` of a design with a ``[cells]`` table: the material identified from periodic
cells of the design's own physics is the run's ``material.json``, exported as the
finite-strain material and checked alone on every tow; reused on a rerun."""
import re
import subprocess
import sys

import numpy as np
import pytest

from multiscale_tow.sweep import Design, DesignError
from tests.conftest import rerun_reuses
from multiscale_tow.sweep.cells import PATHS, CellTests, cell_designs

TOW = """kind = "grid"
replicates = 2

[base.tow]
semi_axes = [0.06e-3, 0.015e-3]
fiber_diameter = 7e-6
packing = "random"
volume_fraction = 0.5
symmetry = "full"
shape = "rectangle"

[base.contact]
law = "wavy"
waviness_height = 1.9369e-6
waviness_span = 6.779e-4

[base.coating]
thickness = 0.5e-6
modulus = 3e9

[base.solver]
method = "minimise"
max_iterations = 400
predictor = "tangent"
descent = "projected"

[base.loading]
lateral = "die"
final_strain = 0.08
increments = 8

[factors]
aspect_ratio = [3.0, 6.0]
fiber_modulus = [200e9, 300e9]
"""
CELLS = "\n[cells]\nfilaments = 40\nreplicates = 2\n"


def test_the_cells_table_gives_three_cell_designs_of_the_tows_physics():
    design = Design.from_toml_text(TOW + CELLS)
    assert Design.from_toml_text(TOW).cells is None
    tests = design.cells
    # the defaults follow the tow design: its fibre modulus levels, Vf0 ± 0.05, its
    # final strain, and a biaxial strain whose Jt = (1 - e)^2 reaches 1 - 0.08
    assert tests.fiber_modulus == (200e9, 300e9)
    assert tests.volume_fraction == pytest.approx((0.45, 0.55))
    assert (tests.strain, tests.increments) == (0.08, 8)
    assert (1 - tests.biaxial_strain) ** 2 <= 1 - tests.strain < (
        1 - tests.biaxial_strain + 0.01) ** 2
    designs = cell_designs(design, tests)
    assert tuple(designs) == PATHS
    for path, d in designs.items():
        s = d.base
        assert (s.loading.lateral, s.loading.path) == ("periodic", path)
        assert s.coating.thickness == 0 and s.tow.shape == "rectangle"
        assert s.contact.law == "wavy" and s.contact.waviness_span == 6.779e-4
        assert d.replicates == 2 and dict(d.factors)["tow.volume_fraction"] == (0.45, 0.55)
        a, b = s.tow.semi_axes
        assert a == b
        count = 4 * a * b * 0.5 / (np.pi * 7e-6 ** 2 / 4)
        assert count == pytest.approx(40, rel=1e-9)
    # the tow sweep's fingerprint does not depend on the cells
    assert design.fingerprint == Design.from_toml_text(TOW).fingerprint


@pytest.mark.parametrize("table, words", [
    ("[cells]\nfilaments = 5\n", "cells.filaments"),
    ("[cells]\nreplicate = 2\n", "unknown key cells.replicate"),
    ("[cells]\nvolume_fraction = [0.5, 0.9]\n", "cells.volume_fraction"),
    ("[cells]\nfiber_modulus = []\n", "cells.fiber_modulus"),
    ("[cells]\nstrain = 0.8\n", "cells.strain"),
    ("cells = 3\n", "cells must be a table"),
])
def test_a_bad_cells_table_is_refused(table, words):
    text = TOW.replace('kind = "grid"', table + 'kind = "grid"') if not table.startswith(
        "[") else TOW + "\n" + table
    with pytest.raises(DesignError, match=re.escape(words)):
        Design.from_toml_text(text)


def test_run_identifies_the_material_from_cells_and_checks_it_alone(tmp_path):
    design = tmp_path / "design.toml"
    design.write_text(TOW + CELLS)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "multiscale_tow.cli", "run", str(design), "-o", str(out),
           "--workers", "2", "-q"]
    first = subprocess.run(cmd, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    report = (out / "report.md").read_text()
    links = set(re.findall(r"\]\(([^)]+)\)", report))
    from multiscale_tow.pipeline import artefacts
    assert set(artefacts(Design.from_toml_text(TOW + CELLS))) - {"report.md"} <= links
    assert not {"material.k", "material.inp"} & links
    for name in links:
        assert (out / name).stat().st_size > 0, name
    from multiscale_tow.law import Law
    from multiscale_tow.law.transverse import TransverseMaterial
    material = Law.from_json(out / "material.json")
    assert material.transverse_material["source"] == "periodic cells"
    assert Law.from_json(out / "law.json").target == "pressure"
    # the deck holds the material of the law file at the middle of its validity
    from multiscale_tow.law.export.vumat import props, read_constants
    at = {n: 0.5 * (v["min"] + v["max"]) for n, v in material.validity.items()
          if n != "strain"}
    m = TransverseMaterial.from_law(material, at, units="mm-s-tonne")
    for deck in ("material_vumat.inp", "material_umat_fs.inp"):
        consts = read_constants(out / deck)["constants"]
        assert consts == pytest.approx(list(props(m)[0]), rel=1e-15)
    import xarray as xr
    with xr.open_dataset(out / "check.nc") as chk:
        assert chk.sizes["point"] == 4 and bool(chk.held_out.all())
        assert chk.attrs["held_out_points"].startswith("all")
        assert np.isfinite(chk.max_relative_force_error).all()
    assert "fitted to periodic\ncells only" in report
    rerun_reuses(cmd, out, "reusing", "same cells")


def test_a_failed_cell_makes_run_exit_as_a_failed_point(tmp_path, monkeypatch, capsys):
    """``run`` exits 3 where a cell failed, as where a tow failed (the material is fitted
    without it, and everything else is written)."""
    import xarray as xr

    import multiscale_tow.pipeline as pipeline
    from multiscale_tow.cli import EXIT_FAILED_POINTS, main
    attrs = {"points_done": 4, "points_failed": 0, "points_not_run": 0}
    cube, cell = tmp_path / "cube.nc", tmp_path / "cells_shear.nc"
    v = xr.DataArray(np.zeros(2), dims="strain", coords={"strain": [0.0, 0.1]})
    data = {k: v for k in ("force", "converged", "width", "volume_fraction")}
    xr.Dataset(data, attrs=attrs).to_netcdf(cube)
    xr.Dataset(data, attrs=dict(attrs, points_done=3, points_failed=1)).to_netcdf(cell)
    monkeypatch.setattr(pipeline, "run_pipeline", lambda *a, **k: (
        {"cube.nc": cube, "cells_shear.nc": cell, "report.md": tmp_path / "report.md"}, {}))
    assert main(["run", "-o", str(tmp_path), "-q"]) == EXIT_FAILED_POINTS
    assert "cells_shear.nc" in capsys.readouterr().err
