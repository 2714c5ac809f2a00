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

LS-DYNA: ``*DEFINE_CURVE_TITLE`` (card 1 ``LCID SIDR SFA SFO OFFA OFFO DATTYP LCINT`` in
10-character fields, then abscissa/ordinate pairs in 20-character fields: strain and
pressure, compression positive, as ``*MAT_057`` expects) and a ``*MAT_057``
(LOW_DENSITY_FOAM) per design point. ``*MAT_057``'s LCID is a *curve* of nominal stress
against strain; where the keyword manual allows a table there, the table's values are
strain rates, not design factors. So several design points (``--at`` several times,
``--vary NAME``) give one curve and one material per point (MID 1, 2, ... in ascending
order of the varied factor), never a ``*DEFINE_TABLE_2D`` over a design factor.
RO is the carbon-fibre density (1800 kg/m^3) converted to the unit system; E is the
largest slope of the curve (LS-DYNA uses E in tension and for the time step and the
contact stiffness); TC, the tension cut-off, is 1e-3 of the curve's largest stress (a
dry tow carries no transverse tension).

Abaqus: two materials. ``*MATERIAL, NAME=<name>_HYPERFOAM`` with
``*HYPERFOAM, N=..., TEST DATA INPUT, POISSON=0.0`` and ``*UNIAXIAL TEST DATA`` (nominal
stress, nominal strain; compression negative; Poisson 0: uniaxial stress is uniaxial
strain), and ``*MATERIAL, NAME=<name>_UMAT`` with the self-contained constants of the
shipped UMAT (``multiscale_tow/data/umat_tow.f``) as ``*USER MATERIAL, CONSTANTS=n``
(8 per line) and ``*DEPVAR`` (1: the compressive strain). The constants, one by one
(see ``umat_constants`` and ``docs/exports.md``):

==========  ==================================================================
PROPS(1)    model code: 1 power, 2 exponential, 3 toll, 4 spline
PROPS(2)    EL: modulus of the other direct components (uncoupled, linear)
PROPS(3)    G: shear modulus of every shear component (engineering strain)
power       PROPS(4) A [stress], PROPS(5) n: p = A eps^n
exponential PROPS(4) A [stress], PROPS(5) B: p = A (exp(B eps) - 1)
toll        PROPS(4) kE [stress], PROPS(5) n, PROPS(6) Vf0:
            p = kE Vf0^n ((1 - eps)^-n - 1)
