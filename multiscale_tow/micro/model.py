"""The micro model of a scene: its interactions, energy, residual and tangent.

Symmetry is handled through images. A quarter model holds the filaments with
x >= 0, y >= 0; each interaction is a pair (I, g·J) between a modelled filament I and
the image of filament J under a reflection g = (±1, ±1). On the mirror-symmetric
path the quarter's energy is exactly a quarter of the full tow's:

    E_quarter = Σ_I 1/(2 m_I) Σ_{Q ≠ I} φ(|x_Q − x_I|)

over every full-tow filament Q, where m_I = 1, 2 or 4 is the number of mirror images
that coincide with I (2 for a filament on one plane, 4 at the origin). Pairs between
two modelled filaments are merged (weight 1/(2m_I) + 1/(2m_J), 1 for two interior
filaments); pairs with an image keep weight 1/(2m_I). Hence the quarter's plate
reaction is half the full tow's, and a filament meets a plane exactly as it meets its
mirror image. The full model is the special case with no images and all m_I = 1.

Kernels (``forces``) know nothing about symmetry; this module knows nothing about
Newton's method.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .. import packing
from ..scene import Scene
from .forces import JohnsonContact, WavyContact, coating_rod, linear_contact

__all__ = ["Model", "Pairs", "StateTerms", "build_model"]


@dataclass(frozen=True)
class Pairs:
    """A set of interactions (I, g·J): ``r = s_j * x[j] − x[i]`` (plus, in a periodic
    cell, the image offset ``shift`` times the cell's current side lengths)."""
    i: np.ndarray          # modelled filament
    j: np.ndarray          # source filament of the second end
    sj: np.ndarray         # (n, 2) reflection signs of the second end
    w: np.ndarray          # weight
    bonded: np.ndarray     # touching in the reference state (separation spring)
    s_ref: np.ndarray      # reference length [m] (coating rods)
    shift: np.ndarray | None = None   # (n, 2) periodic image of the second end [cells]

    @property
    def size(self):
        return len(self.i)

    def take(self, mask):
        return Pairs(*(getattr(self, f)[mask] for f in _PAIR_FIELDS),
                     shift=None if self.shift is None else self.shift[mask])

    def keys(self, n):
        code = ((self.sj[:, 0] < 0).astype(np.int64) + 2 * (self.sj[:, 1] < 0))
        if self.shift is not None:      # the image: 9 offsets (−1, 0, 1)²
            code = code * 9 + (self.shift[:, 0] + 1 + 3 * (self.shift[:, 1] + 1)).astype(
                np.int64)
        return (code * n + self.j) * n + self.i

    @staticmethod
    def concat(parts):
        shifted = any(p.shift is not None for p in parts)
        shift = (np.concatenate([np.zeros((p.size, 2)) if p.shift is None else p.shift
                                 for p in parts]) if shifted else None)
        return Pairs(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                       _PAIR_FIELDS), shift=shift)


_PAIR_FIELDS = ("i", "j", "sj", "w", "bonded", "s_ref")


def _empty_pairs():
    z = np.zeros(0, dtype=np.int64)
    return Pairs(z, z, np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool), np.zeros(0))


