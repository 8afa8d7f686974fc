"""The compiled forms and the compiler cache: one compilation of a form's kernels serves every
material."""
import os
import shutil
import subprocess
import sys

import pytest

from ngvpf.model.compiling import compile_cache, compile_cache_stats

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
