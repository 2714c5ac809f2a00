"""The ``multiscale-tow`` command: parsing and calling, nothing else."""
from __future__ import annotations

import argparse
import sys
import time

from .io import Refused, load_law, open_cube, open_netcdf

__all__ = ["main", "build_parser", "EXIT_FAILED_POINTS"]

#: exit status of ``sweep`` and ``run`` when they finished but some design points failed
#: (or were not run); the cube is kept, the failed points are in it (status 2)
EXIT_FAILED_POINTS = 3


def _micro(args):
    from .micro.model import build_model
    from .micro.result import write_netcdf
    from .micro.solve import solve_parts
    from .scene import Scene
    scene = Scene.from_toml(args.scene) if args.scene else Scene.paper()
    if args.plots and "positions" not in scene.output.fields:
        scene = scene.replace({"output.fields": list(scene.output.fields) + ["positions"]})
    model = build_model(scene)
    print(f"micro: {model.n} filaments modelled ({model.full_count} in the full tow), "
          f"{scene.tow.symmetry} model, {scene.loading.increments} increments to "
          f"{100 * scene.loading.final_strain:g} % strain", file=sys.stderr)
    # the parts, written without xarray: a plain run needs no Dataset (xarray, pandas
    # and dask: 0.57 s of the paper quarter's 1.49 s process)
    parts = solve_parts(scene, progress=not args.quiet and None, model=model)
    path = write_netcdf(parts, args.output)
    attrs = parts.attrs
    print(f"micro: {attrs['status']}: {attrs['message']} "
          f"({attrs['wall_time']:.2f} s, {int(parts.data['newton_iterations'][1].sum())} "
          f"Newton iterations); wrote {path}", file=sys.stderr)
    if attrs["first_unstable_strain"] == attrs["first_unstable_strain"]:
        print(f"micro: warning: the tangent is not positive definite from strain "
              f"{attrs['first_unstable_strain']:.4g}: an unstable equilibrium, the "
              "result depends on the algorithm", file=sys.stderr)
    if not (args.sensitivity or args.plots):
        return 0 if attrs["status"] != "failed" else 1
    ds = parts.to_dataset()
    if args.sensitivity:
        from .micro.sensitivity import sensitivity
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
    t0 = time.perf_counter()
    cube = run(design, args.output, workers=args.workers, scheduler=args.scheduler,
               force=args.force, progress=not args.quiet and None,
               retry_failed=args.retry_failed)
    wall = time.perf_counter() - t0
    print(f"sweep: {cube.attrs['points_done']} done, {cube.attrs['points_failed']} failed, "
          f"{cube.attrs['points_not_run']} not run ({wall:.1f} s); cube {args.output}",
          file=sys.stderr)
    failed = cube.error_message.values.ravel()
    for i, msg in enumerate(failed):
        if msg:
            print(f"sweep: point {i} failed: {msg.splitlines()[0]}", file=sys.stderr)
    return _points_status("sweep", cube, args.output)


def _points_status(label, cube, path):
    """0 if every design point was solved, else EXIT_FAILED_POINTS (the cube is kept)."""
    bad = int(cube.attrs.get("points_failed", 0)) + int(cube.attrs.get("points_not_run", 0))
    if bad:
        print(f"{label}: {bad} design point(s) failed or not run: exit status "
              f"{EXIT_FAILED_POINTS}; the cube {path} is kept with them", file=sys.stderr)
        return EXIT_FAILED_POINTS
    return 0


