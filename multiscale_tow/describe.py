"""What a multiscale_tow file holds, in words: the ``describe`` command's text.

``describe(path)`` reads a law JSON, a result cube, a check result or a micro result
and returns its description; the ``describe_*`` functions describe one loaded object.
A file that is none of these is ``Refused``.
"""
from __future__ import annotations

from pathlib import Path

from .io import Refused, load_law, open_netcdf

__all__ = ["describe", "describe_cube", "describe_law", "describe_check", "describe_micro",
           "fit_counts", "percent"]


def describe(path):
    """The description of the file at ``path`` (law, cube, check or micro result), or
    ``Refused`` where it is none of them."""
    p = Path(path)
    if not p.is_file():
        raise Refused(f"{path}: no such file")
    with open(p, "rb") as fh:
        start = fh.read(64).lstrip()
    if start[:1] == b"{":
        return describe_law(load_law(p), p)
    ds = open_netcdf(p, "multiscale_tow file (law JSON, cube, check or micro netCDF)")
    if "force_meso" in ds or "max_relative_force_error" in ds.attrs:
        return describe_check(ds, p)
    if "force" in ds and ("design_fingerprint" in ds.attrs or "design" in ds.attrs):
        return describe_cube(ds, p)
    if "force" in ds and "scene" in ds.attrs:
        return describe_micro(ds, p)
    raise Refused(f"{path} is a netCDF file but not one multiscale_tow writes "
                  "(no sweep, check or micro attributes)")


def _variables(ds):
    out = []
    for name, var in ds.data_vars.items():
        unit = var.attrs.get("units", "")
        out.append(f"  {name} [{unit or '-'}] ({', '.join(var.dims)}): "
                   f"{var.attrs.get('long_name', '')}".rstrip(": "))
    return out


def describe_cube(ds, path=""):
    """A sweep cube in words: design, factors, points done/failed, variables."""
    import numpy as np
    from .law.data import stack_points
    stacked, names = stack_points(ds)
    lines = [f"{path}: result cube ({ds.attrs.get('title', 'multiscale_tow sweep')})",
             f"source: {ds.attrs.get('source', '?')}; history: {ds.attrs.get('history', '?')}",
             f"design: {ds.attrs.get('design_kind', '?')}, fingerprint "
             f"{ds.attrs.get('design_fingerprint', '?')}, {stacked.sizes['point']} points"]
    for n in names:
        vals = np.unique(stacked[n].values)
        unit = ds[n].attrs.get("units", "") if n in ds else ""
        shown = ", ".join(f"{v:g}" if vals.dtype.kind in "fiub" else repr(str(v))
                          for v in vals[:8]) + (", ..." if vals.size > 8 else "")
        lines.append(f"  factor {n}{f' [{unit}]' if unit else ''}: {vals.size} values "
                     f"({shown})")
    status = stacked.status.values.ravel() if "status" in stacked else None
    done = int(ds.attrs.get("points_done", -1))
    failed = int(ds.attrs.get("points_failed", -1))
    not_run = int(ds.attrs.get("points_not_run", -1))
    if status is not None:
        done, failed, not_run = (int((status == 1).sum()), int((status == 2).sum()),
                                 int((status == 0).sum()))
    text = str(ds.attrs.get("design", "")).strip().splitlines()
    if text:
        lines.append("design file:")
        lines += [f"  | {ln}" for ln in text[:40]]
        if len(text) > 40:
            lines.append(f"  | ... ({len(text) - 40} more lines)")
    lines.append(f"points: {done} done, {failed} failed, {not_run} not run")
    if "error_message" in stacked and failed:
        for k, msg in enumerate(stacked.error_message.values.ravel()):
            if msg:
                lines.append(f"  point {k} failed: {str(msg).splitlines()[0]}")
    strain = ds.strain.values
    lines.append(f"strain: {strain.size} values, {strain.min():g} to {strain.max():g}")
    lines.append("variables:")
    return "\n".join(lines + _variables(ds))


