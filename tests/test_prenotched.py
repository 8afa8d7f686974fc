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
    # gold values of this configuration; 1e-6 relative: round-off only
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


GOLD = {"onset_stretch": 1.3229680868994, "peak_stress": 6.1781999230237,
        "peak_stretch": 1.5114352577134}


def test_the_preset_is_netgens_band_without_the_local_solve():
    """The pre-notched runs are measured on netgen's band (validation/prenotched_mesh.csv),
    with the linear predictor of d and without the local solve."""
    cfg = prenotched(0.1, 100.0)
    assert cfg.geometry.band_mesh == "free" and cfg.geometry.band_h == 0.25
    assert cfg.solver.scheme.local_radius == 0.0 and cfg.solver.scheme.predictor_d_order == 1
    assert cfg.solver.tolerances.newton_tol == 1e-14
