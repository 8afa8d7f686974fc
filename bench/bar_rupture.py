"""Benchmark of the full bar_rupture study (3 rates, converged default settings).

Prints, per rate and in total: wall time, steps, staggered iterations per step, Newton
iterations (Hessian assemblies) per step, time split (assembly, factorisation and solves,
Cv update, damage step), peak memory.  The target: the whole study in under 60 s on a
2-core machine.  Run it a few times on a shared machine and quote the median.

    OPENBLAS_NUM_THREADS=1 python bench/bar_rupture.py [--repeat N] [--threads T]
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ngvpf.runner import run
from ngvpf.studies.bar import RUPTURE


def once(threads):
    rows = []
    t0 = time.perf_counter()
    for name, cfg in RUPTURE.cases(False, {}, **RUPTURE.axis_values(False)).items():
        t1 = time.perf_counter()
        res = run(cfg, None, threads=threads)
        h = res.history
        rows.append({"case": name, "wall_s": time.perf_counter() - t1, "steps": len(h),
                     "staggered/step": sum(r["staggered"] for r in h) / len(h),
                     "newton/step": sum(r["newton"] for r in h) / len(h),
                     **{k: sum(r[k] for r in h) for k in
                        ("t_assembly", "t_factorisation", "t_cv_update", "t_damage")}})
    return time.perf_counter() - t0, rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--threads", type=int, default=None)
    a = ap.parse_args()
    totals = []
    for k in range(a.repeat):
        total, rows = once(a.threads)
        totals.append(total)
        print(f"run {k + 1}: total {total:.1f} s")
        for r in rows:
            print(f"  {r['case']:9s} wall {r['wall_s']:6.1f} s  steps {r['steps']:5d}  "
                  f"stagger/step {r['staggered/step']:.2f}  newton/step {r['newton/step']:.2f}  "
                  f"assembly {r['t_assembly']:.1f} s  factor+solve {r['t_factorisation']:.1f} s  "
                  f"Cv {r['t_cv_update']:.1f} s  damage {r['t_damage']:.1f} s")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"median total wall time {statistics.median(totals):.1f} s over {a.repeat} run(s) "
          f"(target < 60 s); peak memory {peak:.0f} MB")


if __name__ == "__main__":
    main()
