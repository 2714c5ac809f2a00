"""Held-out tests the fits never saw: an aspect ratio between the fitted levels, and
elliptical against rectangular free tows.

Two free-sided designs of the wavy example's physics (``data/wavy_design.toml``: full
random tows of about 250 filaments of 7 µm, Vf0 0.5, the sizing belt, to 20 %), one of
elliptical and one of rectangular tows, each over aspect ratios 3, 4.5 and 6 and
coating thicknesses 0.2 and 1 µm (fibre modulus 234 GPa, coating modulus 3 GPa), with
``--replicates`` packing seeds per point. For each shape the study runs, through the
command line a user would type:

1. ``multiscale-tow sweep DESIGN.toml -o CUBE.nc``;
2. ``multiscale-tow fit CUBE.nc --target core --hold-out aspect_ratio=4.5``: the core
   law fitted on aspect ratios 3 and 6 only;
3. ``multiscale-tow check core.json CUBE.nc --identify``: the meso material identified
   on the aspect 3 and 6 points, checked at aspect 4.5 (the identified factor there is
   its regression in log aspect, never fitted at 4.5);
4. with ``--material LAW.json`` (a law that carries the material from periodic cells,
   ``fit ... --uniaxial-cells``): ``multiscale-tow check LAW.json CUBE.nc --points all``,
   the material alone at every point (all held out: no tow is in its fit).

It prints a Markdown table of the checks' max relative force errors and width errors
per point, and writes everything into ``--out`` (the designs, cubes, laws and checks,
and ``summary.json``). A step whose output exists is not run again, so an interrupted
study resumes with the same command.

Run: ``python studies/free_shapes.py [--out DIR] [--replicates 5] [--workers 2]
[--material material.json] [--shapes ellipse rectangle]``.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: the default design's wavy-fibre physics and its solver, as TOML sections of a design
#: (``studies/dry_tows.py`` writes them too)
FIBRE_AND_CONTACT = """[base.fiber]
modulus = 234e9

[base.contact]
law = "wavy"
waviness_height = 1.9369e-6
waviness_span = 6.779e-4
"""
SOLVER = """[base.solver]
method = "minimise"
max_iterations = 400
predictor = "tangent"
descent = "projected"
"""

DESIGN = """# free-sided wavy tows, {shape}s: aspect ratios 3, 4.5 and 6 (4.5 held out by the fit)
kind = "grid"
replicates = {replicates}

[base.tow]
semi_axes = [0.1565e-3, 0.0392e-3]
fiber_diameter = 7e-6
packing = "random"
volume_fraction = 0.5
symmetry = "full"
shape = "{shape}"

""" + FIBRE_AND_CONTACT + """
[base.coating]
thickness = 0.5e-6
modulus = 3e9

""" + SOLVER + """
[base.loading]
final_strain = 0.2
increments = 20

[factors]
aspect_ratio = [3.0, 4.5, 6.0]
coating_thickness = [0.2e-6, 1e-6]
"""


def cli(*args, log):
    """Run ``multiscale-tow ARGS`` (this checkout's package); its stderr goes to ``log``."""
    cmd = [sys.executable, "-m", "multiscale_tow.cli", *args]
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    with open(log, "a") as fh:
        fh.write("$ multiscale-tow " + " ".join(args) + "\n")
        fh.flush()
        done = subprocess.run(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT)
    if done.returncode:
        raise SystemExit(f"multiscale-tow {' '.join(args)} failed (exit {done.returncode}); "
                         f"see {log}")
    return time.perf_counter() - t0


def rows(check_path):
    """(aspect, coating thickness, held out, max force error, width error) per point."""
    import xarray as xr
    with xr.open_dataset(check_path) as ds:
        return [dict(aspect_ratio=float(ds.aspect_ratio[k]),
                     coating_thickness_um=float(ds.coating_thickness[k]) * 1e6,
                     held_out=bool(ds.held_out[k]),
                     max_relative_force_error=float(ds.max_relative_force_error[k]),
                     width_error=float(ds.width_error[k]))
                for k in range(ds.sizes["point"])]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="free_shapes")
    ap.add_argument("--replicates", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--material", default=None, metavar="LAW.json",
                    help="a law carrying the material from periodic cells, checked alone")
    ap.add_argument("--shapes", nargs="+", default=["ellipse", "rectangle"],
                    choices=["ellipse", "rectangle"])
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    log = os.path.join(args.out, "commands.log")
    summary = {}
    for shape in args.shapes:
        d = os.path.join(args.out, shape)
        os.makedirs(d, exist_ok=True)
        design, cube = os.path.join(d, "design.toml"), os.path.join(d, "cube.nc")
        core, ident = os.path.join(d, "core.json"), os.path.join(d, "check_identify.nc")
        with open(design, "w") as fh:
            fh.write(DESIGN.format(shape=shape, replicates=args.replicates))
        times = {}
        if not os.path.exists(cube):
            times["sweep_s"] = cli("sweep", design, "-o", cube, "--workers",
                                   str(args.workers), "-q", log=log)
        if not os.path.exists(core):
            times["fit_s"] = cli("fit", cube, "--target", "core", "--hold-out",
                                 "aspect_ratio=4.5", "-o", core, log=log)
        if not os.path.exists(ident):
            times["check_identify_s"] = cli("check", core, cube, "--identify", "-o", ident,
                                            "-q", log=log)
        out = {"times": times, "identify": rows(ident)}
        if args.material:
            mat = os.path.join(d, "check_material.nc")
            if not os.path.exists(mat):
                times["check_material_s"] = cli("check", args.material, cube, "--points",
                                                "all", "-o", mat, "-q", log=log)
            out["material"] = rows(mat)
        summary[shape] = out
        with open(os.path.join(args.out, "summary.json"), "w") as fh:
            json.dump(summary, fh, indent=1)
    print("| shape | aspect | coating [µm] | check | held out | max force error | width error |")
    print("|---|---|---|---|---|---|---|")
    for shape, out in summary.items():
        for kind in ("identify", "material"):
            for r in out.get(kind, []):
                if kind == "identify" and not r["held_out"]:
                    continue
                print(f"| {shape} | {r['aspect_ratio']:g} | {r['coating_thickness_um']:g} "
                      f"| {'--identify' if kind == 'identify' else 'material alone'} "
                      f"| {'yes' if r['held_out'] else 'no'} "
                      f"| {100 * r['max_relative_force_error']:.1f} % "
                      f"| {100 * r['width_error']:.2f} % |")
    print(f"(times [s]: {json.dumps({s: o['times'] for s, o in summary.items()})})")


if __name__ == "__main__":
    main()
