"""The membrane: pure-shear pre-stretch, tip measurement, and a reduced cutting run."""
import math

import numpy as np
import pytest

from ngvpf import measure
from ngvpf.params import (CuttingLoading, CuttingRun, Material, MembraneGeometry,
                          ParameterError, Solver)


def test_tip_position_interpolates_the_level():
    y = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    d = np.array([1.0, 1.0, 0.8, 0.2, 0.0])
    assert measure.tip_position(y, d, 0.5) == pytest.approx(2.5)
    assert measure.tip_position(y, np.zeros(5), 0.5) == 0.0
    assert measure.tip_position(y, np.ones(5), 0.5) == 4.0


def test_steady_window_finds_the_constant_speed_phase():
    """Synthetic history: acceleration to a = 30, constant speed 4 up to a = 80, then faster."""
    t = np.linspace(0, 40, 4001)
    a = np.empty_like(t)
    a1, v = 30.0, 4.0
    t1 = 10.0
    for i, ti in enumerate(t):
        if ti < t1:
            a[i] = 10 + (a1 - 10) * (ti / t1) ** 2       # accelerating (speed -> 4 at t1)
        else:
            a[i] = a1 + v * (ti - t1) + (0.2 * max(0.0, ti - 22.5) ** 2)
    a = a[a <= 95]
    t = t[: len(a)]
    w = measure.steady_window(t, a)
    assert w["speed"] == pytest.approx(4.0, rel=5e-3)
    assert 25 <= w["a_start"] <= 36 and 70 <= w["a_end"] <= 85


def test_tearing_energy_analytic():
    # eq. (25) for the half domain (b/2 = 40): 20 (l^2 + l^-2 - 2); lambda = 2 -> 45
    assert measure.tearing_energy_analytic(2.0, 40.0) == pytest.approx(45.0)


def test_cutting_input_checks():
    with pytest.raises(ParameterError, match=r"CuttingLoading.lambda_pre = 0.9 is out of range"):
        CuttingLoading(lambda_pre=0.9)
    with pytest.raises(ParameterError, match=r"stores psi_pre = .* >= 3 chi/4"):
        CuttingRun(material=Material(chi=2.0), loading=CuttingLoading(lambda_pre=3.0))
    with pytest.raises(ParameterError, match=r"MembraneGeometry.crack_length = 120.0 is out of range"):
        MembraneGeometry(crack_length=120.0)
    with pytest.raises(ParameterError, match=r"MembraneGeometry.band_h = 0.6 is out of range"):
        MembraneGeometry(band_h=0.6)
    with pytest.warns(UserWarning, match=r"band_h = 0.4 is coarser than l_f/4"):
        MembraneGeometry(band_h=0.4)
