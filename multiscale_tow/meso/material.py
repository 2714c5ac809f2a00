"""Plane-strain material of the meso model: a secant-orthotropic law scaled by the
fitted transverse-compression law.

Stress (Voigt, tension positive) ``σ = E_s(e) · C̃ · ε`` with ``ε = (εxx, εyy, γxy)``,
``e = −εyy`` the local transverse compression and ``E_s(e) = p(e)/e`` the secant of the
law's pressure ``p`` (for ``e`` below ``floor_strain`` the secant there, i.e. linear).
``C̃`` is fixed::

    [[lateral_stiffness_ratio, lateral_ratio, 0           ],
     [lateral_ratio,           1,             0           ],
     [0,                       0,             shear_ratio ]]

so that under uniaxial strain (``εxx = γxy = 0``) ``−σyy = p(e)`` exactly: the law is
recovered pointwise, and ``lateral_ratio = σxx/σyy`` there.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

__all__ = ["Material"]


@dataclass(frozen=True)
class Material:
    """Secant-orthotropic plane-strain material (``pressure`` in Pa of strain).

    >>> m = Material.isotropic(10e9, 0.3)
    >>> round(float(m.pressure(0.01)) / 1e6, 3)     # constrained modulus × strain [MPa]
    134.615
    """
    pressure: Callable[[np.ndarray], np.ndarray]      #: p(e) [Pa], e ≥ 0
    tangent: Callable[[np.ndarray], np.ndarray]       #: dp/de [Pa]
    lateral_stiffness_ratio: float = 1.0
    lateral_ratio: float = 0.0
    shear_ratio: float = 0.1
    floor_strain: float = 1e-4
    description: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        c11, c12, g = self.lateral_stiffness_ratio, self.lateral_ratio, self.shear_ratio
        for name, v in (("lateral_stiffness_ratio", c11), ("shear_ratio", g),
                        ("floor_strain", self.floor_strain)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"meso material {name} = {v!r}: must be positive")
        if not (np.isfinite(c12) and c12 * c12 < c11):
            raise ValueError(f"meso material lateral_ratio = {c12!r}: need lateral_ratio² < "
                             f"lateral_stiffness_ratio = {c11} (positive definite)")

    @property
    def matrix(self):
        """C̃ (3×3, Voigt)."""
        c11, c12, g = self.lateral_stiffness_ratio, self.lateral_ratio, self.shear_ratio
        return np.array([[c11, c12, 0.0], [c12, 1.0, 0.0], [0.0, 0.0, g]])

    @classmethod
    def isotropic(cls, modulus, poisson_ratio):
        """Linear isotropic plane strain (Young's modulus [Pa], Poisson's ratio)."""
        E, nu = float(modulus), float(poisson_ratio)
        lam = E * nu / ((1 + nu) * (1 - 2 * nu))
        mu = E / (2 * (1 + nu))
        M = lam + 2 * mu
        return cls(lambda e: M * np.asarray(e, float), lambda e: np.full_like(np.asarray(e, float), M),
                   lateral_stiffness_ratio=1.0, lateral_ratio=lam / M, shear_ratio=mu / M,
                   description={"kind": "isotropic", "modulus": E, "poisson_ratio": nu})

    def secant(self, e):
        """E_s(e) [Pa] and dE_s/de, vectorised."""
        e = np.asarray(e, float)
        f = self.floor_strain
        ee = np.maximum(e, f)
        p, dp = self.pressure(ee), self.tangent(ee)
        Es = p / ee
        dEs = np.where(e > f, (dp * ee - p) / (ee * ee), 0.0)
        return Es, dEs

    def reference_modulus(self):
        """The secant modulus at the floor strain [Pa]: the small-strain stiffness."""
        return float(self.secant(np.array([self.floor_strain]))[0][0])
