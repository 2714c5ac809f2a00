"""Coulomb friction between filaments, with history: an elastic stick spring per
contact and a return mapping in the Newton loop.

Every contact that is not bonded (bonded pairs carry the sizing bond's stick spring,
``contact.tangential_stiffness_ratio``, and never slip; with ``contact.sizing_bond =
false`` there is no such spring and every contact is frictional) gets, once it has been closed
at a converged increment, an anchor ``a`` and a tangent direction ``τ`` (⊥ to the
centre line then). In the next increments its tangential gap is ``g = (r − a)·τ``
(``r`` the centre-to-centre vector) and its tangential force the return mapping of
:func:`coulomb`: ``f = k_t g`` while ``|k_t g| ≤ μ N`` (stick), else ``f = μ N sign g``
(slip), ``N`` the compressive normal force of the contact law. The tangent is
consistent: stick ``k_t τ⊗τ``; slip ``μ sign(g) τ ⊗ ∂N/∂r`` (not symmetric). At the end
of each converged increment (:meth:`FrictionState.commit`) slipping anchors move so
that the spring holds exactly ``μN``, the plastic slip's dissipation ``|f| |Δslip|``
(≥ 0) is added up, contacts that opened are forgotten and new ones anchored where
they are (no tangential force in the increment a contact closes in: a lag of one
increment, which vanishes as the increments shrink).

A contact is a pair closer than d for the line contacts, and for the wavy-fibre law a
pair its law pushes (below d plus its free height, where the fibres touch at their
crossings and bend between them).

**Energy descent with friction** (:meth:`FrictionState.freeze`). With the normal forces
held at their values in a given state, the return mapping is the gradient of a convex
potential, ``ψ(g) = f g − f²/(2 k_t)`` (``½ k_t g²`` in stick, ``L|g| − L²/(2 k_t)`` in
slip, ``L = μN``), with the symmetric tangent ``k_t τ⊗τ`` (stick) or 0 (slip). The
solver descends that potential, then updates the normal forces and descends again
until the residual with the live normal forces passes the tolerance (a fixed point on
the slip limits, as for Tresca friction). At the fixed point the state is the
increment's exact Coulomb equilibrium.

Friction with the symmetry planes is nil by construction: a filament and its own
mirror image never move tangentially relative to each other.

Plate friction (``contact.plate_friction``, default 0: frictionless as in the paper,
:class:`PlateFriction`): a filament held by a plate gets the same stick spring and
return mapping along x, its normal force being the plate's reaction on it (the
internal force on its prescribed y dof). In slip the tangent couples its x dof to
every dof that reaction depends on: that row of the unconstrained tangent, times
μ sign(g).
"""
from __future__ import annotations

import numpy as np

__all__ = ["coulomb", "frozen_potential", "FrictionState", "PlateFriction"]


def coulomb(g, normal, mu, k_t):
    """Return mapping of one Coulomb spring per entry (vectorised).

    ``g`` tangential gap [m], ``normal`` compressive normal force [N/m] (tension: no
    friction), ``mu`` friction coefficient, ``k_t`` stick stiffness [N/m per m].
    Returns ``(f, slipping, df_dg, df_dN)``.

    >>> f, slip, *_ = coulomb(np.array([1e-9, 1e-6]), np.array([100.0, 100.0]), 0.1, 1e9)
    >>> f.tolist(), slip.tolist()
    ([1.0, 10.0], [False, True])
    """
    limit = mu * np.maximum(normal, 0.0)
    trial = k_t * g
    slip = np.abs(trial) > limit
    sign = np.sign(trial)
    f = np.where(slip, limit * sign, trial)
    df_dg = np.where(slip, 0.0, k_t)
    df_dN = np.where(slip & (normal > 0), mu * sign, 0.0)
    return f, slip, df_dg, df_dN


def frozen_potential(f, g, k_t):
    """The potential ψ of the return mapping at frozen slip limits, per entry.

    ``f`` the force of :func:`coulomb` at the gap ``g``: ``ψ = f g − f²/(2 k_t)``,
    whose derivative in ``g`` is ``f`` while the limit ``μN`` is held fixed.

    >>> k_t, g = 1e9, np.array([1e-9, 1e-6])
    >>> f = coulomb(g, np.array([100.0, 100.0]), 0.1, k_t)[0]
    >>> frozen_potential(f, g, k_t).tolist()       # ½ k g² (stick), L|g| − L²/2k (slip)
    [5e-10, 9.95e-06]
    """
    return f * g - 0.5 * f * f / k_t


