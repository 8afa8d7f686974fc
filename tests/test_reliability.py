"""Failures, checkpoints, resume and reproducibility of runs."""
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ngvpf import results
from ngvpf.params import BarGeometry, BarLoading, BarRun, Material, staggered_solver
from ngvpf.runner import MACHINE_KEYS, OutputDirError, run
from ngvpf.stepper import StepFailure
from ngvpf.studies import cutting

ROOT = Path(__file__).resolve().parents[1]
SMALL_BAR = BarGeometry(length=10.0, h_fine=0.1, fine_half_width=2.0, h_coarse=1.0)


def relax_cfg(**steps):
    return BarRun(material=Material(beta=1.0, chi=math.inf, tau=1.0), geometry=SMALL_BAR,
                  loading=BarLoading(kind="relaxation", stretch=2.0, ramp_time=1e-2,
                                     hold_time=0.3, hold_dt=0.01, dlog_max=0.02),
                  solver=staggered_solver(steps=steps))


def numeric_columns(rows):
    """The physical columns: timings vary, and the solver residuals (Newton decrement, last
    d change of the alternation, KKT residual) sit at round-off level (1e-30 for the squared
    decrement), where a fresh factorisation after a resume and the pattern-reusing update of
    an uninterrupted run legitimately differ."""
    skip = ("t_wall", "t_assembly", "t_factorisation", "t_cv_update", "t_damage",
            "newton_decrement", "stagger_dd", "kkt")
    return [{k: v for k, v in r.items() if k not in skip and isinstance(v, float)} for r in rows]


def assert_rows_close(a, b, rel=1e-10):
    """Every physical column to ``rel`` relative, except the balance residual
    W_ext - E_stored - D: it is a difference of terms that each match to ``rel`` and sits
    4-6 decades below them, so its own relative round-off is amplified by that cancellation
    (a resumed cutting run differed by 1e-9 relative, 2e-13 absolute, on a W_ext of 30).
    It is compared to ``rel`` times the run's largest external work instead, which is the
    accuracy its terms carry."""
    assert len(a) == len(b)
    w_scale = max(abs(float(r.get("W_ext", 0.0))) for r in b) or 1.0
    for ra, rb in zip(numeric_columns(a), numeric_columns(b)):
        for k in ra:
            tol = rel * w_scale if k == "balance" else 1e-300
            assert ra[k] == pytest.approx(rb[k], rel=rel, abs=tol), k


def test_solver_failure_ends_with_failed_summary_and_checkpoint(tmp_path):
    """Large ramp steps on a bar with a strong weak spot (the homogeneous predictor is far off)
    and a one-iteration Newton with one allowed cut: the run stops with status failed and the
    reason, a readable checkpoint at the last good step, the history up to that step."""
    geom = SMALL_BAR.replace(weak_factor=0.5)
    cfg = BarRun(material=Material(beta=1.0, chi=math.inf, tau=1.0), geometry=geom,
                 loading=BarLoading(kind="relaxation", stretch=30.0, ramp_time=1e-3,
                                    hold_time=1.0, dlog_max=0.1),
                 solver=staggered_solver(tolerances={"newton_maxit": 2},
                                         steps={"max_cuts": 1, "dt0": 1e-7, "dt_min": 1e-12,
                                                "dt_grow": 4.0}))
    with pytest.raises(StepFailure, match="failed after 1 cut"):
        run(cfg, tmp_path)
    s = results.read_json(tmp_path / "summary.json")
    assert s["status"] == "failed" and "Newton did not converge" in s["reason"]
    ck = results.load_pickle(tmp_path / "checkpoint.pkl")
    h = results.read_csv(tmp_path / "history.csv")
    assert ck["stepper"]["step"] == len(h) == s["steps"] > 3
    assert ck["stepper"]["t"] == pytest.approx(h[-1]["t"], rel=1e-15)


def test_two_identical_runs_give_identical_summaries(tmp_path):
    """Two identical runs agree to round-off.  With NGSolve's task manager the parallel
    assembly sums in a varying order (a CI run measured a relative difference of 6e-15 in the
    final stress of two-thread runs).  Single-threaded runs were taken to agree bit for bit, but
    in one process they do not always: in about one test in three here two one-thread runs
    differed by 6e-15 in the final stress, and by 8e-15 in the ledger's energies already at
    the first step, before any solver decision (cause not found: a reduction that is not
    bit-reproducible).  1e-10 bounds both with room for growth over the run's steps, and
    still fails on any real difference; counts and strings must be equal."""
    a = run(relax_cfg(), tmp_path / "a", threads=1).summary
    b = run(relax_cfg(), tmp_path / "b", threads=1).summary
    c = run(relax_cfg(), tmp_path / "c", threads=2).summary
    for k in a:
        if k in MACHINE_KEYS:
            continue
        for other in (b, c):
            if isinstance(a[k], float):
                assert other[k] == pytest.approx(a[k], rel=1e-10, abs=1e-300), k
            else:
                assert other[k] == a[k], k


