"""Representative size: the periodic cell's stress against its filament count, and the
die tow of the same count beside it.

The default design's physics (7 µm fibres, Vf0 0.5, the wavy-fibre law with AS4's
waviness, dry: no belt) in a square periodic cell compressed in uniaxial strain by 30 %
in 30 increments, several packing seeds per size; beside it, the default design's base
tow (aspect 4, die, 0.5 µm / 3 GPa belt) scaled to the same filament count. One JSON
line per solve, then a table of the seed means of −σyy [kPa] at 5 / 10 / 20 / 30 %
strain with their relative seed-to-seed standard deviation, and the relative change of
the cell's mean from one size to the next.

    python studies/cell_size.py [--sizes 250 1000 4000] [--seeds 3] [--first-seed 0]
                                [--kinds cell die] [--out F.json] [--table F.json ...]

(``--first-seed`` splits one size's seeds over several processes; ``--table`` joins
their rows.)
"""
from __future__ import annotations

import argparse
import json
import math
import time
import warnings

D = 7e-6
VF0 = 0.5
STRAINS = (0.05, 0.10, 0.20, 0.30)
_PHYSICS = {"tow.fiber_diameter": D, "tow.packing": "random", "tow.volume_fraction": VF0,
            "tow.symmetry": "full", "tow.shape": "rectangle", "fiber.modulus": 234e9,
            "contact.law": "wavy", "contact.waviness_height": 1.9369e-6,
            "contact.waviness_span": 6.779e-4, "solver.method": "minimise",
            "solver.max_iterations": 400, "solver.predictor": "tangent",
            "solver.descent": "projected", "loading.final_strain": 0.3,
            "loading.increments": 30}


def cell(n, seed, path="uniaxial"):
    """A square periodic cell of about ``n`` filaments."""
    from multiscale_tow.scene import Scene
    half = math.sqrt(n * math.pi * D * D / 4 / VF0) / 2
    return Scene.paper().replace(dict(_PHYSICS, **{
        "tow.semi_axes": [half, half], "tow.seed": seed, "coating.thickness": 0.0,
        "loading.lateral": "periodic", "loading.path": path}))


def die(n, seed):
    """The default design's base tow (aspect 4, in a die, with its belt) of about
    ``n`` filaments."""
    from multiscale_tow.scene import Scene
    b = math.sqrt(n * math.pi * D * D / 4 / VF0 / 16)   # 2a x 2b = 4 a b, a = 4 b
    return Scene.paper().replace(dict(_PHYSICS, **{
        "tow.semi_axes": [4 * b, b], "tow.seed": seed, "coating.thickness": 0.5e-6,
        "coating.modulus": 3e9, "loading.lateral": "die"}))


def run_one(kind, scene, n, seed):
    from multiscale_tow.micro.solve import solve
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = solve(scene, progress=False)
    wall = time.perf_counter() - t0
    p = -ds.stress_yy if kind == "cell" else ds.force / ds.width
    return {"kind": kind, "filaments": int(ds.attrs["filaments_full_tow"]), "target": n,
            "seed": seed, "status": ds.attrs["status"],
            "converged": int(ds.converged.sum()), "increments": int(ds.strain.size - 1),
            "wall_s": round(wall, 2), "newton_iterations": int(ds.newton_iterations.sum()),
            "pressure_kPa": {f"{e:.2f}": float(p.sel(strain=e, method="nearest")) / 1e3
                             for e in STRAINS}}


def table(rows):
    """Seed means and relative standard deviations per kind and size (markdown)."""
    import numpy as np
    out = ["| kind | filaments | seeds | " + " | ".join(f"{e:.0%}" for e in STRAINS)
           + " | median s |", "|---" * (len(STRAINS) + 4) + "|"]
    means = {}
    for kind in ("cell", "die"):
        for n in sorted({r["target"] for r in rows if r["kind"] == kind}):
            done = [r for r in rows if r["kind"] == kind and r["target"] == n
                    and r["status"] == "completed"]
            if not done:
                continue
            cells = []
            for e in STRAINS:
                v = np.array([r["pressure_kPa"][f"{e:.2f}"] for r in done])
                m = v.mean()
                means[(kind, n, e)] = m
                sd = v.std(ddof=1) / m if len(v) > 1 else float("nan")
                cells.append(f"{m:.3g} ± {100 * sd:.0f} %")
            wall = float(np.median([r["wall_s"] for r in done]))
            out.append(f"| {kind} | {n} | {len(done)} | " + " | ".join(cells)
                       + f" | {wall:.1f} |")
    sizes = sorted({n for k, n, _ in means if k == "cell"})
    for a, b in zip(sizes, sizes[1:]):
        change = [abs(means[("cell", b, e)] / means[("cell", a, e)] - 1) for e in STRAINS]
        out.append(f"\ncell mean {a} -> {b}: " + ", ".join(
            f"{e:.0%} {100 * c:.1f} %" for e, c in zip(STRAINS, change)))
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[250, 1000, 4000])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0,
                    help="the packing seeds are FIRST .. FIRST + SEEDS - 1")
    ap.add_argument("--kinds", nargs="+", default=["cell"], choices=["cell", "die"],
                    help="the periodic cell, the die tow of the same count, or both")
    ap.add_argument("--out", help="write the rows as JSON here")
    ap.add_argument("--table", nargs="+", metavar="F.json",
                    help="print the table of rows written before (no solve)")
    args = ap.parse_args(argv)
    if args.table:
        rows = [r for f in args.table for r in json.load(open(f))]
        print(table(rows))
        return
    rows = []
    for n in args.sizes:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            for kind, make in (("cell", cell), ("die", die)):
                if kind not in args.kinds:
                    continue
                row = run_one(kind, make(n, seed), n, seed)
                print(json.dumps(row), flush=True)
                rows.append(row)
    print(table(rows))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
