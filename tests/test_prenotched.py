"""Pre-notched stretching (paper Section 5.3): a reduced run with gold values."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))

from ngvpf.params import ParameterError, PrenotchedLoading, PrenotchedRun, Material  # noqa: E402


def test_prenotched_input_checks():
    with pytest.raises(ParameterError,
                       match=r"PrenotchedLoading.lambdadot = -0.01 is out of range"):
        PrenotchedLoading(lambdadot=-0.01)
    with pytest.raises(ParameterError, match=r"PrenotchedLoading.lambdadot = 0.0 is out of range"):
        PrenotchedLoading(lambdadot=0.0)
    with pytest.raises(ParameterError, match=r"needs damage"):
        PrenotchedRun(material=Material(chi=float("inf")))


@pytest.mark.slow
def test_quick_prenotched_regression(tmp_path):
    """tau = 100, beta = 5, chi = 15, lambdadot = 0.1 (the fast, hard regime) on the reduced
    specimen (half width 20, height 30, a0 = 5, band h = 0.25), stopped when the stress has
    fallen to half its peak."""
    from _prenotched import prenotched_config
    from ngvpf import results
    from ngvpf.runner import run
    s = run(prenotched_config(0.1, 100.0, quick=True), tmp_path).summary
    assert s["status"] == "ok" and s["past_peak"]
    # gold values of this configuration (2026-12-14); 1e-6 relative: round-off only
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


def test_summary_names_the_measured_mesh_error():
    """A pre-notched summary carries the measured mesh offsets of its band size: at the
    default band the peak stress is above that of the finest band (it falls with refinement),
    and a band outside the sequence is said to be unmeasured."""
    from _prenotched import prenotched_config
    from ngvpf.problems.membrane import PRENOTCHED_MESH_SEQUENCE, prenotched_numerics
    n = prenotched_numerics(prenotched_config(0.1, 100.0))
    fast = n["mesh_offsets_measured"]["lambdadot=0.1"]
    assert fast["reference_band_h"] == min(PRENOTCHED_MESH_SEQUENCE[0.1])
    assert 0.0 < fast["peak_stress"] < 0.1 and fast["onset_stretch"] > 0.0
    assert "7.2 %" in n["note"]
    assert prenotched_numerics(prenotched_config(0.1, 100.0, band_h=0.2))[
        "mesh_offsets_measured"] is None
    # measured on netgen's bands: a structured band of the same size is not given their offsets
    assert prenotched_config(0.1, 100.0).geometry.band_mesh == "free"
    cfg = prenotched_config(0.1, 100.0)
    s = prenotched_numerics(cfg.replace(geometry=cfg.geometry.replace(band_mesh="structured")))
    assert s["mesh_offsets_measured"] is None and "structured band h 0.25" in s["note"]
    # the sequence is monotone in the peak stress at both rates (what the note relies on)
    for seq in PRENOTCHED_MESH_SEQUENCE.values():
        peaks = [seq[h][1] for h in sorted(seq, reverse=True)]
        assert peaks == sorted(peaks, reverse=True)
