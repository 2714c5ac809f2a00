"""Figures of a micro result (the paper's Figs. 4, 5 and 6), written as PNG files.

matplotlib is imported only when a plot is asked for.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["micro_figures", "cross_section", "force_curve", "coating_curve", "law_figures",
           "band_figure", "check_figures"]


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _positive(p):
    """``p`` with the values a log axis cannot show (≤ 0, the unloaded reference) as NaN."""
    p = np.array(p, dtype=float)
    p[~(p > 0)] = np.nan
    return p


def _strain_axis(ax, vf0):
    """A top axis of the transverse strain of a tow compressed in a die from Vf0:
    Vf = Vf0 / (1 − strain). ``vf0``: the points' Vf0; where they differ by more than
    2 % one strain axis would misread some of them, and the x label says so instead."""
    vf0 = np.asarray(vf0, float).ravel()
    lo, hi, mid = float(np.min(vf0)), float(np.max(vf0)), float(np.median(vf0))
    if hi - lo > 0.02 * mid:
        ax.set_xlabel(f"{ax.get_xlabel()}\n(Vf0 {lo:.3g}–{hi:.3g} by point: "
                      "strain = 1 − Vf0 / Vf)")
        return None

    def to_strain(vf):
        with np.errstate(divide="ignore", invalid="ignore"):
            return 100 * (1 - mid / np.asarray(vf, float))

    def to_vf(e):
        with np.errstate(divide="ignore", invalid="ignore"):
            return mid / (1 - np.asarray(e, float) / 100)
    top = ax.secondary_xaxis("top", functions=(to_strain, to_vf))
    top.set_xlabel(f"transverse strain [%] (Vf = {mid:.3g} / (1 − strain))", fontsize=8)
    top.tick_params(labelsize=8)
    return top


def _replicate_curves(data):
    """Per design point of a prepared cube (``law.data.Data``): its rows, its factors,
    its Vf per strain (Vf0 / ((1 − strain) W/W0), the replicates' mean) and the
    replicates' mean, min and max pressure per strain."""
    group = data.group if data.group is not None else np.arange(len(data.p))
    out = []
    for g in np.unique(group):
        rows = np.flatnonzero(group == g)
        fac = {n: float(data.factors[rows[0], j]) for j, n in enumerate(data.names)}
        vf = np.mean(data.vf0[rows, None] / ((1 - data.strain) * data.width_ratio[rows]),
                     axis=0)
        p = data.p[rows].copy()
        p[:, data.strain <= 0] = np.nan           # the unloaded reference: round-off
        out.append({"rows": rows, "factors": fac, "vf": vf, "vf0": float(np.mean(data.vf0[rows])),
                    "width_ratio": np.mean(data.width_ratio[rows], axis=0),
                    "mean": p.mean(axis=0), "min": p.min(axis=0), "max": p.max(axis=0)})
    return out


def _law_vf(point, strain, dense):
    """The Vf of a design point at the strains ``dense`` (its width ratio interpolated)."""
    return point["vf0"] / ((1 - dense) * np.interp(dense, strain, point["width_ratio"]))


def force_curve(ds, ax):
    ok = ds.converged.values == 1
    ax.plot(100 * ds.strain.values[ok], ds.force.values[ok] / 1e3, "o-", ms=3)
    ax.set_xlabel("transverse strain [%]")
    ax.set_ylabel("compressive force [kN/m]")
    ax.set_title("Fig. 5: plate force, full tow")
    ax.grid(alpha=0.3)


def coating_curve(ds, ax):
    ok = ds.converged.values == 1
    ax.plot(100 * ds.strain.values[ok], ds.max_coating_stress.values[ok] / 1e6, "o-",
            ms=3, color="C3")
    ax.set_xlabel("transverse strain [%]")
    ax.set_ylabel("max coating stress [MPa]")
    ax.set_title("Fig. 6: coating stress")
    ax.grid(alpha=0.3)


def cross_section(ds, ax, model, strain=0.043):
    """Reference (grey) and deformed filaments with the coating belt (red), coloured by
    their rearrangement: the distance from where a uniform compression would have put
    them, in diameters."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle
    um = 1e6                                   # lengths drawn in µm
    d = model.d * um
    ok = np.flatnonzero(ds.converged.values == 1)
    n = ok[np.argmin(np.abs(ds.strain.values[ok] - strain))]
    x = np.stack([ds.x.values[n], ds.y.values[n]], axis=1) * um
    X = model.X * um
    e = float(ds.strain.values[n])
    yc = 0.0 if model.quarter else 0.5 * (X[:, 1].max() + X[:, 1].min())
    affine = np.column_stack([X[:, 0], yc + (X[:, 1] - yc) * (1 - e)])
    moved = np.linalg.norm(x - affine, axis=1) / d
    ax.add_collection(PatchCollection([Circle(p, d / 2) for p in X], fc="none",
                                      ec="0.7", lw=0.3))
    coll = PatchCollection([Circle(p, d / 2) for p in x], cmap="viridis", alpha=0.8,
                           lw=0.2, ec="k")
    coll.set_array(moved)
    ax.add_collection(coll)
    ax.figure.colorbar(coll, ax=ax, shrink=0.8, pad=0.01,
                       label="moved vs uniform [d]")
    rods = model.rods
    if rods.size:
        a, b = x[rods.i], rods.sj * x[rods.j]
        for p, q in zip(a, b):
            ax.plot([p[0], q[0]], [p[1], q[1]], color="C3", lw=1.2)
    top = (float(ds.thickness.values[n]) * um / 2 if model.quarter
           else float(x[:, 1].max() + d / 2))
    ax.axhline(top, color="k", lw=1.5)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x [µm]")
    ax.set_ylabel("y [µm]")
    ax.set_title(f"Fig. 4: cross-section at {100 * ds.strain.values[n]:.2f} % strain "
                 "(grey: initial; colour: distance from a uniform compression)")


def micro_figures(ds, model, outdir) -> list[Path]:
    """Write fig4_cross_section.png (needs positions), fig5_force.png, fig6_coating.png."""
    plt = _plt()
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written = []
    if "x" in ds:
        aspect = np.ptp(model.X[:, 0]) / max(np.ptp(model.X[:, 1]), model.d)
        fig, ax = plt.subplots(figsize=(12, max(2.5, 12 / aspect + 1)))
        cross_section(ds, ax, model)
        fig.tight_layout()
        written.append(outdir / "fig4_cross_section.png")
        fig.savefig(written[-1], dpi=150)
        plt.close(fig)
    for name, fn in (("fig5_force.png", force_curve), ("fig6_coating.png", coating_curve)):
        fig, ax = plt.subplots(figsize=(5, 3.6))
        fn(ds, ax)
        fig.tight_layout()
        written.append(outdir / name)
        fig.savefig(written[-1], dpi=150)
        plt.close(fig)
    return written


def law_figures(law, cube, outdir) -> list[Path]:
    """fit_curves.png (law vs cube per design point) and fit_cv.png (CV error per model)."""
    from .law.data import prepare
    plt = _plt()
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    data = prepare(cube, law.target)
    out = [outdir / "fit_curves.png"]
    _fit_curves_figure(plt, law, data, out[0])
    out.append(outdir / "fit_cv.png")
    _fit_cv_figure(plt, law, out[1])
    return out


def _fit_curves_figure(plt, law, data, path):
    """fit_curves.png: per design point the micro pressure (dots, min–max band with
    replicates) and the law (line) against Vf, log pressure."""
    held = [tuple(h.values()) for h in law.held_out]
    points = _replicate_curves(data)
    reps = max(len(pt["rows"]) for pt in points)
    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    dense = np.linspace(0, data.strain.max(), 100)
    for i, pt in enumerate(points):
        _fit_curve(ax, law, data, pt, tuple(pt["factors"].values()) in held,
                   plt.get_cmap("tab20")(i % 20), reps, dense)
    ax.set_yscale("log")
    ax.set_xlabel("fibre volume fraction Vf")
    ax.set_ylabel(f"{law.target} [kPa]")
    _strain_axis(ax, [pt["vf0"] for pt in points])
    what = (f"micro: mean of {reps} replicates (dots), min–max (band)" if reps > 1
            else "micro (dots)")
    ax.set_title(f"law '{law.model}' (lines) against {what};\n"
                 f"{len(points)} design points, open squares: held out", fontsize=9)
    ax.grid(alpha=0.3)
    ax.grid(alpha=0.1, which="minor")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def _fit_curve(ax, law, data, pt, is_held, color, reps, dense):
    """One design point of fit_curves.png: its band, its dots and the law's line."""
    import warnings
    from .law.law import ValidityWarning
    if reps > 1:
        ax.fill_between(pt["vf"], _positive(pt["min"]) / 1e3, _positive(pt["max"]) / 1e3,
                        color=color, alpha=0.15, lw=0)
    ax.plot(pt["vf"], _positive(pt["mean"]) / 1e3, "s" if is_held else "o", ms=3,
            color=color, mfc="none" if is_held else color)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        ax.plot(_law_vf(pt, data.strain, dense),
                _positive(law.stress(dense, **pt["factors"])) / 1e3, "-", lw=0.9,
                color=color)


def _fit_cv_figure(plt, law, path):
    """fit_cv.png: the cross-validated RMS and max error per model (bars) and, where the
    scores have them, the pointwise held-out error against strain."""
    scores = law.cross_validation["all_models"]
    local = {n: sc.get("local") for n, sc in scores.items() if sc.get("local")}
    if local:
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    else:
        fig, ax = plt.subplots(figsize=(5, 3.5))
    _cv_bars(ax, law.cross_validation["all_models"])
    if local:
        _local_error_panel(ax2, local, law.model)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def _cv_bars(ax, all_models):
    """The held-out RMS and max error of each model, in % of the peak."""
    names = list(all_models)
    rms = [all_models[n]["rms_relative_error"] for n in names]
    mx = [all_models[n]["max_relative_error"] for n in names]
    xs = np.arange(len(names))
    ax.bar(xs - 0.2, [100 * (v if v is not None else np.nan) for v in rms], 0.4, label="RMS")
    ax.bar(xs + 0.2, [100 * (v if v is not None else np.nan) for v in mx], 0.4, label="max")
    ax.set_xticks(xs, [n + ("\n(diverged)" if r is None else "") for n, r in zip(names, rms)],
                  rotation=20, ha="right")
    ax.set_ylabel("cross-validated error [% of the peak]")
    ax.set_title("held-out error per model, relative to each curve's peak")
    ax.legend()
    ax.grid(alpha=0.3, axis="y")


def _local_error_panel(ax2, local, model):
    """The pointwise error: what a table read at a given strain (Vf) is off by, the
    median per model (the chosen one ``model`` bold) and the held-out means' standard
    error where the scores give it."""
    for i, (n, loc) in enumerate(local.items()):
        med = np.array([np.nan if v is None else v for v in loc["median"]], float)
        ax2.plot(100 * np.asarray(loc["strain"]), 100 * med, "-o", ms=2.5, color=f"C{i}",
                 lw=2.2 if n == model else 1.0,
                 label=n + (" (chosen)" if n == model else ""))
    se = next((loc.get("mean_standard_error") for loc in local.values()
               if loc.get("mean_standard_error")), None)
    if se:
        loc = next(iter(local.values()))
        ax2.plot(100 * np.asarray(loc["strain"]),
                 100 * np.array([np.nan if v is None else v for v in se], float), "k--",
                 lw=1.0, label="the held-out means' standard error")
    ax2.set_yscale("log")
    ax2.set_xlabel("transverse strain [%]")
    ax2.set_ylabel("|p_law − p_micro| / p_micro [%] (median)")
    ax2.set_title("pointwise held-out error")
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(fontsize=7)


def band_figure(law, cube, outdir, panels=4) -> Path:
    """law_band.png: at up to ``panels`` design points, against Vf (log pressure), the
    replicates' mean and min–max band, the law (line) and its seed-to-seed band, law ×
    (1 ∓ relative std) from the law's ``scatter`` (the largest over the design points,
    per strain)."""
    import warnings
    from .law.data import prepare
    from .law.law import ValidityWarning
    plt = _plt()
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    data = prepare(cube, law.target)
    points = _replicate_curves(data)
    pick = [points[k] for k in np.unique(np.linspace(0, len(points) - 1,
                                                     min(panels, len(points))).round()
                                         .astype(int))]
    held = [tuple(h.values()) for h in law.held_out]
    ncol = min(len(pick), 2)
    nrow = -(-len(pick) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.8 * ncol, 3.6 * nrow + 0.5),
                             sharey=True, squeeze=False)
    for ax in axes.ravel()[len(pick):]:
        ax.set_visible(False)
    dense = np.linspace(0, data.strain.max(), 120)
    pos = np.asarray(law.scatter.get("strain", []), float) > 0
    floors = []
    for ax, pt in zip(axes.ravel(), pick):
        n_rep = len(pt["rows"])
        ax.fill_between(pt["vf"], _positive(pt["min"]) / 1e3, _positive(pt["max"]) / 1e3,
                        color="0.6", alpha=0.35, lw=0, label=f"{n_rep} replicates: min–max")
        ax.plot(pt["vf"], _positive(pt["mean"]) / 1e3, "o", ms=3, color="k",
                label="replicates' mean")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ValidityWarning)
            mean = law.stress(dense, **pt["factors"])
        vf = _law_vf(pt, data.strain, dense)
        ax.plot(vf, _positive(mean) / 1e3, color="C0", lw=1.6, label=f"law '{law.model}'")
        if pos.any():
            # the band as the exports write it (--band), from the strains > 0
            rel = np.interp(dense, np.asarray(law.scatter["strain"], float)[pos],
                            np.asarray(law.scatter["relative_std"], float)[pos])
            # where the std exceeds the law its lower edge is 0: drawn to the axis
            low = np.where(rel < 1, mean * (1 - rel), 1e-30)
            ax.fill_between(vf, _positive(low) / 1e3, _positive(mean * (1 + rel)) / 1e3,
                            color="C0", alpha=0.25, lw=0,
                            label="law ±1 std (seed-to-seed; to the axis: ≤ 0)")
        shown = _positive(np.concatenate([pt["min"], pt["max"], mean[dense > 0]]))
        floors.append((np.nanmin(shown), np.nanmax(shown)))
        parts = [f"{n.split('.')[-1]} {v:.3g}" for n, v in pt["factors"].items()]
        title = "\n".join(", ".join(parts[i:i + 2]) for i in range(0, len(parts), 2))
        ax.set_title(title + (" (held out)" if tuple(pt["factors"].values()) in held else ""),
                     fontsize=8)
        ax.set_yscale("log")
        ax.set_xlabel("fibre volume fraction Vf")
        _strain_axis(ax, pt["vf0"])
        ax.grid(alpha=0.3)
        ax.grid(alpha=0.1, which="minor")
    floors = np.array(floors)                      # shared: the lowest and highest shown
    axes[0][0].set_ylim(floors[:, 0].min() / 1e3 / 3, floors[:, 1].max() / 1e3 * 2)
    for row in axes:
        row[0].set_ylabel(f"{law.target} [kPa]")
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"the law and its scatter band over the replicates "
                 f"(max relative std {100 * law.scatter.get('max_relative_std', np.nan):.0f} %)",
                 fontsize=9)
    fig.tight_layout()
    path = outdir / "law_band.png"
    fig.savefig(path, dpi=140)
    plt.close(fig)
    return path


