"""Run time against error: the solver's accuracy knobs on the paper scene and a random tow.

For each scene a reference is solved with many increments and a tight tolerance;
then every setting of (increments, tolerance, predictor, contact law) is timed
(median of ``--repeat`` runs) and its error against the reference measured: relative
L2 and max error of the force curve (on the reference's strain grid, by linear
interpolation) and the error of the max coating stress at the final strain.
Writes ``OUT/accuracy.nc`` and ``OUT/pareto.png`` and prints a Markdown table.

Run: ``python studies/bench_accuracy.py [--repeat 3] [--out studies/out]``
"""
from __future__ import annotations

import argparse
import itertools
import statistics
import time
from pathlib import Path

import numpy as np
import xarray as xr

import multiscale_tow as mt
from multiscale_tow.micro.model import build_model

SCENES = {
    "paper quarter": {},
    "random Vf 0.6 (full)": {"tow.packing": "random", "tow.symmetry": "full",
                             "tow.semi_axes": [0.4e-3, 0.1e-3]},
}
INCREMENTS = [5, 10, 25, 50]
TOLERANCES = [1e-3, 1e-5, 1e-7]
PREDICTORS = ["secant", "constant"]


def errors(ds, ref):
    f = np.interp(ref.strain.values, ds.strain.values, ds.force.values)
    fr = ref.force.values
    l2 = float(np.linalg.norm(f - fr) / np.linalg.norm(fr))
    mx = float(np.max(np.abs(f - fr)) / np.max(np.abs(fr)))
    c, cr = float(ds.max_coating_stress[-1]), float(ref.max_coating_stress[-1])
    return l2, mx, abs(c - cr) / abs(cr) if cr else np.nan


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="studies/out")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    print("| scene | increments | tolerance | predictor | time [s] | iterations | "
          "force L2 err | force max err | coating err |")
    print("|---|---|---|---|---|---|---|---|---|")
    for sname, changes in SCENES.items():
        base = mt.Scene.paper().replace(changes)
        # the model (packing, interactions) does not depend on the solver's knobs
        model = build_model(base)
        ref = mt.solve(base.replace({"loading.increments": 200, "solver.tolerance": 1e-9}),
                       model=model)
        for inc, tol, pred in itertools.product(INCREMENTS, TOLERANCES, PREDICTORS):
            scene = base.replace({"loading.increments": inc, "solver.tolerance": tol,
                                  "solver.predictor": pred})
            times, ds = [], None
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                ds = mt.solve(scene, model=model)
                times.append(time.perf_counter() - t0)
            ok = ds.attrs["status"] == "completed"
            l2, mx, ce = errors(ds, ref) if ok else (np.nan,) * 3
            t = statistics.median(times)
            rows.append((sname, inc, tol, pred, t, int(ds.newton_iterations.sum()), l2, mx, ce))
            print(f"| {sname} | {inc} | {tol:g} | {pred} | {t:.3f} | {rows[-1][5]} | "
                  f"{l2:.2e} | {mx:.2e} | {ce:.2e} |", flush=True)
    names = ["scene", "increments", "tolerance", "predictor", "time", "iterations",
             "force_l2_error", "force_max_error", "coating_error"]
    cols = list(zip(*rows))
    ds = xr.Dataset({n: ("run", np.array(c)) for n, c in zip(names, cols)})
    for n, u in (("time", "s"), ("force_l2_error", "1"), ("force_max_error", "1"),
                 ("coating_error", "1")):
        ds[n].attrs["units"] = u
    ds.to_netcdf(out / "accuracy.nc")
    _plot(rows, out / "pareto.png")


def _plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for k, sname in enumerate(SCENES):
        pts = [(r[4], r[7]) for r in rows if r[0] == sname and np.isfinite(r[7])]
        pts.sort()
        ax.loglog(*zip(*pts), "o", color=f"C{k}", label=sname, alpha=0.6)
        front, best = [], np.inf
        for t, e in pts:
            if e < best:
                front.append((t, e))
                best = e
        ax.loglog(*zip(*front), "-", color=f"C{k}")
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("max relative force error")
    ax.set_title("run time against error (lines: Pareto front)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


if __name__ == "__main__":
    main()
