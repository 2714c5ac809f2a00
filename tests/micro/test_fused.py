"""The fused frictionless evaluation of wavy-law packings (micro.fused) against the
numpy path it replaces: the same energies, gradients and tangents to the bit, at
states of a die tow with its belt and stick springs, of a quarter model with mirror
images and of a periodic cell; and whole solves with every output the same."""
import warnings

import numpy as np
import pytest

from multiscale_tow.micro import fused, kernels
from multiscale_tow.micro.model import build_model
from multiscale_tow.micro.problem import PlateProblem
from multiscale_tow.micro.solve import solve
from multiscale_tow.scene import Scene

from test_kernels import needs_numba

PHYSICS = {"tow.packing": "random", "tow.fiber_diameter": 7e-6, "tow.volume_fraction": 0.5,
           "contact.law": "wavy", "contact.waviness_height": 1.9369e-6,
           "contact.waviness_span": 6.779e-4, "solver.method": "minimise",
           "solver.max_iterations": 400, "solver.predictor": "tangent",
           "solver.descent": "projected", "loading.final_strain": 0.06,
           "loading.increments": 6}


def die():
    return Scene.paper().replace(dict(PHYSICS, **{
        "tow.semi_axes": [70e-6, 18e-6], "tow.symmetry": "full", "tow.shape": "rectangle",
        "coating.thickness": 0.5e-6, "coating.modulus": 3e9, "loading.lateral": "die"}))


def quarter():
    return Scene.paper().replace(dict(PHYSICS, **{
        "tow.semi_axes": [80e-6, 30e-6], "tow.symmetry": "quarter",
        "coating.thickness": 0.5e-6, "coating.modulus": 3e9}))


def cell():
    return Scene.paper().replace(dict(PHYSICS, **{
        "tow.semi_axes": [30e-6, 30e-6], "tow.symmetry": "full", "tow.shape": "rectangle",
        "coating.thickness": 0.0, "loading.lateral": "periodic",
        "loading.path": "uniaxial"}))


def _problem(scene):
    from multiscale_tow.micro.cell import CellProblem
    model = build_model(scene)
    prob = (CellProblem if scene.loading.lateral == "periodic" else PlateProblem)(model)
    prob.set_strain(0.03)
    return prob


def _state(prob, seed):
    """A compressed, disturbed state: pairs closer than at rest, rods stretched."""
    rng = np.random.default_rng(seed)
    x = prob.model.X * np.array([1.01, 0.97]) + 0.05e-6 * rng.standard_normal(
        prob.model.X.shape)
    u = x.ravel().copy()
    prob.apply_prescribed(u)
    return u


def _everything(prob, u):
    e, g, T = prob.evaluate(u, energy=True, upper=True)
    Tp = prob.projected_tangent(u)
    return dict(energy=np.array([e, prob.energy(u + 1e-9)]), gradient=g,
                gradient2=prob.gradient(u + 1e-9), tangent=T.data.copy(),
                projected=Tp.data.copy(), ordering=prob.ordering.copy(),
                dropped=T.dropped.copy(), near=T.near())


@needs_numba
@pytest.mark.parametrize("make", [die, quarter, cell])
def test_the_fused_pass_is_the_numpy_path_to_the_bit(make, monkeypatch):
    scene = make()
    runs = {}
    for on in (False, True):
        monkeypatch.setattr(fused, "ENABLED", on)
        prob = _problem(scene)
        u = _state(prob, 3)
        prob.evaluate(u, energy=True, upper=True)      # (compiles the kernels)
        runs[on] = (_everything(prob, u), getattr(prob, "_fused_plan", None))
    (numpy_run, none), (fused_run, plan) = runs[False], runs[True]
    assert none is None and isinstance(plan, fused.FusedPlan)
    if scene.coating.thickness > 0:
        assert plan.ri.size > 0 and plan.nb > 0     # rods and stick springs both live
    for key, value in numpy_run.items():
        assert np.array_equal(value, fused_run[key]), key
    assert np.abs(numpy_run["gradient"]).max() > 0


@needs_numba
@pytest.mark.parametrize("make", [die, cell])
def test_a_solve_gives_every_output_to_the_bit_with_the_fused_pass(make, monkeypatch):
    scene = make()
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for on in (False, True):
            monkeypatch.setattr(fused, "ENABLED", on)
            out[on] = solve(scene, progress=False)
    a, b = out[False], out[True]
    assert a.attrs["status"] == b.attrs["status"] == "completed"
    assert int(a.newton_iterations.sum()) > 20
    for name in a.data_vars:
        if name != "wall_time":
            assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name


def test_the_fused_pass_is_not_planned_where_it_does_not_apply(monkeypatch):
    """The paper's rigid discs (no wavy law), or the numpy kernels, keep the numpy path."""
    prob = _problem(Scene.paper())
    u = prob.model.X.ravel().copy()
    prob.evaluate(u, energy=True, upper=True)
    assert not fused.applies(prob.model) and getattr(prob, "_fused_plan", None) is None
    monkeypatch.setattr(kernels, "KERNELS", "numpy")
    prob = _problem(die())
    prob.evaluate(_state(prob, 1), energy=True, upper=True)
    assert not fused.applies(prob.model) and getattr(prob, "_fused_plan", None) is None
