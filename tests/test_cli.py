"""The ``ngvpf`` command: presets as TOML, runs of files with overrides, refused input, plots,
resume, info, sweeps on Dask; configurations in physical units."""
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from ngvpf import config as cfgio
from ngvpf import results
from ngvpf.cli import main
from ngvpf.params import CuttingRun, ParameterError, Physical
from ngvpf.studies import PRESETS, preset

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "NGVPF_THREADS": "1"}


#: the installed console script (``pip install`` puts it beside the interpreter)
SCRIPT = Path(sys.executable).parent / "ngvpf"
COMMAND = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "ngvpf.cli"]


def ngvpf(*args, cwd=None, check=True, timeout=900):
    """The installed command in a subprocess; returns the completed process."""
    proc = subprocess.run([*COMMAND, *map(str, args)], cwd=cwd, env=ENV, capture_output=True,
                          text=True, timeout=timeout)
    if check:
        assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.mark.parametrize("name", sorted(PRESETS))
@pytest.mark.parametrize("quick", [False, True])
def test_every_preset_prints_as_toml_that_reads_back(name, quick, capsys):
    """``ngvpf preset NAME`` prints every parameter with a comment; the TOML reads back to the
    very configuration the preset returns."""
    assert main(["preset", name] + (["--quick"] if quick else [])) == 0
    text = capsys.readouterr().out
    cfg = preset(name, quick=quick)
    assert cfgio.from_mapping(tomllib.loads(text)) == cfg
    # every key of the configuration is in the text, each with a comment line above it
    lines = text.splitlines()
    for key in cfgio.all_keys(type(cfg)):
        sec, _, leaf = key.rpartition(".")
        if not sec or sec in ("physical", "klp"):
            continue
        start = lines.index(f"[{sec}]")
        hit = [i for i, ln in enumerate(lines[start:], start)
               if ln.startswith(f"{leaf} = ") or ln.startswith(f"# {leaf} = ")]
        assert hit and lines[hit[0] - 1].startswith("#"), key


def test_preset_list_names_the_studies(capsys):
    assert main(["preset", "--list"]) == 0
    out = capsys.readouterr().out
    for name in ("cutting", "bar_relaxation", "bar_rupture", "prenotched_tau100",
                 "prenotched_tau01", "cutting_paper"):
        assert name in out


