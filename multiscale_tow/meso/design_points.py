"""The meso model at the design points of a sweep cube: the points to run (their
stacked rows, the packing replicates of each), their micro reference (the replicate
mean), the meso material the fitted law gives at a point, and the meso solve of a
point's scene (its outline meshed and compressed between the plates). What the check
(:mod:`.check`) and the identification (:mod:`.identify`) both stand on.
"""
from __future__ import annotations

import warnings

import numpy as np

from ..law.data import stack_points
from ..law.law import Law, ValidityWarning
from ..micro.model import build_model
from ..scene import Scene
from .material import Material
from .mesh import ellipse_outline, polygon_mesh, polygon_triangles, quarter_outline
from .solve import compress

__all__ = ["CheckError", "material_from_law", "meso_for_scene", "select_points", "micro_mean",
           "point_count",
           "TENSION_BAND"]


class CheckError(ValueError):
    """A law and cube that cannot be checked against each other."""


def material_from_law(law: Law, factors: dict, *, shear_ratio=None,
                      lateral_stiffness_ratio=None, lateral_ratio=None, floor_strain=None):
    """The meso material of ``law`` at one design point (``factors`` by name)."""
    lat = law.lateral or {}
    g = lat.get("shear_ratio", 0.1) if shear_ratio is None else shear_ratio
    c11 = lat.get("lateral_stiffness_ratio", 1.0) if lateral_stiffness_ratio is None \
        else lateral_stiffness_ratio
    lam = lat.get("lateral_ratio", 0.0) if lateral_ratio is None else lateral_ratio
    lam = float(np.clip(lam, -0.95 * np.sqrt(c11), 0.95 * np.sqrt(c11)))
    f = {k: float(v) for k, v in factors.items()}
    smax = law.validity["strain"]["max"]
    floor = 1e-3 * smax if floor_strain is None else floor_strain

    def pressure(e):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ValidityWarning)
            return law.stress(np.asarray(e, float), **f)

    def tangent(e):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ValidityWarning)
            return law.tangent(np.asarray(e, float), **f)

    return Material(pressure, tangent, lateral_stiffness_ratio=float(c11),
                    lateral_ratio=lam, shear_ratio=float(g), floor_strain=floor,
                    description={"kind": "law", "model": law.model, "factors": f})


#: the finite-strain model of a free tow blends its material's tension cut-off over
#: this width in Jt (``meso.finite.tension_band_pk1``): with the sharp cut-off Newton
#: cycles on the faces near Jt = 1 of a tow that spreads under the plate (measured on
#: the free-sided example design's tows: no convergence past 1 % strain)
TENSION_BAND = 2e-3


def meso_for_scene(scene: Scene, material, strains, *, cells_per_thickness=8,
                   finite=False, fem=False):
    """Build the quarter outline of ``scene``'s filaments, mesh it and compress it.

    ``material``: a :class:`~.material.Material` (the small-strain model,
    ``meso.solve.compress``), or with ``finite`` a finite-strain material such as
    ``law.transverse.TransverseMaterial`` (``meso.finite.compress_finite``, fibres
    along the tow). At finite strain a free tow carries the scene's coating belt,
    E_r h = ``coating.modulus`` × ``coating.thickness``, and its material's tension
    cut-off blended over ``TENSION_BAND``; in a die it carries none of either: in
    the uniaxial strain of a tow that fills the die the belt along the plate keeps
    its length and the belt along the walls shortens, so a tension-only belt is slack.
    With ``fem`` (finite strain) the same outline is meshed with linear triangles and
    its energy minimised (``meso.fem.compress_fem``), with the same belt and band.
    """
    press = _press(scene, material, finite, fem)
    model = build_model(scene)
    X = model.X
    centre = (0.0, 0.0) if model.quarter else (
        0.5 * (X[:, 0].max() + X[:, 0].min()), 0.5 * (X[:, 1].max() + X[:, 1].min()))
    t, dc = scene.tow, scene.contact_diameter      # the sections' outer extent
    die = scene.loading.lateral == "die"
    if die or t.shape == "rectangle":
        # in a die the tow is a rectangle between rigid walls: the continuum is the
        # rectangle of the die (walls at the filaments' initial extent), under the plate
        # a free rectangular tow: the rectangle that envelops its filaments (the
        # outline its Vf is measured on), its sides free
        if die and t.shape != "rectangle":
            raise CheckError(f"loading.lateral = 'die' with tow.shape = {t.shape!r}: the "
                             "meso model holds the whole side of a rectangular tow at the "
                             "die's wall, it has no wall contact for a tow that first "
                             "spreads into the die (use tow.shape = 'rectangle')")
        right = float(X[:, 0].max()) + dc / 2 - centre[0]
        top = float(X[:, 1].max()) + dc / 2 - centre[1]
        poly = np.array([[0.0, 0.0], [right, 0.0], [right, top], [0.0, top]])
        return press(poly, top / cells_per_thickness, strains, top=top,
                     **({"wall": right} if die else {}))
    if t.packing == "random" or t.filaments or scene.contact.law == "wavy":
        # a disordered packing's upper envelope is a staircase of single filaments: the
        # continuum is the ellipse that envelops it (where the tow's Vf is measured)
        poly = ellipse_outline(X, dc, centre)
    else:
        poly = quarter_outline(X, dc, centre)
    top = float(poly[:, 1].max())
    return press(poly, top / cells_per_thickness, strains, top=top)


