"""Dense random wavy packings (issue 12, stress matrix): the energy that descent and the
predictor's energy test use must be the primitive of the force also where pairs rest in
near line contact, and dense packings must solve."""
import math

import numpy as np
import pytest

from multiscale_tow.micro.forces import WavyContact

D, E, BETA = 7e-6, 234e9, 350.0
H = 0.281 * D
K = math.pi * E / (8 * (1 - 0.2 ** 2))


@pytest.mark.parametrize("g0_over_h", [0.0, 0.003, 0.01, 0.1, 0.3, 1.0])
@pytest.mark.parametrize("bonded", [True, False])
def test_energy_is_the_primitive_of_the_force_across_the_rounded_kink(g0_over_h, bonded):
    """Within the band |g − g₀| < w the force is rounded; the energy must follow it. It
    did not (its slope was off by (K(g₀) − k_sep)·w/4, 43 N/m for a pair resting in line
    contact: energy descent then stalled with steps of 1e-9 on dense packings)."""
    w = WavyContact(D, E, H, BETA * H, K)
    g0 = g0_over_h * H
    k_sep = 0.1 * float(w.bending(g0)) if bonded else 0.0
    s = D + g0 + np.linspace(-4 * w.w, 4 * w.w, 40001)
    phi, dphi, _ = w(s, np.full_like(s, g0), k_sep)
    # the energy change against the integral of the force (trapezoid), from the start
    work = np.concatenate([[0.0], np.cumsum(0.5 * (dphi[1:] + dphi[:-1]) * np.diff(s))])
    scale = float(w.bending(g0)) * w.w / 4          # the size of the old slope error
    assert np.max(np.abs((phi - phi[0]) - work)) < 1e-3 * scale * (s[-1] - s[0])
