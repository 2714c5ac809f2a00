"""Time to the answer on the real workload: the default design's base scene in a die and
the periodic cell of the same physics, at several filament counts; with ``--before
DIR`` the same cases also on another checkout (the "before" of a change), side by side
in one run.

Each solve runs in a fresh process (``python -c``), so that a case's time includes
what a user's process pays (the imports). Per case: the process's wall time, the solve's (model,
packing and ``solve``), the process's CPU time, the Newton iterations and the
increments converged; medians of ``--repeat`` runs. "load" is the CPU seconds the
whole machine was busy per wall second (1.0: the case alone on one of the 2 cores;
above: other work shared the machine). The last lines give the scaling exponent of
the solve time between the sizes run (``t ∝ N^p``, a least-squares fit in log-log).

The die case is ``studies/cell_size.py``'s ``die(n, seed)`` (the default design's base
tow, aspect 4, its belt, scaled to about n filaments; at 250 it is the base scene),
the cell case its ``cell(n, seed)`` (a square periodic cell in uniaxial strain, no belt).

``--linear-solvers auto pardiso`` runs this checkout's cases once with each
``solver.linear_solver`` (PARDISO: the ``pardiso`` extra) and gives their ratios; with
``--before`` the other checkout runs with each of them too. ``--saddle-escape off on``
runs them with ``solver.saddle_escape`` off and on (the other checkout: off).

``--stages`` times instead what a fresh process of the first kind and size pays before
its first Newton iteration and in its solves, stage by stage: the imports in the
order the solve makes them, then two solves of the same scene (the second is the warm
solve; the first's excess is what the first calls load).

Run: ``python studies/bench_speed.py [--sizes 250 1000] [--kinds die cell]
[--before DIR] [--linear-solvers auto ...] [--saddle-escape off on] [--repeat 3]
[--seed 0] [--json F.json] [--stages]``.
Prints a Markdown table.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _machine import busy_s  # noqa: E402

CHILD = r"""
import json, resource, sys, time, warnings
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[1])
import cell_size
import multiscale_tow
from multiscale_tow.micro.solve import solve
kind, n, seed = sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
keys = {"solver.linear_solver": sys.argv[5]}
if sys.argv[6] == "on":
    keys["solver.saddle_escape"] = True
scene = getattr(cell_size, kind)(n, seed).replace(keys)
t1 = time.perf_counter()
with warnings.catch_warnings():
    warnings.simplefilter("ignore", RuntimeWarning)
    ds = solve(scene, progress=False)
t2 = time.perf_counter()
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"package": multiscale_tow.__file__, "solve_s": t2 - t1, "before_s": t1 - t0,
                  "cpu_s": ru.ru_utime + ru.ru_stime,
                  "filaments": int(ds.attrs["filaments_full_tow"]),
                  "iterations": int(ds.newton_iterations.sum()),
                  "converged": int(ds.converged.sum()), "increments": int(ds.strain.size - 1),
                  "status": ds.attrs["status"],
                  "force_end": float(ds.force.values[-1]),
                  "stress_yy_end": float(ds.stress_yy.values[-1])}))
"""


#: ``--stages``: one fresh process timing what it pays before and in its solves, stage by
#: stage (the imports in the order the solve would make them, then two solves of the
#: same scene: the second's is the warm solve, the first's excess the first calls)
STAGES = r"""
import time
marks = [("start", time.perf_counter())]
def mark(name):
    marks.append((name, time.perf_counter()))
import importlib.util, json, sys, warnings
import numpy, scipy.sparse
mark("numpy and scipy.sparse")
sys.path.insert(0, sys.argv[1])
import cell_size
from multiscale_tow.micro.solve import solve
mark("multiscale_tow.micro")
import xarray
mark("xarray (with pandas)")
if importlib.util.find_spec("dask") is not None:
    import dask.array
    mark("dask.array (xarray imports it at its first variable where dask is installed)")
from multiscale_tow.micro import kernels
if kernels.KERNELS == "numba":
    import numba
    mark("numba")