@pytest.mark.parametrize("change, message", [
    ("material.betta=1", r"unknown key 'material.betta'.*did you mean 'material.beta'"),
    ("solver.dt_max=0.1", r"unknown key 'solver.dt_max'.*did you mean 'solver.steps.dt_max'"),
    ("material.beta=-1", r"material.beta = -1 is out of range; allowed range \[0.0, inf\)"),
    ("material.beta=five", r"material.beta must be a real number in \[0.0, inf\), got 'five'"),
    ("loading.lambda_pre=20", r"loading.lambda_pre = 20 is out of range"),
    ("solver.scheme.coupling=coupld", r"'coupld' is not one of .*did you mean 'coupled'"),
    ("geometry.band_h=\"0.2 mm\"", r"geometry.band_h = '0.2 mm' has a unit, which needs"),
])
def test_bad_input_is_refused_before_any_computation(change, message, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "cutting", "--quick", "--set", change, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    import re
    assert re.search(message, err), err
    assert not out.exists()


def test_a_bad_file_is_refused_with_its_path(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text('kind = "cutting"\n[materal]\nbeta = 5.0\n')
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and "unknown key 'materal'" in err and "did you mean 'material'" in err
    assert main(["run", "cuting", "--out", str(tmp_path / "o")]) == 2
    assert "did you mean 'cutting'" in capsys.readouterr().err
    f.write_text('kind = "cutting"\n[material\n')
    assert main(["run", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_preset_run_plot_resume_end_to_end(tmp_path):
    """preset -> TOML file -> run with an override -> plot -> resume to a longer crack, each
    through the installed command, on the reduced cutting specimen."""
    toml = tmp_path / "cut.toml"
    ngvpf("preset", "cutting", "--quick", "-o", toml)
    out = tmp_path / "run"
    ngvpf("run", toml, "--set", "loading.a_stop=5.6", "--out", out, "--quiet")
    s = results.read_json(out / "summary.json")
    assert s["status"] == "ok" and s["reached_a_stop"] and s["a_final"] >= 5.6
    cfg = cfgio.load(out / "config.json")
    assert cfg == cfgio.changed(preset("cutting", quick=True), [("loading.a_stop", 5.6)])
    # provenance, and the ParaView series of the run's fields
    prov = s["provenance"]
    assert prov["ngvpf"] and prov["ngsolve"] and prov["python"] and "run" in prov["command"]
    pvd = (out / "fields" / "fields.pvd").read_text()
    assert 'file="final.vtu"' in pvd and (out / "fields" / "final.vtu").stat().st_size > 1000
    assert "INFO" in (out / "run.log").read_text()
    (out / "fig6_speed.png").unlink(missing_ok=True)
    ngvpf("plot", out)
    assert (out / "fig6_speed.png").stat().st_size > 5000
    steps = s["steps"]
    ngvpf("resume", out, "--set", "loading.a_stop=6", "--quiet")
    s2 = results.read_json(out / "summary.json")
    assert s2["status"] == "ok" and s2["a_final"] >= 6.0 and s2["steps"] > steps
    h = results.read_csv(out / "history.csv")
    assert len(h) == s2["steps"]
    # the same directory with another run is refused
    p = ngvpf("run", toml, "--set", "material.tau=0.1", "--out", out, check=False)
    assert p.returncode == 2 and "different run" in p.stderr


def test_info_reports_versions_and_threads():
    p = ngvpf("info", "--no-compile-check")
    assert "ngvpf" in p.stdout and "NGSolve 6.2" in p.stdout and "threads" in p.stdout


def test_every_command_has_help():
    from ngvpf.studies import STUDIES
    for cmd in (["--help"], ["preset", "--help"], ["run", "--help"], ["resume", "--help"],
                ["sweep", "--help"], ["study", "--help"], ["plot", "--help"], ["info", "--help"],
                *[["study", s, "--help"] for s in STUDIES]):
        with pytest.raises(SystemExit) as e:
            main(cmd)
        assert e.value.code == 0


def test_physical_units_in_and_out():
    """A case given in physical units converts to the same dimensionless run; lengths, times
    and rates may carry units; the summary's physical block converts back."""
    phys = {"mu_eq": "0.1 MPa", "mu_neq": "0.5 MPa", "G_c": "600 J/m^2", "l_f": "0.4 mm",
            "tau_v": "2 s", "tau_d": "20 s"}
    base = preset("cutting", quick=True)
    data = base.to_dict()
    del data["material"]["beta"], data["material"]["chi"], data["material"]["tau"]
    data["physical"] = phys
    data["geometry"]["half_width"] = "8 mm"            # 20 l_f
    data["loading"]["t_max"] = "20000 s"               # 1000 tau_d
    data["solver"]["steps"]["dt_max"] = "4 s"          # 0.2 tau_d
    cfg = cfgio.from_mapping(data)
    assert cfg.physical == Physical(mu_eq=1e5, mu_neq=5e5, G_c=600.0, l_f=4e-4, tau_v=2.0,
                                    tau_d=20.0)
    assert cfg.material.beta == pytest.approx(5.0)
    assert cfg.material.chi == pytest.approx(15.0)
    assert cfg.material.tau == pytest.approx(0.1)
    assert cfg.geometry.half_width == pytest.approx(20.0)
    assert cfg.loading.t_max == pytest.approx(1000.0)
    assert cfg.solver.steps.dt_max == pytest.approx(0.2)
    # the same dimensionless run as the preset with these three parameters
    want = preset("cutting", quick=True, beta=5.0, chi=15.0, tau=0.1)

    def dimensionless(c):
        d = c.to_dict()
        d.pop("physical")
        return cfgio.from_mapping(d)
    got = dimensionless(cfg)
    for sec in ("material", "geometry", "loading", "solver", "output", "discretisation"):
        a, b = getattr(got, sec).to_dict(), getattr(want, sec).to_dict()
        assert a.keys() == b.keys()
        for k in a:
            assert a[k] == pytest.approx(b[k], rel=1e-12) if isinstance(a[k], float) \
                else a[k] == b[k], (sec, k)
    # and back: the TOML of the physical case reads back to it
    assert cfgio.from_mapping(tomllib.loads(cfgio.to_toml(cfg))) == cfg
    # results in SI units
    block = cfgio.summary_physical({"steady_speed": 2.5, "tearing_energy": 22.5,
                                    "t_final": 3.0}, {"steady_speed": "speed",
                                                      "tearing_energy": "energy_per_area",
                                                      "t_final": "time"}, cfg.physical)
    assert block["steady_speed"] == {"value": pytest.approx(2.5 * 4e-4 / 20.0), "unit": "m/s"}
    assert block["tearing_energy"] == {"value": pytest.approx(22.5 * 1e5 * 4e-4),
                                       "unit": "J/m^2"}
    assert block["t_final"]["value"] == pytest.approx(60.0)
    # a unit of the wrong dimension is refused with the units allowed
    bad = dict(data, geometry={**data["geometry"], "half_width": "8 s"})
    with pytest.raises(ParameterError, match=r"geometry.half_width = '8 s': 's' is not a unit of "
                                             r"length; allowed: m, cm, mm"):
        cfgio.from_mapping(bad)
    # physical constants that contradict the material are refused
    bad = dict(data, material={**data["material"], "beta": 2.0})
    with pytest.raises(ParameterError, match="contradicts the physical constants"):
        cfgio.from_mapping(bad)


def test_a_run_in_physical_units_reports_them(tmp_path):
    """A short bar relaxation given in physical units: its summary's physical block holds the
    stresses in Pa (mu_eq times the dimensionless ones)."""
    from ngvpf.runner import run
    cfg = preset("bar_relaxation", quick=True)
    data = cfg.to_dict()
    data["physical"] = {"mu_eq": "1 MPa", "mu_neq": "1 MPa", "G_c": float("inf"),
                        "l_f": "1 mm", "tau_v": "10 s", "tau_d": "10 s"}
    data["loading"]["hold_time"] = "2 s"
    cfg = cfgio.from_mapping(data)
    assert cfg.loading.hold_time == pytest.approx(0.2) and math.isinf(cfg.material.chi)
    s = run(cfg, tmp_path / "r", threads=1).summary
    phys = s["physical"]
    assert phys["stress_at_hold"]["unit"] == "Pa"
    assert phys["stress_at_hold"]["value"] == pytest.approx(1e6 * s["stress_at_hold"])
    assert phys["t_end"]["value"] == pytest.approx(10.0 * s["t_end"])


# ---------------------------------------------------------------------------------------------
# sweeps
# ---------------------------------------------------------------------------------------------
def _tiny(tmp_path):
    toml = tmp_path / "relax.toml"
    assert main(["preset", "bar_relaxation", "--quick", "--set", "loading.hold_time=0.2",
                 "-o", str(toml)]) == 0
    return toml


GRID = ["--grid", "loading.stretch=1.5,2", "--grid", "material.beta=1,2"]


def _starts(out):
    """How often each run of a sweep directory was started (its run.log)."""
    return {d.name: (d / "run.log").read_text().count("starting a bar run")
            for d in sorted(out.iterdir()) if (d / "config.json").exists()}


def test_sweep_of_four_runs_on_a_local_dask_cluster(tmp_path):
    toml = _tiny(tmp_path)
    out = tmp_path / "sweep"
    ngvpf("sweep", toml, *GRID, "--jobs", "2", "--out", out)
    rows = results.read_csv(out / "sweep.csv")
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    assert list(rows[0])[:3] == ["run", "loading.stretch", "material.beta"]
    assert {(r["loading.stretch"], r["material.beta"]) for r in rows} == {
        (1.5, 1.0), (1.5, 2.0), (2.0, 1.0), (2.0, 2.0)}
    # the instantaneous stress at hold is (1 + beta)(l - l^-2): each run had its own values
    for r in rows:
        lam, beta = r["loading.stretch"], r["material.beta"]
        assert r["stress_at_hold"] == pytest.approx((1 + beta) * (lam - lam ** -2), rel=5e-3)
    assert _starts(out) == {n: 1 for n in _starts(out)} and len(_starts(out)) == 4
    # a second start runs nothing
    ngvpf("sweep", toml, *GRID, "--jobs", "2", "--out", out)
    rows2 = results.read_csv(out / "sweep.csv")
    assert len(rows2) == 4 and all(r["reused"] == "True" for r in rows2)
    assert set(_starts(out).values()) == {1}
    # another grid in the same directory is refused
    p = ngvpf("sweep", toml, "--grid", "loading.stretch=3", "--out", out, check=False)
    assert p.returncode == 2 and "holds another sweep" in p.stderr
    ngvpf("plot", out)
    assert (out / "sweep.png").stat().st_size > 5000


def test_two_concurrent_sweeps_run_each_case_once(tmp_path):
    toml = tmp_path / "relax.toml"
    assert main(["preset", "bar_relaxation", "--quick", "--set", "loading.hold_time=0.5",
                 "-o", str(toml)]) == 0
    out = tmp_path / "sweep"
    cmd = [*COMMAND, "sweep", str(toml), *GRID, "--jobs", "2", "--out", str(out)]
    procs = [subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=900)
        assert p.returncode == 0, err[-3000:]
    rows = results.read_csv(out / "sweep.csv")
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    starts = _starts(out)
    assert len(starts) == 4 and set(starts.values()) == {1}, starts
    for d in out.iterdir():
        if d.is_dir():
            s = results.read_json(d / "summary.json")
            assert s["status"] == "ok" and len(results.read_csv(d / "history.csv")) == s["steps"]


def test_sweep_grids_are_validated_before_any_run(tmp_path, capsys):
    toml = _tiny(tmp_path)
    out = tmp_path / "sweep"
    assert main(["sweep", str(toml), "--grid", "material.beta=1,-1", "--out", str(out)]) == 2
    assert "material.beta = -1 is out of range" in capsys.readouterr().err
    assert main(["sweep", str(toml), "--grid", "material.bta=1,2", "--out", str(out)]) == 2
    assert "did you mean 'material.beta'" in capsys.readouterr().err
    assert not out.exists()


def test_slurm_job_script():
    """``--cluster slurm --dry-run`` prints the job script of one single-core worker."""
    pytest.importorskip("dask_jobqueue")
    p = ngvpf("sweep", "bar_relaxation", "--quick", "--grid", "loading.stretch=1.5,2",
              "--cluster", "slurm", "--queue", "short", "--account", "proj", "--walltime",
              "01:00:00", "--dry-run")
    script = p.stdout
    for want in ("#SBATCH -p short", "#SBATCH -A proj", "#SBATCH -t 01:00:00",
                 "--cpus-per-task=1", "export OPENBLAS_NUM_THREADS=1", "export NGVPF_THREADS=1",
                 sys.executable):
        assert want in script, want


def test_a_preset_cutting_run_carries_a_default_of_each_section():
    cfg = preset("cutting")
    assert isinstance(cfg, CuttingRun) and cfg.geometry.band_mesh == "structured"
    assert cfg.solver.backend.compile == "real" and cfg.physical is None


def test_an_empty_value_unsets_an_optional_key():
    cfg = cfgio.changed(preset("cutting"), [cfgio.parse_assignment("geometry.band_mesh=free"),
                                            cfgio.parse_assignment("geometry.band_h_across=")])
    assert cfg.geometry.band_mesh == "free" and cfg.geometry.band_h_across is None
    with pytest.raises(ParameterError, match="material.beta must be a real number"):
        cfgio.changed(preset("cutting"), [cfgio.parse_assignment("material.beta=")])


def test_a_changed_physical_constant_derives_the_material_anew():
    data = preset("cutting", quick=True).to_dict()
    for k in ("beta", "chi", "tau"):
        del data["material"][k]
    data["physical"] = {"mu_eq": 1e5, "mu_neq": 5e5, "G_c": 600.0, "l_f": 4e-4,
                        "tau_v": 2.0, "tau_d": 20.0}
    cfg = cfgio.from_mapping(data)
    assert cfg.material.beta == pytest.approx(5.0)
    other = cfgio.changed(cfg, [("physical.mu_neq", "1 MPa")])
    assert other.material.beta == pytest.approx(10.0) and other.material.chi == cfg.material.chi
    with pytest.raises(ParameterError, match="contradicts"):
        cfgio.changed(cfg, [("physical.mu_neq", "1 MPa"), ("material.beta", 5.0)])


def test_parallel_runs_start_longest_first(tmp_path, monkeypatch):
    """On Dask the runs start in the order of ``expected_cost``, largest first (here on one
    in-process worker, so the start order is the execution order); the cost of a cutting run
    grows with tau (1 + beta)."""
    from distributed import Client, LocalCluster

    from ngvpf import sweep as sw
    assert sw.expected_cost(preset("cutting", beta=10, tau=3)) == pytest.approx(33.0)
    assert sw.expected_cost(preset("cutting")) == 0.0
    base = cfgio.load(_tiny(tmp_path))
    cases = {f"s{s}": base.replace(loading=base.loading.replace(stretch=s))
             for s in (1.5, 3.0, 2.0)}
    monkeypatch.setattr(sw, "expected_cost", lambda c: c.loading.stretch)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        out = sw.run_many(cases, tmp_path / "store", client=client)
    assert all(s["status"] == "ok" for s in out.values())
    started = sorted(cases, key=lambda n: (tmp_path / "store" / n / "config.json")
                     .stat().st_mtime_ns)
    assert started == ["s3.0", "s2.0", "s1.5"]


def test_info_compiles_a_form_and_the_cache_serves_the_next_process(tmp_path):
    """``ngvpf info`` compiles a test form to C++ and names the compiler cache; the kernels
    a process compiled are taken from the cache by the next process (a ccache hit), which is
    what saves a run its compilation.  With ``NGVPF_COMPILE_CACHE=0`` no cache is used."""
    from ngvpf.model.compiling import SYSTEM_CCACHE
    env = {**ENV, "CCACHE_DIR": str(tmp_path / "ccache"), "NGVPF_CACHE": str(tmp_path)}

    def info(**extra):
        proc = subprocess.run([*COMMAND, "info"], env={**env, **extra}, capture_output=True,
                              text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return proc.stdout

    first = info()
    assert "C++ compilation of forms: available" in first
    line = next(x for x in first.splitlines() if x.startswith("compiler cache:"))
    if "none" in line:
        pytest.skip(f"no ccache here: {line}")
    assert str(tmp_path / "ccache") in line
    ccache = line.split()[2].rstrip(",")
    if ccache != str(SYSTEM_CCACHE):    # ngvpf's masquerade link, not ngscxx's own ccache
        assert os.readlink(tmp_path / "bin" / "c++") == ccache

    def hits():
        from ngvpf.model.compiling import compile_cache_stats
        stats = compile_cache_stats(ccache, env)
        return stats["direct_cache_hit"] + stats["preprocessed_cache_hit"]

    assert hits() == 0
    info()
    assert hits() >= 1
    off = info(NGVPF_COMPILE_CACHE="0")
    assert "compiler cache: none" in off and "available" in off
