# %% [markdown]
# # The law: fitting, model comparison, exported tables
#
# Jupytext percent-script; `STUDY_REDUCED=1` for the reduced setting (tests). Uses
# the shipped reference cube (`data/reference_cube.nc`, the default sweep). The FiPy
# continuum check (issue 5) is not built yet.

# %%
import os
import warnings
from pathlib import Path

import xarray as xr

from multiscale_tow.law import fit
from multiscale_tow.law.export import write_abaqus, write_csv, write_lsdyna
from multiscale_tow.plots import law_figures

OUT = Path(os.environ.get("STUDY_OUT", "studies/out")) / "law_and_check"
OUT.mkdir(parents=True, exist_ok=True)
root = Path(__file__).resolve().parents[1] if "__file__" in globals() else Path.cwd()
cube = xr.open_dataset(root / "data" / "reference_cube.nc")
with warnings.catch_warnings():
    warnings.simplefilter("ignore", RuntimeWarning)
    law = fit(cube)
for name, sc in law.cross_validation["all_models"].items():
    print(f"{name:12s} rms {sc['rms_relative_error']}  max {sc['max_relative_error']}")
print("chosen:", law.model, "monotone:", law.monotone, "held out:", len(law.held_out))
print(law_figures(law, cube, OUT))

# %%
at = {n: 0.5 * (law.validity[n]["min"] + law.validity[n]["max"]) for n in law.regressors.names}
write_csv(law, OUT / "law.csv", at)
write_lsdyna(law, OUT / "law.k", [dict(at, aspect_ratio=a) for a in (2.0, 4.0, 8.0)],
             vary="aspect_ratio")
write_abaqus(law, OUT / "law.inp", at)
print((OUT / "law.k").read_text()[:1200])
