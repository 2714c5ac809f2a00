# %% [markdown]
# # The paper's Figs. 4-6, and what changes with the model
#
# A jupytext percent-script: run it as `python studies/paper_reproduction.py` (or open
# it as a notebook with jupytext). `STUDY_REDUCED=1` runs a reduced setting (the
# tests do). Figures go to `studies/out/` (or `$STUDY_OUT`).

# %%
import os
import warnings
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import multiscale_tow as mt
from multiscale_tow.micro.model import build_model
from multiscale_tow.plots import micro_figures

REDUCED = os.environ.get("STUDY_REDUCED") == "1"
OUT = Path(os.environ.get("STUDY_OUT", "studies/out")) / "paper_reproduction"
OUT.mkdir(parents=True, exist_ok=True)
paper = mt.Scene.paper()
if REDUCED:
    paper = paper.replace({"tow.semi_axes": [0.3e-3, 0.06e-3], "loading.increments": 10})

# %% [markdown]
# ## Figs. 4, 5, 6 from the paper scene (quarter model)

# %%
scene = paper.replace({"output.fields": ["force", "coating", "positions"]})
model = build_model(scene)
ds = mt.solve(scene, model=model)
print(ds.attrs["status"], "-", ds.attrs["message"])
print(f"force at 4.3 %: {float(ds.force.interp(strain=0.043)):.4g} N/m")
print(micro_figures(ds, model, OUT))

# %% [markdown]
# ## The instability story
#
# The paper's lattice of frictionless discs is a mechanism. Without the stick
# stiffness of the reference contacts (`contact.tangential_stiffness_ratio = 0`)
# Newton's method stops within the first half percent; energy descent (the peer's
# method) follows the buckled path of the quarter model (rows slide by up to ~0.45 d,
# the x = 0 column held by the symmetry plane carries the load) reproducibly in
# increments and tolerance, but the full tow collapses: that force measures the
# symmetry constraint, not the tow. The default (0.1 k) converges everywhere with a
# positive definite tangent. Coulomb friction alone (no sizing bond, μ = 0.3, stick
# 0.1 k) also carries the lattice (see `friction_and_stability` for μ and the
# random packing). Stick stiffness, friction, packing and symmetry compared:

# %%
variants = {
    "default (stick 0.1 k), quarter": {},
    "stick 0.01 k": {"contact.tangential_stiffness_ratio": 0.01},
    "literal paper (no stick), Newton": {"contact.tangential_stiffness_ratio": 0.0},
    "literal paper, energy descent": {"contact.tangential_stiffness_ratio": 0.0,
                                      "solver.method": "minimise",
                                      "solver.max_iterations": 100},
    "literal paper, energy descent, full": {"contact.tangential_stiffness_ratio": 0.0,
                                            "solver.method": "minimise",
                                            "solver.max_iterations": 100,
                                            "tow.symmetry": "full"},
    "literal paper + Coulomb friction μ=0.3": {"contact.sizing_bond": False,
                                               "contact.friction": 0.3},
    "full tow": {"tow.symmetry": "full"},
    "hexagonal packing": {"tow.packing": "hexagonal"},
    "random Vf 0.6 (full)": {"tow.packing": "random", "tow.symmetry": "full"},
    "Johnson contact": {"contact.law": "johnson"},
}
fig, ax = plt.subplots(figsize=(7, 4.5))
for label, changes in variants.items():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = mt.solve(paper.replace(changes))
    ok = r.converged.values == 1
    tag = "" if r.attrs["status"] == "completed" else f" [{r.attrs['status']} at " \
        f"{100 * r.strain.values[ok][-1]:.1f} %]"
    ax.plot(100 * r.strain.values[ok], r.force.values[ok] / 1e3, label=label + tag)
    print(f"{label:32s} {r.attrs['status']:9s} stable everywhere: "
          f"{bool((r.stable.values[ok] == 1).all())}")
ax.set_xlabel("transverse strain [%]")
ax.set_ylabel("plate force, full tow [kN/m]")
ax.set_title("what changes with the model")
ax.legend(fontsize=7)
ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(OUT / "variants.png", dpi=150)

# %% [markdown]
# ## The literal paper model in the quarter: what the buckled path looks like

# %%
literal = paper.replace({"contact.tangential_stiffness_ratio": 0.0,
                         "solver.method": "minimise", "solver.max_iterations": 100,
                         "output.fields": ["force", "coating", "positions"]})
lm = build_model(literal)
with warnings.catch_warnings():
    warnings.simplefilter("ignore", RuntimeWarning)
    lit = mt.solve(literal, model=lm)
print(lit.attrs["status"], "-", lit.attrs["message"])
if lit.attrs["status"] == "completed":
    dx = np.abs(lit.x.values[-1] - lit.x_reference.values) / lm.d
    print(f"largest sideways slide {dx.max():.2f} d, median {np.median(dx):.3f} d")
print(micro_figures(lit, lm, OUT / "literal"))
