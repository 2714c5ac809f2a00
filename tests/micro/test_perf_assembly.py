"""The fast paths of the micro solver against the plain ones they replace.

Newton's method gets the tangent's upper triangle assembled straight from each
element's three stiffness components (``PlateProblem.evaluate(u, upper=True)``) and
factorises it with a kept symbolic analysis; everything else (tests, SuperLU, the
friction paths) gets the whole matrix from the element Hessians as before. Both must
be the same matrix, and every factoriser must give the same inertia and solve.
"""
import sys

import numpy as np
import pytest

from multiscale_tow import Scene, solve
from multiscale_tow.micro.forces import KINK_BAND, linear_contact
from multiscale_tow.micro.model import build_model
from multiscale_tow.micro.linalg import Factoriser, inertia
from multiscale_tow.micro.problem import PlateProblem
from multiscale_tow.micro.sparsity import UpperPattern

SMALL = {"tow.semi_axes": [0.2e-3, 0.05e-3], "loading.increments": 5}
SCENES = {
    "quarter square (images, planes)": {},
    "full square": {"tow.symmetry": "full"},
    "full random": {"tow.symmetry": "full", "tow.packing": "random"},
    "quarter random": {"tow.packing": "random"},
    "johnson": {"contact.law": "johnson"},
    "wavy": {"tow.symmetry": "full", "tow.packing": "random", "tow.fiber_diameter": 7e-6,
             "contact.law": "wavy", "contact.waviness_height": 1.97e-6,
             "contact.waviness_span": 350 * 1.97e-6, "tow.volume_fraction": 0.5},
}


def _state(changes, strain=0.02, seed=1):
    scene = Scene.paper().replace({**SMALL, **changes})
    model = build_model(scene)
    prob = PlateProblem(model)
    rng = np.random.default_rng(seed)
    u = (model.X + rng.normal(scale=0.01 * model.d, size=model.X.shape)).ravel()
    prob.set_strain(strain)
    prob.update_constraints(u, np.zeros_like(u), release=False)
    prob.apply_prescribed(u)
    return model, prob, u


def _in_dof_order(K, perm):
    A = K.toarray()
    out = np.empty_like(A)
    out[np.ix_(perm, perm)] = A
    return out


@pytest.mark.parametrize("name", list(SCENES))
def test_upper_tangent_is_the_plain_tangent(name):
    model, prob, u = _state(SCENES[name])
    assert prob.on_top.any()                 # prescribed dofs are part of the check
    e0, g0, K0 = prob.evaluate(u)
    perm0 = prob.ordering.copy()
    e1, g1, T = prob.evaluate(u, upper=True)
    perm1 = prob.ordering.copy()
    # the same terms, summed in another order
    np.testing.assert_allclose(g1, g0, rtol=0, atol=1e-13 * np.abs(g0).max())
    assert e1 == pytest.approx(e0, rel=1e-12, abs=1e-30)
    A0, A1 = _in_dof_order(K0, perm0), _in_dof_order(T.full(), perm1)
    scale = np.abs(A0).max()
    np.testing.assert_allclose(A1, A0, rtol=0, atol=1e-13 * scale)
    # the upper triangle is the whole matrix's (in its own order)
    U = T.upper().toarray()
    np.testing.assert_array_equal(np.tril(U, -1), 0.0)
    np.testing.assert_allclose(np.triu(T.full().toarray()), U, rtol=0, atol=1e-13 * scale)


@pytest.mark.parametrize("name", ["quarter square (images, planes)", "full random"])
def test_factorisers_agree_on_the_upper_tangent(name):
    model, prob, u = _state({**SCENES[name], "contact.tangential_stiffness_ratio": 0.0})
    _, g, T = prob.evaluate(u, upper=True)
    shift = 1e-6 * prob.stiffness_scale
    fast, n_fast = Factoriser("qdldl")(T, shift)
    plain, n_plain = Factoriser("superlu")(T, shift)
    ref, n_ref = inertia(Factoriser._shifted(T.full(), shift))
    assert n_fast == n_plain == n_ref >= 0
    M = Factoriser._shifted(T.full(), shift)
    for sol in (fast, plain):
        x = sol.solve(g)
        assert np.abs(M @ x - g).max() <= 1e-8 * np.abs(g).max()


