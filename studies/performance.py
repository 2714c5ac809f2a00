# %% [markdown]
# # Performance: run time against tow size, with the fitted exponents
#
# A jupytext percent-script paired with `performance.ipynb`; `STUDY_REDUCED=1` for
# the reduced setting (tests). Part 1: full tows of aspect ratio 8, square lattice and
# random packing at Vf 0.6, from 1,000 to 24,000 filaments, 50 increments to 5 %: wall
# time of `solve` (model building included; for the random packing the packer's time
# is also shown alone), Newton iterations, and the exponent of time ∝ N^p fitted in
# log-log for each packing. Part 2: run time against error over the increments and the
# Newton tolerance on the paper scene (the full benchmark, with a random tow and more
# knobs, is `studies/bench_accuracy.py`; the process-level table
# `studies/bench_micro.py`, where the time goes `studies/bench_profile.py`). Timings
# are only comparable on an otherwise idle machine: the load during each solve is
# printed (CPU seconds of the whole machine per wall second; 1.0 = this solve alone).

# %%
import math
import os
import sys
import time
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import multiscale_tow as mt
from multiscale_tow import packing
from multiscale_tow.micro.model import build_model

sys.path.insert(0, str(Path("studies").resolve()))
sys.path.insert(0, str(Path(".").resolve()))
from _machine import busy_s  # noqa: E402

REDUCED = os.environ.get("STUDY_REDUCED") == "1"
OUT = Path(os.environ.get("STUDY_OUT", "studies/out")).resolve() / "performance"
OUT.mkdir(parents=True, exist_ok=True)
targets = [300, 1000] if REDUCED else [1000, 3000, 6000, 12000, 24000]
increments = 10 if REDUCED else 50
d = 10e-6


def semi_axes(n, packing_kind):
    """(a, b) of an aspect-8 ellipse holding about n filaments."""
    ab = n * d * d / (4 * 0.6) if packing_kind == "random" else n * d * d / math.pi
    b = math.sqrt(ab / 8)
    return [8 * b, b]


rows = []
for kind in ("square", "random"):
    for n_target in targets:
        scene = mt.Scene.paper().replace({
            "tow.symmetry": "full", "tow.packing": kind,
            "tow.semi_axes": semi_axes(n_target, kind), "loading.increments": increments})
        b0, t0 = busy_s(), time.perf_counter()
        t_pack = 0.0
        if kind == "random":
            tp = time.perf_counter()
            packing.filaments(scene)
            t_pack = time.perf_counter() - tp
        t1 = time.perf_counter()
        model = build_model(scene)
        ds = mt.solve(scene, model=model)
        wall = time.perf_counter() - t1
        load = (busy_s() - b0) / (time.perf_counter() - t0) if b0 is not None else float("nan")
        rows.append((kind, model.n, wall, t_pack, int(ds.newton_iterations.sum()),
                     ds.attrs["status"], int(ds.converged.sum()), load))
        print(f"{kind:7s} {model.n:7d} filaments  {wall:7.2f} s (packer {t_pack:5.2f} s)  "
              f"{rows[-1][4]:4d} iterations  {ds.attrs['status']} "
              f"({rows[-1][6]}/{ds.converged.size})  load {load:.2f}")

# %%
fig, ax = plt.subplots(figsize=(6, 4.2))
fits = {}
for kind, marker in (("square", "o"), ("random", "s")):
    sel = [r for r in rows if r[0] == kind]
    n = np.array([r[1] for r in sel], float)
    t = np.array([r[2] for r in sel])
    p, c = np.polyfit(np.log(n), np.log(t), 1)
    fits[kind] = p
    print(f"{kind}: time ~ N^{p:.2f}")
    line, = ax.loglog(n, t, marker + "-", label=f"{kind}: N^{p:.2f}")
    ax.loglog(n, np.exp(c) * n ** p, "--", color=line.get_color(), alpha=0.5)
    if kind == "random":
        ax.loglog(n, [r[3] for r in sel], marker + ":", color=line.get_color(), alpha=0.6,
                  label="random: the packer alone")
ax.set_xlabel("filaments")
ax.set_ylabel("wall time [s] (model and solve)")
ax.set_title(f"full tows, aspect 8, {increments} increments to 5 %")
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
