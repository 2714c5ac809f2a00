"""Designs of experiments over scenes: full-factorial grids and Latin-hypercube / Sobol'
samples (``scipy.stats.qmc``).

A factor is any dotted scene key (``"coating.thickness"``) or one of the shorthands

* ``aspect_ratio``: a/b at constant cross-section area (a·b of the base scene), so
  the filament count stays about the same;
* ``coating_thickness`` [m], ``fiber_modulus`` [Pa], ``coating_modulus`` [Pa].

>>> d = Design.from_toml_text('''
... kind = "grid"
... [base.loading]
... increments = 4
... [factors]
... aspect_ratio = [4.0, 8.0]
... coating_thickness = [5e-6, 10e-6]
... ''')
>>> d.shape, d.points()[1]
((2, 2), {'aspect_ratio': 4.0, 'coating_thickness': 1e-05})
"""
from __future__ import annotations

import hashlib
import itertools
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..scene import Scene, SceneError

__all__ = ["Design", "DesignError", "SHORTHANDS", "apply_factors"]

#: shorthand -> (scene key or None for derived, units, long name)
SHORTHANDS = {
    "aspect_ratio": (None, "1", "tow aspect ratio a/b at constant cross-section area"),
    "coating_thickness": ("coating.thickness", "m", "coating thickness"),
    "fiber_modulus": ("fiber.modulus", "Pa", "fibre axial modulus"),
    "coating_modulus": ("coating.modulus", "Pa", "coating modulus"),
}
KINDS = ("grid", "latin_hypercube", "sobol")


class DesignError(ValueError):
    """An invalid design file: the message names the key and what is allowed."""


