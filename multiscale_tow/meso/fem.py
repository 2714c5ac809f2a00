"""The meso model as an energy: linear triangles (P1), total Lagrangian, minimised.

The finite-volume model of :mod:`.finite` balances face forces; its residual is not the
gradient of an energy, so where the tow's material stiffness jumps (no transverse
tension at ``Jt ≥ 1``) and a belt 10³ times stiffer than the tow's shear holds the
outline, Newton's method there has no merit function to fall back on. Here the same
quarter tow (symmetry planes x = 0 and y = 0, a rigid frictionless plate from above)
is a sum of energies, minimised at each plate position as the micro solver does:

* the tow: ``Σ_e A_e W(F_e)``, ``F_e`` the constant deformation gradient of each
  triangle (plane strain, the fibres along the tow: ``F3 = [[Fxx, Fxy, 0], [Fyx, Fyy,
  0], [0, 0, 1]]``), W the material's energy per reference volume
  (``law.transverse.TransverseMaterial.energy``); its gradient from the first
  Piola–Kirchhoff stress and its Hessian from the complex step of P
  (:class:`.finite.PlaneStrain`);
* the coating belt on the outline off the symmetry planes: ``½ E_r h L₀ ⟨ε⟩²`` per
  boundary edge, ε the edge's Green strain ``(l²/L₀² − 1)/2`` and ⟨ε⟩ its positive part
  (the micro model's tension-only belt, ``meso.belt``);
* the plate: nodes that reach it are held at its height (an active set: a node that the
  plate would have to pull is released), the die's wall likewise.

Each plate position is solved by Newton's method on the free dofs with a shift that
makes the Hessian positive definite (``λ`` grown tenfold until a sparse LDLᵀ of it has
no negative pivot: the micro solver's factoriser, qdldl with its symbolic analysis
kept while the free set stays), a step stopped where a free node reaches the plate, and a
backtracking line search on the energy: every accepted step lowers it. A position that
does not converge is cut back (halved, ``max_cutbacks`` times), and then reported
(``status`` "failed"), never returned as a number.

>>> from multiscale_tow.law.transverse import TransverseMaterial
>>> m = TransverseMaterial.linear(1e3, 1.0, 0.5, bulk=10.0, shear=2.0)
>>> xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
>>> tri = np.array([[0, 1, 2], [0, 2, 3]])
>>> ds = compress_fem(xy, tri, m, [0.0, 0.05], wall=1.0)     # a die: uniaxial strain
>>> sigma_yy = m.cauchy(np.diag([1.0, 0.95, 1.0]))[1, 1]      # the fibres along z
>>> bool(np.isclose(float(ds.force[1]), -sigma_yy * 2.0, rtol=1e-12))   # full width 2
True
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..micro.linalg import Factoriser
from .finite import PlaneStrain

__all__ = ["compress_fem", "TriangleTow"]


class TriangleTow:
    """The energy of a P1 mesh of the quarter tow: vertices ``xy`` (n, 2) [m], triangles
    ``tri`` (t, 3), a material (``energy``/``kirchhoff`` of 3 × 3 F) and a belt
    ``belt_stiffness`` E_r h [Pa·m] on the boundary edges off the symmetry planes."""

    def __init__(self, xy, tri, material, belt_stiffness=0.0, tension_band=0.0):
        self.X = np.asarray(xy, float)
        tri = np.array(tri, np.int64)             # (a copy: reordered where clockwise)
        a, b, c = (self.X[tri[:, k]] for k in range(3))
        area = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                      - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))
        flip = area < 0
        tri[flip] = tri[flip][:, [0, 2, 1]]
        self.tri, self.area = tri, np.abs(area)
        self.factoriser = Factoriser("auto")
        if np.any(self.area <= 0):
            raise ValueError("the mesh has a degenerate triangle")
        # reference shape gradients (t, 3 nodes, 2)
        a, b, c = (self.X[tri[:, k]] for k in range(3))
        J = np.stack([b - a, c - a], axis=2)                 # (t, 2, 2): columns
        Jinv = np.linalg.inv(J)
        dN = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])   # d N / d (ξ, η)
        self.grad = np.einsum("kq,tqj->tkj", dN, Jinv)       # dN_k/dX_j
        self.law = PlaneStrain(material, tension_band=float(tension_band))
        self.material = material
        self.dofs = np.stack([2 * tri, 2 * tri + 1], axis=2).reshape(len(tri), 6)
        # boundary edges (one triangle), off the symmetry planes
        e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
        uniq, count = np.unique(e, axis=0, return_counts=True)
        edges = uniq[count == 1]
        scale = np.abs(self.X).max()
        on_x = np.abs(self.X[:, 0]) <= 1e-9 * scale
        on_y = np.abs(self.X[:, 1]) <= 1e-9 * scale
        sym = (on_x[edges[:, 0]] & on_x[edges[:, 1]]) | (on_y[edges[:, 0]] & on_y[edges[:, 1]])
        self.edges = edges[~sym]
        self.on_x, self.on_y = on_x, on_y
        self.L0 = np.linalg.norm(self.X[self.edges[:, 1]] - self.X[self.edges[:, 0]], axis=1)
        self.belt = float(belt_stiffness)

    def _H(self, u):
        U = u.reshape(-1, 2)[self.tri]                        # (t, 3, 2)
        return np.einsum("tki,tkj->tij", U, self.grad)       # du_i/dX_j

    def energy(self, u):
        H = self._H(u)
        F = np.zeros(H.shape[:-2] + (3, 3))
        F[:, :2, :2] = H + np.eye(2)
        F[:, 2, 2] = 1.0
        if np.any(np.linalg.det(F) <= 0):
            return np.inf
        a0 = np.array(self.law.a0)
        w = self.material.energy(F, a0)
        if self.law.tension_band:
            w = w + _band_energy(F, a0, float(self.material.pressure_slope[0]),
                                 self.law.tension_band)
        e = float(np.add.reduce(self.area * w))
        if self.belt and self.edges.size:
            eps = self._belt_strain(u)[0]
            e += float(np.add.reduce(0.5 * self.belt * self.L0 * np.maximum(eps, 0.0) ** 2))
        return e

    def _belt_strain(self, u):
        x = self.X + u.reshape(-1, 2)
        d = x[self.edges[:, 1]] - x[self.edges[:, 0]]
        return (np.einsum("ij,ij->i", d, d) / self.L0 ** 2 - 1.0) / 2.0, d

    def gradient_and_hessian(self, u, hessian=True):
        """dE/du (2n,) and d²E/du² (2n × 2n, CSC)."""
        H = self._H(u)
        P = self.law.stress(H)                                # (t, 2, 2)
        # element force on node k, component i: A P_ij dN_k/dX_j
        fe = self.area[:, None, None] * np.einsum("tij,tkj->tki", P, self.grad)
        n = 2 * len(self.X)
        g = np.bincount(self.dofs.ravel(), fe.reshape(-1), minlength=n)
        K = None
        if hessian:
            C = self.law.tangent(H)[1].reshape(-1, 2, 2, 2, 2)   # dP_ij / dH_kl
            ke = self.area[:, None, None, None, None] * np.einsum(
                "taj,tijkl,tbl->taibk", self.grad, C, self.grad)   # (t, 3, 2, 3, 2)
            ke = ke.reshape(-1, 6, 6)
            rows = np.repeat(self.dofs, 6, axis=1).ravel()
            cols = np.tile(self.dofs, (1, 6)).ravel()
            vals, rr, cc = [ke.ravel()], [rows], [cols]
        if self.belt and self.edges.size:
            eps, d = self._belt_strain(u)
            taut = eps > 0
            k = self.belt / self.L0
            # E = ½ k_b L0 ε², dε/dd = d / L0²: force on the second end k_b ε d / L0
            f = (self.belt * eps / self.L0)[:, None] * d * taut[:, None]
            ends = np.stack([2 * self.edges, 2 * self.edges + 1], axis=2)   # (m, 2, 2)
            np.add.at(g, ends[:, 1].ravel(), f.ravel())
            np.add.at(g, ends[:, 0].ravel(), -f.ravel())
            if hessian:
                # d f / d d = k_b / L0 (ε I + d dᵀ / L0²) on taut edges
                kb = (k[:, None, None] * (eps[:, None, None] * np.eye(2)
                                          + d[:, :, None] * d[:, None, :] / self.L0[:, None, None] ** 2)
                      * taut[:, None, None])
                blk = np.concatenate([np.concatenate([kb, -kb], axis=2),
                                      np.concatenate([-kb, kb], axis=2)], axis=1)
                edofs = np.concatenate([ends[:, 0], ends[:, 1]], axis=1)     # (m, 4)
                rr.append(np.repeat(edofs, 4, axis=1).ravel())
                cc.append(np.tile(edofs, (1, 4)).ravel())
                vals.append(blk.ravel())
        if hessian:
            K = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rr), np.concatenate(cc))),
                              shape=(n, n))
        return g, K


def _band_energy(F, a0, slope, band):
    """The energy of :func:`.finite.tension_band_pk1`'s blend, per reference volume:
    ``−∫₁^Jt pc dJt`` with ``pc = slope (x − x²/(2 band))`` for ``x = Jt − 1`` in
    (0, band) and ``slope band / 2`` beyond (0 for Jt ≤ 1)."""
    a = F @ a0
    x = np.linalg.det(F) / np.sqrt(np.sum(a * a, axis=-1)) - 1.0
    xb = np.clip(x, 0.0, band)
    return -slope * (xb * xb / 2 - xb ** 3 / (6 * band)
                     + 0.5 * band * np.maximum(x - band, 0.0))


def _converged(g, free, tolerance, scale):
    """The free residual is below ``tolerance`` of the largest force (the plate's
    reaction included) or below the round-off ``scale``."""
    res = float(np.abs(g[free]).max(initial=0.0))
    return res <= tolerance * float(np.abs(g).max()) or res <= scale


def _newton(tow, u, fixed, plate, top, tolerance, max_iterations, scale):
    """Minimise the energy over the free dofs from ``u`` (in place): (converged,
    iterations). A step stops where a free node reaches the plate ``top``; the node
    joins the plate's active set (``plate`` and ``fixed`` updated in place)."""
    lam = 0.0
    e = tow.energy(u)
    factor = tow.factoriser
    for it in range(1, max_iterations + 1):
        free = ~fixed
        g, K = tow.gradient_and_hessian(u)
        gf = g[free]
        if _converged(g, free, tolerance, scale):
            return True, it - 1
        Kf = K[free][:, free].tocsc()
        Kf.sort_indices()
        kmax = float(np.abs(Kf.diagonal()).max())
        for _ in range(40):
            # a sparse LDLᵀ (the micro solver's factoriser, its symbolic analysis kept
            # while the free set stays): positive definite where no pivot is negative
            solver, negative = factor(Kf, lam * kmax)
            if solver is not None and negative == 0:
                break
            lam = max(10 * lam, 1e-10)
        else:
            return False, it
        du = np.zeros_like(u)
        du[free] = solver.solve(-gf)
        y = tow.X[:, 1] + u[1::2]
        dy = du[1::2]
        up = free[1::2] & (dy > 0)
        alpha = 1.0
        if up.any():
            alpha = min(1.0, float(np.min(np.maximum(top - y[up], 0.0) / dy[up])))
        if alpha <= 0.0:
            # a free node at the plate moving up: it joins the plate
            hit = up & (y >= top - 1e-12 * top)
            plate |= hit
            fixed[1::2] |= hit
            continue
        slope = float(g @ du)
        for _ in range(40):
            trial = u + alpha * du
            e_t = tow.energy(trial)
            if e_t <= e + 1e-4 * alpha * slope + 1e-14 * abs(e):
                break
            alpha *= 0.5
        else:
            lam = max(10 * lam, 1e-8)
            continue
        u[:] = trial
        e = e_t
        lam = lam / 10 if lam > 1e-12 else 0.0
        y = tow.X[:, 1] + u[1::2]
        hit = free[1::2] & (y >= top - 1e-12 * top)
        if hit.any():
            plate |= hit
            fixed[1::2] |= hit
            u[1::2][hit] = top - tow.X[hit, 1]
            e = tow.energy(u)
    g, _ = tow.gradient_and_hessian(u, hessian=False)
    return _converged(g, ~fixed, tolerance, scale), max_iterations