def sweep_figure(cube, outdir) -> Path:
    """sweep_force.png: the pressure (plate force over the current width, log) against
    Vf of every done design point, the replicates' mean (line) and min–max (band),
    coloured by the first factor."""
    plt = _plt()
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    dims = [d for d in cube.force.dims if d not in ("strain", "replicate")]
    pressure = cube.force / cube.width
    vf = cube.volume_fraction
    if dims:
        pressure, vf = pressure.stack(point=dims), vf.stack(point=dims)
    else:
        pressure, vf = pressure.expand_dims("point"), vf.expand_dims("point")
    reps = cube.sizes.get("replicate", 0)
    if not reps:
        pressure, vf = pressure.expand_dims("replicate"), vf.expand_dims("replicate")
    pressure = pressure.transpose("point", "replicate", "strain").values
    vf = vf.transpose("point", "replicate", "strain").values
    fig, ax = plt.subplots(figsize=(6.6, 4.6))
    first = dims[0] if dims and dims[0] != "sample" else None
    n = pressure.shape[0]
    values = (cube.force.stack(point=dims)[first].values if first else np.zeros(n))
    norm = plt.Normalize(values.min(), values.max() if values.max() > values.min()
                         else values.min() + 1)
    cmap = plt.get_cmap("viridis")
    vf0 = []
    for k in range(n):
        p, v = pressure[k], vf[k]
        done = np.isfinite(p).all(axis=1) & np.isfinite(v).all(axis=1)
        if not done.any():
            continue
        p, v = p[done], v[done]
        p[:, cube.strain.values <= 0] = np.nan    # the unloaded reference: round-off
        x = v.mean(axis=0)
        vf0.append(x[0])
        color = cmap(norm(values[k]))
        if len(p) > 1:
            ax.fill_between(x, _positive(p.min(axis=0)) / 1e3, _positive(p.max(axis=0)) / 1e3,
                            color=color, alpha=0.15, lw=0)
        ax.plot(x, _positive(p.mean(axis=0)) / 1e3, lw=1.0, color=color)
    if first:
        sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
        fig.colorbar(sm, ax=ax, label=first)
    ax.set_yscale("log")
    ax.set_xlabel("fibre volume fraction Vf (the tow's envelope)")
    ax.set_ylabel("pressure F / W [kPa]")
    if vf0:
        _strain_axis(ax, vf0)
    ax.set_title(f"sweep: {n} design points × {reps} packing replicates (mean; min–max band)"
                 if reps else f"sweep: {n} design points", fontsize=9)
    ax.grid(alpha=0.3)
    ax.grid(alpha=0.1, which="minor")
    fig.tight_layout()
    path = outdir / "sweep_force.png"
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def _check_vf(check, cube, names):
    """The Vf per point and strain of a check's points, the replicates' mean of the
    cube's ``volume_fraction`` at each point's factors; None without a cube (or where
    the cube has not got the point)."""
    if cube is None or "volume_fraction" not in cube:
        return None
    rows = []
    for k in range(check.sizes["point"]):
        at = {nm: float(check[nm].values[k]) for nm in names if nm in cube.dims}
        try:
            v = cube.volume_fraction.sel(at, method="nearest")
        except (KeyError, ValueError):
            return None
        if "replicate" in v.dims:
            v = v.mean("replicate")
        if set(v.dims) != {"strain"}:
            return None
        rows.append(v.interp(strain=check.strain.values).values)
    return np.array(rows)