def _fit(args):
    import warnings
    from .describe import fit_counts, percent, support_text
    from .law.fit import fit
    cube = open_cube(args.cube)
    hold_out = _hold_out(args.hold_out)
    if args.uniaxial_cells or args.pure_shear_cells:
        if hold_out is not None:
            raise Refused("--hold-out chooses the held-out points of a tow cube's fit; the "
                          "material from cells is fitted on no tow (every tow is held out)")
        law = _fit_cells(args, cube)
    else:
        if args.shear_degree is not None:
            raise Refused("--shear-degree is the material from cells' option: give "
                          "--uniaxial-cells too")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            law = fit(cube, model=args.model, target=args.target or "pressure",
                      exclude_unstable=args.exclude_unstable,
                      include_irreproducible=args.include_irreproducible,
                      **({} if hold_out is None else {"hold_out": hold_out}))
    law.to_json(args.output)
    print("fit: " + fit_counts(law, args.exclude_unstable, args.include_irreproducible),
          file=sys.stderr)
    print(f"{'model':<15} {'CV rms rel. error':>18} {'CV max rel. error':>18} "
          f"{'pointwise worst':>16} {'pointwise median':>17} {'pointwise max':>14} "
          f"{'rising':>7}")
    for name, sc in law.cross_validation["all_models"].items():
        rms, mx = sc["rms_relative_error"], sc["max_relative_error"]
        mark = " <- chosen" if name == law.model else ""
        rising = "-" if rms is None else {True: "yes", False: "no"}.get(sc.get("monotone"), "?")
        print(f"{name:<15} {percent(rms):>18} {percent(mx):>18} "
              f"{percent(sc.get('pointwise_worst')):>16} "
              f"{percent(sc.get('pointwise_median')):>17} "
              f"{percent(sc.get('pointwise_max')):>14} {rising:>7}{mark}")
    from .law.validation import local_error_text
    local = local_error_text(law)
    if local:
        print(f"fit: {law.model}: the CV rms/max are relative to each curve's peak, the "
              "pointwise ones (which choose the law) to p_micro; " + local, file=sys.stderr)
    if support_text(law):
        print("fit: " + support_text(law), file=sys.stderr)
    from .law.cell_material import material_text
    if material_text(law):
        print("fit: " + material_text(law), file=sys.stderr)
    print(f"fit: law {law.model} ({law.target}), monotone: {law.monotone}; wrote {args.output}",
          file=sys.stderr)
    if args.plots:
        from .plots import law_figures
        for p in law_figures(law, cube, args.plots):
            print(f"fit: plot {p}", file=sys.stderr)
    return 0


def _hold_out(items):
    """``--hold-out FACTOR=VALUE`` (repeated) as ``{factor: [values]}``, or None."""
    if not items:
        return None
    out = {}
    for item in items:
        name, eq, value = item.partition("=")
        try:
            v = float(value)
        except ValueError:
            v = None
        if not eq or not name.strip() or v is None or v != v or abs(v) == float("inf"):
            raise Refused(f"--hold-out {item!r}: give FACTOR=VALUE, e.g. "
                          "--hold-out aspect_ratio=4.5")
        out.setdefault(name.strip(), []).append(v)
    return out


def _fit_cells(args, cube):
    """``fit --uniaxial-cells``: the compaction law of the biaxial cells carrying the
    material identified from cells."""
    import warnings
    from .law.cell_material import SHEAR_DEGREE, fit_material
    if not args.uniaxial_cells:
        raise Refused("--pure-shear-cells completes the material of --uniaxial-cells: "
                      "give both (with the biaxial cells' cube as CUBE.nc)")
    if args.target not in (None, "core"):
        raise Refused(f"--target {args.target}: the material from cells is fitted with the "
                      "biaxial cells' compaction (target core); leave --target out")
    if args.exclude_unstable or args.include_irreproducible:
        raise Refused("--exclude-unstable and --include-irreproducible are options of a "
                      "plate-compression fit, not of the material from cells")
    degree = SHEAR_DEGREE if args.shear_degree is None else args.shear_degree
    uniaxial = open_cube(args.uniaxial_cells)
    pure = open_cube(args.pure_shear_cells) if args.pure_shear_cells else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return fit_material(cube, uniaxial, pure, degree, model=args.model)


