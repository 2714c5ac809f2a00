"""The meso finite volumes against exact and independent solutions: patch tests,
a manufactured solution, a finite-element reference (scikit-fem), force balance and
mesh convergence of the plate force on a tow."""
import numpy as np
import pytest

import fipy
from fipy.meshes.mesh2D import Mesh2D

import multiscale_tow as mt
from multiscale_tow.meso import Material, build_operator, compress, solve_static
from multiscale_tow.meso.mesh import polygon_mesh, polygon_triangles, quarter_outline, triangle_mesh
from multiscale_tow.meso.solve import Boundary, classify
from multiscale_tow.micro.model import build_model

E, NU = 10e9, 0.3
L = 1e-4
SQUARE = np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) * L


def _distorted_quads(n=6, seed=0):
    g = fipy.Grid2D(nx=n, ny=n, dx=L / n, dy=L / n)
    v = np.asarray(g.vertexCoords).copy()
    inner = (v[0] > 1e-9 * L) & (v[0] < L * (1 - 1e-9)) & (v[1] > 1e-9 * L) & (v[1] < L * (1 - 1e-9))
    v[:, inner] += np.random.default_rng(seed).uniform(-0.25, 0.25, (2, inner.sum())) * L / n
    return Mesh2D(v, np.asarray(g.faceVertexIDs), np.asarray(g.cellFaceIDs))


MESHES = {
    "gmsh triangles": lambda: polygon_mesh(SQUARE, L / 7),
    "FiPy Grid2D": lambda: fipy.Grid2D(nx=7, ny=5, dx=L / 7, dy=L / 5),
    "FiPy Tri2D": lambda: fipy.Tri2D(nx=4, ny=3, dx=L / 4, dy=L / 3),
    "distorted quadrilaterals": _distorted_quads,
}
G = np.array([[0.01, 0.003], [-0.002, -0.02]])     # a displacement gradient


@pytest.mark.parametrize("name", MESHES)
def test_patch_uniform_strain_displacement_bcs(name):
    """u = G x on every boundary face: every cell reproduces it to round-off."""
    op = build_operator(MESHES[name]())
    exact = op.point_positions() @ G.T
    bc = Boundary(np.ones((op.n_bfaces, 2), bool), exact[op.n_cells:])
    U, info = solve_static(op, Material.isotropic(E, NU), bc)
    assert info["converged"]
    assert np.abs(U.reshape(-1, 2) - exact).max() <= 1e-8 * np.abs(exact).max()


@pytest.mark.parametrize("name", ["gmsh triangles", "distorted quadrilaterals", "FiPy Tri2D"])
def test_patch_uniaxial_stress_traction_bcs(name):
    """Symmetry planes, a pressure S on top, a free side: plane-strain uniaxial stress."""
    op = build_operator(MESHES[name]())
    faces = classify(op)
    fc = op.face_centres[op.bface]
    top = fc[:, 1] > L * (1 - 1e-9)
    S = 5e6
    fixed = np.zeros((op.n_bfaces, 2), bool)
    value = np.zeros((op.n_bfaces, 2))
    fixed[faces.sym_x, 0] = True
    fixed[faces.sym_y, 1] = True
    value[top, 1] = -S                            # traction t = σ n = (0, −S)
    U, info = solve_static(op, Material.isotropic(E, NU), Boundary(fixed, value))
    assert info["converged"]
    exx, eyy = S * NU * (1 + NU) / E, -S * (1 - NU ** 2) / E
    exact = op.point_positions() * np.array([exx, eyy])
    assert np.abs(U.reshape(-1, 2) - exact).max() <= 1e-8 * np.abs(exact).max()
    s = info["stress"]
    np.testing.assert_allclose(s[:, 1], -S, rtol=1e-8)
    assert np.abs(s[:, [0, 2]]).max() <= 1e-8 * S


def _manufactured_error(h):
    """L2 error of u = φ (1, 1), φ = sin(πx/L) sin(πy/L) ·1e-7 m, Dirichlet boundary."""
    op = build_operator(polygon_mesh(SQUARE, h))
    lam = E * NU / ((1 + NU) * (1 - 2 * NU))
    mu = E / (2 * (1 + NU))
    k = np.pi / L
    amp = 1e-7

    def phi(p):
        return amp * np.sin(k * p[:, 0]) * np.sin(k * p[:, 1])

    cc = op.cell_centres
    psi = amp * np.cos(k * cc[:, 0]) * np.cos(k * cc[:, 1])
    ph = phi(cc)
    # div σ = μ ∇²u + (λ + μ) ∇(∇·u); the body force balances it
    comp = -(mu * (-2 * k * k * ph) + (lam + mu) * k * k * (psi - ph))
    body = np.stack([comp, comp], axis=1)
    pts = op.point_positions()
    exact = np.repeat(phi(pts)[:, None], 2, axis=1)
    bc = Boundary(np.ones((op.n_bfaces, 2), bool), exact[op.n_cells:])
    U, info = solve_static(op, Material.isotropic(E, NU), bc, body=body)
    assert info["converged"]
    err = U.reshape(-1, 2)[:op.n_cells] - exact[:op.n_cells]
    w = op.cell_volumes[:, None]
    return np.sqrt(np.sum(w * err ** 2) / np.sum(w * exact[:op.n_cells] ** 2))


