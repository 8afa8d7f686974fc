"""The membrane: pure-shear pre-stretch, tip measurement, and a reduced cutting run."""
import math
from pathlib import Path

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

def test_release_drift_sees_a_wake_still_recovering():
    """``F(a)`` whose release rate ``-dF/da = G - c exp(-(a - 10)/L)`` approaches ``G`` over
    the recovery length ``L``: the drift over [30, 80] is the difference of the two halves'
    mean rates; a linear ``F`` (steady release) has none."""
    a = np.linspace(10, 90, 801)
    G, c, L = 142.0, 116.0, 22.0
    F = 5000.0 - G * a - c * L * np.exp(-(a - 10) / L)
    g1, g2, drift = measure.release_drift(a, F, 30.0, 80.0)
    mean = lambda lo, hi: G - c * L * (np.exp(-(lo - 10) / L) - np.exp(-(hi - 10) / L)) / (hi - lo)
    # a least-squares slope of a smooth convex curve: its mean rate to well within 1 %
    assert g1 == pytest.approx(mean(30, 55), rel=1e-2)
    assert g2 == pytest.approx(mean(55, 80), rel=1e-2)
    assert drift == pytest.approx((g2 - g1) / measure.rate_per_length(a, -F, 30, 80), rel=1e-12)
    assert drift > 0.08                     # the (5, 1, lambda 3) cutting run has 0.11
    g1, g2, drift = measure.release_drift(a, 5000.0 - G * a, 30.0, 80.0)
    assert g1 == pytest.approx(G) and g2 == pytest.approx(G) and abs(drift) < 1e-12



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
    # the refined band must hold the half damage band (the AT1 profile reaches 1/2 l_f)
    with pytest.raises(ParameterError, match=r"MembraneGeometry.band_width = 0.3 is out of range"):
        MembraneGeometry(band_width=0.3)


def crack_time(history, level):
    rows = [r for r in history if r["phase"] == "propagation"]
    a = np.maximum.accumulate([r["a"] for r in rows])
    return float(np.interp(level, a, [r["t"] for r in rows]))


@pytest.mark.slow
def test_quick_cutting_regression():
    """Reduced cutting run (half width 20, height 30, a0 = 5, band h = 0.25, elastic, chi = 15,
    lambda_pre = 2, crack stopped at a = 20) at the default step control (BDF2, dd 0.1).

    Gold values from this configuration (2026-12-14).  The dt -> 0 limit of the time to reach
    a = 19 is 17.177 (BDF2 sequence dd = 0.05, 0.025, 0.0125: 17.163, 17.173, 17.176; backward
    Euler extrapolates to 17.178); the default is 0.25 % early.
    """
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
    from cutting import cutting_config
    from ngvpf.runner import run

    res = run(cutting_config(beta=5.0, tau=0.0, quick=True), None)
    s, h = res.summary, res.history
    assert s["status"] == "ok" and s["reached_a_stop"]
    t15, t19 = crack_time(h, 15.0), crack_time(h, 19.0)
    # regression: 1e-6 relative covers round-off differences between machines only
    assert t15 == pytest.approx(14.350932, rel=1e-6)
    assert t19 == pytest.approx(17.133934, rel=1e-6)
    # physics: within 0.5 % of the dt -> 0 limit (measured 0.25 %)
    assert t19 == pytest.approx(17.177, rel=5e-3)
    # the stored energy released per unit crack advance over a in [10, 19] is the tearing energy
    # of eq. (25) for this half width (22.5) within 2 % (measured 1.3 % low: the crack is still
    # accelerating in this short specimen, no steady phase)
    rows = [r for r in h if r["phase"] == "propagation" and 10 <= r["a"] <= 19]
    gam = -np.polyfit([r["a"] for r in rows], [r["E_stored"] for r in rows], 1)[0]
    assert gam == pytest.approx(measure.tearing_energy_analytic(2.0, 20.0), rel=2e-2)
    # energy balance over the propagation: below 1 % of the energy released
    assert s["energy_balance_error"] < 0.01