def _check(args):
    from .meso.check import check, summary_table
    from .micro.result import write_netcdf
    law = load_law(args.law)
    cube = open_cube(args.cube)
    bar = None if args.quiet else _bar_progress("check")
    ds = check(law, cube, args.points, cells_per_thickness=args.cells_per_thickness,
               shear_ratio=args.shear_ratio, identify_material=args.identify, progress=bar)
    write_netcdf(ds, args.output)
    print(summary_table(ds))
    print(f"check: wrote {args.output}", file=sys.stderr)
    if args.plots:
        from .plots import check_figures
        for p in check_figures(ds, args.plots):
            print(f"check: plot {p}", file=sys.stderr)
    if "material" in ds.attrs:
        print(f"check: the material {ds.attrs['material']}: {ds.attrs['held_out_points']}; "
              f"compared to strain {ds.attrs['strain_max_checked']:.4g} "
              f"({ds.attrs['strain_limit']})", file=sys.stderr)
    elif not args.identify and ds.attrs.get("lateral") == "free":
        print("check: free sides: the core law alone can miss the whole tow's force "
              "(28-44 % on free random wavy tows); --identify fits a factor of strain "
              "and aspect ratio on the fitting points first (a diagnostic: it depends on "
              "the tow's shape, so it is no material, and run does not use it)",
              file=sys.stderr)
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


def _parse_at(text):
    """``NAME=VALUE,...`` as {name: float}; ``Refused`` naming the bad item."""
    at = {}
    for item in filter(None, (text or "").split(",")):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise Refused(f"--at expects NAME=VALUE[,NAME=VALUE...], got {item!r}")
        try:
            v = float(value)
        except ValueError:
            raise Refused(f"--at {key}={value}: {value.strip()!r} is not a number") from None
        if key in at:
            raise Refused(f"--at gives {key} twice in {text!r}")
        at[key] = v
    return at


def _export(args):
    from .law.export import check_at, check_options, export
    law = load_law(args.law)
    at_list = [_parse_at(a) for a in (args.at or [""])]
    options = dict(axial_modulus=args.axial_modulus, shear_ratio=args.shear_ratio,
                   longitudinal_shear=args.longitudinal_shear, density=args.density,
                   textile=args.textile, voxels=args.voxels)
    check_options(args.format, at_list, args.vary, args.band, strain_max=args.strain_max,
                  points=args.points, **options)
    for at in at_list:       # refuse before anything is written; say what was assumed
        _, notes = check_at(law, at, args.extrapolate, args.strain_max, args.at_defaults)
        for n in notes:
            print(f"export: {n}", file=sys.stderr)
    files = export(law, args.format, args.output, at_list, units=args.units,
                   strain_max=args.strain_max, points=args.points, vary=args.vary,
                   band=args.band, extrapolate=args.extrapolate, defaults=args.at_defaults,
                   **options)
    for f in files:
        print(f"export: wrote {f}", file=sys.stderr)
    return 0


def _run(args):
    from .pipeline import run_pipeline
    from .sweep import Design
    if args.design and args.design_option and args.design != args.design_option:
        raise Refused(f"two designs given: {args.design} and --design {args.design_option}")
    path = args.design or args.design_option
    design = Design.from_toml(path) if path else None
    if design is not None and design.string_factors:
        name = design.string_factors[0]
        raise Refused(f"factor {name!r} has string levels: run fits a law, which is a "
                      "function of numeric factors; sweep this design with "
                      "multiscale-tow sweep, or run one design per level (the factor "
                      "set in [base])")
    t0 = time.perf_counter()
    paths, times = run_pipeline(design, args.output, workers=args.workers,
                                progress=not args.quiet and None,
                                retry_failed=args.retry_failed, force=args.force)
    print(f"run: done in {time.perf_counter() - t0:.1f} s; index {paths['report.md']}",
          file=sys.stderr)
    cube = open_cube(paths["cube.nc"])
    status = _points_status("run", cube, paths["cube.nc"])
    for name in sorted(n for n in paths if n.startswith("cells_")):
        # a failed cell is a failed point too (the material is fitted without it)
        status = max(status, _points_status("run", open_cube(paths[name]), paths[name]))
    if status == 0 and "check.nc" in paths:
        chk = open_netcdf(paths["check.nc"], "check result")
        if int(chk.attrs.get("meso_failed", 0)):
            from .meso.check import error_text
            print(f"run: {error_text(chk)}: exit status 1; everything else is written",
                  file=sys.stderr)
            return 1
    return status


