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
