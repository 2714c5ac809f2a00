"""The material identified from periodic cells on free tows of growing size: the micro
plate force of a free-sided wavy tow against the energy meso model (``meso.fem``) with
the material alone.

The tow is the free-sided example design's (``data/wavy_design.toml``: full elliptical
tows, 7 µm fibres, Vf0 0.5, AS4 waviness, the sizing belt, to 20 % in 20 increments) at
one design point (``--point``, default aspect 3, 0.2 µm, 300 GPa fibres, 1 GPa coating),
its semi-axes scaled to about ``--sizes`` filaments. The material is
``TransverseMaterial.from_cells`` with the pure-shear law, fitted to the cells of a
``studies/cell_material.py`` output folder (``--cells``), at the point's fibre modulus
and Vf0: nothing of the tows is in it. One JSON line per tow and seed: the forces at
5 / 10 / 15 / 20 %, their ratio meso / micro, and the widths.

    python studies/free_size.py --cells DIR [--sizes 1000 4000] [--seeds 1]
"""
from __future__ import annotations

import argparse
import json
import math
import time
import warnings

import numpy as np

POINT = {"aspect_ratio": 3.0, "coating_thickness": 2e-7, "fiber_modulus": 3e11,
         "coating_modulus": 1e9}
STRAINS = (0.05, 0.10, 0.15, 0.20)


def base_scene():
    """The free-sided example design's base scene."""
    from importlib.resources import files
    from multiscale_tow.sweep import Design
    text = (files("multiscale_tow") / "data" / "wavy_design.toml").read_text()
    return Design.from_toml_text(text).base


def run_one(n, seed, laws, point=POINT):
    from multiscale_tow.law.transverse import TransverseMaterial
    from multiscale_tow.meso.design_points import meso_for_scene
    from multiscale_tow.micro.solve import solve
    from multiscale_tow.sweep.design import apply_factors
    scene = apply_factors(base_scene(), point)
    a, b = scene.tow.semi_axes
    k = math.sqrt(n / 250.0)                   # the example's tows: about 250 filaments
    scene = scene.replace({"tow.semi_axes": [a * k, b * k], "tow.seed": seed})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        micro = solve(scene, progress=False)
        t_micro = time.perf_counter() - t0
        material = TransverseMaterial.from_cells(
            laws[0], laws[1], {"fiber_modulus": scene.fiber.modulus,
                               "tow.volume_fraction": scene.tow.volume_fraction},
            pure_shear_law=laws[2], extrapolate=True)
        t0 = time.perf_counter()
        meso = meso_for_scene(scene, material, micro.strain.values.astype(float),
                              finite=True, fem=True)
        t_meso = time.perf_counter() - t0
    e = micro.strain.values
    at = [int(np.argmin(np.abs(e - x))) for x in STRAINS]
    ok = (micro.attrs["status"] == "completed" and meso.attrs["status"] == "completed")
    return {"filaments": int(micro.attrs["filaments_full_tow"]), "seed": seed,
            "micro_status": micro.attrs["status"], "meso_status": meso.attrs["status"],
            "micro_s": round(t_micro, 1), "meso_s": round(t_meso, 1),
            "strains": [float(e[i]) for i in at],
            "micro_force_N_per_m": [float(micro.force[i]) for i in at],
            "meso_force_N_per_m": [float(meso.force[i]) for i in at],
            "ratio": [float(meso.force[i] / micro.force[i]) if ok else None for i in at],
            "micro_width_mm": [float(micro.width[i]) * 1e3 for i in at],
            "meso_width_mm": [float(meso.width[i]) * 1e3 for i in at]}


def main(argv=None):
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from finite_check import cell_laws
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", required=True, metavar="DIR",
                    help="studies/cell_material.py's output folder")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 4000])
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--out", help="write the rows as JSON here")
    args = ap.parse_args(argv)
    laws = cell_laws(args.cells)
    rows = []
    for n in args.sizes:
        for seed in range(args.seeds):
            rows.append(run_one(n, seed, laws))
            print(json.dumps(rows[-1]), flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