def describe_law(law, path=""):
    """A law in words: model, target, validity, CV, scatter, provenance, schema."""
    import json
    d = json.loads(Path(path).read_text()) if path else law.to_dict()
    cv = law.cross_validation or {}
    lines = [f"{path}: law (schema_version {d.get('schema_version', 'none: written before 1')})",
             f"model: {law.model} ({d.get('formula', '')}); target: {law.target}",
             "validity: " + "; ".join(f"{k} [{v['min']:g}, {v['max']:g}]"
                                      for k, v in law.validity.items()),
             f"factors the law depends on: {', '.join(law.regressors.names) or '(none)'}",
             f"cross-validation ({cv.get('scheme', '?')}): rms "
             f"{percent(cv.get('rms_relative_error'))}, max {percent(cv.get('max_relative_error'))}"]
    for name, sc in (cv.get("all_models") or {}).items():
        lines.append(f"  {name:<12} rms {percent(sc.get('rms_relative_error')):>10} "
                     f"max {percent(sc.get('max_relative_error')):>10} pointwise worst "
                     f"{percent(sc.get('pointwise_worst')):>10} median "
                     f"{percent(sc.get('pointwise_median')):>10} "
                     f"max {percent(sc.get('pointwise_max')):>10}")
    from .law.validation import local_error_text
    local = local_error_text(law)
    if local:
        lines.append("  " + local)
    if law.excluded:
        lines.append("points: " + fit_counts(law))
    if support_text(law):
        lines.append("support: " + support_text(law))
    sc = getattr(law, "scatter", None) or d.get("scatter")
    if sc:
        lines.append(f"scatter: {sc.get('replicates', '?')} replicates, largest relative "
                     f"std {sc.get('max_relative_std', '?')}")
    else:
        lines.append("scatter: none (no replicates in the cube)")
    lines.append(f"monotone: {law.monotone}")
    from .law.cell_material import material_text
    if material_text(law):
        lines.append(material_text(law))
    prov = law.provenance or {}
    if prov.get("contact_law") != "wavy":
        lines.append("contacts: rigid-disc contacts: no fibre bending, expected far "
                     "stiffer than a dry tow")
    lines.append("provenance:")
    for k, v in prov.items():
        text = str(v).splitlines()
        lines.append(f"  {k}: {text[0] if text else ''}"
                     + (f" ... ({len(text)} lines)" if len(text) > 1 else ""))
    return "\n".join(lines)


def _check_pct(attrs, key):
    """A check attribute as a percentage, or why it has none (a failed meso solve)."""
    v = _finite(attrs.get(key))
    if v is not None:
        return percent(v)
    return "not measured (a meso solve failed)" if attrs.get("meso_failed") else "none"


def describe_check(ds, path=""):
    """A check result in words: its errors per point and overall."""
    from .meso.check import identification_text, summary_table
    a = ds.attrs
    lines = [f"{path}: continuum check ({a.get('title', '')})",
             f"law: {a.get('law_model', '?')} ({a.get('law_target', '?')}); points "
             f"{a.get('points', '?')}, {a.get('points_checked', '?')} checked, "
             f"{a.get('meso_failed', '?')} meso solve(s) failed",
             f"max relative force error: {_check_pct(a, 'max_relative_force_error')}; "
             f"mean relative L2 force error: "
             f"{_check_pct(a, 'mean_relative_l2_force_error')}; max width error: "
             f"{_check_pct(a, 'max_width_error')}"]
    sem = _finite(a.get("max_micro_standard_error"))
    if sem is not None:
        lines.append(f"standard error of the replicate-mean micro force: {percent(sem)} of "
                     "its peak (the reference's noise)")
    ident = identification_text(ds) if "material_factor" in ds else ""
    if ident:
        lines.append(f"meso material: {ident}")
    if "material" in a:
        lines.append(f"meso material: {a['material']}, in {a.get('meso_model', '?')}; "
                     f"held out: {a.get('held_out_points', '?')}; compared to strain "
                     f"{a.get('strain_max_checked', float('nan')):.4g} "
                     f"({a.get('strain_limit', '')})")
    try:
        lines.append(summary_table(ds))
    except (KeyError, AttributeError, ValueError):
        pass
    lines.append("variables:")
    return "\n".join(lines + _variables(ds))