def test_manufactured_solution_second_order():
    h = np.array([L / 8, L / 16, L / 32])
    err = np.array([_manufactured_error(x) for x in h])
    order = np.polyfit(np.log(h), np.log(err), 1)[0]
    assert err[-1] < 2e-3
    assert order >= 1.8, (err, order)


def _quarter_tow(semi_axes=(0.2e-3, 0.05e-3)):
    scene = mt.Scene.paper().replace({"tow.semi_axes": list(semi_axes)})
    poly = quarter_outline(build_model(scene).X, scene.tow.fiber_diameter)
    return poly, float(poly[:, 1].max())


def test_bonded_plate_matches_finite_elements():
    """A plate bonded to the flat top of a tow outline (linear, isotropic): the reaction
    of the FV model and of scikit-fem's P2 elements on the same triangles converge to
    the same force, from both sides."""
    skfem = pytest.importorskip("skfem")
    from skfem.models.elasticity import lame_parameters, linear_elasticity
    poly, top = _quarter_tow()
    delta = 1e-3 * top
    forces = []
    for cells in (8, 16):
        xy, tri = polygon_triangles(poly, top / cells)
        op = build_operator(triangle_mesh(xy, tri))
        faces = classify(op)
        plate = faces.top & (op.face_centres[op.bface, 1] > top * (1 - 1e-9))
        fixed = np.zeros((op.n_bfaces, 2), bool)
        value = np.zeros((op.n_bfaces, 2))
        fixed[faces.sym_x, 0] = fixed[faces.sym_y, 1] = fixed[plate, 1] = True
        value[plate, 1] = -delta
        U, info = solve_static(op, Material.isotropic(E, NU), Boundary(fixed, value))
        t = info["traction"][op.bface]
        f_fv = -t[plate, 1].sum()
        assert abs(t[faces.sym_y, 1].sum() - f_fv) <= 1e-8 * f_fv      # balance

        m = skfem.MeshTri(xy.T.copy(), tri.T.copy())
        basis = skfem.Basis(m, skfem.ElementVector(skfem.ElementTriP2()))
        K = skfem.asm(linear_elasticity(*lame_parameters(E, NU)), basis)
        ends = m.p[:, m.facets]
        on = {"x": np.all(np.abs(ends[0]) < 1e-12 * top, axis=0),
              "y": np.all(np.abs(ends[1]) < 1e-12 * top, axis=0),
              "top": np.all(ends[1] > top * (1 - 1e-9), axis=0)}
        Dx = basis.get_dofs(np.flatnonzero(on["x"])).all("u^1")
        Dy = basis.get_dofs(np.flatnonzero(on["y"])).all("u^2")
        Dp = basis.get_dofs(np.flatnonzero(on["top"])).all("u^2")
        x = np.zeros(K.shape[0])
        x[Dp] = -delta
        u = skfem.solve(*skfem.condense(K, np.zeros_like(x), x=x,
                                        D=np.unique(np.concatenate([Dx, Dy, Dp]))))
        f_fe = -(K @ u)[Dp].sum()
        forces.append((f_fv, f_fe))
    (fv8, fe8), (fv16, fe16) = forces
    assert fv8 < fv16 < fe16 < fe8                      # bracketed, both converging
    assert abs(fv16 - fe16) / fe16 < 0.005


def test_plate_on_tow_balance_and_mesh_convergence():
    """Frictionless plate on a tow outline: plate force = support reaction at every
    increment, and the force converges under mesh refinement (order measured)."""
    poly, top = _quarter_tow()
    strains = np.array([0.0, 0.015, 0.03])
    mat = Material(lambda e: 1e11 * e + 2e12 * e * e, lambda e: 1e11 + 4e12 * e,
                   shear_ratio=0.1)
    F = []
    for cells in (8, 16, 32):
        ds = compress(polygon_mesh(poly, top / cells), mat, strains, top=top)
        assert ds.attrs["status"] == "completed"
        assert (ds.converged == 1).all()
        np.testing.assert_allclose(ds.bottom_force.values, ds.force.values, rtol=1e-8, atol=0)
        F.append(ds.force.values[-1])
    d1, d2 = abs(F[1] - F[0]), abs(F[2] - F[1])
    order = np.log2(d1 / d2)
    # measured here: order 1.4 (the plate edge is a stress singularity: first order
    # is what a plate force on a smooth mesh can give); 0.3 % off the 64-cell force
    assert d2 < 0.01 * F[2]
    assert order > 1.0, (F, order)


def test_a_failed_meso_increment_is_reported_not_hidden():
    """A material that breaks down (NaN stress beyond 1 % strain): the run stops with a
    message naming the increment, the increments after it are not converged."""
    poly, top = _quarter_tow()
    bad = Material(lambda e: np.where(e > 0.01, np.nan, 1e11 * e),
                   lambda e: np.where(e > 0.01, np.nan, 1e11 + 0 * e))
    ds = compress(polygon_mesh(poly, top / 4), bad, np.linspace(0, 0.03, 7), top=top,
                  max_cutbacks=2)
    assert ds.attrs["status"] == "failed"
    assert "did not converge" in ds.attrs["message"] and "increment" in ds.attrs["message"]
    conv = ds.converged.values
    assert conv[0] == 1 and conv[-1] == 0
    assert np.isnan(ds.force.values[conv == 0]).all()
