"""Failures, checkpoints, resume and reproducibility of runs."""
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from ngvpf import checkpoint, results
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
    ck, _ = checkpoint.load(tmp_path / "checkpoint.npz")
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


@pytest.mark.slow
def test_a_quick_cutting_run_is_deterministic_on_one_thread(tmp_path):
    """The quick viscous cutting run (beta 5, tau 0.1, a = 5 -> 8, 2-D, coupled Newton with its
    local solves and the damage predictor) twice on one thread: the same history and the same
    summary numbers (see :func:`assert_same_summary` for the 1e-10 bound)."""
    cfg = cutting(tau=0.1, quick=True)
    cfg = cfg.replace(loading=cfg.loading.replace(a_stop=8.0))
    a = run(cfg, tmp_path / "a", threads=1)
    b = run(cfg, tmp_path / "b", threads=1)
    assert a.summary["status"] == b.summary["status"] == "ok"
    assert a.summary["a_final"] >= 8.0
    assert_rows_close(b.history, a.history)
    assert_same_summary(b.summary, a.summary, a.history)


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


def open_lips_cfg():
    """The reduced cutting run with open lips to a = 8."""
    cfg = cutting(tau=0.0, quick=True, crack_lips="open")
    return cfg.replace(loading=cfg.loading.replace(a_stop=8.0))


def near_field_cfg():
    """The reduced viscous cutting run to a = 8 with the near-field Hessian refreshed at most
    every 50 solves: a checkpoint falls between two refreshes."""
    cfg = cutting(tau=0.1, quick=True)
    scheme = cfg.solver.scheme.replace(hessian_refresh=50)
    return cfg.replace(solver=cfg.solver.replace(scheme=scheme),
                       loading=cfg.loading.replace(a_stop=8.0))


@pytest.mark.parametrize("make, every, stop", [(relax_cfg, 7, 17), (open_lips_cfg, 40, 45),
                                               (near_field_cfg, 60, 65)],
                         ids=["bar", "cutting_open_lips", "cutting_near_field"])
def test_resume_in_process_matches_uninterrupted(tmp_path, make, every, stop):
    """Stop a run after a checkpoint (by a failing hook), resume it: same history.  With open
    lips the open set is part of the checkpoint: the lips opened before it stay open, and the
    first step after it books no release of its own.  With the near-field Hessian the frozen
    far field is: the solves after the resume are those the run would have made (without it
    they would refresh at once and differ at the Newton tolerance)."""
    ref = run(make(), tmp_path / "ref", threads=1)
    from ngvpf.runner import Run, _prepare_dir
    cfg = make()
    out = tmp_path / "cut"
    _prepare_dir(out, cfg, False, False)
    r = Run(cfg, out, checkpoint_every=every)
    r.start(False)

    class Stop(Exception):
        pass

    orig = r._on_step

    def hook(row):
        orig(row)
        if row["step"] == stop:
            raise Stop()
    r.stepper.on_step = hook
    with pytest.raises(Stop):
        r.execute()
    res = run(cfg, out, resume=True, threads=1)
    h = results.read_csv(out / "history.csv")
    assert_rows_close(h, results.read_csv(tmp_path / "ref" / "history.csv"))
    for key in ("apparent_time", "lips_energy"):
        if key in ref.summary:
            assert res.summary[key] == pytest.approx(ref.summary[key], rel=1e-10)


def _stopped_relaxation(tmp_path, step=12):
    """The relaxation run uninterrupted in ``tmp_path/ref``, and ended by ``out/STOP`` after
    ``step`` in ``tmp_path/stopped`` (returned)."""
    from ngvpf.runner import STOP_FILE, Interrupted
    run(relax_cfg(), tmp_path / "ref")
    out = tmp_path / "stopped"

    def log(row):
        if row["step"] == step:
            (out / STOP_FILE).touch()
    with pytest.raises(Interrupted, match="appeared"):
        run(relax_cfg(), out, log=log)
    return out


def test_a_stop_file_ends_a_run_and_a_resume_continues_it(tmp_path):
    """``out/STOP`` ends the run after its step with an ``interrupted`` summary and a
    checkpoint; the resume removes the file (else it would stop again at once) and gives the
    history of the uninterrupted run."""
    from ngvpf.runner import STOP_FILE
    out = _stopped_relaxation(tmp_path)
    s = results.read_json(out / "summary.json")
    assert s["status"] == "interrupted" and s["steps"] == 12
    assert checkpoint.load(out / "checkpoint.npz")[0]["stepper"]["step"] == 12
    res = run(relax_cfg(), out, resume=True)
    assert not (out / STOP_FILE).exists()
    assert res.summary["status"] == "ok"
    assert_rows_close(results.read_csv(out / "history.csv"),
                      results.read_csv(tmp_path / "ref" / "history.csv"))


