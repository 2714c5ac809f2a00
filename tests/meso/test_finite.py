"""The finite-strain meso model against exact solutions: homogeneous deformations on
irregular meshes, uniaxial and biaxial compaction in a die, the small-strain model as
the strain goes to 0, the coating belt on a stretched square, its tangent, and a
failure that is reported."""
import numpy as np
import pytest

from multiscale_tow.law.transverse import TransverseMaterial
from multiscale_tow.meso import Material, build_operator, solve_static
from multiscale_tow.meso.belt import Belt
from multiscale_tow.meso.finite import PlaneStrain, compress_finite, residual, solve_finite
from multiscale_tow.meso.mesh import ellipse_outline, polygon_mesh
from multiscale_tow.meso.solve import Boundary, classify

L = 1e-4
K, MU = 1e7, 2e6                                   # Pa
MAT = TransverseMaterial.linear(axial_modulus=1e9, longitudinal_shear=1e6, vf0=0.5,
                                bulk=K, shear=MU, jt_min=0.5)
EZ = np.array([0.0, 0.0, 1.0])
PENTAGON = np.array([[0, 0], [1, 0], [1.2, 0.7], [0.4, 1.1], [-0.1, 0.6]]) * L
SQUARE = np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) * L


def _f3(F2):
    F = np.zeros(np.shape(F2)[:-2] + (3, 3))
    F[..., :2, :2] = F2
    F[..., 2, 2] = 1.0
    return F


@pytest.mark.parametrize("F", [[[1.1, 0.0], [0.0, 1.05]],      # stretch
                               [[0.9, 0.0], [0.0, 0.8]],       # compaction
                               [[1.1, 0.2], [0.0, 0.8]]],      # shear
                         ids=["stretch", "compaction", "shear"])
def test_a_homogeneous_deformation_is_reproduced_on_an_irregular_mesh(F):
    op = build_operator(polygon_mesh(PENTAGON, L / 6))
    G = np.array(F) - np.eye(2)
    exact = op.point_positions() @ G.T
    bc = Boundary(np.ones((op.n_bfaces, 2), bool), exact[op.n_cells:])
    U, info = solve_finite(op, PlaneStrain(MAT), bc)
    assert info["converged"] and info["residual"] < 1e-12
    assert np.abs(info["state"]["H"] - G).max() < 1e-12
    assert np.abs(U.reshape(-1, 2) - exact).max() < 1e-12 * L
    # and every face carries the material's stress
    P = PlaneStrain(MAT).stress(G[None])[0]
    assert np.abs(info["state"]["P"] - P).max() <= 1e-10 * np.abs(P).max()


@pytest.mark.parametrize("wall_ratio", [0.0, 1.0], ids=["uniaxial", "biaxial"])
def test_b_compaction_in_a_die_gives_the_materials_stress(wall_ratio):
    """Plate force per metre = |σyy| × current width, to round-off, at up to 30 %."""
    W = 2 * L
    rect = np.array([[0, 0], [W, 0], [W, L], [0, L]])
    strains = np.array([0.0, 0.05, 0.1, 0.2, 0.3])
    ds = compress_finite(polygon_mesh(rect, L / 5), MAT, strains, wall=W, wall_ratio=wall_ratio)
    assert ds.attrs["status"] == "completed"
    F = _f3(np.stack([np.diag([1 - wall_ratio * e, 1 - e]) for e in strains]))
    sigma = MAT.cauchy(F, EZ)
    width = 2 * W * (1 - wall_ratio * strains)
    np.testing.assert_allclose(ds.width, width, rtol=1e-12)
    np.testing.assert_allclose(ds.force, -sigma[:, 1, 1] * width, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ds.wall_force, -sigma[:, 0, 0] * 2 * L * (1 - strains),
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ds.bottom_force, ds.force, rtol=1e-9, atol=1e-9)



