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
