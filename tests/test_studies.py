"""The study scripts run end to end in their quick form and write what they promise."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_study(name, out, *extra):
    cmd = [sys.executable, str(ROOT / "studies" / f"{name}.py"), "--quick", "--quiet",
           "--out", str(out), *extra]
    subprocess.run(cmd, check=True, cwd=ROOT, timeout=900)
    return json.loads((out / "summary.json").read_text())


def test_bar_relaxation_quick(tmp_path):
    s = run_study("bar_relaxation", tmp_path)
    assert s["levels"] == [1.5, 2.0, 3.0, 4.0]
    for k in ("stress_at_hold", "apparent_time"):
        assert len(s[k]) == 4
    # the apparent relaxation time falls with the level (Fig. 4), and stays below tau_v
    ta = s["apparent_time"]
    assert all(a > b for a, b in zip(ta, ta[1:])) and ta[0] < 1.0
    # the ramp is fast (1e-3 tau_v): the stress at hold is the instantaneous
    # (1 + beta)(l - l^-2) within 0.2 %
    for lev, p in zip(s["levels"], s["stress_at_hold"]):
        assert p == pytest.approx(2 * (lev - lev ** -2), rel=2e-3)
    assert (tmp_path / "fig4_relaxation.png").stat().st_size > 10_000
    # a second call reuses the finished cases instead of refusing or recomputing
    s2 = run_study("bar_relaxation", tmp_path)
    assert s2["apparent_time"] == s["apparent_time"]


@pytest.mark.slow
def test_bar_rupture_quick(tmp_path):
    s = run_study("bar_rupture", tmp_path)
    assert s["rate_tau_v"] == [0.1, 1.0, 10.0]
    for k in ("onset_stretch", "onset_stress", "peak_stress", "peak_stretch",
              "energy_balance_error"):
        assert len(s[k]) == 3 and all(v is not None for v in s[k])
    # faster loading: damage starts at a lower stretch and a higher stress (Fig. 5b)
    assert s["onset_stretch"][0] > s["onset_stretch"][1] > s["onset_stretch"][2]
    assert s["onset_stress"][0] < s["onset_stress"][1] < s["onset_stress"][2]
    assert max(s["energy_balance_error"]) < 0.01
    assert (tmp_path / "fig5_rupture.png").stat().st_size > 10_000