def test_a_laws_material_in_a_die_carries_the_law():
    """The material of a fitted law (``TransverseMaterial.from_law``) in the die, the
    test the law was measured in: plate force = p(ε) × the tow's width, from the law
    itself, to the material table's interpolation (a Toll curve of 33 knots)."""
    from multiscale_tow.law import fit
    from tests.law.test_law import synthetic_cube
    law = fit(synthetic_cube("toll"), model="toll")
    at = {"aspect_ratio": 4.0, "fiber_modulus": 3e11}
    mat = TransverseMaterial.from_law(law, at)
    W = 2 * L
    rect = np.array([[0, 0], [W, 0], [W, L], [0, L]])
    emax = law.validity["strain"]["max"]
    strains = np.linspace(0.0, emax, 6)
    ds = compress_finite(polygon_mesh(rect, L / 5), mat, strains, wall=W)
    assert ds.attrs["status"] == "completed"
    np.testing.assert_allclose(ds.force[1:], law.stress(strains[1:], **at) * 2 * W,
                               rtol=1e-5)

def _bonded_press(op, eps):
    """Symmetry planes, the top face pushed down by eps (bonded), the side free."""
    fc = op.face_centres[op.bface]
    faces = classify(op)
    top = fc[:, 1] > L * (1 - 1e-9)
    fixed = np.zeros((op.n_bfaces, 2), bool)
    value = np.zeros((op.n_bfaces, 2))
    fixed[faces.sym_x, 0] = fixed[faces.sym_y, 1] = True
    fixed[top] = True
    value[top, 1] = -eps * L
    return Boundary(fixed, value), top


def test_c_small_strain_limit_is_the_linear_model_to_second_order():
    """TransverseMaterial.linear ≈ isotropic plane strain (2D bulk K, shear μ) at small
    strain: the difference of the plate force falls as strain²."""
    small = Material(lambda e: (K + MU) * np.asarray(e, float),
                     lambda e: np.full_like(np.asarray(e, float), K + MU),
                     lateral_stiffness_ratio=1.0, lateral_ratio=(K - MU) / (K + MU),
                     shear_ratio=MU / (K + MU), floor_strain=1e-12)
    op = build_operator(polygon_mesh(SQUARE, L / 6))
    diffs = []
    for eps in (1e-3, 2e-3, 4e-3):
        bc, top = _bonded_press(op, eps)
        _, lin = solve_static(op, small, bc)
        _, fin = solve_finite(op, PlaneStrain(MAT), bc)
        assert lin["converged"] and fin["converged"]
        tr = fin["state"]["H"][:, 0, 0] + fin["state"]["H"][:, 1, 1]
        assert tr.max() < 0                      # compacted everywhere: no tension kink
        f_lin = lin["traction"][op.bface][top, 1].sum()
        f_fin = fin["reaction"][top, 1].sum()
        assert abs(f_fin - f_lin) < 2 * eps * abs(f_lin)
        diffs.append(abs(f_fin - f_lin))
    ratios = np.array(diffs[1:]) / np.array(diffs[:-1])
    np.testing.assert_allclose(ratios, 4.0, rtol=0.05)


def test_d_the_belt_adds_its_force_to_the_bulk_reaction():
    """A square stretched along x, the top free and belted: the belt (anchored at the
    symmetry plane and the pulled side) adds E_r h ε to the side's reaction, the body
    stays homogeneous. Fibres along x, so that the bulk carries tension."""
    op = build_operator(polygon_mesh(SQUARE, L / 6))
    faces = classify(op)
    fc = op.face_centres[op.bface]
    right, top = fc[:, 0] > L * (1 - 1e-9), fc[:, 1] > L * (1 - 1e-9)
    fixed = np.zeros((op.n_bfaces, 2), bool)
    value = np.zeros((op.n_bfaces, 2))
    fixed[faces.sym_x, 0] = fixed[faces.sym_y, 1] = fixed[right, 0] = True
    lam, erh = 1.02, 3e9 * 1e-5                    # E_r h [Pa·m]
    value[right, 0] = (lam - 1) * L
    law = PlaneStrain(MAT, a0=(1.0, 0.0, 0.0))
    forces = {}
    for stiffness in (0.0, erh):
        U, info = solve_finite(op, law, Boundary(fixed, value), belt=Belt(top, stiffness))
        assert info["converged"]
        H = info["state"]["H"]
        assert np.abs(H - H.mean(axis=0)).max() < 1e-9
        forces[stiffness] = info["reaction"][right, 0].sum()
    F = np.eye(2) + H.mean(axis=0)
    bulk = law.stress(F[None] - np.eye(2))[0, 0, 0] * L          # P_xx × reference side
    eps = (lam ** 2 - 1) / 2
    assert forces[0.0] == pytest.approx(bulk, rel=1e-9)
    assert forces[erh] == pytest.approx(bulk + erh * eps, rel=1e-9)
    assert np.abs(info["state"]["belt_strain"] - eps).max() < 1e-12


