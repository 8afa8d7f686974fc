"""Regression and convergence of the bar rupture (paper Section 4, Fig. 5).

Gold values come from the runs recorded in the comments; the converged reference is the
study's default (L = 40, h = 0.04, dlog = 4e-3) at e0 tau_v = 1:
onset (4.150925, 7.430228), peak (4.250657, 7.461219).
"""
import pytest

from ngvpf.runner import run
from ngvpf.studies.bar import bar_rupture

CONVERGED = {"onset_stretch": 4.150925, "onset_stress": 7.430228,
             "peak_stretch": 4.250657, "peak_stress": 7.461219}


@pytest.mark.slow
def test_quick_rupture_regression():
    """Full rupture at the quick settings (L = 20, h = 0.08, dlog = 4e-3), e0 tau_v = 1."""
    s = run(bar_rupture(1.0, quick=True), None).summary
    assert s["status"] == "ok" and s["ruptured"]
    # energy balance (issue requirement): better than 1 % of the external work
    assert s["energy_balance_error"] < 0.01
    # regression against this run's own gold values; 1e-6 relative leaves room
    # for round-off differences of the sparse solvers between machines, nothing more
    gold = {"onset_stretch": 4.151491148545, "onset_stress": 7.430055879215,
            "peak_stretch": 4.250656690144, "peak_stress": 7.460824835660}
    for k, v in gold.items():
        assert s[k] == pytest.approx(v, rel=1e-6), k
    # physics: the quick onset is within 1e-3 of the converged one (measured: 1.4e-4 in the
    # stretch, 2.3e-5 in the stress); the peak stress too (measured 5e-5)
    assert s["onset_stretch"] == pytest.approx(CONVERGED["onset_stretch"], rel=1e-3)
    assert s["onset_stress"] == pytest.approx(CONVERGED["onset_stress"], rel=1e-3)
    assert s["peak_stress"] == pytest.approx(CONVERGED["peak_stress"], rel=1e-3)
    # onset between the homogeneous limits: instantaneous 2.435 < onset < relaxed 5.010
    assert 2.435 < s["onset_stretch"] < 5.010
    # damage spreads beyond the band at this rate (see docs): a homogeneous background
    assert 0.01 < s["d_far"] < 0.2


@pytest.mark.slow
@pytest.mark.parametrize("change", ["length", "mesh", "dt"])
def test_onset_converged(change):
    """Onset stretch and stress change by less than 1e-3 relative when L is doubled, the mesh
    halved or the step halved (from L = 20, h = 0.08, dlog = 4e-3, stopped at onset)."""
    base = {"loading": {"stop": "onset", "dlog_max": 4e-3}}
    ref = run(bar_rupture(1.0, quick=True, **base), None).summary
    ch = {"length": {"geometry": {"length": 40.0}},
          "mesh": {"geometry": {"h_fine": 0.04, "h_coarse": 0.5}},
          "dt": {"loading": {"dlog_max": 2e-3}}}[change]
    cfg = bar_rupture(1.0, quick=True, loading={**base["loading"], **ch.get("loading", {})},
                         geometry=ch.get("geometry", {}))
    s = run(cfg, None).summary
    for k in ("onset_stretch", "onset_stress"):
        assert abs(s[k] / ref[k] - 1) < 1e-3, (k, s[k], ref[k])
