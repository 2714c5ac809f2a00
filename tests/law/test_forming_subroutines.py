"""The finite-strain tow material: its Python reference (energy, stresses, tangent)
and the Abaqus subroutines (VUMAT, finite-strain UMAT) run through a Fortran driver."""
import os
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest

from multiscale_tow.law import fit
from multiscale_tow.law.transverse import TransverseMaterial, props
from tests.law.test_law import synthetic_cube

AT = {"aspect_ratio": 4.0, "fiber_modulus": 3e11}
DATA = Path(__file__).resolve().parents[2] / "multiscale_tow" / "data"
# VUMAT order 11, 22, 33, 12, 23, 31; UMAT order 11, 22, 33, 12, 13, 23
VU = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (2, 0))
UM = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
#: round-off of a stress under a rotation: E1 (I4 - 1) with I4 off by a few ulps
ROUND = 1e-15


@pytest.fixture(scope="module")
def material():
    law = fit(synthetic_cube("toll"), model="toll")
    return TransverseMaterial.from_law(law, AT)


@pytest.fixture(scope="module")
def stiffened(material):
    """The law's material with a shear modulus that grows with compaction,
    μ = μ₀ (1 + 40 (1 − Jt)²), and a shear stiffening ν = 30 μ₀: every term of the
    form is live."""
    from dataclasses import replace
    t = material.knots
    mu0 = float(material.shear[0])
    return replace(material, shear=mu0 * (1 + 40 * (1 - t) ** 2),
                   shear_slope=-80 * mu0 * (1 - t), shear_stiffening=30 * mu0)


@pytest.fixture(params=["law", "stiffened"])
def either(request, material, stiffened):
    return material if request.param == "law" else stiffened


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def compacted(eps, lateral=0.0, shear=0.0):
    F = np.diag([1.0, 1.0 - lateral, 1.0 - eps])
    F[0, 1] = shear
    return F


# -- the Python reference ----------------------------------------------------------------
def test_stress_is_the_derivative_of_the_energy(either):
    material = either
    rng = np.random.default_rng(1)
    for _ in range(5):
        F = compacted(0.03, 0.01) + 0.02 * rng.standard_normal((3, 3))
        P = material.kirchhoff(F) @ np.linalg.inv(F).T        # first Piola-Kirchhoff
        h, num = 1e-7, np.zeros((3, 3))
        for i in range(3):
            for j in range(3):
                d = np.zeros((3, 3))
                d[i, j] = h
                num[i, j] = (material.energy(F + d) - material.energy(F - d)) / (2 * h)
        np.testing.assert_allclose(num, P, atol=1e-6 * np.abs(P).max())
        np.testing.assert_allclose(material.pk2(F), np.linalg.inv(F) @ P, rtol=1e-12,
                                   atol=1e-12 * np.abs(P).max())


def test_no_stress_and_no_energy_in_the_reference_state(either):
    material = either
    assert np.abs(material.cauchy(np.eye(3))).max() == 0
    assert material.energy(np.eye(3)) == 0


def test_plate_compaction_is_the_pressure_and_the_distortion_term(material):
    """F = diag(1, 1, λ): Jt = λ, β = (1 − λ)²/(2λ), σ33 = −pc − (−μ'β + μ(1/λ² − 1)/2),
    σ22 = −pc + μ'β + μ(1/λ² − 1)/2, σ11 = 0 (no fibre stretch)."""
    eps = np.linspace(0.002, 0.05, 25)
    lam = 1 - eps
    F = np.array([compacted(e) for e in eps])
    sig = material.cauchy(F)
    pc = material.pressure_at(lam)
    mu, dmu = material._mu(lam)
    beta = (1 - lam) ** 2 / (2 * lam)
    distortion = -dmu * beta + mu * (1 / lam ** 2 - 1) / 2
    np.testing.assert_allclose(sig[:, 2, 2], -pc - distortion, rtol=1e-12)
    np.testing.assert_allclose(sig[:, 1, 1], -pc + dmu * beta + mu * (1 / lam ** 2 - 1) / 2,
                               rtol=1e-12)
    np.testing.assert_allclose(sig[:, 0, 0], 0, atol=1e-12 * pc.max())