def test_e_tangent_matches_finite_differences_of_the_residual():
    op = build_operator(polygon_mesh(PENTAGON, L / 5))
    rng = np.random.default_rng(1)
    G = np.array([[0.1, 0.05], [0.02, -0.1]])
    U = (op.point_positions() @ G.T).ravel() + 1e-3 * L * rng.standard_normal(op.n_dofs)
    fixed = np.zeros((op.n_bfaces, 2), bool)
    fixed[::3] = True
    bc = Boundary(fixed, np.zeros((op.n_bfaces, 2)))
    belt = Belt(~fixed[:, 0], 3e4)
    law = PlaneStrain(MAT)
    R, state, J = residual(op, law, U, bc, belt)
    assert (state["belt_strain"] > 1e-3).any()
    h = 1e-6 * L
    for _ in range(3):
        v = rng.standard_normal(op.n_dofs)
        fd = (residual(op, law, U + h * v, bc, belt, jacobian=False)[0]
              - residual(op, law, U - h * v, bc, belt, jacobian=False)[0]) / (2 * h)
        assert np.abs(J @ v - fd).max() < 1e-6 * np.abs(fd).max()


def test_f_a_strain_that_does_not_converge_is_reported_not_hidden():
    top = L
    mesh = polygon_mesh(ellipse_outline(np.array([[1.5 * L, 0], [0, 0.5 * L]]), L), L / 4)
    ds = compress_finite(mesh, MAT, [0.0, 0.4], top=top, max_iterations=2, max_cutbacks=0)
    assert ds.attrs["status"] == "failed"
    assert "(strain 0.4)" in ds.attrs["message"] and "Newton" in ds.attrs["message"]
    assert ds.converged.values.tolist() == [1, 0]
    assert np.isnan(ds.force.values[1]) and ds.newton_iterations.values[1] > 0
    op = build_operator(polygon_mesh(SQUARE, L / 4))
    bc, _ = _bonded_press(op, 0.3)
    _, info = solve_finite(op, PlaneStrain(MAT), bc, max_iterations=1)
    assert not info["converged"] and "Newton" in info["error"]


def test_belt_on_a_free_tow_under_a_plate_is_in_tension():
    """A free rectangle under a frictionless plate widens: its belt stretches along the
    top and stiffens the plate force."""
    mesh = polygon_mesh(np.array([[0, 0], [2, 0], [2, 1], [0, 1]]) * L, L / 4)
    strains = [0.0, 0.05, 0.1]
    bare = compress_finite(mesh, MAT, strains)
    belted = compress_finite(mesh, MAT, strains, belt_stiffness=3e4)
    assert bare.attrs["status"] == belted.attrs["status"] == "completed"
    lam = bare.width.values / bare.width.values[0]
    assert np.isnan(bare.max_belt_strain).all()
    assert (belted.max_belt_strain[1:] > 0).all()
    assert (belted.max_belt_strain[1:] < (lam[1:] ** 2 - 1) / 2).all()   # held in
    assert (belted.force[1:] > bare.force[1:]).all()


def test_max_step_bounds_each_newton_update():
    op = build_operator(polygon_mesh(SQUARE, L / 4))
    bc, _ = _bonded_press(op, 0.05)
    cap = 1e-3 * L
    U, info = solve_finite(op, PlaneStrain(MAT), bc, max_iterations=3, max_step=cap)
    assert not info["converged"]
    assert np.abs(U).max() <= 3 * cap * (1 + 1e-12)
    U, info = solve_finite(op, PlaneStrain(MAT), bc, max_step=0.02 * L, max_iterations=60)
    assert info["converged"]


def _band_energy(jt, slope, band):
    """−∫₁^Jt pc dJt of the blended cut-off, integrated by hand."""
    x = jt - 1.0
    if x <= 0:
        return 0.0
    if x < band:
        return -slope * (x * x / 2 - x ** 3 / (6 * band))
    return -slope * (band * band / 3 + band / 2 * (x - band))


