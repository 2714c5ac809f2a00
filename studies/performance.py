# %% [markdown]
# # Performance: run time against tow size, with the fitted exponent
#
# Jupytext percent-script; `STUDY_REDUCED=1` for the reduced setting (tests). Full
# square tows of growing size, 50 increments to 5 %: wall time of `solve` (model
# building included), Newton iterations, and the exponent of time ∝ N^p fitted in
# log-log. The run time against error study is `studies/bench_accuracy.py` (its
# Pareto plot is in the README); the process-level table is `studies/bench_micro.py`.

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
OUT = Path(os.environ.get("STUDY_OUT", "studies/out")) / "performance"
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