def _describe(args):
    from .describe import describe
    print(describe(args.file))
    return 0


def build_parser():
    parser = argparse.ArgumentParser(
        prog="multiscale-tow",
        description="Multiscale mechanics of carbon-fibre tows: filament-scale "
                    "transverse compression and what is built on it.")
    from ._version import __version__
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_add_micro, _add_sweep, _add_fit, _add_export, _add_check, _add_run,
                _add_describe):
        add(sub)
    return parser


# -- options that several subcommands share ------------------------------------------
def _add_design(p):
    p.add_argument("design", nargs="?", default=None, metavar="DESIGN.toml",
                   help="design file (TOML); default: the embedded default design")


def _add_workers(p, help):
    p.add_argument("--workers", type=int, default=None, metavar="N", help=help)


def _add_force(p, help):
    p.add_argument("--force", action="store_true", help=help)


def _add_retry_failed(p, help):
    p.add_argument("--retry-failed", action="store_true", help=help)


def _add_plots(p, help):
    p.add_argument("--plots", default=None, metavar="DIR", help=help)


def _add_quiet(p, help="no progress bar"):
    p.add_argument("-q", "--quiet", action="store_true", help=help)


# -- one function per subcommand ------------------------------------------------------
def _add_micro(sub):
    p = sub.add_parser("micro", help="solve one scene (filament model, plate compression)",
                       description="Solve one micro scene and write its result as netCDF. "
                                   "With no SCENE, the paper's scene is solved.")
    p.add_argument("scene", nargs="?", default=None, metavar="SCENE.toml",
                   help="scene file (TOML, SI units); default: the paper's scene")
    p.add_argument("-o", "--output", default="micro.nc", metavar="RESULT.nc",
                   help="netCDF file to write (default: micro.nc)")
    _add_plots(p, "also write the paper's Figs. 4-6 as PNG files into DIR")
    p.add_argument("--sensitivity", action="store_true",
                   help="rerun with a 100x tighter tolerance, twice the increments and the "
                        "other Newton method; store the force spread (attribute "
                        "force_spread) and say whether the result is reproducible (< 1 %%)")
    _add_quiet(p)
    p.set_defaults(func=_micro)


def _add_sweep(sub):
    p = sub.add_parser("sweep", help="run a design of experiments into a result cube",
                       description="Run every point of a design (grid, Latin hypercube or "
                                   "Sobol) with the micro solver and store the result cube "
                                   "as netCDF. Interrupted sweeps resume with the same "
                                   "command. With no DESIGN, the embedded default design.")
    _add_design(p)
    p.add_argument("-o", "--output", default="cube.nc", metavar="CUBE.nc",
                   help="result cube to write (default: cube.nc); finished points are "
                        "kept in CUBE.nc.parts/")
    _add_workers(p, "worker processes (default: CPU count; 1 = in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a dask.distributed cluster at ADDRESS, or 'local' for a "
                        "LocalCluster of --workers processes")
    _add_force(p, "discard finished points made with a different design (other "
                  "factors or scene, another multiscale_tow version, or a changed "
                  "input file such as a tow.filaments CSV)")
    _add_retry_failed(p, "on resume, run the points stored as failed again (by default "
                         "they are kept as failed)")
    _add_quiet(p)
    p.set_defaults(func=_sweep)


