"""Benchmark of the cutting run: the default configuration and the paper's resolution.

For each configuration it prints dofs, steps, staggered and Newton iterations per step, the
wall time per step split into assembly, factorisation and solves, Cv update and damage step
(propagation phase and whole run), the total wall time, the peak memory and the steady speed.
Each configuration runs in its own process, so that its peak memory is its own.

    OPENBLAS_NUM_THREADS=1 python bench/cutting.py [--tau T] [--configs default,paper_res]
        [--a-stop A] [--quick] [--threads N] [--out DIR] [--cases DIR]

``--cases DIR`` reports finished runs found there (``DIR/<case>/summary.json`` with the same
configuration) instead of running them again, e.g. the cases of the cutting studies; the
figures are those measured when the run was made.  Results go to ``DIR/bench.json``.
A shared machine is noisy: repeat and quote medians.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "studies"))

from cutting import cutting_config  # noqa: E402
from cutting_tau_beta import case_name  # noqa: E402
from ngvpf import results  # noqa: E402
from ngvpf.runner import performance  # noqa: E402
from ngvpf.study import same_config  # noqa: E402

#: name -> (description, changes of cutting_config)
CONFIGS = {
    "default": ("default: P1, band h 0.25, coupled, BDF2, adaptive dt", {}),
    "paper_res": ("paper's resolution: P1, band h 0.1, coupled, BDF2, adaptive dt",
                  {"band_h": 0.1}),
}


def config_for(name, tau, a_stop, quick=False):
    cfg = cutting_config(tau=tau, quick=quick, **CONFIGS[name][1])
    if a_stop is not None:
        cfg = cfg.replace(loading=cfg.loading.replace(a_stop=a_stop))
    return cfg


def _child(cfg_dict, out, threads, queue):
    from ngvpf.params import run_from_dict
    from ngvpf.runner import run
    res = run(run_from_dict(cfg_dict), out, overwrite=True, threads=threads)
    queue.put(res.summary)


def measure(cfg, out, threads):
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(cfg.to_dict(), str(out), threads, q))
    p.start()
    summary = q.get()
    p.join()
    return summary


def report(name, s, run_dir=None):
    perf = s.get("performance")
    if perf is None:       # a run made before the summary carried it: from its history
        perf = performance(results.read_csv(run_dir / "history.csv"))
        perf["peak_memory_mb"] = float("nan")
    prop = perf["phases"].get("propagation", perf["total"])
    n = max(prop["steps"], 1)
    row = {"config": name, "dofs_u": s["dofs"]["u"], "dofs_d": s["dofs"]["d"],
           "cv_points": s["dofs"]["cv_points"], "steps": s["steps"],
           "propagation_steps": prop["steps"],
           "staggered_per_step": s["staggered_per_step"], "newton_per_step": s["newton_per_step"],
           "propagation_wall_s": prop["t_wall"], "wall_time_s": s["wall_time_s"],
           "peak_memory_mb": perf["peak_memory_mb"], "steady_speed": s.get("steady_speed"),
           "tearing_energy": s.get("tearing_energy"), "a_final": s.get("a_final"),
           **{f"{k}_per_step_ms": 1e3 * prop[k] / n for k in
              ("t_wall", "t_assembly", "t_factorisation", "t_cv_update", "t_damage")}}
    print(f"{name:10s} dofs u {row['dofs_u']:7d} d {row['dofs_d']:6d} | steps {row['steps']:5d} "
          f"(propagation {prop['steps']}) | staggered/step {row['staggered_per_step']:.2f} "
          f"newton/step {row['newton_per_step']:.2f}\n"
          f"{'':10s} per propagation step: {row['t_wall_per_step_ms']:.0f} ms = assembly "
          f"{row['t_assembly_per_step_ms']:.0f} + factor/solve {row['t_factorisation_per_step_ms']:.0f}"
          f" + Cv {row['t_cv_update_per_step_ms']:.0f} + d step {row['t_damage_per_step_ms']:.0f}"
          f" (+ rest)\n"
          f"{'':10s} propagation {prop['t_wall']:.0f} s, total {s['wall_time_s']:.0f} s, peak "
          f"memory {row['peak_memory_mb']:.0f} MB, steady speed {row['steady_speed']}")
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tau", type=float, default=0.0)
    ap.add_argument("--configs", default="default,paper_res")
    ap.add_argument("--a-stop", type=float, default=None)
    ap.add_argument("--quick", action="store_true", help="the reduced specimen (a smoke run)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", type=Path, default=Path("results") / "bench_cutting")
    ap.add_argument("--cases", type=Path, default=None)
    a = ap.parse_args(argv)
    rows = []
    for name in a.configs.split(","):
        if name not in CONFIGS:
            ap.error(f"--configs: unknown configuration {name!r}; known: {', '.join(CONFIGS)}")
        cfg = config_for(name, a.tau, a.a_stop, a.quick)
        print(f"[{name}] {CONFIGS[name][0]}, tau = {a.tau:g}", flush=True)
        found = None
        if a.cases is not None:
            for d in sorted(p for p in a.cases.iterdir() if p.is_dir()):
                f = d / "summary.json"
                if f.exists() and same_config(d, cfg) and results.read_json(f).get("status") == "ok":
                    found = d
                    break
        if found is not None:
            print(f"[{name}] reporting the finished run {found}")
            s = results.read_json(found / "summary.json")
        else:
            s = measure(cfg, a.out / f"{name}_tau{a.tau:g}", a.threads)
        rows.append(report(name, s, found))
    a.out.mkdir(parents=True, exist_ok=True)
    results.write_json(a.out / f"bench_tau{a.tau:g}.json", {"tau": a.tau, "runs": rows})
    if len(rows) > 1:
        base = rows[0]
        for r in rows[1:]:
            print(f"{r['config']} / {base['config']}: dofs x{r['dofs_u'] / base['dofs_u']:.2f}, "
                  f"propagation wall x{r['propagation_wall_s'] / base['propagation_wall_s']:.2f}")


if __name__ == "__main__":
    main()