@dataclass
class Model:
    """Everything a solve needs that does not change with the load."""
    scene: Scene
    X: np.ndarray              # (N, 2) reference centres [m]
    on_x: np.ndarray           # on the plane x = 0 (quarter)
    on_y: np.ndarray           # on the plane y = 0 (quarter)
    mult: np.ndarray           # m_I
    quarter: bool
    rods: Pairs                # coating belt
    bonded: Pairs              # reference-touching pairs
    d: float
    k: float
    k_sep: float
    rod_stiffness: float       # E_r h L [N/m]
    johnson: JohnsonContact | None
    full_count: int            # filaments of the full tow
    k_t: float = 0.0           # stick stiffness of bonded pairs [N/m per m]
    bond_gap: float = 0.0      # pairs closer than d (1 + bond_gap) are bonded
    sizing_bond: bool = True   # bonded pairs carry the elastic stick spring k_t
    wavy: WavyContact | None = None   # law "wavy": bending of wavy fibres, then contact
    cell0: np.ndarray | None = None   # a periodic cell's side lengths [m] (reference)
    cell: np.ndarray | None = None    # ... and as deformed now [m] (set by the problem)

    @property
    def n(self):
        return len(self.X)

    def separation(self, pairs, x):
        """``r`` of each interaction at ``x`` [m] (images and periodic offsets)."""
        r = pairs.sj * x[pairs.j] - x[pairs.i]
        if pairs.shift is not None:
            r = r + pairs.shift * self.cell
        return r

    def reference_separation(self, pairs):
        """``r`` of each interaction in the reference state [m]."""
        r = pairs.sj * self.X[pairs.j] - self.X[pairs.i]
        if pairs.shift is not None:
            r = r + pairs.shift * self.cell0
        return r

    # -- contact search -----------------------------------------------------------
    def candidates(self, x, cutoff):
        """Pairs closer than ``cutoff`` [m], images included, bonded pairs excluded."""
        n = self.n
        if self.cell is not None:
            found = periodic_pairs(x, self.cell, cutoff, bonded=False)
            if self.bonded.size:
                found = found.take(~np.isin(found.keys(n), self.bonded.keys(n)))
            return found
        if self.quarter:
            ext, owner, sign = _images_near_planes(x, self.on_x, self.on_y, cutoff)
        else:
            ext, owner, sign = x, np.arange(n), np.ones((n, 2))
        pairs = cKDTree(ext).query_pairs(cutoff, output_type="ndarray")
        if len(pairs) == 0:
            return _empty_pairs()
        p, q = pairs[:, 0], pairs[:, 1]
        real_p, real_q = p < n, q < n
        # both ends modelled: one merged pair
        rr = real_p & real_q
        parts = []
        i, j = p[rr], q[rr]
        w = 0.5 / self.mult[i] + 0.5 / self.mult[j]
        parts.append(Pairs(i, j, np.ones((len(i), 2)), w, np.zeros(len(i), bool),
                           np.zeros(len(i))))
        # one end an image: a directed pair from the modelled end
        for a, b, keep in ((p, q, real_p & ~real_q), (q, p, real_q & ~real_p)):
            i, img = a[keep], b[keep]
            parts.append(Pairs(i, owner[img], sign[img], 0.5 / self.mult[i],
                               np.zeros(len(i), bool), np.zeros(len(i))))
        found = Pairs.concat(parts)
        if self.bonded.size:
            found = found.take(~np.isin(found.keys(n), self.bonded.keys(n)))
        return found

    # -- evaluation -----------------------------------------------------------------
    def pair_terms(self, pairs, x, energy=True):
        """(r, s, φ, φ', φ'') of the pairs at ``x`` (φ None without ``energy``).

        The last result is kept (for the same list and equal positions): the outputs
        of an increment ask for the same state's terms several times."""
        hit = getattr(self, "_pair_cache", None)
        if (hit is not None and hit[0] is pairs and (hit[1] or not energy)
                and np.array_equal(hit[2], x)):
            return hit[3]
        out = self._pair_terms(pairs, x, energy)
        self._pair_cache = (pairs, energy, x.copy(), out)
        return out

    def _pair_terms(self, pairs, x, energy):
        r = self.separation(pairs, x)
        s = np.sqrt(np.einsum("ij,ij->i", r, r))
        if self.wavy is not None:
            phi, dphi, ddphi = self._wavy_terms(pairs, s, energy)
        elif self.johnson is not None:
            phi, dphi, ddphi = self.johnson(s, pairs.bonded)
        else:
            phi, dphi, ddphi = linear_contact(s, self.d, self.k, self.k_sep, pairs.bonded,
                                              energy=energy)
        if self.bond_gap > 0 and self.wavy is None:
            # a bonded pair with a reference gap s0 > d: its separation spring rests at
            # s0, i.e. a constant k_sep (d − s0) is added (zero for touching pairs)
            c = np.where(pairs.bonded, self.k_sep * (self.d - np.maximum(pairs.s_ref, self.d)),
                         0.0)
            dphi = dphi + c
            if energy:
                phi = phi + c * (s - np.maximum(pairs.s_ref, self.d))
        return r, s, phi, dphi, ddphi

    def _wavy_terms(self, pairs, s, energy):
        """Wavy law for the pairs, each at rest at its reference gap (at most the height)."""
        return self.wavy(s, *self.wavy_rest(pairs), energy=energy)

    def wavy_rest(self, pairs):
        """``(g0, k_sep)``: each pair's rest gap (its reference gap, at most the
        waviness height) and fuzz stiffness, kept for the last list asked for."""
        cache = getattr(self, "_rest_cache", None)
        if cache is None or cache[0] is not pairs.i:
            r0 = self.reference_separation(pairs)
            g0 = self.wavy.rest_gap(np.sqrt(np.einsum("ij,ij->i", r0, r0)))
            # fuzz spring of a reference pair: a fraction (separation_stiffness_ratio)
            # of its own bending stiffness at rest, as the paper's k_sep = 0.1 k of the
            # contact (kept with the rest gaps: both are the list's, not the state's)
            k_sep = np.where(pairs.bonded, self.k_sep * self.wavy.bending(g0), 0.0)
            g0.setflags(write=False)       # (read-only: the kernel knows them by identity)
            k_sep.setflags(write=False)
            self._rest_cache = cache = (pairs.i, g0, k_sep)
        return cache[1], cache[2]

    def in_contact(self, s, dphi, beyond_round_off=False):
        """Which pairs touch: for the wavy law the pairs it pushes (the fibres bear at
        their crossings, from d plus the waviness height down), for a line contact the
        pairs closer than d (φ' < 0 beyond d is a bonded pair's separation spring resting
        at a reference gap: no contact). ``beyond_round_off`` leaves out pairs that touch
        to round-off only (a lattice at rest; a wavy pair at rest carries ~1e-19 N/m)."""
        if self.wavy is not None:
            floor = 1e-9 * self.wavy.k_rest * self.wavy.height if beyond_round_off else 0.0
            return dphi < -floor
        return s < self.d * (1 - 1e-9) if beyond_round_off else s < self.d

    @property
    def sticks(self):
        """Whether the bonded pairs carry the stick spring k_t (a third interaction set,
        after the pairs and the coating rods)."""
        return bool(self.k_t > 0 and self.sizing_bond and self.bonded.size)

    @property
    def interaction_range(self):
        """Centre distance beyond which a non-bonded pair feels nothing [m]."""
        return self.d + (self.wavy.height if self.wavy is not None else 0.0)

    def rod_terms(self, rods, x, energy=True):
        r = rods.sj * x[rods.j] - x[rods.i]
        s = np.sqrt(np.einsum("ij,ij->i", r, r))
        phi, dphi, ddphi, eps = coating_rod(s, rods.s_ref, self.rod_stiffness,
                                            self.scene.coating.compression_ratio)
        return r, s, phi, dphi, ddphi, eps

    def stick_reference(self, pairs):
        """``(n₀⊥, r₀)`` of the stick springs of ``pairs``: the reference separation's
        unit normal and the reference separation (kept for the last list asked for)."""
        cache = getattr(self, "_stick_cache", None)
        if cache is None or cache[0] is not pairs.i:
            r0 = self.reference_separation(pairs)
            n = np.stack([-r0[:, 1], r0[:, 0]], axis=1) / np.linalg.norm(r0, axis=1)[:, None]
            self._stick_cache = cache = (pairs.i, r0, n)
        return cache[2], cache[1]

    def stick_terms(self, pairs, x, r=None):
        """Elastic stick spring of bonded pairs: ½ k_t ((r − r₀)·n₀⊥)², r₀ the reference."""
        n, r0 = self.stick_reference(pairs)
        if r is None:
            r = self.separation(pairs, x)
        slip = np.einsum("ij,ij->i", r - r0, n)
        return n, slip

    def element_terms(self, x, pairs, rods, tangent=True, energy=True, friction=None,
                      projected=False):
        """Per-element dofs, dE/d(dofs) and d²E/d(dofs)² of every interaction.

        Returns (energy or None, blocks) with one block per kind of interaction:
        ``(dofs (E, 4), grad (E, 4), hess (E, 4, 4) or None)``; the element dofs are
        (x_i, y_i, x_j, y_j) and ``r = s_j x_j − x_i``. ``projected``: the frictionless
        elements' stiffness projected as in :meth:`sym_terms` (friction's frozen
        tangent is positive semidefinite as it is).
        """
        total, sets = self.sym_terms(x, pairs, rods, tangent=tangent, energy=energy,
                                     projected=projected)
        sets = [(e, f, _kmat(k3) if k3 is not None else None) for e, f, k3 in sets]
        if friction is not None:
            fb = friction.block(pairs, x, tangent)
            if fb is not None:
                sub, force, kmat, stored, _ = fb
                if energy:
                    total += stored
                sets.append((sub, force, kmat))
        blocks = []
        for elems, f, kmat in sets:
            dofs, sv, svsv = self._layout(elems)
            grad = np.tile(f, (1, 2)) * sv
            hess = svsv * np.tile(kmat, (1, 2, 2)) if tangent else None
            blocks.append((dofs, grad, hess))
        return total, blocks

    def sym_terms(self, x, pairs, rods, tangent=True, energy=True, bonded_first=False,
                  projected=False):
        """The frictionless interactions, per kind: ``(elements, f (E, 2), k3)``.

        ``f = w φ' t`` is dE/dr (r = s_j x_j − x_i) and ``k3 = (kxx, kxy, kyy)`` (three
        arrays, or None without ``tangent``) the symmetric d²E/dr², from which the
        element's 4 × 4 Hessian is ``s_a s_b k[a % 2, b % 2]`` with the end signs
        ``s = (−1, −1, s_jx, s_jy)``. Returns (energy or None, list of sets): pairs,
        coating rods, the stick springs of bonded pairs, in that order.
        ``bonded_first``: ``pairs`` starts with ``self.bonded`` (the solver's lists),
        whose separation vectors the stick springs then reuse. ``projected``: each
        element's stiffness projected on the positive semidefinite cone (its two
        eigenvalues, w φ'' along the pair and w φ'/s across it, clipped at 0: the
        across term of a compressed pair is what makes the tangent indefinite), a
        descent direction for energy minimisation that is the exact Hessian wherever
        no element is compressed or softening.
        """
        # the last state's terms are kept: Newton's last evaluation and the outputs of
        # the increment ask for the same state (same lists, equal positions); a result
        # with the tangent or the energy serves a call that asks for less
        # The same state's projected tangent (energy descent, where the exact one is
        # indefinite) is made from the kept eigen-parts, without a new evaluation.
        hit = getattr(self, "_sym_cache", None)
        if (hit is not None and hit[0] is pairs and hit[1] is rods
                and (hit[3] or not tangent) and np.array_equal(hit[5], x)):
            total, sets, parts = hit[6]
            if energy and not hit[4]:       # the same state's energy, summed as below
                total = self._sym_energy(x, pairs, rods)
                self._sym_cache = hit[:4] + (True, hit[5], (total, sets, parts))
            if not tangent and hit[3]:
                sets = [(e, f, None) for e, f, _ in sets]
            elif tangent and hit[2] != projected:
                sets = [(e, f, _pair_k3(*parts[k], projected) if k < len(parts) else k3)
                        for k, (e, f, k3) in enumerate(sets)]
            return (total if energy else None), sets
        total, sets, parts = self._sym_terms(x, pairs, rods, tangent, energy, bonded_first,
                                             projected)
        self._sym_cache = (pairs, rods, projected, tangent, energy, x.copy(),
                           (total, sets, parts))
        return total, sets

    def _sym_energy(self, x, pairs, rods):
        """The energy of :meth:`sym_terms` alone (the same terms in the same order)."""
        total = 0.0
        for elems, terms in ((pairs, self.pair_terms), (rods, self.rod_terms)):
            if elems.size:
                total += _sum(elems.w * terms(elems, x, energy=True)[2])
        if self.sticks:
            bp = self.bonded
            total += _sum(bp.w * (0.5 * self.k_t * self.stick_terms(bp, x)[1] ** 2))
        return total

    def _sym_terms(self, x, pairs, rods, tangent, energy, bonded_first, projected):
        total = 0.0 if energy else None
        sets = []
        parts = []          # (a, b, t) of the pair and rod sets: the projection's input
        r_bonded = None
        for elems, terms in ((pairs, self.pair_terms), (rods, self.rod_terms)):
            if not elems.size:
                continue
            r, s, phi, dphi, ddphi = terms(elems, x, energy=energy)[:5]
            if bonded_first and elems is pairs:
                r_bonded = r[:self.bonded.size]
            w = elems.w
            if energy:
                total += _sum(w * phi)
            safe = np.maximum(s, 1e-12 * self.d)
            tx, ty = r[:, 0] / safe, r[:, 1] / safe
            k3 = None
            if tangent:
                # d²E/dr² = w [φ'' t⊗t + φ'/s (I − t⊗t)]
                part = (w * ddphi, w * dphi / safe, tx, ty)
                k3 = _pair_k3(*part, projected)
                parts.append(part)
            wd = w * dphi
            sets.append((elems, np.stack([wd * tx, wd * ty], axis=1), k3))
        if self.sticks:
            bp = self.bonded
            n, slip = self.stick_terms(bp, x, r_bonded)
            if energy:
                total += _sum(bp.w * (0.5 * self.k_t * slip ** 2))
            k3 = None
            if tangent:
                wk = bp.w * self.k_t
                wx = wk * n[:, 0]
                k3 = (wx * n[:, 0], wx * n[:, 1], wk * n[:, 1] * n[:, 1])
            sets.append((bp, (bp.w * self.k_t * slip)[:, None] * n, k3))
        return total, sets, parts

    def _layout(self, elems):
        """Element dofs and end signs of an interaction list (cached per list)."""
        cache = self.__dict__.setdefault("_layout_cache", {})
        key = id(elems.i)
        hit = cache.get(key)
        if hit is None or hit[0] is not elems.i:   # hit[0] keeps the array alive
            dofs = np.stack([2 * elems.i, 2 * elems.i + 1, 2 * elems.j, 2 * elems.j + 1], 1)
            sv = np.concatenate([-np.ones_like(elems.sj), elems.sj], axis=1)
            hit = (elems.i, dofs, sv, sv[:, :, None] * sv[:, None, :])
            if len(cache) > 16:
                cache.clear()
            cache[key] = hit
        return hit[1:]

    def gradient(self, blocks):
        """Assemble the gradient (2N,) [N/m] from element blocks."""
        if not blocks:
            return np.zeros(2 * self.n)
        dofs = np.concatenate([b[0].ravel() for b in blocks])
        vals = np.concatenate([b[1].ravel() for b in blocks])
        return np.bincount(dofs, weights=vals, minlength=2 * self.n)

    def energy(self, x, pairs, rods, friction=None):
        return self.element_terms(x, pairs, rods, tangent=False, friction=friction)[0]

    def gradient_and_tangent(self, x, pairs, rods, tangent=True):
        """Energy, gradient (N, 2) [N/m] and the tangent as COO triplets (2N dofs)."""
        energy, blocks = self.element_terms(x, pairs, rods, tangent=tangent)
        g = self.gradient(blocks).reshape(-1, 2)
        if tangent and blocks:
            rows = np.concatenate([np.repeat(b[0], 4, axis=1).ravel() for b in blocks])
            cols = np.concatenate([np.tile(b[0], (1, 4)).ravel() for b in blocks])
            vals = np.concatenate([b[2].ravel() for b in blocks])
            trip = (rows, cols, vals)
        else:
            trip = (np.zeros(0, int), np.zeros(0, int), np.zeros(0))
        return energy, g, trip

    # -- homogenised output ------------------------------------------------------
    def virial(self, x, pairs, rods, window=None, friction=None):
        """Σ (dE/dr) ⊗ r over all interactions [N]: (xx, yy, xy sym.); tension positive.

        ``window`` (one weight per modelled filament) restricts the sum to a region:
        each end of an interaction carries half of it, weighted by its filament's
        window value (a per-particle Love-Weber sum). ``friction`` (a
        :class:`.friction.FrictionState`) adds its contacts' tangential forces.
        """
        out = self._virial(x, pairs, rods, window)
        fb = friction.block(pairs, x, tangent=False) if friction is not None else None
        if fb is not None:
            sub, force = fb[0], fb[1]
            r = self.separation(sub, x)
            # force is w f τ; the window takes the weights' place
            w = np.where(sub.w > 0, sub.w, 1.0)
            out += _dyad((self._weights(sub, window) / w)[:, None] * force, r)
        return out

    def _virial(self, x, pairs, rods, window):
        out = np.zeros(3)
        # the per-pair terms of the last state asked for are kept: the outputs of an
        # increment take the tow's and the core's virial of the same state
        cache = getattr(self, "_virial_cache", None)
        if (cache is None or cache[0] is not pairs or cache[1] is not rods
                or not np.array_equal(cache[2], x)):
            terms = []
            for elems, fn in ((pairs, self.pair_terms), (rods, self.rod_terms)):
                if elems.size:
                    r, s, _, dphi, _ = fn(elems, x, energy=False)[:5]
                    terms.append((elems, r, dphi, np.maximum(s, 1e-12 * self.d)))
            stick = None
            if self.sticks:
                bp = self.bonded
                n, slip = self.stick_terms(bp, x)
                stick = (n, slip, self.separation(bp, x))
            cache = self._virial_cache = (pairs, rods, x.copy(), terms, stick)
        for elems, r, dphi, safe in cache[3]:
            out += _dyad((self._weights(elems, window) * dphi / safe)[:, None] * r, r)
        if cache[4] is not None:
            bp = self.bonded
            n, slip, r = cache[4]
            out += _dyad((self._weights(bp, window) * self.k_t * slip)[:, None] * n, r)
        return out

    def _weights(self, elems, window):
        if window is None:
            return elems.w
        own = 0.5 / self.mult[elems.i]          # the modelled end's half
        return own * window[elems.i] + (elems.w - own) * window[elems.j]

    def core_window(self, x_half_width):
        """Tent weights 1 − |x − x_c|/h (h = ``x_half_width``) about the tow's centre line."""
        xc = 0.0 if self.quarter else 0.5 * (self.X[:, 0].max() + self.X[:, 0].min())
        return np.maximum(0.0, 1.0 - np.abs(self.X[:, 0] - xc) / x_half_width)

    def state_terms(self, x, pairs, rods, friction, core_half_width) -> "StateTerms":
        """Everything the outputs of a converged state ask of the model, in one call:
        see :class:`StateTerms` (``core_half_width`` [m]: the core strip's)."""
        energy, blocks = self.element_terms(x, pairs, rods, tangent=False,
                                            friction=friction)
        g = self.gradient(blocks).reshape(-1, 2)
        s, dphi = self.pair_terms(pairs, x, energy=False)[1:4:2]
        touching = self.in_contact(s, dphi, beyond_round_off=True)
        vir = self.virial(x, pairs, rods, friction=friction)
        win = self.core_window(core_half_width)
        core = self.virial(x, pairs, rods, window=win, friction=friction)
        eps = self.rod_terms(rods, x)[5] if rods.size else None
        return StateTerms(energy, g, touching, vir, win, core, eps)