def describe_micro(ds, path=""):
    """A micro result in words: its status, strains and variables."""
    a = ds.attrs
    lines = [f"{path}: micro result ({a.get('source', '')})",
             f"status: {a.get('status', '?')}: {a.get('message', '')}",
             f"strain: {ds.strain.size} values to {float(ds.strain.max()):g}",
             "variables:"]
    return "\n".join(lines + _variables(ds))


def _finite(v):
    import numpy as np
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def support_text(law):
    """What the fitted points support and need, in one line (``law.support``), or ''."""
    sp = getattr(law, "support", None) or {}
    if not sp:
        return ""
    n, k = sp["fitted_design_points"], sp["coefficients"]
    text = f"{n} fitted design points, {k} coefficients per regression"
    if sp.get("saturated"):
        from .law.fit import POINTS_PER_COEFFICIENT
        text += (f" (fewer than {POINTS_PER_COEFFICIENT} points per coefficient of all "
                 f"factors: {', '.join(sp['factors_dropped']) or 'none'} dropped)")
    rep = sp.get("replicates") or {}
    if rep:
        text += (f"; reference standard error 5 % needs {rep['replicates_needed']} "
                 f"replicates (has {rep['replicates']}; std/mean {rep['median_relative_std']:.3g} "
                 f"at strain {rep['at_strain']:g})")
    pts = sp.get("design_points") or {}
    need = pts.get("design_points_needed")
    if pts.get("cv_pointwise_median") is not None:
        if need is not None and need <= n:
            text += "; CV pointwise median within 5 % at these design points"
        elif need is not None:
            text += f"; CV pointwise median 5 % needs ~{need} design points"
        else:
            text += ("; CV pointwise median 5 % needs a better law (its misfit on the "
                     f"fitted points, {percent(pts.get('fitted_misfit'))}, is above 5 %)")
    return text + f"; all factors need {pts.get('design_points_for_all_factors', '?')}"


def fit_counts(law, exclude_unstable=False, include_irreproducible=False):
    """"N fitted, M held out, K excluded (...)": the design points of a law, counted."""
    ex = law.excluded
    points, used = int(ex.get("points", 0)), int(ex.get("used", 0))
    # rows of the cube (a design point has one per packing replicate); law.held_out
    # lists design points: its rows are counted by the fit where it says so
    reps = int((getattr(law, "scatter", None) or {}).get("replicates", 0) or 0)
    if isinstance(ex.get("held_out"), int):
        held = ex["held_out"]
    else:
        held = len(law.held_out) * (reps if reps >= 2 else 1)
    why = [f"{ex.get('failed', 0)} failed", f"{ex.get('not_run', 0)} not run",
           f"{ex.get('not_converged', 0)} not converged"]
    if not include_irreproducible:
        why.append(f"{ex.get('irreproducible', 0)} not reproducible")
    if exclude_unstable:
        why.append(f"{ex.get('unstable', 0)} with an indefinite tangent")
    unit = "curves" if reps >= 2 else "points"
    text = (f"{used - held} fitted, {held} held out, {points - used} excluded "
            f"({', '.join(why)}) of {points} {unit}")
    if reps >= 2:
        n_held = ex.get("held_out_design_points", len(law.held_out))
        text += (f" ({reps} packing replicates per design point; "
                 f"{n_held} design points held out)")
    if not exclude_unstable and ex.get("unstable", 0):
        text += f"; {ex['unstable']} fitted with an indefinite tangent"
    if include_irreproducible and ex.get("irreproducible", 0):
        text += f"; {ex['irreproducible']} not reproducible kept"
    if "irreproducible_design_points" in ex:
        # an ensemble's flag is its design point's: the replicate mean is tested
        text += (f"; sensitivity: {ex['irreproducible_design_points']} design points "
                 "whose replicate mean a rerun moves beyond its standard error, "
                 f"{ex.get('packings_above_spread_limit', 0)} packings above 1 % (kept)")
    return text


def percent(v):
    """A fraction as a percentage with two decimals; None (a diverged fit) as "diverged"."""
    return "diverged" if v is None else f"{100 * v:.2f} %"
