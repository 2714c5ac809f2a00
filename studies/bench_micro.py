"""Micro solver benchmark: wall time, Newton iterations and peak memory.

Each case runs in a fresh subprocess (so peak RSS is its own); the "process" time
includes Python start-up and imports, the "solve" time is ``solve`` alone.
Run: ``python studies/bench_micro.py [--repeat 3]``. Prints a Markdown table.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

CASES = {
    "paper quarter (square, 50 inc.)": {},
    "paper full tow (square, 50 inc.)": {"tow.symmetry": "full"},
    "12K full tow (square, a/b = 8)": {"tow.symmetry": "full",
                                         "tow.semi_axes": [1.75e-3, 0.219e-3]},
    "24K full tow (square, a/b = 8)": {"tow.symmetry": "full",
                                         "tow.semi_axes": [2.47e-3, 0.309e-3]},
    "12K full tow (random Vf 0.6)": {"tow.symmetry": "full", "tow.packing": "random",
                                     "tow.semi_axes": [2.0e-3, 0.25e-3]},
}

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
import multiscale_tow as mt
from multiscale_tow.micro.model import build_model
changes = json.loads(sys.argv[1])
scene = mt.Scene.paper().replace(changes)
t1 = time.perf_counter()
model = build_model(scene)
ds = mt.solve(scene, progress=False, model=model)
t2 = time.perf_counter()
print(json.dumps({"filaments": int(model.full_count), "modelled": int(model.n),
                  "solve_s": t2 - t1, "process_s": t2 - t0 + 0.0,
                  "iterations": int(ds.newton_iterations.sum()),
                  "status": ds.attrs["status"], "message": ds.attrs["message"],
                  "force_4_3": float(ds.force.interp(strain=0.043)),
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def run_case(changes):
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(changes)],
                         capture_output=True, text=True, timeout=1800)
    wall = time.perf_counter() - start
    if out.returncode != 0:
        return {"status": "error", "message": out.stderr.strip().splitlines()[-1]}
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["process_s"] = wall
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    args = ap.parse_args(argv)
    print("| case | filaments (modelled) | solve [s] median | process [s] median | "
          "Newton iterations | peak RSS [MB] | status | force at 4.3 % [N/m] |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.cases:
        runs = [run_case(CASES[name]) for _ in range(args.repeat)]
        ok = [r for r in runs if "solve_s" in r]
        if not ok:
            print(f"| {name} | | | | | | {runs[0]['status']}: {runs[0]['message']} | |")
            continue
        r = ok[0]
        print(f"| {name} | {r['filaments']} ({r['modelled']}) | "
              f"{statistics.median(x['solve_s'] for x in ok):.2f} | "
              f"{statistics.median(x['process_s'] for x in ok):.2f} | {r['iterations']} | "
              f"{max(x['peak_rss_mb'] for x in ok):.0f} | {r['status']} | "
              f"{r['force_4_3']:.5g} |", flush=True)
        if r["status"] != "completed":
            print(f"|  | | | | | | {r['message']} | |")


if __name__ == "__main__":
    main()