@dataclass(frozen=True)
class StateTerms:
    """The model's terms at one state (:meth:`Model.state_terms`)."""
    energy: float               #: stored energy of the modelled share [J/m]
    gradient: np.ndarray        #: (N, 2) dE/dx, friction's forces included [N/m]
    touching: np.ndarray        #: pairs in contact beyond round-off (bool per pair)
    virial: np.ndarray          #: Σ (dE/dr) ⊗ r of the interactions (xx, yy, xy) [N]
    window: np.ndarray          #: the core strip's tent weights, one per filament
    core_virial: np.ndarray     #: the virial weighted by ``window`` [N]
    rod_strain: np.ndarray | None   #: coating rod strains (None without rods)


def _dyad(f, r):
    # not np.dot (BLAS): on the busy 2-core machine one dot product of 24,000 entries
    # took 20 ms (measured; OpenBLAS's threads waiting for a core), this 0.1 ms
    return np.array([_sum(f[:, 0] * r[:, 0]), _sum(f[:, 1] * r[:, 1]),
                     0.5 * (_sum(f[:, 0] * r[:, 1]) + _sum(f[:, 1] * r[:, 0]))])


def _sum(v):
    """Sum of a 1D array without BLAS (pairwise summation; see ``_dyad``)."""
    return float(np.add.reduce(v))


