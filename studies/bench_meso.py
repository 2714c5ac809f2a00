"""Time per meso solve at the default mesh, and its force error against a mesh twice
as fine, on the held-out points of the reference cube.

The material is the core law fitted to ``data/reference_cube.nc``. Each solve (outline,
gmsh mesh, FiPy geometry, Newton increments) is timed ``--repeat`` times; medians.
Run: ``python studies/bench_meso.py [--repeat 3]``
"""
from __future__ import annotations

import argparse
import statistics
import time
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

import multiscale_tow as mt
from multiscale_tow.law.fit import fit
from multiscale_tow.meso.check import material_from_law, meso_for_scene, select_points
from multiscale_tow.sweep.design import apply_factors

CUBE = Path(__file__).parents[1] / "data" / "reference_cube.nc"


def _time(fn, repeat):
    out, times = None, []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cells", type=int, default=8, help="default cells per thickness")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    with xr.open_dataset(CUBE) as cube:
        cube = cube.load()
    law = fit(cube, target="core")
    base = mt.Scene.from_toml_text(cube.attrs["base_scene"])
    _, _, chosen, _ = select_points(law, cube, "held-out")
    strains = cube.strain.values
    rows = []
    cases = [(", ".join(f"{k.split('.')[-1]}={v:g}" for k, v in f.items()),
              apply_factors(base, f), material_from_law(law, f)) for _, f in chosen]
    for name, scene, mat in cases:
        coarse, t = _time(lambda: meso_for_scene(scene, mat, strains,
                                                 cells_per_thickness=args.cells), args.repeat)
        fine, t2 = _time(lambda: meso_for_scene(scene, mat, strains,
                                                cells_per_thickness=2 * args.cells), 1)
        err = np.max(np.abs(coarse.force.values - fine.force.values)) / fine.force.values.max()
        rows.append((name, coarse.attrs["cells"], t, fine.attrs["cells"], t2, err))
    print(f"| point | cells | time [s] | cells ×2 | time ×2 [s] | force error vs ×2 |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:.3f} | {r[3]} | {r[4]:.3f} | {100 * r[5]:.2f} % |")
    print(f"median time per point: {statistics.median(r[2] for r in rows):.3f} s; "
          f"max force error vs mesh ×2: {100 * max(r[5] for r in rows):.2f} %")


if __name__ == "__main__":
    main()
