"""What a run writes besides its history: the ParaView time series of its fields, the progress
of the run, and a run without a C++ compiler."""
import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from ngvpf import results
from ngvpf.runner import run
from ngvpf.studies import bar_relaxation, cutting


def test_cutting_run_writes_a_paraview_series_with_u_and_the_derived_fields(tmp_path):
    """A short quick cutting run with snapshots every 40 steps, at a crack length and at the
    end: each is a VTU file listed with its time in fields.pvd (ascending), holding u (three
    components, so that ParaView can warp by it), d and the derived fields."""
    cfg = cutting(tau=0.3, quick=True)
    cfg = cfg.replace(loading=cfg.loading.replace(a_stop=5.4),
                      output=cfg.output.replace(every=40, at_crack_lengths=(5.2,),
                                                at_times=(0.05,)))
    out = tmp_path / "run"
    s = run(cfg, out, threads=1).summary
    folder = out / "fields"
    root = ET.parse(folder / "fields.pvd").getroot()
    sets = [(float(e.get("timestep")), e.get("file")) for e in root.iter("DataSet")]
    names = [f for _, f in sets]
    assert [t for t, _ in sets] == sorted(t for t, _ in sets)
    assert "final.vtu" in names and "a5.2.vtu" in names and "t0.05.vtu" in names
    assert sum(n.startswith("step") for n in names) == s["steps"] // 40
    for _, f in sets:
        assert (folder / f).exists()
    text = (folder / "final.vtu").read_text(errors="replace")
    for field in ("u", "d", "udot", "stretch", "P_eq", "P_neq", "P", "P_eq_tensor",
                  "P_neq_tensor", "psi", "psi_neq", "Cv_trace", "C_Cvinv", "psi_neq_hat"):
        assert f'Name="{field}"' in text, field
    assert 'Name="u" NumberOfComponents="3"' in text
    assert 'Name="P_eq_tensor" NumberOfComponents="4"' in text
    # the crack-length snapshot also has its vertex values and figure
    assert (folder / "a5.2.npz").exists() and (folder / "a5.2.png").stat().st_size > 5000
    # no temporary file is left behind
    assert not list(folder.glob(".*"))


def test_a_resumed_series_keeps_its_snapshots(tmp_path):
    """Resumed with a later crack length, the series keeps what it had and adds the rest."""
    cfg = cutting(tau=0.0, quick=True)
    cfg = cfg.replace(loading=cfg.loading.replace(a_stop=5.3),
                      output=cfg.output.replace(every=10, at_crack_lengths=()))
    out = tmp_path / "run"
    run(cfg, out, threads=1)
    first = (out / "fields" / "fields.pvd").read_text().count("<DataSet")
    run(cfg.replace(loading=cfg.loading.replace(a_stop=5.6)), out, resume=True, threads=1)
    second = (out / "fields" / "fields.pvd").read_text().count("<DataSet")
    assert second > first


def test_progress_lines_go_to_the_run_log(tmp_path, monkeypatch):
    """Log lines carry the phase, the crack length against its target, the time, the speed and
    the step; they reach run.log (here one line per step)."""
    from ngvpf.progress import RunProgress
    monkeypatch.setattr(RunProgress, "log_seconds", 0.0)
    cfg = cutting(tau=0.0, quick=True)
    cfg = cfg.replace(loading=cfg.loading.replace(a_stop=5.4))
    out = tmp_path / "run"
    s = run(cfg, out, threads=1, name="demo").summary
    log = (out / "run.log").read_text().splitlines()
    steps = [ln for ln in log if "demo: step" in ln]
    assert len(steps) == s["steps"]
    last = steps[-1]
    assert "propagation a=5." in last and "/20" not in last and "/5.4" in last
    assert " v=" in last and " dt=" in last and "left in this phase" in last
    assert any("demo: ok" in ln for ln in log)


def test_progress_bar_on_a_terminal(monkeypatch):
    """On a terminal the progress is a tqdm bar with the phase in its description and the crack
    length, time, speed and step in its postfix; without one, no bar."""
    from ngvpf.progress import RunProgress

    class Case:
        def progress(self, row):
            return row["a"] - 5.0, 15.0, f"a={row['a']:.2f}/20"

        def crack_length(self, row):
            return row["a"]
    rows = [{"step": k, "phase": "propagation", "t": 0.1 * k, "a": 5.0 + 0.2 * k, "dt": 0.1}
            for k in range(1, 6)]
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    p = RunProgress(Case(), "demo")
    for r in rows:
        p.update(r)
    assert p.bar is not None and p.bar.n == pytest.approx(1.0)
    assert "a=6.00/20" in p.bar.postfix and "v=2" in p.bar.postfix
    p.close()
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    q = RunProgress(Case(), "demo")
    q.update(rows[0])
    assert q.bar is None


def test_a_run_without_a_cpp_compiler_falls_back_with_one_warning(tmp_path, monkeypatch,
                                                                   caplog):
    """``compile = "real"`` where the C++ compiler fails: the forms are compiled by NGSolve's
    expression compiler instead, with one warning that says so and by how much it is slower,
    and the summary records it; the results are those of ``compile = "fast"``."""
    from ngvpf.model import compiling

    def no_compiler(cf):
        raise RuntimeError("ngscxx: command not found")
    cfg = bar_relaxation(2.0, quick=True)
    cfg = cfg.replace(loading=cfg.loading.replace(hold_time=0.1),
                      solver=cfg.solver.changed(backend={"compile": "real"}))
    monkeypatch.setattr(compiling, "_compile_cpp", no_compiler)
    with caplog.at_level("WARNING", logger="ngvpf"):
        s = run(cfg, tmp_path / "real", threads=1).summary
    warned = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warned) == 1
    assert "falling back to NGSolve's expression compiler" in warned[0]
    assert "2.5-4x slower" in warned[0]
    assert s["compile"] == "fast"
    fast = run(cfg.replace(solver=cfg.solver.changed(backend={"compile": "fast"})),
               tmp_path / "fast", threads=1).summary
    assert s["stress_at_hold"] == fast["stress_at_hold"]
    assert "falling back" in (tmp_path / "real" / "run.log").read_text()


def test_the_main_job_without_a_compiler_on_the_path(tmp_path):
    """The cutting study with C++ compilation where ``ngscxx`` cannot be found (not on PATH,
    not beside the interpreter): it finishes, warning once."""
    bindir = tmp_path / "bin"
    bindir.mkdir()
    python = bindir / "python"
    python.symlink_to(sys.executable)
    env = {**os.environ, "PATH": "/nonexistent", "OPENBLAS_NUM_THREADS": "1",
           "NGVPF_THREADS": "1", "PYTHONPATH": os.pathsep.join(sys.path)}
    out = tmp_path / "run"
    proc = subprocess.run([str(python), "-m", "ngvpf.cli", "run", "cutting", "--quick",
                           "--set", "solver.backend.compile=real", "--set",
                           "loading.a_stop=5.3", "--out", str(out), "--quiet"],
                          env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stderr.count("falling back to NGSolve's expression compiler") == 1
    assert results.read_json(out / "summary.json")["compile"] == "fast"
