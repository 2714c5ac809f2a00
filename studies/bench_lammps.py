"""The micro solver against LAMMPS on the die workload, the same pair laws tabulated.

The workload is the default design's base tow (aspect 4, the wavy-fibre law, in a die,
to 30 % in 30 increments) at about 250 and 1,000 filaments **without its belt**
(``cell_size.dry``) **and without the sizing bond's stick springs**
(``contact.sizing_bond = false``, frictionless): a stick spring ``½ k_t ((r −
r₀)·n₀⊥)²`` acts across the pair's reference direction, and no LAMMPS bond style is of
that form (they are central; ``bpm/rotational``'s shear acts on the particles'
rotations); a belt rod's tension starts at a kink and the belt works at strains of
1e-6 to 1e-2, below a table's spacing (as a Lepton expression it is exact, but Lepton
parses and evaluates slowly, below). Everything else is the project's model,
tabulated from its own functions:

* every **reference pair** (the filaments within the waviness height at the start) is
  a bond of its own type, whose table (``bond_style table``) is that pair's wavy law
  at its own rest gap g₀ with its fuzz spring;
* every **other pair** feels the wavy law at ``g₀ = waviness_height`` without a fuzz
  spring (``pair_style table``; bonded pairs are excluded from it, ``special_bonds lj
  0 1 1``);
* the **plates and the die's walls** are ``fix wall/harmonic`` faces that push a
  centre closer than ``d/2``, ``WALL_RATIO`` times the line-contact stiffness ``k``:
  where the project's contact is kinematic (a filament on a plate moves with
  it), LAMMPS's is a stiff penalty;
* each increment moves the plates, spreads their motion over the thickness (an affine
  start, clipped into the new walls) and minimises with FIRE (``min_style fire``, the
  force's max norm) to the project's tolerance on LAMMPS's own forces (their largest
  component over the project's force scale at LAMMPS's positions), in ``minimize``
  runs of ``STEPS`` steps, at most ``ROUNDS`` of them an increment. The project's
  measure at LAMMPS's positions (its gradient, the largest free projected residual
  over the largest force, a filament at or past a wall counting as held there) is
  reported beside it.

Why FIRE (measured on a 40-filament bed to 3 %, its belt then tabulated too,
2026-12-22): conjugate gradients
(``min_style cg``, quadratic or backtracking line search) stopped after a few hundred
iterations with "linesearch alpha is zero" at a largest force of 2–10 times the force
scale (the spline tables' energy and force are not each other's integral to the
precision the line search needs), or drove a pair past the table's inner end. FIRE
uses the forces alone; with its time step held below the explicit limit of the line
contact (``TMAX``) it reaches the project's tolerance, and on that bed without its
belt the plate force at 1 / 2 / 3 % is the project's within 2.2e-5 (0.020009 /
0.11267 / 0.29579 N/m). The tables are the law to 1e-7 of its largest force
(``tests/test_study_bench_lammps.py``); at rest, where the law's kink is rounded over
2 nm, they are off by up to 4e-2 N/m for the pairs that rest nearest contact
(``bond_write`` against the law), so LAMMPS's reference state is not quite
force-free. Lepton (``bond_style lepton``, the law as an expression, exact to round-off) took
0.52 ms a bond evaluation for the wavy law (1,000 bonds, 200 steps), and even the
belt's small rod expressions did not finish a 40-filament bed to 2 % in 8 minutes:
tables it is, and no belt.

The plate force is LAMMPS's own (the top face's force on the filaments); the project's
gradient at LAMMPS's positions gives it too, and the two are compared. The same scene is
solved by the project (``bench_peers.this_code``) in the same process. Random packings
may settle in different minima, so the forces are compared per seed and over the
seeds' mean.

LAMMPS is the ``lammps`` wheel from PyPI with MPICH's (``pip install lammps mpich``);
its library is loaded as the wheel ships it (its ``libmpi.so.12`` from the ``mpich``
wheel's ``lib`` folder, preloaded where the system has none).

Run: ``python studies/bench_lammps.py [--sizes 250 1000] [--seeds 3] [--first-seed 0]
[--final-strain 0.3] [--time-limit S] [--json out.json] [--tables DIR]``.
``--time-limit`` stops LAMMPS's run of one case after S seconds (the strains reached
are reported).
"""
from __future__ import annotations

import argparse
import ctypes
import os
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_peers  # noqa: E402
import cell_size  # noqa: E402