def test_output_directory_guards(tmp_path):
    run(relax_cfg(), tmp_path)
    with pytest.raises(OutputDirError, match="already holds the same run"):
        run(relax_cfg(), tmp_path)
    with pytest.raises(OutputDirError, match="already holds a different run"):
        run(relax_cfg(dt_grow=1.1), tmp_path)
    run(relax_cfg(dt_grow=1.1), tmp_path, overwrite=True)
    # a path below a regular file can never be created (permissions would not bind for root)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(OutputDirError, match="is not writable"):
        run(relax_cfg(), tmp_path / "afile" / "out")


def test_resume_in_process_matches_uninterrupted(tmp_path):
    """Stop a run after a checkpoint (by a failing hook), resume it: same history."""
    ref = run(relax_cfg(), tmp_path / "ref")
    from ngvpf.runner import Run, _prepare_dir
    cfg = relax_cfg()
    out = tmp_path / "cut"
    _prepare_dir(out, cfg, False, False)
    r = Run(cfg, out, checkpoint_every=7)
    r.start(False)

    class Stop(Exception):
        pass

    orig = r._on_step

    def hook(row):
        orig(row)
        if row["step"] == 17:
            raise Stop()
    r.stepper.on_step = hook
    with pytest.raises(Stop):
        r.execute()
    res = run(cfg, out, resume=True)
    h = results.read_csv(out / "history.csv")
    assert_rows_close(h, results.read_csv(tmp_path / "ref" / "history.csv"))
    assert res.summary["apparent_time"] == pytest.approx(ref.summary["apparent_time"], rel=1e-10)


@pytest.mark.slow
def test_sigkill_during_propagation_then_resume(tmp_path):
    """A reduced cutting run killed with SIGKILL during crack propagation, then resumed with
    --resume: its history and summary match an uninterrupted run to 1e-10 relative."""
    script = ROOT / "studies" / "cutting.py"
    common = [sys.executable, str(script), "--quick", "--a-stop", "8", "--quiet",
              "--checkpoint-every", "10"]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "NGVPF_THREADS": "1"}
    subprocess.run(common + ["--out", str(tmp_path / "ref")], check=True, env=env, timeout=900)
    out = tmp_path / "killed"
    proc = subprocess.Popen(common + ["--out", str(out)], env=env)
    hist = out / "history.csv"
    deadline = time.time() + 600
    try:
        while time.time() < deadline:
            time.sleep(0.5)
            if hist.exists():
                rows = hist.read_text().splitlines()
                prop = [r for r in rows if ",propagation," in r]
                if len(prop) >= 25:
                    break
        else:
            pytest.fail("the run did not reach the propagation phase in time")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not (out / "summary.json").exists()
    subprocess.run(common + ["--out", str(out), "--resume"], check=True, env=env, timeout=900)
    assert_rows_close(results.read_csv(hist), results.read_csv(tmp_path / "ref" / "history.csv"))
    a = results.read_json(out / "summary.json")
    b = results.read_json(tmp_path / "ref" / "summary.json")
    ref_rows = results.read_csv(tmp_path / "ref" / "history.csv")
    w_scale = max(abs(r["W_ext"]) for r in ref_rows)
    for k, v in b.items():
        if k in MACHINE_KEYS or not isinstance(v, float):
            continue
        if k == "energy_balance_residual":       # cancellation: see assert_rows_close
            assert a[k] == pytest.approx(v, abs=1e-10 * w_scale), k
        elif k == "energy_balance_error":        # the residual over the released energy
            released = abs(b["energy_balance_residual"]) / v if v else math.inf
            assert a[k] == pytest.approx(v, abs=1e-10 * w_scale / released), k
        else:
            assert a[k] == pytest.approx(v, rel=1e-10), k


