"""studies/bench_lammps.py: LAMMPS, given the project's laws as tables, computes the
project's forces, and its run of the die reads the plate as the project does.

LAMMPS (the ``lammps`` extra, some 270 MB installed) is the peer of a benchmark, not a
dependency: these tests skip without it, except with ``MULTISCALE_TOW_REQUIRE_LAMMPS=1``
(CI's environment with the extra), where a missing one fails them.
"""
import os

import numpy as np
import pytest

from tests.conftest import load_study


@pytest.fixture(scope="module")
def mod():
    mod = load_study("bench_lammps")
    try:
        mod.open_lammps().close()
    except ImportError as exc:
        if os.environ.get("MULTISCALE_TOW_REQUIRE_LAMMPS", "") not in ("", "0"):
            pytest.fail(f"LAMMPS is required (MULTISCALE_TOW_REQUIRE_LAMMPS=1): {exc}")
        pytest.skip(f"LAMMPS is not installed (the lammps extra): {exc}")
    return mod


def _model(mod, n=40):
    from multiscale_tow.micro.model import build_model
    from multiscale_tow.micro.problem import PlateProblem
    model = build_model(mod.scene_for(n, 0, 0.03))
    return model, PlateProblem(model)


def test_the_tables_give_the_project_s_forces(mod, tmp_path):
    # LAMMPS's forces (its spline tables, its pair search, its bonds) against the
    # project's gradient at the same positions, away from rest where the tables are
    # exact to a few 1e-9 of the force (measured: 6e-5 N/m of 3e4 N/m)
    model, prob = _model(mod)
    assert model.bonded.size > 20 and model.rods.size == 0
    lmp = mod.open_model(model, tmp_path)
    rng = np.random.default_rng(0)
    u = model.X.ravel() + 0.02 * model.d * rng.standard_normal(model.X.size)
    mod._put(lmp, u)
    lmp.command("run 0")
    f = lmp.numpy.extract_atom("f")
    ids = lmp.numpy.extract_atom("id")
    forces = np.empty((len(ids), 2))
    forces[ids - 1] = f[:, :2]
    g = prob.gradient(u).reshape(-1, 2)
    assert np.abs(g).max() > 1e3
    np.testing.assert_allclose(forces, -g, rtol=0, atol=1e-7 * np.abs(g).max())
    # the positions read back are the ones put
    np.testing.assert_allclose(mod._get(lmp), u, rtol=0, atol=1e-12 * model.d)
    lmp.close()


def _written(lmp, mod, bond, lo, hi, path, points=2001):
    """LAMMPS's ``bond_write`` of bond type ``bond`` from ``lo`` to ``hi`` [m]:
    (r [m], force [N/m]) at ``points`` points (Lepton parses its expression at each)."""
    lmp.command(f"bond_write {bond} {points} {mod._f(lo / mod.LENGTH)} "
                f"{mod._f(hi / mod.LENGTH)} {path} W")
    rows = np.array([line.split() for line in path.read_text().splitlines()
                     if line.strip()[:1].isdigit() and len(line.split()) == 4], float)
    assert len(rows) == points
    return rows[:, 1] * mod.LENGTH, rows[:, 3]


def test_a_bond_is_the_law_it_stands_for(mod, tmp_path):
    # what LAMMPS computes for one bond, written back by its bond_write, against the
    # project's law (independent of the tow): a reference pair's table within 1e-7 of
    # the largest force over its range
    model, _ = _model(mod)
    lmp = mod.open_model(model, tmp_path)
    g0, k_sep = model.wavy_rest(model.bonded)
    d = model.d
    k = int(np.argmin(g0))         # the pair that rests nearest contact
    r, force = _written(lmp, mod, k + 1, 0.98 * d, d + g0[k] + 0.5 * d, tmp_path / "p.txt")
    _, dphi, _ = model.wavy._numpy_terms(r, np.full_like(r, g0[k]), np.full_like(r, k_sep[k]))
    np.testing.assert_allclose(force, -dphi, rtol=0, atol=1e-7 * np.abs(dphi).max())
    lmp.close()


def test_lammps_finds_the_project_s_equilibrium(mod):
    # two codes, one law: at 1-3 % strain a 40-filament bed has one equilibrium near
    # its start, which LAMMPS's FIRE (penalty walls, the law as tables) and the
    # project's Newton descent (kinematic walls) must both find (measured: 0.020009 /
    # 0.11267 / 0.29579 N/m, within 1.2e-4 of each other)
    bench_peers = load_study("bench_peers")
    scene = mod.scene_for(40, 0, 0.03)
    out = mod.lammps_descent(scene)
    this = bench_peers.this_code(scene)
    assert out["complete"] and not out["message"]
    assert out["strain"] == pytest.approx([0.0, 0.01, 0.02, 0.03])
    assert max(out["lammps_residual"]) <= scene.solver.tolerance and out["unconverged"] == 0
    f, fp = np.array(out["force"][1:]), np.array(out["force_project"][1:])
    assert np.all(fp > 0.01)
    np.testing.assert_allclose(f, this["force"][1:], rtol=5e-4)
    # LAMMPS's top face and the project's reaction at LAMMPS's positions
    np.testing.assert_allclose(f, fp, rtol=5e-4)
    # the project's measure at LAMMPS's positions: the tables' error near rest on top
    # of LAMMPS's own 1e-5 (measured 9.7e-5 at 1 %, 1.7e-5 and 2.7e-5 at 2 and 3 %)
    assert max(out["residual"]) <= 5e-4
    assert out["iterations"] > 1000


def test_only_a_full_die_tow_without_stick_springs_is_accepted(mod):
    with pytest.raises(ValueError, match="die"):
        mod.lammps_descent(mod.scene_for(40, 0).replace({"loading.lateral": "free"}))
    from multiscale_tow.micro.model import build_model
    sticky = build_model(mod.cell_size.dry(40, 0))
    with pytest.raises(ValueError, match="stick"):
        mod.write_tables(sticky, "unused")
    belted = build_model(mod.cell_size.die(40, 0).replace({"contact.sizing_bond": False}))
    with pytest.raises(ValueError, match="belt"):
        mod.write_tables(belted, "unused")


def test_the_table_says_how_far_lammps_got(mod):
    this = {"strain": [0.0, 0.05, 0.1], "force": [0.0, 1.0, 2.0], "iterations": 10,
            "seconds": 1.0, "complete": True}
    peer = {"strain": [0.0, 0.05], "force": [0.0, 1.1], "force_project": [0.0, 1.0],
            "residual": [0.0, 2e-2], "lammps_residual": [0.0, 3e-2], "unconverged": 1,
            "iterations": 500,
            "seconds": 40.0, "complete": False}
    text = mod.table([{"filaments": 40, "seed": 0, "this": this, "lammps": peer}])
    lines = text.splitlines()
    assert len(lines) == 4
    assert "(to 5%)" in lines[2] and "40×" in lines[2]
    # an increment left short of the tolerance is counted, never hidden
    assert "3.0e-02 / 2.0e-02 (1 increments short)" in lines[2]
    assert "nan" not in text
    # the 10 % force LAMMPS did not reach shows as –
    assert "2 / –" in lines[2]
