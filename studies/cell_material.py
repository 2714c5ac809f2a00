"""The transverse tow material identified from periodic-cell tests, and its held-out check.

Three cell designs of the same grid (fibre modulus × Vf0, packing replicates), the
default design's dry wavy-fibre physics in a square periodic box of about
``--filaments`` filaments, each swept with ``multiscale_tow.sweep.run`` on one path:

* ``biaxial`` (to ``--biaxial-strain``): the law of target ``core`` is pc against ε_b
  (Jt = (1 − ε_b)²);
* ``uniaxial`` (to ``--strain``): the law of target ``cell_shear`` is μ against ε_u
  (Jt = 1 − ε_u);
* ``shear`` (pure shear at constant area, to ``--strain``): the law of target
  ``cell_pure_shear`` is its deviator σxx − σyy, from which μ(1) and the shear
  stiffening ν are identified.

At each design point held out of all three fits the material is built
(``TransverseMaterial.from_cells`` with ``pure_shear_law``) and compared
(``law.cell_material.check_cells``) with the cells' replicate means: the mean pressures
−(σxx + σyy)/2 of the uniaxial and the pure-shear cells (predicted, pc − μ'β, not
fitted) and their deviators σxx − σyy (the fitted quantities, at points not fitted).
The same tables follow for the two-law form (μ from the uniaxial cell alone, μ(1) = 0,
ν = 0), for comparison. Tables: the laws, the material's tables, the errors by strain,
the tangent's smallest eigenvalue by path. The material is written as an
Abaqus/Explicit deck (``write_vumat``).

    python studies/cell_material.py [--filaments 250] [--replicates 3] [--out DIR]
                                    [--shear-degree 2]
"""
from __future__ import annotations

import argparse
import math
import platform
import time
import warnings
from pathlib import Path

import numpy as np

D = 7e-6
VF_BOX = 0.5          # the box is sized for this Vf; the Vf factor sets the count
BASE = """
[tow]
semi_axes = [{a!r}, {a!r}]
fiber_diameter = 7e-6
packing = "random"
volume_fraction = 0.5
symmetry = "full"
shape = "rectangle"
[fiber]
modulus = 234e9
[contact]
law = "wavy"
waviness_height = 1.9369e-6
waviness_span = 6.779e-4
[coating]
thickness = 0.0
[solver]
method = "minimise"
max_iterations = 400
predictor = "tangent"
descent = "projected"
[loading]
lateral = "periodic"
path = "{path}"
final_strain = {strain!r}
increments = {increments}
"""


def design_text(path, filaments, strain, increments, replicates, moduli, fractions):
    """The design of one cell path: a grid over the fibre modulus and Vf0."""
    a = math.sqrt(filaments * math.pi * D * D / 4 / VF_BOX) / 2
    base = BASE.format(a=a, path=path, strain=strain, increments=increments)
    return (f'kind = "grid"\nreplicates = {replicates}\n' + base.replace("\n[", "\n[base.")
            + "\n[factors]\n"
            + f"fiber_modulus = [{', '.join(repr(float(m)) for m in moduli)}]\n"
            + f'"tow.volume_fraction" = [{", ".join(repr(float(v)) for v in fractions)}]\n')


def sweep(path, args, out):
    from multiscale_tow.sweep import Design, run
    strain, inc = ((args.biaxial_strain, args.biaxial_increments) if path == "biaxial"
                   else (args.strain, args.increments))
    design = Design.from_toml_text(design_text(path, args.filaments, strain, inc,
                                               args.replicates, args.moduli, args.fractions))
    t0 = time.perf_counter()
    cube = run(design, out / f"cells_{path}.nc", workers=args.workers, progress=False,
               log=lambda msg: None)
    ok = int((cube.status.values == 1).sum())
    print(f"{path}: {ok}/{cube.status.size} cells completed, "
          f"{time.perf_counter() - t0:.0f} s", flush=True)
    return cube