def _press(scene, material, finite, fem=False):
    """``press(outline, size, strains, top=, wall=)``: the plate press of the chosen
    model on the outline meshed at ``size``."""
    if not finite:
        return lambda poly, size, strains, **where: compress(
            polygon_mesh(poly, size), material, strains, **where)
    if scene.loading.lateral == "die":
        belt, band = 0.0, 0.0
    else:
        belt, band = scene.coating.modulus * scene.coating.thickness, TENSION_BAND
    if fem:
        from .fem import compress_fem
        return lambda poly, size, strains, **where: compress_fem(
            *polygon_triangles(poly, size), material, strains, belt_stiffness=belt,
            tension_band=band, **where)
    from .finite import compress_finite
    return lambda poly, size, strains, **where: compress_finite(
        polygon_mesh(poly, size), material, strains, belt_stiffness=belt,
        tension_band=band, **where)


def point_count(points) -> int:
    """``--points K`` as the number K ≥ 1 (a :class:`CheckError` otherwise)."""
    try:
        k = int(points)
    except (TypeError, ValueError):
        raise CheckError(f"--points {points!r}: give 'held-out', 'all' or a number K") from None
    if k < 1:
        raise CheckError(f"--points {k}: K must be at least 1")
    return k


def select_points(law: Law, cube, points="held-out"):
    """Indices (into the stacked cube) and factor dicts of the points to check.

    Returns ``(stacked, names, chosen, held)``; each entry of ``chosen`` is
    ``(rows, factors)`` with the stacked rows of one design point (its packing
    replicates; one row without replicates)."""
    stacked, names = stack_points(cube)
    factors = np.stack([stacked[n].values.astype(float) for n in names], axis=1) \
        if names else np.zeros((stacked.sizes["point"], 0))
    status = stacked.status.values if "status" in stacked else np.ones(len(factors))
    usable = np.flatnonzero(status == 1)
    held = []
    for pt in law.held_out:
        if set(pt) != set(names):
            raise CheckError(f"the law's held-out points have factors {sorted(pt)}, the cube "
                             f"{sorted(names)}: not the cube the law was fitted on")
        v = np.array([pt[n] for n in names])
        hit = np.flatnonzero(np.all(np.isclose(factors, v, rtol=1e-9, atol=0), axis=1))
        if hit.size == 0:
            raise CheckError(f"held-out point {pt} is not in the cube: not the cube the law "
                             "was fitted on")
        held.append(int(hit[0]))
    # design points: rows with the same factor values are replicates of one point
    _, first, group = np.unique(factors, axis=0, return_index=True, return_inverse=True)
    group = np.asarray(group).ravel()
    held = [int(first[group[i]]) for i in held]
    if points == "held-out":
        chosen = held
    elif points == "all":
        chosen = sorted({int(first[group[i]]) for i in usable})
    else:
        chosen = held[:point_count(points)]
    ok = set(usable)
    out = []
    for i in chosen:
        rows = np.array([r for r in np.flatnonzero(group == group[i]) if r in ok], int)
        if rows.size:
            out.append((rows, {n: float(factors[i, j]) for j, n in enumerate(names)}))
    if not out:
        raise CheckError("no usable design point to check (the law holds out none, or they "
                         "failed in the sweep): use --points all")
    # held-out design points by their factor values, in the order of ``names``
    return stacked, names, out, {tuple(float(v) for v in factors[i]) for i in held}


def micro_mean(stacked, rows):
    """Mean plate force, mean width and force std [N/m, m, N/m] of replicate rows."""
    force = stacked.force.isel(point=rows).transpose("point", "strain").values
    width = stacked.width.isel(point=rows).transpose("point", "strain").values
    sd = force.std(axis=0, ddof=1) if len(rows) > 1 else np.full(force.shape[1], np.nan)
    return force.mean(axis=0), width.mean(axis=0), sd
