"""Tables of a law for forming codes: CSV (+ JSON sidecar), LS-DYNA, Abaqus; and readers.

Unit systems (consistent sets; strain is dimensionless in all):

=============  ======  ======  ======  ==============
name           length  time    mass    stress
=============  ======  ======  ======  ==============
``SI``         m       s       kg      Pa
``mm-ms-kg``   mm      ms      kg      GPa
``mm-s-tonne`` mm      s       tonne   MPa
=============  ======  ======  ======  ==============

LS-DYNA: ``*DEFINE_CURVE_TITLE`` (card 1 ``LCID SIDR SFA SFO OFFA OFFO DATTYP LCINT`` in
10-character fields, then abscissa/ordinate pairs in 20-character fields: strain and
pressure, compression positive, as ``*MAT_057`` expects); with several factor values,
one curve per value and a ``*DEFINE_TABLE_2D`` (card 1 ``TBID SFA OFFA``, then
``VALUE CURVEID`` pairs in 20-character fields) over them; optionally a ``*MAT_057``
(LOW_DENSITY_FOAM) card set referring to the curve or table.

Abaqus: ``*MATERIAL`` with ``*HYPERFOAM, N=..., TEST DATA INPUT`` and
``*UNIAXIAL TEST DATA`` (nominal stress, nominal strain; compression negative), and the
law's constants as ``*USER MATERIAL, CONSTANTS=n`` (8 per line) with ``*DEPVAR``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["UNITS", "table", "write_csv", "read_csv", "write_lsdyna", "read_lsdyna",
           "write_abaqus", "read_abaqus", "export"]

#: stress factor from Pa, and the unit names
UNITS = {"SI": (1.0, "Pa", "m, s, kg, N, Pa"),
         "mm-ms-kg": (1e-9, "GPa", "mm, ms, kg, kN, GPa"),
         "mm-s-tonne": (1e-6, "MPa", "mm, s, tonne, N, MPa")}


def _units(name):
    if name not in UNITS:
        raise ValueError(f"unknown unit system {name!r}; choose one of {', '.join(UNITS)}")
    return UNITS[name]


def table(law, at: dict, strain_max=None, points=21):
    """(strain, pressure [Pa]) of the law at factor values ``at``."""
    hi = law.validity["strain"]["max"] if strain_max is None else strain_max
    strain = np.linspace(0.0, hi, points)
    return strain, law.stress(strain, **at)


def _header_lines(law, at, units):
    _, sname, system = _units(units)
    where = ", ".join(f"{k}={v:g}" for k, v in at.items()) or "(no factors)"
    return [f"multiscale_tow transverse-compression law: model {law.model} "
            f"({law.target}), at {where}",
            f"units: {system}; strain [1], pressure [{sname}] (compression positive)",
            f"cross-validated error: rms {law.cross_validation.get('rms_relative_error')}, "
            f"max {law.cross_validation.get('max_relative_error')} (fractions)"]


# -- CSV -------------------------------------------------------------------------------
def write_csv(law, path, at, units="SI", strain_max=None, points=21):
    scale, sname, system = _units(units)
    strain, p = table(law, at, strain_max, points)
    path = Path(path)
    lines = ["# " + h for h in _header_lines(law, at, units)]
    lines.append(f"strain [1],pressure [{sname}]")
    lines += [f"{float(e)!r},{float(v * scale)!r}" for e, v in zip(strain, p)]
    path.write_text("\n".join(lines) + "\n")
    side = path.with_suffix(path.suffix + ".json")
    side.write_text(json.dumps({"law_model": law.model, "target": law.target, "at": at,
                                "units": {"strain": "1", "pressure": sname,
                                          "system": system},
                                "cross_validation": law.cross_validation,
                                "validity": law.validity, "provenance": law.provenance},
                               indent=2))
    return [path, side]


def read_csv(path):
    rows = [ln for ln in Path(path).read_text().splitlines() if ln and not ln.startswith("#")]
    header = rows[0]
    data = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    return header, data[:, 0], data[:, 1]


# -- LS-DYNA -----------------------------------------------------------------------------
def _f10(v):
    if isinstance(v, (int, np.integer)):
        return f"{int(v):>10d}"
    s = f"{v:10.4g}"
    return s if len(s) == 10 else f"{v:10.3E}"


def _e20(v):
    return f"{v:20.12E}"


def _curve(lcid, title, strain, stress):
    out = ["*DEFINE_CURVE_TITLE", title[:80],
           "$#    lcid      sidr       sfa       sfo      offa      offo    dattyp     lcint",
           "".join(_f10(v) for v in (lcid, 0, 1.0, 1.0, 0.0, 0.0, 0, 0)),
           "$#                a1                  o1"]
    out += [_e20(e) + _e20(p) for e, p in zip(strain, stress)]
    return out


def write_lsdyna(law, path, at_list, units="mm-s-tonne", strain_max=None, points=21,
                 vary=None, mat057=True, first_id=1000, density=1.8e-9, modulus=None):
    """One curve (one factor set) or a *DEFINE_TABLE_2D over ``vary`` (several sets)."""
    scale, sname, system = _units(units)
    lines = ["*KEYWORD"] + ["$ " + h[:78] for h in _wrap(_header_lines(law, at_list[0], units))]
    ids = []
    curves = []
    for k, at in enumerate(at_list):
        strain, p = table(law, at, strain_max, points)
        lcid = first_id + 1 + k
        ids.append(lcid)
        # no commas: LS-DYNA reads a card line with a comma as free format
        title = "tow compression " + " ".join(f"{a}={v:g}" for a, v in at.items())
        curves += _curve(lcid, title, strain, p * scale)
    ref = ids[0]
    if len(at_list) > 1:
        if vary is None:
            raise ValueError("several factor sets: say which factor the table varies")
        tbid = first_id
        lines += ["*DEFINE_TABLE_2D_TITLE", f"tow compression vs {vary}"[:80],
                  "$#    tbid       sfa      offa", "".join(_f10(v) for v in (tbid, 1.0, 0.0)),
                  "$#             value             curveid"]
        lines += [_e20(at[vary]) + f"{lcid:>20d}" for at, lcid in zip(at_list, ids)]
        ref = tbid
    lines += curves
    if mat057:
        e_young = modulus if modulus is not None else float(
            law.tangent(0.0 + 1e-6, **at_list[0]))
        lines += ["*MAT_LOW_DENSITY_FOAM_TITLE", "tow (multiscale_tow law)",
                  "$#     mid        ro         e      lcid        tc        hu      beta      damp",
                  "".join(_f10(v) for v in (1, density, e_young * scale, ref, 1e20, 1.0,
                                            0.0, 0.05)),
                  "$#   shape      fail    bvflag        ed     beta1      kcon       ref",
                  "".join(_f10(v) for v in (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))]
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
                         "e": float(card[20:30]), "lcid": int(float(card[30:40]))})
        i += 1
    return {"curves": curves, "tables": tables, "materials": mats}


def _skip_comments(lines, i):
    while lines[i].startswith("$"):
        i += 1
    return i


# -- Abaqus ------------------------------------------------------------------------------
def write_abaqus(law, path, at, units="SI", strain_max=None, points=21, name="TOW",
                 order=2):
    scale, sname, system = _units(units)
    strain, p = table(law, at, strain_max, points)
    lines = ["** " + h for h in _header_lines(law, at, units)]
    lines += [f"*MATERIAL, NAME={name}",
              f"*HYPERFOAM, N={order}, TEST DATA INPUT, POISSON=0.0",
              "*UNIAXIAL TEST DATA",
              "** nominal stress, nominal strain (compression negative)"]
    lines += [f"{-v * scale:.12E}, {-e:.12E}" for e, v in zip(strain[1:], p[1:])]
    consts = _constants(law, at)
    lines += [f"** user-material constants: model {law.model}; "
              "log parameters at the factors, then the factors, in this order: "
              + ", ".join(["param"] * (len(consts) - len(at)) + list(at)),
              f"*USER MATERIAL, CONSTANTS={len(consts)}"]
    for k in range(0, len(consts), 8):
        lines.append(", ".join(f"{c:.12E}" for c in consts[k:k + 8]))
    lines += ["*DEPVAR", "1"]
    Path(path).write_text("\n".join(lines) + "\n")
    return [Path(path)]


def _constants(law, at):
    from .fit import SPLINE
    if law.model == SPLINE:
        strain = law.knots
        vals = np.log(law.stress(strain, **at))
    else:
        X = law.regressors.matrix(at, 1)
        vals = (X @ law.coefficients.T)[0]
    return list(map(float, vals)) + [float(v) for v in at.values()]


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


def export(law, fmt, path, at_list, units=None, strain_max=None, points=21, vary=None):
    if fmt == "csv":
        return write_csv(law, path, at_list[0], units or "SI", strain_max, points)
    if fmt == "lsdyna":
        return write_lsdyna(law, path, at_list, units or "mm-s-tonne", strain_max, points,
                            vary=vary)
    if fmt == "abaqus":
        return write_abaqus(law, path, at_list[0], units or "SI", strain_max, points)
    raise ValueError(f"unknown format {fmt!r}; choose csv, lsdyna or abaqus")