def test_plate_compaction_gives_the_law_back(material):
    """The material of a law, compacted as the law was measured (F = diag(1, 1, λ)),
    carries the law's pressure: σ33 = −p(1 − λ), between the table's knots too; its
    shear modulus is constant, the given fraction of the largest that keeps pc ≥ 0."""
    law = fit(synthetic_cube("toll"), model="toll")
    emax = law.validity["strain"]["max"]
    eps = np.linspace(emax / 400, emax, 400)
    sig = material.cauchy(np.array([compacted(e) for e in eps]))
    # between the knots: the cubic Hermite table of a Toll curve (33 knots) is within
    # 1e-6 of it; at the knots the plate stress is the law to round-off
    np.testing.assert_allclose(-sig[:, 2, 2], law.stress(eps, **AT), rtol=1e-5)
    lam = material.knots[1:]
    at_knots = material.cauchy(np.array([compacted(1 - x) for x in lam]))[:, 2, 2]
    np.testing.assert_allclose(-at_knots, law.stress(1 - lam, **AT), rtol=1e-12)
    assert np.all(material.shear == material.shear[0]) and np.all(material.shear_slope == 0)
    # μ_max from the law alone: the smallest of p'(0) and p / a over the table
    knots = np.linspace(0, emax, 33)
    a = (1 / (1 - knots[1:]) ** 2 - 1) / 2
    mu_max = min(float(law.tangent(0.0, **AT)), float(np.min(law.stress(knots[1:], **AT) / a)))
    assert material.shear[0] == pytest.approx(0.1 * mu_max, rel=1e-12)
    assert np.all(material.pressure[1:] > 0) and np.all(material.pressure_slope < 0)


def test_a_shear_ratio_the_law_cannot_carry_is_refused():
    from multiscale_tow.law.export import ExportError
    law = fit(synthetic_cube("toll"), model="toll")
    for bad in (1.0, -0.1, float("nan")):
        with pytest.raises(ExportError, match="shear ratio"):
            TransverseMaterial.from_law(law, AT, shear_ratio=bad)
    m = TransverseMaterial.from_law(law, AT, shear_ratio=0.9)
    assert np.all(m.pressure[1:] > 0)


def test_objectivity(either):
    material = either
    F = compacted(0.04, 0.01, 0.05)
    Q = rotation([1, 2, 3], 0.7)
    # round-off in I4 - 1 is amplified by the stiff fibre: E1 times the machine epsilon
    np.testing.assert_allclose(material.cauchy(Q @ F), Q @ material.cauchy(F) @ Q.T,
                               atol=ROUND * material.axial_modulus)
    assert material.energy(Q @ F) == pytest.approx(material.energy(F), rel=1e-13)


def tangent_by_differences(m, F, h=1e-7):
    """DDSDDE by F̂ = F ± (h/2)(e_i e_jᵀ + e_j e_iᵀ) F, central differences of τ / J."""
    J = np.linalg.det(F)
    out = np.zeros((6, 6))
    for c, (i, j) in enumerate(UM):
        E = np.zeros((3, 3))
        E[i, j] += h / 2
        E[j, i] += h / 2
        d = (m.kirchhoff(F + E @ F) - m.kirchhoff(F - E @ F)) / (2 * h * J)
        out[:, c] = [d[k, m_] for k, m_ in UM]
    return out


def test_the_tangent_is_the_derivative_of_the_stress(either):
    material = either
    for F in (compacted(0.03), compacted(0.04, 0.02, 0.1) @ rotation([0, 1, 1], 0.3)):
        T = material.tangent(F)
        np.testing.assert_allclose(T, tangent_by_differences(material, F),
                                   atol=1e-6 * np.abs(T).max())
        np.testing.assert_allclose(T, T.T, atol=1e-10 * np.abs(T).max())