def _pair_k3(a, b, tx, ty, projected):
    """(kxx, kxy, kyy) of a t⊗t + b (I − t⊗t) (a = w φ'' along the pair, b = w φ'/s
    across it), with a and b clipped at 0 when ``projected``."""
    if projected:
        a, b = np.maximum(a, 0.0), np.maximum(b, 0.0)
    c = a - b
    cx = c * tx
    return (cx * tx + b, cx * ty, c * ty * ty + b)


def _kmat(k3):
    """(E, 2, 2) matrices from their three components (kxx, kxy, kyy)."""
    kxx, kxy, kyy = k3
    return np.stack([np.stack([kxx, kxy], axis=1), np.stack([kxy, kyy], axis=1)], axis=1)


def _images_near_planes(x, on_x, on_y, cutoff):
    n = len(x)
    idx = np.arange(n)
    nx = (x[:, 0] < cutoff) & ~on_x
    ny = (x[:, 1] < cutoff) & ~on_y
    nxy = nx & ny & ~on_x & ~on_y
    owners, signs = [idx], [np.ones((n, 2))]
    for sx, sy, keep in ((-1.0, 1.0, nx), (1.0, -1.0, ny), (-1.0, -1.0, nxy)):
        owners.append(idx[keep])
        signs.append(np.tile([sx, sy], (int(keep.sum()), 1)))
    owner = np.concatenate(owners)
    sign = np.concatenate(signs)
    return x[owner] * sign, owner, sign


