"""The continuum check at finite strain with the law's own material: the finite-strain
meso model (``meso.finite``) with ``TransverseMaterial.from_law(law, point)`` (the
material the ``vumat`` and ``umat-fs`` exports write, nothing identified), against the
micro replicate mean at the held-out design points of a cube.

For each point: the solve's status, the last strain it reached, the largest force error
relative to the micro curve's largest force, ``max |F_meso − F_micro| / max F_micro``
over the strains reached (the definition of ``multiscale-tow check``), the width error
``max |W_meso − W_micro| / W_micro(0)``, and the forces at four strains.

    python studies/finite_check.py LAW.json CUBE.nc [--points K] [--json OUT.json]
                                   [--cells DIR] [--fem]

A free tow carries the scene's coating belt (E_r h = coating modulus × thickness); a
tow in a die none (see ``meso.design_points.meso_for_scene``).

With ``--cells DIR`` (the output folder of ``studies/cell_material.py``: its
``cells_biaxial.nc``, ``cells_uniaxial.nc`` and ``cells_shear.nc``) the material is the
one identified from the periodic cells instead (``TransverseMaterial.from_cells`` with
the pure-shear law), at the point's fibre modulus and the cube's Vf0: nothing of the
tows is in it, so every point of the cube is held out of it; LAW.json only chooses the
points.

With ``--fem`` the meso model is the energy of linear triangles (``meso.fem``), minimised
at each plate position, instead of the finite volumes of ``meso.finite``.
"""
from __future__ import annotations

import argparse
import json
import time
import warnings


def cell_laws(folder):
    """The three cell laws of a ``studies/cell_material.py`` output folder."""
    from pathlib import Path
    import xarray as xr
    from multiscale_tow.law import fit
    laws = []
    for path, target in (("biaxial", "core"), ("uniaxial", "cell_shear"),
                         ("shear", "cell_pure_shear")):
        with xr.open_dataset(Path(folder) / f"cells_{path}.nc") as ds:
            cube = ds.load()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            laws.append(fit(cube, target=target))
    return laws


def run(law_path, cube_path, points=None, cells=None, fem=False):
    import numpy as np
    import xarray as xr
    from multiscale_tow.law.law import Law
    from multiscale_tow.law.transverse import TransverseMaterial
    from multiscale_tow.meso.design_points import meso_for_scene, micro_mean, select_points
    from multiscale_tow.scene import Scene
    from multiscale_tow.sweep.design import apply_factors

    with open(law_path) as fh:
        law = Law.from_dict(json.load(fh))
    with xr.open_dataset(cube_path) as ds:
        cube = ds.load()
    base = Scene.from_toml_text(cube.attrs["base_scene"], source=str(cube_path))
    stacked, _, chosen, _ = select_points(law, cube, "held-out")
    strains = cube.strain.values.astype(float)
    rows_out = []
    laws = cell_laws(cells) if cells else None
    for rows, factors in chosen[:points]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if laws is None:
                material = TransverseMaterial.from_law(law, factors)
            else:
                scene = apply_factors(base, factors)
                at = {"fiber_modulus": scene.fiber.modulus,
                      "tow.volume_fraction": scene.tow.volume_fraction}
                material = TransverseMaterial.from_cells(laws[0], laws[1], at,
                                                         pure_shear_law=laws[2],
                                                         extrapolate=True)
        t0 = time.perf_counter()
        meso = meso_for_scene(apply_factors(base, factors), material, strains, finite=True,
                              fem=fem)
        wall = time.perf_counter() - t0
        f_micro, w_micro, _ = micro_mean(stacked, rows)
        ok = meso.converged.values.astype(bool)
        reached = float(strains[ok].max())
        f_meso, w_meso = meso.force.values, meso.width.values
        force_error = width_error = None          # no strain > 0 reached: no error
        if reached > 0:
            force_error = float(np.max(np.abs(f_meso[ok] - f_micro[ok]))
                                / np.max(f_micro[ok]))
            width_error = float(np.max(np.abs(w_meso[ok] - w_micro[ok])) / w_micro[0])
        picks = [float(e) for e in (0.05, 0.1, 0.2, 0.3) if e <= reached + 1e-12]
        at = [int(np.argmin(np.abs(strains - e))) for e in picks]
        rows_out.append({
            "point": factors, "status": meso.attrs["status"], "reached_strain": reached,
            "max_relative_force_error": force_error, "width_error": width_error,
            "wall_s": round(wall, 1), "strains": picks,
            "force_micro_N_per_m": [float(f_micro[k]) for k in at],
            "force_meso_N_per_m": [float(f_meso[k]) for k in at],
            "mu_Pa": float(material.shear[0]),
            "material": "cells" if laws is not None else "law",
            "model": "fem" if fem else "fv"})
        print(json.dumps(rows_out[-1]), flush=True)
    return rows_out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("law")
    ap.add_argument("cube")
    ap.add_argument("--points", type=int, default=None, help="the first K held-out points")
    ap.add_argument("--json", default=None, help="write the rows to this file")
    ap.add_argument("--cells", default=None, metavar="DIR",
                    help="the material identified from these periodic cells "
                         "(studies/cell_material.py's output folder)")
    ap.add_argument("--fem", action="store_true",
                    help="the energy model of linear triangles (meso.fem) instead of the "
                         "finite volumes")
    args = ap.parse_args(argv)
    rows = run(args.law, args.cube, args.points, args.cells, args.fem)
    print("| point | status | reached | force error | width error | wall s |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        pt = ", ".join(f"{k} {v:g}" for k, v in r["point"].items())
        fe, we = r["max_relative_force_error"], r["width_error"]
        print(f"| {pt} | {r['status']} | {r['reached_strain']:.2f} | "
              + ("-" if fe is None else f"{100 * fe:.1f} %") + " | "
              + ("-" if we is None else f"{100 * we:.2f} %") + f" | {r['wall_s']} |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