def test_kept_symbolic_analysis_gives_the_fresh_factorisation():
    """A factoriser that keeps its analysis across matrices of one pattern (contacts
    closing and opening, filaments joining a plate) solves as a fresh one does, and
    analyses again where a contact closes outside the kept structure."""
    model, prob, u = _state(SCENES["full random"], strain=0.0)
    kept = Factoriser("qdldl")
    rng = np.random.default_rng(5)
    shift = 1e-6 * prob.stiffness_scale
    analyses = []
    states = [u + rng.normal(scale=0.02 * model.d, size=u.shape) for _ in range(2)]
    # the third: two filaments of the list beyond the kept structure's reach (the
    # interaction range plus NEAR_GAP d) pushed into contact, each moved by less than
    # half the Verlet skin, so that the list and its pattern stay
    x = states[1].reshape(-1, 2)
    pairs = prob.pairs(x)
    s0, s = (np.linalg.norm(model.separation(pairs, v.reshape(-1, 2)), axis=1)
             for v in states)
    reach = model.interaction_range + UpperPattern.NEAR_GAP * model.d
    loose = prob.free.reshape(-1, 2).all(axis=1)        # on no plate
    far = np.flatnonzero((np.minimum(s, s0) > reach * 1.01) & (s < model.d + 0.5 * prob.skin)
                         & ~pairs.bonded & loose[pairs.i] & loose[pairs.j])
    assert far.size
    k = far[0]
    i, j = pairs.i[k], pairs.j[k]
    t = (x[j] - x[i]) / s[k]
    closed = x.copy()
    move = 0.5 * (s[k] - 0.98 * model.d)
    closed[i] += move * t
    closed[j] -= move * t
    assert np.linalg.norm(closed[j] - closed[i]) < model.d
    states.append(closed.ravel())
    for strain, v in zip((0.0, 0.02, 0.02), states):
        prob.set_strain(strain)
        prob.update_constraints(v, np.zeros_like(v), release=False)
        prob.apply_prescribed(v)
        _, g, T = prob.evaluate(v, upper=True)
        assert prob.pairs(v.reshape(-1, 2)) is pairs
        a, na = kept(T, shift)
        analyses.append(kept.analyses)
        b, nb = Factoriser("qdldl")(T, shift)
        assert na == nb
        np.testing.assert_allclose(a.solve(g), b.solve(g), rtol=1e-7,
                                   atol=1e-9 * np.abs(b.solve(g)).max())
    # one analysis for the first matrix, kept for the second (its nonzeros within the
    # kept structure), one more for the contact closed outside it
    assert analyses == [1, 1, 2]


def test_kept_structure_survives_a_filament_leaving_the_plate():
    """The kept structure holds the slots zeroed on prescribed dofs and every coating
    rod's: a filament that leaves a plate, or a rod that goes slack and taut again,
    needs no new symbolic analysis, and the kept factorisation solves as a fresh one."""
    model, prob, u = _state(SCENES["full random"])
    assert prob.on_top.sum() >= 2
    kept = Factoriser("qdldl")
    shift = 1e-6 * prob.stiffness_scale
    _, g, T = prob.evaluate(u, upper=True)
    kept(T, shift)
    assert kept.analyses == 1
    # one filament leaves the top plate: its y dof and its couplings come back
    prob.on_top[np.flatnonzero(prob.on_top)[0]] = False
    _, g, T = prob.evaluate(u, upper=True)
    nz = T.data != 0
    assert (nz & ~kept._struct[1]).sum() == 0
    a, na = kept(T, shift)
    b, nb = Factoriser("qdldl")(T, shift)
    assert kept.analyses == 1 and na == nb
    np.testing.assert_allclose(a.solve(g), b.solve(g), rtol=1e-7,
                               atol=1e-9 * np.abs(b.solve(g)).max())
    # a coating rod slack (zero stiffness) when the structure was made, taut now
    rods = prob.rods
    assert rods.size
    n_pair_entries = len(T.pattern.first_elem)
    rod_slots = T.pattern.slot[n_pair_entries:]
    assert kept._struct[1][rod_slots].all()

