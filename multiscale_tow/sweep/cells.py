"""The periodic-cell tests of a tow design: the ``[cells]`` table of a design file.

A design with a ``[cells]`` table asks ``multiscale-tow run`` to identify the transverse
material from periodic cells of its own physics, beside the tow sweep: three cell
designs (:func:`cell_designs`), each a grid over the fibre modulus and the fibre volume
fraction Vf0 with packing replicates, on one deformation path:

* ``biaxial`` (to ``biaxial_strain``): the material's compaction pc(Jt);
* ``uniaxial`` (to ``strain``): its shear modulus μ(Jt);
* ``shear`` (pure shear at constant area, to ``strain``): μ(1) and the stiffening ν.

Each cell is a square periodic box of about ``filaments`` filaments at the base scene's
Vf0, with the base scene's fibre, contact law and solver, no belt, no walls and no
plates. The material (``law.cell_material.fit_material``) is written as the run's
``material.json`` and checked, alone, on every point of the tow cube.

Keys (all optional; ``[cells]`` alone takes the defaults):

=====================  ============================================================
``filaments``           filaments per cell (default 250)
``replicates``          packing seeds per grid point (default 3)
``fiber_modulus``       levels [Pa] (default: the tow design's ``fiber_modulus``
                        levels or range ends, else the base scene's value ± 20 %)
``volume_fraction``     Vf0 levels (default: the base scene's Vf0 ± 0.05)
``strain``              uniaxial and pure-shear cells' final strain (default: the tow
                        design's ``loading.final_strain``, so that the material's
                        validity, Jt down to 1 − strain, covers its tows)
``increments``          their increments (default: 1 % steps)
``biaxial_strain``      the biaxial cells' final strain (default: the first 0.01
                        above 1 − √(1 − strain), so that their Jt reaches as far)
``biaxial_increments``  its increments (default: 1 % steps)
``shear_degree``        degree of μ(Jt) − μ(1) in 1 − Jt (default 2)
=====================  ============================================================

>>> from multiscale_tow.sweep import Design
>>> d = Design.default()
>>> tests = CellTests.from_table({"replicates": 2}, d)
>>> designs = cell_designs(d, tests)
>>> sorted(designs), designs["biaxial"].base.loading.path, designs["shear"].replicates
(['biaxial', 'shear', 'uniaxial'], 'biaxial', 2)
>>> designs["uniaxial"].factors
(('fiber_modulus', (200000000000.0, 300000000000.0)), ('tow.volume_fraction', (0.45, 0.55)))
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

__all__ = ["CellTests", "cell_designs", "PATHS"]

#: the cell paths the material is identified from, in the order they are run
PATHS = ("biaxial", "uniaxial", "shear")


def _error(msg):
    from .design import DesignError
    return DesignError(msg)


@dataclass(frozen=True)
class CellTests:
    """What a design's ``[cells]`` table asks for (see the module's table); the fields
    without a default follow the tow design (:meth:`from_table`)."""
    fiber_modulus: tuple
    volume_fraction: tuple
    strain: float
    increments: int
    biaxial_strain: float
    biaxial_increments: int
    filaments: int = 250
    replicates: int = 3
    shear_degree: int = 2

    @classmethod
    def from_table(cls, table, design) -> "CellTests":
        """The tests of a ``[cells]`` table (a dict) of ``design``; a
        :class:`~.design.DesignError` names a bad key or value."""
        if not isinstance(table, dict):
            raise _error("cells must be a table ([cells])")
        allowed = [f.name for f in fields(cls)]
        unknown = sorted(set(table) - set(allowed))
        if unknown:
            raise _error(f"unknown key cells.{unknown[0]}; allowed: {', '.join(allowed)}")
        base = design.base
        kw = {}
        for key in ("filaments", "replicates", "increments", "biaxial_increments",
                    "shear_degree"):
            if key in table:
                v = table[key]
                low = {"filaments": 10, "shear_degree": 1}.get(key, 1)
                if isinstance(v, bool) or not isinstance(v, int) or v < low:
                    raise _error(f"cells.{key} = {v!r}: an integer of at least {low}")
                kw[key] = v
        for key in ("strain", "biaxial_strain"):
            if key in table:
                v = table[key]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 0.6:
                    raise _error(f"cells.{key} = {v!r}: a strain between 0 and 0.6")
                kw[key] = float(v)
        strain = kw.setdefault("strain", float(base.loading.final_strain))
        kw.setdefault("increments", max(1, round(strain / 0.01)))
        biaxial = kw.setdefault("biaxial_strain",
                                math.floor((1 - math.sqrt(1 - strain)) * 100 + 1) / 100)
        kw.setdefault("biaxial_increments", max(1, round(biaxial / 0.01)))
        kw["fiber_modulus"] = _levels(table, "fiber_modulus", _design_levels(
            design, "fiber_modulus", (0.8 * base.fiber.modulus, 1.2 * base.fiber.modulus)),
            positive=True)
        vf = base.tow.volume_fraction
        kw["volume_fraction"] = _levels(table, "volume_fraction", _design_levels(
            design, "tow.volume_fraction", (vf - 0.05, vf + 0.05)), fraction=True)
        return cls(**kw)


def _design_levels(design, name, default):
    for n, spec in design.factors:
        if n == name:
            return tuple(float(v) for v in (spec if design.kind == "grid" else spec[:2]))
    return tuple(float(v) for v in default)


def _levels(table, key, default, positive=False, fraction=False):
    if key not in table:
        return default
    v = table[key]
    if (not isinstance(v, list) or not v
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
        raise _error(f"cells.{key} = {v!r}: a non-empty list of numbers")
    v = tuple(float(x) for x in v)
    if positive and min(v) <= 0:
        raise _error(f"cells.{key} = {list(v)!r}: levels must be > 0 [Pa]")
    if fraction and not all(0.1 <= x <= 0.75 for x in v):
        raise _error(f"cells.{key} = {list(v)!r}: fibre volume fractions from 0.1 to 0.75")
    if len(set(v)) != len(v):
        raise _error(f"cells.{key} = {list(v)!r}: the levels must differ")
    return tuple(sorted(v))


def cell_designs(design, tests: CellTests) -> dict:
    """The three cell designs of ``design`` (:data:`PATHS` → :class:`~.design.Design`)."""
    from .design import Design
    base = design.base
    d = base.tow.fiber_diameter
    vf = base.tow.volume_fraction
    half = math.sqrt(tests.filaments * math.pi * d * d / 4 / vf) / 2
    out = {}
    for path in PATHS:
        strain, inc = ((tests.biaxial_strain, tests.biaxial_increments) if path == "biaxial"
                       else (tests.strain, tests.increments))
        scene = base.replace({
            "tow.semi_axes": [half, half], "tow.shape": "rectangle", "tow.symmetry": "full",
            "tow.packing": "random", "tow.filaments": "", "coating.thickness": 0.0,
            "contact.plate_friction": 0.0,
            "loading.lateral": "periodic", "loading.path": path,
            "loading.final_strain": strain, "loading.increments": inc})
        text = (f'# periodic cells on the {path} path, from the [cells] table of a tow '
                f'design\nkind = "grid"\nreplicates = {tests.replicates}\n'
                + ("\n" + scene.to_toml()).replace("\n[", "\n[base.")
                + "\n[factors]\n"
                + f"fiber_modulus = [{', '.join(repr(v) for v in tests.fiber_modulus)}]\n"
                + f'"tow.volume_fraction" = '
                  f'[{", ".join(repr(v) for v in tests.volume_fraction)}]\n')
        out[path] = Design.from_toml_text(text)
    return out
