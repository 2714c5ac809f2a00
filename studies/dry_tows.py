"""The material from periodic cells alone on tows without the belt, at growing size.

A material is a bulk property: a tow of a few hundred filaments carries more than it,
through its walls, plates and belt (``docs/cell.md``, "Walls and belt, apart"). Here the
tows have no belt (coating thickness 0, as the cells), so what is left between material
and tow is the plates' (and a die's walls') layer and the tow's size. The designs: the
default design's physics (7 µm fibres, Vf0 0.5, the wavy-fibre law with AS4's waviness),
full random tows of about ``--sizes`` filaments compressed by 25 % in 25 increments (the
material's validity ends at Jt 0.75), aspect ratios 3, 4.5 and 6 (the fibre modulus
stays 234 GPa: the wavy law's forces scale with it, so a modulus level would repeat the
same packings), ``--replicates`` packing seeds a point; one design each for free-sided
ellipses, free-sided rectangles and rectangles in a die (``--kinds``).

For each design and size the study runs, through the command line a user would type:

1. ``multiscale-tow sweep DESIGN.toml -o CUBE.nc``;
2. ``multiscale-tow check MATERIAL.json CUBE.nc --points all``: the material alone at
   every point (all held out: no tow is in its fit).

``--material`` is a law file that carries the material from periodic cells: the main
job's ``multiscale-tow-out/material.json`` (``multiscale-tow run``), or ``fit ...
--uniaxial-cells``'s. The study prints a Markdown table per kind and size: the check's
max relative force error (relative to the curve's peak, the check's measure) and width
error over the points, the aspect ratio 4.5 (between the others) apart, the replicate
means' standard error (the check's ``micro_standard_error``: the reference's noise), and
the pointwise error |F_meso − F_micro| / F_micro of the replicate means at 5 / 10 / 15 /
20 / 25 % strain, the largest over the points. Everything is written into ``--out``
(designs, cubes, checks, ``summary.json``); a step whose output exists is not run again,
so an interrupted study resumes with the same command.

Run: ``python studies/dry_tows.py --material material.json [--out DIR] [--sizes 250
1000] [--replicates 3] [--workers 2] [--kinds ellipse rectangle die]``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from free_shapes import FIBRE_AND_CONTACT, SOLVER, cli  # noqa: E402

D = 7e-6
VF0 = 0.5
STRAINS = (0.05, 0.10, 0.15, 0.20, 0.25)
KINDS = {"ellipse": ("ellipse", "free"), "rectangle": ("rectangle", "free"),
         "die": ("rectangle", "die")}

DESIGN = """# dry wavy tows (no belt) of about {n} filaments: {shape}s, {lateral} sides
kind = "grid"
replicates = {replicates}

[base.tow]
semi_axes = [{a!r}, {b!r}]   # aspect 4, the area of {n} filaments at Vf0 0.5 [m]
fiber_diameter = 7e-6
packing = "random"
volume_fraction = 0.5
symmetry = "full"
shape = "{shape}"

""" + FIBRE_AND_CONTACT + """
[base.coating]
thickness = 0.0                      # no belt, as the periodic cells
modulus = 3e9

""" + SOLVER + """
[base.loading]
lateral = "{lateral}"
final_strain = 0.25
increments = 25

[factors]
aspect_ratio = [3.0, 4.5, 6.0]
"""


def semi_axes(n, shape, aspect=4.0):
    """(a, b) [m] of a tow of about ``n`` filaments at Vf0 0.5 and aspect ``a / b``."""
    area = n * math.pi * D * D / 4 / VF0
    ab = area / (math.pi if shape == "ellipse" else 4.0)
    b = math.sqrt(ab / aspect)
    return aspect * b, b


def design_text(n, kind, replicates):
    shape, lateral = KINDS[kind]
    a, b = semi_axes(n, shape)
    return DESIGN.format(n=n, shape=shape, lateral=lateral, replicates=replicates,
                         a=float(f"{a:.6g}"), b=float(f"{b:.6g}"))


def summarise(check_path):
    """Per point: the factors, the check's errors and the pointwise errors at STRAINS."""
    import numpy as np
    import xarray as xr
    with xr.open_dataset(check_path) as ds:
        out = []
        strain = ds.strain.values
        for k in range(ds.sizes["point"]):
            micro, meso = ds.force_micro.values[k], ds.force_meso.values[k]
            at = [int(np.argmin(abs(strain - e))) for e in STRAINS]
            point = {"aspect_ratio": float(ds.aspect_ratio[k]),
                     "micro_standard_error": float(ds.micro_standard_error[k]),
                     # every plate position of the meso solve converged, or why not
                     "status": ("completed" if np.all(ds.converged_meso.values[k] == 1)
                                and np.isfinite(ds.max_relative_force_error.values[k])
                                else str(ds.meso_status.values[k])),
                     "max_relative_force_error": float(ds.max_relative_force_error[k]),
                     "width_error": float(ds.width_error[k]),
                     "pointwise": [float(abs(meso[i] - micro[i]) / micro[i])
                                   if micro[i] > 0 else None for i in at]}
            out.append(point)
        return out