def test_fast_contact_law_is_the_full_one():
    rng = np.random.default_rng(0)
    d, k, k_sep = 10e-6, 1e11, 1e10
    w = KINK_BAND * d
    s = d + np.concatenate([rng.uniform(-0.1 * d, 0.1 * d, 500), rng.uniform(-3 * w, 3 * w, 500),
                            [0.0, w, -w, -2 * w]])
    bonded = rng.random(s.size) < 0.5
    _, f0, k0 = linear_contact(s, d, k, k_sep, bonded, energy=True)
    _, f1, k1 = linear_contact(s, d, k, k_sep, bonded, energy=False)
    np.testing.assert_array_equal(f1, f0)
    np.testing.assert_array_equal(k1, k0)


def test_pure_scipy_fallback_solves_the_same(monkeypatch):
    """Without qdldl (``auto`` then means SuperLU) a solve gives the same forces."""
    scene = Scene.paper().replace({**SMALL, "tow.symmetry": "full", "tow.packing": "random"})
    fast = solve(scene)
    monkeypatch.setitem(sys.modules, "qdldl", None)      # import qdldl now fails
    plain = solve(scene)
    assert plain.attrs["linear_solver"] == "superlu"
    assert fast.attrs["status"] == plain.attrs["status"] == "completed"
    np.testing.assert_allclose(plain.force.values, fast.force.values, rtol=1e-6)
    np.testing.assert_array_equal(plain.negative_eigenvalues.values,
                                  fast.negative_eigenvalues.values)


def test_a_verlet_list_that_still_holds_is_kept():
    model, prob, u = _state(SCENES["full random"], strain=0.0)
    x = u.reshape(-1, 2)
    first = prob.pairs(x)
    # a move past the half skin triggers a new search; a search that finds no new pair
    # keeps the list (and with it the tangent's pattern)
    y = x.copy()
    y[0, 0] += 0.6 * prob.skin
    again = prob.pairs(y)
    cand = model.candidates(y, model.d + prob.margin)
    new = set(cand.keys(model.n)) - set(first.keys(model.n))
    assert (again is first) == (not new)
    assert set(cand.keys(model.n)) <= set(again.keys(model.n))


def test_a_verlet_list_misses_no_pair_of_a_diagonal_approach():
    """Two filaments that move towards each other along a diagonal, each by less than
    half the skin in x and in y but more than half of it in length, close more than
    a skin: the list is searched again and holds their pair (with the largest
    component as the bound it was kept, and the pair was missed)."""
    model, prob, u = _state(SCENES["full random"], strain=0.0)
    d, R = model.d, model.d + prob.margin - prob.skin         # R: interaction range
    n = model.n
    bonded = set(zip(model.bonded.i.tolist(), model.bonded.j.tolist()))
    a, b = next((a, b) for a in range(n) for b in range(a + 1, n)
                if (a, b) not in bonded and (b, a) not in bonded)

    def listed(P):
        return bool(np.any(((P.i == a) & (P.j == b)) | ((P.i == b) & (P.j == a))))

    # every filament far from the others, on a coarse grid; a and b on a diagonal,
    # just out of the list's reach
    side = int(np.ceil(np.sqrt(n)))
    x = 10 * d * np.stack(np.divmod(np.arange(n), side), axis=1).astype(float)
    x[b] = x[a] + (R + 1.05 * prob.skin) / np.sqrt(2) * np.array([1.0, 1.0])
    assert not listed(prob.pairs(x))
    y = x.copy()
    step = 0.45 * prob.skin * np.array([1.0, 1.0])
    y[a] += step
    y[b] -= step
    assert np.linalg.norm(y[b] - y[a]) < R                   # now interacting
    assert listed(prob.pairs(y))


