"""The micro solver against a plain scipy descent on the main job's workload.

The workload is the default design's base tow (aspect 4, wavy-fibre contacts with the
sizing bond, its coating belt, in a die, to 30 % in 30 increments; ``cell_size.die``)
at about 250 and 1,000 filaments. Each case is solved twice in one process, one after
the other:

* **this code**: ``multiscale_tow.micro.solve`` (projected energy descent with the
  exact tangent's LDLᵀ, kinematic plate and wall contact; after a first solve in the
  process, so that neither pays the imports);
* **the plain scipy descent**: ``scipy.optimize.minimize(method="L-BFGS-B")`` on the
  same energy and gradient (the project's evaluation of the same model, so that the
  two differ only in the descent), with the plates and the die's walls as bounds on
  the filament centres, started at each increment from the last solution. The plate
  force is the sum of the bound filaments' reactions, as the project's is. It stops
  at the project's convergence test (the largest free projected gradient at most
  ``solver.tolerance`` of the largest force) or where its line search can decrease
  the energy no further; the residual it reached is reported per increment.

Random packings may settle in different minima, so the forces are compared per seed
and over the seeds' mean. LAMMPS is the peer of ``bench_lammps.py``: the
sizing bond's tangential stick spring is of no LAMMPS bond style, so it compares the
two on this workload without it, each reference pair a bond of its own table.

Run: ``python studies/bench_peers.py [--sizes 250 1000] [--seeds 3] [--first-seed 0]
[--final-strain 0.3] [--time-limit S] [--json out.json]``. ``--time-limit`` stops the
scipy descent of one case after S seconds (the strains it reached are reported).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

# one core for each code: L-BFGS-B's BLAS would otherwise take the second one (the
# project's solver uses none)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy.optimize import minimize  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cell_size  # noqa: E402

#: the strains of the comparison table
STRAINS = (0.05, 0.10, 0.20, 0.30)


def scipy_descent(scene, time_limit=np.inf):
    """The plate compression of ``scene`` (a die tow) by L-BFGS-B, increment by increment.

    Returns a dict: ``strain`` and ``force`` [N/m] per increment reached (strain 0 first),
    ``residual`` (the largest free projected gradient over the largest force, per
    increment), ``iterations`` and ``evaluations`` (summed), ``seconds``, ``complete``
    (every increment solved within the time limit).
    """
    from multiscale_tow.micro.model import build_model
    from multiscale_tow.micro.problem import PlateProblem

    if scene.loading.lateral != "die" or scene.tow.symmetry != "full":
        raise ValueError("the scipy descent models a full tow in a die")
    model = build_model(scene)
    prob = PlateProblem(model)
    d = model.d
    tol = scene.solver.tolerance
    u = model.X.ravel().copy()
    strains = np.linspace(0.0, scene.loading.final_strain, scene.loading.increments + 1)
    out = {"strain": [0.0], "force": [0.0], "residual": [0.0], "iterations": 0,
           "evaluations": 0, "complete": False}
    start = time.perf_counter()

    last = {}

    def fun(v):
        # energy and gradient from one pass of the compiled evaluation where it applies
        # (the same numbers as ``prob.energy`` and ``prob.gradient``, which call it too)
        both = prob._fused(v, True) if prob.frictionless else None
        e, g = (both[0], both[1]) if both is not None else (prob.energy(v), prob.gradient(v))
        last["x"], last["g"] = v.copy(), g
        return e, g

    for e in strains[1:]:
        prob.set_strain(e)
        lo, hi = bounds(prob, d, u.size)
        u = np.clip(u, lo, hi)

        def stop(x, lo=lo, hi=hi):
            # the accepted iterate is the last one evaluated: its gradient is known
            if time.perf_counter() - start > time_limit or (
                    np.array_equal(x, last.get("x")) and residual(prob, x, last["g"], lo, hi) <= tol):
                raise StopIteration

        res = minimize(fun, u, jac=True, method="L-BFGS-B", bounds=np.stack([lo, hi], 1),
                       callback=stop, options=dict(maxiter=10 ** 7, maxfun=10 ** 7,
                                                   maxcor=20, ftol=0.0, gtol=0.0))
        u = res.x
        out["iterations"] += int(res.nit)
        out["evaluations"] += int(res.nfev)
        g = prob.gradient(u)
        if time.perf_counter() - start > time_limit:
            break
        on_top = u[1::2] >= hi[1::2]
        out["strain"].append(float(e))
        out["force"].append(-float(g[1::2][on_top].sum()))
        out["residual"].append(residual(prob, u, g, lo, hi))
    out["seconds"] = time.perf_counter() - start
    out["complete"] = len(out["strain"]) == len(strains)
    return out


def bounds(prob, d, size):
    """``(lo, hi)``: the limits of the filament centres (x, y interleaved) [m] between
    the die's walls and the plates of ``prob`` as they are now."""
    lo, hi = np.empty(size), np.empty(size)
    lo[0::2], hi[0::2] = prob.left + d / 2, prob.right - d / 2
    lo[1::2], hi[1::2] = prob.bottom + d / 2, prob.top - d / 2
    return lo, hi


def residual(prob, v, g, lo, hi):
    """The project's convergence measure at ``v``: the largest free projected gradient
    over the largest force, a centre at or past a limit held there."""
    pg = np.where(((v <= lo) & (g > 0)) | ((v >= hi) & (g < 0)), 0.0, g)
    return float(np.abs(pg).max()) / max(float(np.abs(g).max()), prob.force_floor)


