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


def _bench_module(name):
    """The script ``bench/<name>.py`` imported as a module."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(f"bench_{name}", ROOT / "bench" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_bench_cutting_resume_continues_a_shortened_run(tmp_path):
    """``--resume`` takes a run under ``--out`` on from its checkpoint (here one ended at
    ``a_stop = 12``, taken on to 13) instead of starting it over: the steps already made are
    kept as they were, and the report is the whole run's.  A checkpoint of another
    configuration is refused rather than continued."""
    out = tmp_path / "bench"
    cmd = [sys.executable, str(ROOT / "bench" / "cutting.py"), "--quick", "--taus", "0",
           "--configs", "default", "--threads", "1", "--out", str(out)]
    run = lambda *extra: subprocess.run(cmd + list(extra), cwd=ROOT, capture_output=True,
                                        text=True, timeout=900)
    first = run("--a-stop", "12")
    assert first.returncode == 0, first.stderr[-2000:]
    hist = out / "default_tau0" / "history.csv"
    before = hist.read_text().splitlines()
    second = run("--a-stop", "13", "--resume")
    assert second.returncode == 0, second.stderr[-2000:]
    assert "resuming" in second.stdout
    after = hist.read_text().splitlines()
    # the rows carry each step's wall times: a run started over would not repeat them
    assert after[:len(before)] == before and len(after) > len(before)
    row = json.loads((out / "bench_tau0.json").read_text())["runs"][0]
    assert 13.0 <= row["a_final"] < 14.0
    assert row["propagation_steps"] == sum(",propagation," in line for line in after)
    # another configuration (a different chi) in the same directory: refused
    cfg = out / "default_tau0" / "config.json"
    c = json.loads(cfg.read_text())
    c["material"]["chi"] += 1.0
    cfg.write_text(json.dumps(c))
    third = run("--a-stop", "14", "--resume")
    assert third.returncode != 0 and "different run" in third.stdout + third.stderr


def test_bench_cutting_costs_shortened_runs_over_their_advance():
    """A run is costed to a = 90, except where every run stops at the same crack length
    (``--a-stop``) or on the reduced specimen: then over its own advance, so that a run of
    either configuration ended at ``--a-stop`` is not extrapolated beyond it."""
    mod = _bench_module("cutting")
    full = mod.config_for("paper", 0.1, None)
    assert mod.costed_to(full, False, None) == mod.A_RANGE[1] == 90.0
    short = mod.config_for("paper", 0.1, 15.0)
    assert mod.costed_to(short, False, 15.0) == 15.0
    quick = mod.config_for("default", 0.0, None, quick=True)
    assert mod.costed_to(quick, True, None) == quick.loading.a_stop < 90.0


def test_scaling_needs_three_band_sizes():
    """Both modes of ``bench/scaling.py`` fit an exponent only through three or more distinct
    band sizes (the per-iteration mode fitted one through a single point before)."""
    sc = _bench_module("scaling")
    assert sc.band_sizes("0.25,0.177,0.125") == [0.25, 0.177, 0.125]
    for bad in ("0.25", "0.25,0.125", "0.25,0.25,0.125"):
        with pytest.raises(SystemExit, match="three distinct band sizes"):
            sc.band_sizes(bad)
    with pytest.raises(SystemExit, match="three distinct band sizes"):
        sc.main(["--band-h", "0.25"])


def test_scaling_step_figures_and_exponents():
    """The per-step figures take only the propagation steps with the tip in the window, and
    the fitted exponents recover a known power law; too few steps are refused."""
    sc = _bench_module("scaling")
    hist = [{"phase": "insert", "a": 26.0, "t_wall": 99.0, "newton": 9, "t_assembly": 9.0,
             "t_factorisation": 9.0}]
    hist += [{"phase": "propagation", "a": a, "t_wall": 50.0, "newton": 20,
              "t_assembly": 9.0, "t_factorisation": 9.0} for a in (20.0, 24.9, 31.1)]
    inside = [{"phase": "propagation", "a": 25.0 + 0.5 * i, "t_wall": 1.0 + 0.1 * i,
               "newton": 2 + i % 2, "t_assembly": 0.4, "t_factorisation": 0.3 + 0.01 * i}
              for i in range(13)]                              # a = 25 ... 31, both ends in
    for i, r in enumerate(inside):
        r.update({c: 0 for c in sc.WORK_COLUMNS})
        r.update(cuts=int(i == 4), coupled_factorisations=3 + i % 2, coupled_chords=1)
    f = sc.step_figures(hist + inside, (25.0, 31.0))
    assert f["coupled_factorisations_per_step"] == pytest.approx(45 / 13)   # seven 3s, six 4s
    assert f["cuts_per_step"] == pytest.approx(1 / 13) and f["coupled_chords_per_step"] == 1
    assert f["window_steps"] == 13
    assert f["t_step_s"] == pytest.approx(1.6)                 # median of 1.0 ... 2.2
    assert f["t_step_mean_s"] == pytest.approx(f["newton_per_step"] * f["t_per_newton_s"])
    assert f["t_step_assembly_s"] == pytest.approx(0.4)
    assert f["t_step_factorisation_s"] == pytest.approx(0.36)
    assert f["newton_per_step"] == pytest.approx(32 / 13)      # seven 2s and six 3s
    assert f["t_per_newton_s"] == pytest.approx(sum(r["t_wall"] for r in inside) / 32)
    # twelve steps after the first carry the tip from 25 to 31
    assert f["t_per_a_s"] == pytest.approx(sum(r["t_wall"] for r in inside[1:]) / 6.0)
    with pytest.raises(ValueError, match="only 9 propagation steps"):
        sc.step_figures(hist + inside[:9], (25.0, 31.0))
    rows = [{"dofs": n, "t_step_s": 2e-5 * n ** 1.3, "t_step_mean_s": 3e-5 * n ** 1.25,
             "newton_per_step": 0.1 * n ** 0.5,
             "t_per_newton_s": 2e-4 * n ** 0.8, "t_per_a_s": 1e-3 * n ** 1.1}
            for n in (15000, 30000, 60000)]
    p = sc.step_exponents(rows)
    assert p["t_step_s"] == pytest.approx(1.3)
    assert p["t_step_mean_s"] == pytest.approx(1.25)
    assert p["t_per_a_s"] == pytest.approx(1.1)
    assert p["newton_per_step"] == pytest.approx(0.5)
    assert p["t_per_newton_s"] == pytest.approx(0.8)


def test_scaling_structured_bands_keep_the_default_cell_shape():
    """``--band-mesh structured`` refines the default band at its cell shape: at 0.25 it is
    the default band itself (0.154 across, 13 columns), at 0.125 the cells are halved both
    ways; netgen's bands have square (free) cells."""
    sc = _bench_module("scaling")
    assert sc.default_aspect() == pytest.approx(0.154 / 0.25)
    c = sc.step_config(0.25, 0.1, band_mesh="structured")
    assert c.geometry == sc.cutting(tau=0.1).geometry
    assert c.loading.a_stop == sc.STEP_WINDOW[1]
    f = sc.step_config(0.125, 0.1, band_mesh="structured").geometry
    assert (f.band_mesh, f.band_h, f.band_h_across) == ("structured", 0.125,
                                                         pytest.approx(0.077))
    g = sc.step_config(0.125, 0.1).geometry
    assert (g.band_mesh, g.band_h, g.band_h_across) == ("free", 0.125, None)