@dataclass(frozen=True)
class Design:
    kind: str
    base: Scene
    factors: tuple[tuple[str, Any], ...]     # (name, levels list | (min, max, log))
    samples: int = 0
    seed: int = 0
    text: str = ""                           # the design as written (provenance)
    sensitivity: bool = False                # rerun each point to measure its force spread
    replicates: int = 0                      # packing seeds per point (0: no replicate dimension)
    base_file: str = ""                      # the base scene file ("" for an inline [base])
    cells: Any = None                        # periodic-cell tests ([cells]: sweep.cells.CellTests)

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_toml(cls, path) -> "Design":
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise DesignError(f"cannot read design file {str(path)!r}: {exc.strerror}") from None
        return cls.from_toml_text(text, source=path.resolve().parent)

    @classmethod
    def from_toml_text(cls, text, source: Path | str | None = None) -> "Design":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise DesignError(f"design is not valid TOML: {exc}") from None
        known = {"kind", "base", "factors", "samples", "seed", "sensitivity", "replicates",
                 "cells"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise DesignError(f"unknown design key {unknown[0]!r}; allowed: {', '.join(sorted(known))}")
        kind = data.get("kind", "grid")
        if kind not in KINDS:
            raise DesignError(f"kind = {kind!r} is not allowed; choose one of {', '.join(KINDS)}")
        source = Path(source) if source else Path.cwd()
        base = data.get("base", {})
        base_file = ""
        if isinstance(base, str):
            base_scene = Scene.from_toml(source / base)
            base_file = str((source / base).resolve())
        elif isinstance(base, dict):
            base_scene = Scene.from_dict(base, source=str(source))
        else:
            raise DesignError("base must be a scene file path or an inline [base] table")
        factors = data.get("factors")
        if not isinstance(factors, dict) or not factors:
            raise DesignError("a design needs a [factors] table with at least one factor")
        parsed = []
        for name, spec in factors.items():
            _check_factor_name(name, base_scene)
            if kind == "grid":
                if not isinstance(spec, list) or not spec:
                    raise DesignError(f"factors.{name} must be a non-empty list of levels "
                                      f"for a grid design, got {spec!r}")
                parsed.append((name, tuple(spec)))
            else:
                if not (isinstance(spec, dict) and {"min", "max"} <= set(spec)
                        and set(spec) <= {"min", "max", "log"}):
                    raise DesignError(f"factors.{name} must be a range "
                                      f"{{ min = ..., max = ..., log = false }}, got {spec!r}")
                lo, hi, log = float(spec["min"]), float(spec["max"]), bool(spec.get("log", False))
                if not lo < hi or (log and lo <= 0):
                    raise DesignError(f"factors.{name}: need min < max (and min > 0 with "
                                      f"log = true), got min = {lo}, max = {hi}")
                parsed.append((name, (lo, hi, log)))
        samples = data.get("samples", 0)
        seed = data.get("seed", 0)
        if kind != "grid":
            if not isinstance(samples, int) or samples < 1:
                raise DesignError(f"samples = {samples!r}: a {kind} design needs samples >= 1")
            if not isinstance(seed, int):
                raise DesignError(f"seed = {seed!r} must be an integer")
        sens = data.get("sensitivity", False)
        if not isinstance(sens, bool):
            raise DesignError(f"sensitivity = {sens!r} must be true or false")
        reps = data.get("replicates", 0)
        if "replicates" in data:
            if isinstance(reps, bool) or not isinstance(reps, int) or not 1 <= reps <= 1000:
                raise DesignError(f"replicates = {reps!r} must be an integer from 1 to 1000 "
                                  "(packing seeds per design point)")
            names = [n for n, _ in parsed]
            if "tow.seed" in names:
                raise DesignError("replicates and a factor 'tow.seed' both set the packing "
                                  "seed: use one of them")
            random = base_scene.tow.packing == "random" or any(
                n == "tow.packing" and "random" in levels for n, levels in parsed)
            if not random or base_scene.tow.filaments:
                raise DesignError(f"replicates = {reps}: replicates are packing seeds, so "
                                  "the base scene needs tow.packing = 'random' (and no "
                                  "tow.filaments file)")
        design = cls(kind=kind, base=base_scene, factors=tuple(parsed),
                     samples=int(samples), seed=int(seed), text=text, sensitivity=sens,
                     replicates=int(reps), base_file=base_file)
        design.check_points()
        if "cells" in data:
            from dataclasses import replace
            from .cells import CellTests
            design = replace(design, cells=CellTests.from_table(data["cells"], design))
        return design

    @classmethod
    def default(cls) -> "Design":
        from importlib.resources import files
        return cls.from_toml_text(files("multiscale_tow").joinpath(
            "data/default_design.toml").read_text())

    # -- points -------------------------------------------------------------------
    @property
    def names(self):
        return [n for n, _ in self.factors]

    @property
    def shape(self):
        """Shape of the cube without ``strain``: the design's, then ``replicate``."""
        reps = (self.replicates,) if self.replicates else ()
        if self.kind == "grid":
            return tuple(len(levels) for _, levels in self.factors) + reps
        return (self.samples,) + reps

    @property
    def fingerprint(self) -> str:
        """Hash of what determines the results: factors, sampling, base scene, the
        multiscale_tow version, and the content (sha256) of every input file
        (``input_files``). A new version or a changed CSV is a new design."""
        from .._version import __version__
        key = repr((self.kind, self.factors, self.samples, self.seed,
                    self.base.to_toml(identity=True),
                    self.sensitivity) + ((self.replicates,) if self.replicates else ())
                   + (("multiscale_tow", __version__),
                      tuple(sorted(self.input_files().items()))))
        return hashlib.sha256(key.encode()).hexdigest()[:16]

    def input_files(self) -> dict[str, str]:
        """sha256 of every input file the design refers to, by its role: ``"base"``
        (the base scene file, where ``base`` is a path) and ``"tow.filaments = NAME"``
        for each filament CSV, of the base scene or of a factor level (NAME as
        written). A file that cannot be read hashes as ``"missing"``."""
        files = {}
        if self.base_file:
            files["base"] = _sha256(self.base_file)
        scenes = [self.base]
        for point in self.design_points():
            try:
                scenes.append(self.scene(point))
            except SceneError:          # refused by check_points; not an input file
                continue
        for scene in scenes:
            path = scene.filaments_path()
            if path is not None:
                files.setdefault(f"tow.filaments = {scene.tow.filaments}", _sha256(path))
        return files

    def unit_samples(self) -> np.ndarray:
        from scipy.stats import qmc
        dim = len(self.factors)
        if self.kind == "latin_hypercube":
            return qmc.LatinHypercube(d=dim, seed=self.seed).random(self.samples)
        sampler = qmc.Sobol(d=dim, scramble=True, seed=self.seed)
        return sampler.random(self.samples)

    def points(self) -> list[dict[str, Any]]:
        """Factor values of every point of the cube, in its C order; with replicates each
        design point appears ``replicates`` times, with ``"replicate": r`` (packing seed
        ``base.tow.seed + r``)."""
        base = self.design_points()
        if not self.replicates:
            return base
        return [dict(p, replicate=r) for p in base for r in range(self.replicates)]

    def design_points(self) -> list[dict[str, Any]]:
        """Factor values of every design point (replicates not repeated)."""
        if self.kind == "grid":
            return [dict(zip(self.names, combo)) for combo in
                    itertools.product(*(levels for _, levels in self.factors))]
        u = self.unit_samples()
        out = []
        for row in u:
            point = {}
            for (name, (lo, hi, log)), v in zip(self.factors, row):
                point[name] = (math.exp(math.log(lo) + v * (math.log(hi) - math.log(lo)))
                               if log else lo + v * (hi - lo))
            out.append(point)
        return out

    def scene(self, point) -> Scene:
        """The scene of one design point (raises SceneError if it is impossible)."""
        return apply_factors(self.base, point)

    def check_points(self) -> None:
        """Build every design point's scene: a level that makes an impossible scene is
        refused before any work (DesignError naming the point, the key and the value).
        Replicates only change the packing seed, so design points are enough."""
        for i, point in enumerate(self.design_points()):
            try:
                self.scene(point)
            except SceneError as exc:
                where = ", ".join(f"{k} = {_level_text(v)}" for k, v in point.items())
                raise DesignError(f"design point {i} ({where}) is not a valid scene: "
                                  f"{exc}") from None

    @property
    def string_factors(self) -> list[str]:
        """Factors whose levels are not all numbers (e.g. ``contact.law``): string
        coordinates of the cube, which no law can be a function of."""
        return [n for n, levels in self.factors
                if self.kind == "grid" and not all(_is_number(v) for v in levels)]


def _check_factor_name(name, base):
    if name in SHORTHANDS:
        return
    section, _, key = name.partition(".")
    if section not in base.to_dict() or key not in base.to_dict()[section]:
        raise DesignError(f"factor {name!r} is neither a shorthand "
                          f"({', '.join(SHORTHANDS)}) nor a scene key like 'coating.thickness'")
    if section == "loading" and key in ("final_strain", "increments"):
        raise DesignError(f"factor {name!r} would change the strain grid of the cube; "
                          "set it in the base scene instead")


def _sha256(path) -> str:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return "missing"
    return h.hexdigest()


def _is_number(v):
    return isinstance(v, (int, float))          # bool included: stored as 0 / 1


def _level_text(v):
    return repr(v) if isinstance(v, str) else str(v)


def level_coordinate(levels) -> np.ndarray:
    """The cube coordinate of a grid factor: floats, or strings (netCDF stores both)
    when a level is not a number (``contact.law = ["linear", "wavy"]``; a list level
    is written as its text)."""
    if all(_is_number(v) for v in levels):
        return np.asarray(levels, dtype=float)
    return np.array([v if isinstance(v, str) else str(v) for v in levels], dtype=str)


def apply_factors(base: Scene, point: dict[str, Any]) -> Scene:
    changes = {}
    for name, value in point.items():
        if name == "replicate":
            changes["tow.seed"] = base.tow.seed + int(value)
        elif name == "aspect_ratio":
            a, b = base.tow.semi_axes
            if not value > 0:
                raise SceneError(f"aspect_ratio = {value!r} must be > 0")
            area = a * b
            changes["tow.semi_axes"] = [math.sqrt(area * value), math.sqrt(area / value)]
        elif name in SHORTHANDS:
            changes[SHORTHANDS[name][0]] = value
        else:
            changes[name] = value
    return base.replace(changes)


def factor_attrs(name):
    if name in SHORTHANDS:
        return {"units": SHORTHANDS[name][1], "long_name": SHORTHANDS[name][2]}
    return {"long_name": f"scene key {name}"}
