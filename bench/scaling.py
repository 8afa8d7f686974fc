"""Cost of one coupled Newton iteration against the number of dofs, for several band sizes.

The membrane of the cutting runs (P1, default solver settings, tau = 0.1, beta = 5) is put
in the pre-stretched state lambda = 2 with the cut (d = 1 on y <= 10) and the viscous flow
switched on; then the pieces of a propagation step are timed, each repeated and the median
taken: assembly of the coupled (u, d) Hessian and residual, its sparse Cholesky factorisation
(numeric, the symbolic analysis reused as in the runs) and solve, and the Cv update at the
quadrature points.  A propagation step costs about ``newton_per_step`` such iterations (2-4 in
the cutting runs, see their summaries), so the fitted exponent of the per-iteration cost is
the exponent of the cost per step.  Target (issue 6): no faster than dofs^1.2.

    OPENBLAS_NUM_THREADS=1 python bench/scaling.py [--band-h 0.5,0.25,0.177,0.125,0.1]
        [--repeat 5] [--threads N] [--out DIR]

Writes ``DIR/scaling.json`` and ``DIR/scaling.png`` (log-log, with the fitted slopes).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "studies"))

import numpy as np  # noqa: E402

from cutting import cutting_config  # noqa: E402
from ngvpf import plots, results  # noqa: E402
from ngvpf.problems.membrane import MembraneProblem  # noqa: E402
from ngvpf.runner import task_manager  # noqa: E402


def median_time(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def measure(band_h, repeat, lambda_pre=2.0, dt=0.01):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")                  # band_h = 0.5 warns (l_f/4)
        cfg = cutting_config(tau=0.1, band_h=band_h)
    p = MembraneProblem(cfg.material, cfg.geometry, cfg.discretisation, cfg.solver)
    m = p.model
    p.set_load(cfg.geometry.half_width * (lambda_pre - 1.0))
    p.set_d_boundary(1.0)
    m.set_viscous_mode("evolve", dt)
    m.prepare_step(dt)
    form = m.coupled_form(m._neq)
    c = m._coupled
    c.form = form
    m.x.components[0].vec.data = m.u.vec
    m.x.components[1].vec.data = m.d.vec
    x = m.x.vec
    form.AssembleLinearization(x)                        # first call: compile and pattern
    mask = c.free.copy()
    inv = c._inverse(mask)
    r = x.CreateVector()
    w = x.CreateVector()

    def assemble():
        form.AssembleLinearization(x)
        form.Apply(x, r)

    def factorise():
        c._inverse(mask)                                 # numeric update, pattern reused

    def solve():
        w.data = inv * r

    m.update_viscous()                                   # first call: compile

    def cv_update():
        m.update_viscous()

    row = {"band_h": band_h, "dofs": m.V.ndof + m.D.ndof, "dofs_u": m.V.ndof,
           "elements": p.mesh.ne, "cv_points": m.dofs()["cv_points"]}
    for name, fn in (("assembly", assemble), ("factorisation", factorise), ("solve", solve),
                     ("cv_update", cv_update)):
        row[f"t_{name}_s"] = median_time(fn, repeat)
    row["t_iteration_s"] = sum(row[f"t_{k}_s"] for k in ("assembly", "factorisation", "solve"))
    return row


def fit_slope(x, y):
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--band-h", default="0.5,0.25,0.177,0.125,0.1")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("results") / "bench_scaling")
    a = ap.parse_args(argv)
    rows = []
    with task_manager(a.threads):
        for h in (float(v) for v in a.band_h.split(",")):
            row = measure(h, a.repeat)
            rows.append(row)
            print(f"band h {h:6.3f}: dofs {row['dofs']:7d}  assembly {1e3 * row['t_assembly_s']:8.1f} ms"
                  f"  factorisation {1e3 * row['t_factorisation_s']:8.1f} ms  solve "
                  f"{1e3 * row['t_solve_s']:6.1f} ms  Cv {1e3 * row['t_cv_update_s']:6.1f} ms",
                  flush=True)
    n = np.array([r["dofs"] for r in rows], dtype=float)
    slopes = {k: fit_slope(n, [r[f"t_{k}_s"] for r in rows])
              for k in ("iteration", "assembly", "factorisation", "solve", "cv_update")}
    print("fitted exponents (time ~ dofs^p): " + ", ".join(f"{k} {v:.2f}" for k, v in slopes.items()))
    a.out.mkdir(parents=True, exist_ok=True)
    results.write_json(a.out / "scaling.json", {"threads": a.threads, "repeat": a.repeat,
                                                "rows": rows, "exponents": slopes})
    plots.scaling(rows, slopes, a.out / "scaling.png")
    print(f"-> {a.out / 'scaling.json'}, {a.out / 'scaling.png'}")


if __name__ == "__main__":
    main()