#: the strains of the comparison table
STRAINS = (0.05, 0.10, 0.20, 0.30)
#: the walls' stiffness (of the harmonic penalty, 2 ε) over the line-contact stiffness k
WALL_RATIO = 1.0
#: LAMMPS's minimiser, its line search (``cg``), and FIRE's time step and largest
#: time step (in time steps): the line contact's stiffness k is 9.6e4 N/m per µm in
#: these units (the tow's mass 1 a filament), so the explicit step is stable below
#: 2/√k = 6.4e-3. FIRE's default ``tmax`` of 10 lets it grow past that and it then
#: stalled at 1e-2 to 8e-2 of the force scale; at 2 it converged (measured on the base
#: scene at 250 filaments to 5 %, its belt then tabulated: 7.4e5 steps, 58 s; at
#: ``tmax`` 3 the first three increments stopped at 4e-2 to 8e-2 after 4e5 steps)
MIN_STYLE, LINE, TIMESTEP, TMAX = "fire", "quadratic", 2e-3, 2.0
#: LAMMPS's length unit [m] (µm) and force unit [N/m per m of tow]: energies in µJ/m
LENGTH = 1e-6
#: the steps of one ``minimize``
STEPS = 100_000
#: a minimize that stops short of the test is resumed with a tenth of its force
#: tolerance, at most this many times in an increment
ROUNDS = 4
#: points of LAMMPS's internal tables (``bond_style table spline N``, the same for
#: the pair table). Measured with ``bond_write`` against the law (tables from 0.8 d to
#: 0.6 d beyond rest): at 20,000 points the force is within 4e-3 N/m of the law near
#: contact for a pair resting far from it, within 4e-2 N/m for one resting within
#: 0.005 d of contact (linear interpolation: 0.1–3 N/m), of forces up to 2e5 N/m in
#: the table; 40,000 points keep that spacing over the range to 3 d beyond rest
TABLE_POINTS = 40000
#: the tables' range: from CLOSEST d to TENSION d beyond a bond's rest distance (FIRE's
#: dynamics pressed a pair of the base scene 3 % of d into contact on its way, at
#: 8 % strain, past a table that began at 0.97 d; at 10 % a bonded pair of it was
#: 0.87 d apart, past one that ended 0.6 d beyond rest)
CLOSEST, TENSION = 0.8, 3.0


def scene_for(n, seed, final_strain=None):
    """The die workload LAMMPS can state: ``cell_size.dry(n, seed)`` (no belt) without
    the stick springs (``contact.sizing_bond = false``), to ``final_strain`` in 1 % increments
    (None: the scene's 30 % in 30)."""
    return bench_peers.final_strain(
        cell_size.dry(n, seed).replace({"contact.sizing_bond": False}), final_strain)


def open_lammps(log=None):
    """A LAMMPS instance with no log or screen output; ImportError with what to install
    where the wheel or its MPI library is missing."""
    try:
        import lammps
    except ImportError as exc:
        raise ImportError("LAMMPS's Python module is not installed: pip install lammps "
                          "mpich") from exc
    lib = Path(sys.prefix) / "lib" / "libmpi.so.12"
    if lib.exists():
        ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
    try:
        return lammps.lammps(cmdargs=["-log", str(log) if log else "none", "-screen", "none",
                                      "-nocite"])
    except OSError as exc:
        raise ImportError(f"LAMMPS's library does not load ({exc}): pip install mpich, "
                          "which gives the wheel its libmpi.so.12") from exc


def _f(v):
    """A number as LAMMPS reads it back to the bit."""
    return repr(float(v))


def _section(f, key, r, e, force):
    f.write(f"\n{key}\nN {len(r)}\n\n")
    np.savetxt(f, np.column_stack([np.arange(1, len(r) + 1), r, e, force]),
               fmt=["%d", "%.15e", "%.15e", "%.15e"])


def _points(d, lo, hi, rests):
    """Table points [m] from ``lo`` to ``hi``: 2,000 evenly spaced, 400 geometrically
    closer to contact (s = d) from above, where the bending stiffness climbs to the
    line contact's, 100 from below, and 400 within 20 band half-widths of each rest
    distance."""
    pts = [np.linspace(lo, hi, 2000), d + np.geomspace(1e-10, 0.03 * d, 400),
           d - np.geomspace(1e-10, 0.03 * d, 100)]
    pts += [np.linspace(s0 - 20 * w, s0 + 20 * w, 400) for s0, w in rests]
    r = np.unique(np.concatenate(pts))
    return r[(r >= lo) & (r <= hi)]


