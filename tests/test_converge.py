"""``ngvpf converge``: the judgement of a refinement sequence against exact power laws, the
refined configurations, and the command end to end on the reduced specimen."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from ngvpf.converge import (
    ORDER_RANGE,
    SAFETY_FACTOR,
    assess,
    converge,
    members,
    refined,
    value_of,
)
from ngvpf.params import ParameterError
from ngvpf.studies import preset

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("p", [1.0, 2.0, 3.0])
def test_an_exact_power_law_extrapolates_to_its_limit_at_its_order(p):
    """``q = 5 + 0.3 h^p`` at h = 1, 1/2, 1/4 (and 1/8): the limit 5 and the order p; the
    error bar ``Fs |q3 - q2| / (2^p - 1)`` is Fs times the finest member's error, so it
    covers it."""
    for n in (3, 4):
        h = [2.0 ** -k for k in range(n)]
        out = assess(h, [5 + 0.3 * x ** p for x in h])
        assert out["why"] is None
        assert out["limit"] == pytest.approx(5.0, rel=1e-12)
        assert out["order"] == pytest.approx(p, rel=1e-9)
        assert out["orders"] == [pytest.approx(p, rel=1e-9)] * (n - 2)
        err = 0.3 * h[-1] ** p
        assert out["error_bar"] == pytest.approx(SAFETY_FACTOR * err, rel=1e-9)
        assert out["relative_error_bar"] == pytest.approx(SAFETY_FACTOR * err / 5.0, rel=1e-9)


def test_a_sequence_outside_its_asymptotic_range_gets_no_limit():
    h = [1.0, 0.5, 0.25, 0.125]
    cases = {
        # the differences change sign
        "not monotone": [5.0, 5.2, 5.1, 5.15],
        # an order below the range (differences that hardly shrink)
        "outside": [5.0, 5.1, 5.19, 5.27],
        # orders 1 then 2: the last two triples disagree
        "last two triples": [5.3, 5.15, 5.075, 5.075 - 0.075 / 4],
    }
    for word, q in cases.items():
        out = assess(h, q)
        assert out["limit"] is None and out["error_bar"] is None
        assert "asymptotic range" in out["why"] and word in out["why"], out["why"]
    assert ORDER_RANGE[0] > 0.08         # the order the reduced cutting sequence shows
    assert "no value" in assess([1, 0.5, 0.25], [1.0, math.nan, 1.2])["why"]
    assert "three" in assess([1, 0.5], [1.0, 1.1])["why"]


def test_refined_configurations():
    base = preset("cutting")
    g = refined(base, "mesh", 2.0).geometry
    assert (g.band_h, g.band_h_across) == (base.geometry.band_h / 2,
                                           base.geometry.band_h_across / 2)
    st = refined(base, "step", 2.0).solver.steps
    assert st.dd_target == base.solver.steps.dd_target / 2 and st.dd_max == min(1, st.dd_target * 2)
    fixed = preset("cutting", dt=0.04)
    st = refined(fixed, "step", 2.0).solver.steps
    assert st.dt0 == st.dt_max == 0.02
    pre = preset("prenotched_tau01")
    assert refined(pre, "step", 2.0).loading.dlam_max == pre.loading.dlam_max / 2
    # a structured band's cells are whole counts: the mesh sizes are those of its cells
    sizes = [m[3] for m in members(base, ("mesh",), 3, 2.0)]
    assert sizes == [1.0, pytest.approx(0.5), pytest.approx(0.25)]
    names = [m[0] for m in members(base)]
    assert names == ["base", "mesh_1", "mesh_2", "base", "step_1", "step_2"]


def test_converge_refuses_what_it_cannot_do():
    base = preset("cutting", quick=True)
    for kw, word in (({"levels": 2}, "levels"), ({"ratio": 10.0}, "ratio"),
                     ({"sequences": ("time",)}, "sequences")):
        with pytest.raises(ParameterError, match=word):
            members(base, **kw)
    with pytest.raises(ParameterError, match="bar run"):
        members(preset("bar_rupture"))
    with pytest.raises(ParameterError, match="cutting runs"):
        converge(preset("prenotched_tau01", quick=True), "unused", window=(1.0, 2.0))


def test_a_pre_notched_run_is_measured_by_its_peak_once_past_it():
    cfg = preset("prenotched_tau01", quick=True)
    ok = {"status": "ok", "peak_stress": 1.4, "past_peak": True}
    assert value_of(cfg, ok, Path("unused"), None) == 1.4
    assert math.isnan(value_of(cfg, {**ok, "past_peak": False}, Path("unused"), None))
    assert math.isnan(value_of(cfg, {**ok, "status": "failed"}, Path("unused"), None))


def test_converge_command_on_the_reduced_specimen(tmp_path):
    """Three steps of the reduced elastic cutting run, the crack stopped at a = 6 and its
    speed taken over a in [5.5, 6]: the command runs them and judges the sequence.  Such a
    short window is not in its asymptotic range (measured: order 0.08), and the command says
    so instead of extrapolating; the three speeds agree within 0.2 % (measured 0.14 %), the
    step error of a BDF2 step that follows the damage rate."""
    out = tmp_path / "conv"
    cmd = [sys.executable, "-m", "ngvpf.cli", "converge", "cutting", "--quick", "--in", "step",
           "--set", "loading.a_stop=6", "--window", "5.5:6", "--out", str(out), "--quiet"]
    subprocess.run(cmd, check=True, cwd=ROOT, timeout=600)
    s = json.loads((out / "converge.json").read_text())
    assert s["quantity"] == "window_speed" and s["window"] == [5.5, 6.0]
    assert [r["status"] for r in s["runs"]] == ["ok"] * 3
    seq = s["sequences"]["step"]
    assert seq["sizes"] == [1.0, 0.5, 0.25]
    v = seq["values"]
    assert max(v) / min(v) - 1 < 2e-3
    assert seq["limit"] is None and "asymptotic range" in seq["why"]
    assert (out / "converge.csv").stat().st_size > 0
    # a window beyond the stop is refused before any run
    bad = subprocess.run(cmd[:-5] + ["--window", "5:9", "--out", str(tmp_path / "x")],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "a_stop" in bad.stderr
