# %% [markdown]
# # A design sweep: which factors control the tow's transverse stiffness
#
# Jupytext percent-script; `STUDY_REDUCED=1` for the reduced setting (tests).
# A Latin hypercube over aspect ratio, coating thickness and the two moduli; the
# secant stiffness at the final strain is regressed on the (log) factors, and the
# standardised regression coefficients rank the factors.

# %%
import os
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from multiscale_tow.sweep import Design, run

REDUCED = os.environ.get("STUDY_REDUCED") == "1"
OUT = Path(os.environ.get("STUDY_OUT", "studies/out")) / "design_sweep"
OUT.mkdir(parents=True, exist_ok=True)
samples = 8 if REDUCED else 48
design = Design.from_toml_text(f"""
kind = "latin_hypercube"
samples = {samples}
seed = 1
[base.tow]
semi_axes = [0.2e-3, 0.05e-3]
[base.loading]
increments = {5 if REDUCED else 20}
[factors]
aspect_ratio = {{ min = 2.0, max = 10.0 }}
coating_thickness = {{ min = 2e-6, max = 20e-6 }}
fiber_modulus = {{ min = 230e9, max = 600e9, log = true }}
coating_modulus = {{ min = 1e9, max = 5e9, log = true }}
""")
cube = run(design, OUT / "cube.nc", workers=2, progress=False)
print(cube.attrs["points_done"], "done,", cube.attrs["points_failed"], "failed")

# %%
ok = cube.status.values == 1
stiff = (cube.force.isel(strain=-1) / cube.strain[-1]).values[ok]
names = design.names
X = np.stack([np.log(cube[n].values[ok]) for n in names], axis=1)
Xs = (X - X.mean(0)) / X.std(0)
y = np.log(stiff)
coef, *_ = np.linalg.lstsq(np.c_[np.ones(len(y)), Xs], (y - y.mean()) / y.std(), rcond=None)
for n, c in sorted(zip(names, coef[1:]), key=lambda t: -abs(t[1])):
    print(f"{n:18s} standardised coefficient {c:+.3f}")
fig, axes = plt.subplots(1, 2, figsize=(10, 4))
axes[0].barh(names, coef[1:])
axes[0].set_xlabel("standardised regression coefficient of log stiffness")
sc = axes[1].scatter(cube.aspect_ratio.values[ok], stiff / 1e6,
                     c=np.log10(cube.fiber_modulus.values[ok]), cmap="viridis")
fig.colorbar(sc, ax=axes[1], label="log10 fibre modulus [Pa]")
axes[1].set_xlabel("aspect ratio")
axes[1].set_ylabel("secant stiffness at final strain [MN/m]")
fig.tight_layout()
fig.savefig(OUT / "factors.png", dpi=150)