spline      PROPS(4) K (knots, the first at eps = 0), PROPS(5:4+K) knots,
            PROPS(5+K:4+2K) p at the knots [stress], PROPS(5+2K:4+3K) dp/deps at
            the knots [stress]: cubic Hermite (the law's PCHIP) between knots
==========  ==================================================================

Here eps = -(STRAN(2) + DSTRAN(2)) is the compressive strain along material direction 2
(the tow's thickness, the micro model's plate direction) and STRESS(2) = -p(eps),
DDSDDE(2,2) = dp/deps; in tension (eps <= 0) STRESS(2) = 0 and DDSDDE(2,2) = the law's
slope at 0+ where finite (else 1e-3 EL); beyond eps = 0.95 it asks for a cut-back.

With ``band=True`` (the law has a ``scatter`` entry: the seed-to-seed relative
standard deviation of the pressure at each strain) the mean minus and plus one standard
deviation are written beside the mean: CSV columns ``stress_low`` and ``stress_high``,
two more ``*DEFINE_CURVE`` per design point in LS-DYNA, comment tables in Abaqus.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["UNITS", "DENSITY", "FIBRE_DENSITY", "ExportError", "check_at", "table",
           "scatter_band", "umat_constants", "write_csv", "read_csv", "read_csv_columns",
           "write_lsdyna", "read_lsdyna", "write_abaqus", "read_abaqus", "export",
           "umat_source"]

#: stress factor from Pa, and the unit names
UNITS = {"SI": (1.0, "Pa", "m, s, kg, N, Pa"),
         "mm-ms-kg": (1e-9, "GPa", "mm, ms, kg, kN, GPa"),
         "mm-s-tonne": (1e-6, "MPa", "mm, s, tonne, N, MPa")}

#: density factor from kg/m^3, and the unit name
DENSITY = {"SI": (1.0, "kg/m^3"), "mm-ms-kg": (1e-9, "kg/mm^3"),
           "mm-s-tonne": (1e-12, "tonne/mm^3")}

#: carbon-fibre density [kg/m^3], the default RO of *MAT_057
FIBRE_DENSITY = 1800.0

#: *MAT_057's tension cut-off TC as a fraction of the curve's largest stress (a dry tow
#: carries no transverse tension; TC = 0 would read as LS-DYNA's default, 1e20)
TENSION_CUTOFF = 1e-3

RIGID_DISC_NOTE = ("rigid-disc contacts: no fibre bending, expected far stiffer than a "
                   "dry tow")


class ExportError(ValueError):
    """An export that would write a wrong, NaN or misleading number: refused."""


def _units(name):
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
    import warnings
    from .fit import ValidityWarning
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


def _band_note(law):
    sc = getattr(law, "scatter", None) or {}
    return (f"band: mean -/+ one seed-to-seed standard deviation ({sc.get('replicates', '?')}"
            f" replicates; largest relative std {sc.get('max_relative_std', '?')})")


def _frac(v):
    return "unknown (diverged or not cross-validated)" if v is None else f"{v:.4g}"


def _header_lines(law, at, units, notes=()):
    _, sname, system = _units(units)
    where = ", ".join(f"{k}={v:g}" for k, v in at.items()) or "(no factors)"
    lines = [f"multiscale_tow transverse-compression law: model {law.model} "
             f"({law.target}), at {where}",
             f"units: {system}; strain [1], pressure [{sname}] (compression positive)",
             f"cross-validated error: rms {_frac(law.cross_validation.get('rms_relative_error'))}"
             f", max {_frac(law.cross_validation.get('max_relative_error'))} (fractions)",
             "validity: " + "; ".join(f"{k} [{v['min']:g}, {v['max']:g}]"
                                      for k, v in law.validity.items())]
    from .fit import local_error_text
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


# -- CSV -------------------------------------------------------------------------------
def write_csv(law, path, at, units="SI", strain_max=None, points=21, band=False,
              extrapolate=False, defaults=None):
    """CSV table (``strain``, ``pressure``; with ``band`` also ``stress_low`` and
    ``stress_high``) and a JSON sidecar ``<path>.json`` with the header's facts."""
    scale, sname, system = _units(units)
    at, notes = check_at(law, at, extrapolate, strain_max, defaults)
    strain, p = table(law, at, strain_max, points)
    cols = [strain, p * scale]
    names = ["strain [1]", f"pressure [{sname}]"]
    if band:
        r = scatter_band(law, strain)
        cols += [p * (1 - r) * scale, p * (1 + r) * scale]
        names += [f"stress_low [{sname}]", f"stress_high [{sname}]"]
        notes = notes + [_band_note(law)]
    header = _header_lines(law, at, units, notes)
    path = Path(path)
    lines = ["# " + h for h in header]
    lines.append(",".join(names))
    lines += [",".join(repr(float(c[i])) for c in cols) for i in range(len(strain))]
    side = path.with_suffix(path.suffix + ".json")
    side_text = json.dumps({"law_model": law.model, "target": law.target, "at": at,
                            "units": {"strain": "1", "pressure": sname, "system": system},
                            "columns": names, "header": header,
                            "cross_validation": law.cross_validation,
                            "validity": law.validity, "provenance": law.provenance,
                            "scatter": getattr(law, "scatter", None) if band else None},
                           indent=2)
    path.write_text("\n".join(lines) + "\n")
    side.write_text(side_text)
    return [path, side]


def read_csv(path):
    """(header line, strain, pressure) of a CSV written by ``write_csv``."""
    rows = [ln for ln in Path(path).read_text().splitlines() if ln and not ln.startswith("#")]
    header = rows[0]
    data = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    return header, data[:, 0], data[:, 1]


def read_csv_columns(path):
    """{column name without its unit: values} of a CSV written by ``write_csv``."""
    rows = [ln for ln in Path(path).read_text().splitlines() if ln and not ln.startswith("#")]
    names = [c.split(" [")[0] for c in rows[0].split(",")]
    data = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    return {n: data[:, j] for j, n in enumerate(names)}


# -- LS-DYNA -----------------------------------------------------------------------------
def _f10(v):
    if isinstance(v, (int, np.integer)):
        return f"{int(v):>10d}"
    import re
    for prec in range(9, 0, -1):    # the most digits that fit the 10-character field
        for s in (f"{float(v):.{prec}g}", f"{float(v):.{prec - 1}E}"):
            s = re.sub(r"[eE]([+-])0*(\d)", r"E\1\2", s)    # 6.70820E-4
            if len(s) <= 10:
                return f"{s:>10}"
    return f"{v:10.3E}"


def _e20(v):
    return f"{v:20.12E}"


def _curve(lcid, title, strain, stress):
    out = ["*DEFINE_CURVE_TITLE", title[:80],
           "$#    lcid      sidr       sfa       sfo      offa      offo    dattyp     lcint",
           "".join(_f10(v) for v in (lcid, 0, 1.0, 1.0, 0.0, 0.0, 0, 0)),
           "$#                a1                  o1"]
    out += [_e20(e) + _e20(p) for e, p in zip(strain, stress)]
    return out


def _design_points(law, at_list, vary, extrapolate, strain_max, defaults=None):
    """Checked design points, in ascending order of ``vary``; their header notes."""
    if not at_list:
        raise ExportError("no design point given")
    checked = [check_at(law, at, extrapolate, strain_max, defaults) for at in at_list]
    if len(checked) == 1:
        if vary is not None:
            raise ExportError(f"--vary {vary} needs several design points (--at given "
                              "once): give --at once per value of the varied factor")
        return checked
    if vary is None:
        raise ExportError("several design points (--at given more than once): say which "
                          "factor they vary with --vary NAME")
    if vary not in factor_names(law):
        raise ExportError(f"--vary {vary!r} is not a factor of the law; its factors are: "
                          + ", ".join(factor_names(law)))
    for at, _ in checked:
        if vary not in at:
            raise ExportError(f"--vary {vary}: every --at must give {vary}")
    values = [at[vary] for at, _ in checked]
    if len(set(values)) != len(values):
        raise ExportError(f"--vary {vary}: the design points repeat a value of {vary} "
                          f"({', '.join(f'{v:g}' for v in values)})")
    return sorted(checked, key=lambda c: c[0][vary])


def write_lsdyna(law, path, at_list, units="mm-s-tonne", strain_max=None, points=21,
                 vary=None, mat057=True, first_id=1000, density=FIBRE_DENSITY,
                 modulus=None, band=False, extrapolate=False, defaults=None):
    """One ``*DEFINE_CURVE`` and one ``*MAT_057`` per design point (ascending in
    ``vary``); ``density`` [kg/m^3] and ``modulus`` [Pa] in SI, converted here."""
    scale, sname, system = _units(units)
    rho_scale, rho_name = DENSITY[units]
    checked = _design_points(law, at_list, vary, extrapolate, strain_max, defaults)
    n = len(checked)
    notes = [nt for _, nts in checked for nt in nts]
    notes = list(dict.fromkeys(notes))
    if n > 1:
        notes.append(f"one curve and one *MAT_057 per design point, ascending in {vary} "
                     "(MAT_057's LCID is a stress-strain curve; a table there would be "
                     "read as strain rates, so no *DEFINE_TABLE_2D is written)")
    notes.append(f"RO = {density:g} kg/m^3 (carbon fibre) = {density * rho_scale:g} "
                 f"{rho_name}; E = the curve's largest slope; TC (tension cut-off) = "
                 f"{TENSION_CUTOFF:g} x the curve's largest stress: a dry tow carries "
                 "no transverse tension")
    if band:
        notes.append(_band_note(law) + f": curves {first_id + 1 + n}.. (low) and "
                     f"{first_id + 1 + 2 * n}.. (high), not used by a material; set "
                     "LCID to one of them to bracket the result")
    if n > 1:
        notes += [f"MID {1 + k}, LCID {first_id + 1 + k}: {vary}={at[vary]:g}"
                  for k, (at, _) in enumerate(checked)]
    head = _header_lines(law, checked[0][0], units, notes)
    if n > 1:
        common = [k for k in checked[0][0] if k != vary]
        head[0] = (f"multiscale_tow transverse-compression law: model {law.model} "
                   f"({law.target}), {n} design points over {vary}, at "
                   + (", ".join(f"{k}={checked[0][0][k]:g}" for k in common) or "-"))
    lines = ["*KEYWORD"] + ["$ " + h[:78] for h in _wrap(head)]
    curves, mats = [], []
    for k, (at, _) in enumerate(checked):
        strain, p = table(law, at, strain_max, points)
        lcid = first_id + 1 + k
        # no commas: LS-DYNA reads a card line with a comma as free format
        where = " ".join(f"{a}={v:g}" for a, v in at.items())
        curves += _curve(lcid, "tow compression " + where, strain, p * scale)
        if band:
            r = scatter_band(law, strain)
            curves += _curve(lcid + n, "tow compression mean-1std " + where, strain,
                             p * (1 - r) * scale)
            curves += _curve(lcid + 2 * n, "tow compression mean+1std " + where, strain,
                             p * (1 + r) * scale)
        if mat057:
            if modulus is not None:
                e_young = float(modulus)
            else:
                import warnings
                from .fit import ValidityWarning
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", ValidityWarning)
                    slopes = law.tangent(strain[1:], **at)
                e_young = float(max(np.max(slopes), p[-1] / strain[-1]))
            if not np.isfinite(e_young) or e_young <= 0:
                raise ExportError(f"no finite positive modulus for *MAT_057 at {where}")
            mats += ["*MAT_LOW_DENSITY_FOAM_TITLE", f"tow {where}"[:80],
                     "$#     mid        ro         e      lcid        tc        hu      beta"
                     "      damp",
                     "".join(_f10(v) for v in (1 + k, density * rho_scale, e_young * scale,
                                               lcid, TENSION_CUTOFF * float(np.max(p)) * scale,
                                               1.0, 0.0, 0.05)),
                     "$#   shape      fail    bvflag        ed     beta1      kcon       ref",
                     "".join(_f10(v) for v in (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))]
    lines += curves + mats
    lines.append("*END")
    Path(path).write_text("\n".join(lines) + "\n")
    return [Path(path)]


def _wrap(lines, width=76):
    import textwrap
    return [w for ln in lines for w in textwrap.wrap(ln, width)]


def read_lsdyna(path):
    """Parse the cards this module writes: {lcid: (strain, stress)}, tables, materials."""
    lines = [ln.rstrip("\n") for ln in Path(path).read_text().splitlines()]
    curves, tables, mats = {}, {}, []
    i = 0
    while i < len(lines):
        ln = lines[i]
        if ln.startswith("*DEFINE_CURVE"):
            i += 1 + ln.endswith("_TITLE")
            i = _skip_comments(lines, i)
            card = lines[i]
            lcid = int(card[0:10])
            i += 1
            xs, ys = [], []
            while i < len(lines) and not lines[i].startswith("*"):
                if not lines[i].startswith("$"):
                    xs.append(float(lines[i][0:20]))
                    ys.append(float(lines[i][20:40]))
                i += 1
            curves[lcid] = (np.array(xs), np.array(ys))
            continue
        if ln.startswith("*DEFINE_TABLE_2D"):
            i += 1 + ln.endswith("_TITLE")
            i = _skip_comments(lines, i)
            tbid = int(lines[i][0:10])
            i += 1
            rows = []
            while i < len(lines) and not lines[i].startswith("*"):
                if not lines[i].startswith("$"):
                    rows.append((float(lines[i][0:20]), int(lines[i][20:40])))
                i += 1
            tables[tbid] = rows
            continue
        if ln.startswith("*MAT_LOW_DENSITY_FOAM"):
            i += 1 + ln.endswith("_TITLE")
            i = _skip_comments(lines, i)
            card = lines[i]
            mats.append({"mid": int(card[0:10]), "ro": float(card[10:20]),
                         "e": float(card[20:30]), "lcid": int(float(card[30:40])),
                         "tc": float(card[40:50])})
        i += 1
    return {"curves": curves, "tables": tables, "materials": mats}


def _skip_comments(lines, i):
    while lines[i].startswith("$"):
        i += 1
    return i


# -- Abaqus ------------------------------------------------------------------------------
def write_abaqus(law, path, at, units="SI", strain_max=None, points=21, name="TOW",
                 order=2, band=False, extrapolate=False, defaults=None):
    """Two materials: ``<name>_HYPERFOAM`` (test data) and ``<name>_UMAT`` (the
    constants of ``multiscale_tow/data/umat_tow.f``, see ``umat_constants``)."""
    scale, sname, system = _units(units)
    at, notes = check_at(law, at, extrapolate, strain_max, defaults)
    strain, p = table(law, at, strain_max, points)
    consts, labels = umat_constants(law, at, units)
    if band:
        notes = notes + [_band_note(law) + ": comment table after the test data"]
    lines = ["** " + h for h in _wrap(_header_lines(law, at, units, notes), 76)]
    lines += [f"*MATERIAL, NAME={name}_HYPERFOAM",
              f"*HYPERFOAM, N={order}, TEST DATA INPUT, POISSON=0.0",
              "*UNIAXIAL TEST DATA",
              "** nominal stress, nominal strain (compression negative)"]
    lines += [f"{-v * scale:.12E}, {-e:.12E}" for e, v in zip(strain[1:], p[1:])]
    if band:
        r = scatter_band(law, strain)
        lines += ["** band (not read by Abaqus): strain, stress_low, stress_high "
                  f"[{sname}] (compression positive)"]
        lines += [f"** {e:.12E}, {v * (1 - q) * scale:.12E}, {v * (1 + q) * scale:.12E}"
                  for e, v, q in zip(strain, p, r)]
    lines += [f"*MATERIAL, NAME={name}_UMAT",
              f"** constants of multiscale_tow/data/umat_tow.f ({sname}): "
              + ", ".join(labels)]
    lines += ["** " + w for w in _wrap(["the UMAT: eps = -E22 (direction 2 = the tow's "
                                         "thickness); S22 = -p(eps), DDSDDE(2,2) = "
                                         "dp/deps; other direct components EL, shear G, "
                                         "uncoupled; no stress in tension"], 76)]
    lines.append(f"*USER MATERIAL, CONSTANTS={len(consts)}")
    for k in range(0, len(consts), 8):
        lines.append(", ".join(f"{c:.17E}" for c in consts[k:k + 8]))
    lines += ["*DEPVAR", "1"]
    Path(path).write_text("\n".join(lines) + "\n")
    return [Path(path)]


#: the UMAT's model codes; a monotone spline is a spline there (its values at the knots)
MODEL_CODES = {"power": 1, "exponential": 2, "toll": 3, "spline": 4, "monotone_spline": 4}


def umat_constants(law, at, units="SI"):
    """The UMAT's constants at one design point, self-contained: ``(values, labels)``.

    ``[code, EL, G, ...]`` then the model's parameters at the factors ``at``
    (stress-like ones in the unit system's stress unit):

    * power (code 1): ``A, n`` (p = A eps^n);
    * exponential (2): ``A, B`` (p = A (exp(B eps) - 1));
    * toll (3): ``kE, n, Vf0`` (p = kE Vf0^n ((1 - eps)^-n - 1));
    * spline (4): ``K``, the ``K`` knots (the first 0), ``p`` at the knots, ``dp/deps``
      at the knots: the cubic Hermite curve through them is the law's PCHIP.

    ``EL`` (the other direct components) is ``lateral_stiffness_ratio`` (law.lateral,
    default 1) times the secant modulus p(eps_max)/eps_max at the end of the validity;
    ``G`` (every shear component) ``shear_ratio`` (default 0.1, the meso model's) times
    the same secant: the meso model's stated assumptions, not measured by compression.
    """
    import warnings
    from scipy.interpolate import PchipInterpolator
    from .fit import SPLINES, ValidityWarning, MESO_SHEAR_RATIO, knot_values
    scale, _, _ = _units(units)
    emax = float(law.validity["strain"]["max"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        secant = float(law.stress(emax, **at)) / emax
    if not np.isfinite(secant) or secant <= 0:
        raise ExportError(f"the law's secant modulus at strain {emax:g} is {secant!r}: "
                          "no UMAT constants")
    lat = law.lateral or {}
    el = float(lat.get("lateral_stiffness_ratio", 1.0)) * secant * scale
    g = float(lat.get("shear_ratio", MESO_SHEAR_RATIO)) * secant * scale
    head = [float(MODEL_CODES[law.model]), el, g]
    labels = ["model code", "EL", "G"]
    if law.model in SPLINES:
        logp = (law.regressors.matrix(at, 1) @ law.coefficients.T)[0]
        knots = np.concatenate([[0.0], np.asarray(law.knots, float)])
        vals = np.concatenate([[0.0], knot_values(law, logp)])
        curve = PchipInterpolator(knots, vals)
        slopes = np.concatenate([curve.c[2], [float(curve(knots[-1], nu=1))]])
        k = len(knots)
        body = [float(k)] + list(knots) + list(vals * scale) + list(slopes * scale)
        labels += ["K"] + [f"knot {i + 1}" for i in range(k)] + \
            [f"p {i + 1}" for i in range(k)] + [f"dp/deps {i + 1}" for i in range(k)]
    else:
        theta = law._theta(1, at)[0]
        if law.model == "toll":
            vf0 = float(law._vf0(1, at)[0])
            if not np.isfinite(vf0) or not 0 < vf0 < 1:
                raise ExportError(f"the toll law has no initial volume fraction at {at} "
                                  f"(Vf0 = {vf0!r}): no UMAT constants")
            body = [theta[0] * scale, theta[1], vf0]
            labels += ["kE", "n", "Vf0"]
        else:
            body = [theta[0] * scale, theta[1]]
            labels += ["A", "n"] if law.model == "power" else ["A", "B"]
    return [float(v) for v in head + body], labels


def umat_source():
    """Path of the shipped Fortran UMAT (fixed form, ``INCLUDE 'ABA_PARAM.INC'``)."""
    return Path(__file__).resolve().parents[1] / "data" / "umat_tow.f"


def read_abaqus(path):
    """Parse what ``write_abaqus`` writes: test data (stress, strain) and constants."""
    lines = Path(path).read_text().splitlines()
    out = {"keywords": [], "uniaxial": [], "constants": []}
    section = None
    for ln in lines:
        if ln.startswith("**"):
            continue
        if ln.startswith("*"):
            out["keywords"].append(ln)
            section = ln.split(",")[0].upper()
            continue
        vals = [float(v) for v in ln.split(",") if v.strip()]
        if section == "*UNIAXIAL TEST DATA":
            out["uniaxial"].append(vals)
        elif section == "*USER MATERIAL":
            out["constants"] += vals
        elif section == "*DEPVAR":
            out["depvar"] = int(vals[0])
    out["uniaxial"] = np.array(out["uniaxial"])
    return out


def export(law, fmt, path, at_list, units=None, strain_max=None, points=21, vary=None,
           band=False, extrapolate=False, defaults=None):
    """Write one export; ``at_list`` is a list of design points (several only for
    ``lsdyna``, with ``vary``)."""
    if fmt not in ("csv", "lsdyna", "abaqus"):
        raise ExportError(f"unknown format {fmt!r}; choose csv, lsdyna or abaqus")
    if units is not None:
        _units(units)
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
