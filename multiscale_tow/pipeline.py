"""The main job: sweep -> law fit -> exports -> plots -> report, reusing finished work.

Every artefact is written into one folder with an index, ``report.md``. A rerun
reuses what is there: the sweep resumes (or says nothing is left), and the law and
its exports are rebuilt only when the cube changed (its design fingerprint and
point counts are recorded in the law's provenance).

The FiPy continuum check (issue 5) is not part of the pipeline yet; the report says
so instead of showing a number.
"""
from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path

__all__ = ["run_pipeline", "ARTEFACTS"]

ARTEFACTS = ("cube.nc", "law.json", "law.csv", "law.csv.json", "law.k", "law.inp",
             "fit_curves.png", "fit_cv.png", "sweep_force.png", "report.md")


def _log(msg):
    print(f"run: {msg}", file=sys.stderr)


def run_pipeline(design=None, outdir="multiscale-tow-out", workers=None, progress=None):
    """Run the whole pipeline; returns {artefact: path} and the timings."""
    import xarray as xr
    from .law.export import write_abaqus, write_csv, write_lsdyna
    from .law.fit import Law, fit
    from .plots import law_figures, sweep_figure
    from .sweep import Design, run
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    design = design or Design.default()
    times = {}

    t0 = time.perf_counter()
    cube_path = outdir / "cube.nc"
    cube = run(design, cube_path, workers=workers, progress=progress, log=_log)
    times["sweep"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    law_path = outdir / "law.json"
    key = {"design_fingerprint": cube.attrs.get("design_fingerprint", ""),
           "points_done": int(cube.attrs.get("points_done", 0))}
    law = None
    if law_path.exists():
        old = Law.from_json(law_path)
        if all(old.provenance.get(k) == v for k, v in key.items()):
            law = old
            _log(f"reusing {law_path} (same cube)")
    fresh = law is None
    if fresh:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            law = fit(cube)
        law.provenance.update(key)
        law.to_json(law_path)
        _log(f"fitted law '{law.model}' -> {law_path}")
    times["fit"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    at = {n: 0.5 * (law.validity[n]["min"] + law.validity[n]["max"])
          for n in law.regressors.names}
    if "aspect_ratio" in law.regressors.names:
        lo, hi = law.validity["aspect_ratio"]["min"], law.validity["aspect_ratio"]["max"]
        at_list = [dict(at, aspect_ratio=v) for v in (lo, 0.5 * (lo + hi), hi)]
        vary = "aspect_ratio"
    else:
        at_list, vary = [at], None
    paths = {"cube.nc": cube_path, "law.json": law_path}
    todo = fresh or not all((outdir / n).exists() for n in ARTEFACTS[2:-1])
    if todo:
        paths["law.csv"], paths["law.csv.json"] = write_csv(law, outdir / "law.csv", at)
        paths["law.k"] = write_lsdyna(law, outdir / "law.k", at_list, vary=vary)[0]
        paths["law.inp"] = write_abaqus(law, outdir / "law.inp", at)[0]
        paths["fit_curves.png"], paths["fit_cv.png"] = law_figures(law, cube, outdir)
        paths["sweep_force.png"] = sweep_figure(cube, outdir)
    else:
        _log("reusing exports and plots")
        for n in ARTEFACTS[2:-1]:
            paths[n] = outdir / n
    times["exports_and_plots"] = time.perf_counter() - t0
    paths["report.md"] = _report(outdir, cube, law, at, times)
    return paths, times


def _report(outdir, cube, law, at, times):
    cv = law.cross_validation
    rows = []
    for name, sc in cv["all_models"].items():
        fmt = (lambda v: "diverged" if v is None else f"{100 * v:.2f} %")
        rows.append(f"| {name}{' (chosen)' if name == law.model else ''} | "
                    f"{fmt(sc['rms_relative_error'])} | {fmt(sc['max_relative_error'])} |")
    where = ", ".join(f"{k} = {v:g}" for k, v in at.items())
    text = f"""# multiscale_tow run

Design: {cube.attrs.get('design_kind')} with {cube.attrs['points_done']} points done,
{cube.attrs['points_failed']} failed, {cube.attrs['points_not_run']} not run.
Timings here: sweep {times['sweep']:.1f} s, fit {times['fit']:.1f} s,
exports and plots {times['exports_and_plots']:.1f} s.

## Files

| file | what |
|---|---|
| [cube.nc](cube.nc) | result cube (netCDF, `xarray.open_dataset`) |
| [law.json](law.json) | fitted law: parameters, covariance, validity, CV errors, held-out points |
| [law.csv](law.csv) (+ [sidecar](law.csv.json)) | pressure vs strain at {where} |
| [law.k](law.k) | LS-DYNA: curves, `*DEFINE_TABLE_2D`, `*MAT_057` template (mm-s-tonne, MPa) |
| [law.inp](law.inp) | Abaqus: `*HYPERFOAM` test data and `*USER MATERIAL` constants (SI) |
| [sweep_force.png](sweep_force.png) | force curves of every design point |
| [fit_curves.png](fit_curves.png) | the law against the micro curves (held-out points open) |
| [fit_cv.png](fit_cv.png) | cross-validated error per model |

## Law

Model **{law.model}** fitted to the {law.target} (plate force / initial width), monotone:
{law.monotone}. Points used {law.excluded.get('used')} of {law.excluded.get('points')}
({law.excluded.get('unstable', 0)} with an indefinite tangent at some increment);
{len(law.held_out)} held out for the continuum check.

| model | CV RMS relative error | CV max relative error |
|---|---|---|
{chr(10).join(rows)}

![force curves](sweep_force.png)
![fit](fit_curves.png)
![cv](fit_cv.png)

## Continuum check

Not available yet: the FiPy meso model (issue 5) is not built. The held-out points in
`law.json` are reserved for it.
"""
    path = outdir / "report.md"
    path.write_text(text)
    return path
