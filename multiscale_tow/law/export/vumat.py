"""Abaqus decks of the finite-strain tow material (``law.transverse``): the constants of
``data/vumat_tow.f`` (Abaqus/Explicit) or ``data/umat_tow_fs.f`` (Abaqus/Standard) as a
``*USER MATERIAL`` block with ``*DEPVAR`` and ``*DENSITY``, and a one-element deck that
runs it: a unit cube (C3D8R in Explicit, C3D8 in Standard), ``*ORIENTATION`` with the
fibre along 1, compacted along 3 to the law's largest strain with a smooth amplitude.

The constants (``transverse.props``), in the unit system's stress unit:
``E1, GL, Vf0, K``, then ``K`` knots Jt (descending from 1), ``pc``, ``dpc/dJt``, ``mu``,
``dmu/dJt`` at the knots, and for a material with a shear stiffening (identified from
the cells' pure shear) ``nu`` last (NPROPS = 5 + 5K instead of 4 + 5K). E1, GL and mu are
stated assumptions in a material of a law (``TransverseMaterial.from_law``).

Run with ``abaqus job=<deck> user=vumat_tow.f`` (or ``umat_tow_fs.f``; the source is
copied beside the deck).
"""
from __future__ import annotations

import shutil
from pathlib import Path

from . import DENSITY, ExportError, check_at, header_lines as _header_lines, unit_system as _units
from . import wrap as _wrap
from .lsdyna import FIBRE_DENSITY
from ..transverse import TransverseMaterial, props

__all__ = ["write_vumat", "write_umat_fs", "material_lines", "subroutine_source",
           "read_constants"]

#: the state variables of both subroutines
STATE = ("lf fibre stretch", "Vf fibre volume fraction", "Jt transverse area ratio",
         "a1", "a2", "a3 (unit fibre direction)")
SOURCES = {"explicit": "vumat_tow.f", "standard": "umat_tow_fs.f"}


def subroutine_source(solver="explicit"):
    """Path of the shipped subroutine: ``vumat_tow.f`` or ``umat_tow_fs.f``."""
    return Path(__file__).resolve().parents[2] / "data" / SOURCES[solver]


def material_lines(material: TransverseMaterial, name, density, solver="explicit"):
    """The ``*MATERIAL`` block: ``*DENSITY``, ``*USER MATERIAL, CONSTANTS=n`` (8 a line,
    each line's labels in a comment above it) and ``*DEPVAR``."""
    values, labels = props(material)
    lines = [f"*MATERIAL, NAME={name}", "*DENSITY", f"{density:.12E},",
             f"** constants of {SOURCES[solver]} (stress [{material.stress_unit}])",
             f"*USER MATERIAL, CONSTANTS={len(values)}"]
    for k in range(0, len(values), 8):
        lines.append("** " + ", ".join(labels[k:k + 8]))
        lines.append(", ".join(f"{v:.17E}" for v in values[k:k + 8]))
    lines += ["*DEPVAR", str(len(STATE))]
    lines += [f"{i + 1}, SDV{i + 1}, {s}" for i, s in enumerate(STATE)]
    return lines


def _write(law, path, at, solver, units, density, name, strain, step_time, extrapolate,
           defaults, copy_source, material=None, **material_options):
    _, sname, _ = _units(units)                     # refuse an unknown system first
    at, notes = check_at(law, at, extrapolate, strain, defaults)
    if material is None:
        material = TransverseMaterial.from_law(law, at, units=units, extrapolate=extrapolate,
                                               **material_options)
    elif material_options:
        raise ExportError("material= is a built material: "
                          f"{', '.join(sorted(material_options))} would not be used")
    elif material.stress_unit != sname:
        raise ExportError(f"the material's stresses are in {material.stress_unit}, the "
                          f"unit system {units!r} needs {sname}: build it with units={units!r}")
    if density is None:
        density = FIBRE_DENSITY * material.vf0      # a dry tow: the fibres' mass
        notes = notes + [f"density: fibre {FIBRE_DENSITY:g} kg/m^3 x Vf0 "
                         f"{material.vf0:.4g}"]
    rho = float(density) * DENSITY[units][0]
    eps = float(strain if strain is not None else law.validity["strain"]["max"])
    head = _header_lines(law, at, units, list(notes) + list(material.notes))
    lines = ["*HEADING", f"** multiscale_tow tow material, one element, {solver}"]
    lines += ["** " + h for h in _wrap(head, 76)]
    lines += _cube(solver, name)
    lines += material_lines(material, name, rho, solver)
    lines += _step(solver, eps, step_time)
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    out = [path]
    if copy_source:
        src = subroutine_source(solver)
        target = path.with_name(src.name)
        shutil.copyfile(src, target)
        out.append(target)
    return out


