"""Start-up cost: ``import multiscale_tow``, the time to the first Newton iteration of
``multiscale-tow micro`` (the paper scene) and the whole CLI process.

Every number is the median over fresh Python processes, measured from before the
process is started (interpreter start-up included):

* ``import multiscale_tow``: the process ``python -c "import multiscale_tow"``;
* the floor: a process importing only the libraries the solver needs before its first
  iteration (numpy, scipy.sparse with csgraph, scipy.spatial, qdldl);
* first Newton iteration: the CLI's ``main(["micro", ...])`` in a process whose
  ``multiscale_tow.micro.solve.newton`` is wrapped to print the wall clock at its
  first call (the wrapper costs the import of ``multiscale_tow.micro.solve``, which
  the CLI needs before its first iteration anyway);
* CLI process: ``multiscale-tow micro -q -o RESULT.nc`` to its exit, the netCDF
  written.

Run: ``python studies/bench_imports.py [--repeat 5]``. Prints a Markdown table;
``-X importtime`` shows where the import time goes.
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

#: what the solver cannot start without (the floor under the first Newton iteration)
FLOOR = "import numpy, scipy.sparse, scipy.sparse.csgraph, scipy.spatial, qdldl"

FIRST_NEWTON = r"""
import sys, time
import multiscale_tow.micro.solve as _s
_newton = _s.newton
def _first(*a, **k):
    print(f"FIRST_NEWTON {time.time():.6f}", file=sys.stderr, flush=True)
    _s.newton = _newton
    return _newton(*a, **k)
_s.newton = _first
from multiscale_tow.cli import main
sys.exit(main(["micro", "-q", "-o", sys.argv[1]]))
"""


def _run(cmd, env=None):
    t0 = time.time()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    t1 = time.time()
    if out.returncode:
        raise RuntimeError(f"{cmd} failed:\n{out.stderr}")
    return t0, t1, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    py = sys.executable
    cli = shutil.which("multiscale-tow") or os.path.join(os.path.dirname(py),
                                                         "multiscale-tow")
    res = {"python -c pass": [], FLOOR: [], "import multiscale_tow": [],
           "micro: first Newton iteration": [], "micro: whole CLI process": []}
    with tempfile.TemporaryDirectory() as tmp:
        nc = os.path.join(tmp, "micro.nc")
        _run([py, "-c", FIRST_NEWTON, nc])              # warm the file cache
        for _ in range(args.repeat):
            t0, t1, _o = _run([py, "-c", "pass"])
            res["python -c pass"].append(t1 - t0)
            t0, t1, _o = _run([py, "-c", FLOOR])
            res[FLOOR].append(t1 - t0)
            t0, t1, _o = _run([py, "-c", "import multiscale_tow"])
            res["import multiscale_tow"].append(t1 - t0)
            t0, t1, out = _run([py, "-c", FIRST_NEWTON, nc])
            stamp = [ln for ln in out.stderr.splitlines() if ln.startswith("FIRST_NEWTON")]
            res["micro: first Newton iteration"].append(float(stamp[0].split()[1]) - t0)
            t0, t1, _o = _run([cli, "micro", "-q", "-o", nc])
            res["micro: whole CLI process"].append(t1 - t0)
    print(f"paper scene, fresh process per run, median of {args.repeat}")
    print("| from process start to | wall time [s] |")
    print("|---|---|")
    for k, v in res.items():
        print(f"| {k} | {statistics.median(v):.3f} |")


if __name__ == "__main__":
    main()