def test_summary_names_non_converged_numerics():
    """A cutting summary says whether its numerics are the converged ones and, where the
    elastic-case sequences measured it, how far its speed is from the converged one."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
    from cutting import cutting_config
    from ngvpf.problems.membrane import cutting_numerics
    assert cutting_numerics(cutting_config())["converged_settings"]
    assert cutting_numerics(cutting_config(band_h=0.125))["converged_settings"]
    n = cutting_numerics(cutting_config(dd_target=0.2, dd_max=0.4))
    assert not n["converged_settings"] and n["differs_in"] == ["dd_target = 0.2 > 0.1"]
    assert n["speed_offset_measured"] == pytest.approx(0.010, abs=1e-3)
    n = cutting_numerics(cutting_config(dt=0.04, time_scheme="euler", band_h=0.1))
    assert not n["converged_settings"] and len(n["differs_in"]) == 2
    assert n["speed_offset_measured"] is None and "has not been measured" in n["note"]
    # the viscous case needs a finer band than the elastic sequence says
    assert "viscous_band" not in cutting_numerics(cutting_config(tau=0.0))
    v = cutting_numerics(cutting_config(tau=0.1))["viscous_band"]
    assert not v["within_2_percent"] and v["offset_measured"] == pytest.approx(-0.029, abs=1e-3)
    v = cutting_numerics(cutting_config(tau=0.1, band_h=0.177))["viscous_band"]
    assert v["within_2_percent"] and abs(v["offset_measured"]) < 0.002


@pytest.mark.slow
def test_fixed_step_returns_to_its_dt_after_a_cut(monkeypatch):
    """A fixed-step run (``cutting_config(dt=...)``, the paper-like discretisation) keeps its
    step: a step that fails is cut, and the following ones grow back to dt.  (With no growth
    after a cut, one failure at the start of propagation kept a paper-like run at dt/32.)
    The first propagation attempt is made to fail on purpose."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
    from cutting import cutting_config
    from ngvpf.runner import run
    from ngvpf.solvers import SolverError
    from ngvpf.stepper import Stepper
    attempt = Stepper._attempt
    failed = []

    def failing_once(self, phase, dt):
        if phase.name == "propagation" and not failed:
            failed.append(dt)
            raise SolverError("forced failure", "test")
        return attempt(self, phase, dt)

    monkeypatch.setattr(Stepper, "_attempt", failing_once)
    cfg = cutting_config(tau=0.0, quick=True, dt=0.04, time_scheme="euler")
    cfg = cfg.replace(loading=cfg.loading.replace(a_stop=5.3))
    rows = [r for r in run(cfg, None, threads=1).history if r["phase"] == "propagation"]
    assert failed == [pytest.approx(0.04)]
    assert rows[0]["cuts"] == 1 and rows[0]["dt"] == pytest.approx(0.02)
    # one more step at the cut size (a cut step does not grow dt), then back to dt for good
    assert rows[1]["dt"] == pytest.approx(0.02)
    assert [r["dt"] for r in rows[2:]] == [pytest.approx(0.04)] * (len(rows) - 2)
    assert len(rows) >= 5


@pytest.mark.slow
def test_an_arrested_crack_ends_the_run():
    """Below the propagation threshold (quick specimen, lambda_pre = 1.3: Gamma = 2.8 against
    a fracture energy of about 13 per unit length in the half domain) the crack does not run:
    the run ends once the tip has moved less than ``arrest_length`` over ``arrest_time``,
    well before ``t_max``, with ``arrested`` and a zero steady speed in its summary."""
    import sys
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
    from cutting import cutting_config
    from ngvpf.runner import run
    cfg = cutting_config(lambda_pre=1.3, tau=0.0, quick=True)
    cfg = cfg.replace(loading=cfg.loading.replace(arrest_time=4.0))
    s = run(cfg, None, threads=1).summary
    assert s["status"] == "ok" and s["arrested"] and not s["reached_a_stop"]
    assert s["steady_speed"] == 0.0
    assert 4.0 <= s["t_final"] < 4.5            # dt_max = 0.2: within one step of the window
    assert s["a_final"] < cfg.geometry.crack_length + 0.5
    with pytest.raises(ParameterError, match="arrest_time"):
        CuttingLoading(arrest_time=0.0)
