"""Scenes: the frozen, validated input of one micro solve.

A scene is loaded from TOML (SI units throughout). Every section validates itself on
construction (``__post_init__``) and the scene checks what ties sections together, so
that a scene built in Python is held to the same ranges as one read from a file: every
error names the key, the value and what is allowed, and is raised before any work is
done. An optional key is ``None`` where it is absent (TOML has no null: the key is left
out of the file).

>>> from multiscale_tow import Scene
>>> scene = Scene.paper()
>>> scene.tow.semi_axes
(0.0008, 0.0001)
>>> scene.replace({"loading.increments": 10}).loading.increments
10
>>> Tow(semi_axes=(-1e-3, 1e-4))
Traceback (most recent call last):
...
multiscale_tow.scene.SceneError: tow.semi_axes[0] = -0.001 is out of range: must be > 0.0
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

__all__ = ["Scene", "SceneError", "Tow", "Fiber", "Coating", "Contact", "Loading",
           "Solver", "Output"]


class SceneError(ValueError):
    """An invalid scene: the message names the key, the value and what is allowed."""


@dataclass(frozen=True)
class Tow:
    semi_axes: tuple[float, float] = (0.8e-3, 0.1e-3)   #: a, b [m]
    shape: str = "ellipse"                              #: ellipse (paper) | rectangle (half-width a, half-thickness b)
    fiber_diameter: float = 10e-6                       #: [m]
    packing: str = "square"                             #: square | hexagonal | random
    volume_fraction: float = 0.6                        #: random packing target [1]
    seed: int = 0                                       #: random packing seed
    filaments: str = ""                                 #: CSV of centres x,y [m]
    symmetry: str = "quarter"                           #: quarter | full
    bond_gap: float = 0.05                              #: pairs closer than d (1 + bond_gap) are bonded

    def __post_init__(self):
        _check_section("tow", self)
        a, b = self.semi_axes
        for i, v in enumerate((a, b)):
            _check_range(f"tow.semi_axes[{i}]", v, 0.0, None, False)
        d = self.fiber_diameter
        if min(a, b) < d:
            raise SceneError(f"tow.semi_axes = [{a}, {b}] m: both semi-axes must be at least "
                             f"one fiber_diameter ({d} m)")
        if a < b:
            raise SceneError(f"tow.semi_axes = [{a}, {b}]: give the width semi-axis a first "
                             "(a >= b; the plate compresses along b)")


@dataclass(frozen=True)
class Fiber:
    modulus: float = 400e9                   #: axial modulus E_f [Pa] (paper's contact law)
    poisson_ratio: float = 0.2               #: nu_f [1]
    transverse_modulus: float | None = None          #: E_T [Pa] of the contact laws; None (absent): use modulus (paper)
    transverse_poisson_ratio: float | None = None    #: nu_T [1] of the contact laws; None (absent): use poisson_ratio

    def __post_init__(self):
        _check_section("fiber", self)
        nu_t = self.transverse_poisson_ratio
        if nu_t is not None:
            _check_range("fiber.transverse_poisson_ratio", nu_t, 0.0, None, True)
            if nu_t >= 0.5:
                raise SceneError(f"fiber.transverse_poisson_ratio = {nu_t} must be < 0.5")


@dataclass(frozen=True)
class Coating:
    modulus: float = 3.0e9                   #: E_r [Pa]
    thickness: float = 10e-6                 #: h [m]; 0 = no coating
    compression_ratio: float = 0.0           #: rod stiffness in compression / tension
    strength: float = 0.0                    #: rupture stress [Pa]; 0 = never ruptures
    on_rupture: str = "stop"                 #: stop | break

    def __post_init__(self):
        _check_section("coating", self)


@dataclass(frozen=True)
class Contact:
    law: str = "linear"                      #: linear (paper eq. 1) | johnson | wavy
    separation_stiffness_ratio: float = 0.1  #: k_sep / k
    tangential_stiffness_ratio: float = 0.1  #: k_t / k, elastic stick of bonded pairs (0: literal paper)
    friction: float = 0.0                    #: Coulomb μ of the other contacts (0: paper), stick stiffness k_t
    sizing_bond: bool = True                 #: bonded pairs carry the elastic stick k_t (false: they are frictional contacts too)
    plate_friction: float = 0.0              #: Coulomb μ between plate and filaments (0: frictionless plate, paper)
    waviness_height: float = 0.0             #: [m] law "wavy": the gap that bending of the fibre takes up
    waviness_span: float = 0.0               #: [m] law "wavy": span between contacts along the fibre (at that gap)
    waviness_envelope: float = 1.0           #: law "wavy": diameter at which two sections touch / fibre diameter (1: the bare fibre)

    def __post_init__(self):
        _check_section("contact", self)
        for key in ("friction", "plate_friction"):
            mu = getattr(self, key)
            if mu > 0 and self.tangential_stiffness_ratio <= 0:
                raise SceneError(f"contact.{key} = {mu} needs a stick stiffness: set "
                                 "contact.tangential_stiffness_ratio > 0")


@dataclass(frozen=True)
class Loading:
    final_strain: float = 0.05               #: thickness reduction / initial thickness
    increments: int = 50
    stop_at_coating_stress: float = 0.0      #: [Pa]; stop once exceeded, 0 = never
    stop_at_force: float = 0.0               #: [N/m]; stop once exceeded, 0 = never
    lateral: str = "free"                    #: free (paper) | die: rigid frictionless side walls at the initial width | periodic: a periodic cell (no plates, walls or belt)
    #: the periodic cell's deformation path (``lateral = "periodic"`` only; absent:
    #: uniaxial): uniaxial strain (y shortened by ``strain``, x held), biaxial
    #: (both shortened by ``strain``) or shear at constant area (y shortened, x
    #: lengthened by 1 / (1 − strain))
    path: str | None = None

    def __post_init__(self):
        _check_section("loading", self)


@dataclass(frozen=True)
class Solver:
    tolerance: float = 1e-5                  #: max free residual / largest force
    max_iterations: int = 25                 #: Newton iterations before a cut-back
    max_cutbacks: int = 8                    #: halvings of an increment before giving up
    predictor: str = "secant"                #: secant | constant | tangent
    method: str = "newton"                   #: newton (nearest equilibrium) | minimise (energy descent)
    linear_solver: str = "auto"              #: auto (qdldl if installed) | qdldl | superlu | pardiso
    line_search: bool = True                 #: energy back-tracking
    stability: bool = True                   #: inertia of the tangent at each increment
    descent: str = "projected"               #: minimise on an indefinite tangent: projected | projected_kept | shifted
    snap_refinement: int = 0                 #: halvings of a step that snaps through (0: off)
    snap_tolerance: float = 0.02             #: dissipated / plate work that marks a snap-through
    release_residual: float = 1e-2           #: residual below which plates and walls let go of what they pull (0: at convergence only)
    saddle_escape: bool = False              #: projected descent: scale the step along the unstable mode of a saddle

    def __post_init__(self):
        _check_section("solver", self)


@dataclass(frozen=True)
class Output:
    fields: tuple[str, ...] = ("force", "coating")   #: add "positions" for centres

    def __post_init__(self):
        for f in self.fields:
            if f not in _OUTPUT_FIELDS:
                raise SceneError(f"output.fields contains {f!r}; allowed: "
                                 f"{', '.join(map(repr, _OUTPUT_FIELDS))}")


_SECTIONS = {"tow": Tow, "fiber": Fiber, "coating": Coating, "contact": Contact,
             "loading": Loading, "solver": Solver, "output": Output}

_CHOICES = {
    ("tow", "packing"): ("square", "hexagonal", "random"),
    ("tow", "symmetry"): ("quarter", "full"),
    ("tow", "shape"): ("ellipse", "rectangle"),
    ("contact", "law"): ("linear", "johnson", "wavy"),
    ("coating", "on_rupture"): ("stop", "break"),
    ("loading", "lateral"): ("free", "die", "periodic"),
    ("loading", "path"): (None, "uniaxial", "biaxial", "shear"),
    ("solver", "predictor"): ("secant", "constant", "tangent"),
    ("solver", "method"): ("newton", "minimise"),
    ("solver", "descent"): ("shifted", "projected", "projected_kept"),
    ("solver", "linear_solver"): ("auto", "qdldl", "superlu", "pardiso"),
}
_OUTPUT_FIELDS = ("force", "coating", "positions")

#: (section, key) -> (lower, upper, lower_inclusive); None = unbounded; an optional key
#: (``None``: absent) is held to its range where it is given
_RANGES = {
    ("tow", "fiber_diameter"): (0.0, None, False),
    ("tow", "volume_fraction"): (0.0, 0.80, False),
    ("tow", "bond_gap"): (0.0, 0.4, True),
    ("fiber", "modulus"): (0.0, None, False),
    ("fiber", "poisson_ratio"): (-1.0, 0.5, False),
    ("fiber", "transverse_modulus"): (0.0, None, False),
    ("coating", "modulus"): (0.0, None, False),
    ("coating", "thickness"): (0.0, None, True),
    ("coating", "compression_ratio"): (0.0, 1.0, True),
    ("coating", "strength"): (0.0, None, True),
    ("contact", "separation_stiffness_ratio"): (0.0, 10.0, True),
    ("contact", "tangential_stiffness_ratio"): (0.0, 10.0, True),
    ("contact", "friction"): (0.0, 10.0, True),
    ("contact", "plate_friction"): (0.0, 10.0, True),
    ("contact", "waviness_height"): (0.0, None, True),
    ("contact", "waviness_span"): (0.0, None, True),
    ("contact", "waviness_envelope"): (1.0, 1.5, True),
    ("loading", "final_strain"): (0.0, 0.6, False),
    ("loading", "increments"): (1, 100000, True),
    ("loading", "stop_at_coating_stress"): (0.0, None, True),
    ("loading", "stop_at_force"): (0.0, None, True),
    ("solver", "tolerance"): (0.0, 1e-2, False),
    ("solver", "max_iterations"): (1, 10000, True),
    ("solver", "max_cutbacks"): (0, 60, True),
    ("solver", "snap_refinement"): (0, 20, True),
    ("solver", "snap_tolerance"): (0.0, 1.0, False),
    ("solver", "release_residual"): (0.0, 1.0, True),
}


@dataclass(frozen=True)
class Scene:
    """One micro problem: tow geometry, materials, contact law, loading, solver.

    All quantities SI: metres, pascals, forces per metre of tow length (N/m).
    """
    tow: Tow = field(default_factory=Tow)
    fiber: Fiber = field(default_factory=Fiber)
    coating: Coating = field(default_factory=Coating)
    contact: Contact = field(default_factory=Contact)
    loading: Loading = field(default_factory=Loading)
    solver: Solver = field(default_factory=Solver)
    output: Output = field(default_factory=Output)
    source: str = field(default="", compare=False)   #: directory relative paths refer to

    def __post_init__(self):
        self.validate()

    # -- construction -------------------------------------------------------------
    @classmethod
    def paper(cls) -> "Scene":
        """The paper's scene: a = 0.8 mm, b = 0.1 mm, d = 10 µm, square packing, quarter.

        One addition to the paper: reference contacts carry an elastic stick stiffness
        ``contact.tangential_stiffness_ratio = 0.1``. Without it (the literal paper,
        ratio 0) the square lattice of frictionless discs is a mechanism, its tangent
        is singular or indefinite from the first increment and no Newton method here
        converges it reliably past ~0.1 % strain (docs/physics.md, "The paper's model
        is a mechanism").
        """
        return cls()

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "") -> "Scene":
        """Build a scene from nested tables (as read from TOML), validating every key."""
        if not isinstance(data, dict):
            raise SceneError(f"a scene must be a table of sections, got {type(data).__name__}")
        unknown = sorted(set(data) - set(_SECTIONS))
        if unknown:
            raise SceneError(f"unknown section [{unknown[0]}]; allowed sections: "
                             f"{', '.join(_SECTIONS)}")
        parts = {}
        for name, klass in _SECTIONS.items():
            table = data.get(name, {})
            if not isinstance(table, dict):
                raise SceneError(f"[{name}] must be a table, got {table!r}")
            parts[name] = _build_section(name, klass, table)
        return cls(**parts, source=source)

    @classmethod
    def from_toml(cls, path: str | Path) -> "Scene":
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise SceneError(f"cannot read scene file {str(path)!r}: {exc.strerror}") from None
        return cls.from_toml_text(text, source=str(path.resolve().parent))

    @classmethod
    def from_toml_text(cls, text: str, source: str = "") -> "Scene":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(f"scene is not valid TOML: {exc}") from None
        return cls.from_dict(data, source=source)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        out = {}
        for name in _SECTIONS:
            section = getattr(self, name)
            out[name] = {f.name: _plain(getattr(section, f.name)) for f in fields(section)}
        return out

    def to_toml(self, *, identity: bool = False) -> str:
        """The scene as TOML text; ``Scene.from_toml_text(s.to_toml()) == s``.

        An absent optional key (``None``) is left out. ``identity``: the text a
        design's fingerprint hashes, so that a sweep made before a change of the scene
        keys resumes: the keys added later (``LATER_KEYS``) are left out where they hold
        the value that reproduces the results from before them, and an absent key is
        written as the value that meant "absent" before it could be left out
        (``ABSENT_AS``)."""
        lines = []
        for name, table in self.to_dict().items():
            lines.append(f"[{name}]")
            for key, value in table.items():
                if identity and LATER_KEYS.get((name, key), _NONE) == value:
                    continue
                if value is None:
                    if not identity:
                        continue
                    value = ABSENT_AS[(name, key)]
                lines.append(f"{key} = {_toml_value(value)}")
            lines.append("")
        return "\n".join(lines)

    def replace(self, changes: dict[str, Any]) -> "Scene":
        """A new scene with dotted keys changed, e.g. ``{"coating.thickness": 5e-6}``."""
        data = self.to_dict()
        for dotted, value in changes.items():
            section, _, key = dotted.partition(".")
            if section not in data or key not in data[section]:
                raise SceneError(f"unknown scene key {dotted!r}")
            data[section][key] = value
        return Scene.from_dict(data, source=self.source)

    # -- derived ------------------------------------------------------------------
    @property
    def contact_stiffness(self) -> float:
        """k = π E L / (8 (1 − ν²)) [N/m per m of approach], paper eq. (1), L = 1 m."""
        e, nu = self.contact_modulus
        return math.pi * e / (8.0 * (1.0 - nu * nu))

    @property
    def contact_modulus(self) -> tuple[float, float]:
        """(E, ν) used by the contact law: the transverse pair when given, else axial."""
        f = self.fiber
        e = f.modulus if f.transverse_modulus is None else f.transverse_modulus
        nu = f.poisson_ratio if f.transverse_poisson_ratio is None else f.transverse_poisson_ratio
        return e, nu

    @property
    def contact_diameter(self) -> float:
        """The diameter of a filament's section in the contact geometry [m]: the fibre
        diameter, times ``contact.waviness_envelope`` for the wavy law (the envelope of
        a wavy fibre's section; Vf is always counted with the fibre diameter)."""
        c = self.contact
        return self.tow.fiber_diameter * (c.waviness_envelope if c.law == "wavy" else 1.0)

    @property
    def packed_volume_fraction(self) -> float:
        """What the random packer aims at: ``tow.volume_fraction`` (the fibres') in the
        area of the sections it places (``contact_diameter``)."""
        return self.tow.volume_fraction * (self.contact_diameter / self.tow.fiber_diameter) ** 2

    def filaments_path(self) -> Path | None:
        if not self.tow.filaments:
            return None
        p = Path(self.tow.filaments)
        return p if p.is_absolute() or not self.source else Path(self.source) / p

    # -- validation ---------------------------------------------------------------
    def validate(self) -> None:
        """What ties the sections together (each section checks its own keys)."""
        self._validate_waviness()
        self._validate_cell()
        sv = self.solver
        if sv.saddle_escape and (sv.descent != "projected" or sv.linear_solver == "superlu"):
            raise SceneError("solver.saddle_escape = true scales the steps of the projected "
                             "descent along the kept direction of negative curvature: it "
                             "needs solver.descent = 'projected' and an LDLᵀ factoriser "
                             "(solver.linear_solver 'auto', 'qdldl' or 'pardiso'); got "
                             f"descent = {sv.descent!r}, linear_solver = "
                             f"{sv.linear_solver!r}")
        if self.tow.packing == "random" and not self.tow.filaments:
            limit = _RANDOM_VF_LIMIT
            # the packer places the sections' envelopes (contact.waviness_envelope)
            scale = (self.contact_diameter / self.tow.fiber_diameter) ** 2
            if self.packed_volume_fraction > limit:
                raise SceneError(f"tow.volume_fraction = {self.tow.volume_fraction} is above "
                                 f"what the random packing reaches (at most {limit}"
                                 + (f" / {scale:.4g} = {limit / scale:.4g} with "
                                    "contact.waviness_envelope = "
                                    f"{self.contact.waviness_envelope}" if scale != 1 else "")
                                 + ")")
        path = self.filaments_path()
        if path is not None and not path.is_file():
            raise SceneError(f"tow.filaments = {self.tow.filaments!r}: file {str(path)!r} "
                             "does not exist")

    def _validate_cell(self):
        """A periodic cell is a random packing of the full rectangle 2a × 2b with no
        belt; a deformation path belongs to a cell only."""
        lo, tow = self.loading, self.tow
        if lo.lateral != "periodic":
            if lo.path is not None:
                raise SceneError(f"loading.path = {lo.path!r} needs loading.lateral = "
                                 f"'periodic' (lateral is {lo.lateral!r})")
            return
        wrong = [(k, v, want) for k, v, want in (
            ("tow.packing", tow.packing, "random"), ("tow.symmetry", tow.symmetry, "full"),
            ("tow.shape", tow.shape, "rectangle")) if v != want]
        if tow.filaments:
            wrong.insert(0, ("tow.filaments", tow.filaments, ""))
        if wrong:
            k, v, want = wrong[0]
            raise SceneError(f"{k} = {v!r}: a periodic cell (loading.lateral = "
                             f"'periodic') is a random packing of the full rectangle "
                             f"2a x 2b; set {k} = {want!r}")
        if self.contact.plate_friction > 0:
            raise SceneError(f"contact.plate_friction = {self.contact.plate_friction}: a "
                             "periodic cell has no plates")
        box = 2 * min(tow.semi_axes)
        reach = 2 * (self.contact_diameter + self.contact.waviness_height)
        if box < 2 * reach:
            raise SceneError(f"tow.semi_axes = {list(tow.semi_axes)}: a periodic cell "
                             f"needs a box of at least {2 * reach:.3g} m a side (4 "
                             "interaction ranges), so that a filament meets each "
                             "neighbour through one image only")

    def _validate_waviness(self):
        c, d = self.contact, self.tow.fiber_diameter
        h, span = c.waviness_height, c.waviness_span
        if c.law != "wavy":
            if h > 0 or span > 0 or c.waviness_envelope != 1.0:
                raise SceneError(f"contact.waviness_height = {h}, contact.waviness_span = "
                                 f"{span}, contact.waviness_envelope = "
                                 f"{c.waviness_envelope}: waviness needs contact.law = "
                                 f"'wavy' (law is {c.law!r})")
            return
        if not h > 0 or not span > 0:
            raise SceneError(f"contact.law = 'wavy' needs contact.waviness_height > 0 and "
                             f"contact.waviness_span > 0 [m] (got {h}, {span}); e.g. "
                             f"height 0.28 d = {0.28 * d:.3g} m and span 350 × height "
                             "(Gutowski's AS4 fit)")
        if h > 0.5 * d:
            raise SceneError(f"contact.waviness_height = {h} m is out of range: at most "
                             f"half a fibre diameter ({0.5 * d} m)")
        if span < 10 * h:
            raise SceneError(f"contact.waviness_span = {span} m is out of range: the beam "
                             f"law needs a slender span, at least 10 × waviness_height "
                             f"({10 * h} m)")


#: scene keys added after designs were first fingerprinted, with the value that gives
#: the results from before them (``Scene.to_toml(identity=True)`` leaves them out there)
LATER_KEYS = {("contact", "waviness_envelope"): 1.0, ("loading", "path"): None,
              ("solver", "release_residual"): 0.0, ("solver", "saddle_escape"): False}
_NONE = object()

#: optional keys (``None``: absent) -> the value that meant "absent" in scene files
#: before the key could be left out. Such a file still loads with its meaning (0 for
#: the modulus, any negative value for the Poisson ratio reads as absent), and an
#: absent key is hashed as this value (``Scene.to_toml(identity=True)``), so that the
#: fingerprints of designs stay what they were.
ABSENT_AS = {("fiber", "transverse_modulus"): 0.0, ("fiber", "transverse_poisson_ratio"): -1.0}
#: optional keys that hold a word (absent: None)
_OPTIONAL_TEXT = {("loading", "path")}
_READ_AS_ABSENT = {("fiber", "transverse_modulus"): lambda v: v == 0,
                   ("fiber", "transverse_poisson_ratio"): lambda v: v < 0}

#: highest fibre volume fraction (inside the ellipse) the random packer is allowed to aim at
_RANDOM_VF_LIMIT = 0.75


def _check_section(name, section):
    """The ranges and choices of one section's keys; ``SceneError`` naming the first
    key out of them."""
    for (sec, key), (lo, hi, inclusive) in _RANGES.items():
        value = getattr(section, key) if sec == name else None
        if value is not None:
            _check_range(f"{name}.{key}", value, lo, hi, inclusive)
    for (sec, key), allowed in _CHOICES.items():
        if sec == name and getattr(section, key) not in allowed:
            words = [repr(a) for a in allowed if a is not None]
            raise SceneError(f"{name}.{key} = {getattr(section, key)!r} is not allowed; "
                             f"choose one of {', '.join(words)}"
                             + (" (or leave it out)" if None in allowed else ""))


def _check_range(name, value, lo, hi, inclusive):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{name} = {value!r} must be a number")
    if math.isnan(value) or math.isinf(value):
        raise SceneError(f"{name} = {value!r} must be a finite number")
    if lo is not None and (value < lo or (value == lo and not inclusive)):
        op = ">=" if inclusive else ">"
        raise SceneError(f"{name} = {value!r} is out of range: must be {op} {lo}"
                         + (f" and <= {hi}" if hi is not None else ""))
    if hi is not None and value > hi:
        raise SceneError(f"{name} = {value!r} is out of range: must be <= {hi}")


def _build_section(name, klass, table):
    known = {f.name: f for f in fields(klass)}
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise SceneError(f"unknown key {name}.{unknown[0]}; allowed keys in [{name}]: "
                         f"{', '.join(known)}")
    kwargs = {}
    for key, value in table.items():
        default = known[key].default
        if default is dataclasses.MISSING:
            default = known[key].default_factory()
        if default is None and (name, key) in _OPTIONAL_TEXT:   # absent or a word
            kwargs[key] = None if value is None else _coerce(f"{name}.{key}", value, "")
        elif default is None:           # an optional key: absent (None) or a number
            value = None if value is None else _coerce(f"{name}.{key}", value, 0.0)
            absent = value is None or _READ_AS_ABSENT[(name, key)](value)
            kwargs[key] = None if absent else value
        else:
            kwargs[key] = _coerce(f"{name}.{key}", value, default)
    return klass(**kwargs)


def _coerce(name, value, default):
    """Check the TOML value against the type of the default; ints are accepted as floats."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise SceneError(f"{name} = {value!r} must be true or false")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise SceneError(f"{name} = {value!r} must be an integer")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{name} = {value!r} must be a number")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise SceneError(f"{name} = {value!r} must be a string")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise SceneError(f"{name} = {value!r} must be a list")
        if default and isinstance(default[0], float):
            if len(value) != len(default):
                raise SceneError(f"{name} = {value!r} must be a list of {len(default)} numbers")
            return tuple(_coerce(f"{name}[{i}]", v, 0.0) for i, v in enumerate(value))
        return tuple(_coerce(f"{name}[{i}]", v, "") for i, v in enumerate(value))
    raise TypeError(default)


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return str(value)
