"""Representative size: the periodic cell's stress against its filament count, and the
die tow of the same count beside it, with its belt and without (dry).

The default design's physics (7 µm fibres, Vf0 0.5, the wavy-fibre law with AS4's
waviness, dry: no belt) in a square periodic cell compressed in uniaxial strain by 30 %
in 30 increments, several packing seeds per size; beside it, the default design's base
tow (aspect 4, die, 0.5 µm / 3 GPa belt) scaled to the same filament count, and that tow
without its belt (``dry``: its walls and plates alone). One JSON line per solve, then a
table of the seed means of −σyy [kPa] at 5 / 10 / 20 / 30 % strain with their relative
seed-to-seed standard deviation, the die tows' initial volume fraction 2 diameters
inside their walls (``interior Vf0``), the empty layer along the walls that it implies
(``wall layer``) and the interior's volume fraction at the last strain (nominal 0.714 at
30 %), the relative change of the cell's mean from one size to the next, and the ratios
of the kinds at a size.

    python studies/cell_size.py [--sizes 250 1000 4000] [--seeds 3] [--first-seed 0]
                                [--kinds cell die dry] [--out F.json] [--table F.json ...]
                                [--linear-solver pardiso] [--saddle-escape]
    python studies/cell_size.py --belt-figure belt.png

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
KINDS = ("cell", "die", "dry")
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


def _half_thickness(n):
    """b [m] of the die tow of about ``n`` filaments at Vf0: 2a × 2b = 4 a b, a = 4 b."""
    return math.sqrt(n * math.pi * D * D / 4 / VF0 / 16)


def die(n, seed, belt=True):
    """The default design's base tow (aspect 4, in a die, with its 0.5 µm / 3 GPa belt,
    or dry without ``belt``) of about ``n`` filaments."""
    from multiscale_tow.scene import Scene
    b = _half_thickness(n)
    return Scene.paper().replace(dict(_PHYSICS, **{
        "tow.semi_axes": [4 * b, b], "tow.seed": seed,
        "coating.thickness": 0.5e-6 if belt else 0.0,
        "coating.modulus": 3e9, "loading.lateral": "die"}))


def dry(n, seed):
    """:func:`die` without its belt: the walls and plates alone."""
    return die(n, seed, belt=False)


def interior_vf0(scene, x=None, margin=2.0):
    """The die tow's initial volume fraction ``margin`` diameters inside its walls and
    plates (``packing.covered_fraction``): above the nominal Vf0 by the sparse layer
    the walls leave. ``x``: the reference centres (a solve's ``x_reference``,
    ``y_reference``); by default the scene's packing."""
    from multiscale_tow import packing
    a, b = scene.tow.semi_axes
    m = margin * D
    return packing.covered_fraction(packing.filaments(scene) if x is None else x, D,
                                    (-a + m, -b + m), (a - m, b - m))


def interior_vf_end(ds, margin=2.0):
    """The die tow's volume fraction ``margin`` diameters inside its walls and plates at
    the last strain (from the centres ``solve`` writes with ``output.fields``
    ``"positions"``), beside the nominal one there: how much of the sparse layer along
    the walls the compaction has closed."""
    from multiscale_tow import packing
    import numpy as np
    x = np.c_[ds.x.values[-1], ds.y.values[-1]]
    lo, hi = x.min(axis=0) - D / 2, x.max(axis=0) + D / 2    # walls and plates
    m = margin * D
    return packing.covered_fraction(x, D, lo + m, hi - m)


def wall_layer(n, interior):
    """The thickness δ [diameters] of the layer along the die tow's walls and plates
    that its filaments leave empty, if its interior's volume fraction held up to the
    walls: N a_f = interior · (A − P δ), A = 2a × 2b and P = 2 (2a + 2b), a = 4b."""
    b = _half_thickness(n)
    return (1 - VF0 / interior) * (16 * b * b) / (20 * b) / D


def run_one(kind, scene, n, seed, progress=False):
    import numpy as np
    from multiscale_tow.micro.solve import solve
    if kind != "cell":
        scene = scene.replace({"output.fields": ["force", "coating", "positions"]})
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = solve(scene, progress=progress)
    wall = time.perf_counter() - t0
    p = -ds.stress_yy if kind == "cell" else ds.force / ds.width
    extra = {} if kind == "cell" else {
        "interior_vf0": interior_vf0(scene, np.c_[ds.x_reference, ds.y_reference]),
        "interior_vf_end": interior_vf_end(ds)}
    return {"kind": kind, "filaments": int(ds.attrs["filaments_full_tow"]), "target": n,
            **extra,
            "seed": seed, "status": ds.attrs["status"],
            "linear_solver": ds.attrs["linear_solver"],
            "saddle_escape": bool(scene.solver.saddle_escape),
            "converged": int(ds.converged.sum()), "increments": int(ds.strain.size - 1),
            "wall_s": round(wall, 2), "newton_iterations": int(ds.newton_iterations.sum()),
            "pressure_kPa": {f"{e:.2f}": float(p.sel(strain=e, method="nearest")) / 1e3
                             for e in STRAINS}}