def _from_full_edges(edges, owner, sign, mult, s_ref, bonded):
    """Turn pairs of full-tow filaments into the directed quarter pairs of the module doc."""
    parts = []
    for a, b in ((0, 1), (1, 0)):
        p, q = edges[:, a], edges[:, b]
        ident = np.all(sign[p] > 0, axis=1)          # p is a modelled filament itself
        i = owner[p[ident]]
        parts.append(Pairs(i, owner[q[ident]], sign[q[ident]], 0.5 / mult[i],
                           np.full(ident.sum(), bonded), s_ref[ident]))
    return Pairs.concat(parts)


def periodic_pairs(x, cell, cutoff, bonded):
    """The pairs of a periodic cell (side lengths ``cell`` [m]) closer than ``cutoff``
    [m], each once (weight 1), with the offset of the second end's nearest image
    (``shift``, in cells): ``x`` may lie outside the cell (a filament is not wrapped
    back as it moves), the pair's separation is the minimum image's."""
    cell = np.asarray(cell, float)
    wrapped = np.mod(x, cell)
    wrapped[wrapped >= cell] = 0.0          # (mod's round-off can give the side itself)
    pairs = cKDTree(wrapped, boxsize=cell).query_pairs(cutoff, output_type="ndarray")
    if len(pairs) == 0:
        return _empty_pairs()
    i, j = pairs[:, 0], pairs[:, 1]
    shift = -np.round((x[j] - x[i]) / cell)
    m = len(i)
    s0 = np.linalg.norm(x[j] - x[i] + shift * cell, axis=1) if bonded else np.zeros(m)
    return Pairs(i, j, np.ones((m, 2)), np.ones(m), np.full(m, bonded), s0, shift)