scene = getattr(cell_size, sys.argv[2])(int(sys.argv[3]), int(sys.argv[4]))
mark("the scene")
with warnings.catch_warnings():
    warnings.simplefilter("ignore", RuntimeWarning)
    solve(scene, progress=False)
    mark("first solve")
    solve(scene, progress=False)
    mark("second solve")
print(json.dumps([[b[0], b[1] - a[1]] for a, b in zip(marks, marks[1:])]))
"""


def _child(script, args, code=None, what=""):
    """Run ``script`` (``python -c``) with ``args`` in a fresh process of this checkout's
    code (``code`` None) or of the checkout at ``code``: (the JSON of its last line of
    output, its wall time [s]). The checkout's package comes first on the path, and the
    child starts outside any checkout (``python -c`` puts its working directory ahead
    of PYTHONPATH)."""
    here = os.path.dirname(os.path.abspath(__file__))
    env = dict(os.environ, PYTHONPATH=os.path.abspath(code or os.path.join(here, "..")))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as cwd:
        out = subprocess.run([sys.executable, "-c", script, here, *map(str, args)],
                             env=env, capture_output=True, text=True, cwd=cwd)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"{what} ({code or 'this checkout'}) failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1]), wall


def stages(kind, n, seed, repeat):
    """``repeat`` fresh processes of :data:`STAGES`: ``{stage: [seconds, ...]}`` in the
    stages' order, plus ``"process"`` (each process's wall time, start-up included)."""
    out = {}
    for _ in range(repeat):
        marks, wall = _child(STAGES, (kind, n, seed), what=f"--stages {kind} {n}")
        for name, sec in marks:
            out.setdefault(name, []).append(sec)
        out.setdefault("process", []).append(wall)
    return out


def stage_table(times):
    """The Markdown table of :func:`stages`' medians: each stage, the libraries and
    first calls before the warm solve (every import, and the first solve less the
    second), and the process."""
    med = {k: statistics.median(v) for k, v in times.items()}
    lines = ["| stage | s (median) |", "|---|---|"]
    for k, v in med.items():
        if k != "process":
            lines.append(f"| {k} | {v:.3f} |")
    imports = sum(v for k, v in med.items()
                  if k not in ("process", "the scene", "first solve", "second solve"))
    first = med["first solve"] - med["second solve"]
    lines.append(f"| the first solve less the second (first calls: numba's cached code, "
                 f"xarray's first dataset) | {first:.3f} |")
    lines.append(f"| **libraries and first calls before the warm solve** | "
                 f"**{imports + first:.3f}** |")
    lines.append(f"| the process, start-up included | {med['process']:.3f} |")
    return "\n".join(lines)


def run_case(kind, n, code, seed, linear_solver="auto", label=None, escape="off"):
    """One solve in a fresh process, of this checkout's code (``code`` None) or of the
    checkout at ``code``, with ``solver.linear_solver`` set to ``linear_solver`` (and
    ``solver.saddle_escape`` on where ``escape`` is ``"on"``)."""
    b0 = busy_s()
    row, wall = _child(CHILD, (kind, n, seed, linear_solver, escape), code, f"{kind} {n}")
    row.update(kind=kind, target=n, code=label or ("before" if code else "this"),
               saddle_escape=escape,
               process_s=wall,
               load=(busy_s() - b0) / wall)
    return row


def exponent(sizes, times):
    """p of t ∝ N^p, least squares in log-log."""
    x = [math.log(s) for s in sizes]
    y = [math.log(t) for t in times]
    mx, my = statistics.fmean(x), statistics.fmean(y)
    return (sum((a - mx) * (b - my) for a, b in zip(x, y))
            / sum((a - mx) ** 2 for a in x))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[250, 1000])
    ap.add_argument("--kinds", nargs="+", default=["die"], choices=["die", "cell"])
    ap.add_argument("--before", metavar="DIR",
                    help="also run the cases on the checkout at DIR (its PYTHONPATH)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write every run's row here")
    ap.add_argument("--linear-solvers", nargs="+", default=["auto"],
                    choices=["auto", "qdldl", "superlu", "pardiso"],
                    help="run this checkout's cases with each of these "
                         "solver.linear_solver values (the rows say which)")
    ap.add_argument("--saddle-escape", nargs="+", default=["off"], choices=["off", "on"],
                    help="run this checkout's cases with solver.saddle_escape off, on "
                         "or both (the before checkout: off)")
    ap.add_argument("--stages", action="store_true",
                    help="instead: what a fresh process of the first kind and size pays, "
                         "stage by stage (imports, first and second solve), medians of "
                         "--repeat processes")
    args = ap.parse_args(argv)
    if args.stages:
        kind, n = args.kinds[0], args.sizes[0]
        print(f"# {kind} {n}, seed {args.seed}: {args.repeat} fresh processes",
              file=sys.stderr)
        print(stage_table(stages(kind, n, args.seed, args.repeat)))
        return
    rows, summary = [], []
    solvers, escapes = args.linear_solvers, args.saddle_escape
    codes = {}
    for ls in solvers:
        for esc in escapes:
            label = ", ".join(["this"] + ([ls] if len(solvers) > 1 else [])
                              + ([f"escape {esc}"] if esc == "on" or len(escapes) > 1
                                 else []))
            codes[label] = (None, ls, esc)
    if args.before:
        for ls in solvers:
            codes["before" if len(solvers) == 1 else f"before, {ls}"] = (args.before, ls,
                                                                          "off")
    for kind in args.kinds:
        for n in args.sizes:
            # the checkouts alternate run by run: a change of the machine's speed during
            # the benchmark falls on both
            runs = {k: [] for k in codes}
            for _ in range(args.repeat):
                for k, (code, ls, esc) in codes.items():
                    runs[k].append(run_case(kind, n, code, args.seed, ls, k, esc))
            for k in codes:
                rows += runs[k]
                med = {f: statistics.median(r[f] for r in runs[k])
                       for f in ("solve_s", "process_s", "cpu_s", "load")}
                summary.append(dict(runs[k][0], **med))
                print(f"# {kind} {n} {k} ({runs[k][0]['package']}): solve "
                      f"{med['solve_s']:.2f} s, process "
                      f"{med['process_s']:.2f} s ({[round(r['solve_s'], 2) for r in runs[k]]})",
                      file=sys.stderr, flush=True)
    print("| case | filaments | code | solve s | process s | CPU s | iterations | "
          "converged | end force N/m | end −σyy kPa | load |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in summary:
        print(f"| {r['kind']} | {r['filaments']} | {r['code']} | {r['solve_s']:.2f} | "
              f"{r['process_s']:.2f} | {r['cpu_s']:.2f} | {r['iterations']} | "
              f"{r['converged']}/{r['increments']} | {r['force_end']:.5g} | "
              f"{-r['stress_yy_end'] / 1e3:.4g} | {r['load']:.2f} |")
    if len(args.sizes) > 1:
        for kind in args.kinds:
            for k in codes:
                sel = [r for r in summary if r["kind"] == kind and r["code"] == k]
                p = exponent([r["filaments"] for r in sel], [r["solve_s"] for r in sel])
                print(f"\nscaling ({kind}, {k}): solve time ∝ N^{p:.2f} over "
                      f"{[r['filaments'] for r in sel]} filaments")
    # each variant against the first of this checkout, and this checkout against before
    first = next(iter(codes))
    pairs = [(k, first) for k in codes if k != first and not k.startswith("before")]
    if args.before:
        # each of this checkout's variants against the before of its linear solver
        pairs += [(k, "before" if len(solvers) == 1 else f"before, {codes[k][1]}")
                  for k in codes if k.startswith("this")]
    for kind in args.kinds:
        for n in args.sizes:
            for one, other in pairs:
                b, a = (next(r for r in summary if r["kind"] == kind and r["target"] == n
                             and r["code"] == k) for k in (one, other))
                print(f"\n{kind} {n}: {one} / {other} solve time "
                      f"{b['solve_s'] / a['solve_s']:.2f}, process "
                      f"{b['process_s'] / a['process_s']:.2f}; end force "
                      f"{b['force_end']:.6g} vs {a['force_end']:.6g} N/m")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