def test_pure_shear_of_a_stiffened_material_is_its_form(stiffened):
    """F = diag(1, 1/λ, λ) (constant area, Jt = 1): γ = ln(λ2/λ3) = −2 ln λ,
    β = cosh γ − 1; the deviator σ22 − σ33 = 2 (μ(1) + ν β) sinh γ, the mean transverse
    pressure −μ'(1) β (pc(1) = 0), no fibre stress: computed here from the form, not
    from the code's invariants."""
    m = stiffened
    lam = np.linspace(0.99, 0.75, 13)
    F = np.array([np.diag([1.0, 1.0 / x, x]) for x in lam])
    sig = m.cauchy(F)
    g = -2 * np.log(lam)
    beta = np.cosh(g) - 1
    mu1, dmu1 = float(m.shear[0]), float(m.shear_slope[0])
    scale = np.abs(sig).max()
    np.testing.assert_allclose(sig[:, 1, 1] - sig[:, 2, 2],
                               2 * (mu1 + m.shear_stiffening * beta) * np.sinh(g),
                               rtol=1e-12)
    np.testing.assert_allclose(-(sig[:, 1, 1] + sig[:, 2, 2]) / 2, -dmu1 * beta,
                               rtol=1e-10, atol=1e-12 * scale)
    np.testing.assert_allclose(sig[:, 0, 0], 0, atol=1e-12 * scale)
    # the energy of the distortion alone: μ(1) β + ν β² / 2
    np.testing.assert_allclose(m.energy(F), mu1 * beta + m.shear_stiffening * beta ** 2 / 2,
                               rtol=1e-12)


def test_a_distorted_state_has_no_stress_jump_where_it_crosses_jt_one(stiffened):
    """μ continues beyond Jt = 1 with its value and slope there, so the stress of a
    distorted state (β > 0) is continuous in Jt, and its slope too: the stress across
    Jt = 1 ± δ is its linear interpolation to O(δ²)."""
    from dataclasses import replace
    t = stiffened.knots
    mu0 = float(stiffened.shear[0])
    m = replace(stiffened, shear=mu0 * (1 + 3 * (1 - t)), shear_slope=np.full(t.size, -3 * mu0))
    a = 1.2                                           # distortion: l2 / l3 = a²
    def sig(jt):
        r = np.sqrt(jt)
        return m.cauchy(np.diag([1.0, r * a, r / a]))
    d = 1e-5
    lo, mid, hi = sig(1 - d), sig(1.0), sig(1 + d)
    scale = np.abs(mid).max()
    assert np.abs(hi - lo).max() < 1e-3 * scale       # no jump (it was μ'(1) β-sized)
    mu1, s1 = float(m.shear[0]), float(m.shear_slope[0])
    assert m.shear_at(1.1) == pytest.approx(mu1 * np.exp(s1 * 0.1 / mu1), rel=1e-12)
    # the tension side's μ keeps the exact derivative (the energy's stress, above)
    np.testing.assert_allclose(m._mu(np.array([1.0 + 1e-12]))[1], s1, rtol=1e-6)


def test_a_negative_shear_stiffening_is_refused(material):
    from dataclasses import replace
    with pytest.raises(ValueError, match="shear_stiffening"):
        replace(material, shear_stiffening=-1.0)


def test_tangent_is_positive_definite_over_the_reference_law_validity():
    """The law of data/reference_cube.nc (Toll), at the middle of its factors: the
    Jaumann tangent of plate and biaxial compaction is positive definite at every
    strain of the validity (0 < ε ≤ 5 %)."""
    import xarray as xr
    with xr.open_dataset(DATA.parents[1] / "data" / "reference_cube.nc") as cube:
        cube = cube.load()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        law = fit(cube)
    m = TransverseMaterial.from_law(law, {}, defaults="middle")
    emax = law.validity["strain"]["max"]
    for eps in np.linspace(emax / 50, emax, 50):
        for F in (compacted(eps), compacted(eps, eps / 2), compacted(eps, 0, 0.05)):
            T = m.tangent(F)
            assert np.linalg.eigvalsh((T + T.T) / 2).min() > 0, (eps, F)


