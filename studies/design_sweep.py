# %% [markdown]
# # A design sweep: which factors control the tow's transverse stiffness and when
# # its coating ruptures
#
# A jupytext percent-script paired with `design_sweep.ipynb`; `STUDY_REDUCED=1` for the
# reduced setting (the tests). A Latin hypercube over aspect ratio, coating thickness
# and the two moduli gives sensitivity indices (SALib's RBD-FAST, which works on any
# sample, and standardised regression coefficients), SALib's Morris method its
# elementary effects; a grid over aspect ratio and
# coating thickness gives slices and heat maps of the stiffness and the coating
# rupture strain.

# %%
import os
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from SALib.analyze import rbd_fast

from multiscale_tow.sweep import Design, run

REDUCED = os.environ.get("STUDY_REDUCED") == "1"
OUT = Path(os.environ.get("STUDY_OUT", "studies/out")).resolve() / "design_sweep"
OUT.mkdir(parents=True, exist_ok=True)
samples = 12 if REDUCED else 64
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
cube = run(design, OUT / "cube.nc", workers=2, progress=False, force=True)
print(cube.attrs["points_done"], "done,", cube.attrs["points_failed"], "failed")

# %% [markdown]
# ## Sensitivity: secant stiffness at the final strain, and max coating stress

# %%
ok = cube.status.values == 1
names = design.names
stiff = (cube.force.isel(strain=-1) / cube.strain[-1]).values[ok]
coat = cube.max_coating_stress.isel(strain=-1).values[ok]
X = np.stack([cube[n].values[ok] for n in names], axis=1)
problem = {"num_vars": len(names), "names": names,
           "bounds": [[float(X[:, j].min()), float(X[:, j].max())] for j in range(len(names))]}
S1 = {}
for label, y in (("log stiffness", np.log(stiff)), ("log max coating stress", np.log(coat))):
    S1[label] = rbd_fast.analyze(problem, X, y, M=2 if REDUCED else 6, seed=0)["S1"]
    print(label, dict(zip(names, np.round(S1[label], 3))))
Xs = (np.log(X) - np.log(X).mean(0)) / np.log(X).std(0)
y = np.log(stiff)
coef, *_ = np.linalg.lstsq(np.c_[np.ones(len(y)), Xs], (y - y.mean()) / y.std(), rcond=None)
for n, c in sorted(zip(names, coef[1:]), key=lambda t: -abs(t[1])):
    print(f"{n:18s} standardised regression coefficient {c:+.3f}")

# %% [markdown]
# ### Morris elementary effects (SALib), on SALib's own trajectories
#
# Each trajectory changes one factor at a time; μ* (mean |elementary effect|) ranks
# the factors, σ flags interactions or nonlinearity. The micro solves run here
# directly (a sweep design holds grids and space-filling samples, not trajectories).

# %%
import warnings

from SALib.analyze import morris as morris_analyze
from SALib.sample import morris as morris_sample

import multiscale_tow as mt
from multiscale_tow.sweep.design import apply_factors

mproblem = {"num_vars": 4, "names": names,
            "bounds": [[2.0, 10.0], [2e-6, 20e-6], [230e9, 600e9], [1e9, 5e9]]}
