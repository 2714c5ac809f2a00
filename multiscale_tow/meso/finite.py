"""The meso model at finite strain, total Lagrangian: Newton solves on the reference
mesh (:func:`solve_finite`) and a rigid frictionless plate compressing the quarter tow
(:func:`compress_finite`), the finite-strain counterparts of ``meso.solve``.

Kinematics per face: the displacement gradient ``H`` from the face-gradient operator
(``fv.build_operator``, exact for linear fields), ``F = I + H``; the face force is the
first Piola–Kirchhoff stress ``P = F S`` on the reference normal times the reference
face length, balanced per cell as at small strain. A homogeneous ``F`` is therefore
reproduced to round-off on any mesh, at any strain. The material is a
``law.transverse.TransverseMaterial`` (any object with ``kirchhoff(F, a0)`` of 3×3
``F``) in plane strain with its fibres along the tow, out of the plane:
``F3 = [[Fxx, Fxy, 0], [Fyx, Fyy, 0], [0, 0, 1]]``, ``a0 = e_z``. The consistent
tangent ``dP/dH`` (4×4 per face) is the complex step of ``P = τ F⁻ᵀ`` along the four
components of ``H`` (imaginary step 1e-30), exact to rounding, vectorised over faces.
An optional coating belt (``meso.belt``) loads the boundary faces.

Where Newton struggles: the material carries no transverse tension (``pc = 0`` for
``Jt ≥ 1``). With a compaction law whose slope at ``Jt = 1`` is not 0 (as
``TransverseMaterial.linear``), the stiffness of every face near ``Jt = 1`` jumps, and
under a plate on a free tow, where many faces sit there, Newton can cycle; the belt's
slack/taut switch and the concentrated belt force at a sharp corner of the outline add
to it. Two remedies, both measured on the free-sided example design's tows with the
material of their core law (``studies/finite_check.py``): ``tension_band`` blends the
cut-off over a width in Jt (:func:`tension_band_pk1`; ``meso_for_scene`` uses 2e-3 on
free tows), and a plate position that fails with the belt is solved again through a
continuation in the belt's stiffness (``BELT_CONTINUATION``). Without them the three
held-out tows stopped at 0–1 % strain; with them they reach 5–13 %. Such a strain is
cut back and, failing that, reported (``status`` "failed"), never returned as a number.
A compaction law with zero slope at ``Jt = 1`` (a power law ``p ∝ εⁿ``, n > 1) is
smooth there.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .belt import Belt, belt_load
from ..law.transverse import _det
from .fv import Operator
from ..stepping import step_through
from .solve import _META as _SMALL_STRAIN_META
from .solve import ROUND_OFF, Boundary, PressSteps, press_setup, strain_dataset

__all__ = ["PlaneStrain", "solve_finite", "compress_finite", "residual", "tension_band_pk1",
           "BELT_CONTINUATION"]

COMPLEX_STEP = 1e-30     #: imaginary step of the tangent


@dataclass(frozen=True)
class PlaneStrain:
    """A 3D finite-strain material (``kirchhoff(F, a0)``) in plane strain, fibre ``a0``.

    >>> from multiscale_tow.law.transverse import TransverseMaterial
    >>> m = TransverseMaterial.linear(1e3, 1.0, 0.5, bulk=10.0, shear=2.0)
    >>> P = PlaneStrain(m).stress(np.array([[[0.0, 0.0], [0.0, -0.1]]]))
    >>> round(float(P[0, 1, 1]), 9)    # σyy = -pc - mu (1/0.81 - 1)/2, and P_yy = σ_yy
    -1.234567901
    """
    material: object
    a0: tuple = (0.0, 0.0, 1.0)
    #: the width δ in Jt over which the material's tension cut-off is blended (0: the
    #: material as it is): see :func:`tension_band_pk1`
    tension_band: float = 0.0

    def __post_init__(self):
        if not (np.isfinite(self.tension_band) and self.tension_band >= 0):
            raise ValueError(f"tension_band = {self.tension_band!r}: finite and >= 0")
        if self.tension_band and not hasattr(self.material, "pressure_slope"):
            raise ValueError("tension_band needs a material with a compaction table "
                             "(pressure_slope), such as law.transverse.TransverseMaterial")

    def _pk1(self, H):
        F = np.zeros(H.shape[:-2] + (3, 3), H.dtype)
        F[..., :2, :2] = H + np.eye(2)
        F[..., 2, 2] = 1.0
        a0 = np.asarray(self.a0, float)
        Fit = np.swapaxes(np.linalg.inv(F), -1, -2)
        P = self.material.kirchhoff(F, a0) @ Fit
        if self.tension_band:
            P = P + tension_band_pk1(F, Fit, a0, float(self.material.pressure_slope[0]),
                                     self.tension_band)
        return P[..., :2, :2]

    def stress(self, H):
        """P (n, 2, 2) [stress] for displacement gradients H (n, 2, 2)."""
        return np.real(self._pk1(np.asarray(H, float)))

    def tangent(self, H):
        """P and dP/dH (n, 2, 2, 4) (H row-major: Hxx, Hxy, Hyx, Hyy), complex step."""
        H = np.asarray(H, float)
        steps = np.eye(4).reshape(4, 2, 2) * (1j * COMPLEX_STEP)
        Pc = self._pk1(H[:, None] + steps[None])                  # (n, 4, 2, 2)
        return self.stress(H), np.moveaxis(Pc.imag / COMPLEX_STEP, 1, -1)

    def modulus(self):
        """The largest entry of dP/dH at F = I [stress]: the small-strain stiffness."""
        return float(np.abs(self.tangent(np.zeros((1, 2, 2)))[1]).max())


def tension_band_pk1(F, Fit, a0, slope, band):
    """The first Piola–Kirchhoff stress of the blend of a tow material's tension
    cut-off: where the transverse area ratio ``Jt = det F / |F a0|`` exceeds 1 (a dry
    tow carries no transverse tension, so its compaction stiffness ``−slope`` =
    −dpc/dJt at Jt = 1 drops to 0 there), the compaction pressure continues as
    ``pc = slope (x − x²/(2 band))`` for ``x = Jt − 1`` in (0, band) and
    ``slope · band / 2`` beyond: its stiffness falls to 0 over ``band`` instead of at
    once, at the price of a tension of at most ``|slope| band / 2``. The energy
    ``−∫ pc dJt`` gives ``P = −pc Jt (F⁻ᵀ − a ⊗ a0 / |a|²)``, ``a = F a0`` (``Fit`` is
    ``F⁻ᵀ``; complex ``F`` allowed, for the complex-step tangent).

    >>> F = np.diag([1.01, 1.0, 1.0]); Fit = np.linalg.inv(F).T    # Jt = 1.01, fibre z
    >>> P = tension_band_pk1(F, Fit, np.array([0.0, 0.0, 1.0]), -100.0, 0.02)
    >>> round(float(P[0, 0]), 6)          # pc = -100 (0.01 - 0.0025) = -0.75: tension
    0.75
    """
    a = F @ a0
    lf2 = np.sum(a * a, axis=-1)
    jt = _det(F) / np.sqrt(lf2)
    x = jt - 1.0
    xr = np.real(x)
    xb = np.where(xr < band, x, band)
    pc = np.where(xr > 0, slope * (xb - xb * xb / (2 * band)), 0.0)
    outer = a[..., :, None] * a0[None, :] / lf2[..., None, None]
    return (-pc * jt)[..., None, None] * (Fit - outer)


def _block(B, nf):
    """(nf, 2, 4) blocks → sparse (2 nf, 4 nf)."""
    rows = np.repeat(np.arange(2 * nf), 4)
    cols = (4 * np.arange(nf)[:, None, None] + np.arange(4)[None, None, :]
            + 0 * np.arange(2)[None, :, None]).ravel()
    return sp.csr_matrix((B.ravel(), (rows, cols)), shape=(2 * nf, 4 * nf))


def residual(op, law, U, bc, belt=None, scale=None, jacobian=True):
    """Residual of the balance equations at ``U`` and, with ``jacobian``, its exact
    tangent (sparse). Returns ``(R, state[, J])``; ``state`` holds ``H``, ``P``, the face
    forces ``t`` (nf, 2) [N/m] (from the stress, out of each face's owner), the belt
    load ``b`` (nb, 2) [N/m] and the belt strains."""
    nc, nb, nf = op.n_cells, op.n_bfaces, len(op.face_areas)
    scale = np.ones(nb) if scale is None else scale
    H = (op.gradient @ U).reshape(-1, 2, 2)
    P, dP = law.tangent(H) if jacobian else (law.stress(H), None)
    N, A = op.face_normals, op.face_areas
    t = A[:, None] * np.einsum("fij,fj->fi", P, N)
    b, belt_strain, *db = belt_load(op, H, belt, jacobian)
    Ub = U[2 * nc:].reshape(nb, 2)
    Rb = np.where(bc.fixed, scale[:, None] * (Ub - bc.value),
                  t[op.bface] - A[op.bface, None] * bc.value - b)
    R = np.concatenate([op.balance @ t.ravel(), Rb.ravel()])
    state = {"H": H, "P": P, "t": t, "b": b, "belt_strain": belt_strain}
    if not jacobian:
        return R, state
    Jt = (_block(A[:, None, None] * np.einsum("fijk,fj->fik", dP, N), nf) @ op.gradient).tocsr()
    free = ~bc.fixed.ravel()
    trows = (2 * op.bface[:, None] + np.arange(2)[None, :]).ravel()
    sel = sp.csr_matrix((np.ones(free.sum()), (np.flatnonzero(free), trows[free])),
                        shape=(2 * nb, 2 * nf))
    keep = sp.diags(free.astype(float))
    fix = ~free
    dof_b = 2 * nc + np.arange(2 * nb)
    Dfix = sp.csr_matrix((np.repeat(scale, 2)[fix], (np.flatnonzero(fix), dof_b[fix])),
                         shape=(2 * nb, op.n_dofs))
    Jb = sel @ Jt - keep @ (db[0] @ op.gradient) + Dfix
    return R, state, sp.vstack([op.balance @ Jt, Jb]).tocsc()


def _scale(op, law):
    d = np.linalg.norm(op.face_centres[op.bface] - op.cell_centres[op.owner[op.bface]], axis=1)
    return law.modulus() * op.face_areas[op.bface] / np.maximum(d, 1e-300)


def solve_finite(op: Operator, law: PlaneStrain, bc: Boundary, U0=None, *, belt=None,
                 tolerance=1e-10, max_iterations=30, max_step=None):
    """Newton solve at finite strain; returns ``(U, info)`` as ``meso.solve.solve_static``.

    ``U`` holds (u_x, u_y) [m] of every cell, then of every boundary face, on the
    reference mesh; ``bc.value`` is a displacement [m] or a nominal traction [Pa] (per
    reference length). Converged when the largest residual is below ``tolerance`` × the
    largest face force. ``max_step`` [m]: the largest displacement change of one
    Newton iteration (None: the full step, then backtracking on the residual); a
    small one helps where the belt and the tension cut-off of the material switch
    faces on and off. ``info`` says whether it converged, never a silent number:
    ``converged``, ``iterations``, ``residual``, ``error`` (if any), and the last
    ``state`` (see :func:`residual`) and ``reaction`` (nb, 2) [N/m], the force of a
    support on each boundary face (face force less the belt load).
    """
    U = np.zeros(op.n_dofs) if U0 is None else np.array(U0, float)
    scale = _scale(op, law)
    ref_force = law.modulus() * float(op.face_areas.mean()) * 1e-12
    info = {"converged": False, "iterations": 0, "residual": np.inf}
    res_prev = np.inf
    for it in range(max_iterations + 1):
        R, state, J = residual(op, law, U, bc, belt, scale)
        f_scale = max(float(np.abs(state["t"]).max()), float(np.abs(state["b"]).max()), ref_force)
        res = float(np.abs(R).max()) / f_scale
        info.update(iterations=it, residual=res)
        if not np.isfinite(res):
            info["error"] = "non-finite residual"
            break
        if res <= tolerance or (res <= ROUND_OFF and res > 0.5 * res_prev):
            info["converged"] = True
            break
        res_prev = res
        if it == max_iterations:
            info["error"] = f"no convergence in {max_iterations} Newton iterations"
            break
        try:
            dU = spla.splu(J, permc_spec="COLAMD").solve(-R)
        except RuntimeError as exc:
            info["error"] = f"singular tangent ({exc})"
            break
        if not np.all(np.isfinite(dU)):
            info["error"] = "non-finite Newton step"
            break
        step, r0 = 1.0, np.linalg.norm(R)
        if max_step is not None:                 # a trust region on the displacement
            step = min(1.0, max_step / max(float(np.abs(dU).max()), 1e-300))
        for _ in range(8):
            Rn = residual(op, law, U + step * dU, bc, belt, scale, jacobian=False)[0]
            if np.linalg.norm(Rn) < r0 or step < 0.02:
                break
            step *= 0.5
        U = U + step * dU
    info["state"] = state
    info["reaction"] = state["t"][op.bface] - state["b"]
    return U, info


# -- the tow under a plate --------------------------------------------------------------
@dataclass(frozen=True)
class _Press:
    """What one plate position needs: the operator, material, faces and the die."""
    op: Operator
    law: PlaneStrain
    faces: object
    belt: Belt | None
    top: float
    wall: float | None
    wall_ratio: float
    tolerance: float
    max_iterations: int
    max_active_set_loops: int
    max_step: float | None = None

    def boundary(self, eps, active):
        """The conditions with the plate at ``top (1 − eps)``, the faces ``active``
        on it, and the die's walls (if any) at ``wall (1 − wall_ratio eps)``."""
        op, f = self.op, self.faces
        nb = op.n_bfaces
        fixed, value = np.zeros((nb, 2), bool), np.zeros((nb, 2))
        fixed[f.sym_x, 0] = fixed[f.sym_y, 1] = True
        fixed[f.wall, 0] = True
        if self.wall is not None:
            value[f.wall, 0] = -self.wall_ratio * eps * self.wall
        fixed[active, 1] = True
        y_plate = self.top * (1 - eps)
        value[active, 1] = y_plate - op.face_centres[op.bface[active], 1]
        return Boundary(fixed, value), y_plate


#: where a plate position fails with the whole belt, it is solved again with the belt's
#: stiffness raised through these fractions, each solve starting from the last (a
#: belt far stiffer than the tow, E_r h / (μ L) ~ 10³ on the free wavy tows, is what
#: Newton's method did not carry there from the last plate position's state)
BELT_CONTINUATION = (0.01, 0.03, 0.1, 0.3, 1.0)


def _at_plate(pr: _Press, eps, U_start, active):
    """Newton and the contact active set at one plate position:
    ``(U or None, active, newton iterations, passes, info)``; with a belt, where that
    fails, the continuation in the belt's stiffness (``BELT_CONTINUATION``)."""
    out = _at_plate_once(pr, eps, U_start, active)
    if out[0] is not None or pr.belt is None:
        return out
    U, act, iters, loops = U_start, active, out[2], out[3]
    for fraction in BELT_CONTINUATION:
        step = replace(pr, belt=replace(pr.belt, stiffness=pr.belt.stiffness * fraction))
        U_f, act, n, k, info = _at_plate_once(step, eps, U, act)
        iters, loops = iters + n, loops + k
        if U_f is None:
            return None, act, iters, loops, info
        U = U_f
    return U, act, iters, loops, info


def _at_plate_once(pr: _Press, eps, U_start, active):
    """:func:`_at_plate` without the continuation."""
    op, nc, nb = pr.op, pr.op.n_cells, pr.op.n_bfaces
    yb = op.face_centres[op.bface, 1]
    act, flips, iters = active.copy(), np.zeros(nb, np.int32), 0
    for loop in range(1, pr.max_active_set_loops + 1):
        bc, y_plate = pr.boundary(eps, act)
        U, info = solve_finite(op, pr.law, bc, U_start, belt=pr.belt,
                               tolerance=pr.tolerance, max_iterations=pr.max_iterations,
                               max_step=pr.max_step)
        iters += info["iterations"]
        if not info["converged"]:
            return None, act, iters, loop, info
        U_start = U
        r = info["reaction"]
        gap = y_plate - (yb + U[2 * nc:].reshape(nb, 2)[:, 1])
        r_scale = max(float(np.abs(r).max()), 1e-300)
        # a face enters on penetration, leaves only when the plate would pull it
        enter = pr.faces.top & ~act & (gap < -1e-9 * pr.top)
        leave = act & (r[:, 1] > 1e-8 * r_scale) & (flips < 3)
        if not (enter.any() or leave.any()):
            return U, act, iters, loop, info
        flips += enter | leave
        act = (act | enter) & ~leave
    info = dict(info, converged=False, error="contact active set did not settle")
    return None, act, iters, pr.max_active_set_loops, info


class _FiniteSteps(PressSteps):
    """The plate on the quarter tow at finite strain (:class:`~.solve.PressSteps`): the
    state and the outputs of every increment."""

    def __init__(self, pr, strains):
        self.pr, self.strains = pr, strains
        self.U = np.zeros(pr.op.n_dofs)
        self.active = np.zeros(pr.op.n_bfaces, bool)
        self.U_prev = self.U_start = self.last = None
        self.out = {k: np.full(strains.size, np.nan) for k in _OBSERVED}
        self.ints = {k: np.zeros(strains.size, np.int32) for k in _COUNTED}
        self.iters = self.loops = 0

    def _solve_at(self, load, U_start, active):
        return _at_plate(self.pr, load, U_start, active)

    def record(self, increment):
        k = increment.index
        for name, v in _observe(self.pr, increment.load, self.U, self.active,
                                self.last).items():
            self.out[name][k] = v
        self.ints["converged"][k] = 1
        self.ints["newton_iterations"][k] = self.iters
        self.ints["active_set_iterations"][k] = self.loops
        self.ints["contact_faces"][k] = int(self.active.sum())
        self.ints["substeps"][k] = max(increment.substeps, 1)
        self.iters = self.loops = 0
        return ""


_OBSERVED = ("force", "bottom_force", "wall_force", "contact_width", "width", "thickness",
             "max_compressive_stress", "max_lateral_stress", "max_belt_strain", "residual")
_COUNTED = ("converged", "newton_iterations", "active_set_iterations", "contact_faces",
            "substeps")


def _observe(pr, eps, U, active, info):
    """What a converged plate position measures (full tow, per metre) [SI]."""
    op, nc, nb = pr.op, pr.op.n_cells, pr.op.n_bfaces
    st, r, f = info["state"], info["reaction"], pr.faces
    Ub = U[2 * nc:].reshape(nb, 2)
    F = np.eye(2) + st["H"]
    sigma = st["P"] @ np.swapaxes(F, -1, -2) / np.linalg.det(F)[:, None, None]
    Fb = F[op.bface]
    half = 0.5 * np.einsum("nij,nj->ni", Fb, op.face_vertices[op.bface, 1]
                           - op.face_vertices[op.bface, 0])
    x_end = op.face_centres[op.bface, 0] + Ub[:, 0] + np.abs(half[:, 0])
    strain = st["belt_strain"]
    return {"force": -2.0 * float(r[active, 1].sum()),
            "bottom_force": 2.0 * float(r[f.sym_y, 1].sum()),
            "wall_force": -2.0 * float(r[f.wall, 0].sum()),
            "contact_width": 2.0 * float(x_end[active].max()) if active.any() else 0.0,
            "width": 2.0 * float((op.face_centres[op.bface, 0] + Ub[:, 0]).max()),
            "thickness": 2.0 * pr.top * (1 - eps),
            "max_compressive_stress": float(np.max(-sigma[:, 1, 1])),
            "max_lateral_stress": float(np.max(sigma[:, 0, 0])),
            "max_belt_strain": float(strain.max()) if strain.size else np.nan,
            "residual": info["residual"]}


def compress_finite(mesh, material, strains, *, top=None, wall=None, wall_ratio=0.0,
                    belt_stiffness=0.0, a0=(0.0, 0.0, 1.0), tolerance=1e-9,
                    max_iterations=25, max_cutbacks=6, max_active_set_loops=30,
                    max_step=None, tension_band=0.0):
    """Press a rigid frictionless plate on the quarter tow ``mesh`` to each of
    ``strains``, at finite strain (``meso.solve.compress``'s set-up and output).

    The quarter lies in x ≥ 0, y ≥ 0, symmetry planes x = 0 and y = 0; the plate moves
    from ``top`` (default the highest vertex) to ``top (1 − ε)``. ``wall`` [m]: the x
    of a die's rigid frictionless side wall, which moves to ``wall (1 − wall_ratio ε)``
    (0: a fixed die; 1: biaxial compaction). ``belt_stiffness`` E_r h [Pa·m]: a coating
    belt on the outline (every boundary face off the symmetry planes). ``material``:
    a ``TransverseMaterial`` (fibre ``a0``, default along the tow, z). ``max_step``
    [m]: see :func:`solve_finite`. ``tension_band``: the width in Jt over which the
    material's tension cut-off is blended (:func:`tension_band_pk1`; 0: none). Where a
    plate position fails with the belt it is solved again through a continuation in
    the belt's stiffness (``BELT_CONTINUATION``). A strain that
    does not converge after ``max_cutbacks`` halvings stops the run: ``status``
    "failed", its ``converged`` 0 and NaN forces from there on.
    Returns an ``xarray.Dataset`` on ``strain``, forces of the full tow [N/m].
    """
    t0 = time.perf_counter()
    op, faces, strains, top = press_setup(mesh, strains, top, wall)
    belt = Belt(~faces.sym_x & ~faces.sym_y, float(belt_stiffness)) if belt_stiffness else None
    law = PlaneStrain(material, tuple(a0), float(tension_band))
    pr = _Press(op, law, faces, belt, top, wall, float(wall_ratio), tolerance,
                max_iterations, max_active_set_loops,
                None if max_step is None else float(max_step))
    steps = _FiniteSteps(pr, strains)
    report = step_through(strains, steps, max_cutbacks=max_cutbacks, growth=1.0,
                          cut_back_start=True, load_name="strain")
    if report.failed is not None:
        k = report.failed.index
        steps.ints["converged"][k:] = 0
        steps.ints["newton_iterations"][k] = steps.iters
    return _dataset(strains, steps.out, steps.ints, pr, report.status, report.message,
                    time.perf_counter() - t0)


#: the small-strain model's variables, reworded where the finite-strain one measures
#: current (Cauchy) quantities, and the belt's strain
_META = dict(
    _SMALL_STRAIN_META,
    contact_width=("m", "current width of the plate contact, full tow"),
    width=("m", "current tow width (boundary face centres)"),
    max_compressive_stress=("Pa", "largest compressive Cauchy stress -sigma_yy on a face"),
    max_lateral_stress=("Pa", "largest Cauchy sigma_xx on a face, tension positive"),
    max_belt_strain=("1", "largest Green strain of the coating belt (NaN: no belt)"),
    converged=("1", "strain converged (1) or not (0)"),
    newton_iterations=("1", "Newton iterations of the increment (all sub-steps and "
                       "active sets)"),
    substeps=("1", "converged load sub-steps of the increment"))


def _dataset(strains, out, ints, pr, status, message, wall_time):
    attrs = {"model": "meso: plane-strain finite volumes (FiPy mesh), finite strain, "
                      "total Lagrangian, quarter",
             "tangent": "complex step of the first Piola-Kirchhoff stress",
             "status": status, "message": message, "cells": pr.op.n_cells,
             "boundary_faces": pr.op.n_bfaces, "wall_time": wall_time,
             "initial_thickness": 2 * pr.top,
             "lateral": "free" if pr.wall is None else "die",
             "wall_ratio": pr.wall_ratio,
             "max_step": pr.max_step if pr.max_step is not None else "none",
             "belt_stiffness": pr.belt.stiffness if pr.belt is not None else 0.0,
             "tension_band": pr.law.tension_band,
             "fibre_direction": list(pr.law.a0)}
    return strain_dataset(strains, {**out, **ints}, _META, attrs)
