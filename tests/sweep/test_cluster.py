"""A sweep on a dask.distributed cluster given by its address (docs/cluster.md): two
worker processes of a ``LocalCluster`` stand in for the machines of a real cluster."""
import os

import numpy as np
import pytest

from multiscale_tow.micro.result import VARIABLES
from multiscale_tow.sweep import Design, run

from tests.conftest import require, small_design

#: three points, four increments, about 25 filaments each: seconds, not minutes
DESIGN = small_design("coating_thickness = [5e-6, 10e-6, 15e-6]", increments=4)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """(scheduler address, the log file of the points the workers computed)."""
    distributed = require("dask.distributed")
    log = tmp_path_factory.mktemp("cluster") / "computed.log"
    saved = os.environ.get("MULTISCALE_TOW_SWEEP_LOG")
    os.environ["MULTISCALE_TOW_SWEEP_LOG"] = str(log)  # the workers inherit it
    try:
        with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                      dashboard_address=None) as lc:
            yield lc.scheduler_address, log
    finally:
        if saved is None:
            os.environ.pop("MULTISCALE_TOW_SWEEP_LOG", None)
        else:
            os.environ["MULTISCALE_TOW_SWEEP_LOG"] = saved


def _computed(log):
    return sorted(int(x) for x in log.read_text().split()) if log.exists() else []


def test_cluster_cube_equals_the_process_pool_cube(cluster, tmp_path):
    address, log = cluster
    design = Design.from_toml_text(DESIGN)
    log.write_text("")
    remote = run(design, tmp_path / "remote.nc", scheduler=address, progress=False,
                 log=lambda m: None)
    assert _computed(log) == [0, 1, 2]
    pool = run(design, tmp_path / "pool.nc", workers=2, progress=False, log=lambda m: None)
    assert (remote.status.values == 1).all()
    for name in list(VARIABLES) + ["status", "error_message", "coating_rupture_strain"]:
        np.testing.assert_array_equal(remote[name].values, pool[name].values, err_msg=name)
    assert remote.attrs["points_done"] == 3
    # the parts are written by the submitting process, next to the cube
    assert len(list((tmp_path / "remote.nc.parts").glob("point_*.nc"))) == 3


def test_cluster_resume_reruns_only_the_missing_point(cluster, tmp_path):
    address, log = cluster
    design = Design.from_toml_text(DESIGN)
    out = tmp_path / "cube.nc"
    first = run(design, out, scheduler=address, progress=False, log=lambda m: None)
    parts = tmp_path / "cube.nc.parts"
    kept = {p.name: p.stat().st_mtime_ns for p in parts.glob("point_*.nc")}
    (parts / "point_000001.nc").unlink()
    del kept["point_000001.nc"]
    log.write_text("")
    messages = []
    again = run(design, out, scheduler=address, progress=False, log=messages.append)
    assert _computed(log) == [1]
    assert any("resuming: 2 of 3 points done" in m for m in messages)
    assert {p.name: p.stat().st_mtime_ns for p in parts.glob("point_*.nc")
            if p.name in kept} == kept
    np.testing.assert_array_equal(again.force.values, first.force.values)
    # nothing missing: nothing runs
    log.write_text("")
    run(design, out, scheduler=address, progress=False, log=messages.append)
    assert _computed(log) == [] and "nothing to do" in messages[-1]