def write_tables(model, folder):
    """The LAMMPS tables of ``model`` (a full tow without belt or stick springs):
    ``pair.table`` (section ``WAVY``) for the pairs that are not bonded,
    ``bond<k>.table`` (section ``B<k>``) for the k-th reference pair, its wavy law at
    its own rest gap with its fuzz spring. Returns ``(pairs, rods, pair_cut)``: the
    reference pairs' filament indices (an (m, 2) array, in the tables' order), the
    belt's rods as ``(i, j, s_ref [m], weight)`` (each pair once), and the pair
    table's outer cutoff [m]."""
    wavy, d = model.wavy, model.d
    if wavy is None:
        raise ValueError("the LAMMPS peer tabulates the wavy-fibre law")
    if model.quarter or model.sticks:
        raise ValueError("the LAMMPS peer models a full tow without stick springs")
    bp, rods = model.bonded, model.rods
    for p in (bp, rods):
        if p.size and np.any(p.sj != 1):
            raise ValueError("the LAMMPS peer needs a tow without mirror images")
    g0, k_sep = model.wavy_rest(bp)
    if bp.size and not np.allclose(bp.w, 1.0):
        raise ValueError("the LAMMPS peer needs each reference pair once")
    if rods.size:
        # a rod's tension starts at a kink, and the belt works at strains of 1e-6 to
        # 1e-2, below a table's spacing; as a Lepton expression it is exact but slow
        raise ValueError("the LAMMPS peer models a tow without a belt (coating.thickness "
                         "= 0)")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    # one file a bond: LAMMPS reads a section by scanning its file from the start
    for k in range(bp.size):
        r = _points(d, CLOSEST * d, d + g0[k] + TENSION * d, [(d + g0[k], wavy.w)])
        phi, dphi, _ = wavy._numpy_terms(r, np.full_like(r, g0[k]), np.full_like(r, k_sep[k]))
        with open(folder / f"bond{k + 1}.table", "w") as f:
            f.write("# multiscale_tow: a reference pair's wavy law, r [um], E [uJ/m], "
                    "F [N/m]\n")
            _section(f, f"B{k + 1}", r / LENGTH, phi / LENGTH, -dphi)
    cut = d + wavy.height + wavy.w
    r = _points(d, CLOSEST * d, cut, [(d + wavy.height, wavy.w)])
    phi, dphi, _ = wavy._numpy_terms(r, np.full_like(r, wavy.height), np.zeros_like(r))
    with open(folder / "pair.table", "w") as f:
        f.write("# multiscale_tow: the wavy law of a pair that is not bonded "
                "(g0 = waviness height), r [um], E [uJ/m], F [N/m]\n")
        _section(f, "WAVY", r / LENGTH, phi / LENGTH, -dphi)
    return np.stack([bp.i, bp.j], axis=1).astype(np.int64).reshape(-1, 2), cut


def _walls(lmp, kin, d, eps):
    """(Re)define the die's four faces at the plates' and walls' positions: a centre
    closer than ``d/2`` to a face is pushed back by ``2 ε`` per unit of approach."""
    faces = (("xlo", kin.left), ("xhi", kin.right), ("ylo", kin.bottom), ("yhi", kin.top))
    if lmp.has_id("fix", "wall"):
        lmp.command("unfix wall")
    lmp.command("fix wall all wall/harmonic " + " ".join(
        f"{face} {_f(pos / LENGTH)} {_f(eps)} 1.0 {_f(d / 2 / LENGTH)}" for face, pos in faces))
    lmp.command("fix_modify wall energy yes virial no")