def _stored(f, g, k_t, frozen):
    """Energy of the springs: the elastic part, or the frozen potential."""
    return frozen_potential(f, g, k_t) if frozen else 0.5 * f * f / k_t


class FrictionState:
    """History of the frictional contacts of one solve (sorted by pair key)."""

    def __init__(self, model, mu):
        self.model = model
        self.mu = float(mu)
        self.k_t = model.k_t
        self.keys = np.zeros(0, np.int64)
        self.anchor = np.zeros((0, 2))
        self.tau = np.zeros((0, 2))
        self.dissipation = 0.0          # J/m of the modelled part, cumulative
        self.sticking = 0
        self.slipping = 0
        self.frozen = None              # normal forces held fixed (one per entry), or None

    def freeze(self, pairs, x):
        """Hold each history entry's normal force at its value in ``x`` (energy descent):
        the forces are then the gradient of the frozen potential, the tangent symmetric."""
        frozen = np.zeros(len(self.keys))
        idx, hist = self._match(pairs)
        if idx.size:
            frozen[hist] = -self.model.pair_terms(pairs.take(idx), x, energy=False)[3]
        self.frozen = frozen

    def thaw(self):
        """Back to the live normal forces."""
        self.frozen = None

    def _eligible(self, pairs):
        """Pairs that can carry friction: all but those with the sizing bond's spring."""
        if self.model.sizing_bond:
            return ~pairs.bonded
        return np.ones(pairs.size, bool)

    def _match(self, pairs):
        """Indices of the pairs with a history entry, and those entries."""
        free = self._eligible(pairs)
        keys = pairs.keys(self.model.n)
        pos = np.searchsorted(self.keys, keys)
        pos = np.minimum(pos, max(len(self.keys) - 1, 0))
        found = free & (len(self.keys) > 0)
        if len(self.keys):
            found &= self.keys[pos] == keys
        idx = np.flatnonzero(found)
        return idx, pos[idx]

    def _evaluate(self, pairs, x, idx, hist):
        sub = pairs.take(idx)
        r, s, _, dphi, ddphi = self.model.pair_terms(sub, x, energy=False)
        tau, a = self.tau[hist], self.anchor[hist]
        g = np.einsum("ij,ij->i", r - a, tau)
        normal = -dphi if self.frozen is None else self.frozen[hist]
        f, slip, df_dg, df_dN = coulomb(g, normal, self.mu, self.k_t)
        if self.frozen is not None:
            df_dN = np.zeros_like(df_dN)
        return sub, r, s, ddphi, tau, g, normal, f, slip, df_dg, df_dN

    def block(self, pairs, x, tangent=True):
        """(elements, dE/dr-like force (E, 2), d/dr of it (E, 2, 2), stored energy)."""
        idx, hist = self._match(pairs)
        if idx.size == 0:
            return None
        sub, r, s, ddphi, tau, g, normal, f, slip, df_dg, df_dN = self._evaluate(
            pairs, x, idx, hist)
        w = sub.w
        force = (w * f)[:, None] * tau
        kmat = None
        if tangent:
            rhat = r / np.maximum(s, 1e-12 * self.model.d)[:, None]
            dN = (-ddphi)[:, None] * rhat                     # ∂N/∂r
            row = df_dg[:, None] * tau + df_dN[:, None] * dN  # ∂f/∂r
            kmat = w[:, None, None] * tau[:, :, None] * row[:, None, :]
        stored = float(np.add.reduce(w * _stored(f, g, self.k_t, self.frozen is not None)))
        return sub, force, kmat, stored, bool(slip.any())

    def commit(self, pairs, x):
        """After a converged increment: move slipping anchors, add and drop contacts."""
        model = self.model
        idx, hist = self._match(pairs)
        diss = 0.0
        keep_keys, keep_a, keep_t = [], [], []
        n_slip = n_stick = 0
        if idx.size:
            sub, r, s, ddphi, tau, g, normal, f, slip, *_ = self._evaluate(pairs, x, idx, hist)
            closed = model.in_contact(s, -normal)
            # plastic slip increment and its dissipation
            dslip = g - f / self.k_t
            diss = float(np.add.reduce(sub.w * np.abs(f) * np.abs(dslip)))
            a = self.anchor[hist].copy()
            a[slip] += (dslip[slip])[:, None] * tau[slip]
            keep_keys.append(self.keys[hist][closed])
            keep_a.append(a[closed])
            keep_t.append(tau[closed])
            n_slip = float(np.sum(sub.w[slip & closed]))      # weighted: modelled share
            n_stick = float(np.sum(sub.w[~slip & closed]))
        # new contacts: pushing, not bonded, without history
        r_all, s_all, _, dphi_all = model.pair_terms(pairs, x, energy=False)[:4]
        new = self._eligible(pairs) & model.in_contact(s_all, dphi_all)
        new[idx] = False
        if new.any():
            keys = pairs.keys(model.n)[new]
            rn = r_all[new]
            t = np.stack([-rn[:, 1], rn[:, 0]], axis=1) / s_all[new][:, None]
            keep_keys.append(keys)
            keep_a.append(rn)
            keep_t.append(t)
        if keep_keys:
            keys = np.concatenate(keep_keys)
            order = np.argsort(keys, kind="stable")
            self.keys = keys[order]
            self.anchor = np.concatenate(keep_a)[order]
            self.tau = np.concatenate(keep_t)[order]
        else:
            self.keys, self.anchor, self.tau = np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2))
        self.dissipation += diss
        self.sticking, self.slipping = n_stick, n_slip
        return diss


