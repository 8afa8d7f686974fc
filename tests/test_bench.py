"""The cutting benchmark, in its shortened form (``--quick``: the reduced specimen)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_bench_cutting_quick_reports_every_figure(tmp_path):
    """``bench/cutting.py`` runs each configuration in its own process and reports, per run,
    dofs, steps, iterations, the time per step split by stage, the peak memory and the speed,
    and every run's cost relative to the first; the reduced specimen has no reference speed
    (the references are the paper's specimen's), so no error is claimed against one."""
    out = tmp_path / "bench"
    cmd = [sys.executable, str(ROOT / "bench" / "cutting.py"), "--quick", "--taus", "0",
           "--configs", "default,structured", "--threads", "1", "--out", str(out)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "not measured for the reduced specimen" in proc.stdout
    rep = json.loads((out / "bench_tau0.json").read_text())
    assert rep["reference_speed"] is None
    rows = {r["config"]: r for r in rep["runs"]}
    assert list(rows) == ["default", "structured"]
    for r in rows.values():
        assert r["dofs_u"] == 2 * r["dofs_d"] > 0 and r["propagation_steps"] > 10
        assert r["newton_per_step"] >= 1.0 and r["peak_memory_mb"] > 50
        parts = sum(r[f"{k}_per_step_ms"] for k in
                    ("t_assembly", "t_factorisation", "t_cv_update", "t_damage"))
        assert 0 < parts <= r["t_wall_per_step_ms"]
        assert r["steady_speed"] is None or r["steady_speed"] > 0
        assert r["speed_error_vs_reference"] is None and r["extrapolated"] is None
        # the quick crack stops at a = 20 of the full a = 90: not costed as a full run
        assert r["a_final"] >= 20.0
    assert rows["default"]["cost_ratio_to_first"] == 1.0
    assert rows["structured"]["cost_ratio_to_first"] == pytest.approx(
        rows["structured"]["propagation_cost_s"] / rows["default"]["propagation_cost_s"])
    assert rows["structured"]["dofs_u"] != rows["default"]["dofs_u"]    # another mesh
