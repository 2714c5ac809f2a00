"""Tables of a law for forming codes: CSV (+ JSON sidecar), LS-DYNA, Abaqus; and readers.

Unit systems (consistent sets; strain is dimensionless in all):

=============  ======  ======  ======  ==============  ===============
name           length  time    mass    stress          density
=============  ======  ======  ======  ==============  ===============
``SI``         m       s       kg      Pa              kg/m^3
``mm-ms-kg``   mm      ms      kg      GPa             kg/mm^3
``mm-s-tonne`` mm      s       tonne   MPa             tonne/mm^3
=============  ======  ======  ======  ==============  ===============

Every export is evaluated at one design point per ``at`` dict; the factors must all be
given (``check_at``) and lie inside the law's ``validity`` unless ``extrapolate=True``
(then the header says so). The header of every file states the law, the design point,
the units, the cross-validated error, the validity and what the micro model behind the
law left out (rigid-disc contacts, waviness: from the law's provenance).

With ``band=True`` (the law has a ``scatter`` entry: the seed-to-seed relative
standard deviation of the pressure at each strain) the mean minus and plus one standard
deviation are written beside the mean: CSV columns ``stress_low`` and ``stress_high``,
two more ``*DEFINE_CURVE`` per design point in LS-DYNA, comment tables in Abaqus.

The writers are in :mod:`.csv`, :mod:`.lsdyna` and :mod:`.abaqus`; this module holds
what they share (the unit systems, ``check_at``, ``table``, the header lines) and
:func:`export`, which writes one format.
"""
from __future__ import annotations

import textwrap
import warnings

import numpy as np

from ..law import ValidityWarning
from ..validation import local_error_text

__all__ = ["UNITS", "DENSITY", "FIBRE_DENSITY", "ExportError", "check_at", "table",
           "scatter_band", "umat_constants", "write_csv", "read_csv", "read_csv_columns",
           "write_lsdyna", "read_lsdyna", "write_abaqus", "read_abaqus", "export",
           "umat_source", "FORMATS", "OPTIONS", "check_options"]

#: stress factor from Pa, and the unit names
UNITS = {"SI": (1.0, "Pa", "m, s, kg, N, Pa"),
         "mm-ms-kg": (1e-9, "GPa", "mm, ms, kg, kN, GPa"),
         "mm-s-tonne": (1e-6, "MPa", "mm, s, tonne, N, MPa")}

#: density factor from kg/m^3, and the unit name
DENSITY = {"SI": (1.0, "kg/m^3"), "mm-ms-kg": (1e-9, "kg/mm^3"),
           "mm-s-tonne": (1e-12, "tonne/mm^3")}

RIGID_DISC_NOTE = ("rigid-disc contacts: no fibre bending, expected far stiffer than a "
                   "dry tow")


class ExportError(ValueError):
    """An export that would write a wrong, NaN or misleading number: refused."""


def unit_system(name):
    if name not in UNITS:
        raise ExportError(f"unknown unit system {name!r}; choose one of {', '.join(UNITS)}")
    return UNITS[name]


def factor_names(law):
    """The factors a law knows (its validity's keys but strain), in the law's order."""
    return [k for k in law.validity if k != "strain"]


def check_at(law, at: dict, extrapolate=False, strain_max=None, defaults=None):
    """The factor values of one design point, checked: ``(at, notes)``.

    Refused (``ExportError``) unless every factor the law depends on is given
    (``defaults="middle"``: the middle of its fitted range, noted), every name is one
    of the law's factors, every value is a finite number inside the law's validity (and
    ``strain_max`` inside its strain range) — outside only with ``extrapolate=True``,
    noted. ``notes`` are lines for the file header.
    """
    known = factor_names(law)
    notes, out = [], {}
    for name, value in at.items():
        if name not in known:
            raise ExportError(f"unknown factor {name!r}; the law's factors are: "
                              + (", ".join(known) or "(none)"))
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ExportError(f"factor {name} = {value!r} is not a number") from None
        if not np.isfinite(v):
            raise ExportError(f"factor {name} = {value!r}: a finite number is needed")
        out[name] = v
    missing = [n for n in law.regressors.names if n not in out]
    if missing and defaults != "middle":
        ranges = "; ".join(f"{n} [{law.validity[n]['min']:g}, {law.validity[n]['max']:g}]"
                           for n in missing)
        raise ExportError(f"factor{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                          f"not given (fitted range{'s' if len(missing) > 1 else ''} "
                          f"{ranges}): give {'each' if len(missing) > 1 else 'it'} with "
                          "--at NAME=VALUE, or ask for the middle of the range with "
                          "--at-defaults middle")
    for name in missing:
        rng = law.validity[name]
        out[name] = 0.5 * (rng["min"] + rng["max"])
        notes.append(f"{name} not given: the middle of its fitted range, {out[name]:g}")
    for name, v in out.items():
        rng = law.validity[name]
        lo, hi = rng["min"], rng["max"]
        if v < lo - 1e-9 * abs(lo) or v > hi + 1e-9 * abs(hi):
            what = f"{name} = {v:g} is outside the law's validity [{lo:g}, {hi:g}]"
            if not extrapolate:
                raise ExportError(what + " (--extrapolate writes it anyway, marked)")
            notes.append("EXTRAPOLATED: " + what)
    if strain_max is not None:
        hi = law.validity["strain"]["max"]
        if not np.isfinite(strain_max) or strain_max <= 0:
            raise ExportError(f"strain_max = {strain_max!r}: a positive number is needed")
        if strain_max > hi * (1 + 1e-9):
            what = f"strain_max = {strain_max:g} is beyond the law's validity (0 to {hi:g})"
            if not extrapolate:
                raise ExportError(what + " (--extrapolate writes it anyway, marked)")
            notes.append("EXTRAPOLATED: " + what)
    ordered = {n: out[n] for n in known if n in out}
    return ordered, notes


def table(law, at: dict, strain_max=None, points=21):
    """(strain, pressure [Pa]) of the law at factor values ``at``."""
    if int(points) < 2:
        raise ExportError(f"points = {points}: a table needs at least 2")
    hi = law.validity["strain"]["max"] if strain_max is None else strain_max
    strain = np.linspace(0.0, hi, int(points))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)   # check_at decided already
        p = law.stress(strain, **at)
    if not np.all(np.isfinite(p)):
        raise ExportError(f"the law gives a non-finite pressure at {at}: refused")
    return strain, p


