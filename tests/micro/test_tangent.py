"""The assembled stiffness is the derivative of the internal force."""
import numpy as np
import pytest
import scipy.sparse as sp

from multiscale_tow import Scene
from multiscale_tow.micro.model import build_model
from multiscale_tow.micro.problem import PlateProblem


@pytest.mark.parametrize("law", ["linear", "johnson"])
@pytest.mark.parametrize("symmetry", ["quarter", "full"])
@pytest.mark.parametrize("seed", [0, 1])
def test_tangent_matches_finite_differences(law, symmetry, seed):
    scene = Scene.paper().replace({"tow.semi_axes": [0.08e-3, 0.04e-3],
                                   "contact.law": law, "tow.symmetry": symmetry,
                                   "coating.compression_ratio": 0.3})
    model = build_model(scene)
    rng = np.random.default_rng(seed)
    x = model.X + rng.normal(scale=0.04 * model.d, size=model.X.shape)
    x[model.on_x, 0] = 0.0
    x[model.on_y, 1] = 0.0
    pairs = PlateProblem(model).pairs(x)
    r, s, *_ = model.pair_terms(pairs, x)
    # every kind of term is exercised
    assert (s < model.d).any() and ((s > model.d) & pairs.bonded).any()
    rod_eps = model.rod_terms(model.rods, x)[5]
    assert (rod_eps > 0).any() and (rod_eps < 0).any()
    if symmetry == "quarter":
        assert (pairs.sj < 0).any()
    e, g, trip = model.gradient_and_tangent(x, pairs, model.rods)
    n = x.size
    K = sp.coo_matrix((trip[2], (trip[0], trip[1])), shape=(n, n)).toarray()
    u = x.ravel()
    h = 1e-7 * model.d
    Kfd = np.zeros((n, n))
    gfd = np.zeros(n)
    for i in range(n):
        up, um = u.copy(), u.copy()
        up[i] += h
        um[i] -= h
        gp = model.gradient_and_tangent(up.reshape(-1, 2), pairs, model.rods, False)[1]
        gm = model.gradient_and_tangent(um.reshape(-1, 2), pairs, model.rods, False)[1]
        Kfd[:, i] = (gp - gm).ravel() / (2 * h)
        gfd[i] = (model.energy(up.reshape(-1, 2), pairs, model.rods)
                  - model.energy(um.reshape(-1, 2), pairs, model.rods)) / (2 * h)
    scale = np.abs(K).max()
    assert np.abs(K - Kfd).max() < 1e-6 * scale
    assert np.abs(K - K.T).max() < 1e-12 * scale
    assert np.abs(g.ravel() - gfd).max() < 1e-6 * np.abs(g).max()
