"""Pre-notched stretching (paper Section 5.3): a reduced run with gold values."""
import pytest

from ngvpf.params import Material, ParameterError, PrenotchedLoading, PrenotchedRun
from ngvpf.studies.prenotched import prenotched


def test_prenotched_input_checks():
    with pytest.raises(ParameterError,
                       match=r"loading.lambdadot = -0.01 is out of range"):
        PrenotchedLoading(lambdadot=-0.01)
    with pytest.raises(ParameterError, match=r"loading.lambdadot = 0.0 is out of range"):
        PrenotchedLoading(lambdadot=0.0)
    with pytest.raises(ParameterError, match=r"needs damage"):
        PrenotchedRun(material=Material(chi=float("inf")))


@pytest.mark.slow
def test_quick_prenotched_regression(tmp_path):
    """tau = 100, beta = 5, chi = 15, lambdadot = 0.1 (the fast, hard regime) on the reduced
    specimen (half width 20, height 30, a0 = 5, band h = 0.25), stopped when the stress has
    fallen to half its peak."""
    from ngvpf import results
    from ngvpf.runner import run
    s = run(prenotched(0.1, 100.0, quick=True), tmp_path).summary
    assert s["status"] == "ok" and s["past_peak"]
    # gold values of this configuration; 1e-6 relative: round-off (the Newton tolerance moves
    # them by about 1e-8, 1e-8 against 1e-14 on the squared decrement; the Hessian assembled
    # whole instead of near the front moves the peak stress by 1.7e-6 and its stretch by 8e-7)
    assert s["onset_stretch"] == pytest.approx(GOLD["onset_stretch"], rel=1e-6)
    assert s["peak_stress"] == pytest.approx(GOLD["peak_stress"], rel=1e-6)
    assert s["peak_stretch"] == pytest.approx(GOLD["peak_stretch"], rel=1e-6)
    # physics: in the fast regime the material responds with the hard modulus: damage starts
    # near lambda = 1.3 (paper: ~1.3), the stress peaks at about 1.5 and most of the external
    # power is stored at onset
    assert 1.25 < s["onset_stretch"] < 1.4
    assert s["powers_at_onset"]["P_ela_rel"] > 0.8
    assert s["energy_balance_error"] < 0.01
    prof = results.read_csv(tmp_path / "peak_profiles.csv")
    assert len(prof) > 100
    # ahead of the tip, P_neq carries beta/(1 + beta) of the stress in the hard state:
    # P_neq close to beta P_eq (paper, Fig. 19); checked 2 l_f ahead, within 20 %
    row = min(prof, key=lambda r: abs(r["s"] - 2.0))
    assert row["P_neq"] == pytest.approx(5.0 * row["P_eq"], rel=0.2)


GOLD = {"onset_stretch": 1.3229680868994, "peak_stress": 6.1782105587220,
        "peak_stretch": 1.5114364215922}


def test_the_preset_is_netgens_band_with_the_cutting_runs_solver():
    """The pre-notched runs are measured on netgen's band (validation/prenotched_mesh.csv),
    with the solver of the cutting runs: its tolerance, the local solve and the quadratic
    predictor of d (the same onset and peak to 1e-6 as at a tolerance of 1e-14 without the
    local solve, at 1.0 instead of 1.6 Newton iterations per step)."""
    from ngvpf.params import Solver
    cfg = prenotched(0.1, 100.0)
    assert cfg.geometry.band_mesh == "free" and cfg.geometry.band_h == 0.25
    default = Solver()
    assert cfg.solver.tolerances == default.tolerances and cfg.solver.scheme == default.scheme
    assert cfg.solver.steps.dt_max == 50.0      # the step follows the stretch instead
