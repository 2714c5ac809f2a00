# %% [markdown]
# # The law: fitting, model comparison, the continuum check, exported tables
#
# A jupytext percent-script paired with `law_and_check.ipynb`; `STUDY_REDUCED=1` for
# the reduced setting (the tests). Uses the shipped reference cube
# (`data/reference_cube.nc`, the default sweep). Two laws are fitted: to the plate
# pressure F/W0 (the tow's compression curve) and to the core stress (a material
# law); the second is the material of the FiPy meso model, whose plate force is
# compared with the micro force at the design points the fit held out.

# %%
import os
import warnings
from pathlib import Path

import xarray as xr

from multiscale_tow.law import fit
from multiscale_tow.law.export import write_abaqus, write_csv, write_lsdyna
from multiscale_tow.meso.check import check, summary_table
from multiscale_tow.plots import check_figures, law_figures

REDUCED = os.environ.get("STUDY_REDUCED") == "1"
OUT = Path(os.environ.get("STUDY_OUT", "studies/out")).resolve() / "law_and_check"
OUT.mkdir(parents=True, exist_ok=True)
root = Path.cwd().resolve()
while not (root / "data" / "reference_cube.nc").exists() and root != root.parent:
    root = root.parent
cube = xr.open_dataset(root / "data" / "reference_cube.nc").load()

# %% [markdown]
# ## Fitting and model comparison (10-fold cross-validation over design points)

# %%
with warnings.catch_warnings():
    warnings.simplefilter("ignore", RuntimeWarning)
    law = fit(cube)
    material = fit(cube, target="core")
for lw in (law, material):
    print(f"target {lw.target}:")
    for name, sc in lw.cross_validation["all_models"].items():
        rms, mx = sc["rms_relative_error"], sc["max_relative_error"]
        print(f"  {name:12s} CV rms {rms if rms is None else f'{100 * rms:.2f} %'}  "
              f"max {mx if mx is None else f'{100 * mx:.2f} %'}")
    print("  chosen:", lw.model, "monotone:", lw.monotone, "held out:", len(lw.held_out))
print(law_figures(law, cube, OUT))

# %% [markdown]
# ## The continuum check: the material law in the FiPy meso model
#
# Each held-out point's tow outline is meshed (gmsh triangles into a FiPy `Mesh2D`)
# and pressed by a rigid plate; the plate force was never fitted.

# %%
points = 2 if REDUCED else "held-out"
result = check(material, cube, points)
print(summary_table(result))
print(check_figures(result, OUT))

# %% [markdown]
# ## What the exported tables look like

# %%
at = {n: 0.5 * (law.validity[n]["min"] + law.validity[n]["max"]) for n in law.regressors.names}
write_csv(material, OUT / "material.csv", at)
write_lsdyna(material, OUT / "law.k", [dict(at, aspect_ratio=a) for a in (2.0, 4.0, 8.0)],
             vary="aspect_ratio")
write_abaqus(material, OUT / "law.inp", at)
print((OUT / "material.csv").read_text()[:600])
print((OUT / "law.k").read_text()[:1200])