def table(summary):
    """The Markdown table of ``summary`` ({kind: {size: [points]}})."""
    head = ("| tows | filaments | points | max force error (peak-relative) | at aspect 4.5 "
            "| reference SE (peak-relative) | width error | "
            + " | ".join(f"{e:.0%}" for e in STRAINS) + " |")
    lines = [head, "|---" * (7 + len(STRAINS)) + "|"]
    for kind, sizes in summary.items():
        for n, points in sizes.items():
            ok = [p for p in points if p["status"] == "completed"]
            if len(ok) < len(points):
                lines.append(f"| {kind} | {n} | {len(points)} | {len(points) - len(ok)} "
                             "meso solves failed | | | | " + " | " * (len(STRAINS) - 1) + " |")
                continue
            mid = [p for p in ok if p["aspect_ratio"] == 4.5]
            err = [p["max_relative_force_error"] for p in ok]
            wid = [p["width_error"] for p in ok]
            sem = [p["micro_standard_error"] for p in ok]
            cells = []
            for j in range(len(STRAINS)):
                v = [p["pointwise"][j] for p in ok if p["pointwise"][j] is not None]
                cells.append(f"{100 * max(v):.0f} %" if v else "–")
            middle = ", ".join(f"{100 * p['max_relative_force_error']:.1f} %" for p in mid)
            lines.append(
                f"| {kind} | {n} | {len(ok)} | {100 * min(err):.1f}–{100 * max(err):.1f} % "
                f"| {middle} | {100 * min(sem):.1f}–{100 * max(sem):.1f} % "
                f"| {100 * min(wid):.2f}–{100 * max(wid):.2f} % | "
                + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--material", required=True, metavar="LAW.json",
                    help="a law carrying the material from periodic cells")
    ap.add_argument("--out", default="dry_tows")
    ap.add_argument("--sizes", type=int, nargs="+", default=[250, 1000])
    ap.add_argument("--replicates", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--kinds", nargs="+", default=list(KINDS), choices=list(KINDS))
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    log = os.path.join(args.out, "commands.log")
    summary, times = {}, {}
    done = os.path.join(args.out, "summary.json")
    if os.path.exists(done):                     # a resumed study keeps the times it had
        with open(done) as fh:
            times = json.load(fh).get("times", {})
    for kind in args.kinds:
        for n in args.sizes:
            d = os.path.join(args.out, f"{kind}_{n}")
            os.makedirs(d, exist_ok=True)
            design, cube = os.path.join(d, "design.toml"), os.path.join(d, "cube.nc")
            check = os.path.join(d, "check.nc")
            with open(design, "w") as fh:
                fh.write(design_text(n, kind, args.replicates))
            t = times.setdefault(f"{kind}_{n}", {})
            if not os.path.exists(cube):
                t["sweep_s"] = round(cli("sweep", design, "-o", cube, "--workers",
                                         str(args.workers), "-q", log=log), 1)
            if not os.path.exists(check):
                t["check_s"] = round(cli("check", args.material, cube, "--points", "all",
                                         "-o", check, "--plots", d, "-q", log=log), 1)
            summary.setdefault(kind, {})[n] = summarise(check)
            with open(os.path.join(args.out, "summary.json"), "w") as fh:
                json.dump({"points": summary, "times": times}, fh, indent=1)
    print(table(summary))
    print(f"(times [s]: {json.dumps(times)})")


if __name__ == "__main__":
    main()
