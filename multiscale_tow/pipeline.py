"""The main job: sweep -> law fits -> exports -> continuum check -> plots -> report,
reusing finished work.

Every artefact is written into one folder with an index, ``report.md``. A rerun
reuses what is there: the sweep resumes (or says nothing is left), and the laws,
their exports and the check are rebuilt only when the cube changed: the design
fingerprint (factors, scene, multiscale_tow version, sha256 of the input files) and
the points done are recorded in each law's provenance, and for the exports and the
check in ``.reuse.json`` once they are complete.

Two laws are fitted: ``law.json`` to the plate pressure F/W₀ (the tow's compression
curve) and ``material.json``, the material law of the continuum check: the core
stress (``target = "core"``) of a tow with free sides, or, for tows compressed in a
die (``loading.lateral = "die"``, the default design), the plate pressure again: the
die imposes the same uniaxial strain on every column, so the whole tow is the volume
element and its pressure is the material's stress. The material law goes through the
FiPy continuum check on the held-out points (``check.nc``, ``check.png``) and is
exported alongside (``material.*``).

A design with a ``[cells]`` table (:mod:`.sweep.cells`, the default design has one)
also sweeps periodic cells of its physics on three paths (``cells_*.nc``); the material
identified from them (``law.cell_material.fit_material``) is then ``material.json``,
exported as the finite-strain material (``material_vumat.inp``, ``material_umat_fs.inp``
with their subroutines, ``material.csv``) and checked alone on every tow of the cube.

Also written: the paper's square scene as Figs. 4–6 (``fig4_cross_section.png``,
``fig5_force.png``, ``fig6_coating.png``: the seed's rigid contacts with the sizing
bond, whose near-linear curve is the expected outcome), the law with the seed-to-seed
scatter band over the replicate curves (``law_band.png``, designs with replicates),
and in ``report.md`` the curves' nonlinearity: over the design points, the median of
(tangent at 4–5 %) / (tangent at 0–1 %) of the replicate-mean pressure.
"""
from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

__all__ = ["run_pipeline", "ARTEFACTS"]

ARTEFACTS = ("cube.nc", "law.json", "law.csv", "law.csv.json", "law.k", "law.inp",
             "fit_curves.png", "fit_cv.png", "sweep_force.png", "cross_section.png",
             "material.json",
             "material.csv", "material.csv.json", "material.k", "material.inp", "check.nc",
             "check.png", "fig4_cross_section.png", "fig5_force.png", "fig6_coating.png",
             "report.md")
OPTIONAL = ("law_band.png",)     #: written when the design has packing replicates
#: with a ``[cells]`` table the material is identified from periodic cells: its cubes,
#: and its finite-strain decks instead of the plate-compaction material's
CELL_ARTEFACTS = ("cells_biaxial.nc", "cells_uniaxial.nc", "cells_shear.nc",
                  "material_vumat.inp", "vumat_tow.f", "material_umat_fs.inp",
                  "umat_tow_fs.f")


def artefacts(design) -> tuple:
    """What ``run`` writes for ``design`` (:data:`ARTEFACTS`, and with a ``[cells]``
    table the cells' cubes and the material's decks in place of ``material.k`` and
    ``material.inp``; ``law_band.png`` besides where there are replicates)."""
    if getattr(design, "cells", None) is None:
        return ARTEFACTS
    keep = tuple(n for n in ARTEFACTS if n not in ("material.k", "material.inp"))
    return keep[:-1] + CELL_ARTEFACTS + keep[-1:]


def _ratio(v):
    return "n/a (the curves do not reach 5 %)" if v is None else f"{v:.2f}"


def _pct(v):
    return "diverged" if v is None else f"{100 * v:.2f} %"


def _log(msg):
    print(f"run: {msg}", file=sys.stderr)