@pytest.mark.slow
def test_scaling_steps_quick_runs_and_reuses(tmp_path):
    """``bench/scaling.py --steps`` on the reduced specimen: real runs at three band sizes,
    the figures and exponents in the JSON, and a second invocation that reuses the runs and
    reports the same figures; two band sizes are refused (no fitted exponent)."""
    out = tmp_path / "scaling"
    cmd = [sys.executable, str(ROOT / "bench" / "scaling.py"), "--steps", "--quick",
           "--band-h", "0.25,0.2,0.177", "--taus", "0", "--window", "7,10", "--out", str(out)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rep = json.loads((out / "scaling_steps.json").read_text())
    case = rep["cases"]["0"]
    assert rep["window"] == [7.0, 10.0] and rep["quick"] is True
    assert [r["band_h"] for r in case["rows"]] == [0.25, 0.2, 0.177]
    dofs = [r["dofs"] for r in case["rows"]]
    assert dofs == sorted(dofs) and len(set(dofs)) == 3
    for r in case["rows"]:
        assert r["window_steps"] >= 10 and not r["reused"]
        assert r["newton_per_step"] >= 1.0
        assert 0 < r["t_step_assembly_s"] + r["t_step_factorisation_s"] <= 1.5 * r["t_step_s"]
    # a step costs newton_per_step iterations: the mean step's exponent is exactly the sum
    # of theirs (mean = newton/step * time/iteration, and the log-log fit is linear).  The
    # median step's exponent is not checked against them: on these close band sizes (dofs
    # within a factor 2) the noise of a shared machine moves it by 0.3 or more (seen in CI)
    p = case["exponents"]
    assert p["t_step_mean_s"] == pytest.approx(p["newton_per_step"] + p["t_per_newton_s"],
                                               abs=1e-9)
    for r in case["rows"]:
        assert r["t_step_mean_s"] == pytest.approx(r["newton_per_step"] * r["t_per_newton_s"],
                                                   rel=1e-12)
    assert (out / "scaling_steps.png").stat().st_size > 0
    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and again.stdout.count("(reused)") == 3
    rep2 = json.loads((out / "scaling_steps.json").read_text())
    assert [r["t_step_s"] for r in rep2["cases"]["0"]["rows"]] == [
        r["t_step_s"] for r in case["rows"]]
    two = subprocess.run(cmd[:5] + ["0.25,0.2"] + cmd[6:], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert two.returncode != 0 and "at least three distinct band sizes" in two.stderr


def test_bench_threads_times_both_thread_counts():
    """``bench/threads.py`` (a smoke run: no busy cores, one repetition) times the
    factorisation of both matrices with NGSolve's default thread count and with one; a bad
    option is refused by name."""
    cmd = [sys.executable, str(ROOT / "bench" / "threads.py"), "--busy", "0", "--repeat", "1"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = [s for s in proc.stdout.splitlines() if s.startswith("factorisation")]
    assert len(lines) == 2
    assert "1d P1, 501 dofs" in lines[0] and "2d P1" in lines[1]
    assert all(" ms with 1 (x" in s for s in lines)
    bad = subprocess.run(cmd[:2] + ["--repeat", "0"], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode != 0 and "--repeat" in bad.stderr


@pytest.mark.slow
def test_bench_sweep_times_a_study_parallel_and_serial(tmp_path):
    """``bench/sweep.py`` runs a study's cases with ``--jobs 2`` and one after another, and
    reports both wall times and that the measured values agree (the same runs on other
    thread counts)."""
    out = tmp_path / "bench"
    cmd = [sys.executable, str(ROOT / "bench" / "sweep.py"), "--quick", "--out", str(out),
           "--betas", "5", "--taus", "0.3", "--set", "loading.a_stop=6",
           "--set", "loading.t_max=4"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rep = json.loads((out / "bench_sweep.json").read_text())
    assert set(rep["wall_s"]) == {"parallel", "serial"} and rep["speedup"] > 0
    for which in ("parallel", "serial"):
        cases = rep["cases"][which]
        assert len(cases) == 2 and all(c["status"] == "ok" for c in cases.values())
    assert all(v < 1e-6 for v in rep["largest_relative_difference"].values())
    assert "speed-up of --jobs 2" in proc.stdout


@pytest.mark.slow
def test_bench_paper_times_studies_in_each_variant(tmp_path):
    """``bench/paper.py`` runs each study in each variant with its own case store and reports
    runs, steps, wall time and peak memory per study, the whole-paper total per variant and
    how far the measured values moved from the first variant; a change applies only to the
    studies its pattern matches."""
    out = tmp_path / "bench"
    cmd = [sys.executable, str(ROOT / "bench" / "paper.py"), "--quick", "--jobs", "1",
           "--studies", "bar_relaxation", "--out", str(out), "--levels", "2",
           "--variant", "default",
           "--variant", "fine", "bar*:solver.steps.dt0=0.001", "bar*:solver.steps.dt_max=0.002",
           "cutting*:solver.steps.dt_max=0.1", "env:NGVPF_COMPILE_CACHE=0"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rep = json.loads((out / "bench_paper.json").read_text())
    rows = rep["studies"]["bar_relaxation"]
    assert list(rows) == ["default", "fine"]
    assert rows["fine"]["sets"] == ["solver.steps.dt0=0.001", "solver.steps.dt_max=0.002"]
    assert rows["fine"]["env"] == {"NGVPF_COMPILE_CACHE": "0"} and rows["default"]["env"] == {}
    for r in rows.values():
        assert r["exit_code"] == 0 and r["failed"] == []
        assert r["runs"] == r["runs_computed"] == 1 and r["runs_reused"] == 0
        assert r["steps"] > 10 and r["wall_s"] >= r["runs_wall_s"] > 0
        assert r["process_peak_mb"] > 50 and r["run_peak_mb"] > 50
    # the bound on the step took effect: more steps, a measured value that moved a little
    assert rows["fine"]["steps"] > rows["default"]["steps"]
    moved = rep["moved"]["bar_relaxation"]["fine"]
    assert moved and all(0.0 <= x < 0.05 for x in moved.values())
    assert rep["total_wall_s"]["default"] == pytest.approx(rows["default"]["wall_s"])
    assert "whole paper" in proc.stdout


def test_bench_cutting_configurations_build_with_their_lips():
    """Every configuration of ``bench/cutting.py`` builds; the P2 ones say which lips they
    have (netgen's band: bonded, as measured in docs/numerics.md; the default band: open);
    ``whole_hessian`` is the default with the Hessian assembled whole, nothing else changed."""
    bench = _bench_module("cutting")
    cfgs = {name: bench.config_for(name, 0.0, None, quick=True) for name in bench.CONFIGS}
    assert cfgs["default"].solver.scheme.hessian_radius > 0
    whole = cfgs["whole_hessian"]
    assert whole.solver.scheme.hessian_radius == 0
    assert whole.replace(solver=cfgs["default"].solver) == cfgs["default"]
    assert cfgs["default"].discretisation.lips == "bonded"
    assert cfgs["open"].discretisation.lips == "open"
    assert (cfgs["p2"].discretisation.order_u, cfgs["p2"].discretisation.lips) == (2, "bonded")
    assert (cfgs["p2_default"].discretisation.order_u,
            cfgs["p2_default"].discretisation.lips) == (2, "open")
    assert cfgs["p2_default"].geometry == cfgs["default"].geometry