def table(rows):
    """Seed means and relative standard deviations per kind and size, the die tows'
    interior Vf0, and the ratios of the kinds at each size (markdown)."""
    import numpy as np
    out = ["| kind | filaments | seeds | " + " | ".join(f"{e:.0%}" for e in STRAINS)
           + " | interior Vf0 | wall layer / d | interior Vf at the end | median s |",
           "|---" * (len(STRAINS) + 7) + "|"]
    means = {}
    for kind in KINDS:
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
                # (one seed has no scatter: the mean alone, never "± nan")
                cells.append(f"{m:.3g} ± {100 * v.std(ddof=1) / m:.0f} %" if len(v) > 1
                             else f"{m:.3g}")
            inner = [r["interior_vf0"] for r in done if "interior_vf0" in r]
            end = [r["interior_vf_end"] for r in done if "interior_vf_end" in r]
            wall = float(np.median([r["wall_s"] for r in done]))
            out.append(f"| {kind} | {n} | {len(done)} | " + " | ".join(cells)
                       + (f" | {np.mean(inner):.3f} | {wall_layer(n, np.mean(inner)):.2f}"
                          if inner else " | – | –")
                       + (f" | {np.mean(end):.3f}" if end else " | –")
                       + f" | {wall:.1f} |")
    sizes = sorted({n for k, n, _ in means if k == "cell"})
    for a, b in zip(sizes, sizes[1:]):
        change = [abs(means[("cell", b, e)] / means[("cell", a, e)] - 1) for e in STRAINS]
        out.append(f"\ncell mean {a} -> {b}: " + ", ".join(
            f"{e:.0%} {100 * c:.1f} %" for e, c in zip(STRAINS, change)))
    for top, bottom, what in (("dry", "cell", "walls and plates"), ("die", "dry", "belt"),
                              ("die", "cell", "walls, plates and belt")):
        for n in sorted({n for k, n, _ in means if k == top}):
            if (bottom, n, STRAINS[0]) in means:
                out.append(f"{top} / {bottom} at {n} ({what}): " + ", ".join(
                    f"{e:.0%} {means[(top, n, e)] / means[(bottom, n, e)]:.2f}"
                    for e in STRAINS))
    return "\n".join(out)


def belt_figure(path, n=250, seed=0, strains=(0.25, 0.30)):
    """The die tow's belt at two strains, each rod coloured by its Green strain: where
    the belt carries the tow's last strains (``--belt-figure``)."""
    import numpy as np
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from multiscale_tow.micro.model import build_model
    from multiscale_tow.micro.solve import solve
    scene = die(n, seed).replace({"output.fields": ["force", "coating", "positions"]})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = solve(scene, progress=False)
    rods = build_model(scene).rods
    s0 = rods.s_ref * 1e6
    fig, axes = plt.subplots(len(strains), 1, figsize=(11, 2.9 * len(strains)))
    for ax, e in zip(np.atleast_1d(axes), strains):
        k = int(np.argmin(abs(ds.strain.values - e)))
        x = np.c_[ds.x.values[k], ds.y.values[k]] * 1e6
        s = np.linalg.norm(x[rods.j] - x[rods.i], axis=1)
        green = (s * s - s0 * s0) / (2 * s0 * s0)
        for c in x:
            ax.add_patch(plt.Circle(c, D / 2 * 1e6, fc="0.88", ec="0.55", lw=0.3))
        lines = LineCollection(np.stack([x[rods.i], x[rods.j]], axis=1), lw=2.2,
                               array=np.clip(green, 0.0, None) * 100, cmap="viridis")
        ax.add_collection(lines)
        fig.colorbar(lines, ax=ax, label="belt rod Green strain [%]", pad=0.01)
        p = float(ds.force[k] / ds.width[k]) / 1e3
        ax.set_title(f"plate strain {float(ds.strain[k]):.0%}: plate pressure {p:.0f} kPa, "
                     f"largest rod strain {100 * green.max():.2f} %", fontsize=10)
        ax.set_aspect("equal")
        ax.autoscale()
        ax.set_xlabel("x [µm]")
        ax.set_ylabel("y [µm]")
    fig.suptitle(f"The default design's base tow in a die ({int(ds.attrs['filaments_full_tow'])} "
                 f"filaments, seed {seed}, 0.5 µm / 3 GPa belt)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[250, 1000, 4000])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0,
                    help="the packing seeds are FIRST .. FIRST + SEEDS - 1")
    ap.add_argument("--kinds", nargs="+", default=["cell"], choices=KINDS,
                    help="the periodic cell, the die tow of the same count, that tow "
                         "without its belt (dry)")
    ap.add_argument("--out", help="write the rows as JSON here (after every solve)")
    ap.add_argument("--linear-solver", default="auto",
                    choices=("auto", "qdldl", "superlu", "pardiso"),
                    help="solver.linear_solver of every solve (pardiso: the pardiso "
                         "extra, for cells of thousands of filaments)")
    ap.add_argument("--saddle-escape", action="store_true",
                    help="solver.saddle_escape = true for every solve (the projected "
                         "descent's step scaled along a saddle's unstable mode)")
    ap.add_argument("--progress", action="store_true",
                    help="a progress bar per solve (on standard error)")
    ap.add_argument("--table", nargs="+", metavar="F.json",
                    help="print the table of rows written before (no solve)")
    ap.add_argument("--belt-figure", metavar="PNG",
                    help="draw the 250-filament die tow's belt strains at 25 and 30 %% "
                         "(no other solve)")
    args = ap.parse_args(argv)
    if args.belt_figure:
        belt_figure(args.belt_figure)
        return
    if args.table:
        rows = [r for f in args.table for r in json.load(open(f))]
        print(table(rows))
        return
    rows = []
    for n in args.sizes:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            for kind, make in (("cell", cell), ("die", die), ("dry", dry)):
                if kind not in args.kinds:
                    continue
                scene = make(n, seed).replace({"solver.linear_solver": args.linear_solver,
                                               "solver.saddle_escape": args.saddle_escape})
                row = run_one(kind, scene, n, seed, progress=args.progress)
                print(json.dumps(row), flush=True)
                rows.append(row)
                if args.out:            # nothing lost when a long run is stopped
                    with open(args.out, "w") as f:
                        json.dump(rows, f, indent=1)
    print(table(rows))


if __name__ == "__main__":
    main()
