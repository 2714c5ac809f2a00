"""The periodic cell: a random packing in a periodic box, deformed along a path.

A material test of the packing, free of plates, walls and belt. The box's side lengths
follow ``loading.path`` (``cell_stretch``); a filament interacts with the nearest image
of each neighbour (``Pairs.shift``), and every filament's centre is a free dof but one
(the anchor, which takes out the rigid translation). At each load the centres are first
mapped affinely with the box (the predictor), then relaxed by the micro solver's Newton
method or energy descent as any scene. What a converged cell measures is
:func:`multiscale_tow.micro.observables.cell_record`: the Love–Weber stress of the box,
its Vf and its energy.

>>> import numpy as np
>>> cell_stretch("uniaxial", 0.1), cell_stretch("biaxial", 0.1)
((1.0, 0.9), (0.9, 0.9))
>>> sx, sy = cell_stretch("shear", 0.2)
>>> round(sx * sy, 12), sy
(1.0, 0.8)
"""
from __future__ import annotations

import numpy as np

from .model import Model
from .problem import PlateProblem

__all__ = ["CellProblem", "cell_stretch", "PATHS"]

#: the deformation paths of a cell, by ``loading.path``
PATHS = ("uniaxial", "biaxial", "shear")


def cell_stretch(path: str, strain: float) -> tuple[float, float]:
    """The box's stretches (λx, λy) at a load ``strain`` of the path.

    ``uniaxial``: y shortened by ``strain``, x held (uniaxial strain, the die's);
    ``biaxial``: both sides shortened by ``strain`` (area ratio (1 − strain)²);
    ``shear``: pure shear at constant area, y shortened by ``strain``, x lengthened
    by 1 / (1 − strain)."""
    lam = 1.0 - strain
    if path == "uniaxial":
        return 1.0, lam
    if path == "biaxial":
        return lam, lam
    if path == "shear":
        return 1.0 / lam, lam
    raise ValueError(f"unknown cell path {path!r}; choose one of {', '.join(PATHS)}")


class CellProblem(PlateProblem):
    """The solve state of a periodic cell, with the interface Newton's method and the
    load stepping use for a plate problem: no plate, wall or symmetry plane holds a
    filament; the anchor's centre moves with the box."""

    def __init__(self, model: Model, margin: float | None = None):
        super().__init__(model, margin)
        n = model.n
        self.on_top, self.on_bottom = np.zeros(n, bool), np.zeros(n, bool)
        self.on_left, self.on_right = np.zeros(n, bool), np.zeros(n, bool)
        self.top, self.bottom, self.right, self.left = np.inf, -np.inf, np.inf, -np.inf
        self.die = False
        self.path = model.scene.loading.path or "uniaxial"
        self.stretch = np.ones(2)
        # the anchor: the filament with the most bonded neighbours (a rattler would
        # leave the rigid translation free)
        count = np.bincount(np.concatenate([model.bonded.i, model.bonded.j]), minlength=n)
        self.anchor = int(np.argmax(count))
        self.fixed_sym = np.zeros(2 * n, bool)
        self.fixed_sym[2 * self.anchor:2 * self.anchor + 2] = True
        self.height0 = float(model.cell0[1])

    # -- the box ------------------------------------------------------------------
    def set_strain(self, strain):
        """Deform the box to the path's ``strain``."""
        self._set_stretch(np.array(cell_stretch(self.path, strain)))

    def _set_stretch(self, stretch):
        model = self.model
        self.stretch = stretch
        model.cell = model.cell0 * stretch
        # the separations of periodic pairs changed with the box: no kept term holds,
        # and the contact list is searched again at the next evaluation (it keeps its
        # pattern where the new search finds no pair it lacks)
        for cache in ("_pair_cache", "_sym_cache", "_virial_cache"):
            model.__dict__.pop(cache, None)
        if self.contacts._search_at is not None:
            self.contacts._search_at = np.full_like(self.contacts._search_at, np.inf)

    def affine(self, u, strain_from, strain_to):
        """``u`` (a state at ``strain_from``) mapped with the box to ``strain_to``."""
        ratio = (np.array(cell_stretch(self.path, strain_to))
                 / np.array(cell_stretch(self.path, strain_from)))
        return (u.reshape(-1, 2) * ratio).ravel()

    @property
    def area(self):
        """The box's current area [m²]."""
        return float(np.prod(self.model.cell))

    # -- constraints: the anchor only -----------------------------------------------
    @property
    def free(self):
        return ~self.fixed_sym

    def apply_prescribed(self, u):
        x = u.reshape(-1, 2)
        x[self.anchor] = self.model.X[self.anchor] * self.stretch

    def update_constraints(self, u, g, release):
        return False

    def step_limit(self, u, du):
        return 1.0

    # -- history ------------------------------------------------------------------
    def save(self):
        return super().save() + (self.stretch.copy(),)

    def restore(self, state):
        super().restore(state[:-1])
        self._set_stretch(state[-1].copy())