trajectories = 3 if REDUCED else 12
Xm = morris_sample.sample(mproblem, trajectories, num_levels=4, seed=2)
ym = []
for row in Xm:
    scene = apply_factors(design.base, dict(zip(names, row)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = mt.solve(scene)
    ym.append(np.log(float(r.force.values[-1]) / float(r.strain.values[-1])))
mo = morris_analyze.analyze(mproblem, Xm, np.array(ym), num_levels=4, seed=2)
print(f"Morris on log stiffness ({len(Xm)} solves):")
for n, mu_star, sigma in zip(names, mo["mu_star"], mo["sigma"]):
    print(f"  {n:18s} mu* {mu_star:.3f}  sigma {sigma:.3f}")

# %%
fig, axes = plt.subplots(1, 4, figsize=(18, 4))
w = 0.4
pos = np.arange(len(names))
for k, (label, s) in enumerate(S1.items()):
    axes[0].barh(pos + (k - 0.5) * w, s, w, label=label)
axes[0].set_yticks(pos, names)
axes[0].set_xlabel("RBD-FAST first-order index S1")
axes[0].legend(fontsize=7)
axes[1].barh(names, coef[1:], color="C2")
axes[1].set_xlabel("standardised regression coefficient (log stiffness)")
sc = axes[2].scatter(cube.aspect_ratio.values[ok], stiff / 1e6,
                     c=np.log10(cube.fiber_modulus.values[ok]), cmap="viridis")
fig.colorbar(sc, ax=axes[2], label="log10 fibre modulus [Pa]")
axes[2].set_xlabel("aspect ratio")
axes[2].set_ylabel("secant stiffness at final strain [MN/m]")
axes[3].errorbar(mo["mu_star"], pos, xerr=mo["mu_star_conf"], fmt="o", color="C3")
axes[3].scatter(mo["sigma"], pos, marker="x", color="k", label="σ")
axes[3].set_yticks(pos, names)
axes[3].set_xlabel("Morris μ* (dots, 95 % CI), σ (×): log stiffness")
axes[3].legend(fontsize=7)
fig.tight_layout()
fig.savefig(OUT / "factors.png", dpi=150)

# %% [markdown]
# ## Slices and heat maps over aspect ratio and coating thickness
#
# (Measured: on the square lattice the stiffness hardly depends on the coating —
# Morris μ* of the coating's thickness and modulus is below 1e-3 — and it is not
# monotone in the aspect ratio: the lattice puts a whole number of rows into the
# thickness, and the width of the top row, which alone meets the plate up to 5 %,
# jumps with it.)
#
# A nylon sizing (80 MPa) never ruptures here: the largest coating stress at 5 %
# strain in the default sweep is 4.9 MPa. The rupture-strain map below is therefore
# for a weak sizing of 2 MPa (`coating.strength`, `on_rupture = "break"`); blank
# cells did not rupture before 5 %.

# %%
n = 3 if REDUCED else 5
grid = Design.from_toml_text(f"""
kind = "grid"
[base.tow]
semi_axes = [0.2e-3, 0.05e-3]
[base.coating]
strength = 2e6
on_rupture = "break"
[base.loading]
increments = {5 if REDUCED else 25}
[factors]
aspect_ratio = [{", ".join(f"{v:g}" for v in np.linspace(2, 10, n))}]
coating_thickness = [{", ".join(f"{v:g}" for v in np.linspace(2e-6, 20e-6, n))}]
""")
gc = run(grid, OUT / "grid.nc", workers=2, progress=False, force=True)
k_grid = (gc.force.isel(strain=-1) / gc.strain[-1]) / 1e6
rupture = 100 * gc.coating_rupture_strain
fig, axes = plt.subplots(1, 3, figsize=(14, 4))
for j, t in enumerate(gc.coating_thickness.values):
    axes[0].plot(gc.aspect_ratio, k_grid.sel(coating_thickness=t), "o-",
                 label=f"coating {1e6 * t:.1f} µm")
axes[0].set_xlabel("aspect ratio")
axes[0].set_ylabel("secant stiffness at 5 % [MN/m]")
axes[0].legend(fontsize=7)
for ax, field, label in ((axes[1], k_grid, "secant stiffness at 5 % [MN/m]"),
                         (axes[2], rupture, "coating rupture strain [%] (2 MPa sizing)")):
    m = ax.pcolormesh(gc.aspect_ratio, 1e6 * gc.coating_thickness, field.T.values,
                      shading="nearest", cmap="viridis")
    fig.colorbar(m, ax=ax, label=label)
    ax.set_xlabel("aspect ratio")
    ax.set_ylabel("coating thickness [µm]")
fig.tight_layout()
fig.savefig(OUT / "heatmaps.png", dpi=150)
print(rupture.round(2).values)