def _add_fit(sub):
    p = sub.add_parser("fit", help="fit a transverse-compression law to a result cube",
                       description="Fit the law models to a cube, score them by "
                                   "cross-validation over design points, and write the "
                                   "best (or the named) law as JSON.")
    p.add_argument("cube", metavar="CUBE.nc", help="result cube of multiscale-tow sweep")
    p.add_argument("-o", "--output", default="law.json", metavar="LAW.json",
                   help="law file to write (JSON; default: law.json)")
    p.add_argument("--model", default=None,
                   choices=["power", "exponential", "toll", "spline", "monotone_spline"],
                   help="fit this model only (default: the best by CV error)")
    p.add_argument("--target", default=None,
                   choices=["pressure", "stress", "core", "cell_shear", "cell_pure_shear"],
                   help="pressure = plate force / initial width (default); stress = "
                        "Love-Weber -stress_yy of the tow; core = Love-Weber -stress_yy "
                        "of the central strip (a material law: what `check` needs; of a "
                        "periodic cell, its box); cell_shear = the transverse shear "
                        "modulus of a periodic cell in uniaxial strain; "
                        "cell_pure_shear = the deviator sxx - syy of a periodic cell in "
                        "pure shear")
    p.add_argument("--uniaxial-cells", default=None, metavar="CUBE.nc",
                   help="fit the transverse material identified from periodic cells: "
                        "CUBE.nc is the biaxial cells' cube (its compaction, target "
                        "core), this one the uniaxial cells' (their shear, target "
                        "cell_shear); the law file carries the whole material "
                        "(transverse_material), which export and check then use")
    p.add_argument("--pure-shear-cells", default=None, metavar="CUBE.nc",
                   help="with --uniaxial-cells: the pure-shear cells' cube (target "
                        "cell_pure_shear), which gives the material its shear at constant "
                        "area (mu(1) and the stiffening nu; without it mu(1) = 0)")
    p.add_argument("--shear-degree", type=int, default=None, metavar="N",
                   help="with --pure-shear-cells: the degree of mu(Jt) - mu(1) in 1 - Jt "
                        "(default 2)")
    p.add_argument("--exclude-unstable", action="store_true",
                   help="leave out points whose tangent was indefinite")
    p.add_argument("--include-irreproducible", action="store_true",
                   help="keep points whose sensitivity check found a force spread > 1 %%")
    p.add_argument("--hold-out", action="append", default=None, metavar="FACTOR=VALUE",
                   help="hold out the design points with this factor value instead of "
                        "a random fifth of them (repeat it: values of one factor add "
                        "points, several factors must all match), e.g. "
                        "--hold-out aspect_ratio=4.5 to check a level between the "
                        "fitted ones")
    _add_plots(p, "write fit plots into DIR")
    p.set_defaults(func=_fit)