def scatter_band(law, strain):
    """Relative standard deviation of the pressure at ``strain`` from the law's
    ``scatter`` entry (linear in strain between its strains, held beyond them)."""
    sc = getattr(law, "scatter", None) or {}
    if not sc or "relative_std" not in sc or "strain" not in sc:
        raise ExportError("this law has no 'scatter' entry (seed-to-seed spread of the "
                          "pressure): --band needs a law fitted on a cube with replicates")
    e = np.asarray(sc["strain"], float)
    r = np.asarray([np.nan if v is None else v for v in sc["relative_std"]], float)
    if e.shape != r.shape or e.size == 0 or np.any(r < 0):
        raise ExportError("the law's 'scatter' entry is malformed: 'strain' and "
                          "'relative_std' must be equal-length lists of values >= 0")
    # strain 0 has no scatter (null): the band there is the first strain's
    keep = np.isfinite(r) & np.isfinite(e)
    if not keep.any():
        raise ExportError("the law's 'scatter' entry has no finite relative_std")
    e, r = e[keep], r[keep]
    order = np.argsort(e)
    return np.interp(strain, e[order], r[order])


def band_note(law):
    sc = getattr(law, "scatter", None) or {}
    return (f"band: mean -/+ one seed-to-seed standard deviation ({sc.get('replicates', '?')}"
            f" replicates; largest relative std {sc.get('max_relative_std', '?')})")


def _frac(v):
    return "unknown (diverged or not cross-validated)" if v is None else f"{v:.4g}"


def header_lines(law, at, units, notes=()):
    _, sname, system = unit_system(units)
    where = ", ".join(f"{k}={v:g}" for k, v in at.items()) or "(no factors)"
    lines = [f"multiscale_tow transverse-compression law: model {law.model} "
             f"({law.target}), at {where}",
             f"units: {system}; strain [1], pressure [{sname}] (compression positive)",
             f"cross-validated error: rms {_frac(law.cross_validation.get('rms_relative_error'))}"
             f", max {_frac(law.cross_validation.get('max_relative_error'))} (fractions)",
             "validity: " + "; ".join(f"{k} [{v['min']:g}, {v['max']:g}]"
                                      for k, v in law.validity.items())]
    local = local_error_text(law)
    if local:
        lines.insert(3, local)
    if not law.monotone:
        lines.append("WARNING: the law is not monotone on every fitted point")
    prov = law.provenance or {}
    if prov.get("contact_law") != "wavy":
        lines.append(RIGID_DISC_NOTE)
    wav = prov.get("waviness")
    if isinstance(wav, dict) and wav:
        lines.append("waviness: " + ", ".join(f"{k}={v}" for k, v in wav.items()))
    return lines + list(notes)


def wrap(lines, width=76):
    """Header lines wrapped to ``width`` characters."""
    return [w for ln in lines for w in textwrap.wrap(ln, width)]


#: every format of :func:`export`; the first three are tables of the law
FORMATS = ("csv", "lsdyna", "abaqus", "vumat", "umat-fs", "lsdyna-ti", "texgen")

#: the options each format takes beyond the design points, the units, ``extrapolate``
#: and ``defaults`` (``band`` and several design points: csv, lsdyna, abaqus as before)
OPTIONS = {"csv": ("strain_max", "points"), "lsdyna": ("strain_max", "points"),
           "abaqus": ("strain_max", "points"),
           "vumat": ("strain_max", "points", "axial_modulus", "shear_ratio",
                     "longitudinal_shear", "density"),
           "umat-fs": ("strain_max", "points", "axial_modulus", "shear_ratio",
                       "longitudinal_shear", "density"),
           "lsdyna-ti": ("strain_max", "points", "axial_modulus", "density"),
           "texgen": ("density", "textile", "voxels")}

