"""``import multiscale_tow`` stays cheap: the heavy libraries load where they are used.

Structural, not timed: a fresh interpreter imports the package and the test reads
``sys.modules``.
"""
import json
import subprocess
import sys

import pytest

HEAVY = ("xarray", "pandas", "matplotlib", "fipy", "gmsh", "scipy.spatial", "tqdm",
         "dask", "distributed")


def _loaded_after(code):
    probe = (f"import sys\n{code}\nimport json\n"
             f"print(json.dumps(sorted(m for m in {list(HEAVY)!r} if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_multiscale_tow_loads_no_heavy_library():
    assert _loaded_after("import multiscale_tow") == []


def test_public_names_still_work_and_solve_loads_the_solver_only():
    code = ("import multiscale_tow as mt\n"
            "assert callable(mt.solve) and mt.solve.__module__ == 'multiscale_tow.micro.solve'\n"
            "assert mt.Scene.paper().tow.packing == 'square'\n"
            "from multiscale_tow import solve, packing, Scene, SceneError, __version__\n"
            "assert packing.square(0.8e-3, 0.1e-3, 10e-6).shape == (640, 2)\n"
            "assert {'solve', 'packing'} <= set(dir(mt))")
    # the solver needs scipy.spatial (contact search, coating outline), no xarray
    # until a result is made
    assert _loaded_after(code) == ["scipy.spatial"]


def test_unknown_attribute_is_an_attribute_error():
    import multiscale_tow
    with pytest.raises(AttributeError, match="no_such_name"):
        multiscale_tow.no_such_name


def test_micro_command_writes_its_result_without_xarray(tmp_path):
    # a plain `multiscale-tow micro` writes the parts with netCDF4: no xarray, pandas
    # or dask in the process (xarray imports dask.array on building any Dataset)
    scene = tmp_path / "s.toml"
    from multiscale_tow.scene import Scene
    scene.write_text(Scene.paper().replace({"tow.semi_axes": [0.1e-3, 0.05e-3],
                                            "loading.increments": 2}).to_toml())
    out = tmp_path / "r.nc"
    code = ("from multiscale_tow.cli import main\n"
            f"assert main(['micro', {str(scene)!r}, '-q', '-o', {str(out)!r}]) == 0")
    assert [m for m in _loaded_after(code) if m != "scipy.spatial"] == []
    import xarray as xr
    with xr.open_dataset(out) as ds:
        assert ds.attrs["status"] == "completed" and ds.force.sizes["strain"] == 3