# -- the subroutines through a driver ----------------------------------------------------
def _gfortran():
    exe = shutil.which("gfortran")
    if exe is None:
        msg = "gfortran is not installed (apt-get install gfortran)"
        if os.environ.get("MULTISCALE_TOW_REQUIRE_REFERENCES", "") not in ("", "0"):
            pytest.fail(msg)
        pytest.skip(msg)
    return exe


def _build(tmp, source, which):
    d = tmp
    (d / "ABA_PARAM.INC").write_text("      IMPLICIT REAL*8 (A-H,O-Z)\n"
                                     "      PARAMETER (NPRECD=2)\n")
    (d / "vaba_param.inc").write_text("      implicit real*8 (a-h,o-z)\n")
    exe = d / which.lower()
    subprocess.run([_gfortran(), "-O2", "-cpp", f"-DDRIVE_{which}", "-I", str(d), "-o", str(exe),
                    str(Path(__file__).with_name("forming_drivers.f")), str(source)],
                   check=True, capture_output=True, text=True)
    return exe


def _run(exe, lines):
    res = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True,
                         text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    return np.array([[float(v) for v in ln.split()] for ln in res.stdout.splitlines()])


def _nums(values):
    return " ".join(repr(float(v)) for v in np.ravel(values))


@pytest.fixture(scope="module")
def umat(tmp_path_factory, material):
    exe = _build(tmp_path_factory.mktemp("umat_fs"), DATA / "umat_tow_fs.f", "UMAT")

    def run(Fs, mat=material):
        pr = props(mat)[0]
        out = _run(exe, [str(len(pr)), _nums(pr), str(len(Fs))] + [_nums(F) for F in Fs])
        return out[:, :6], out[:, 6:42].reshape(-1, 6, 6).transpose(0, 2, 1), \
            out[:, 42:48], out[:, 48]
    return run


@pytest.fixture(scope="module")
def vumat(tmp_path_factory, material):
    exe = _build(tmp_path_factory.mktemp("vumat"), DATA / "vumat_tow.f", "VUMAT")

    def run(Fs, density=1.0, step_time=1.0, strain_inc=None, stress_old=None,
            mat=material):
        pr = props(mat)[0]
        lines = [str(len(pr)), _nums(pr), str(len(Fs)), f"{step_time!r} {step_time!r}"]
        for k, F in enumerate(Fs):
            R, U = polar(F)
            dens = np.broadcast_to(density, len(Fs))[k]
            inc = np.zeros(6) if strain_inc is None else strain_inc[k]
            old = np.zeros(6) if stress_old is None else stress_old[k]
            lines.append(" ".join([repr(float(dens)), _nums([U[i, j] for i, j in VU]),
                                   _nums([F[0, 0], F[1, 1], F[2, 2], F[0, 1], F[1, 2],
                                          F[2, 0], F[1, 0], F[2, 1], F[0, 2]]),
                                   _nums(inc), _nums(old), "0.0"]))
        out = _run(exe, lines)
        return out[:, :6], out[:, 6:12], out[:, 12]
    return run


def shears():
    """Transverse pure shear at constant area, with compaction, and with a transverse
    expansion (Jt = 1.02: the material's tension side)."""
    lam = np.linspace(0.98, 0.8, 6)
    return ([np.diag([1.0, 1.0 / x, x]) for x in lam]
            + [np.diag([1.0, 1.0 / x ** 0.5, x]) for x in lam]
            + [np.diag([1.0, 1.02 / x, x]) for x in lam])