def _cube(solver, name):
    nodes = [(1, 0, 0, 0), (2, 1, 0, 0), (3, 1, 1, 0), (4, 0, 1, 0),
             (5, 0, 0, 1), (6, 1, 0, 1), (7, 1, 1, 1), (8, 0, 1, 1)]
    etype = "C3D8R" if solver == "explicit" else "C3D8"
    return (["*NODE"] + [f"{n}, {x:.1f}, {y:.1f}, {z:.1f}" for n, x, y, z in nodes]
            + [f"*ELEMENT, TYPE={etype}, ELSET=TOW", "1, 1, 2, 3, 4, 5, 6, 7, 8",
               "*NSET, NSET=X0", "1, 4, 5, 8", "*NSET, NSET=Y0", "1, 2, 5, 6",
               "*NSET, NSET=Z0", "1, 2, 3, 4", "*NSET, NSET=TOP", "5, 6, 7, 8",
               "** the fibre along local 1 (global x)",
               "*ORIENTATION, NAME=FIBRE, SYSTEM=RECTANGULAR",
               "1.0, 0.0, 0.0, 0.0, 1.0, 0.0",
               f"*SOLID SECTION, ELSET=TOW, MATERIAL={name}, ORIENTATION=FIBRE", ","])


def _step(solver, eps, step_time):
    if solver == "explicit":
        proc = ["*STEP, NAME=COMPACTION", "*DYNAMIC, EXPLICIT", f", {step_time:.6E}"]
    else:
        proc = ["*STEP, NAME=COMPACTION, NLGEOM=YES, INC=1000", "*STATIC",
                f"{step_time / 50:.6E}, {step_time:.6E}, {step_time * 1e-6:.6E}, "
                f"{step_time / 10:.6E}"]
    return (["*AMPLITUDE, NAME=SMOOTH, DEFINITION=SMOOTH STEP",
             f"0.0, 0.0, {step_time:.6E}, 1.0"] + proc
            + ["*BOUNDARY", "X0, 1, 1", "Y0, 2, 2", "Z0, 3, 3",
               "*BOUNDARY, AMPLITUDE=SMOOTH", f"TOP, 3, 3, {-eps:.12E}",
               "*OUTPUT, FIELD, VARIABLE=PRESELECT", "*ELEMENT OUTPUT, ELSET=TOW",
               "S, LE, SDV", "*OUTPUT, HISTORY", "*ENERGY OUTPUT", "ALLIE, ALLKE, ALLWK",
               "*ELEMENT OUTPUT, ELSET=TOW", "S33, SDV3", "*END STEP"])


def write_vumat(law, path, at, units="mm-s-tonne", density=None, name="TOW",
                strain=None, step_time=1.0, extrapolate=False, defaults=None,
                copy_source=True, material=None, **material_options):
    """An Abaqus/Explicit deck of the tow material at the design point ``at``.

    ``density`` [kg/m^3] (default: fibre density x Vf0), ``strain`` the compaction
    (default the law's largest strain), ``step_time`` in the unit system's time unit;
    ``material_options`` go to ``TransverseMaterial.from_law`` (``shear_ratio``,
    ``axial_modulus`` [Pa], ``longitudinal_shear`` [Pa], ``points``). ``material``: a
    built ``TransverseMaterial`` in the unit system's stress unit (``from_cells``)
    written instead of ``from_law``'s (``law`` then gives the header, the validity
    and ``at``'s check). Returns the deck's path and, with ``copy_source``, that of
    ``vumat_tow.f`` copied beside it."""
    return _write(law, path, at, "explicit", units, density, name, strain, step_time,
                  extrapolate, defaults, copy_source, material, **material_options)


def write_umat_fs(law, path, at, units="mm-s-tonne", density=None, name="TOW",
                  strain=None, step_time=1.0, extrapolate=False, defaults=None,
                  copy_source=True, material=None, **material_options):
    """The same for Abaqus/Standard (``umat_tow_fs.f``, ``*STATIC``, NLGEOM)."""
    return _write(law, path, at, "standard", units, density, name, strain, step_time,
                  extrapolate, defaults, copy_source, material, **material_options)


def read_constants(path):
    """``{"constants": [...], "depvar": n}`` of the ``*USER MATERIAL`` and ``*DEPVAR``
    blocks of a deck written here."""
    out, section = {"constants": []}, None
    for ln in Path(path).read_text().splitlines():
        if ln.startswith("**"):
            continue
        if ln.startswith("*"):
            section = ln.split(",")[0].upper()
            continue
        if section == "*USER MATERIAL":
            out["constants"] += [float(v) for v in ln.split(",") if v.strip()]
        elif section == "*DEPVAR" and "depvar" not in out:
            out["depvar"] = int(ln.split(",")[0])
    return out
