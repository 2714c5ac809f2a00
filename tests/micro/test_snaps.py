"""Following one branch of a disordered packing: projected descent, the tangent
predictor and the refinement of snap-throughs.

* ``solver.descent = "projected"``: where the tangent is indefinite, energy descent
  steps with each element's stiffness projected on the positive semidefinite cone.
  Checked against an independent projection: the eigen-decomposition of every
  element's 4 × 4 Hessian with its negative eigenvalues set to zero.
* ``solver.predictor = "tangent"``: the start of a step is the first-order
  continuation of the last minimum, so its error is O(h²) where the constant start's
  is O(h).
* ``solver.snap_refinement``: a step whose plate work exceeds the stored energy it
  gained (a fold: the minimum vanished, the packing snapped through) is halved, so the
  jump starts within a fixed strain of the fold; the path then no longer depends on
  the increment count where it did.
"""
import warnings

import numpy as np
import pytest

from multiscale_tow.micro.model import build_model
from multiscale_tow.micro.newton import NewtonOptions, newton
from multiscale_tow.micro.problem import PlateProblem
from multiscale_tow.micro.solve import _tangent_start, solve
from multiscale_tow.sweep.design import Design


def _compressed_state(scene, strain):
    """Model, problem and a converged state at ``strain`` (descent, tight tolerance)."""
    model = build_model(scene)
    prob = PlateProblem(model)
    opts = NewtonOptions(method="minimise", tolerance=1e-9, max_iterations=2000)
    u = model.X.ravel().copy()
    for t in np.linspace(0.0, strain, 6):
        prob.set_strain(t)
        prob.apply_prescribed(u)
        assert newton(prob, u, opts).converged
    return model, prob, opts, u


def test_projected_tangent_is_the_element_wise_positive_part(small_random_tow):
    model, prob, _, u = _compressed_state(small_random_tow, 0.08)
    x = u.reshape(-1, 2)
    pairs = prob.pairs(x)
    # independent: the 4x4 Hessian of every element, negative eigenvalues clipped,
    # assembled densely (elements from the general, friction-capable path)
    _, blocks = model.element_terms(x, pairs, prob.rods)
    n = 2 * model.n
    dense = np.zeros((n, n))
    exact = np.zeros((n, n))
    negative = 0
    for dofs, _, hess in blocks:
        lam, vec = np.linalg.eigh(hess)
        negative += int((lam < -1e-12 * np.abs(lam).max()).sum())
        clipped = np.einsum("eij,ej,ekj->eik", vec, np.maximum(lam, 0.0), vec)
        for e in range(len(dofs)):
            dense[np.ix_(dofs[e], dofs[e])] += clipped[e]
            exact[np.ix_(dofs[e], dofs[e])] += hess[e]
    assert negative > 0          # compressed pairs: the exact tangent has negative parts
    free = prob.free
    T = prob.projected_tangent(u).toarray()
    perm = prob.ordering
    got = np.empty_like(T)
    got[np.ix_(perm, perm)] = T          # back from the pattern's order to dof order
    scale = np.abs(dense).max()
    assert np.allclose(got[np.ix_(free, free)], dense[np.ix_(free, free)],
                       atol=1e-9 * scale)
    # positive semidefinite on the free dofs, and not the exact tangent here
    assert np.linalg.eigvalsh(got[np.ix_(free, free)]).min() > -1e-9 * scale
    assert np.abs(dense - exact)[np.ix_(free, free)].max() > 1e-6 * scale


def test_tangent_predictor_is_first_order(small_random_tow):
    model, prob, opts, u = _compressed_state(small_random_tow, 0.05)
    t0 = 0.05
    errors = []
    for h in (2e-4, 1e-4):
        saved = prob.save()
        start = u.copy()
        prob.set_strain(t0 + h)
        prob.apply_prescribed(start)                 # the constant predictor
        pred = _tangent_start(prob, u, start, opts)
        assert pred is not None
        exact = pred.copy()
        prob.apply_prescribed(exact)
        assert newton(prob, exact, opts).converged
        errors.append((np.abs(pred - exact).max(), np.abs(start - exact).max()))
        prob.restore(saved)
        prob.set_strain(t0)
    (e_pred, e_const), (e_pred2, e_const2) = errors
    assert e_pred < 0.1 * e_const and e_pred2 < 0.1 * e_const2
    # O(h²) against O(h): halving h quarters the predictor's error, halves the other's
    assert 2.5 < e_pred / e_pred2 < 6.0
    assert 1.5 < e_const / e_const2 < 2.7


@pytest.fixture(scope="module")
def snapping_packing():
    # a default-design packing (point 15, seed 1) whose path with the tangent predictor
    # and projected descent ends 24 % apart with 25 and 50 increments
    design = Design.default()
    return design.scene(dict(design.design_points()[15], replicate=1)).replace(
        {"loading.final_strain": 0.25})


def _force(scene, changes):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ds = solve(scene.replace(changes))
    assert ds.attrs["status"] == "completed"
    return ds


def test_refined_snaps_make_the_path_independent_of_the_increments(snapping_packing):
    scene = snapping_packing
    plain = {n: _force(scene, {"loading.increments": n, "solver.snap_refinement": 0})
             for n in (25, 50)}
    refined = {25: _force(scene, {"loading.increments": 25, "solver.snap_refinement": 2}),
               50: _force(scene, {"loading.increments": 50, "solver.snap_refinement": 1})}

    def spread(a, b):
        f = np.interp(a.strain.values, b.strain.values, b.force.values)
        return np.max(np.abs(a.force.values - f)) / np.max(a.force.values)

    assert spread(plain[25], plain[50]) > 0.05              # the step picks the branch
    assert spread(refined[25], refined[50]) < 1e-3          # the fold does
    for ds in refined.values():
        snaps = ds.snap_throughs.values
        released = ds.snap_dissipation.values
        assert snaps.sum() > 0 and np.all(np.diff(released) >= 0) and released[-1] > 0
        # released energy is part of the plate work (trapezoidal over the increments)
        f, th = ds.force.values, ds.thickness.values
        work = np.sum(0.5 * (f[1:] + f[:-1]) * (th[:-1] - th[1:]))
        assert released[-1] < work
        # the energy balance closes: plate work = stored energy + released (to the
        # trapezoidal rule's error over 1 % steps)
        stored = ds.energy.values[-1] - ds.energy.values[0]
        assert abs(work - stored - released[-1]) < 0.05 * work
    # counted without the refinement too, where they then start from anywhere in a step
    assert plain[25].snap_throughs.values.sum() > 0


def test_snap_keys_are_validated():
    from multiscale_tow.scene import Scene, SceneError
    with pytest.raises(SceneError, match="snap_refinement"):
        Scene.paper().replace({"solver.snap_refinement": -1})
    with pytest.raises(SceneError, match="snap_tolerance"):
        Scene.paper().replace({"solver.snap_tolerance": 0.0})
    with pytest.raises(SceneError, match="descent"):
        Scene.paper().replace({"solver.descent": "steepest"})
