"""The ``multiscale-tow`` command: parsing and calling, nothing else."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]


def _micro(args):
    from .micro.model import build_model
    from .micro.result import write_netcdf
    from .micro.solve import solve
    from .scene import Scene
    scene = Scene.from_toml(args.scene) if args.scene else Scene.paper()
    if args.plots and "positions" not in scene.output.fields:
        scene = scene.replace({"output.fields": list(scene.output.fields) + ["positions"]})
    model = build_model(scene)
    print(f"micro: {model.n} filaments modelled ({model.full_count} in the full tow), "
          f"{scene.tow.symmetry} model, {scene.loading.increments} increments to "
          f"{100 * scene.loading.final_strain:g} % strain", file=sys.stderr)
    ds = solve(scene, progress=not args.quiet and None, model=model)
    path = write_netcdf(ds, args.output)
    print(f"micro: {ds.attrs['status']}: {ds.attrs['message']} "
          f"({ds.attrs['wall_time']:.2f} s, {int(ds.newton_iterations.sum())} Newton "
          f"iterations); wrote {path}", file=sys.stderr)
    if ds.attrs["first_unstable_strain"] == ds.attrs["first_unstable_strain"]:
        print(f"micro: warning: the tangent is not positive definite from strain "
              f"{ds.attrs['first_unstable_strain']:.4g}: an unstable equilibrium, the "
              "result depends on the algorithm", file=sys.stderr)
    if args.sensitivity:
        from .micro.solve import sensitivity
        spread, runs = sensitivity(scene, ds, model=model)
        ds.attrs["force_spread"] = spread
        write_netcdf(ds, args.output)
        verdict = ("reproducible" if spread < 0.01 else
                   "NOT reproducible: the force depends on the algorithm")
        print(f"micro: sensitivity: force spread {100 * spread:.3g} % over "
              f"{', '.join(runs)}: {verdict}", file=sys.stderr)
    if args.plots:
        from .plots import micro_figures
        for p in micro_figures(ds, model, args.plots):
            print(f"micro: plot {p}", file=sys.stderr)
    return 0 if ds.attrs["status"] != "failed" else 1


def _sweep(args):
    from .sweep import Design, run
    design = Design.from_toml(args.design) if args.design else Design.default()
    n = len(design.points())
    print(f"sweep: {design.kind} design, {n} points over {', '.join(design.names)}; "
          f"output {args.output}", file=sys.stderr)
    t0 = __import__("time").perf_counter()
    cube = run(design, args.output, workers=args.workers, scheduler=args.scheduler,
               force=args.force, progress=not args.quiet and None)
    wall = __import__("time").perf_counter() - t0
    print(f"sweep: {cube.attrs['points_done']} done, {cube.attrs['points_failed']} failed, "
          f"{cube.attrs['points_not_run']} not run ({wall:.1f} s); cube {args.output}",
          file=sys.stderr)
    failed = cube.error_message.values.ravel()
    for i, msg in enumerate(failed):
        if msg:
            print(f"sweep: point {i} failed: {msg.splitlines()[0]}", file=sys.stderr)
    return 0


def _fit(args):
    import warnings
    import xarray as xr
    from .law.fit import fit
    with xr.open_dataset(args.cube) as cube:
        cube = cube.load()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        law = fit(cube, model=args.model, target=args.target,
                  exclude_unstable=args.exclude_unstable,
                  include_irreproducible=args.include_irreproducible)
    law.to_json(args.output)
    ex = law.excluded
    print(f"fit: {ex['used']} of {ex['points']} points used ({ex['failed']} failed, "
          f"{ex['not_converged']} not converged, {ex.get('irreproducible', 0)} not "
          f"reproducible, {ex.get('unstable', 0)} with an indefinite "
          f"tangent{' excluded' if args.exclude_unstable else ' kept'}); "
          f"{len(law.held_out)} held out for the continuum check", file=sys.stderr)
    print(f"{'model':<12} {'CV rms rel. error':>18} {'CV max rel. error':>18}")
    for name, sc in law.cross_validation["all_models"].items():
        rms, mx = sc["rms_relative_error"], sc["max_relative_error"]
        mark = " <- chosen" if name == law.model else ""
        print(f"{name:<12} {_pct(rms):>18} {_pct(mx):>18}{mark}")
    print(f"fit: law {law.model} ({law.target}), monotone: {law.monotone}; wrote {args.output}",
          file=sys.stderr)
    if args.plots:
        from .plots import law_figures
        for p in law_figures(law, cube, args.plots):
            print(f"fit: plot {p}", file=sys.stderr)
    return 0


def _check(args):
    import xarray as xr
    from .law.fit import Law
    from .meso.check import check, summary_table
    from .micro.result import write_netcdf
    law = Law.from_json(args.law)
    with xr.open_dataset(args.cube) as cube:
        cube = cube.load()
    bar = None if args.quiet else _bar_progress("check")
    ds = check(law, cube, args.points, cells_per_thickness=args.cells_per_thickness,
               shear_ratio=args.shear_ratio, progress=bar)
    write_netcdf(ds, args.output)
    print(summary_table(ds))
    print(f"check: wrote {args.output}", file=sys.stderr)
    if args.plots:
        from .plots import check_figures
        for p in check_figures(ds, args.plots):
            print(f"check: plot {p}", file=sys.stderr)
    if ds.attrs["meso_failed"]:
        print(f"check: {ds.attrs['meso_failed']} meso solve(s) failed: "
              + "; ".join(m for m in ds.meso_status.values if "converged" not in m),
              file=sys.stderr)
        return 1
    return 0


def _bar_progress(label):
    def report(done, total):
        print(f"{label}: {done}/{total} points", file=sys.stderr)
    return report


def _pct(v):
    return "diverged" if v is None else f"{100 * v:.2f} %"


def _parse_at(text, law):
    at = {}
    for item in filter(None, (text or "").split(",")):
        key, _, value = item.partition("=")
        if not _:
            raise SystemExit(f"multiscale-tow: error: --at expects name=value, got {item!r}")
        at[key.strip()] = float(value)
    for name in law.regressors.names:   # unset factors: the middle of the fitted range
        if name not in at:
            rng = law.validity[name]
            at[name] = 0.5 * (rng["min"] + rng["max"])
            print(f"export: {name} not given, using the middle of its range: {at[name]:g}",
                  file=sys.stderr)
    return at


def _export(args):
    from .law.export import export
    from .law.fit import Law
    law = Law.from_json(args.law)
    at_list = [_parse_at(a, law) for a in (args.at or [""])]
    files = export(law, args.format, args.output, at_list, units=args.units,
                   strain_max=args.strain_max, points=args.points, vary=args.vary)
    for f in files:
        print(f"export: wrote {f}", file=sys.stderr)
    return 0


def _run(args):
    import time
    from .pipeline import run_pipeline
    from .sweep import Design
    design = Design.from_toml(args.design) if args.design else None
    t0 = time.perf_counter()
    paths, times = run_pipeline(design, args.output, workers=args.workers,
                                progress=not args.quiet and None)
    print(f"run: done in {time.perf_counter() - t0:.1f} s; index {paths['report.md']}",
          file=sys.stderr)
    return 0


def build_parser():
    parser = argparse.ArgumentParser(
        prog="multiscale-tow",
        description="Multiscale mechanics of carbon-fibre tows: filament-scale "
                    "transverse compression and what is built on it.")
    from . import __version__
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("micro", help="solve one scene (filament model, plate compression)",
                       description="Solve one micro scene and write its result as netCDF. "
                                   "With no SCENE, the paper's scene is solved.")
    p.add_argument("scene", nargs="?", default=None, metavar="SCENE.toml",
                   help="scene file (TOML, SI units); default: the paper's scene")
    p.add_argument("-o", "--output", default="micro.nc", metavar="RESULT.nc",
                   help="netCDF file to write (default: micro.nc)")
    p.add_argument("--plots", default=None, metavar="DIR",
                   help="also write the paper's Figs. 4-6 as PNG files into DIR")
    p.add_argument("--sensitivity", action="store_true",
                   help="rerun with a 100x tighter tolerance, twice the increments and the "
                        "other Newton method; store the force spread (attribute "
                        "force_spread) and say whether the result is reproducible (< 1 %%)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_micro)

    p = sub.add_parser("sweep", help="run a design of experiments into a result cube",
                       description="Run every point of a design (grid, Latin hypercube or "
                                   "Sobol) with the micro solver and store the result cube "
                                   "as netCDF. Interrupted sweeps resume with the same "
                                   "command. With no DESIGN, the embedded default design.")
    p.add_argument("design", nargs="?", default=None, metavar="DESIGN.toml",
                   help="design file (TOML); default: the embedded default design")
    p.add_argument("-o", "--output", default="cube.nc", metavar="CUBE.nc",
                   help="result cube to write (default: cube.nc); finished points are "
                        "kept in CUBE.nc.parts/")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: CPU count; 1 = in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a dask.distributed cluster at ADDRESS, or 'local' for a "
                        "LocalCluster of --workers processes")
    p.add_argument("--force", action="store_true",
                   help="discard finished points made with a different design")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep)

    p = sub.add_parser("fit", help="fit a transverse-compression law to a result cube",
                       description="Fit the law models to a cube, score them by "
                                   "cross-validation over design points, and write the "
                                   "best (or the named) law as JSON.")
    p.add_argument("cube", metavar="CUBE.nc")
    p.add_argument("-o", "--output", default="law.json", metavar="LAW.json")
    p.add_argument("--model", default=None,
                   choices=["power", "exponential", "toll", "spline"],
                   help="fit this model only (default: the best by CV error)")
    p.add_argument("--target", default="pressure", choices=["pressure", "stress", "core"],
                   help="pressure = plate force / initial width (default); stress = "
                        "Love-Weber -stress_yy of the tow; core = Love-Weber -stress_yy "
                        "of the central strip (a material law: what `check` needs)")
    p.add_argument("--exclude-unstable", action="store_true",
                   help="leave out points whose tangent was indefinite")
    p.add_argument("--include-irreproducible", action="store_true",
                   help="keep points whose sensitivity check found a force spread > 1 %%")
    p.add_argument("--plots", default=None, metavar="DIR", help="write fit plots into DIR")
    p.set_defaults(func=_fit)

    p = sub.add_parser("export", help="write a law as a table for a forming code",
                       description="Write a fitted law as CSV (+ JSON sidecar), an LS-DYNA "
                                   "deck or an Abaqus material.")
    p.add_argument("law", metavar="LAW.json")
    p.add_argument("--format", required=True, choices=["csv", "lsdyna", "abaqus"])
    p.add_argument("--at", action="append", metavar="NAME=VALUE,...",
                   help="factor values; give --at several times for an LS-DYNA table")
    p.add_argument("--vary", default=None, metavar="NAME",
                   help="the factor an LS-DYNA *DEFINE_TABLE_2D runs over")
    p.add_argument("-o", "--output", required=True, metavar="FILE")
    p.add_argument("--units", default=None, choices=["SI", "mm-ms-kg", "mm-s-tonne"],
                   help="unit system (default: SI for csv/abaqus, mm-s-tonne for lsdyna)")
    p.add_argument("--strain-max", type=float, default=None,
                   help="largest strain of the table (default: the law's validity)")
    p.add_argument("--points", type=int, default=21, help="points of the table (default 21)")
    p.set_defaults(func=_export)

    p = sub.add_parser("check", help="the fitted law in the FiPy continuum model vs micro",
                       description="Run the meso (continuum, FiPy mesh) model with the "
                                   "law as its material at design points the law was not "
                                   "fitted on, compare its plate force and width with the "
                                   "micro results of the cube, print a table and write "
                                   "CHECK.nc (attribute max_relative_force_error).")
    p.add_argument("law", metavar="LAW.json", help="a law fitted with --target core")
    p.add_argument("cube", metavar="CUBE.nc", help="the cube the law was fitted on")
    p.add_argument("--points", default="held-out", metavar="held-out|all|K",
                   help="held-out (default): the points the law never saw; all: every "
                        "usable point; K: the first K held-out points")
    p.add_argument("-o", "--output", default="check.nc", metavar="CHECK.nc")
    p.add_argument("--cells-per-thickness", type=int, default=8, metavar="N",
                   help="meso mesh size: N cells through the quarter's thickness (default 8)")
    p.add_argument("--shear-ratio", type=float, default=None, metavar="G",
                   help="meso shear stiffness C66/C22 (default: the law's stated value)")
    p.add_argument("--plots", default=None, metavar="DIR", help="write check.png into DIR")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_check)

    p = sub.add_parser("run", help="the main job: sweep, fit, exports, plots, report",
                       description="Run the default (or given) design, fit the law, "
                                   "write the LS-DYNA, Abaqus and CSV exports and the "
                                   "plots, and an index report.md. Reruns reuse "
                                   "finished work.")
    p.add_argument("--design", default=None, metavar="FILE",
                   help="design file (default: the embedded default design)")
    p.add_argument("-o", "--output", default="multiscale-tow-out", metavar="DIR",
                   help="output folder (default: ./multiscale-tow-out/)")
    p.add_argument("--workers", type=int, default=None, metavar="N")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)
    return parser


#: module -> its error class that the command reports as a user error (exit status 2)
_ERRORS = {"multiscale_tow.scene": "SceneError", "multiscale_tow.sweep.design": "DesignError",
           "multiscale_tow.sweep.runner": "SweepError", "multiscale_tow.law.fit": "LawError",
           "multiscale_tow.meso.check": "CheckError", "multiscale_tow.meso.mesh": "MeshError"}


def _user_errors():
    # only a module that is loaded can have raised its error: importing the others
    # just to name their classes would cost a subcommand all of them (xarray, FiPy, ...)
    return tuple(getattr(sys.modules[m], name) for m, name in _ERRORS.items()
                 if m in sys.modules) + (FileNotFoundError,)


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except Exception as exc:
        if not isinstance(exc, _user_errors()):
            raise
        print(f"multiscale-tow: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
