"""The plate-compression problem handed to ``newton``: dofs, plate contact, contact lists.

Dofs are the centre coordinates, ``u = x.ravel()`` [m]. Prescribed dofs: the normal
coordinate of filaments on a symmetry plane, and the height of filaments touching
a plate (the paper's kinematic condition: a filament in contact moves with the plate,
and leaves it when the plate would have to pull it).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from .friction import FrictionState, PlateFriction
from .model import Model, Pairs


class PlateProblem:
    """Mutable solve state of one scene: plate positions, active sets, contact lists."""

    def __init__(self, model: Model, margin: float = 0.3):
        self.model = model
        d = model.d
        self.length = d
        self.stiffness_scale = model.k
        x = model.X
        # round-off of a pair force: k times the round-off of a distance (eps times
        # the tow's size), with a safety factor of 1000
        extent = float(np.abs(x).max()) + d
        self.force_floor = 1000 * np.finfo(float).eps * model.k * extent
        self.top0 = float(x[:, 1].max() + d / 2)
        self.bottom0 = 0.0 if model.quarter else float(x[:, 1].min() - d / 2)
        self.height0 = 2 * self.top0 if model.quarter else self.top0 - self.bottom0
        self.top, self.bottom = self.top0, self.bottom0
        self.on_top = x[:, 1] + d / 2 >= self.top0 - 1e-9 * d
        self.on_bottom = (np.zeros(model.n, bool) if model.quarter
                          else x[:, 1] - d / 2 <= self.bottom0 + 1e-9 * d)
        squeezed = self.on_top & (self.on_bottom | model.on_y)
        if squeezed.any():
            from ..scene import SceneError
            i = int(np.flatnonzero(squeezed)[0])
            raise SceneError(
                f"filament {i} at {tuple(x[i])} touches both plates (or the plate and its "
                "mirror): the paper's kinematic plate contact cannot compress a single "
                "filament, so a tow needs at least two filament layers across its "
                f"thickness (tow.semi_axes b = {model.scene.tow.semi_axes[1]} m, "
                f"d = {d} m)")
        # a die: rigid frictionless side walls at the initial width (x = 0 is a mirror
        # in the quarter model, so only the outer wall there)
        self.die = model.scene.loading.lateral == "die"
        self.right = float(x[:, 0].max() + d / 2)
        self.left = -np.inf if model.quarter else float(x[:, 0].min() - d / 2)
        if self.die:
            self.on_right = x[:, 0] + d / 2 >= self.right - 1e-9 * d
            self.on_left = (np.zeros(model.n, bool) if model.quarter
                            else x[:, 0] - d / 2 <= self.left + 1e-9 * d)
        else:
            self.right, self.left = np.inf, -np.inf
            self.on_right = np.zeros(model.n, bool)
            self.on_left = np.zeros(model.n, bool)
        self.fixed_sym = np.zeros(2 * model.n, bool)
        self.fixed_sym[0::2] = model.on_x
        self.fixed_sym[1::2] = model.on_y
        # the Verlet list holds every pair within the interaction range plus a skin
        self.skin = margin * d
        self.margin = self.skin + (model.interaction_range - d)
        self.rods = model.rods
        mu = model.scene.contact.friction
        self.friction = FrictionState(model, mu) if mu > 0 else None
        mu_p = model.scene.contact.plate_friction
        self.plate_friction = PlateFriction(model, mu_p) if mu_p > 0 else None
        # slipping friction makes the tangent non-symmetric: LU, not LDLᵀ
        self.symmetric = self.friction is None and self.plate_friction is None
        self._search_at = None
        self._pairs = None

    # -- load and constraints -----------------------------------------------------
    def set_strain(self, strain):
        """Move the plate(s) to a thickness reduction ``strain`` of the initial height."""
        half = strain * self.height0 / 2
        self._flips = np.zeros(self.model.n, dtype=np.int64)   # plate-contact changes
        self.top = self.top0 - half
        self.bottom = self.bottom0 + (0.0 if self.model.quarter else half)

    @property
    def free(self):
        fixed = self.fixed_sym.copy()
        fixed[1::2] |= self.on_top | self.on_bottom
        fixed[0::2] |= self.on_left | self.on_right
        return ~fixed

    def apply_prescribed(self, u):
        d = self.model.d
        x = u.reshape(-1, 2)
        x[self.model.on_x, 0] = 0.0
        x[self.model.on_y, 1] = 0.0
        x[self.on_top, 1] = self.top - d / 2
        x[self.on_bottom, 1] = self.bottom + d / 2
        x[self.on_right, 0] = self.right - d / 2
        x[self.on_left, 0] = self.left + d / 2

    def update_constraints(self, u, g, release):
        """Add filaments that pass a plate; with ``release``, drop those it would pull."""
        d = self.model.d
        x = u.reshape(-1, 2)
        gy = g.reshape(-1, 2)[:, 1]
        gx = g.reshape(-1, 2)[:, 0]
        tol = 1e-9 * d
        add_top = ~self.on_top & (x[:, 1] + d / 2 > self.top + tol)
        add_bot = ~self.on_bottom & (x[:, 1] - d / 2 < self.bottom - tol)
        if self.model.quarter:          # y = 0 is a symmetry plane, not a plate
            add_bot[:] = False
        add_right = ~self.on_right & (x[:, 0] + d / 2 > self.right + tol)
        add_left = ~self.on_left & (x[:, 0] - d / 2 < self.left - tol)
        changed = bool(add_top.any() or add_bot.any() or add_right.any() or add_left.any())
        self.on_top |= add_top
        self.on_bottom |= add_bot
        self.on_right |= add_right
        self.on_left |= add_left
        flips = getattr(self, "_flips", None)
        if flips is None:
            flips = self._flips = np.zeros(self.model.n, dtype=np.int64)
        flips += add_top | add_bot | add_right | add_left
        if release and not changed:
            ftol = 1e-9 * max(float(np.abs(gy).max()), self.force_floor)
            # plate force on a filament = g_y: the top plate may only push down (< 0).
            # A filament that has already come and gone twice in this increment stays
            # on the plate (loose packings otherwise cycle: it is released, falls back
            # past the plate, is added, ...); its pull is then within the tolerance.
            settled = flips < 3
            drop_top = self.on_top & (gy > ftol) & settled
            drop_bot = self.on_bottom & (gy < -ftol) & settled
            # the walls of a die push inwards only: right wall g_x < 0, left g_x > 0
            fxtol = 1e-9 * max(float(np.abs(gx).max()), self.force_floor)
            drop_right = self.on_right & (gx > fxtol) & settled
            drop_left = self.on_left & (gx < -fxtol) & settled
            changed = bool(drop_top.any() or drop_bot.any() or drop_right.any()
                           or drop_left.any())
            flips += drop_top | drop_bot | drop_right | drop_left
            self.on_top &= ~drop_top
            self.on_bottom &= ~drop_bot
            self.on_right &= ~drop_right
            self.on_left &= ~drop_left
        if changed:
            self.apply_prescribed(u)
        return changed

    def step_limit(self, u, du):
        """Largest fraction (<= 1) of the step ``du`` before a free filament passes a
        plate by more than 1e-6 d (so that it is added to the plate there)."""
        d = self.model.d
        y = u.reshape(-1, 2)[:, 1]
        dy = du.reshape(-1, 2)[:, 1]
        reach = 1e-6 * d
        alpha = 1.0
        up = ~self.on_top & (dy > 0)
        if up.any():
            room = np.maximum(self.top - (y[up] + d / 2), 0.0) + reach
            alpha = min(alpha, float(np.min(room / dy[up])))
        if not self.model.quarter:
            down = ~self.on_bottom & (dy < 0)
            if down.any():
                room = np.maximum((y[down] - d / 2) - self.bottom, 0.0) + reach
                alpha = min(alpha, float(np.min(room / -dy[down])))
        if self.die:
            xx = u.reshape(-1, 2)[:, 0]
            dx = du.reshape(-1, 2)[:, 0]
            out = ~self.on_right & (dx > 0)
            if out.any():
                room = np.maximum(self.right - (xx[out] + d / 2), 0.0) + reach
                alpha = min(alpha, float(np.min(room / dx[out])))
            back = ~self.on_left & (dx < 0) & np.isfinite(self.left)
            if back.any():
                room = np.maximum((xx[back] - d / 2) - self.left, 0.0) + reach
                alpha = min(alpha, float(np.min(room / -dx[back])))
        return alpha

    # -- contact lists ------------------------------------------------------------
    def pairs(self, x):
        """Bonded pairs plus all pairs within d + margin (Verlet list, kept while valid)."""
        if (self._pairs is None or
                np.max(np.abs(x - self._search_at)) > 0.5 * self.skin):
            cand = self.model.candidates(x, self.model.d + self.margin)
            self._pairs = Pairs.concat([self.model.bonded, cand])
            self._search_at = x.copy()
        return self._pairs

    # -- energy -------------------------------------------------------------------
    def energy(self, u):
        x = u.reshape(-1, 2)
        e = self.model.energy(x, self.pairs(x), self.rods, friction=self.friction)
        if self.plate_friction is not None:
            out = self._plate(x, self.gradient(u, plate=False))
            if out is not None:
                e += float(np.sum(0.5 * out[1] ** 2 / self.plate_friction.k_t))
        return e

    def evaluate(self, u, energy=True):
        """Energy, gradient (2N,) and the tangent (2N × 2N, CSC).

        Rows and columns of prescribed dofs are replaced by ``k`` on the diagonal, so
        the matrix keeps one sparsity pattern while the active set changes and its
        inertia is that of the tangent on the free dofs.
        """
        x = u.reshape(-1, 2)
        pairs = self.pairs(x)
        e, blocks = self.model.element_terms(x, pairs, self.rods, energy=energy,
                                             friction=self.friction)
        g = self.model.gradient(blocks)
        pattern = self._pattern_for(pairs, blocks)
        self.ordering = pattern.perm
        if self.plate_friction is None:
            return e, g, pattern.matrix(blocks, self.free, self.stiffness_scale)
        K, raw = pattern.matrix(blocks, self.free, self.stiffness_scale, raw=True)
        out = self._plate(x, g)
        if out is None:
            return e, g, K
        idx, f, slip, df_dg, df_dN, _ = out
        if energy and e is not None:
            e += float(np.sum(0.5 * f ** 2 / self.plate_friction.k_t))
        g = g.copy()
        g[2 * idx] += f
        # tangent, in the pattern's order: stick k_t on the x dof; slip: the row of
        # the reaction's y dof (unconstrained), times μ sign(g) (∂N/∂u)
        where = pattern.where
        n = K.shape[0]
        rows = [where[2 * idx]]
        cols = [where[2 * idx]]
        vals = [df_dg]
        s_idx = idx[slip]
        if s_idx.size:
            sign = self._normal_sign()[s_idx]
            R = raw.tocsr()[where[2 * s_idx + 1]].tocoo()
            keep = self.free[pattern.perm[R.col]]
            coef = (df_dN[slip] * sign)[R.row]
            rows.append(where[2 * s_idx][R.row][keep])
            cols.append(R.col[keep])
            vals.append((coef * R.data)[keep])
        S = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n, n))
        return e, g, (K + S).tocsc()

    def gradient(self, u, plate=True):
        x = u.reshape(-1, 2)
        blocks = self.model.element_terms(x, self.pairs(x), self.rods, tangent=False,
                                          energy=False, friction=self.friction)[1]
        g = self.model.gradient(blocks)
        if plate and self.plate_friction is not None:
            out = self._plate(x, g)
            if out is not None:
                g = g.copy()
                g[2 * out[0]] += out[1]
        return g

    # -- plate friction ---------------------------------------------------------------
    def _held(self):
        """Filaments held by a plate whose x dof is free."""
        return (self.on_top | self.on_bottom) & self.free[0::2]

    def _normal_sign(self):
        # compressive plate reaction: −g_y on the top plate, +g_y on the bottom one
        return np.where(self.on_top, -1.0, 1.0)

    def _plate(self, x, g_internal):
        return self.plate_friction.forces(x, g_internal, self._held(), self._normal_sign())

    def commit_plate_friction(self, u):
        x = u.reshape(-1, 2)
        g = self.gradient(u, plate=False)
        return self.plate_friction.commit(x, g, self._held(), self._normal_sign(),
                                          1.0 / self.model.mult)

    def _pattern_for(self, pairs, blocks):
        # keyed on the list objects themselves (an id() could be reused after a free)
        # (and on the friction history, which decides which pairs carry friction)
        hist = self.friction.keys if self.friction is not None else None
        key = getattr(self, "_pattern_key", (None, None, None))
        if key[0] is not pairs or key[1] is not self.rods or key[2] is not hist:
            self._pattern = _Pattern([b[0] for b in blocks], 2 * self.model.n)
            self._pattern_key = (pairs, self.rods, hist)
        return self._pattern

    # -- history ------------------------------------------------------------------
    def save(self):
        return (self.on_top.copy(), self.on_bottom.copy(), self.rods, self.top, self.bottom,
                self.on_left.copy(), self.on_right.copy())

    def restore(self, state):
        on_top, on_bottom, self.rods, self.top, self.bottom, on_left, on_right = state
        self.on_top, self.on_bottom = on_top.copy(), on_bottom.copy()
        self.on_left, self.on_right = on_left.copy(), on_right.copy()


class _Pattern:
    """Sparsity pattern of the tangent for one list of interactions, built once.

    The matrix it returns is in the order ``perm``: entry (i, j) couples dofs
    ``perm[i]`` and ``perm[j]``.
    """

    def __init__(self, dof_blocks, n_dof):
        rows = [np.repeat(d, 4, axis=1).ravel() for d in dof_blocks]
        cols = [np.tile(d, (1, 4)).ravel() for d in dof_blocks]
        diag = np.arange(n_dof)
        rows = np.concatenate(rows + [diag]).astype(np.int64)
        cols = np.concatenate(cols + [diag]).astype(np.int64)
        # the matrix is built in reverse Cuthill-McKee order (computed once per list):
        # SuperLU then factorises it in that order, faster here than its own orderings
        struct = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_dof, n_dof))
        self.perm = reverse_cuthill_mckee(struct, symmetric_mode=True).astype(np.int64)
        where = np.empty(n_dof, dtype=np.int64)
        where[self.perm] = np.arange(n_dof)
        self.where = where
        rows, cols = where[rows], where[cols]
        key = cols * n_dof + rows          # column-major: CSC order
        uniq, self.inv = np.unique(key, return_inverse=True)
        self.row = uniq % n_dof
        self.col = uniq // n_dof
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(self.col, minlength=n_dof))])
        self.n_entries = len(rows) - n_dof
        self.diag_pos = self.inv[self.n_entries:]   # diagonal slot of each original dof
        self.n_dof = n_dof
        self._free = None

    def matrix(self, blocks, free, scale, raw=False):
        """The constrained tangent (CSC, pattern order); with ``raw`` also the
        unconstrained one."""
        vals = np.concatenate([b[2].ravel() for b in blocks]) if blocks else np.zeros(0)
        data = np.bincount(self.inv[:self.n_entries], weights=vals, minlength=len(self.row))
        full = data.copy() if raw else None
        if self._free is None or not np.array_equal(self._free, free):
            self._free = free.copy()
            fp = free[self.perm]
            self._drop = ~(fp[self.row] & fp[self.col])
        data[self._drop] = 0.0
        data[self.diag_pos[~free]] = scale
        K = sp.csc_matrix((data, self.row, self.indptr), shape=(self.n_dof, self.n_dof))
        if raw:
            return K, sp.csc_matrix((full, self.row.copy(), self.indptr.copy()),
                                    shape=(self.n_dof, self.n_dof))
        return K