@pytest.mark.parametrize("name", ["quarter square (images, planes)", "full random"])
def test_fast_gradient_is_the_plain_one(name):
    model, prob, u = _state(SCENES[name])
    prob.evaluate(u, upper=True)                 # the fast pattern exists now
    fast = prob.gradient(u)
    x = u.reshape(-1, 2)
    blocks = model.element_terms(x, prob.pairs(x), prob.rods, tangent=False, energy=False)[1]
    # (the stick springs' forces are added to their bonded pairs' before the sparse
    # product: the same terms, summed in another order)
    plain = model.gradient(blocks)
    np.testing.assert_allclose(fast, plain, rtol=0, atol=1e-13 * np.abs(plain).max())


def _fresh_sym_terms(model, *args, **kwargs):
    model._sym_cache = None
    return model.sym_terms(*args, **kwargs)


def _same_terms(a, b):
    assert (a[0] is None) == (b[0] is None)
    if a[0] is not None:
        assert a[0] == b[0]
    assert len(a[1]) == len(b[1])
    for (ea, fa, ka), (eb, fb, kb) in zip(a[1], b[1]):
        assert ea is eb
        np.testing.assert_array_equal(fa, fb)
        assert (ka is None) == (kb is None)
        if ka is not None:
            for p, q in zip(ka, kb):
                np.testing.assert_array_equal(p, q)


@pytest.mark.parametrize("name", ["quarter square (images, planes)", "full random", "wavy"])
def test_kept_terms_of_the_last_state_are_the_fresh_ones(name):
    model, prob, u = _state(SCENES[name])
    x = u.reshape(-1, 2)
    pairs, rods = prob.pairs(x), prob.rods
    for first, then in [((True, False), (True, True)), ((True, False), (False, True)),
                        ((True, True), (False, False)), ((False, False), (True, True))]:
        for projected in (False, True):
            model.sym_terms(x, pairs, rods, tangent=first[0], energy=first[1],
                            projected=projected)
            kept = model.sym_terms(x, pairs, rods, tangent=then[0], energy=then[1],
                                   projected=projected)
            _same_terms(kept, _fresh_sym_terms(model, x, pairs, rods, tangent=then[0],
                                               energy=then[1], projected=projected))
    # another state, and the other projection, are evaluated afresh
    model.sym_terms(x, pairs, rods)
    y = x.copy()
    y[3, 1] += 1e-3 * model.d
    _same_terms(model.sym_terms(y, pairs, rods), _fresh_sym_terms(model, y, pairs, rods))
    model.sym_terms(x, pairs, rods)
    _same_terms(model.sym_terms(x, pairs, rods, projected=True),
                _fresh_sym_terms(model, x, pairs, rods, projected=True))


def test_kept_projection_saves_factorisations_and_ends_at_the_same_state(monkeypatch,
                                                                       counting_solves):
    """``solver.descent = "projected_kept"``: once the exact tangent was indefinite, the
    projected one is factorised directly (``REPROJECT_RESIDUAL``). Against the default
    projected descent, which factorises the exact tangent first at every iteration,
    it needs fewer factorisations, and on this packing (no snap-through) it reaches
    the same equilibria (a tight tolerance, so that both are at the minimum and not
    merely near it). (The default's kept direction of negative curvature is off here:
    with it, the default needs fewer factorisations still, 68 against 80.)"""
    import multiscale_tow.micro.newton as newton_module
    monkeypatch.setattr(newton_module, "KEEP_CURVATURE", False)
    scene = Scene.paper().replace({
        "tow.symmetry": "full", "tow.packing": "random", "tow.semi_axes": [0.3e-3, 0.08e-3],
        "solver.method": "minimise", "solver.tolerance": 1e-8,
        "loading.final_strain": 0.04, "loading.increments": 8})
    run = counting_solves
    runs = {descent: run(scene.replace({"solver.descent": descent}))
            for descent in ("projected_kept", "projected")}
    (kept, n_kept), (plain, n_plain) = runs["projected_kept"], runs["projected"]
    # (fewer only where the exact tangent was indefinite: the shortcut was taken)
    assert n_kept < n_plain
    scale = float(np.abs(plain.force).max())
    np.testing.assert_allclose(kept.force, plain.force, rtol=0, atol=1e-6 * scale)


