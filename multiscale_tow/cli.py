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
    return parser


def main(argv=None):
    from .scene import SceneError
    from .sweep import DesignError, SweepError
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (SceneError, DesignError, SweepError) as exc:
        print(f"multiscale-tow: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
