"""What each "skip what a scene doesn't need" saves, on the paper scene.

Each variant is solved ``--repeat`` times in this process (the model is rebuilt
every time, so building is included); medians are printed as a Markdown table
together with the ratio to the default.
Run: ``python studies/bench_skips.py [--repeat 5]``
"""
from __future__ import annotations

import argparse
import statistics
import time

import multiscale_tow as mt

VARIANTS = {
    "default (quarter, force + coating)": {},
    "positions stored": {"output.fields": ["force", "coating", "positions"]},
    "no coating (terms leave the assembly)": {"coating.thickness": 0.0},
    "no stability check (no inertia factorisation)": {"solver.stability": False},
    "full tow instead of the quarter": {"tow.symmetry": "full"},
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    mt.solve(mt.Scene.paper())      # warm-up (imports, caches)
    base = None
    print("| variant | time [s] median | ratio to default |")
    print("|---|---|---|")
    for name, changes in VARIANTS.items():
        scene = mt.Scene.paper().replace(changes)
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            mt.solve(scene)
            times.append(time.perf_counter() - t0)
        t = statistics.median(times)
        base = base or t
        print(f"| {name} | {t:.3f} | {t / base:.2f} |", flush=True)


if __name__ == "__main__":
    main()