def _indefinite_state():
    """A compressed random tow whose exact tangent is indefinite: (problem, exact and
    projected upper tangents, gradient), the tangents also dense in their order."""
    model, prob, u = _state(SCENES["full random"], strain=0.03)
    _, g, K = prob.evaluate(u, upper=True)
    Kp = prob.projected_tangent(u)
    return prob, K, Kp, g


def _plain_order_step(K, Kp, shift, rhs):
    """The projected descent's step as ``newton`` takes it without the kept direction:
    the exact tangent if its factorisation is definite, else the projected one's."""
    lu, nneg = Factoriser("qdldl")(K, shift)
    if lu is not None and nneg == 0:
        return lu.solve(rhs), False
    lu, nneg = Factoriser("qdldl")(Kp, shift)
    assert lu is not None and nneg == 0
    return lu.solve(rhs), True


def test_negative_curvature_from_the_factor_of_an_indefinite_tangent():
    """``_Curvature.start``: z = P (I + L)⁻ᵀ s, s on the negative pivots, has
    zᵀ K z = Σ dᵢ < 0 (checked against the dense matrix), and the certificate holds
    only where the dense matrix has a negative eigenvalue."""
    from multiscale_tow.micro.linalg import CURVATURE_MARGIN, _Curvature
    prob, K, _, _ = _indefinite_state()
    k = prob.stiffness_scale
    A = K.full().toarray()
    lam = np.linalg.eigvalsh(A)
    assert lam[0] < -1e-6 * k                   # indefinite: the case in question
    shift = 1e-10 * k
    lu, nneg = Factoriser("qdldl")(K, shift)
    assert nneg == int((lam + shift < 0).sum()) > 0
    curv = _Curvature(k)
    perm = prob.ordering
    curv.start(lu, perm)
    z = curv.v[perm]                            # the pattern's order
    assert np.linalg.norm(z) == pytest.approx(1.0)
    d = lu.factors()[1]
    L, _, p = lu.factors()
    # the unnormalised z's curvature is the sum of the negative pivots
    zz = np.linalg.solve(np.eye(len(d)) + L.toarray().T, (d < 0).astype(float))
    zfull = np.empty_like(zz)
    zfull[p] = zz
    np.testing.assert_allclose(zfull / np.linalg.norm(zfull), z, atol=1e-8)
    As = A + shift * np.eye(len(A))
    assert zfull @ As @ zfull == pytest.approx(d[d < 0].sum(), rel=1e-6)
    assert curv._quadratic(K, z, shift) == pytest.approx(z @ As @ z, rel=1e-9)
    # sound: a certificate only below the margin; none once the shift makes K definite
    assert curv._negative(K, z, shift)
    assert not curv._negative(K, z, -lam[0] + CURVATURE_MARGIN * k)
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.normal(size=len(z))
        assert not curv._negative(K, v, -lam[0] * 1.001)