def this_code(scene):
    """The project's solve of ``scene``: strains, forces [N/m], iterations, seconds."""
    from multiscale_tow.micro.solve import solve
    t = time.perf_counter()
    ds = solve(scene, progress=False)
    return {"strain": ds["strain"].values.tolist(), "force": ds["force"].values.tolist(),
            "iterations": int(ds["newton_iterations"].sum()),
            "seconds": time.perf_counter() - t,
            "complete": ds.attrs["message"] == "all increments converged"}


def _at(run, strain):
    """The force [N/m] of a run at ``strain``, NaN where the run did not reach it."""
    s = np.asarray(run["strain"])
    k = int(np.argmin(np.abs(s - strain)))
    return run["force"][k] if abs(s[k] - strain) < 1e-9 else float("nan")


def _num(v):
    return f"{v:.4g}" if np.isfinite(v) else "–"


def table(rows):
    """The comparison as markdown: per case, then the seed means per size."""
    head = ("| filaments | seed | this code s | iterations | scipy L-BFGS-B s | iterations "
            "| ratio | worst residual | " + " | ".join(f"force {e:.0%} this / scipy N/m"
                                                     for e in STRAINS) + " |")
    lines = [head, "|" + "---|" * (8 + len(STRAINS))]
    for r in rows:
        a, b = r["this"], r["scipy"]
        forces = " | ".join(f"{_num(_at(a, e))} / {_num(_at(b, e))}" for e in STRAINS)
        reached = "" if b["complete"] else f" (to {b['strain'][-1]:.0%})"
        lines.append(f"| {r['filaments']} | {r['seed']} | {a['seconds']:.2f} | "
                     f"{a['iterations']} | {b['seconds']:.1f}{reached} | {b['iterations']} | "
                     f"{b['seconds'] / a['seconds']:.0f}× | {max(b['residual']):.1e} | "
                     f"{forces} |")
    return "\n".join(lines + seed_means(rows, "scipy", 4, 1))


def seed_means(rows, peer, before, after):
    """The table's last rows, one a size: the seed means of this code's and the peer's
    forces (``rows[k][peer]``) at each strain and the median time ratio, with
    ``before`` empty columns between the seed and the ratio and ``after`` after it."""
    lines = []
    for n in sorted({r["filaments"] for r in rows}):
        group = [r for r in rows if r["filaments"] == n]
        cells = []
        for e in STRAINS:
            fa = [_at(r["this"], e) for r in group]
            fb = [_at(r[peer], e) for r in group]
            ma, mb = statistics.fmean(fa), statistics.fmean(fb)
            cells.append(f"{ma:.4g} / {mb:.4g} ({(mb - ma) / ma:+.1%})"
                         if np.isfinite(mb) and np.isfinite(ma) else f"{_num(ma)} / –")
        ratio = statistics.median(r[peer]["seconds"] / r["this"]["seconds"] for r in group)
        lines.append(f"| {n} | mean of {len(group)} |" + " |" * before
                     + f" {ratio:.0f}× (median) |" + " |" * after + " "
                     + " | ".join(cells) + " |")
    return lines


def case_arguments(ap, peer):
    """The options both peer benchmarks take (sizes, seeds, strain, time limit, JSON)."""
    ap.add_argument("--sizes", type=int, nargs="+", default=[250, 1000])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0,
                    help="the packing seeds are FIRST .. FIRST + SEEDS - 1")
    ap.add_argument("--final-strain", type=float, default=None,
                    help="compress to this strain (default: the scene's 0.3), in 1 %% "
                         "increments")
    ap.add_argument("--time-limit", type=float, default=np.inf,
                    help=f"stop the {peer} of a case after this many seconds")
    ap.add_argument("--json", type=Path, default=None)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    case_arguments(ap, "scipy descent")
    args = ap.parse_args(argv)
    if any(n < 20 for n in args.sizes) or args.seeds < 1:
        ap.error("--sizes: at least 20 filaments; --seeds: at least 1")
    run_cases(args, lambda n, seed: final_strain(cell_size.die(n, seed), args.final_strain),
              "scipy", lambda scene, n, seed: scipy_descent(scene, args.time_limit), table)


def final_strain(scene, strain):
    """``scene`` compressed to ``strain`` in 1 % increments (None: as it is)."""
    if strain is None:
        return scene
    return scene.replace({"loading.final_strain": strain,
                          "loading.increments": max(1, round(100 * strain))})


def run_cases(args, scene_of, peer, run_peer, table, note=lambda run: ""):
    """Each case of ``args`` (sizes × seeds): ``scene_of(n, seed)`` solved by this code
    and by ``run_peer(scene, n, seed)``, a line of progress each (``note(run)`` adds
    to it), the rows written to ``args.json`` as they come, then ``table(rows)``."""
    from multiscale_tow.micro.solve import solve
    solve(scene_of(40, 0).replace({"loading.increments": 2}), progress=False)  # imports
    rows = []
    for n in args.sizes:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            scene = scene_of(n, seed)
            row = {"filaments": n, "seed": seed, "this": this_code(scene),
                   peer: run_peer(scene, n, seed)}
            rows.append(row)
            a, b = row["this"], row[peer]
            print(f"# {n} filaments, seed {seed}: this code {a['seconds']:.2f} s "
                  f"({a['iterations']} iterations), {peer} {b['seconds']:.1f} s "
                  f"({b['iterations']} iterations, to {b['strain'][-1]:.0%}){note(b)}",
                  flush=True)
            if args.json:
                args.json.write_text(json.dumps(rows, indent=1))
    print(table(rows))

if __name__ == "__main__":
    sys.exit(main())