def build_model(scene: Scene, X: np.ndarray | None = None) -> Model:
    """The model of a scene; ``X`` overrides the packing's centres (tests)."""
    d = scene.contact_diameter      # the fibre, or its wavy section's envelope
    if X is None:
        X = packing.filaments(scene)
    X = np.asarray(X, dtype=float)
    if scene.loading.lateral == "periodic":
        return _cell_model(scene, X, d)
    quarter = scene.tow.symmetry == "quarter"
    if quarter:
        on_x = np.abs(X[:, 0]) < packing.PLANE_TOL * d
        on_y = np.abs(X[:, 1]) < packing.PLANE_TOL * d
        X = X.copy()
        X[on_x, 0] = 0.0
        X[on_y, 1] = 0.0
        full, owner, sign = packing.mirror(X, d)
    else:
        on_x = np.zeros(len(X), bool)
        on_y = np.zeros(len(X), bool)
        full, owner, sign = X, np.arange(len(X)), np.ones((len(X), 2))
    mult = (1 + on_x) * (1 + on_y)

    # reference-touching pairs (separation springs), found on the full tow
    # bonded: touching to round-off, or closer than d (1 + tow.bond_gap)
    # the wavy law needs no bond gap: neighbours within the waviness height interact.
    # They are the pairs that carry the stick spring (the waviness entangles them).
    bond_gap = _contact_laws(scene, d)["bond_gap"]
    touch = cKDTree(full).query_pairs(d * (1 + max(bond_gap, 1e-9)), output_type="ndarray")
    if len(touch):
        s0 = np.linalg.norm(full[touch[:, 1]] - full[touch[:, 0]], axis=1)
        bonded = _from_full_edges(touch, owner, sign, mult, s0, True)
        if not quarter:
            bonded = _merge_full(bonded)
    else:
        bonded = _empty_pairs()

    # coating belt along the outline of the full tow
    h = scene.coating.thickness
    if h > 0 and len(full) > 1:
        # lattices: the outline at 1 d follows the staircase exactly; irregular packings
        # have gaps, and at 2 d the belt spans them instead of dipping into the tow
        lattice = scene.tow.packing in ("square", "hexagonal") and not scene.tow.filaments
        loop = packing.boundary_loop(full, d, alpha=None if lattice else 2.0 * d)
        edges = np.stack([loop, np.roll(loop, -1)], axis=1)
        edges = edges[edges[:, 0] != edges[:, 1]]
        if not quarter:
            edges = _symmetrise_edges(full, edges, d)
        s0 = np.linalg.norm(full[edges[:, 1]] - full[edges[:, 0]], axis=1)
        rods = _from_full_edges(edges, owner, sign, mult, s0, False)
    else:
        rods = _empty_pairs()
    return Model(scene=scene, X=X, on_x=on_x, on_y=on_y, mult=mult, quarter=quarter,
                 rods=rods, bonded=bonded, full_count=len(full),
                 rod_stiffness=scene.coating.modulus * h, **_contact_laws(scene, d))