def _add_export(sub):
    p = sub.add_parser("export", help="write a law as a table or material for a forming code",
                       description="Write a fitted law as CSV (+ JSON sidecar), an LS-DYNA "
                                   "deck, an Abaqus material, an Abaqus deck of the "
                                   "finite-strain tow material (VUMAT, UMAT) or a "
                                   "TexGen unit cell.")
    p.add_argument("law", metavar="LAW.json", help="law file of multiscale-tow fit")
    p.add_argument("--format", required=True,
                   choices=["csv", "lsdyna", "abaqus", "vumat", "umat-fs", "lsdyna-ti",
                            "texgen"],
                   help="csv (+ JSON sidecar), lsdyna (*DEFINE_CURVE + *MAT_057 per "
                        "design point, isotropic), abaqus (*HYPERFOAM material and *USER "
                        "MATERIAL for the shipped UMAT, two materials), vumat "
                        "(Abaqus/Explicit one-element deck + vumat_tow.f), umat-fs "
                        "(Abaqus/Standard, finite strain, + umat_tow_fs.f), lsdyna-ti "
                        "(*MAT_142 transversely isotropic + its curves per design point) "
                        "or texgen (Abaqus voxel deck of a TexGen unit cell, the shipped "
                        "UMAT in its yarns; needs --textile and pytexgen)")
    p.add_argument("--at", action="append", metavar="NAME=VALUE,...",
                   help="the design point: a value for every factor the law depends on "
                        "(inside its validity); give --at several times (with --vary) for "
                        "one LS-DYNA curve and material per point")
    p.add_argument("--at-defaults", default=None, choices=["middle"],
                   help="middle: factors not given take the middle of their fitted range "
                        "(without it a missing factor is an error)")
    p.add_argument("--vary", default=None, metavar="NAME",
                   help="the factor the several --at differ in (LS-DYNA: materials in "
                        "ascending order of it); needs --at at least twice")
    p.add_argument("--extrapolate", action="store_true",
                   help="allow factor values or --strain-max outside the law's validity; "
                        "the file header says so")
    p.add_argument("--band", action="store_true",
                   help="also write the mean minus and plus one seed-to-seed standard "
                        "deviation (needs a law with a 'scatter' entry; csv, lsdyna, "
                        "abaqus)")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="file to write")
    p.add_argument("--units", default=None, choices=["SI", "mm-ms-kg", "mm-s-tonne"],
                   help="unit system (default: SI for csv/abaqus, mm-s-tonne for the "
                        "others)")
    p.add_argument("--strain-max", type=float, default=None, metavar="E",
                   help="largest strain of the table (default: the law's validity); "
                        "vumat, umat-fs: the compaction of the one-element step")
    p.add_argument("--points", type=int, default=None, metavar="N",
                   help="points of the table (default 21); vumat, umat-fs: knots of "
                        "the material's table (default 33; a spline law's own knots)")
    p.add_argument("--axial-modulus", type=float, default=None, metavar="PA",
                   help="vumat, umat-fs, lsdyna-ti: the tow's modulus along the fibres "
                        "[Pa] (default: fibre modulus x Vf0, where the law has a fibre "
                        "modulus)")
    p.add_argument("--shear-ratio", type=float, default=None, metavar="G",
                   help="vumat, umat-fs: the constant transverse shear modulus as a "
                        "fraction, in [0, 1), of the largest one that leaves the law's "
                        "plate compaction pressure >= 0 (default: the law's stated "
                        "value, else 0.1)")
    p.add_argument("--longitudinal-shear", type=float, default=None, metavar="PA",
                   help="vumat, umat-fs: the shear modulus GL along the fibres [Pa] "
                        "(default: shear ratio x the law's secant at its largest strain)")
    p.add_argument("--density", type=float, default=None, metavar="KG_M3",
                   help="vumat, umat-fs, lsdyna-ti, texgen: the tow's density [kg/m^3] "
                        "(default: vumat, umat-fs 1800 x Vf0; lsdyna-ti, texgen 1800, "
                        "the fibre's)")
    p.add_argument("--textile", default=None, metavar="FILE.tg3",
                   help="texgen: the TexGen model (saved by TexGen or "
                        "pytexgen.SaveToXML) whose yarns get the tow material")
    p.add_argument("--voxels", type=int, nargs=3, default=None, metavar=("NX", "NY", "NZ"),
                   help="texgen: voxels of the unit cell's box along x, y, z "
                        "(default 20 20 6)")
    p.set_defaults(func=_export)