def open_model(model, folder, log=None):
    """LAMMPS with ``model``'s filaments, bonds and pair law (the tables written to
    ``folder``), no walls yet; ``log`` a log file (None: no log)."""
    d = model.d
    pairs, cut = write_tables(model, folder)
    lmp = open_lammps(log)
    x = model.X / LENGTH
    lo, hi = x.min(0) - 10 * d / LENGTH, x.max(0) + 10 * d / LENGTH
    bonds = [(int(i), int(j)) for i, j in pairs]
    nb = len(bonds)
    with open(folder / "tow.data", "w") as f:
        f.write(f"multiscale_tow die tow\n\n{len(x)} atoms\n1 atom types\n"
                f"{nb} bonds\n{max(nb, 1)} bond types\n\n"
                f"{_f(lo[0])} {_f(hi[0])} xlo xhi\n{_f(lo[1])} {_f(hi[1])} ylo yhi\n"
                "-0.5 0.5 zlo zhi\n\nMasses\n\n1 1.0\n\nAtoms # bond\n\n")
        for k, (a, b) in enumerate(x):
            f.write(f"{k + 1} 1 1 {_f(a)} {_f(b)} 0.0\n")
        if nb:
            f.write("\nBonds\n\n")
            for k, (i, j) in enumerate(bonds):
                f.write(f"{k + 1} {k + 1} {i + 1} {j + 1}\n")
    for cmd in ("units lj", "dimension 2", "boundary f f p", "atom_style bond",
                "atom_modify map array",
                f"bond_style table spline {TABLE_POINTS}",
                f"pair_style table spline {TABLE_POINTS}",
                f"read_data {folder / 'tow.data'}",
                f"pair_coeff 1 1 {folder / 'pair.table'} WAVY {_f(cut / LENGTH)}",
                "special_bonds lj 0.0 1.0 1.0",
                f"neighbor {_f(0.3 * d / LENGTH)} bin",
                "neigh_modify every 1 delay 0 check yes",
                "fix 2d all enforce2d", f"min_style {MIN_STYLE}",
                f"min_modify dmax {_f(0.05 * d / LENGTH)} line {LINE} norm max tmax {_f(TMAX)}",
                f"timestep {_f(TIMESTEP)}",
                "thermo_style custom step pe fmax fnorm", "thermo 0"):
        lmp.command(cmd)
    for k in range(len(pairs)):
        lmp.command(f"bond_coeff {k + 1} {folder / f'bond{k + 1}.table'} B{k + 1}")
    return lmp


def lammps_descent(scene, time_limit=np.inf, folder=None):
    """The plate compression of ``scene`` (a full die tow without belt or stick
    springs) by LAMMPS's FIRE, increment by increment.

    Returns a dict: ``strain`` and ``force`` [N/m] per increment reached (strain 0
    first; LAMMPS's top face), ``force_project`` (the same from the project's gradient
    at LAMMPS's positions), ``lammps_residual`` (LAMMPS's largest force over the force
    scale) and ``residual`` (the project's measure at LAMMPS's positions) per
    increment, ``unconverged`` (the increments whose ``lammps_residual`` stayed above
    the tolerance after ``ROUNDS`` rounds), ``iterations`` (FIRE's steps, summed),
    ``seconds`` (the minimisations), ``setup_seconds`` (tables, data and LAMMPS's
    first setup), ``complete``, and ``message`` (why LAMMPS stopped, where it did).
    """
    from multiscale_tow.micro.model import build_model
    from multiscale_tow.micro.problem import PlateProblem

    if scene.loading.lateral != "die" or scene.tow.symmetry != "full":
        raise ValueError("the LAMMPS peer models a full tow in a die")
    t0 = time.perf_counter()
    model = build_model(scene)
    prob = PlateProblem(model)
    d, tol = model.d, scene.solver.tolerance
    own = folder is None
    tmp = tempfile.TemporaryDirectory() if own else None
    folder = Path(tmp.name if own else folder)
    lmp = None
    try:
        lmp = open_model(model, folder, None if own else folder / "log.lammps")
        eps = 0.5 * WALL_RATIO * model.k * LENGTH      # [N/m per µm]: K_w = 2 ε
        strains = np.linspace(0.0, scene.loading.final_strain,
                              scene.loading.increments + 1)
        out = {"strain": [0.0], "force": [0.0], "force_project": [0.0], "residual": [0.0],
               "lammps_residual": [0.0], "unconverged": 0, "iterations": 0, "complete": False,
               "message": "",
               "setup_seconds": 0.0}
        _walls(lmp, prob, d, eps)
        lmp.command("run 0")
        out["setup_seconds"] = time.perf_counter() - t0
        start = time.perf_counter()
        u = model.X.ravel().copy()
        for e in strains[1:]:
            bottom, top = prob.bottom, prob.top
            prob.set_strain(e)
            lo_b, hi_b = bench_peers.bounds(prob, d, u.size)
            # the plates' motion spread over the thickness (clipping the centres into
            # the walls, as the scipy peer does, pressed the filaments along a plate
            # 4 % of d into their neighbours, past the tables' inner end)
            u[1::2] = prob.bottom + (u[1::2] - bottom) * (prob.top - prob.bottom) / (
                top - bottom)
            u = np.clip(u, lo_b, hi_b)
            _put(lmp, u)
            _walls(lmp, prob, d, eps)
            scale = max(float(np.abs(prob.gradient(u)).max()), prob.force_floor)
            failed = None
            for _ in range(ROUNDS):
                step0 = lmp.get_thermo("step")
                try:
                    lmp.command(f"minimize 0.0 {_f(tol * scale)} {STEPS} {STEPS}")
                except Exception as exc:          # LAMMPS's error, e.g. past a table
                    failed = str(exc).splitlines()[0]
                    break
                out["iterations"] += int(lmp.get_thermo("step") - step0)
                u = _get(lmp)
                g = prob.gradient(u)
                scale = max(float(np.abs(g).max()), prob.force_floor)
                own_res = float(lmp.get_thermo("fmax")) / scale
                if own_res <= tol or time.perf_counter() - start > time_limit:
                    break
            if failed is not None:
                out["message"] = f"LAMMPS stopped at {e:.0%} strain: {failed}"
                break
            res = bench_peers.residual(prob, u, g, lo_b, hi_b)
            if time.perf_counter() - start > time_limit:
                break
            out["strain"].append(float(e))
            # the top face's force (its fourth component), as the filaments push it
            out["force"].append(float(lmp.extract_fix("wall", 0, 1, 3)))
            on_top = u[1::2] >= hi_b[1::2]
            out["force_project"].append(-float(g[1::2][on_top].sum()))
            out["residual"].append(res)
            out["lammps_residual"].append(own_res)
            out["unconverged"] += own_res > tol
        out["seconds"] = time.perf_counter() - start
        out["complete"] = len(out["strain"]) == len(strains)
        return out
    finally:
        if lmp is not None:
            lmp.close()
        if tmp is not None:
            tmp.cleanup()


