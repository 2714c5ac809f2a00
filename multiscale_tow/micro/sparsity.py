"""Sparsity patterns of the tangent and its upper triangle, built once per contact list.

:class:`Pattern` gives the whole constrained tangent (CSC, reverse Cuthill-McKee
order) from element Hessian blocks, for SuperLU and the friction paths;
:class:`UpperPattern` gives its upper triangle (:class:`UpperTangent`) straight from
each element's three stiffness components, with the bookkeeping of the factoriser's
kept structure (the slots of near-contact pairs, :meth:`UpperPattern.near_slots`).
Entry (i, j) of either couples dofs ``perm[i]`` and ``perm[j]``.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from .kernels import matvec

__all__ = ["Pattern", "UpperPattern", "UpperTangent"]


class Pattern:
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


class UpperPattern:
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
        und, wn, start, deg, pair_rank = self._structure(n, sets)
        signs, srcs, offset, svs, grad_dofs = self._entries(sets, n, und, wn, start, deg,
                                                            pair_rank)
        # the tangent's values are a fixed linear map of the components: as a CSR
        # matrix (slots × components, duplicates summed), one sparse product per
        # tangent instead of a gather and a weighted bincount (measured at 12K
        # filaments: 2.5 ms a tangent before)
        self.scatter = sp.csr_matrix(
            (np.concatenate(signs), (self.slot, np.concatenate(srcs))),
            shape=(self.nnz, offset))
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
        self.sizes = [len(el.i) for el in sets]
        self._free = None

    def _structure(self, n, sets):
        """The node ordering (``perm``, ``where``) and the CSC structure (``indptr``,
        ``row``, ``col``, ``diag_slot``, ``nnz``); returns what the element lookup needs:
        (unique node pairs, node positions, column starts, upper degrees, pair ranks)."""
        nd = self.n_dof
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
        self.nnz = nnz = int(self.indptr[-1])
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
        return und, wn, start, deg, pair_rank

    def _entries(self, sets, n, und, wn, start, deg, pair_rank):
        """Every element's upper entries and their slots (``slot``, ``first_elem``,
        ``repeats``): (signs, component columns, number of components, end signs and
        end dofs of each set that is not a repeat)."""
        where = self.where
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
        return signs, srcs, offset, svs, grad_dofs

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

    #: pairs closer than the interaction range plus NEAR_GAP d count as near contact:
    #: their slots are kept in the factoriser's structure, so that a contact closing
    #: there needs no new symbolic analysis (the range is d for a line contact, d plus
    #: the waviness height for the wavy law: measured on the default design's die tows,
    #: 64 analyses against 240 in seed 0's 780 iterations with 0.1 d beyond d)
    NEAR_GAP = 0.2

    def near_slots(self, model, pairs, x, dropped=None):
        """The slots to keep in the factoriser's structure beside the nonzeros (a bool
        mask): the pairs' (set 0) within ``model.interaction_range + NEAR_GAP d`` at
        ``x``, every slot of the other sets (coating rods go slack and taut again, a few
        hundred slots), and ``dropped``, the nonzeros zeroed on prescribed dofs (a
        filament that leaves a plate brings them back). Measured on the 12K random tow: 39 symbolic analyses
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
        r = model.separation(pairs, x)
        near = (np.einsum("ij,ij->i", r, r)
                < (model.interaction_range + self.NEAR_GAP * model.d) ** 2)
        mask[self.slot[:n0][near[self.first_elem]]] = True
        return mask

    def tangent(self, k3s, free, scale):
        """The constrained tangent's upper triangle from each set's (kxx, kxy, kyy)."""
        if k3s:
            data = matvec(self.scatter, np.concatenate([c for k in self.merged(k3s) for c in k]))
        else:
            data = np.zeros(self.nnz)
        return self.constrained(data, free, scale)

    def constrained(self, data, free, scale):
        """The :class:`UpperTangent` of the unconstrained upper triangle ``data`` (its
        slots' values, changed in place): the rows and columns of the prescribed dofs
        zeroed, ``scale`` on their diagonal."""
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