def _add_check(sub):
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
    p.add_argument("-o", "--output", default="check.nc", metavar="CHECK.nc",
                   help="check result to write (netCDF; default: check.nc)")
    p.add_argument("--cells-per-thickness", type=int, default=8, metavar="N",
                   help="meso mesh size: N cells through the quarter's thickness (default 8)")
    p.add_argument("--shear-ratio", type=float, default=None, metavar="G",
                   help="meso shear stiffness C66/C22 (default: the law's stated value)")
    p.add_argument("--identify", action="store_true",
                   help="identify the meso material through the meso model on the law's "
                        "fitting points first (the law times a factor of strain and of the "
                        "tow's aspect ratio; free-sided tows, where the core law misses the "
                        "whole tow's force)")
    _add_plots(p, "write check.png into DIR")
    _add_quiet(p, "no progress lines")
    p.set_defaults(func=_check)


def _add_run(sub):
    p = sub.add_parser("run", help="the main job: sweep, fit, exports, plots, report",
                       description="Run the default (or given) design, fit the law, "
                                   "write the LS-DYNA, Abaqus and CSV exports and the "
                                   "plots, and an index report.md. Reruns reuse "
                                   "finished work.")
    _add_design(p)
    p.add_argument("--design", dest="design_option", default=None, metavar="DESIGN.toml",
                   help="the same as the positional DESIGN.toml (kept for old scripts)")
    p.add_argument("-o", "--output", default="multiscale-tow-out", metavar="DIR",
                   help="output folder (default: ./multiscale-tow-out/)")
    _add_workers(p, "worker processes of the sweep (default: CPU count)")
    _add_retry_failed(p, "on resume, run the sweep's points stored as failed again")
    _add_force(p, "discard the sweep's finished points when they were made with a "
                  "different design, multiscale_tow version or input file")
    _add_quiet(p)
    p.set_defaults(func=_run)


def _add_describe(sub):
    p = sub.add_parser("describe", help="say what a law, cube or check file holds",
                       description="Describe a multiscale_tow file: a result cube (design, "
                                   "factors, points done or failed, variables with units), "
                                   "a law JSON (model, target, validity, cross-validation, "
                                   "scatter, provenance, schema version) or a check "
                                   "(its errors).")
    p.add_argument("file", metavar="FILE", help="CUBE.nc, LAW.json, CHECK.nc or RESULT.nc")
    p.set_defaults(func=_describe)

#: module -> its error class that the command reports as a user error (exit status 2)
_ERRORS = {"multiscale_tow.scene": "SceneError", "multiscale_tow.sweep.design": "DesignError",
           "multiscale_tow.sweep.runner": "SweepError", "multiscale_tow.law.law": "LawError",
           "multiscale_tow.meso.design_points": "CheckError", "multiscale_tow.meso.mesh": "MeshError",
           "multiscale_tow.law.export": "ExportError"}


def _user_errors():
    # only a module that is loaded can have raised its error: importing the others
    # just to name their classes would cost a subcommand all of them (xarray, FiPy, ...)
    return tuple(getattr(sys.modules[m], name) for m, name in _ERRORS.items()
                 if m in sys.modules) + (FileNotFoundError, PermissionError,
                                         IsADirectoryError, NotADirectoryError, Refused)


def _error_text(exc):
    """One line for a refusal; a file error names the path and, where its folder is
    missing, says so (not Python's ``[Errno 2] ...``)."""
    if isinstance(exc, OSError) and getattr(exc, "filename", None):
        import os
        path = os.fspath(exc.filename)
        text = f"{path}: {exc.strerror or type(exc).__name__}"
        folder = os.path.dirname(os.path.abspath(path))
        if isinstance(exc, FileNotFoundError) and not os.path.isdir(folder):
            text += f" (the folder {folder} does not exist)"
        return text
    return " ".join(str(exc).split()) or type(exc).__name__     # one line


def main(argv=None):
    """Exit status: 0 done; 1 a solve failed (micro, check, or a meso solve of run's
    check); 2 refused (one line on stderr, nothing written); 3 sweep/run finished with
    failed points (cube kept)."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except Exception as exc:
        if not isinstance(exc, _user_errors()):
            raise
        print(f"multiscale-tow: error: {_error_text(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
