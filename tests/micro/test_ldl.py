"""The compiled numeric LDLᵀ (:mod:`multiscale_tow.micro.ldl`) against qdldl itself.

It must be qdldl's factorisation to the bit, on the tangents the descent factorises,
and its count of negative pivots the inertia (checked against dense eigenvalues).
"""
import os

import numpy as np
import pytest
import scipy.sparse as sp

from multiscale_tow import solve
from multiscale_tow.micro import kernels, ldl, linalg
from tests.conftest import load_study, require
from tests.micro.test_perf_assembly import SCENES, _state

qdldl = require("qdldl")
needs_numba = pytest.mark.skipif(
    kernels.KERNELS != "numba" and not os.environ.get("MULTISCALE_TOW_REQUIRE_REFERENCES"),
    reason="numba is not installed (pip install multiscale_tow[fast])")


def _upper(T, shift):
    """The upper triangle of an ``UpperTangent`` plus ``shift`` on its diagonal (CSC,
    every diagonal entry stored, as the factoriser gives it to qdldl)."""
    U = T.upper().copy()
    U.data[T.pattern.diag_slot] += shift
    return U


def _tangents():
    """The exact and projected tangents of a compressed random wavy tow (one
    structure), shifted as the descent shifts them."""
    _, prob, u = _state(SCENES["wavy"], strain=0.03)
    _, _, K = prob.evaluate(u, upper=True)
    Kp = prob.projected_tangent(u)
    shift = 1e-10 * prob.stiffness_scale
    return _upper(K, shift), _upper(Kp, shift)


def _same_factor(f, solver, b):
    L, d, p = solver.factors()
    mine = f.factors()
    assert np.array_equal(mine[0].indptr, L.indptr)
    assert np.array_equal(mine[0].indices, L.indices)
    assert np.array_equal(mine[0].data, L.data)
    assert np.array_equal(mine[1], d) and np.array_equal(mine[2], p)
    assert np.array_equal(f.solve(b), solver.solve(b))
    return d


@needs_numba
def test_the_compiled_factor_is_qdldl_s_to_the_bit():
    """The first factor (qdldl's), a factorisation of other values of the structure
    and one of the first values again: each the factor, pivots, order and solution
    of a fresh ``qdldl.Solver`` of that matrix, bit for bit; the negative pivots
    counted are the dense matrix's negative eigenvalues."""
    assert ldl.ensure_compiled()
    A, B = _tangents()
    assert np.array_equal(A.indices, B.indices) and not np.array_equal(A.data, B.data)
    b = np.random.default_rng(0).normal(size=A.shape[0])
    f = ldl.KeptLDL(A, qdldl)
    d = _same_factor(f, qdldl.Solver(A, upper=True), b)
    dense = lambda U: (U + U.T - sp.diags(U.diagonal())).toarray()
    negative = int(np.sum(np.linalg.eigvalsh(dense(A)) < 0))
    assert negative > 0 and f.first == negative == int(np.sum(d < 0))
    assert f.factorise(B.data) == 0 == int(np.sum(np.linalg.eigvalsh(dense(B)) < 0))
    _same_factor(f, qdldl.Solver(B, upper=True), b)
    assert f.factorise(A.data) == negative
    _same_factor(f, qdldl.Solver(A, upper=True), b)
    np.testing.assert_allclose(dense(A) @ f.solve(b), b, rtol=0,
                               atol=1e-8 * np.abs(dense(A)).max() * np.abs(f.solve(b)).max())


@needs_numba
def test_a_zero_or_non_finite_pivot_gives_no_inertia():
    assert ldl.ensure_compiled()
    A = sp.triu(sp.csc_matrix([[2.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 4.0]]),
                format="csc")
    f = ldl.KeptLDL(A, qdldl)
    assert f.first == 0
    # singular in the first two dofs: the later of their pivots is 1 − 1·1/1 = 0 in
    # any order
    assert f.factorise(np.array([1.0, 1.0, 1.0, 0.0, 1.0])) is None
    assert f.factorise(np.where(A.data == 4.0, np.nan, A.data)) is None
    assert f.factorise(A.data) == 0                       # and it still serves


@pytest.mark.skipif(kernels.KERNELS != "numba", reason="the compiled kernels are not in use "
                    "(no numba, or MULTISCALE_TOW_KERNELS=numpy): the factoriser calls qdldl")
def test_a_whole_solve_is_the_same_with_qdldl_s_own_calls(monkeypatch):
    """A compressed die tow of about 100 filaments (the size study's physics): the same
    path to the bit with ``KEPT_LDL`` off (qdldl's calls) and on (the compiled
    factorisation, which is then used)."""
    scene = load_study("cell_size").die(100, 0).replace(
        {"loading.final_strain": 0.15, "loading.increments": 15})
    used = []
    monkeypatch.setattr(linalg, "KEPT_LDL", False)
    off = solve(scene, progress=False)
    monkeypatch.setattr(linalg, "KEPT_LDL", True)
    factorise = ldl.KeptLDL.factorise
    monkeypatch.setattr(ldl.KeptLDL, "factorise",
                        lambda self, data: used.append(1) or factorise(self, data))
    on = solve(scene, progress=False)
    assert len(used) > 100
    assert bool(on.converged.all())
    for name in ("force", "width", "newton_iterations", "energy"):
        assert np.array_equal(on[name].values, off[name].values), name


@needs_numba
def test_a_costly_factor_stays_with_qdldl_s_calls(monkeypatch):
    """``analyse`` keeps qdldl's own solver where the factor's work (Σ of L's squared
    column counts, from qdldl's factor) exceeds ``MAX_WORK``, and compiles at or
    below it; either way it gives the inertia of the dense matrix."""
    assert ldl.ensure_compiled()
    A, _ = _tangents()
    counts = np.diff(qdldl.Solver(A, upper=True).factors()[0].indptr).astype(float)
    work = float(counts @ counts)
    dense = (A + A.T - sp.diags(A.diagonal())).toarray()
    negative = int(np.sum(np.linalg.eigvalsh(dense) < 0))
    monkeypatch.setattr(ldl, "MAX_WORK", work)
    solver, nneg = ldl.analyse(A, qdldl)
    assert isinstance(solver, ldl.KeptLDL) and nneg == negative
    monkeypatch.setattr(ldl, "MAX_WORK", work - 1)
    solver, nneg = ldl.analyse(A, qdldl)
    assert isinstance(solver, qdldl.Solver) and nneg == negative