@pytest.mark.parametrize("a0", [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0)], ids=["fibre z", "fibre x"])
def test_the_tension_band_is_the_derivative_of_its_energy(a0):
    """The blend of the tension cut-off: P = ∂W/∂F of the hand-integrated energy, by
    central differences, inside the band, beyond it and in compaction (zero)."""
    from multiscale_tow.meso.finite import tension_band_pk1
    a0 = np.array(a0)
    slope, band = -3e4, 2e-3
    rng = np.random.default_rng(3)
    for stretch in (1.0005, 1.0015, 1.01, 0.99):
        F = np.diag([stretch, 1.0, 1.0]) if a0[2] else np.diag([1.0, stretch, 1.0])
        F = F + 1e-4 * rng.standard_normal((3, 3))
        P = tension_band_pk1(F, np.linalg.inv(F).T, a0, slope, band)
        h, num = 1e-8, np.zeros((3, 3))
        for i in range(3):
            for j in range(3):
                d = np.zeros((3, 3))
                d[i, j] = h
                w = [_band_energy(np.linalg.det(G) / np.linalg.norm(G @ a0), slope, band)
                     for G in (F + d, F - d)]
                num[i, j] = (w[0] - w[1]) / (2 * h)
        np.testing.assert_allclose(P, num, atol=1e-5 * abs(slope) * band + 1e-12)
        if stretch < 1:
            assert np.abs(P).max() == 0


def test_the_tension_band_makes_the_tangent_continuous_at_the_initial_area():
    """Across Jt = 1 the compaction stiffness −dpc/dJt drops to 0: with the band the
    tangent is continuous there (a jump of the material's whole bulk stiffness
    without), and in compaction the band changes nothing."""
    mat = TransverseMaterial.linear(1e9, 1e6, 0.5, bulk=K, shear=MU, jt_min=0.5)
    sharp, blended = PlaneStrain(mat), PlaneStrain(mat, tension_band=1e-3)
    below, above = (np.array([[[d, 0.0], [0.0, 0.0]]]) for d in (-1e-9, 1e-9))
    jump = np.abs(sharp.tangent(above)[1] - sharp.tangent(below)[1]).max()
    assert jump == pytest.approx(K, rel=1e-3)
    assert np.abs(blended.tangent(above)[1] - blended.tangent(below)[1]).max() < 1e-4 * K
    comp = np.array([[[-0.05, 0.01], [0.0, -0.1]]])
    np.testing.assert_array_equal(blended.stress(comp), sharp.stress(comp))
    with pytest.raises(ValueError, match="tension_band"):
        PlaneStrain(mat, tension_band=-1.0)


def test_a_plate_position_that_fails_with_the_belt_is_solved_by_continuation(monkeypatch):
    """Where the whole belt fails, the position is solved again through the fractions
    of ``BELT_CONTINUATION``, each from the last state, and the answer is the solve
    with the whole belt; a failure on the way is returned as a failure."""
    import multiscale_tow.meso.finite as fin
    calls = []

    def once(pr, eps, U_start, active):
        calls.append((pr.belt.stiffness, U_start.copy()))
        if len(calls) == 1:                       # the direct solve fails
            return None, active, 3, 1, {"converged": False}
        return U_start + 1.0, active, 2, 1, {"converged": True, "k": pr.belt.stiffness}

    monkeypatch.setattr(fin, "_at_plate_once", once)
    pr = fin._Press(None, None, None, Belt(np.ones(2, bool), 100.0), 1.0, None, 0.0,
                    1e-9, 25, 30)
    U, act, iters, loops, info = fin._at_plate(pr, 0.01, np.zeros(2), np.zeros(2, bool))
    fractions = [k / 100.0 for k, _ in calls[1:]]
    assert fractions == pytest.approx(list(fin.BELT_CONTINUATION), rel=1e-12)
    assert fin.BELT_CONTINUATION[-1] == 1.0 and info["k"] == 100.0
    # each solve starts where the last ended
    for n, (_, start) in enumerate(calls[1:]):
        np.testing.assert_array_equal(start, np.full(2, float(n)))
    np.testing.assert_array_equal(U, np.full(2, float(len(fin.BELT_CONTINUATION))))
    assert iters == 3 + 2 * len(fin.BELT_CONTINUATION)
    # a fraction that fails fails the position
    calls.clear()
    monkeypatch.setattr(fin, "_at_plate_once", lambda pr, e, U0, a: (
        calls.append(1) or (None, a, 1, 1, {"converged": False})))
    assert fin._at_plate(pr, 0.01, np.zeros(2), np.zeros(2, bool))[0] is None
    assert len(calls) == 2