def _solve_at(tow, u, plate, top, wall, tolerance, max_iterations, scale, loops=30):
    """The equilibrium with the plate at ``top`` (active set on the plate's nodes,
    ``plate`` updated in place): (converged, iterations)."""
    total = 0
    for _ in range(loops):
        fixed = np.zeros(u.size, bool)
        fixed[0::2] |= tow.on_x
        fixed[1::2] |= tow.on_y | plate
        if wall is not None:
            fixed[0::2] |= tow.on_wall
        u[1::2][plate] = top - tow.X[plate, 1]
        ok, it = _newton(tow, u, fixed, plate, top, tolerance, max_iterations, scale)
        total += it
        if not ok:
            return False, total
        y = tow.X[:, 1] + u[1::2]
        g, _ = tow.gradient_and_hessian(u, hessian=False)
        reach = (~plate) & (y >= top - 1e-9 * top)
        # the plate would pull it (beyond the round-off of a force)
        pull = plate & (g[1::2] > max(tolerance * float(np.abs(g).max()), scale))
        if not reach.any() and not pull.any():
            return True, total
        plate |= reach
        if not reach.any():
            plate &= ~pull
    return False, total


def compress_fem(xy, tri, material, strains, *, top=None, wall=None, belt_stiffness=0.0,
                 tension_band=0.0, tolerance=1e-8, max_iterations=200, max_cutbacks=6):
    """Press a rigid frictionless plate on the quarter tow (vertices ``xy`` [m],
    triangles ``tri``; x ≥ 0, y ≥ 0, symmetry planes x = 0 and y = 0) from ``top``
    (default the highest vertex) to ``top (1 − ε)`` at each of ``strains``. ``wall``
    [m]: a die's rigid frictionless side wall holding the nodes at x = wall.
    ``tension_band``: the width in Jt over which the material's tension cut-off is
    blended (:func:`.finite.tension_band_pk1`, its energy here; 0: the material as it
    is): without it, triangles near Jt = 1 switch between the compacted and the
    cut-off stiffness and Newton's iterates cycle. ``max_iterations``: Newton's
    iterations at one plate position before it is cut back (a 1 µm / 3 GPa belt on a
    free wavy tow of the free-sided example takes 77–93 a position: with 60 it failed
    at 3 %, 2026-12-21).
    Returns an ``xarray.Dataset`` on ``strain``: the full tow's plate ``force`` [N/m],
    ``width`` [m] (twice the largest x), ``contact_width`` [m] (twice the largest x of
    the plate's nodes), ``converged``, ``newton_iterations``, and the
    run's ``status`` ("completed" or "failed") and ``message``."""
    import xarray as xr
    t0 = time.perf_counter()
    strains = np.asarray(strains, float)
    if strains.ndim != 1 or strains.size == 0 or np.any(np.diff(strains) < 0) or strains[0] < 0:
        raise ValueError("strains must be a non-empty increasing array of values >= 0")
    tow = TriangleTow(xy, tri, material, belt_stiffness, tension_band)
    top = float(tow.X[:, 1].max()) if top is None else float(top)
    if wall is not None:
        tow.on_wall = np.abs(tow.X[:, 0] - wall) <= 1e-9 * abs(wall)
        if not tow.on_wall.any():
            raise ValueError(f"wall = {wall!r} m: no vertex of the mesh lies on it")
    u = np.zeros(2 * len(tow.X))
    plate = tow.X[:, 1] >= top * (1 - 1e-9)
    # the round-off of a nodal force: the stiffnesses (the material's at Jt = 1 over
    # the tow's height, the belt's) times the machine epsilon, with a margin of 10⁴
    k = max(abs(float(getattr(material, "pressure_slope", [1.0])[0])),
            float(getattr(material, "shear", [0.0])[0]), 1e-300)
    scale = 1e4 * np.finfo(float).eps * (k * top + tow.belt)
    force = np.full(strains.size, np.nan)
    width = np.full(strains.size, np.nan)
    contact = np.full(strains.size, np.nan)
    conv = np.zeros(strains.size, np.int8)
    iters = np.zeros(strains.size, np.int64)
    status, message = "completed", "every plate position converged"
    done = 0.0
    for n, target in enumerate(strains):
        ok = True
        step = target - done
        cut = 0
        while done < target - 1e-15:
            load = min(done + step, target)
            trial, pl = u.copy(), plate.copy()
            h_old, h_new = top * (1 - done), top * (1 - load)
            trial[1::2] = (tow.X[:, 1] + trial[1::2]) * (h_new / h_old) - tow.X[:, 1]
            ok, it = _solve_at(tow, trial, pl, h_new, wall, tolerance, max_iterations, scale)
            iters[n] += it
            if ok:
                u, plate, done = trial, pl, load
                continue
            cut += 1
            if cut > max_cutbacks:
                break
            step /= 2
        if done < target - 1e-15:
            status = "failed"
            message = (f"no equilibrium at strain {target:g} after {max_cutbacks} "
                       "halvings of the load step")
            break
        if n == 0 and target == 0.0:
            ok, it = _solve_at(tow, u, plate, top, wall, tolerance, max_iterations, scale)
            if not ok:
                status, message = "failed", "no equilibrium at strain 0"
                break
        g, _ = tow.gradient_and_hessian(u, hessian=False)
        force[n] = 2.0 * float(-np.add.reduce(g[1::2][plate]))
        x = tow.X[:, 0] + u[0::2]
        width[n] = 2.0 * float(x.max())
        contact[n] = 2.0 * float(x[plate].max(initial=0.0))
        conv[n] = 1
    attrs = {"model": "meso: plane-strain linear triangles (P1), finite strain, total "
                      "Lagrangian, energy minimisation, quarter",
             "status": status, "message": message, "triangles": len(tow.tri),
             "belt_stiffness": tow.belt, "tension_band": float(tension_band),
             "wall_time": time.perf_counter() - t0,
             "initial_thickness": 2 * top, "lateral": "free" if wall is None else "die"}
    return xr.Dataset(
        {"force": ("strain", force, {"units": "N/m", "long_name": "plate force, full tow"}),
         "width": ("strain", width, {"units": "m", "long_name": "current width, full tow"}),
         "contact_width": ("strain", contact, {"units": "m", "long_name":
                           "width of the plate's contact (its nodes), full tow"}),
         "converged": ("strain", conv, {"units": "1", "long_name": "strain converged"}),
         "newton_iterations": ("strain", iters, {"units": "1",
                                                 "long_name": "Newton iterations"})},
        coords={"strain": ("strain", strains, {"units": "1",
                                               "long_name": "plate strain (thickness reduction)"})},
        attrs=attrs)