def assert_same_summary(a, b, rows):
    """The summaries of an interrupted-and-resumed run and of an uninterrupted one: every
    number to 1e-10 relative (the balance residual to 1e-10 of the external work, see
    :func:`assert_rows_close`), everything else equal, the machine's figures aside."""
    w_scale = max(abs(r["W_ext"]) for r in rows)
    for k, v in b.items():
        if k in MACHINE_KEYS:
            continue
        if not isinstance(v, float):
            assert a[k] == v, k
        elif k == "energy_balance_residual":
            assert a[k] == pytest.approx(v, abs=1e-10 * w_scale), k
        elif k == "energy_balance_error":        # the residual over the released energy
            released = abs(b["energy_balance_residual"]) / v if v else math.inf
            assert a[k] == pytest.approx(v, abs=1e-10 * w_scale / released), k
        else:
            assert a[k] == pytest.approx(v, rel=1e-10), k


#: the quick viscous cutting run of the kill tests (beta 5, tau 0.1, a = 5 -> 8)
QUICK_VISCOUS = ["--quick", "--tau", "0.1", "--a-stop", "8", "--quiet"]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "NGVPF_THREADS": "1"}


def _start(cmd, out, rows_before, sig):
    """Start ``cmd`` and send ``sig`` once ``out/history.csv`` has ``rows_before`` rows."""
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    hist = out / "history.csv"
    deadline = time.time() + 600
    try:
        while time.time() < deadline:
            time.sleep(0.1)
            if hist.exists() and len(hist.read_text().splitlines()) - 1 >= rows_before:
                break
            if proc.poll() is not None:
                pytest.fail(f"the run ended before it was signalled: {proc.stderr.read()}")
        else:
            pytest.fail("the run did not get far enough in time")
    finally:
        proc.send_signal(sig)
    out_, err = proc.communicate(timeout=600)
    return proc.returncode, err


