"""The compiled forms and the compiler cache: one compilation of a form's kernels serves every
material."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ngvpf.model.compiling import WRAPPERS, compile_cache, compile_cache_stats, compiler_wrappers

#: a process that builds a model of the material (beta, chi, tau) on a small square, which
#: compiles its ledger densities to C++, and prints its fracture energy at d = 1/2
SCRIPT = """
import sys
import ngsolve as ngs
from netgen.occ import OCCGeometry, Rectangle
from ngvpf.kinematics import MembraneKinematics
from ngvpf.model import PhaseFieldModel
from ngvpf.params import Discretisation, Material, Solver
beta, chi, tau = map(float, sys.argv[1:4])
mesh = ngs.Mesh(OCCGeometry(Rectangle(1, 1).Face(), dim=2).GenerateMesh(maxh=0.3))
m = PhaseFieldModel(mesh, MembraneKinematics, Material(beta=beta, chi=chi, tau=tau),
                    Discretisation(), Solver(), u_dirichlet={})
assert m.compile_used == "real", m.compile_used
m.state.d.Set(0.5)
print(m.energies_now()["E_frac"])
"""


def test_two_materials_share_the_compiled_kernels(tmp_path, monkeypatch):
    """The material constants enter the forms as parameters: a process that builds a model of
    another material compiles the same C++ kernels, taken from the cache (hits, and one miss
    per form, its table of coefficient addresses), and its energies are still its own (the
    fracture energy of d = 1/2 on the unit square is 3/4 chi)."""
    if shutil.which("g++") is None and shutil.which("c++") is None:
        pytest.skip("no C++ compiler")
    monkeypatch.setenv("CCACHE_DIR", str(tmp_path / "ccache"))
    monkeypatch.setenv("NGVPF_CACHE", str(tmp_path))
    monkeypatch.setenv("PATH", os.environ["PATH"])    # compile_cache() prepends its link
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    ccache = compile_cache()
    if ccache is None:
        pytest.skip("no ccache")
    env = dict(os.environ)

    def stats() -> dict:
        return compile_cache_stats(ccache, env)

    def model(beta, chi, tau) -> float:
        proc = subprocess.run([sys.executable, "-c", SCRIPT, str(beta), str(chi), str(tau)],
                              env=env, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return float(proc.stdout.split()[-1])

    assert model(5.0, 15.0, 0.1) == pytest.approx(0.75 * 15.0, rel=1e-12)
    first = stats()
    compiled = first["cache_miss"] // 2          # kernels and address table per form
    assert compiled >= 1 and first["direct_cache_hit"] + first["preprocessed_cache_hit"] == 0
    assert model(10.0, 20.0, 3.0) == pytest.approx(0.75 * 20.0, rel=1e-12)
    second = stats()
    assert second["direct_cache_hit"] + second["preprocessed_cache_hit"] == compiled
    assert second["cache_miss"] - first["cache_miss"] == compiled


def test_the_compiler_wrappers_call_the_compiler_as_ngsolves_do(tmp_path, monkeypatch):
    """ngvpf's copies of NGSolve's ``ngscxx`` and ``ngsld`` start no Python and call the C++
    compiler with the command line of NGSolve's own (a stand-in ``c++`` first on ``PATH``
    records the arguments of each); ``$NGVPF_COMPILER_WRAPPERS=0`` keeps NGSolve's."""
    if Path("/usr/bin/ccache").exists() or Path("/opt/rh/gcc-toolset-14").exists():
        pytest.skip("NGSolve's wrappers call the compiler by its path here, not c++ on PATH")
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "c++").write_text('#!/bin/sh\nprintf "%s\\n" "$@" > "$ARGS_OUT"\n')
    (fake / "c++").chmod(0o755)
    monkeypatch.setenv("NGVPF_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("PATH", os.pathsep.join([str(fake), str(Path(sys.executable).parent),
                                                os.environ["PATH"]]))
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    monkeypatch.setenv("NGVPF_COMPILER_WRAPPERS", "0")
    assert compiler_wrappers() is None
    monkeypatch.delenv("NGVPF_COMPILER_WRAPPERS")
    ours = compiler_wrappers()
    if ours is None:
        pytest.skip("NGSolve's compiler wrappers are not there or not of the form known")
    assert ours.parent == tmp_path / "cache" / "ngscxx"
    assert os.environ["PATH"].split(os.pathsep)[0] == str(ours)
    theirs = os.pathsep.join(p for p in os.environ["PATH"].split(os.pathsep) if p != str(ours))
    for name in WRAPPERS:
        text = (ours / name).read_text()
        assert "python3 -c" not in text and "$(python" not in text
        calls = {}
        for who, exe in (("ngsolve", shutil.which(name, path=theirs)), ("ngvpf", ours / name)):
            out = tmp_path / f"{name}.{who}"
            subprocess.run([str(exe), "-c", "code_0.cpp", "-o", "code_0.o"], check=True,
                           env={**os.environ, "ARGS_OUT": str(out)}, timeout=120)
            calls[who] = out.read_text().split("\n")
        assert calls["ngvpf"] == calls["ngsolve"]
        assert calls["ngvpf"][-4:-1] == ["code_0.cpp", "-o", "code_0.o"]
    assert compiler_wrappers() == ours          # the same answers: the same copies
