"""Benchmark of the cutting run: the default configuration beside a finer band, the paper's
resolution and the paper-faithful configuration (its Appendix), on the elastic and the viscous
case (:data:`CONFIGS`).

For each case (``--taus``, default 0 and 0.1: lambda_pre = 2, chi = 15, beta = 5) and each
configuration it prints dofs, steps, staggered and Newton iterations per step, the wall time
per step split into assembly, factorisation and solves, Cv update and damage step (propagation
phase), the total wall time, the peak memory and the steady speed with its error against the
reference (:data:`REFERENCE_SPEEDS`: the finest structured band measured in each case, a
lower estimate of the mesh limit), then
every configuration's cost and error relative to the first one.  Each run has its own
process, so that its peak memory is its own.

    OPENBLAS_NUM_THREADS=1 python bench/cutting.py [--taus 0,0.1] [--configs default,paper]
        [--a-stop A] [--t-max-paper T] [--quick] [--threads N] [--out DIR] [--cases DIR]
        [--resume]

The paper-faithful run at full size takes many hours; ``--t-max-paper T`` ends its propagation
at time ``T``, and a run stopped before a = 90 has its cost extrapolated (marked
``extrapolated``): along the crack from the last 30 % of its advance (steps per unit advance,
median wall time per step) once it has advanced 10, in time to the first full run's duration
before that.  ``--a-stop A`` ends every run at the crack length ``A`` instead: they are then
compared over the same advance, a = 10 -> A, with nothing extrapolated.

``--resume`` continues a run whose directory under ``--out`` holds a checkpoint of the same
configuration (one stopped by hand or by the machine, or one to be taken to a later
``--a-stop`` or ``--t-max-paper``) instead of starting it over; a finished run is then
reported as it is.  Its wall times are those of all its sessions; its peak memory is the last
session's.

``--cases DIR`` reports finished runs found there (``DIR/<case>/summary.json`` with the same
configuration up to the crack length and time that ended it; the one that got furthest)
instead of running them again, e.g. the cases of the cutting studies; the
figures are those measured when the run was made.  Results go to ``DIR/bench_tau<T>.json``.
A shared machine is noisy: repeat and quote medians.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import queue
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from ngvpf import results
from ngvpf.studies.cutting import cutting, cutting_paper
from ngvpf.studies.cutting_convergence import table_limits
from ngvpf.sweep import finished_run

ROOT = Path(__file__).resolve().parents[1]
#: the measured speeds (validation/README.md)
SPEED_TABLE = ROOT / "validation" / "cutting_speeds.csv"

#: name -> (description, arguments of ngvpf.studies.cutting.cutting, or "paper" for
#: ngvpf.studies.cutting.cutting_paper)
CONFIGS = {
    "default": ("default: P1, structured band of rectangles 0.25 along x 0.154 across, "
                "coupled, BDF2, adaptive dt", {}),
    "free": ("netgen's band h 0.25: P1, coupled, BDF2, adaptive dt", {"band_mesh": "free"}),
    "following": ("default with the factorisation pattern following the active set "
                  "(pattern_rings 0: a new symbolic analysis at every change)",
                  {"solver": {"scheme": {"pattern_rings": 0}}}),
    "whole_hessian": ("default with the coupled Hessian assembled whole at every iteration "
                      "(scheme.hessian_radius 0)", {"solver": {"scheme": {"hessian_radius": 0.0}}}),
    "global": ("default without the local solve at the damage front before each coupled "
               "solve (scheme.local_radius 0)", {"solver": {"scheme": {"local_radius": 0.0}}}),
    "u_predictor": ("default with each step started from d = d_n, only u extrapolated "
                    "(scheme.predictor_d_max 0)",
                    {"solver": {"scheme": {"predictor_d_max": 0.0}}}),
    "p2": ("P2 displacements (d stays P1) on netgen's band h 0.25, bonded lips, coupled, "
           "BDF2, adaptive dt", {"order": 2, "band_mesh": "free", "crack_lips": "bonded"}),
    "p2_default": ("P2 displacements (d stays P1) on the default band, open lips (the default "
                   "for order 2), coupled, BDF2, adaptive dt", {"order": 2}),
    "open": ("default with open lips (discretisation.crack_lips)", {"crack_lips": "open"}),
    "fine": ("netgen's band h 0.177 (the band size / sqrt 2): P1, coupled, BDF2, adaptive dt",
             {"band_h": 0.177, "band_mesh": "free"}),
    "structured": ("structured band: P1, band h 0.25 in squares cut by alternating diagonals, "
                   "coupled, BDF2, adaptive dt", {"band_mesh": "structured"}),
    "structured_fine": ("structured band h 0.177: P1, alternating diagonals, coupled, BDF2, "
                        "adaptive dt", {"band_mesh": "structured", "band_h": 0.177}),
    "paper_res": ("paper's resolution: P1, netgen's band h 0.1, coupled, BDF2, adaptive dt",
                  {"band_h": 0.1, "band_mesh": "free"}),
    "paper": ("paper-faithful (Appendix): P1, band h 0.1, staggered u-Cv / d loops with "
              "tolerances 1e-3 on the rates, Cv by Lawson's RK5, backward Euler, fixed dt 0.04",
              "paper"),
}


def _reference(lim):
    ext = lim["extrapolation"]
    seq = ", ".join(f"{v:.4f}" for _, v in lim["sequence"])
    rising = ext["rising"]
    return (lim["reference"],
            f"structured band with alternating diagonals, h {lim['sequence'][-1][0]:g} (the "
            f"finest measured; BDF2 dd 0.1, mean speed over a in [31, 65]; "
            f"validation/cutting_speeds.csv); "
            + ("a lower estimate of the mesh limit" if rising else "not the mesh limit")
            + f": h {'/'.join(f'{h:g}' for h, _ in lim['sequence'])} give {seq}"
            + (", rising at every refinement; " if rising else "; ")
            + (f"the finest three extrapolate to {ext['limit']:.4f} (observed order "
               f"{ext['order']:.1f})" if ext["limit"] is not None
               else f"the finest three give no limit ({ext['why']})")
            + (f"; estimated limit {lim['cell_fit']['limit']:.4f} (structured squares and "
               f"rectangles, a in [31, 45], first order in the cell's width and length)"
               if lim["cell_fit"] else ""))


#: what the measured speeds say of each case (lambda_pre 2, chi 15, beta 5)
_LIMITS = {tau: table_limits(results.read_csv(SPEED_TABLE), tau) for tau in (0.0, 0.1)}
#: the reference speed of each case: tau -> (steady speed, where it comes from)
REFERENCE_SPEEDS = {tau: _reference(lim) for tau, lim in _LIMITS.items()}
#: the mesh limit estimated from squares and rectangles, where measured: tau -> speed
ESTIMATED_LIMITS = {tau: lim["cell_fit"]["limit"] for tau, lim in _LIMITS.items()
                    if lim["cell_fit"] is not None}
#: crack advance the propagation phase is costed for
A_RANGE = (10.0, 90.0)


def config_for(name, tau, a_stop, quick=False, t_max=None):
    args = CONFIGS[name][1]
    cfg = (cutting_paper(tau=tau, quick=quick) if args == "paper"
           else cutting(tau=tau, quick=quick, **args))
    if a_stop is not None:
        cfg = cfg.replace(loading=cfg.loading.replace(a_stop=a_stop))
    if t_max is not None:
        cfg = cfg.replace(loading=cfg.loading.replace(t_max=t_max))
    return cfg


def costed_to(cfg, quick, a_stop):
    """Crack length a run of ``cfg`` is costed to: the end of the range ``A_RANGE``, or the
    run's own ``a_stop`` for the reduced specimen (``quick``: its crack stops there, and its
    run is the full one) or when ``--a-stop`` ends every run at the same length (``a_stop``:
    the runs are compared over the same advance)."""
    return cfg.loading.a_stop if quick or a_stop is not None else A_RANGE[1]


def _child(cfg_dict, out, threads, resume, result_queue):
    from ngvpf.params import run_from_dict
    from ngvpf.runner import run
    res = run(run_from_dict(cfg_dict), out, overwrite=not resume, resume=resume,
              threads=threads)
    result_queue.put(res.summary)


def measure(cfg, out, threads, resume=False):
    """Run ``cfg`` into ``out`` in a process of its own (its peak memory is the run's) and
    return its summary; ``resume``: continue from ``out/checkpoint.npz``, which must belong to
    the same configuration up to its time limit and ``a_stop`` (else the run is refused), rather
    than start over."""
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(cfg.to_dict(), str(out), threads, resume, q))
    p.start()
    while True:                     # the child may die without a summary (e.g. killed)
        try:
            summary = q.get(timeout=5.0)
            break
        except queue.Empty:
            if not p.is_alive():
                raise RuntimeError(f"the run in {out} ended without a summary (exit code "
                                   f"{p.exitcode}); see its output above") from None
    p.join()
    return summary


def propagation_rows(run_dir):
    return [r for r in results.read_csv(run_dir / "history.csv") if r["phase"] == "propagation"]


#: crack advance after which a shortened run is extrapolated along the crack (before it, the
#: crack is still starting and its steps per unit advance say nothing about the rest)
MIN_ADVANCE = 10.0


def extrapolated_cost(rows, a_end, t_full=None, tail=0.3):
    """Propagation cost of a run stopped before its tip reached ``a_end``.

    Once the crack has advanced ``MIN_ADVANCE``: along the crack, the remaining advance at the
    steps per unit advance and the median wall time per step of the last ``tail`` of the
    advance made (the crack is faster there than at the start, and in a fixed-step run the
    step is cut where Newton fails, so the first steps are not representative).  Before that
    (a run stopped within its first steps): in time, the rest of the duration ``t_full`` of a
    full run's propagation at the median step and median wall time per step.
    """
    def med(v):
        return sorted(v)[len(v) // 2]
    a = [r["a"] for r in rows]
    done = sum(r["t_wall"] for r in rows)
    out = {"from_steps": len(rows), "from_crack": (a[0], a[-1]), "a_full": a_end}
    if a[-1] - a[0] >= MIN_ADVANCE:
        a_from = a[-1] - tail * (a[-1] - a[0])
        last = [r for r in rows if r["a"] >= a_from]
        median_wall = med([r["t_wall"] for r in last])
        per_length = len(last) / max(a[-1] - a_from, 1e-12)
        extra = max(a_end - a[-1], 0.0) * per_length
        out.update(method="along the crack", steps_per_length=per_length)
    elif t_full is not None:
        median_wall = med([r["t_wall"] for r in rows])
        extra = max(t_full - rows[-1]["t"], 0.0) / med([r["dt"] for r in rows])
        out.update(method="in time", t_full=t_full)
    else:
        return None
    out.update(steps=len(rows) + extra, t_wall=done + extra * median_wall,
               median_step_wall_s=median_wall)
    return out


def report(name, s, run_dir, t_full=None, a_end=A_RANGE[1]):
    """One configuration's figures (printed, and returned as a row); a run stopped before its
    tip reached ``a_end`` is costed to there (:func:`extrapolated_cost`)."""
    perf = s["performance"]
    prop = perf["phases"].get("propagation", perf["total"])
    n = max(prop["steps"], 1)
    row = {"config": name, "description": CONFIGS[name][0], "run_dir": str(run_dir),
           "dofs_u": s["dofs"]["u"], "dofs_d": s["dofs"]["d"],
           "cv_points": s["dofs"]["cv_points"], "steps": s["steps"],
           "propagation_steps": prop["steps"],
           "staggered_per_step": s["staggered_per_step"], "newton_per_step": s["newton_per_step"],
           "propagation_wall_s": prop["t_wall"], "wall_time_s": s["wall_time_s"],
           "peak_memory_mb": perf["peak_memory_mb"], "steady_speed": s.get("steady_speed"),
           "tearing_energy": s.get("tearing_energy"), "a_final": s.get("a_final"),
           "propagation_t": None, "extrapolated": None,
           **{f"{k}_per_step_ms": 1e3 * prop[k] / n for k in
              ("t_wall", "t_assembly", "t_factorisation", "t_cv_update", "t_damage")}}
    rows = propagation_rows(run_dir)
    if rows:
        row["propagation_t"] = rows[-1]["t"]
    if len(rows) > 3 and rows[-1]["a"] < a_end - 1.0:
        row["extrapolated"] = extrapolated_cost(rows, a_end, t_full)
    print(f"{name:10s} dofs u {row['dofs_u']:7d} d {row['dofs_d']:6d} | steps {row['steps']:5d} "
          f"(propagation {prop['steps']}) | staggered/step {row['staggered_per_step']:.2f} "
          f"newton/step {row['newton_per_step']:.2f}\n"
          f"{'':10s} per propagation step: {row['t_wall_per_step_ms']:.0f} ms = assembly "
          f"{row['t_assembly_per_step_ms']:.0f} + factor/solve "
          f"{row['t_factorisation_per_step_ms']:.0f}"
          f" + Cv {row['t_cv_update_per_step_ms']:.0f} + d step {row['t_damage_per_step_ms']:.0f}"
          f" (+ rest)\n"
          f"{'':10s} propagation {prop['t_wall']:.0f} s, total {s['wall_time_s']:.0f} s, peak "
          f"memory {row['peak_memory_mb']:.0f} MB, steady speed {row['steady_speed']}")
    x = row["extrapolated"]
    if x is not None:
        how = (f"{x['steps_per_length']:.1f} steps per unit advance over the last part of it"
               if x["method"] == "along the crack" else
               f"the median step to the full run's duration t = {x['t_full']:.2f}")
        print(f"{'':10s} stopped at a = {x['from_crack'][1]:.2f}: extrapolated to a = "
              f"{x['a_full']:g} {x['method']}: {x['steps']:.0f} steps, {x['t_wall']:.0f} s "
              f"({how}; median {x['median_step_wall_s']:.1f} s per step)")
    return row


def compare(rows, ref, limit=None):
    """Cost and error of every configuration relative to the first one (and to the estimated
    mesh limit ``limit``, where there is one)."""
    base = rows[0]
    def cost(r):
        return r["extrapolated"]["t_wall"] if r["extrapolated"] else r["propagation_wall_s"]
    for r in rows:
        v = r["steady_speed"]
        r["speed_error_vs_reference"] = (None if (ref is None or v is None) else v / ref[0] - 1)
        r["speed_error_vs_estimated_limit"] = (None if (limit is None or v is None)
                                               else v / limit - 1)
        r["propagation_cost_s"] = cost(r)
        r["cost_ratio_to_first"] = cost(r) / cost(base)
    for r in rows:
        err = r["speed_error_vs_reference"]
        print(f"{r['config']:10s} propagation {r['propagation_cost_s']:8.0f} s"
              f"{' (extrapolated)' if r['extrapolated'] else ''}, x{r['cost_ratio_to_first']:.2f}"
              f" of {base['config']}; steady speed {r['steady_speed']}, error vs reference "
              f"{'n/a' if err is None else f'{100 * err:+.2f} %'}"
              + (f", vs estimated limit {100 * r['speed_error_vs_estimated_limit']:+.2f} %"
                 if r["speed_error_vs_estimated_limit"] is not None else ""))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--taus", default="0,0.1", help="comma-separated tau values (the cases)")
    ap.add_argument("--configs", default="default,paper",
                    help="comma-separated, from: " + ", ".join(CONFIGS))
    ap.add_argument("--a-stop", type=float, default=None)
    ap.add_argument("--t-max-paper", type=float, default=None,
                    help="end the paper-faithful propagation at this time and extrapolate")
    ap.add_argument("--quick", action="store_true", help="the reduced specimen (a smoke run)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", type=Path, default=Path("results") / "bench_cutting")
    ap.add_argument("--cases", type=Path, default=None)
    ap.add_argument("--resume", action="store_true",
                    help="continue the runs under --out from their checkpoints (same "
                         "configuration up to --a-stop and the time limit)")
    a = ap.parse_args(argv)
    names = a.configs.split(",")
    for name in names:
        if name not in CONFIGS:
            ap.error(f"--configs: unknown configuration {name!r}; known: {', '.join(CONFIGS)}")
    for tau in (float(t) for t in a.taus.split(",")):
        rows = []
        t_full = None
        for name in names:
            cfg = config_for(name, tau, a.a_stop, a.quick,
                             a.t_max_paper if name == "paper" else None)
            print(f"[{name}] {CONFIGS[name][0]}, tau = {tau:g}", flush=True)
            # the finished run of this configuration that got furthest, whatever crack length
            # or time ended it (a shortened one is extrapolated)
            found = finished_run(a.cases, cfg) if a.cases is not None else None
            if found is not None:
                print(f"[{name}] reporting the finished run {found}")
                s, run_dir = results.read_json(found / "summary.json"), found
            else:
                run_dir = a.out / f"{name}_tau{tau:g}"
                resume = a.resume and (run_dir / "checkpoint.npz").exists()
                if resume:
                    print(f"[{name}] resuming {run_dir} from its checkpoint", flush=True)
                s = measure(cfg, run_dir, a.threads, resume)
            rows.append(report(name, s, run_dir, t_full, costed_to(cfg, a.quick, a.a_stop)))
            if t_full is None and rows[-1]["extrapolated"] is None:
                t_full = rows[-1]["propagation_t"]      # the first full run sets the duration
        # the references are speeds of the paper's specimen, not of the reduced one
        ref = None if a.quick else REFERENCE_SPEEDS.get(tau)
        print(f"reference speed, tau = {tau:g}: "
              + ("not measured" + (" for the reduced specimen" if a.quick else "")
                 if ref is None else f"{ref[0]} ({ref[1]})"))
        limit = None if a.quick else ESTIMATED_LIMITS.get(tau)
        compare(rows, ref, limit)
        a.out.mkdir(parents=True, exist_ok=True)
        results.write_json(a.out / f"bench_tau{tau:g}.json",
                           {"tau": tau, "reference_speed": ref, "estimated_limit": limit,
                            "runs": rows})


if __name__ == "__main__":
    main()
