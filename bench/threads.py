"""A one-thread run beside busy cores: NGSolve's sparse Cholesky with its own thread count left
at the default, against the count set to one (what :func:`ngvpf.runner.task_manager` does for
``threads = 1``).

Without an active task manager, NGSolve's sparse Cholesky factorisation starts one of its own
with NGSolve's default thread count (all cores).  When the other cores are busy (a sweep with
one run per core, a benchmark beside another run), its threads wait for each other at every
synchronisation, and a small factorisation costs a scheduler time slice instead of a fraction
of a millisecond.  This script keeps ``--busy`` cores busy (pure-Python loops, default: all
but one) and times, on one thread:

* the factorisation of P1 stiffness-plus-mass matrices (a 1D mesh of 500 elements, a unit
  square of about 20,000 dofs), ``--repeat`` times, median: with the default thread count and
  with the count set to one;
* ``--bar``: the quick bar run of Fig. 5 (``studies/bar_rupture.py --quick``, e0 tau_v = 0.1),
  the same two ways (wall time of the run, mesh and set-up included).

    OPENBLAS_NUM_THREADS=1 python bench/threads.py [--busy N] [--repeat 20] [--bar]
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import ngsolve as ngs
from ngsolve.meshes import Make1DMesh

from ngvpf.runner import ngsolve_threads


def _spin():
    while True:
        pass


def _matrix(kind):
    if kind == "1d":
        mesh = Make1DMesh(500)
        space = ngs.H1(mesh, order=1, dirichlet="left|right")
    else:
        mesh = ngs.Mesh(ngs.unit_square.GenerateMesh(maxh=0.0075))
        space = ngs.H1(mesh, order=1, dirichlet="left")
    u, v = space.TnT()
    a = ngs.BilinearForm(ngs.grad(u) * ngs.grad(v) * ngs.dx + u * v * ngs.dx).Assemble()
    return a.mat, space.FreeDofs(), space.ndof


def _median_factorisation(mat, free, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        mat.Inverse(free, inverse="sparsecholesky")
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _bar_run(threads_setting):
    """The quick bar run at e0 tau_v = 0.1 outside :func:`ngvpf.runner.run` (no task
    manager), NGSolve's thread count ``threads_setting`` (``None``: left at the default)."""
    from ngvpf.runner import Run
    from ngvpf.studies.bar import bar_rupture

    before = ngsolve_threads()       # (ngs.GetNumThreads() says 1 outside a task manager)
    if threads_setting is not None:
        ngs.SetNumThreads(threads_setting)
    try:
        t0 = time.perf_counter()
        r = Run(bar_rupture(0.1, quick=True), None)      # (no output files)
        r.start(False)
        summary = r.execute()
        return time.perf_counter() - t0, summary["steps"]
    finally:
        ngs.SetNumThreads(before)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--busy", type=int, default=max((os.cpu_count() or 1) - 1, 0),
                    help="cores to keep busy meanwhile (default: all but one)")
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--bar", action="store_true", help="also time the quick bar run")
    a = ap.parse_args(argv)
    if a.busy < 0 or a.repeat < 1:
        ap.error("--busy must be >= 0 and --repeat >= 1")
    default = ngsolve_threads()
    ctx = mp.get_context("spawn")
    spinners = [ctx.Process(target=_spin, daemon=True) for _ in range(a.busy)]
    for p in spinners:
        p.start()
    try:
        print(f"{os.cpu_count()} cores, {a.busy} kept busy; NGSolve's default thread count "
              f"{default}; no task manager (one-thread run)")
        for kind in ("1d", "2d"):
            mat, free, ndof = _matrix(kind)
            t_default = _median_factorisation(mat, free, a.repeat)
            ngs.SetNumThreads(1)
            t_one = _median_factorisation(mat, free, a.repeat)
            ngs.SetNumThreads(default)
            print(f"factorisation, {kind} P1, {ndof} dofs: {1e3 * t_default:.2f} ms with "
                  f"{default} threads, {1e3 * t_one:.2f} ms with 1 (x{t_default / t_one:.1f}; "
                  f"median of {a.repeat})")
        if a.bar:
            for setting in (None, 1):
                wall, steps = _bar_run(setting)
                print(f"quick bar run, e0 tau_v = 0.1: {wall:.1f} s, {steps} steps, thread "
                      f"count {default if setting is None else setting}")
    finally:
        for p in spinners:
            p.terminate()


if __name__ == "__main__":
    main()