def run_pipeline(design=None, outdir="multiscale-tow-out", workers=None, progress=None,
                 retry_failed=False, force=False):
    """Run the whole pipeline; returns {artefact: path} and the timings.

    ``retry_failed``: the sweep runs the points stored as failed again;
    ``force``: a design that differs from the one of the parts in ``outdir`` (other
    factors, scene, package version or input files) discards them instead of being
    refused.
    """
    from .sweep import Design, run
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    design = design or Design.default()
    times = {}

    t0 = time.perf_counter()
    cube_path = outdir / "cube.nc"
    cube = run(design, cube_path, workers=workers, progress=progress, log=_log,
               retry_failed=retry_failed, force=force)
    times["sweep"] = time.perf_counter() - t0

    cells = None
    if design.cells is not None:
        t0 = time.perf_counter()
        cells = _cell_cubes(design, outdir, workers, progress, retry_failed, force)
        times["cells"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    key = _reuse_key(design, cube)
    law_path, mat_path = outdir / "law.json", outdir / "material.json"
    if cells is None:
        law, material, fresh = _fit_laws(cube, law_path, mat_path, key)
    else:
        law, fresh = _fit_or_reuse(cube, law_path, key, "pressure")
        material, fresh_m = _fit_cell_material(design, cells, mat_path)
        fresh = fresh or fresh_m
    times["fit"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    at, at_list, vary = _export_points(law)
    paths = {"cube.nc": cube_path, "law.json": law_path, "material.json": mat_path}
    if cells is not None:
        paths.update({f"cells_{p}.nc": outdir / f"cells_{p}.nc" for p in cells[1]})
    paths.update(_exports_and_plots(design, cube, law, material, outdir, key, fresh,
                                    (at, at_list, vary)))
    times["exports_and_plots"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    chk = _continuum_check(material, cube, outdir, key, fresh)
    paths["check.nc"], paths["check.png"] = outdir / "check.nc", outdir / "check.png"
    times["check"] = time.perf_counter() - t0
    paths["report.md"] = _report(outdir, cube, law, at, times, material, chk)
    return paths, times


def _cell_cubes(design, outdir, workers, progress, retry_failed, force):
    """The three periodic-cell sweeps of the design's ``[cells]`` table (resumed like
    the tow sweep): {path: cube}."""
    from .sweep import run
    from .sweep.cells import PATHS, cell_designs
    designs = cell_designs(design, design.cells)
    cubes = {}
    for path in PATHS:
        _log(f"periodic cells, {path} path")
        cubes[path] = run(designs[path], Path(outdir) / f"cells_{path}.nc", workers=workers,
                          progress=progress, log=_log, retry_failed=retry_failed,
                          force=force)
        failed = int(cubes[path].attrs.get("points_failed", 0))
        if failed:
            _log(f"cells, {path} path: {failed} cells failed (left out of the material's fit)")
    return designs, cubes


def _fit_cell_material(design, cells, path):
    """The material from the cells (``law.cell_material.fit_material``), or the one in
    ``path`` where made from the same cell cubes; and whether it was fitted anew."""
    from .law.cell_material import fit_material, material_text
    from .law.fit import FIT_REVISION
    from .law.law import Law
    designs, cubes = cells
    key = {"fit_revision": FIT_REVISION, "shear_degree": design.cells.shear_degree}
    for p, cube in cubes.items():
        key[f"cells_{p}_fingerprint"] = designs[p].fingerprint
        key[f"cells_{p}_points_done"] = int(cube.attrs.get("points_done", 0))
    if path.exists():
        old = Law.from_json(path)
        if old.transverse_material and all(old.provenance.get(k) == v
                                           for k, v in key.items()):
            _log(f"reusing {path} (same cells)")
            return old, False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        law = fit_material(cubes["biaxial"], cubes["uniaxial"], cubes["shear"],
                           shear_degree=design.cells.shear_degree)
    law.provenance.update(key)
    law.to_json(path)
    _log(f"material from periodic cells -> {path}: {material_text(law)}")
    return law, True


def _reuse_key(design, cube):
    """What a law, its exports and the check are reused only when made from: the
    sweep's own fingerprint (factors, scene, package version, input files' hashes),
    what the cube holds and the fitting revision."""
    from .law.fit import FIT_REVISION
    return {"design_fingerprint": design.fingerprint,
            "points_done": int(cube.attrs.get("points_done", 0)),
            "fit_revision": FIT_REVISION}


def _fit_laws(cube, law_path, mat_path, key):
    """The pressure law and the material law (fitted, or reused where made from
    ``key``), and whether either was fitted anew."""
    law, fresh = _fit_or_reuse(cube, law_path, key, "pressure")
    if material_target(cube) == "pressure":
        # a die: the material law is the pressure law itself (no second fit)
        fresh_m = fresh or not mat_path.exists()
        if fresh_m:
            law.to_json(mat_path)
        material = law
    else:
        material, fresh_m = _fit_or_reuse(cube, mat_path, key, "core")
    return law, material, fresh or fresh_m


def _export_points(law):
    """The exports' design point (the middle of every factor's validity), the LS-DYNA
    deck's points (three aspect ratios where the law depends on it) and the factor
    they vary in."""
    from .law.export import factor_names
    # every factor of the fitted range, also those a small design's law does not
    # regress on (the exports check a point against the whole range)
    at = {n: 0.5 * (law.validity[n]["min"] + law.validity[n]["max"])
          for n in factor_names(law)}
    if "aspect_ratio" in law.regressors.names:
        lo, hi = law.validity["aspect_ratio"]["min"], law.validity["aspect_ratio"]["max"]
        at_list = [dict(at, aspect_ratio=v) for v in (lo, 0.5 * (lo + hi), hi)]
        return at, at_list, "aspect_ratio"
    return at, [at], None


def _exports_and_plots(design, cube, law, material, outdir, key, fresh, points):
    """The laws' exports and the plots, written anew unless all are there from ``key``;
    {artefact: path}."""
    from .law.export import write_abaqus, write_csv, write_lsdyna
    from .plots import band_figure, law_figures, sweep_figure
    at, at_list, vary = points
    exports = [n for n in artefacts(design) if n not in ("cube.nc", "law.json",
                                                         "material.json")
               and not n.startswith(("check", "cells_")) and n != "report.md"]
    if int(cube.attrs.get("replicates", 0) or 0) > 1:
        exports += list(OPTIONAL)
    if not (fresh or not all((outdir / n).exists() for n in exports)
            or _stamp(outdir, "exports") != key):
        _log("reusing exports and plots")
        return {n: outdir / n for n in exports}
    paths = {}
    for stem, lw in (("law", law), ("material", material)):
        if lw.transverse_material:
            paths.update(_material_decks(lw, outdir))
            continue
        paths[f"{stem}.csv"], paths[f"{stem}.csv.json"] = write_csv(
            lw, outdir / f"{stem}.csv", at)
        paths[f"{stem}.k"] = write_lsdyna(lw, outdir / f"{stem}.k", at_list, vary=vary)[0]
        paths[f"{stem}.inp"] = write_abaqus(lw, outdir / f"{stem}.inp", at)[0]
    paths["fit_curves.png"], paths["fit_cv.png"] = law_figures(law, cube, outdir)
    if "law_band.png" in exports:
        paths["law_band.png"] = band_figure(law, cube, outdir)
    paths["sweep_force.png"] = sweep_figure(cube, outdir)
    paths["cross_section.png"] = _cross_section(design, outdir)
    paths.update(_paper_figures(outdir))
    _stamp(outdir, "exports", key)
    return paths


def _material_decks(material, outdir):
    """The exports of the material from cells, at the middle of its factors' validity:
    its compaction law's table (``material.csv``) and the Abaqus/Explicit and
    Abaqus/Standard decks of the finite-strain material, each with its subroutine."""
    from .law.export import write_csv
    from .law.export.vumat import write_umat_fs, write_vumat
    at = _export_points(material)[0]
    paths = {}
    paths["material.csv"], paths["material.csv.json"] = write_csv(
        material, outdir / "material.csv", at)
    paths["material_vumat.inp"], paths["vumat_tow.f"] = write_vumat(
        material, outdir / "material_vumat.inp", at)
    paths["material_umat_fs.inp"], paths["umat_tow_fs.f"] = write_umat_fs(
        material, outdir / "material_umat_fs.inp", at)
    return paths


def _continuum_check(material, cube, outdir, key, fresh):
    """The material law in the meso model on the held-out points (``check.nc``,
    ``check.png``), made anew unless there from the same key; the check's Dataset."""
    import xarray as xr
    from .meso.check import check, error_text
    from .micro.result import write_netcdf
    from .plots import check_figures
    check_path = outdir / "check.nc"
    # the material law as it is, on free sides too: the factor that `check --identify`
    # fits on the fitting points depends on the tow's shape, so it is no material, and
    # the main job does not use it (free sides: the core law alone is 28-44 % below the
    # random wavy tows' force; the report says so)
    check_key = dict(key, identify=False)
    if (not fresh and check_path.exists() and (outdir / "check.png").exists()
            and _stamp(outdir, "check") == check_key):
        _log(f"reusing {check_path}")
        return xr.open_dataset(check_path).load()
    chk = check(material, cube, "held-out")
    write_netcdf(chk, check_path)
    check_figures(chk, outdir, cube=cube)
    _stamp(outdir, "check", check_key)
    _log(f"continuum check: {error_text(chk)} -> {check_path}")
    return chk


def material_target(cube) -> str:
    """The fit target of the continuum check's material law for ``cube``: the preferred
    of ``meso.check.MATERIAL_TARGETS`` for its ``loading.lateral`` (``"pressure"`` in a
    die, ``"core"`` with free sides)."""
    from .meso.check import MATERIAL_TARGETS
    from .scene import Scene
    text = cube.attrs.get("base_scene")
    lateral = (Scene.from_toml_text(text, source="cube base_scene").loading.lateral
               if text else "free")
    return MATERIAL_TARGETS[lateral][0]


def nonlinearity(cube) -> dict:
    """Tangent ratio of the pressure curves: per design point (replicate mean of
    F / W₀), (p(5 %) − p(4 %)) / (p(1 %) − p(0)) from the curve interpolated at those
    strains; the median, min and max over the usable points (those a fit uses).

    A straight line gives 1, a stiffening curve more."""
    from .law.data import prepare
    strain = cube.strain.values.astype(float)
    if strain.max() < 0.05 - 1e-12:
        return {"points": 0, "median": None, "min": None, "max": None}
    # the fit's own view of the cube: usable curves, F / W₀, rows grouped by design point
    data = prepare(cube, "pressure")
    ratios = []
    for g in np.unique(data.group):
        mean = data.p[data.rows([g])].mean(axis=0)
        q = np.interp([0.0, 0.01, 0.04, 0.05], strain, mean)
        if q[1] > q[0]:
            ratios.append((q[3] - q[2]) / (q[1] - q[0]))
    if not ratios:
        return {"points": 0, "median": None, "min": None, "max": None}
    r = np.array(ratios)
    return {"points": int(r.size), "median": float(np.median(r)), "min": float(r.min()),
            "max": float(r.max())}


def _paper_figures(outdir):
    """Figs. 4–6 of the paper's square scene (the seed's rigid contacts, sizing bond)."""
    from .micro.model import build_model
    from .micro.solve import solve
    from .plots import micro_figures
    from .scene import Scene
    scene = Scene.paper().replace({"output.fields": ["force", "coating", "positions"]})
    model = build_model(scene)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = solve(scene, model=model, progress=False)
    if ds.attrs["status"] != "completed":
        raise RuntimeError(f"the paper's scene did not complete: {ds.attrs['message']}")
    return {p.name: p for p in micro_figures(ds, model, outdir)}


def _cross_section(design, outdir):
    """Fig. 4 of the design's middle point: one micro solve with positions."""
    from .micro.model import build_model
    from .micro.solve import solve
    from .plots import _plt, cross_section
    points = design.points()
    scene = design.scene(points[len(points) // 2]).replace(
        {"output.fields": ["force", "coating", "positions"]})
    model = build_model(scene)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = solve(scene, model=model, progress=False)
    plt = _plt()
    aspect = np.ptp(model.X[:, 0]) / max(np.ptp(model.X[:, 1]), model.d)
    fig, ax = plt.subplots(figsize=(11, max(2.5, 11 / aspect + 1.2)))
    cross_section(ds, ax, model, strain=float(ds.strain.values[-1]))
    where = ", ".join(f"{k} = {v:g}" for k, v in points[len(points) // 2].items())
    ax.set_title(f"{ax.get_title()}\n{where}", fontsize=9)
    fig.tight_layout()
    path = outdir / "cross_section.png"
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


STAMP = ".reuse.json"


def _stamp(outdir, stage, key=None):
    """The key (design fingerprint, points done) a finished stage was made from, read
    from ``outdir/.reuse.json``; with ``key``, record it (written after the stage)."""
    path = Path(outdir) / STAMP
    try:
        stamps = json.loads(path.read_text())
    except (OSError, ValueError):
        stamps = {}
    if key is None:
        return stamps.get(stage)
    stamps[stage] = key
    tmp = path.with_suffix(".part")
    tmp.write_text(json.dumps(stamps))
    tmp.replace(path)
    return key


def _fit_or_reuse(cube, path, key, target):
    from .law.fit import fit
    from .law.law import Law
    if path.exists():
        old = Law.from_json(path)
        if old.target == target and all(old.provenance.get(k) == v for k, v in key.items()):
            _log(f"reusing {path} (same cube)")
            return old, False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        law = fit(cube, target=target)
    law.provenance.update(key)
    law.to_json(path)
    _log(f"fitted law '{law.model}' ({target}) -> {path}")
    return law, True


def _converged_text(chk):
    """The errors of the converged meso solves, as a clause ("" when none converged)."""
    l2, w = chk.attrs["mean_relative_l2_force_error"], chk.attrs["max_width_error"]
    if not (np.isfinite(l2) and np.isfinite(w)):
        return ""
    over = " of the converged ones" if chk.attrs.get("meso_failed", 0) else ""
    return (f", mean relative L2 error{over} {100 * l2:.2f} %, max width error "
            f"{100 * w:.2f} %")


def _noise_text(chk):
    """The check's reference noise in words ("" without replicates)."""
    sem = chk.attrs.get("max_micro_standard_error", np.nan)
    if not np.isfinite(sem):
        return ""
    n = int(chk.replicates.values.min()) if "replicates" in chk else 0
    return (f" The held-out micro forces are means of {n} packing replicates whose "
            f"standard error reaches {100 * sem:.2f} % of the peak force (replicate std "
            "/ √N): an error of about that size is the reference's noise, not the law's.")


def _local_text(law):
    """The chosen law's pointwise error by strain, as a sentence for the report."""
    from .law.validation import local_error_text
    text = local_error_text(law)
    if not text:
        return ""
    return ("\nThe errors above are relative to each curve's peak. Relative to the pressure at "
            "the same strain (what a forming code reads from the table at a given Vf), "
            "the " + text + " (`cross_validation.local` in law.json).\n")


def _report(outdir, cube, law, at, times, material, chk):
    """``outdir/report.md``: the index of the artefacts, the law and the check in words."""
    band = (outdir / "law_band.png").exists() and bool(law.scatter)
    text = (_report_files(cube, at, times, band, material)
            + _report_law(cube, law, band) + _report_check(material, chk))
    path = outdir / "report.md"
    path.write_text(text)
    return path


def _report_files(cube, at, times, band, material):
    """The report's head: the design's counts, the timings and the table of files."""
    where = ", ".join(f"{k} = {v:g}" for k, v in at.items())
    band_row = ("| [law_band.png](law_band.png) | the law and its seed-to-seed scatter band "
                "over the replicate curves |\n") if band else ""
    cells = "cells" in times
    if cells:
        m_at = ", ".join(f"{k} = {v:g}" for k, v in _export_points(material)[0].items())
        material_rows = (
            "| [material.json](material.json) | the transverse material identified from "
            "periodic cells (`transverse_material`: compaction pc(Jt), shear mu(Jt), its "
            "stiffening; the tangent's check), which the continuum check uses alone |\n"
            "| [cells_biaxial.nc](cells_biaxial.nc), [cells_uniaxial.nc](cells_uniaxial.nc), "
            "[cells_shear.nc](cells_shear.nc) | the periodic cells' cubes it is fitted to |\n"
            f"| [material.csv](material.csv) (+ [sidecar](material.csv.json)) | its "
            f"compaction law (biaxial cells) at {m_at} |\n"
            "| [material_vumat.inp](material_vumat.inp) + [vumat_tow.f](vumat_tow.f), "
            "[material_umat_fs.inp](material_umat_fs.inp) + [umat_tow_fs.f](umat_tow_fs.f) "
            f"| the finite-strain material for Abaqus/Explicit and /Standard at {m_at} "
            "(one element, mm-s-tonne) |\n")
    else:
        material_rows = (
            "| [material.json](material.json) | the material law the continuum check uses: "
            "the core stress vs strain, or for tows in a die the pressure law again |\n"
            "| [material.csv](material.csv), [material.k](material.k), "
            "[material.inp](material.inp) | its exports, same formats and units as above |\n")
    timing = (f"sweep {times['sweep']:.1f} s, "
              + (f"periodic cells {times['cells']:.1f} s, " if cells else "")
              + f"fit {times['fit']:.1f} s,\nexports and plots "
              f"{times['exports_and_plots']:.1f} s, continuum check {times['check']:.1f} s.")
    return f"""# multiscale_tow run

Design: {cube.attrs.get('design_kind')} with {cube.attrs['points_done']} points done,
{cube.attrs['points_failed']} failed, {cube.attrs['points_not_run']} not run.
Timings here: {timing}

## Files

| file | what |
|---|---|
| [cube.nc](cube.nc) | result cube (netCDF, `xarray.open_dataset`) |
| [law.json](law.json) | fitted law: parameters, covariance, validity, CV errors, held-out points |
| [law.csv](law.csv) (+ [sidecar](law.csv.json)) | pressure vs strain at {where} |
| [law.k](law.k) | LS-DYNA: one `*DEFINE_CURVE` and one `*MAT_057` per aspect ratio (mm-s-tonne, MPa) |
| [law.inp](law.inp) | Abaqus: `*HYPERFOAM` test data and `*USER MATERIAL` constants (SI) |
| [sweep_force.png](sweep_force.png) | force curves of every design point |
| [cross_section.png](cross_section.png) | Fig. 4 of the design's middle point: filaments coloured by how far they moved from a uniform compression, the coating belt |
| [fit_curves.png](fit_curves.png) | the law against the micro curves (held-out points open) |
| [fit_cv.png](fit_cv.png) | cross-validated error per model |
{material_rows}| [check.nc](check.nc) | continuum check: meso vs micro force curves and errors per held-out point |
| [check.png](check.png) | the check's curves and errors |
{band_row}| [fig4_cross_section.png](fig4_cross_section.png), [fig5_force.png](fig5_force.png), [fig6_coating.png](fig6_coating.png) | the paper's square scene (Figs. 4–6: the seed's rigid contacts with the sizing bond; its near-linear Fig. 5 is the expected outcome) |

"""


def _report_law(cube, law, band):
    """The report's law section: the models' CV errors, nonlinearity, scatter, plots."""
    cv = law.cross_validation
    rows = []
    for name, sc in cv["all_models"].items():
        fmt = (lambda v: "diverged" if v is None else f"{100 * v:.2f} %")
        rows.append(f"| {name}{' (chosen)' if name == law.model else ''} | "
                    f"{fmt(sc['rms_relative_error'])} | {fmt(sc['max_relative_error'])} |")
    nl = nonlinearity(cube)
    band_img = "![band](law_band.png)\n" if band else ""
    local_text = _local_text(law)
    scatter_text = (f"\nSeed-to-seed scatter: {law.scatter['replicates']} packing replicates "
                    f"per point; the largest relative standard deviation of the pressure "
                    f"over the strains > 0 is {100 * law.scatter['max_relative_std']:.1f} % "
                    "(`scatter` in law.json; `multiscale-tow export --band` writes the "
                    "band).\n" if law.scatter else "")
    return f"""## Law

Model **{law.model}** fitted to the {law.target} (plate force / initial width), monotone:
{law.monotone}. Points used {law.excluded.get('used')} of {law.excluded.get('points')}
({law.excluded.get('unstable', 0)} with an indefinite tangent at some increment);
{len(law.held_out)} held out for the continuum check.

| model | CV RMS relative error | CV max relative error |
|---|---|---|
{chr(10).join(rows)}
{local_text}

Nonlinearity: over {nl['points']} design points, the median of (tangent at 4–5 %) /
(tangent at 0–1 %) of the replicate-mean pressure is {_ratio(nl['median'])} (min
{_ratio(nl['min'])}, max {_ratio(nl['max'])}; 1 for a straight line).
{scatter_text}
![force curves](sweep_force.png)
![cross-section](cross_section.png)
![fit](fit_curves.png)
![cv](fit_cv.png)
{band_img}
"""


def _report_check(material, chk):
    """The report's continuum check section and the paper's figures."""
    from .meso.check import error_text, identification_text, summary_table
    if material.transverse_material:
        return _report_cells_check(material, chk)
    if material.target == "pressure":
        material_what = ("plate pressure: in a die every column is compressed alike "
                         "(uniaxial strain), so the whole tow is the volume element")
        outline = "rectangle between the die's walls"
    else:
        material_what = "core stress"
        outline = "outline"
    ident_text = identification_text(chk)
    if ident_text:
        ident_text = (f" The meso material is {ident_text} in check.nc: the core strip "
                      "does not see what confines a free tow as a whole.")
    elif chk.attrs.get("lateral") == "free":
        ident_text = (" With free sides the core law is the material as it is, with an "
                      "assumed shear modulus: the core strip does not see what confines "
                      "a free tow as a whole (on free random wavy tows the core law "
                      "alone is 28–44 % below their force). `multiscale-tow check "
                      "material.json cube.nc --identify` fits a factor of strain and "
                      "aspect ratio that closes that gap on the fitting points, a "
                      "diagnostic: it depends on the tow's shape, so it is no material; "
                      "a material identified from periodic cells is checked with "
                      "`multiscale-tow check` of its law file (docs/cell.md).")
    return f"""## Continuum check

The material law (**{material.model}**, fitted to the {material_what}; CV RMS
{_pct(material.cross_validation['rms_relative_error'])}) is the material of the FiPy
meso model of each held-out point's tow {outline}, pressed by a rigid plate.{ident_text} Its plate
force, at points no fit saw, against the micro force:
**{error_text(chk)}** (goal ≤ 10 %){_converged_text(chk)}.{_noise_text(chk)}

```
{summary_table(chk)}
```

![check](check.png)
""" + _PAPER_FIGURES


_PAPER_FIGURES = """
## The paper's square scene (Figs. 4–6)

![Fig. 4](fig4_cross_section.png)
![Fig. 5](fig5_force.png)
![Fig. 6](fig6_coating.png)
"""


def _report_cells_check(material, chk):
    """The continuum check section of a material identified from periodic cells."""
    from .law.cell_material import material_text
    from .meso.check import error_text, summary_table
    lateral = chk.attrs.get("lateral")
    return f"""## Continuum check

The material (`material.json`) is {material_text(material)}. It is fitted to periodic
cells only (no walls, plates or belt), so every point of the tow cube is held out: the
finite-strain meso model (linear triangles, the tow's {"rectangle between the die's walls"
if lateral == "die" else "outline"}, the material alone at the tow's own factor values,
no whole-tow factor) is pressed by a rigid plate up to {100 * chk.attrs['strain_max_checked']:.3g} %
strain ({chk.attrs['strain_limit']}). Its plate force against the micro force:
**{error_text(chk)}** (goal ≤ 10 %){_converged_text(chk)}.{_noise_text(chk)}
A small tow's walls, plates and belt carry force that a periodic cell has not, so on
tows of a few hundred filaments the material alone is expected well below them. Measured
on the default design's physics in a die (docs/cell.md, "Walls and belt, apart"): the
filaments leave a layer about 0.4 diameters thick empty along each wall, so a tow's
interior is denser than its nominal Vf0 (0.556 inside a tow of 250 filaments), and the
walls alone carry 2.8–3.1 times the cell's pressure at 5–20 % strain; the belt, tying
the rows along the plates, doubles that and more (6.9 times at 30 %). At 1,000
filaments the two are 1.4–1.8 and 1.2–1.9 times, at 4,000 1.4–1.5 and 1.2–1.4. Without
the belt, on tows of 4,000 filaments, the default design's material is within 2–14 % of
free tows and 14–18 % of die tows by this measure (docs/cell.md, "The material alone on
tows without a belt").

```
{summary_table(chk)}
```

![check](check.png)
""" + _PAPER_FIGURES