class PlateFriction:
    """Coulomb friction of the filaments held by the plates (x direction)."""

    def __init__(self, model, mu):
        self.mu = float(mu)
        self.k_t = model.k_t
        self.anchor = np.full(model.n, np.nan)      # x at which the stick spring rests
        self.dissipation = 0.0
        self.sticking = 0
        self.slipping = 0
        self.frozen = None           # plate reactions held fixed (per filament), or None

    def freeze(self, g_internal, held, normal_sign):
        """Hold the plate reactions at their values for the internal force ``g_internal``."""
        self.frozen = normal_sign * g_internal[1::2] * held

    def thaw(self):
        self.frozen = None

    def forces(self, x, g, held, normal_sign):
        """Per held filament (index array): (index, f, slip, df_dg, df_dN)."""
        idx = np.flatnonzero(held & np.isfinite(self.anchor))
        if idx.size == 0:
            return None
        if self.frozen is None:
            normal = normal_sign[idx] * g[2 * idx + 1]
        else:
            normal = self.frozen[idx]
        gap = x[idx, 0] - self.anchor[idx]
        f, slip, df_dg, df_dN = coulomb(gap, normal, self.mu, self.k_t)
        if self.frozen is not None:
            df_dN = np.zeros_like(df_dN)
        return idx, f, slip, df_dg, df_dN, normal

    def stored(self, x, f, idx):
        """Energy of the held filaments' springs (the frozen potential when frozen)."""
        gap = x[idx, 0] - self.anchor[idx]
        return float(np.add.reduce(_stored(f, gap, self.k_t, self.frozen is not None)))

    def commit(self, x, g_internal, held, normal_sign, weights):
        """After a converged increment: move slipping anchors, anchor new filaments."""
        out = self.forces(x, g_internal, held, normal_sign)
        diss = 0.0
        self.sticking = self.slipping = 0
        if out is not None:
            idx, f, slip, *_ = out
            dslip = (x[idx, 0] - self.anchor[idx]) - f / self.k_t
            diss = float(np.add.reduce(weights[idx] * np.abs(f) * np.abs(dslip)))
            self.anchor[idx[slip]] += dslip[slip]
            self.slipping = float(weights[idx][slip].sum())
            self.sticking = float(weights[idx][~slip].sum())
        self.anchor[~held] = np.nan                     # released: forgotten
        new = held & ~np.isfinite(self.anchor)
        self.anchor[new] = x[new, 0]
        self.dissipation += diss
        return diss