def law_table(laws):
    rows = ["| law | cube | model | CV pointwise median | fitted points | regressors |",
            "|---|---|---|---|---|---|"]
    for name, law in laws.items():
        cv = law.cross_validation.get("pointwise_median")
        rows.append(f"| {name} | {law.target} | {law.model} | "
                    f"{'-' if cv is None else f'{100 * cv:.1f} %'} | "
                    f"{law.support.get('fitted_design_points', '-')} | "
                    f"{', '.join(law.regressors.names) or '(none)'} |")
    return "\n".join(rows)


def material_table(material, rows=6):
    idx = np.unique(np.linspace(0, material.knots.size - 1, rows).round().astype(int))
    out = ["| Jt | pc [kPa] | dpc/dJt [kPa] | mu [kPa] | dmu/dJt [kPa] |",
           "|---|---|---|---|---|"]
    for k in idx:
        out.append(f"| {material.knots[k]:.4f} | {material.pressure[k] / 1e3:.4g} | "
                   f"{material.pressure_slope[k] / 1e3:.4g} | {material.shear[k] / 1e3:.4g} | "
                   f"{material.shear_slope[k] / 1e3:.4g} |")
    return "\n".join(out)


def check_table(check, held, strains, keys=("mean_pressure", "deviator"), pc_alone=None):
    """The micro and predicted values [kPa] and the relative error at each held-out
    point, by strain; with ``pc_alone`` (at -> material) also the mean pressure that
    pc(Jt) alone predicts (the form without its μ'β term)."""
    head = "| point | strain | " + " | ".join(f"{k} micro [kPa] | predicted [kPa] | error"
                                              for k in keys) + " |"
    head += " pc(Jt) alone [kPa] |" if pc_alone else ""
    out = [head, "|---" * (2 + 3 * len(keys) + bool(pc_alone)) + "|"]
    for at in held:
        s = check.sel(**at)
        name = ", ".join(f"{k.split('.')[-1]} {v:g}" for k, v in at.items())
        for e in strains:
            cells = []
            for k in keys:
                m, p, r = (float(s[f"{tag}_{k}"].sel(strain=e, method="nearest"))
                           for tag in ("micro", "predicted", "relative_error"))
                cells.append(f"{m / 1e3:.4g} | {p / 1e3:.4g} | "
                             + ("-" if not np.isfinite(r) else f"{100 * r:+.0f} %"))
            if pc_alone:
                jt = 1.0 - e          # the uniaxial cell's Jt
                cells.append(f"{float(pc_alone(at).pressure_at(jt)) / 1e3:.4g}")
            out.append(f"| {name} | {e:.0%} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def tangent_table(ev):
    out = ["| path | strain range | smallest eigenvalue min / max [kPa] | positive definite at "
           "| not at strains |", "|---|---|---|---|---|"]
    for path in ev.path.values:
        e = ev.sel(path=path)
        s = e.strain.values[1:]
        lo = e.eigenvalue_min.values[1:] / 1e3
        pd = e.positive_definite.values[1:]
        where = ("every strain > 0" if pd.all() else "none" if not pd.any()
                 else f"{int(pd.sum())}/{pd.size} strains")
        bad = ", ".join(f"{v:.3f}" for v in s[~pd]) if 0 < (~pd).sum() < pd.size else (
            "-" if pd.all() else "all")
        out.append(f"| {path} | {s[0]:.3f}-{s[-1]:.3f} | {lo.min():.4g} / {lo.max():.4g} | "
                   f"{where} | {bad} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--filaments", type=int, default=250)
    ap.add_argument("--replicates", type=int, default=3)
    ap.add_argument("--strain", type=float, default=0.25, help="uniaxial and shear paths")
    ap.add_argument("--increments", type=int, default=25)
    ap.add_argument("--biaxial-strain", type=float, default=0.15,
                    help="biaxial path (Jt = (1 - strain)^2 must reach 1 - --strain)")
    ap.add_argument("--biaxial-increments", type=int, default=15)
    ap.add_argument("--moduli", type=float, nargs="+", default=[200e9, 233.3e9, 266.7e9, 300e9])
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.45, 0.5, 0.55])
    ap.add_argument("--shear-degree", type=int, default=None,
                    help="degree of mu(Jt) - mu(1) in 1 - Jt (default: "
                         "law.cell_material.SHEAR_DEGREE)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="cell_material_out")
    args = ap.parse_args(argv)
    from multiscale_tow.law import fit
    from multiscale_tow.law.cell_material import check_cells, tangent_eigenvalues
    from multiscale_tow.law.export.vumat import write_vumat
    from multiscale_tow.law.transverse import TransverseMaterial
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    print(f"{platform.system()} {platform.machine()}, {args.filaments} filaments, "
          f"{args.replicates} replicates, grid {len(args.moduli)} x {len(args.fractions)}",
          flush=True)
    cubes = {p: sweep(p, args, out) for p in ("biaxial", "uniaxial", "shear")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        laws = {"pc (biaxial)": fit(cubes["biaxial"], target="core"),
                "mu (uniaxial)": fit(cubes["uniaxial"], target="cell_shear"),
                "deviator (pure shear)": fit(cubes["shear"], target="cell_pure_shear")}
    comp, shear, pure = (laws[k] for k in ("pc (biaxial)", "mu (uniaxial)",
                                           "deviator (pure shear)"))
    held = [at for at in comp.held_out if at in shear.held_out and at in pure.held_out]
    print("\n## The laws\n\n" + law_table(laws))
    print(f"\nheld out of every fit: {held}")
    if not held:
        raise SystemExit("no design point is held out of every fit: a larger grid is needed")
    materials = {}

    def maker(form):
        def material(at):
            key = (form,) + tuple(sorted(at.items()))
            if key not in materials:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    materials[key] = TransverseMaterial.from_cells(
                        comp, shear, at, extrapolate=True,
                        pure_shear_law=pure if form == "three" else None,
                        shear_degree=args.shear_degree)
            return materials[key]
        return material
    material = maker("three")
    m0 = material(held[0])
    print(f"\n## The material at {held[0]}\n\n" + material_table(m0)
          + f"\n\nshear stiffening nu = {m0.shear_stiffening / 1e3:.4g} kPa")
    print("\n" + "\n".join(f"- {n}" for n in m0.notes))
    strains = [e for e in (0.05, 0.10, 0.15, 0.20, 0.25) if e <= args.strain + 1e-12]
    for form, title_form in (("three", ""), ("two", " (the two-law form: mu(1) = 0, nu = 0)")):
        mat = maker(form)
        for path, title in (("uniaxial", "uniaxial cell (mean pressure not fitted; deviator "
                                         "fitted at other points)"),
                            ("shear", "pure-shear cell (mean pressure not fitted; deviator "
                                      + ("fitted at other points)" if form == "three"
                                         else "not fitted)"))):
            check = check_cells(mat, cubes[path])
            if form == "three":
                check.to_netcdf(out / f"check_{path}.nc")
            print(f"\n## {title}, at the held-out points{title_form}\n\n"
                  + check_table(check, held, strains,
                                pc_alone=mat if path == "uniaxial" else None))
        for at in held:
            print(f"\n## Tangent of the material at {at} (symmetric part), by path"
                  f"{title_form}\n\n" + tangent_table(tangent_eigenvalues(mat(at))))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mat_mm = TransverseMaterial.from_cells(comp, shear, held[0], units="mm-s-tonne",
                                               extrapolate=True, pure_shear_law=pure,
                                               shear_degree=args.shear_degree)
        deck = write_vumat(comp, out / "tow_cells.inp", held[0], material=mat_mm)
    print(f"\nwrote {', '.join(str(p) for p in deck)}; total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