@pytest.mark.parametrize("start", ["from the factor", "random", "definite"])
def test_kept_direction_gives_the_plain_order_s_step(start):
    """``_Curvature.step`` returns the step of factorising the exact tangent first
    (the projected one's where it is indefinite, the exact one's where a shift makes
    it definite), whichever direction it starts from: a certificate, power iterations,
    or the exact factorisation's inertia."""
    from multiscale_tow.micro.linalg import _Curvature
    prob, K, Kp, g = _indefinite_state()
    k = prob.stiffness_scale
    perm = prob.ordering
    rhs = -g[perm]
    lam0 = np.linalg.eigvalsh(K.full().toarray())[0]
    shift = (-2 * lam0) if start == "definite" else 1e-10 * k
    curv = _Curvature(k)
    if start == "random":
        curv.v = np.random.default_rng(1).normal(size=len(rhs))
    else:
        curv.start(Factoriser("qdldl")(K, 1e-10 * k)[0], perm)
    want, projected = _plain_order_step(K, Kp, shift, rhs)
    got, T, got_projected = curv.step(Factoriser("qdldl"), K, Kp, shift, rhs, perm)
    assert got_projected == projected == (start != "definite")
    assert T is (Kp if projected else K)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10 * np.abs(want).max())
    # a certificate keeps the direction; a definite tangent ends it
    assert (curv.v is None) == (start == "definite")
    if start == "from the factor":
        assert curv.certified == 1 and curv.factorised == 0


def test_kept_negative_curvature_saves_factorisations_and_keeps_every_step(
        monkeypatch, counting_solves):
    """The projected descent with the kept direction (``KEEP_CURVATURE``) against the
    exact tangent factorised first at every iteration: the same decisions, so the
    same path to round-off, with fewer factorisations."""
    import multiscale_tow.micro.newton as newton_module
    scene = Scene.paper().replace({
        "tow.symmetry": "full", "tow.packing": "random", "tow.semi_axes": [0.3e-3, 0.08e-3],
        "solver.method": "minimise", "loading.final_strain": 0.04, "loading.increments": 8})
    run = counting_solves
    runs = {}
    for kept in (True, False):
        monkeypatch.setattr(newton_module, "KEEP_CURVATURE", kept)
        runs[kept] = run(scene)
    (kept, n_kept), (plain, n_plain) = runs[True], runs[False]
    assert n_kept < n_plain
    np.testing.assert_array_equal(kept.newton_iterations, plain.newton_iterations)
    scale = float(np.abs(plain.force).max())
    np.testing.assert_allclose(kept.force, plain.force, rtol=0, atol=1e-12 * scale)


def test_a_tangent_is_freed_when_dropped():
    """No reference cycle through the upper tangent (its ``near`` closure): a cycle
    keeps every tangent's values until the garbage collector runs (measured on the
    24K random tow: a peak of 1.4 GB instead of 0.5 GB)."""
    import gc
    import weakref
    model, prob, u = _state(SCENES["full random"])
    _, _, T = prob.evaluate(u, upper=True)
    ref = weakref.ref(T)
    gc.disable()
    try:
        del T
        assert ref() is None
    finally:
        gc.enable()


def _generalised_modes(K, Kp, shift):
    """The pencil ``K v = μ (Kp + shift I) v`` densely (scipy.linalg.eigh): μ ascending,
    the modes as columns."""
    import scipy.linalg
    A = K.full().toarray()
    B = Kp.full().toarray() + shift * np.eye(K.shape[0])
    return scipy.linalg.eigh(A, B)


def _softening(Kp, shift, rhs, v, mu):
    """What replacing the curvature of ``Kp + shift I`` along ``v`` by
    ``|μ| vᵀ (Kp + shift I) v`` adds to its step, from two dense solves: an independent
    statement of the saddle escape's rank-one change. (The difference of the steps, as
    the tiny shift leaves the loose filaments' modes to round-off in either solve.)"""
    B = Kp.full().toarray() + shift * np.eye(Kp.shape[0])
    Bv = B @ v
    M = B + (abs(mu) - 1.0) * np.outer(Bv, Bv) / (v @ Bv)
    return np.linalg.solve(M, rhs) - np.linalg.solve(B, rhs)


