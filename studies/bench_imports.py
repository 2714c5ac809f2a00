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

The processes keep a bytecode cache (a temporary ``PYTHONPYCACHEPREFIX``) even where
``PYTHONDONTWRITEBYTECODE`` is set, as an installed package has; ``--as-is`` measures
the environment as it is.
Run: ``python studies/bench_imports.py [--repeat 5] [--as-is]``. Prints a Markdown table;
``-X importtime`` shows where the import time goes.
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from _machine import busy_s  # studies/_machine.py: how busy the machine is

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




#: a run during which other processes kept more than this many cores busy is repeated
MAX_FOREIGN = 0.1
FOREIGN = []        # the other load during the runs kept [cores]


def _run(cmd, env, tries=20):
    for _ in range(tries):
        b0, r0 = busy_s(), resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.time()
        # (in the temporary directory: ``python -c`` puts its working directory first
        # on sys.path, where a checkout would shadow PYTHONPATH or the installed one)
        out = subprocess.run(cmd, capture_output=True, text=True, env=env,
                             cwd=tempfile.gettempdir())
        t1 = time.time()
        b1, r1 = busy_s(), resource.getrusage(resource.RUSAGE_CHILDREN)
        if out.returncode:
            raise RuntimeError(f"{cmd} failed:\n{out.stderr}")
        if b0 is None:
            return t0, t1, out
        own = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
        foreign = max(0.0, (b1 - b0) - own) / (t1 - t0)
        if foreign <= MAX_FOREIGN:
            break
        time.sleep(1)
    FOREIGN.append(foreign)
    return t0, t1, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--as-is", action="store_true",
                    help="run the processes in this environment as it is, without the "
                         "bytecode cache (see below)")
    args = ap.parse_args(argv)
    py = sys.executable
    cli = shutil.which("multiscale-tow") or os.path.join(os.path.dirname(py),
                                                         "multiscale-tow")
    res = {"python -c pass": [], FLOOR: [], "import multiscale_tow": [],
           "micro: first Newton iteration": [], "micro: whole CLI process": []}
    with tempfile.TemporaryDirectory() as tmp:
        nc = os.path.join(tmp, "micro.nc")
        env = dict(os.environ)
        if not args.as_is:
            # an installed package imports from its compiled bytecode; with
            # PYTHONDONTWRITEBYTECODE set (as in some sandboxes) every process would
            # compile the package's sources again: keep a bytecode cache for the run
            env.pop("PYTHONDONTWRITEBYTECODE", None)
            env["PYTHONPYCACHEPREFIX"] = os.path.join(tmp, "pycache")
        _run([py, "-c", FIRST_NEWTON, nc], env)          # warm the file and bytecode caches
        for _ in range(args.repeat):
            t0, t1, _o = _run([py, "-c", "pass"], env)
            res["python -c pass"].append(t1 - t0)
            t0, t1, _o = _run([py, "-c", FLOOR], env)
            res[FLOOR].append(t1 - t0)
            t0, t1, _o = _run([py, "-c", "import multiscale_tow"], env)
            res["import multiscale_tow"].append(t1 - t0)
            t0, t1, out = _run([py, "-c", FIRST_NEWTON, nc], env)
            stamp = [ln for ln in out.stderr.splitlines() if ln.startswith("FIRST_NEWTON")]
            res["micro: first Newton iteration"].append(float(stamp[0].split()[1]) - t0)
            t0, t1, _o = _run([cli, "micro", "-q", "-o", nc], env)
            res["micro: whole CLI process"].append(t1 - t0)
    print(f"paper scene, fresh process per run, median of {args.repeat}"
          + (", environment as it is" if args.as_is else ", with a bytecode cache"))
    print("| from process start to | wall time [s] |")
    print("|---|---|")
    for k, v in res.items():
        print(f"| {k} | {statistics.median(v):.3f} |")
    if FOREIGN:
        print(f"other processes kept up to {max(FOREIGN):.2f} cores busy during the runs "
              f"kept (runs above {MAX_FOREIGN} cores are repeated)")


if __name__ == "__main__":
    main()
