"""Invalid scenes fail before any work, naming the key, the value and what is allowed."""
import numpy as np
import pytest

from multiscale_tow import Scene, SceneError


def scene_text(**sections):
    lines = []
    for name, body in sections.items():
        lines.append(f"[{name}]")
        lines.append(body)
    return "\n".join(lines)


@pytest.mark.parametrize("text, words", [
    (scene_text(tow="colour = 3"), ["tow.colour", "allowed keys"]),
    (scene_text(towz="a = 1"), ["towz", "allowed sections"]),
    (scene_text(fiber='modulus = "stiff"'), ["fiber.modulus", "number"]),
    (scene_text(fiber="modulus = -4e11"), ["fiber.modulus", "-4", "> 0"]),
    (scene_text(coating="modulus = 0.0"), ["coating.modulus", "> 0"]),
    (scene_text(tow="fiber_diameter = 0.0"), ["tow.fiber_diameter"]),
    (scene_text(fiber="modulus = nan"), ["fiber.modulus", "finite"]),
    (scene_text(tow="semi_axes = [5e-6, 5e-6]"), ["tow.semi_axes", "fiber_diameter"]),
    (scene_text(tow='packing = "random"\nvolume_fraction = 0.95'), ["tow.volume_fraction"]),
    (scene_text(tow='packing = "cubic"'), ["tow.packing", "square"]),
    (scene_text(loading="increments = 2.5"), ["loading.increments", "integer"]),
    (scene_text(output='fields = ["force", "colour"]'), ["output.fields", "colour"]),
    ("[tow\nbroken", ["TOML"]),
])
def test_invalid_scene_raises_a_clear_error(text, words):
    with pytest.raises(SceneError) as err:
        Scene.from_toml_text(text)
    for w in words:
        assert w in str(err.value)


def test_overlapping_csv_filaments_are_refused(tmp_path):
    path = tmp_path / "f.csv"
    np.savetxt(path, [[0.0, 0.0], [0.0, 6e-6]], delimiter=",")
    scene = Scene.paper().replace({"tow.filaments": str(path), "tow.symmetry": "full"})
    from multiscale_tow.micro.model import build_model
    with pytest.raises(SceneError, match="overlap"):
        build_model(scene)


def test_missing_csv_is_refused():
    with pytest.raises(SceneError, match="does not exist"):
        Scene.paper().replace({"tow.filaments": "/nonexistent/f.csv"})


def test_toml_round_trip():
    s = Scene.paper().replace({"coating.thickness": 5e-6, "tow.packing": "hexagonal"})
    assert Scene.from_toml_text(s.to_toml()) == s


# -- a scene built in Python is held to the same ranges as one read from a file --------
from multiscale_tow.scene import Contact, Fiber, Output, Solver, Tow  # noqa: E402


@pytest.mark.parametrize("build, words", [
    (lambda: Scene(tow=Tow(semi_axes=(-1, 1))), ["tow.semi_axes[0] = -1", "> 0"]),
    (lambda: Tow(semi_axes=(1e-4, 8e-4)), ["tow.semi_axes", "a >= b"]),
    (lambda: Tow(packing="cubic"), ["tow.packing = 'cubic'", "'square'"]),
    (lambda: Fiber(modulus=-4e11), ["fiber.modulus = -4", "> 0"]),
    (lambda: Fiber(transverse_modulus=0.0), ["fiber.transverse_modulus = 0.0", "> 0"]),
    (lambda: Fiber(transverse_poisson_ratio=0.7), ["fiber.transverse_poisson_ratio = 0.7",
                                                   "< 0.5"]),
    (lambda: Contact(friction=0.3, tangential_stiffness_ratio=0.0),
     ["contact.friction = 0.3", "tangential_stiffness_ratio > 0"]),
    (lambda: Solver(tolerance=0.5), ["solver.tolerance = 0.5", "<= 0.01"]),
    (lambda: Output(fields=("force", "colour")), ["output.fields", "'colour'"]),
    (lambda: Scene(contact=Contact(waviness_height=1e-6)), ["waviness", "'wavy'"]),
])
def test_a_section_built_in_python_validates_itself(build, words):
    with pytest.raises(SceneError) as err:
        build()
    for w in words:
        assert w in str(err.value)


def test_the_loader_and_the_dataclasses_say_the_same():
    with pytest.raises(SceneError) as from_file:
        Scene.from_toml_text("[tow]\nsemi_axes = [-1e-3, 1e-4]\n")
    with pytest.raises(SceneError) as from_python:
        Tow(semi_axes=(-1e-3, 1e-4))
    assert str(from_file.value) == str(from_python.value)


def test_the_transverse_pair_is_absent_by_default_and_old_sentinels_still_read_so():
    """An absent fiber.transverse_modulus / transverse_poisson_ratio (None) means the
    axial pair; files written before they could be left out said so with 0 and -1."""
    paper = Scene.paper()
    assert paper.fiber.transverse_modulus is None
    assert paper.fiber.transverse_poisson_ratio is None
    assert paper.contact_modulus == (paper.fiber.modulus, paper.fiber.poisson_ratio)
    old = Scene.from_toml_text("[fiber]\ntransverse_modulus = 0.0\n"
                               "transverse_poisson_ratio = -1.0\n")
    assert old == paper
    assert "transverse" not in paper.to_toml()
    given = paper.replace({"fiber.transverse_modulus": 15e9,
                           "fiber.transverse_poisson_ratio": 0.3})
    assert given.contact_modulus == (15e9, 0.3)
    assert Scene.from_toml_text(given.to_toml()) == given
    assert given.replace({"fiber.transverse_modulus": None,
                          "fiber.transverse_poisson_ratio": None}) == paper


def test_an_absent_key_is_hashed_as_the_value_it_replaced():
    """The text a design's fingerprint hashes writes an absent transverse pair as the
    0 / -1 that scene files held before, so that the fingerprints stay what they were."""
    text = Scene.paper().to_toml(identity=True)
    assert "transverse_modulus = 0.0\ntransverse_poisson_ratio = -1.0\n" in text
    given = Scene.paper().replace({"fiber.transverse_modulus": 15e9})
    assert "transverse_modulus = 15000000000.0\n" in given.to_toml(identity=True)


def test_the_saddle_escape_needs_the_projected_descent_and_an_ldlt():
    """``solver.saddle_escape`` scales the projected descent's steps along the kept
    direction of negative curvature, which only the LDLᵀ factorisers give: other
    settings are refused with the keys to change, not run without it."""
    scene = Scene.paper()
    assert scene.solver.saddle_escape is False
    assert scene.replace({"solver.saddle_escape": True}).solver.saddle_escape is True
    for keys in ({"solver.descent": "shifted"}, {"solver.descent": "projected_kept"},
                 {"solver.linear_solver": "superlu"}):
        with pytest.raises(SceneError, match="saddle_escape.*descent = .*linear_solver"):
            scene.replace(dict(keys, **{"solver.saddle_escape": True}))
    with pytest.raises(SceneError, match="saddle_escape"):
        scene.replace({"solver.saddle_escape": 1})