@pytest.mark.slow
def test_a_run_ended_by_t_max_resumes_with_a_later_one(tmp_path):
    """A cutting run that ended at its time limit, resumed with a later ``t_max``, continues
    from its last step (same history up to there, then further in time); a resume that changes
    anything else is refused and leaves ``config.json`` as it was."""
    cfg = cutting(tau=0.0, quick=True)
    short = cfg.replace(loading=cfg.loading.replace(t_max=0.3))
    out = tmp_path / "run"
    first = run(short, out, threads=1).summary
    assert first["status"] == "ok" and not first["reached_a_stop"]
    assert first["t_end"] == pytest.approx(0.3)
    h1 = results.read_csv(out / "history.csv")
    other = short.replace(solver=short.solver.changed(steps={"dd_target": 0.05}))
    with pytest.raises(OutputDirError, match="different"):
        run(other, out, resume=True, threads=1)
    assert results.read_json(out / "config.json")["loading"]["t_max"] == 0.3
    longer = cfg.replace(loading=cfg.loading.replace(t_max=0.6))
    second = run(longer, out, resume=True, threads=1).summary
    assert second["t_end"] == pytest.approx(0.6) and second["steps"] > first["steps"]
    assert second["a_final"] > first["a_final"]
    h2 = results.read_csv(out / "history.csv")
    assert_rows_close(h2[:len(h1)], h1)
    assert results.read_json(out / "config.json")["loading"]["t_max"] == 0.6


@pytest.mark.slow
def test_a_run_that_reached_a_stop_resumes_with_a_later_one(tmp_path):
    """A cutting run that ended with the tip at ``a_stop``, resumed with a later ``a_stop``,
    goes on from its last step to the new one (same history up to there), and its summary and
    config describe the longer run."""
    cfg = cutting(tau=0.0, quick=True)
    out = tmp_path / "run"
    first = run(cfg.replace(loading=cfg.loading.replace(a_stop=11.5)), out, threads=1).summary
    assert first["status"] == "ok" and first["reached_a_stop"]
    assert 11.5 <= first["a_final"] < 13.0     # the quick case's tip moves < 1 per step here
    h1 = results.read_csv(out / "history.csv")
    second = run(cfg.replace(loading=cfg.loading.replace(a_stop=13.0)), out, resume=True,
                 threads=1).summary
    assert second["status"] == "ok" and second["reached_a_stop"]
    assert second["a_final"] >= 13.0 and second["steps"] > first["steps"]
    h2 = results.read_csv(out / "history.csv")
    assert len(h2) == second["steps"] > len(h1)
    assert_rows_close(h2[:len(h1)], h1)
    assert results.read_json(out / "config.json")["loading"]["a_stop"] == 13.0


def test_a_resumed_history_gains_the_columns_its_header_lacks(tmp_path):
    """A history written by an older version is continued by a newer one whose rows carry a
    column more (a resume across versions): the header gains the column, the earlier rows get
    an empty field there and the new rows keep their value (before, the value was dropped)."""
    path = tmp_path / "history.csv"
    old = results.HistoryWriter(path)
    old.append({"step": 1, "t": 0.5})
    old.append({"step": 2, "t": 1.0})
    old.close()
    new = results.HistoryWriter(path)
    new.append({"step": 3, "t": 1.5, "newton": 4})
    new.append({"step": 4, "t": 2.0, "newton": 3})
    new.close()
    lines = path.read_text().splitlines()
    assert lines[0] == "step,t,newton"
    assert lines[1] == "1,0.5,"
    rows = results.read_csv(path)
    assert [r["step"] for r in rows] == [1, 2, 3, 4]
    assert [r["newton"] for r in rows] == ["", "", 4.0, 3.0]
    # a row with the same columns as the header rewrites nothing
    before = path.read_text()
    again = results.HistoryWriter(path)
    again.append({"step": 5, "t": 2.5, "newton": 2})
    again.close()
    assert path.read_text() == before + "5,2.5,2\n"


def test_task_manager_sets_ngsolves_thread_count_and_restores_it():
    """``run(threads=1)`` runs without a task manager, and NGSolve's sparse Cholesky then starts
    one of its own with NGSolve's thread count: that count must be 1 for the run (beside busy
    cores a factorisation with more threads waited for them: 28 ms against 0.44 ms for 500
    dofs, ``bench/threads.py``), the requested count with threads, and what it was after."""
    import ngsolve as ngs

    from ngvpf.runner import ngsolve_threads, task_manager

    before = ngsolve_threads()
    try:
        ngs.SetNumThreads(3)
        assert ngsolve_threads() == 3
        with task_manager(1):
            assert ngs.GetNumThreads() == 1         # no task manager active
            assert ngsolve_threads() == 1           # what a factorisation's own one starts
        assert ngsolve_threads() == 3
        with task_manager(2):
            assert ngs.GetNumThreads() == 2         # active, with the count asked for
        assert ngsolve_threads() == 3
    finally:
        ngs.SetNumThreads(before)
