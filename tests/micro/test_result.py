"""The micro result file: written from plain parts (no xarray) it is the file xarray
writes from the Dataset, variable for variable, attribute for attribute."""
import warnings

import numpy as np
import xarray as xr

from multiscale_tow.micro.result import DatasetParts, write_netcdf
from multiscale_tow.micro.solve import solve_parts
from multiscale_tow.scene import Scene


def _scene():
    # stopped after two increments: NaN rows and the integer flags (-1) of the
    # increments not computed; friction: its variables written too
    return Scene.paper().replace({"tow.semi_axes": [0.1e-3, 0.05e-3],
                                  "loading.increments": 4,
                                  "loading.stop_at_force": 1e3,
                                  "contact.friction": 0.2,
                                  "output.fields": ["force", "coating", "positions"]})


def test_parts_file_is_the_xarray_file(tmp_path):
    parts = solve_parts(_scene())
    assert "x" in parts.data and parts.data["x"][1].ndim == 2
    assert parts.attrs["status"] == "stopped" and np.isnan(parts.data["force"][1][-1])
    direct = write_netcdf(parts, tmp_path / "direct.nc")
    via = write_netcdf(parts.to_dataset(), tmp_path / "xarray.nc")
    with xr.open_dataset(direct) as a, xr.open_dataset(via) as b:
        a, b = a.load(), b.load()
        xr.testing.assert_identical(a, b)
        xr.testing.assert_identical(a, parts.to_dataset())
        for name in a.variables:
            assert a[name].dtype == b[name].dtype, name
            assert (a[name].encoding.get("_FillValue") is None) == \
                (b[name].encoding.get("_FillValue") is None), name
        assert a.sizes == {"strain": 5, "filament": len(parts.data["x_reference"][1])}


def test_parts_with_missing_values_and_mismatched_sizes(tmp_path):
    nan_row = np.array([1.0, np.nan])
    parts = DatasetParts({"force": ("strain", nan_row, {"units": "N/m"}),
                          "converged": ("strain", np.array([1, 0], np.int8), {})},
                         {"strain": ("strain", np.array([0.0, 0.1]), {})},
                         {"first_unstable_strain": np.nan, "message": ""})
    path = write_netcdf(parts, tmp_path / "r.nc")
    with xr.open_dataset(path) as ds:
        assert np.isnan(ds.force.values[1]) and ds.converged.dtype == np.int8
        assert np.isnan(ds.attrs["first_unstable_strain"]) and ds.attrs["message"] == ""
    bad = DatasetParts({"force": ("strain", np.zeros(3), {})},
                       {"strain": ("strain", np.zeros(2), {})}, {})
    try:
        write_netcdf(bad, tmp_path / "bad.nc")
    except ValueError as err:
        assert "strain" in str(err)
    else:
        raise AssertionError("mismatched sizes written")
    assert not (tmp_path / "bad.nc").exists()
    assert not list(tmp_path.glob("*.part"))