def test_saddle_escape_softens_the_projected_tangent_along_the_unstable_mode():
    """``_Curvature.escape`` on an indefinite tangent of a compressed random tow, from
    the pencil's most unstable mode (μ < 0, dense): the step of the projected tangent
    with its curvature along that mode replaced by |μ| times it (the dense solve of
    that matrix), a steeper descent than the projected step's."""
    from multiscale_tow.micro.linalg import ESCAPE_FLOOR, _Curvature
    prob, K, Kp, g = _indefinite_state()
    k = prob.stiffness_scale
    shift = 1e-10 * k
    rhs = -g[prob.ordering]
    mu, modes = _generalised_modes(K, Kp, shift)
    assert mu[0] < -ESCAPE_FLOOR                 # a saddle whose mode is not floored
    v = modes[:, 0] / np.linalg.norm(modes[:, 0])
    lu = Factoriser("qdldl")(Kp, shift)[0]
    step = lu.solve(rhs)
    curv = _Curvature(k, escape=True)
    got = curv.escape(lu, K, Kp, shift, rhs, step, v, power=0)
    want = _softening(Kp, shift, rhs, v, mu[0])
    np.testing.assert_allclose(got - step, want, rtol=0, atol=1e-5 * np.abs(want).max())
    assert np.abs(want).max() > 0.1 * np.abs(step).max()   # not a round-off change
    assert got @ rhs > step @ rhs > 0             # −gᵀ step: more descent
    # the mode is a fixed point of the power iteration: one more changes nothing
    again = curv.escape(lu, K, Kp, shift, rhs, step, v, power=1)
    np.testing.assert_allclose(np.abs(again @ v), np.abs(got @ v), rtol=1e-6)
    # off, or along a direction of positive curvature: the step itself
    stable = modes[:, -1] / np.linalg.norm(modes[:, -1])
    assert curv.escape(lu, K, Kp, shift, rhs, step, stable, power=0) is step
    assert _Curvature(k).escape(lu, K, Kp, shift, rhs, step, v) is step


def test_saddle_escape_s_power_iteration_from_a_kept_direction():
    """One power iteration ``v ← v − Kp⁻¹ K v`` from the direction of the exact
    tangent's factor, then the softened step along the result (both dense), and the
    quotient |μ| floored at ``ESCAPE_FLOOR``."""
    from multiscale_tow.micro import linalg
    prob, K, Kp, g = _indefinite_state()
    k = prob.stiffness_scale
    shift = 1e-10 * k
    perm = prob.ordering
    rhs = -g[perm]
    curv = linalg._Curvature(k, escape=True)
    curv.start(Factoriser("qdldl")(K, shift)[0], perm)
    v0 = curv.v[perm]
    lu = Factoriser("qdldl")(Kp, shift)[0]
    step = lu.solve(rhs)
    A = K.full().toarray()
    B = Kp.full().toarray() + shift * np.eye(len(rhs))
    w = v0 - np.linalg.solve(B, A @ v0)
    w /= np.linalg.norm(w)
    mu = (w @ A @ w) / (w @ B @ w)
    assert mu < 0
    got = curv.escape(lu, K, Kp, shift, rhs, step, v0, power=1)
    want = _softening(Kp, shift, rhs, w, max(-mu, linalg.ESCAPE_FLOOR))
    np.testing.assert_allclose(got - step, want, rtol=0, atol=1e-5 * np.abs(want).max())


def test_saddle_escape_shortens_a_compacting_cell_s_descent():
    """``solver.saddle_escape`` on a periodic cell of about 250 filaments compressed
    by 30 % (the study's physics): every increment converges, steps were scaled, and
    the descent takes fewer Newton iterations than without it (measured: 1,372
    against 1,625 on seeds 0–2, 492 against 595 on seed 0). Off is the default and
    adds nothing to the result."""
    from tests.conftest import load_study
    cell = load_study("cell_size").cell(250, 0)
    assert cell.solver.saddle_escape is False
    plain = solve(cell, progress=False)
    escaping = solve(cell.replace({"solver.saddle_escape": True}), progress=False)
    assert escaping.attrs["status"] == "completed" and bool(escaping.converged.all())
    assert escaping.attrs["saddle_escapes"] > 0
    assert "saddle_escapes" not in plain.attrs
    assert int(escaping.newton_iterations.sum()) < 0.9 * int(plain.newton_iterations.sum())