def _contact_laws(scene, d):
    """The model's contact-law fields of a scene (contact diameter ``d`` [m])."""
    e, nu = scene.contact_modulus
    k = scene.contact_stiffness
    k_sep = scene.contact.separation_stiffness_ratio * k
    wavy_law = scene.contact.law == "wavy"
    johnson = JohnsonContact(d, e, nu, k_sep) if scene.contact.law == "johnson" else None
    wavy = (WavyContact(d, scene.fiber.modulus, scene.contact.waviness_height,
                        scene.contact.waviness_span, k,
                        bending_diameter=scene.tow.fiber_diameter) if wavy_law else None)
    return dict(d=d, k=k, johnson=johnson,
                k_t=scene.contact.tangential_stiffness_ratio * (
                    k if wavy is None else wavy.k_rest),
                bond_gap=scene.contact.waviness_height / d if wavy_law else scene.tow.bond_gap,
                sizing_bond=scene.contact.sizing_bond, wavy=wavy,
                # wavy: k_sep holds the ratio; a pair's spring is that times K(g₀)
                k_sep=k_sep if wavy is None else scene.contact.separation_stiffness_ratio)


def _cell_model(scene, X, d):
    """The model of a periodic cell: the packing of the box 2a × 2b, every filament
    modelled once, no symmetry planes and no belt; the pairs of the reference
    touching (within the bond gap) are bonded, across the box's sides too."""
    a, b = scene.tow.semi_axes
    cell0 = np.array([2 * a, 2 * b])
    laws = _contact_laws(scene, d)
    n = len(X)
    bonded = periodic_pairs(X, cell0, d * (1 + max(laws["bond_gap"], 1e-9)), bonded=True)
    none = np.zeros(n, bool)
    return Model(scene=scene, X=X, on_x=none, on_y=none.copy(), mult=np.ones(n, np.int64),
                 quarter=False, rods=_empty_pairs(), bonded=bonded, full_count=n,
                 rod_stiffness=0.0, cell0=cell0, cell=cell0.copy(), **laws)


def _symmetrise_edges(x, edges, d):
    """Make the belt of a mirror-symmetric tow mirror-symmetric too.

    The alpha shape of a lattice is not unique (a square's diagonal can go either
    way), so the outline found for the whole tow need not be symmetric even when
    the filaments are. The quarter model sees only the belt of its own quadrant; for
    the full model to be the same tow, the first quadrant's belt (edges with an end
    there) is reflected into the other three. Asymmetric tows are left as they are.
    """
    tree = cKDTree(x)
    tol = 1e-6 * d
    images = []
    for sign in ((-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)):
        dist, idx = tree.query(x * sign)
        if dist.max() > tol:
            return edges
        images.append(idx)
    first = np.all(x >= -tol, axis=1)
    keep = edges[first[edges[:, 0]] | first[edges[:, 1]]]
    allm = [keep] + [img[keep] for img in images]
    und = np.sort(np.concatenate(allm), axis=1)
    return np.unique(und, axis=0)


def _merge_full(pairs):
    """In the full model every pair appears from both ends: keep one with weight 1."""
    keep = pairs.i < pairs.j
    p = pairs.take(keep)
    return Pairs(p.i, p.j, p.sj, p.w * 2, p.bonded, p.s_ref, p.shift)