def _put(lmp, u):
    x = lmp.numpy.extract_atom("x")
    ids = lmp.numpy.extract_atom("id")
    x[:, :2] = u.reshape(-1, 2)[ids - 1] / LENGTH


def _get(lmp):
    x = lmp.numpy.extract_atom("x")
    ids = lmp.numpy.extract_atom("id")
    out = np.empty((len(ids), 2))
    out[ids - 1] = x[:, :2]
    return out.ravel() * LENGTH


def table(rows):
    """The comparison as markdown: per case, then the seed means per size."""
    head = ("| filaments | seed | this code s | iterations | LAMMPS s | FIRE steps | ratio "
            "| worst residual, LAMMPS's / the project's at its positions "
            "| plate force, LAMMPS's against the project's at its positions | "
            + " | ".join(f"force {e:.0%} this / LAMMPS N/m" for e in STRAINS) + " |")
    lines = [head, "|" + "---|" * (9 + len(STRAINS))]
    at, num = bench_peers._at, bench_peers._num
    for r in rows:
        a, b = r["this"], r["lammps"]
        forces = " | ".join(f"{num(at(a, e))} / {num(at(b, e))}" for e in STRAINS)
        reached = "" if b["complete"] else f" (to {b['strain'][-1]:.0%})"
        fl, fp = np.array(b["force"][1:]), np.array(b["force_project"][1:])
        agree = (f"{np.max(np.abs(fl - fp) / np.maximum(np.abs(fp), 1e-300)):.1%}"
                 if fl.size else "–")
        worst = (f"{max(b['lammps_residual']):.1e} / {max(b['residual']):.1e} "
                 f"({b['unconverged']} increments short)" if len(b["residual"]) > 1 else "–")
        lines.append(f"| {r['filaments']} | {r['seed']} | {a['seconds']:.2f} | "
                     f"{a['iterations']} | {b['seconds']:.1f}{reached} | "
                     f"{b['iterations']} | {b['seconds'] / a['seconds']:.0f}× | "
                     f"{worst} | {agree} | {forces} |")
    return "\n".join(lines + bench_peers.seed_means(rows, "lammps", 4, 2))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    bench_peers.case_arguments(ap, "LAMMPS run")
    ap.add_argument("--tables", type=Path, default=None,
                    help="write LAMMPS's tables and data file here (default: a "
                         "temporary folder)")
    args = ap.parse_args(argv)
    if any(n < 20 for n in args.sizes) or args.seeds < 1:
        ap.error("--sizes: at least 20 filaments; --seeds: at least 1")
    try:
        open_lammps().close()
    except ImportError as exc:
        ap.exit(2, f"bench_lammps: {exc}\n")
    if args.tables is not None:
        try:
            args.tables.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            ap.error(f"--tables {args.tables}: {exc.strerror}")

    def peer(scene, n, seed):
        folder = None if args.tables is None else args.tables / f"n{n}_s{seed}"
        return lammps_descent(scene, args.time_limit, folder)

    bench_peers.run_cases(
        args, lambda n, seed: scene_for(n, seed, args.final_strain), "lammps", peer, table,
        note=lambda b: (f"; setup {b['setup_seconds']:.1f} s; {b['unconverged']} increments "
                        f"short of the tolerance {b['message']}").rstrip())

if __name__ == "__main__":
    sys.exit(main())