def check_figures(check, outdir, cube=None) -> list[Path]:
    """Meso vs micro pressure (plate force over the current width, log) of a check
    dataset, and the error per point. Against Vf (strain on the top axis) when the
    ``cube`` the check was made from is given, against the strain otherwise; the micro
    curve is the replicates' mean with its ±1 std band."""
    plt = _plt()
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    n = check.sizes["point"]
    names = [c for c in check.coords if check[c].dims == ("point",)
             and c not in ("point", "held_out")]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.5, 4.6))
    vf = _check_vf(check, cube, names)
    e = check.strain.values
    width = check.width_micro.values if "width_micro" in check else None
    width_meso = check.width_meso.values if "width_meso" in check else width
    unit, scale = ("[kPa]", 1e3) if width is not None else ("[kN/m]", 1e3)
    shown = []
    for k in range(n):
        color = f"C{k % 10}"
        label = f"#{k} (" + ", ".join(f"{float(check[nm].values[k]):.3g}" for nm in names) + ")"
        x = vf[k] if vf is not None else 100 * e
        w = width[k] if width is not None else 1.0
        wm = width_meso[k] if width_meso is not None else 1.0
        micro = np.where(e > 0, check.force_micro.values[k] / w, np.nan)
        if "force_micro_std" in check and np.any(check.force_micro_std.values[k] > 0):
            sd = check.force_micro_std.values[k] / w
            low = np.where(sd < micro, micro - sd, 1e-30)    # ≤ 0: drawn to the axis
            ax.fill_between(x, _positive(low) / scale, _positive(micro + sd) / scale,
                            color=color, alpha=0.2, lw=0)
        ax.plot(x, _positive(micro) / scale, "o", ms=3, color=color)
        meso = _positive(check.force_meso.values[k] / wm)
        ax.plot(x, meso / scale, "-", color=color, label=label)
        shown.append(np.concatenate([_positive(micro), meso]))
    ax.set_yscale("log")
    shown = np.concatenate(shown) if shown else np.array([np.nan])
    if np.isfinite(shown).any():
        ax.set_ylim(np.nanmin(shown) / scale / 3, np.nanmax(shown) / scale * 2)
    if vf is not None:
        ax.set_xlabel("fibre volume fraction Vf (micro, the replicates' mean)")
        _strain_axis(ax, vf[:, 0])
    else:
        ax.set_xlabel("transverse strain [%]")
    ax.set_ylabel(("pressure F / W " + unit) if width is not None
                  else "plate force " + unit)
    what = "material from cells" if "material" in check.attrs else "fitted law"
    ax.set_title(f"meso (lines, {what}) vs micro (dots: mean; band: ±1 std over the "
                 "replicates)", fontsize=8.5)
    ax.grid(alpha=0.3)
    ax.grid(alpha=0.1, which="minor")
    if n <= 10:
        ax.legend(fontsize=6.5, loc="lower right",
                  title="point (" + ", ".join(nm.split(".")[-1] for nm in names) + ")",
                  title_fontsize=6.5)
    err = 100 * check.max_relative_force_error.values
    l2 = 100 * check.relative_l2_force_error.values
    x = np.arange(n)
    bx.bar(x - 0.2, err, 0.4, label="max relative force error")
    bx.bar(x + 0.2, l2, 0.4, label="relative L2 force error")
    bx.axhline(10, color="k", ls="--", lw=0.8, label="goal 10 %")
    top = max(np.nanmax(np.concatenate([err, l2])) if n else 0.0, 10.0)
    bx.set_ylim(0, 1.15 * top if np.isfinite(top) else 12.0)
    bx.set_xticks(x)
    bx.set_xlabel("checked point")
    bx.set_ylabel("error [%]")
    worst = check.attrs["max_relative_force_error"]
    failed = int(check.attrs.get("meso_failed", 0))
    bx.set_title(f"max over points {100 * worst:.1f} %" if failed == 0 and np.isfinite(worst)
                 else f"{failed} of {n} meso solves failed (no bar): not measured")
    bx.legend(fontsize=7)
    bx.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    path = outdir / "check.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]