#: the command-line flag of each option, for the messages
FLAGS = {"strain_max": "--strain-max", "points": "--points",
         "axial_modulus": "--axial-modulus", "shear_ratio": "--shear-ratio",
         "longitudinal_shear": "--longitudinal-shear", "density": "--density",
         "textile": "--textile", "voxels": "--voxels"}


def check_options(fmt, at_list, vary=None, band=False, **options):
    """Refuse (``ExportError``) a format that is not one of ``FORMATS``, an option
    (``OPTIONS``; None = not given) the format does not take, and for the forming
    formats ``band``, several design points where one is written (vumat, umat-fs,
    texgen) and a texgen export without a textile."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    for name, value in options.items():
        if value is not None and name not in OPTIONS[fmt]:
            takes = [f for f, opts in OPTIONS.items() if name in opts]
            raise ExportError(f"{FLAGS[name]} does not apply to --format {fmt} (only to "
                              f"{', '.join(takes)})")
    if fmt in FORMATS[:3]:
        return
    if band:
        raise ExportError(f"--band does not apply to --format {fmt}: the band is written "
                          "by csv, lsdyna and abaqus")
    if fmt != "lsdyna-ti" and (len(at_list) != 1 or vary is not None):
        raise ExportError(f"--format {fmt} writes one design point: give --at once and no "
                          "--vary (several points: one file per point)")
    if fmt == "texgen" and options.get("textile") is None:
        raise ExportError("--format texgen needs --textile FILE.tg3 (a TexGen model "
                          "saved by TexGen or pytexgen.SaveToXML)")


#: the formats that write a law carrying the material from periodic cells: the table of
#: its compaction law as it is, and the finite-strain subroutines of the material
CELL_MATERIAL_FORMATS = ("csv", "vumat", "umat-fs")


def export(law, fmt, path, at_list, units=None, strain_max=None, points=None, vary=None,
           band=False, extrapolate=False, defaults=None, axial_modulus=None,
           shear_ratio=None, longitudinal_shear=None, density=None, textile=None,
           voxels=None):
    """Write one export; ``at_list`` is a list of design points (several only for
    ``lsdyna`` and ``lsdyna-ti``, with ``vary``). ``points`` None: 21 points of a
    table (the material's own knots for vumat and umat-fs). The forming formats'
    options (``OPTIONS``) are in SI: ``axial_modulus``, ``longitudinal_shear`` [Pa],
    ``density`` [kg/m^3]; ``textile`` a pytexgen textile or a ``.tg3`` file, ``voxels``
    (nx, ny, nz). Returns the paths written."""
    options = dict(axial_modulus=axial_modulus, shear_ratio=shear_ratio,
                   longitudinal_shear=longitudinal_shear, density=density,
                   textile=textile, voxels=voxels)
    check_options(fmt, at_list, vary, band, strain_max=strain_max, points=points,
                  **options)
    if units is not None:
        unit_system(units)
    if law.transverse_material and fmt not in CELL_MATERIAL_FORMATS:
        raise ExportError(
            f"--format {fmt}: the law carries the material identified from periodic cells, "
            "a finite-strain material that " + " and ".join(CELL_MATERIAL_FORMATS[1:])
            + f" write; {fmt} writes a plate-compaction curve and its calibrated material, "
            "which the biaxial cells' compaction law is not (csv writes that law's "
            "table as it is)")
    if fmt in FORMATS[3:]:
        from .forming import export_forming
        return export_forming(law, fmt, path, at_list, units or "mm-s-tonne", strain_max,
                              points, vary, extrapolate, defaults, **options)
    points = 21 if points is None else points
    if fmt == "lsdyna":
        return write_lsdyna(law, path, at_list, units or "mm-s-tonne", strain_max, points,
                            vary=vary, band=band, extrapolate=extrapolate,
                            defaults=defaults)
    if len(at_list) != 1 or vary is not None:
        raise ExportError(f"--format {fmt} writes one design point: give --at once and no "
                          "--vary (several points: --format lsdyna, or one file per point)")
    if band:
        scatter_band(law, np.zeros(1))      # refuse before writing anything
    if fmt == "csv":
        return write_csv(law, path, at_list[0], units or "SI", strain_max, points,
                         band=band, extrapolate=extrapolate, defaults=defaults)
    return write_abaqus(law, path, at_list[0], units or "SI", strain_max, points,
                        band=band, extrapolate=extrapolate, defaults=defaults)


# the writers use the helpers above: imported once those are defined
from .abaqus import read_abaqus, umat_constants, umat_source, write_abaqus  # noqa: E402
from .csv import read_csv, read_csv_columns, write_csv  # noqa: E402
from .lsdyna import FIBRE_DENSITY, read_lsdyna, write_lsdyna  # noqa: E402
