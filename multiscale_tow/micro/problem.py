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
            from ..packing import point_text
            from ..scene import SceneError
            i = int(np.flatnonzero(squeezed)[0])
            raise SceneError(
                f"filament {i} at {point_text(x[i])} touches both plates (or the plate "
                "and its "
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
        # slipping friction makes the tangent non-symmetric: LU, not LDLᵀ (unless
        # frozen, below); the upper-triangle assembly is the frictionless one
        self.symmetric = self.friction is None and self.plate_friction is None
        self._search_at = None
        self._pairs = None

    @property
    def frictionless(self):
        return self.friction is None and self.plate_friction is None

    @property
    def upper(self):
        """The tangent comes as its upper triangle (``evaluate(upper=True)``)."""
        return self.symmetric and self.frictionless

    # -- friction at frozen normal forces (energy descent) --------------------------
    def freeze(self, u):
        """Hold friction's normal forces at their values in ``u``: the forces are then
        a potential's gradient and the tangent symmetric (:mod:`.friction`)."""
        x = u.reshape(-1, 2)
        if self.friction is not None:
            self.friction.freeze(self.pairs(x), x)
        if self.plate_friction is not None:
            # (the internal force without the plates' friction: its state is not read)
            self.plate_friction.freeze(self.gradient(u, plate=False), self._held(),
                                       self._normal_sign())
        self.symmetric = True

    def thaw(self):
        """Back to the live normal forces (and the non-symmetric tangent)."""
        for fr in (self.friction, self.plate_friction):
            if fr is not None:
                fr.thaw()
        self.symmetric = self.frictionless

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
        # valid while no filament has moved more than half the skin (Euclidean: a
        # pair left out then cannot have come within the interaction range; the
        # largest component, used before, let two filaments moving diagonally
        # towards each other close 1.41 skins)
        dx = x - self._search_at if self._pairs is not None else None
        if dx is None or np.max(np.einsum("ij,ij->i", dx, dx)) > (0.5 * self.skin) ** 2:
            cand = self.model.candidates(x, self.model.d + self.margin)
            keys = np.sort(cand.keys(self.model.n))
            old = getattr(self, "_cand_keys", None)
            # a list that holds every pair the new search found is still a valid
            # Verlet list (the extra pairs are evaluated exactly): keeping it keeps the
            # tangent's pattern and the factoriser's symbolic analysis
            if (self._pairs is None or old is None or len(keys) > len(old)
                    or not np.isin(keys, old, assume_unique=True).all()):
                self._pairs = Pairs.concat([self.model.bonded, cand])
                self._cand_keys = keys
            self._search_at = x.copy()
        return self._pairs

    # -- energy -------------------------------------------------------------------
    def energy(self, u):
        x = u.reshape(-1, 2)
        if self.frictionless:
            # the sums of the symmetric path, as Newton's evaluations have them (the
            # line search compares the two)
            return self.model.sym_terms(x, self.pairs(x), self.rods, tangent=False,
                                        energy=True, bonded_first=True)[0]
        e = self.model.energy(x, self.pairs(x), self.rods, friction=self.friction)
        if self.plate_friction is not None:
            out = self._plate(x, self.gradient(u, plate=False))
            if out is not None:
                e += self.plate_friction.stored(x, out[1], out[0])
        return e

    def evaluate(self, u, energy=True, upper=False):
        """Energy, gradient (2N,) and the tangent (2N × 2N, CSC).

        Rows and columns of prescribed dofs are replaced by ``k`` on the diagonal, so
        the matrix keeps one sparsity pattern while the active set changes and its
        inertia is that of the tangent on the free dofs. With ``upper`` (Newton's
        method) a symmetric tangent comes as an :class:`UpperTangent`: its upper
        triangle, assembled directly from each element's three stiffness components,
        in its own order (``ordering``), which the LDLᵀ factoriser takes as it is;
        the same matrix to round-off (tested), 4-5 times faster at 12K filaments.
        """
        if upper and self.symmetric and self.frictionless:
            return self._evaluate_symmetric(u, energy)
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
            e += self.plate_friction.stored(x, f, idx)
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

    def _evaluate_symmetric(self, u, energy):
        """The frictionless evaluation: gradient and upper triangle of the tangent
        straight from the three components of each element's 2 × 2 stiffness."""
        e, sets, T = self._sym_tangent(u, energy)
        return e, self._sym_gradient(sets), T

    def projected_tangent(self, u):
        """The tangent at ``u`` with each element's stiffness projected on the positive
        semidefinite cone (``Model.sym_terms(projected=True)``), as an
        :class:`UpperTangent` in the pattern of :meth:`evaluate` (``upper=True``):
        energy descent's step where the tangent is indefinite. With friction frozen
        (:meth:`freeze`) the whole matrix, friction's stick springs added."""
        if self.upper:
            return self._sym_tangent(u, False, projected=True)[2]
        x = u.reshape(-1, 2)
        pairs = self.pairs(x)
        _, blocks = self.model.element_terms(x, pairs, self.rods, energy=False,
                                             friction=self.friction, projected=True)
        pattern = self._pattern_for(pairs, blocks)
        self.ordering = pattern.perm
        K = pattern.matrix(blocks, self.free, self.stiffness_scale, raw=self.plate_friction is not None)
        if self.plate_friction is None:
            return K
        K, _ = K
        out = self._plate(x, self.gradient(u, plate=False))
        if out is None:
            return K
        idx, df_dg = out[0], out[3]
        where = pattern.where
        S = sp.csc_matrix((df_dg, (where[2 * idx], where[2 * idx])), shape=K.shape)
        return (K + S).tocsc()

    def _sym_tangent(self, u, energy, projected=False):
        x = u.reshape(-1, 2)
        pairs = self.pairs(x)
        e, sets = self.model.sym_terms(x, pairs, self.rods, energy=energy,
                                       bonded_first=True, projected=projected)
        key = getattr(self, "_sym_key", (None, None))
        if key[0] is not pairs or key[1] is not self.rods:
            self._sym_pattern = _UpperPattern(self.model, [el for el, _, _ in sets])
            self._sym_key = (pairs, self.rods)
        pattern = self._sym_pattern
        self.ordering = pattern.perm
        T = pattern.tangent([k3 for _, _, k3 in sets], self.free, self.stiffness_scale)
        # (the closure holds the dropped slots, not T: a cycle through T would keep
        # every tangent's values alive until the garbage collector ran, measured
        # 1.4 GB peak instead of 0.5 GB on the 24K random tow)
        dropped = T.dropped
        T.near = lambda: pattern.near_slots(self.model, pairs, x.copy(), dropped)
        return e, sets, T

    def _sym_gradient(self, sets):
        """The gradient of ``Model.gradient`` (the same terms; summed in another
        order, so equal to round-off), as one sparse product."""
        pattern = self._sym_pattern
        if not sets:
            return np.zeros(2 * self.model.n)
        return pattern.gather @ np.concatenate(
            [f.ravel() for f in pattern.merged([f for _, f, _ in sets])])

    def gradient(self, u, plate=True):
        x = u.reshape(-1, 2)
        pairs = self.pairs(x)
        key = getattr(self, "_sym_key", (None, None))
        if self.frictionless and key[0] is pairs and key[1] is self.rods:
            # the line search's merit: the same sums as below, without the blocks
            _, sets = self.model.sym_terms(x, pairs, self.rods, tangent=False,
                                           energy=False, bonded_first=True)
            return self._sym_gradient(sets)
        blocks = self.model.element_terms(x, pairs, self.rods, tangent=False,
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


class UpperTangent:
    """The upper triangle of a symmetric tangent in its pattern's order (CSC arrays).

    ``data`` holds every slot of the pattern, zeros included (the factoriser keeps
    the symbolic analysis of a structure that contains the nonzeros); ``full()`` is
    the whole matrix as ``PlateProblem.evaluate`` returns it.
    """

    def __init__(self, pattern, data):
        self.pattern = pattern
        self.data = data
        self.shape = (pattern.n_dof, pattern.n_dof)
        self.near = None        # a callable: slots to keep in the structure (or None)
        self.dropped = None     # slots of nonzeros zeroed on prescribed dofs

    def upper(self):
        p = self.pattern
        return sp.csc_matrix((self.data, p.row, p.indptr), shape=self.shape)

    def full(self):
        U = self.upper()
        d = self.data[self.pattern.diag_slot]
        return (U + U.T - sp.diags(d, format="csc")).tocsc()

    def toarray(self):
        return self.full().toarray()


class _UpperPattern:
    """Upper triangle of the tangent's sparsity pattern, built from node pairs.

    Every element couples the two dofs of each of its two filaments, so the dof
    pattern is the node pattern with 2 × 2 blocks: it is built from the unique node
    pairs (E keys sorted, not 16 E), ordered by reverse Cuthill-McKee on the node
    graph (node p's dofs at 2p, 2p + 1), and the slot of each of an element's upper
    entries is computed, not searched. The matrix is in the order ``perm``: entry
    (i, j) couples dofs ``perm[i]`` and ``perm[j]``.
    """

    def __init__(self, model, sets):
        n = model.n
        self.n_dof = nd = 2 * n
        ii = np.concatenate([el.i for el in sets]).astype(np.int64)
        jj = np.concatenate([el.j for el in sets]).astype(np.int64)
        off = ii != jj
        a, b = np.minimum(ii, jj)[off], np.maximum(ii, jj)[off]
        und = np.unique(a * n + b)
        ua, ub = und // n, und % n
        graph = sp.csr_matrix((np.ones(2 * len(und)), (np.concatenate([ua, ub]),
                                                        np.concatenate([ub, ua]))),
                              shape=(n, n))
        node_perm = reverse_cuthill_mckee(graph, symmetric_mode=True).astype(np.int64)
        wn = np.empty(n, dtype=np.int64)
        wn[node_perm] = np.arange(n)
        self.perm = np.stack([2 * node_perm, 2 * node_perm + 1], axis=1).ravel()
        where = np.empty(nd, dtype=np.int64)
        where[self.perm] = np.arange(nd)
        self.where = where
        # upper blocks: node column Q = max position, row P = min position
        P, Q = np.minimum(wn[ua], wn[ub]), np.maximum(wn[ua], wn[ub])
        order = np.lexsort((P, Q))
        P, Q = P[order], Q[order]
        deg = np.bincount(Q, minlength=n)            # upper neighbours of each node column
        first = np.concatenate([[0], np.cumsum(deg)[:-1]])
        rank = np.arange(len(P)) - first[Q]
        # column 2Q: 2 deg rows of neighbours + (2Q); column 2Q + 1: 2 deg + (2Q, 2Q + 1)
        counts = np.empty(nd, dtype=np.int64)
        counts[0::2] = 2 * deg + 1
        counts[1::2] = 2 * deg + 2
        self.indptr = np.concatenate([[0], np.cumsum(counts)])
        nnz = int(self.indptr[-1])
        row = np.empty(nnz, dtype=np.int64)
        start = self.indptr[:-1]
        # neighbour rows
        for beta in (0, 1):
            base = start[2 * Q + beta] + 2 * rank
            row[base] = 2 * P
            row[base + 1] = 2 * P + 1
        nodes = np.arange(n)
        row[start[0::2] + 2 * deg] = 2 * nodes
        row[start[1::2] + 2 * deg] = 2 * nodes
        row[start[1::2] + 2 * deg + 1] = 2 * nodes + 1
        self.row = row
        self.col = np.repeat(np.arange(nd), counts)
        self.diag_slot = np.empty(nd, dtype=np.int64)
        self.diag_slot[0::2] = start[0::2] + 2 * deg
        self.diag_slot[1::2] = start[1::2] + 2 * deg + 1
        # rank of each unique node pair, for the element lookup
        pair_rank = np.empty(len(und), dtype=np.int64)
        pair_rank[order] = rank
        # every element's upper entries (a, b) (p <= q of its 16): value
        # s_a s_b k[a % 2, b % 2], with their slot
        comp = np.array([[0, 1], [1, 2]])                 # kxx, kxy, kyy
        srcs, signs, slots, grad_dofs, svs = [], [], [], [], []
        # sets that are the first elements of set 0 again (the bonded pairs' stick
        # springs): (set, count); their terms are added to set 0's before the maps,
        # which then hold 40 % fewer entries at 12K filaments
        self.repeats = []
        repeat_slots = []
        offset = 0
        for k, el in enumerate(sets):
            m = len(el.i)
            if slots and m <= len(sets[0].i) and all(
                    np.array_equal(getattr(el, f), getattr(sets[0], f)[:m])
                    for f in ("i", "j", "sj")):
                self.repeats.append((k, m))
                repeat_slots.append(slots[0][self.first_elem < m])
                continue
            i, j = el.i.astype(np.int64), el.j.astype(np.int64)
            dofs = np.stack([2 * i, 2 * i + 1, 2 * j, 2 * j + 1], axis=1)
            sv = np.concatenate([-np.ones((m, 2)), el.sj], axis=1)
            grad_dofs.append(dofs.ravel())
            svs.append(sv)
            two = np.flatnonzero(i != j)
            one = np.flatnonzero(i == j)
            e_idx, a_loc, b_loc, slot = self._two_node_entries(
                i[two], j[two], wn, start, deg, und, pair_rank, n)
            e_idx = two[e_idx]
            if one.size:
                # a filament with its own image (across a symmetry plane): all 16
                # entries in its node's block, the upper ones kept and summed
                e1, a1, b1, s1 = self._one_node_entries(dofs[one], where, start, deg)
                e_idx = np.concatenate([e_idx, one[e1]])
                a_loc, b_loc = np.concatenate([a_loc, a1]), np.concatenate([b_loc, b1])
                slot = np.concatenate([slot, s1])
            if not slots:
                self.first_elem = e_idx                    # element of each entry, set 0
            # (the set's components come component-major: kxx of all its elements,
            # then kxy, then kyy)
            srcs.append(offset + m * comp[a_loc % 2, b_loc % 2] + e_idx)
            signs.append((sv[e_idx, a_loc] * sv[e_idx, b_loc]))
            slots.append(slot)
            offset += 3 * m
        self.slot = np.concatenate(slots)
        self._repeat_slots = (np.concatenate(repeat_slots) if repeat_slots
                              else np.zeros(0, np.int64))
        # the tangent's values are a fixed linear map of the components: as a CSR
        # matrix (slots × components, duplicates summed), one sparse product per
        # tangent instead of a gather and a weighted bincount (measured at 12K
        # filaments: 2.5 ms a tangent before)
        self.scatter = sp.csr_matrix(
            (np.concatenate(signs), (self.slot, np.concatenate(srcs))), shape=(nnz, offset))
        # the gradient as a fixed linear map of the element forces f (E, 2), taken
        # element-major (fx, fy of element 0, then of element 1, ...): entry (dof of
        # end a, 2 e + a % 2) is the end's sign
        cols, off = [], 0
        for sv in svs:
            cols.append((off + 2 * np.arange(len(sv))[:, None] + [0, 1, 0, 1]).ravel())
            off += 2 * len(sv)
        self.gather = sp.csr_matrix(
            (np.concatenate([sv.ravel() for sv in svs]),
             (np.concatenate(grad_dofs), np.concatenate(cols))),
            shape=(nd, off))
        self.nnz = nnz
        self.sizes = [len(el.i) for el in sets]
        self._free = None

    def merged(self, per_set):
        """The sets' terms in the maps' columns: each repeated set's (``repeats``)
        added to the first terms of set 0. ``per_set``: a tuple of component arrays,
        or one array, per set."""
        if not self.repeats:
            return per_set
        skip = {k for k, _ in self.repeats}
        first = per_set[0]
        if isinstance(first, tuple):
            first = tuple(c.copy() for c in first)
            for k, m in self.repeats:
                for c, r in zip(first, per_set[k]):
                    c[:m] += r
        else:
            first = first.copy()
            for k, m in self.repeats:
                first[:m] += per_set[k]
        return [first] + [v for k, v in enumerate(per_set) if k and k not in skip]

    #: the upper entries of an element between two nodes: its end dofs (a, b) in
    #: 0..3 (0, 1: the first node's x, y; 2, 3: the second's), the two diagonal blocks,
    #: then the coupling block with its rows on the node placed first
    _DIAG = np.array([[0, 0], [0, 1], [1, 1], [2, 2], [2, 3], [3, 3]])
    _OFF = np.array([[0, 0], [0, 1], [1, 0], [1, 1]])         # (row α, column β)

    @classmethod
    def _two_node_entries(cls, i, j, wn, start, deg, und, pair_rank, n):
        """(element, a, b, slot) of the 10 upper entries of each element between two
        distinct nodes, element-major, computed from the structure (no search over
        the 16 entries)."""
        m = len(i)
        e = np.repeat(np.arange(m), 10)
        if not m:
            z = np.zeros(0, np.int64)
            return z, z, z, z
        wi, wj = wn[i], wn[j]
        rank = pair_rank[np.searchsorted(und, np.minimum(i, j) * n + np.maximum(i, j))]
        # the diagonal blocks: column 2P + β, row 2P + α (α <= β) at
        # start[2P + β] + 2 deg[P] + α
        da, db = cls._DIAG[:, 0], cls._DIAG[:, 1]
        node = np.where(da[None, :] < 2, wi[:, None], wj[:, None])       # (m, 6)
        beta, alpha = db % 2, da % 2
        diag_slot = start[2 * node + beta] + 2 * deg[node] + alpha
        # the coupling block: rows on the node placed first (position R < C), columns
        # on the other: start[2C + β] + 2 rank + α
        first_i = (wi < wj)[:, None]
        col_node = np.maximum(wi, wj)[:, None]
        oa, ob = cls._OFF[:, 0], cls._OFF[:, 1]
        off_slot = start[2 * col_node + ob] + 2 * rank[:, None] + oa
        a_off = np.where(first_i, oa, 2 + oa)
        b_off = np.where(first_i, 2 + ob, ob)
        a = np.concatenate([np.broadcast_to(da, (m, 6)), a_off], axis=1).ravel()
        b = np.concatenate([np.broadcast_to(db, (m, 6)), b_off], axis=1).ravel()
        slot = np.concatenate([diag_slot, off_slot], axis=1).ravel()
        return e, a, b, slot

    @staticmethod
    def _one_node_entries(dofs, where, start, deg):
        """(element, a, b, slot) of the upper entries of elements whose two ends are one
        node (the 16 entries all in its block; those with p <= q kept)."""
        la, lb = np.divmod(np.arange(16), 4)
        m = len(dofs)
        p, q = where[dofs[:, la]], where[dofs[:, lb]]
        keep = p <= q
        e = np.broadcast_to(np.arange(m)[:, None], (m, 16))[keep]
        pk, qk = p[keep], q[keep]
        a, b = np.broadcast_to(la, (m, 16))[keep], np.broadcast_to(lb, (m, 16))[keep]
        return e, a, b, start[qk] + 2 * deg[qk // 2] + (pk % 2)

    #: pairs closer than d (1 + NEAR_GAP) count as near contact: their slots are kept in
    #: the factoriser's structure, so that a contact closing there needs no new symbolic
    #: analysis
    NEAR_GAP = 0.1

    def near_slots(self, model, pairs, x, dropped=None):
        """The slots to keep in the factoriser's structure beside the nonzeros (a bool
        mask): the pairs' (set 0) within d (1 + NEAR_GAP) at ``x``, every slot of the
        other sets (coating rods go slack and taut again, a few hundred slots), and
        ``dropped``, the nonzeros zeroed on prescribed dofs (a filament that leaves a
        plate brings them back). Measured on the 12K random tow: 39 symbolic analyses
        with the near pairs alone, 16 of them for new pair lists."""
        mask = np.zeros(self.nnz, bool)
        if not self.sizes:
            return mask
        n0 = len(self.first_elem)
        mask[self.slot[n0:]] = True
        mask[self._repeat_slots] = True
        if dropped is not None:
            mask[dropped] = True
        if not pairs.size:
            return mask
        r = pairs.sj * x[pairs.j] - x[pairs.i]
        near = np.einsum("ij,ij->i", r, r) < (model.d * (1 + self.NEAR_GAP)) ** 2
        mask[self.slot[:n0][near[self.first_elem]]] = True
        return mask

    def tangent(self, k3s, free, scale):
        """The constrained tangent's upper triangle from each set's (kxx, kxy, kyy)."""
        if k3s:
            data = self.scatter @ np.concatenate([c for k in self.merged(k3s) for c in k])
        else:
            data = np.zeros(self.nnz)
        if self._free is None or not np.array_equal(self._free, free):
            self._free = free.copy()
            fp = free[self.perm]
            self._drop = np.flatnonzero(~(fp[self.row] & fp[self.col]))
            self._fixed_diag = self.diag_slot[~fp]
        T = UpperTangent(self, data)
        T.dropped = self._drop[data[self._drop] != 0]
        data[self._drop] = 0.0
        data[self._fixed_diag] = scale
        return T
