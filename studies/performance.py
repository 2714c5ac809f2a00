# %% [markdown]
# # Performance: run time against tow size, with the fitted exponent
#
# A jupytext percent-script paired with `performance.ipynb`; `STUDY_REDUCED=1` for
# the reduced setting (tests). Part 1: full square tows of growing size, 50 increments
# to 5 %: wall time of `solve` (model building included), Newton iterations, and the
# exponent of time ∝ N^p fitted in log-log. Part 2: run time against error over the
# increments and the Newton tolerance on the paper scene (the full benchmark, with a
# random tow and more knobs, is `studies/bench_accuracy.py`; the process-level table
# `studies/bench_micro.py`). Timings are only comparable on an otherwise idle machine.

# %%
import os
import time
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import multiscale_tow as mt
from multiscale_tow.micro.model import build_model

REDUCED = os.environ.get("STUDY_REDUCED") == "1"
OUT = Path(os.environ.get("STUDY_OUT", "studies/out")).resolve() / "performance"
OUT.mkdir(parents=True, exist_ok=True)
# semi-axis a of a tow with aspect ratio 8 (b = a / 8)
sizes = [0.2e-3, 0.4e-3, 0.8e-3] if REDUCED else [0.4e-3, 0.8e-3, 1.75e-3, 2.47e-3]
increments = 10 if REDUCED else 50

rows = []
for a in sizes:
    scene = mt.Scene.paper().replace({"tow.symmetry": "full", "tow.semi_axes": [a, a / 8],
                                      "loading.increments": increments})
    t0 = time.perf_counter()
    model = build_model(scene)
    ds = mt.solve(scene, model=model)
    wall = time.perf_counter() - t0
    rows.append((model.n, wall, int(ds.newton_iterations.sum()), ds.attrs["status"]))
    print(f"{model.n:7d} filaments  {wall:7.2f} s  {rows[-1][2]:4d} iterations  "
          f"{ds.attrs['status']}")

# %%
n = np.array([r[0] for r in rows], float)
t = np.array([r[1] for r in rows])
p, c = np.polyfit(np.log(n), np.log(t), 1)
print(f"time ~ N^{p:.2f}")
fig, ax = plt.subplots(figsize=(5.5, 4))
ax.loglog(n, t, "o-", label="measured")
ax.loglog(n, np.exp(c) * n ** p, "--", label=f"fit: N^{p:.2f}")
ax.set_xlabel("filaments")
ax.set_ylabel("wall time [s]")
ax.set_title(f"full square tows, {increments} increments")
ax.grid(alpha=0.3, which="both")
ax.legend()
fig.tight_layout()
fig.savefig(OUT / "scaling.png", dpi=150)

# %% [markdown]
# ## Run time against error (paper scene, quarter model)
#
# The reference: 100 increments (20 reduced) at tolerance 1e-9. Errors of the force
# curve on the reference's strains (linear interpolation) and of the final coating
# stress.

# %%
from bench_accuracy import errors

paper = mt.Scene.paper()
if REDUCED:
    paper = paper.replace({"tow.semi_axes": [0.3e-3, 0.06e-3]})
model = build_model(paper)
ref = mt.solve(paper.replace({"loading.increments": 20 if REDUCED else 100,
                              "solver.tolerance": 1e-9}), model=model)
table = []
for inc in ([5, 10] if REDUCED else [5, 10, 25, 50]):
    for tol in (1e-3, 1e-5, 1e-7):
        sc = paper.replace({"loading.increments": inc, "solver.tolerance": tol})
        t0 = time.perf_counter()
        ds = mt.solve(sc, model=model)
        wall = time.perf_counter() - t0
        l2, mx, ce = errors(ds, ref)
        table.append((inc, tol, wall, l2, mx, ce))
        print(f"{inc:3d} increments  tol {tol:.0e}  {wall:6.3f} s  force L2 {l2:.2e}  "
              f"max {mx:.2e}  coating {ce:.2e}")
fig, ax = plt.subplots(figsize=(5.5, 4))
for tol in (1e-3, 1e-5, 1e-7):
    rows_t = [r for r in table if r[1] == tol]
    ax.loglog([r[2] for r in rows_t], [max(r[4], 1e-12) for r in rows_t], "o-",
              label=f"tolerance {tol:.0e}")
ax.set_xlabel("wall time [s] (model built once)")
ax.set_ylabel("max relative force error")
ax.set_title("paper scene: time against error")
ax.grid(alpha=0.3, which="both")
ax.legend()
fig.tight_layout()
fig.savefig(OUT / "time_vs_error.png", dpi=150)