def polar(F):
    w, V = np.linalg.eigh(F.T @ F)
    U = V @ np.diag(np.sqrt(w)) @ V.T
    return F @ np.linalg.inv(U), U


def voigt(s, order):
    return np.array([s[i, j] for i, j in order])


def compactions():
    eps = np.linspace(0.002, 0.05, 12)
    return [compacted(e) for e in eps] + [compacted(e, e / 2) for e in eps]


@pytest.mark.parametrize("which", ["law", "stiffened"])
def test_umat_compaction_matches_the_python_material(umat, which, request):
    material = request.getfixturevalue("material" if which == "law" else "stiffened")
    Fs = compactions() + shears()
    stress, ddsdde, statev, sse = umat(Fs, mat=material)
    for F, s, d, st, e in zip(Fs, stress, ddsdde, statev, sse):
        ref = voigt(material.cauchy(F), UM)
        np.testing.assert_allclose(s, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
        T = material.tangent(F)
        np.testing.assert_allclose(d, T, rtol=1e-10, atol=1e-10 * np.abs(T).max())
        lf, vf, jt, a = material.state(F)
        np.testing.assert_allclose(st, [lf, vf, jt, *a], rtol=1e-12)
        assert e == pytest.approx(material.energy(F) / np.linalg.det(F), rel=1e-10)


def test_umat_tangent_is_the_finite_difference_of_its_stress(umat, material):
    F = compacted(0.04, 0.01, 0.08) @ rotation([1, 1, 0], 0.4)
    h = 1e-6
    J = np.linalg.det(F)
    cols = []
    for i, j in UM:
        E = np.zeros((3, 3))
        E[i, j] += h / 2
        E[j, i] += h / 2
        (sp,), (sm,) = umat([F + E @ F])[0], umat([F - E @ F])[0]
        Jp, Jm = np.linalg.det(F + E @ F), np.linalg.det(F - E @ F)
        cols.append((sp * Jp - sm * Jm) / (2 * h * J))        # of τ / J
    d = umat([F])[1][0]
    np.testing.assert_allclose(d, np.array(cols).T, atol=1e-6 * np.abs(d).max())


@pytest.mark.parametrize("which", ["law", "stiffened"])
def test_vumat_compaction_matches_the_python_material(vumat, which, request):
    material = request.getfixturevalue("material" if which == "law" else "stiffened")
    Fs = compactions() + shears()
    stress, state, _ = vumat(Fs, mat=material)
    for F, s, st in zip(Fs, stress, state):
        ref = voigt(material.cauchy(F), VU)
        np.testing.assert_allclose(s, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
        lf, vf, jt, a = material.state(F)
        np.testing.assert_allclose(st, [lf, vf, jt, *a], rtol=1e-12, atol=1e-15)


def test_vumat_rigid_rotation_of_a_compacted_state(vumat, material):
    F = compacted(0.04, 0.01)
    Q = rotation([1, -2, 0.5], 1.1)
    (s0, s1), (st0, st1), _ = vumat([F, Q @ F])
    np.testing.assert_allclose(s1, s0, rtol=1e-12, atol=ROUND * material.axial_modulus)
    np.testing.assert_allclose(st1, st0, rtol=1e-12, atol=1e-15)
    # the global stress rotates: R σ_corot Rᵀ = Q σ(F) Qᵀ, and nothing spurious
    R, _ = polar(Q @ F)
    corot = np.zeros((3, 3))
    for k, (i, j) in enumerate(VU):
        corot[i, j] = corot[j, i] = s1[k]
    sig = material.cauchy(F)
    np.testing.assert_allclose(R @ corot @ R.T, Q @ sig @ Q.T,
                               atol=ROUND * material.axial_modulus)


def test_vumat_fibre_direction_follows_simple_shear(vumat):
    gammas = np.linspace(0.0, 0.5, 6)
    Fs = [np.array([[1, 0, 0], [g, 1, 0], [0, 0, 0.96]]) for g in gammas]
    _, state, _ = vumat(Fs)
    for F, st in zip(Fs, state):
        R, _ = polar(F)
        a = F[:, 0] / np.linalg.norm(F[:, 0])
        np.testing.assert_allclose(R @ st[3:6], a, atol=1e-12)
        assert st[0] == pytest.approx(np.linalg.norm(F[:, 0]), rel=1e-12)


def test_vumat_internal_energy_is_the_integral_of_the_stress_power(vumat, material):
    """e = W/(ρ J) against ∫ σ:D / ρ dt along a compaction with shear and rotation
    (ρ the current density, ρ0 / J)."""
    rho0 = 1350.0
    t = np.linspace(0.0, 1.0, 2001)

    def F(s):
        return rotation([0, 0, 1], 0.5 * s) @ np.array(
            [[1.0 + 0.01 * s, 0.1 * s, 0], [0, 1 - 0.02 * s, 0], [0, 0.05 * s, 1 - 0.04 * s]])
    Fs = np.array([F(s) for s in t])
    dF = np.gradient(Fs, t, axis=0)
    L = dF @ np.linalg.inv(Fs)
    D = (L + np.swapaxes(L, 1, 2)) / 2
    power = np.einsum("nij,nij->n", material.kirchhoff(Fs), D) / rho0
    integral = np.sum((power[1:] + power[:-1]) / 2 * np.diff(t))
    J = np.linalg.det(Fs[-1])
    _, _, e = vumat([Fs[-1]], density=rho0 / J)
    assert e[0] == pytest.approx(integral, rel=1e-5)
    assert e[0] == pytest.approx(material.energy(Fs[-1]) / rho0, rel=1e-12)


def test_vumat_block_of_four_equals_four_single_calls(vumat):
    Fs = [compacted(0.01), compacted(0.03, 0.01), compacted(0.05, 0, 0.2),
          rotation([1, 1, 1], 0.3) @ compacted(0.02, 0.02)]
    dens = np.array([1.0, 2.0, 3.0, 4.0])
    block = vumat(Fs, density=dens)
    for k, F in enumerate(Fs):
        one = vumat([F], density=dens[k])
        for b, o in zip(block, one):
            np.testing.assert_array_equal(b[k], o[0])


def test_vumat_packaging_call_is_linear_with_the_initial_moduli(vumat, material):
    C0 = material.tangent(np.eye(3))            # UMAT order, engineering shear
    inc = np.array([[1e-4, -2e-4, 3e-4, 1e-4, -1e-4, 2e-4]])    # VUMAT order, tensor shear
    old = np.array([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]])
    stress, state, _ = vumat([np.eye(3)], step_time=0.0, strain_inc=inc, stress_old=old)
    strain = np.zeros((3, 3))
    for k, (i, j) in enumerate(VU):
        strain[i, j] = strain[j, i] = inc[0, k]
    eng = np.array([strain[i, j] * (1 if i == j else 2) for i, j in UM])
    s = C0 @ eng
    full = np.zeros((3, 3))
    for k, (i, j) in enumerate(UM):
        full[i, j] = full[j, i] = s[k]
    np.testing.assert_allclose(stress[0], old[0] + voigt(full, VU), rtol=1e-12)
    np.testing.assert_allclose(state[0], [1, material.vf0, 1, 1, 0, 0])


def test_the_two_subroutines_share_one_kernel_in_72_columns():
    texts = {n: (DATA / n).read_text() for n in ("vumat_tow.f", "umat_tow_fs.f")}
    marker = "C  Kernel of the finite-strain tow material"
    kernels = {n: t[t.index(marker):] for n, t in texts.items()}
    assert kernels["vumat_tow.f"] == kernels["umat_tow_fs.f"]
    for n, t in texts.items():
        assert max(len(ln) for ln in t.splitlines()) <= 72, n


# -- the writer ------------------------------------------------------------------------
@pytest.mark.parametrize("solver", ["explicit", "standard"])
def test_the_deck_carries_the_material_constants(tmp_path, material, solver):
    from multiscale_tow.law.export.vumat import read_constants as read_abaqus
    from multiscale_tow.law.export.vumat import write_umat_fs, write_vumat
    from multiscale_tow.law.transverse import from_props
    law = fit(synthetic_cube("toll"), model="toll")
    write = write_vumat if solver == "explicit" else write_umat_fs
    deck, source = write(law, tmp_path / "tow.inp", AT, units="SI")
    assert source.name == ("vumat_tow.f" if solver == "explicit" else "umat_tow_fs.f")
    parsed = read_abaqus(deck)
    written = from_props(parsed["constants"])
    np.testing.assert_allclose(written.knots, material.knots, rtol=1e-15)
    F = compacted(0.05, 0.01)
    np.testing.assert_allclose(written.cauchy(F), material.cauchy(F), rtol=1e-14,
                               atol=1e-14 * np.abs(material.cauchy(F)).max())
    text = deck.read_text()
    assert parsed["depvar"] == 6 and "*DENSITY" in text and "*ORIENTATION" in text
    assert ("C3D8R" in text) == (solver == "explicit")
    assert "DEFINITION=SMOOTH STEP" in text and "assumed" in text
    # mm-s-tonne: stresses in MPa
    deck2 = write(law, tmp_path / "mm.inp", AT, units="mm-s-tonne", copy_source=False)[0]
    assert read_abaqus(deck2)["constants"][0] == pytest.approx(
        material.axial_modulus * 1e-6, rel=1e-14)


def test_a_law_without_fibre_modulus_needs_an_axial_modulus():
    from multiscale_tow.law.export import ExportError
    from tests.law.test_export import power_law
    law = power_law()
    law.vf0 = {"coefficients": [float(np.log(0.5))]}
    with pytest.raises(ExportError, match="axial_modulus"):
        TransverseMaterial.from_law(law, {})
    m = TransverseMaterial.from_law(law, {}, axial_modulus=1e11)
    assert m.axial_modulus == 1e11           # given: used as it is


@pytest.mark.parametrize("which", ["umat", "vumat"])
def test_the_subroutines_refuse_a_negative_stiffening_or_a_wrong_count(which, stiffened,
                                                                      tmp_path_factory):
    """NPROPS is 4 + 5K or 5 + 5K (ν last, ≥ 0): anything else stops the analysis with
    a message (the driver's XIT / XPLB_EXIT stop with code 3)."""
    src, name = ((DATA / "umat_tow_fs.f", "UMAT") if which == "umat"
                 else (DATA / "vumat_tow.f", "VUMAT"))
    exe = _build(tmp_path_factory.mktemp(f"refuse_{which}"), src, name)
    good = props(stiffened)[0]
    F = compacted(0.02)
    if which == "umat":
        tail = [_nums(F)]
    else:
        R, U = polar(F)
        tail = ["1.0 1.0", " ".join(["1.0", _nums([U[i, j] for i, j in VU]),
                                     _nums([F[0, 0], F[1, 1], F[2, 2], F[0, 1], F[1, 2],
                                            F[2, 0], F[1, 0], F[2, 1], F[0, 2]]),
                                     _nums(np.zeros(6)), _nums(np.zeros(6)), "0.0"])]
    for pr, ok in ((good, True), (good[:-1], True), (good[:-1] + [0.0, 1.0], False),
                   (good[:-1] + [-1.0], False)):
        res = subprocess.run([str(exe)], input="\n".join([str(len(pr)), _nums(pr), "1"]
                                                        + tail) + "\n",
                             capture_output=True, text=True)
        assert (res.returncode == 0) == ok, (len(pr), res.stdout + res.stderr)
        if not ok:
            assert "not a tow material" in res.stdout + res.stderr