@pytest.mark.slow
def test_sigkill_at_any_moment_then_resume(tmp_path):
    """The quick viscous cutting run killed with SIGKILL at several moments, one before its
    first checkpoint and two after a few checkpoints (every 20 steps here), then started again
    with --resume: each finishes with the summary and history of an uninterrupted run.  The
    one killed before a checkpoint starts over and says so."""
    script = [sys.executable, str(ROOT / "studies" / "cutting.py"), *QUICK_VISCOUS,
              "--checkpoint-every", "20"]
    ref = tmp_path / "ref"
    subprocess.run(script + ["--out", str(ref)], check=True, env=ENV, timeout=900)
    ref_rows = results.read_csv(ref / "history.csv")
    ref_sum = results.read_json(ref / "summary.json")
    for rows_before in (3, 47, 95):         # 3: within the pre-stretch, before a checkpoint
        out = tmp_path / f"killed_{rows_before}"
        code, _ = _start(script + ["--out", str(out)], out, rows_before, signal.SIGKILL)
        assert code == -signal.SIGKILL
        assert not (out / "summary.json").exists()
        assert (out / "checkpoint.npz").exists() == (rows_before >= 20)
        p = subprocess.run(script + ["--out", str(out), "--resume"], env=ENV, timeout=900,
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr[-2000:]
        if rows_before < 20:
            assert "starting it over" in p.stderr or "starting the run over" in p.stderr
        assert_rows_close(results.read_csv(out / "history.csv"), ref_rows)
        assert_same_summary(results.read_json(out / "summary.json"), ref_sum, ref_rows)


@pytest.mark.slow
def test_sigterm_ends_a_run_cleanly_and_it_resumes(tmp_path):
    """SIGTERM during propagation: the run ends after its step with a checkpoint, a summary
    with status "interrupted" and the reason, and the exit status 3; ``ngvpf resume`` takes it
    to the summary of an uninterrupted run."""
    cmd = [sys.executable, "-m", "ngvpf.cli", "run", "cutting", "--quick", "--set",
           "material.tau=0.1", "--set", "loading.a_stop=8", "--quiet"]
    ref = tmp_path / "ref"
    subprocess.run(cmd + ["--out", str(ref)], check=True, env=ENV, timeout=900)
    out = tmp_path / "run"
    code, err = _start(cmd + ["--out", str(out)], out, 40, signal.SIGTERM)
    assert code == 3, err[-2000:]
    s = results.read_json(out / "summary.json")
    assert s["status"] == "interrupted" and s["reason"] == "SIGTERM received"
    ck, _ = checkpoint.load(out / "checkpoint.npz")
    assert ck["stepper"]["step"] == s["steps"] == len(results.read_csv(out / "history.csv"))
    p = subprocess.run([sys.executable, "-m", "ngvpf.cli", "resume", str(out), "--quiet"],
                       env=ENV, timeout=900, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    ref_rows = results.read_csv(ref / "history.csv")
    assert_rows_close(results.read_csv(out / "history.csv"), ref_rows)
    assert_same_summary(results.read_json(out / "summary.json"),
                        results.read_json(ref / "summary.json"), ref_rows)


def test_a_second_signal_stops_the_process_at_once():
    """The first SIGINT only asks the run to end after its step; the second kills the process
    (default action: no summary, the last checkpoint stays).  In a child process, with the
    handler of :func:`ngvpf.runner.stop_on_signals` on a stand-in run; the signals are sent
    one after the other with the handler run in between (two signals sent back to back reach
    Python's handler as one)."""
    child = textwrap.dedent("""
        import os, signal, sys, time, types
        from ngvpf.runner import stop_on_signals
        r = types.SimpleNamespace(stop_reason=None)
        with stop_on_signals(r):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.1)
            print(r.stop_reason, flush=True)
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)
        print("survived", flush=True)
    """)
    p = subprocess.run([sys.executable, "-c", child], env=ENV, capture_output=True, text=True,
                       timeout=120)
    assert p.stdout.splitlines() == ["SIGINT received"], p.stderr[-2000:]
    assert p.returncode == -signal.SIGINT


@pytest.mark.slow
def test_a_sweep_passes_a_signal_on_to_its_runs(tmp_path):
    """SIGTERM to a sweep on Dask ends its runs after their current step (checkpoint,
    "interrupted" summaries) and starts no further one; the sweep exits with 3, and started
    again it resumes them to the end."""
    from ngvpf.cli import main
    toml = tmp_path / "relax.toml"
    assert main(["preset", "bar_relaxation", "--quick", "--set", "loading.hold_time=3",
                 "-o", str(toml)]) == 0
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "ngvpf.cli", "sweep", str(toml), "--grid",
           "loading.stretch=1.5,2,3", "--jobs", "2", "--out", str(out)]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.time() + 600
    while time.time() < deadline:
        time.sleep(0.2)
        started = [d for d in out.glob("*/history.csv")
                   if len(d.read_text().splitlines()) > 30]
        if len(started) >= 2:
            break
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 3, err[-3000:]
    rows = {r["run"]: r for r in results.read_csv(out / "sweep.csv")}
    assert sum(r["status"] == "interrupted" for r in rows.values()) >= 2
    for d in out.iterdir():
        if (d / "summary.json").exists():
            s = results.read_json(d / "summary.json")
            assert s["status"] in ("interrupted", "ok")
            if s["status"] == "interrupted":
                assert (d / "checkpoint.npz").exists()
    p = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    rows = results.read_csv(out / "sweep.csv")
    assert len(rows) == 3 and all(r["status"] == "ok" for r in rows)


def _short_run(tmp_path):
    cfg = relax_cfg()
    out = tmp_path / "run"
    run(cfg, out, threads=1)
    return cfg, out


def test_a_checkpoint_is_data_and_refused_when_changed_or_foreign(tmp_path):
    """A checkpoint loads without executing anything (no pickle in the package), and is
    refused, with a message that says why, when it is not one, when its content was changed,
    or when another ngvpf or NGSolve version wrote it; another configuration is refused with
    the keys that differ."""
    import io
    import json

    import numpy as np
    assert not any("import pickle" in f.read_text() for f in (ROOT / "ngvpf").rglob("*.py"))
    cfg, out = _short_run(tmp_path)
    f = out / "checkpoint.npz"
    state, mesh = checkpoint.load(f)
    assert state["stepper"]["step"] == len(results.read_csv(out / "history.csv"))
    assert mesh.ne > 0
    with np.load(f, allow_pickle=False) as z:
        files = {k: z[k] for k in z.files}

    def write(path, files):
        buf = io.BytesIO()
        np.savez_compressed(buf, **files)
        path.write_bytes(buf.getvalue())

    # an array changed: the digest does not match
    bad = dict(files)
    key = next(k for k in files if k.startswith("a.fields.u"))
    bad[key] = files[key] + 1e-3
    write(tmp_path / "changed.npz", bad)
    with pytest.raises(checkpoint.CheckpointError, match="does not match its SHA-256"):
        checkpoint.load(tmp_path / "changed.npz")
    # another version, with a digest that matches: refused by version
    meta = json.loads(bytes(files["__meta__"]).decode())
    for field, value in (("ngvpf", "0.0.1"), ("ngsolve", "6.2.2301"), ("format", 0)):
        other = dict(files)
        m = {**meta, field: value}
        other["__meta__"] = np.frombuffer(json.dumps(m).encode(), dtype=np.uint8)
        arrays = {k: v for k, v in other.items() if k not in ("__meta__", "__sha256__")}
        other["__sha256__"] = np.array(checkpoint._digest(bytes(other["__meta__"]), arrays))
        write(tmp_path / "other.npz", other)
        with pytest.raises(checkpoint.CheckpointError,
                           match=rf"written by {field} {value!r}, this is {field}"):
            checkpoint.load(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(checkpoint.CheckpointError, match="not a readable ngvpf checkpoint"):
        checkpoint.load(tmp_path / "junk.npz")
    # another configuration: refused, naming the keys
    with pytest.raises(OutputDirError, match=r"solver.steps.dt_grow: 1.25 -> 1.1"):
        run(relax_cfg(dt_grow=1.1), out, resume=True)
    # a changed checkpoint in place: the resume is refused, not continued
    write(f, bad)
    with pytest.raises(OutputDirError, match="SHA-256"):
        run(cfg, out, resume=True)


def test_a_non_finite_value_is_a_failed_step_never_a_row(tmp_path, monkeypatch):
    """A NaN in the fields of one attempt is cut and retried, and never reaches the history or
    the summary; NaN in every attempt ends the run as failed, with the checkpoint of the last
    good step."""
    from ngvpf.model import PhaseFieldModel
    step = PhaseFieldModel.staggered_step
    calls = {"n": 0, "every": False}

    def poisoned(self, *a, **kw):
        info = step(self, *a, **kw)
        calls["n"] += 1
        if calls["n"] == 12 or (calls["every"] and calls["n"] > 5):
            self.u.vec.FV().NumPy()[3] = np.nan
        return info
    import numpy as np
    monkeypatch.setattr(PhaseFieldModel, "staggered_step", poisoned)
    s = run(relax_cfg(), tmp_path / "once", threads=1).summary
    h = results.read_csv(tmp_path / "once" / "history.csv")
    assert s["status"] == "ok"
    cut = [r for r in h if r["cuts"]]
    assert len(cut) == 1 and cut[0]["cut_reason"] == "non-finite result"
    for r in h:
        assert all(not (isinstance(v, float) and not np.isfinite(v)) for v in r.values())
    text = (tmp_path / "once" / "summary.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    calls.update(n=0, every=True)
    with pytest.raises(StepFailure, match="non-finite result"):
        run(relax_cfg(), tmp_path / "always", threads=1)
    s = results.read_json(tmp_path / "always" / "summary.json")
    assert s["status"] == "failed"
    ck, _ = checkpoint.load(tmp_path / "always" / "checkpoint.npz")
    assert ck["stepper"]["step"] == s["steps"] == len(
        results.read_csv(tmp_path / "always" / "history.csv")) >= 4


def test_a_write_failure_names_the_file_and_keeps_the_last_good_ones(tmp_path, monkeypatch,
                                                                     capsys):
    """A full disk while a run writes its checkpoint (here a finished run resumed, which
    writes its checkpoint and summary again): the command stops with an error that names the
    file; the checkpoint and summary of before are as they were."""
    import errno

    from ngvpf import results as res
    from ngvpf.cli import main
    cfg, out = _short_run(tmp_path)
    before = {n: (out / n).read_bytes() for n in ("checkpoint.npz", "summary.json")}
    real = os.replace

    def full(src, dst):
        if str(dst).endswith("checkpoint.npz"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst)
    monkeypatch.setattr(res.os, "replace", full)
    code = main(["resume", str(out), "--quiet"])       # finished: it writes both again
    err = capsys.readouterr().err
    assert code == 2
    assert f"cannot write {out / 'checkpoint.npz'}: No space left on device" in err
    for n, data in before.items():
        assert (out / n).read_bytes() == data, n
    assert not list(out.glob(".*.tmp"))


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


def test_a_resume_writes_the_rows_its_history_file_lacks(tmp_path):
    """The checkpoint's history is the record: a history file that lost its last rows (a
    stopped process whose last writes never reached it, or a second process that truncated
    it) is completed from the checkpoint on resume, not continued with a gap."""
    out = _stopped_relaxation(tmp_path)
    lines = (out / "history.csv").read_text().splitlines(keepends=True)
    (out / "history.csv").write_text("".join(lines[:-3]))
    run(relax_cfg(), out, resume=True)
    assert_rows_close(results.read_csv(out / "history.csv"),
                      results.read_csv(tmp_path / "ref" / "history.csv"))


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
