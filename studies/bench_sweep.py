"""The default sweep with 1 and 2 workers, and the runner's overhead per point.

The overhead is (runner with 1 worker − the same solves in a plain loop) / points;
the runner then also writes one netCDF per point and assembles the cube.
Run: ``python studies/bench_sweep.py [--repeat 3]``
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import warnings

from multiscale_tow import solve
from multiscale_tow.sweep import Design, run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    design = Design.default()
    points = design.points()
    res = {}
    for label, workers in (("1 worker", 1), ("2 workers", 2)):
        times = []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                run(design, f"{tmp}/cube.nc", workers=workers, progress=False,
                    log=lambda m: None)
                times.append(time.perf_counter() - t0)
        res[label] = statistics.median(times)
    loop = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            for p in points:
                solve(design.scene(p))
        loop.append(time.perf_counter() - t0)
    res["plain loop of solve"] = statistics.median(loop)
    print(f"default sweep: {len(points)} points")
    print("| run | wall time [s] (median of %d) |" % args.repeat)
    print("|---|---|")
    for k, v in res.items():
        print(f"| {k} | {v:.2f} |")
    print(f"speed-up 2 workers / 1 worker: {res['1 worker'] / res['2 workers']:.2f}")
    over = (res["1 worker"] - res["plain loop of solve"]) / len(points)
    print(f"runner overhead per point: {1e3 * over:.1f} ms "
          f"({100 * over * len(points) / res['plain loop of solve']:.1f} % of the solves)")


if __name__ == "__main__":
    main()
