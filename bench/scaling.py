"""Cost of a coupled Newton iteration, and of a propagation step, against the number of dofs,
for several band sizes.

**Per iteration** (the default): the membrane of the cutting runs (P1, default solver
settings, tau = 0.1, beta = 5) is put in the pre-stretched state lambda = 2 with the cut (d = 1
on y <= 10) and the viscous flow switched on; then the pieces of a propagation step are timed,
each repeated and the median taken: assembly of the coupled (u, d) Hessian and residual, its
sparse Cholesky factorisation (numeric, the symbolic analysis reused as in the runs) and
solve, and the Cv update at the quadrature points.

**Per step** (``--steps``): a step costs ``newton_per_step`` iterations, and that number may
grow with refinement, so the per-iteration exponent is only a lower bound of the per-step
one.  ``--steps`` runs the real cutting run (default configuration, the given band sizes and
``--taus``) from the start until the tip reaches ``STEP_WINDOW[1]``, and takes the figures over
the propagation steps whose tip lies in ``STEP_WINDOW``: median wall time per step, Newton
iterations per step, wall time per iteration (their ratio), and the fitted exponents of each
against dofs.  The window starts where the Newton count has settled (on the default band: 1.9
per step at a = 12-14, 2.9 from a = 25 on, as far as a = 90).  Each run is kept in
``DIR/steps_tau<T>_h<H>/`` (config, history, summary) and reused when present.

The target: cost per step growing no faster than dofs^1.2.

    OPENBLAS_NUM_THREADS=1 python bench/scaling.py [--band-h 0.5,0.25,0.177,0.125,0.1]
        [--repeat 5] [--threads N] [--out DIR]
    OPENBLAS_NUM_THREADS=1 python bench/scaling.py --steps [--band-h 0.25,0.177,0.125,0.1]
        [--taus 0,0.1] [--band-mesh free|structured] [--threads N] [--out DIR]

``--band-mesh structured`` runs the structured bands of the default band's cell shape (cells
``band_h`` along the crack line by 0.616 ``band_h`` across; 0.25 is the default band) instead
of netgen's.

Writes ``DIR/scaling.json`` and ``DIR/scaling.png`` (log-log, with the fitted slopes); with
``--steps``, ``DIR/scaling_steps.json`` and ``DIR/scaling_steps.png`` (``--band-mesh
structured``: ``scaling_steps_structured.*``).
"""
from __future__ import annotations

import argparse
import os
import statistics
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from ngvpf import plots, results
from ngvpf.geometry import geometry_spec
from ngvpf.problems.membrane import MembraneProblem
from ngvpf.runner import run, task_manager
from ngvpf.solvers import COUPLED_WORK
from ngvpf.studies.cutting import cutting
from ngvpf.sweep import finished_run

#: crack lengths between which the per-step figures are taken (see the module docstring)
STEP_WINDOW = (25.0, 31.0)
#: fewest propagation steps in the window for a per-step figure
MIN_WINDOW_STEPS = 10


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
        # netgen's bands (the structured default band has rectangles of one size only)
        cfg = cutting(tau=0.1, band_h=band_h, band_mesh="free")
    p = MembraneProblem(cfg.material, cfg.geometry, cfg.discretisation, cfg.solver)
    m = p.model
    p.set_load(cfg.geometry.half_width * (lambda_pre - 1.0))
    p.set_d_boundary(1.0)
    m.set_viscous_mode("evolve", dt)
    m.prepare_step(dt)
    c = m.coupled.solver()
    form, x = c.form, c.gfx.vec
    form.AssembleLinearization(x)                        # first call: compile and pattern
    mask = c.free.copy()
    inv = c.inverse_on(mask)
    r = x.CreateVector()
    w = x.CreateVector()

    def assemble():
        form.AssembleLinearization(x)
        form.Apply(x, r)

    def factorise():
        c.inverse_on(mask)                               # numeric update, pattern reused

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
    """Exponent p of the least-squares fit y = c x^p (in log-log)."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


#: history columns of the work inside a step, averaged by :func:`step_figures`: time-step cuts
#: (retried attempts, whose time is in the step's wall time but not in its Newton count) and
#: the coupled solver's factorisations, line-search halvings, short steps and chord steps
WORK_COLUMNS = ("cuts",) + tuple(f"coupled_{k}" for k in COUPLED_WORK)


def default_aspect() -> float:
    """``band_h_across / band_h`` of the default band (``geometries/pure_shear.toml``)."""
    g = geometry_spec("pure_shear")
    return g.band_h_across / g.band_h


def step_config(band_h, tau, window=STEP_WINDOW, quick=False, band_mesh="free"):
    """The default cutting run on a band of size ``band_h``, ended when the tip reaches
    ``window[1]``: netgen's band (``band_mesh = "free"``) or the
    structured band of the default's cell shape, ``band_h`` along the crack line by
    ``band_h`` times :func:`default_aspect` across it (``"structured"``)."""
    across = band_h * default_aspect() if band_mesh == "structured" else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")                  # band_h = 0.5 warns (l_f/4)
        cfg = cutting(tau=tau, band_h=band_h, band_mesh=band_mesh,
                             band_h_across=across, quick=quick)
    return cfg.replace(loading=cfg.loading.replace(a_stop=window[1]))


def step_figures(history, window=STEP_WINDOW):
    """Cost figures of the propagation steps of ``history`` whose tip lies in ``window``.

    Returns the number of steps, the median wall time per step (and of its assembly and
    factorisation/solve parts), the mean wall time per step, the mean Newton iterations per
    step, the wall time per
    iteration, sum(t_wall) / sum(newton), the wall time per unit crack advance ``t_per_a_s``
    and the means of :data:`WORK_COLUMNS` present in the history.  Raises ``ValueError``
    with fewer than :data:`MIN_WINDOW_STEPS` such steps (the run did not reach the window, or
    the window is too short to say anything)."""
    rows = [r for r in history
            if r["phase"] == "propagation" and window[0] <= float(r["a"]) <= window[1]]
    if len(rows) < MIN_WINDOW_STEPS:
        raise ValueError(f"only {len(rows)} propagation steps with the tip in a = {window}; "
                         f"at least {MIN_WINDOW_STEPS} are needed for a per-step figure")
    col = {k: np.array([float(r[k]) for r in rows])
           for k in ("t_wall", "newton", "t_assembly", "t_factorisation")}
    return {"window_steps": len(rows),
            "t_step_s": float(np.median(col["t_wall"])),
            # the mean step is newton_per_step * t_per_newton_s exactly, so its fitted
            # exponent is the sum of theirs; the median's is not (it is robust to the odd
            # slow step, and the target is read from it)
            "t_step_mean_s": float(col["t_wall"].mean()),
            "t_step_assembly_s": float(np.median(col["t_assembly"])),
            "t_step_factorisation_s": float(np.median(col["t_factorisation"])),
            "newton_per_step": float(col["newton"].mean()),
            "t_per_newton_s": float(col["t_wall"].sum() / col["newton"].sum()),
            # wall time per unit crack advance: the steps after the first carry the tip from
            # the first row's a to the last's.  Unlike the median step it counts retried
            # attempts and the short steps after a cut (cheap, so they lower the median)
            "t_per_a_s": float(col["t_wall"][1:].sum()
                               / (float(rows[-1]["a"]) - float(rows[0]["a"]))),
            # where the iterations go (means per step)
            **{f"{k}_per_step": float(np.mean([float(r[k]) for r in rows]))
               for k in WORK_COLUMNS}}


def measure_steps(band_h, tau, out: Path, threads=1, window=STEP_WINDOW, quick=False,
                  band_mesh="free"):
    """Per-step figures (:func:`step_figures`) of the real cutting run at band ``band_h``
    (:func:`step_config`), run into ``out`` (or read from it if a finished run of the same
    configuration is there)."""
    cfg = step_config(band_h, tau, window, quick, band_mesh)
    done = finished_run(out.parent, cfg, free=())
    if done is not None:
        history = results.read_csv(done / "history.csv")
        summary = results.read_json(done / "summary.json")
    else:
        res = run(cfg, out, overwrite=True, threads=threads)
        history, summary = res.history, res.summary
    dofs = summary["dofs"]
    return {"band_h": band_h, "band_h_across": cfg.geometry.band_h_across,
            "band_mesh": band_mesh, "tau": tau, "dofs": dofs["u"] + dofs["d"],
            "dofs_u": dofs["u"],
            "run_dir": str(out if done is None else done), "reused": done is not None,
            **step_figures(history, window)}


def step_exponents(rows):
    """Fitted exponents against dofs of the per-step figures of ``rows`` (one case)."""
    n = np.array([r["dofs"] for r in rows], dtype=float)
    return {k: fit_slope(n, [r[k] for r in rows])
            for k in ("t_step_s", "t_step_mean_s", "newton_per_step", "t_per_newton_s",
                      "t_per_a_s")}


def band_sizes(text: str) -> list[float]:
    """The ``--band-h`` list; at least three distinct sizes, or the fit means nothing."""
    hs = [float(v) for v in text.split(",")]
    if len(set(hs)) < 3:
        raise SystemExit(f"--band-h: at least three distinct band sizes are needed for a "
                         f"fitted exponent, got {text!r}")
    return hs


def main_steps(a):
    taus = [float(v) for v in a.taus.split(",")]
    hs = band_sizes(a.band_h)
    window = tuple(float(v) for v in a.window.split(","))
    if len(window) != 2 or not window[0] < window[1]:
        raise SystemExit(f"--window: two crack lengths A0 < A1 are needed, got {a.window!r}")
    cases = {}
    for tau in taus:
        rows = []
        for h in hs:
            tag = "" if a.band_mesh == "free" else f"_{a.band_mesh}"
            row = measure_steps(h, tau, a.out / f"steps_tau{tau:g}_h{h:g}{tag}", a.threads,
                                window, a.quick, a.band_mesh)
            rows.append(row)
            print(f"tau {tau:g}, band h {h:6.3f}: dofs {row['dofs']:7d}  "
                  f"{row['window_steps']:4d} steps in a = {window}  "
                  f"{1e3 * row['t_step_s']:8.1f} ms/step (assembly "
                  f"{1e3 * row['t_step_assembly_s']:.1f}, factor/solve "
                  f"{1e3 * row['t_step_factorisation_s']:.1f})  Newton/step "
                  f"{row['newton_per_step']:.2f}  {1e3 * row['t_per_newton_s']:.1f} ms/iteration"
                  f"  {row['t_per_a_s']:.1f} s per unit of crack"
                  + ("  (reused)" if row["reused"] else ""), flush=True)
        slopes = step_exponents(rows)
        cases[f"{tau:g}"] = {"tau": tau, "rows": rows, "exponents": slopes}
        print(f"tau {tau:g}: fitted exponents (~ dofs^p): per step {slopes['t_step_s']:.2f} "
              f"(median; mean {slopes['t_step_mean_s']:.2f}), "
              f"Newton per step {slopes['newton_per_step']:.2f}, per iteration "
              f"{slopes['t_per_newton_s']:.2f}, per unit of crack {slopes['t_per_a_s']:.2f}; "
              f"target: per step <= 1.2", flush=True)
    a.out.mkdir(parents=True, exist_ok=True)
    name = "scaling_steps" + ("" if a.band_mesh == "free" else f"_{a.band_mesh}")
    results.write_json(a.out / f"{name}.json",
                       {"threads": a.threads, "window": list(window), "quick": a.quick,
                        "band_mesh": a.band_mesh, "cases": cases})
    plots.scaling_steps(cases, a.out / f"{name}.png")
    print(f"-> {a.out / (name + '.json')}, {a.out / (name + '.png')}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--band-h", default=None,
                    help="band sizes (default 0.5,0.25,0.177,0.125,0.1; --steps: "
                         "0.25,0.177,0.125,0.1)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("results") / "bench_scaling")
    ap.add_argument("--steps", action="store_true",
                    help="time real propagation steps instead of one iteration")
    ap.add_argument("--taus", default="0,0.1", help="--steps: the cases (tau)")
    ap.add_argument("--window", default=",".join(f"{v:g}" for v in STEP_WINDOW),
                    help="--steps: crack lengths A0,A1 of the steps timed")
    ap.add_argument("--band-mesh", choices=("free", "structured"), default="free",
                    help="--steps: netgen's bands (default) or "
                         "structured bands of the default band's cell shape (band_h along by "
                         f"band_h * {default_aspect():.3f} across)")
    ap.add_argument("--quick", action="store_true",
                    help="--steps on the reduced specimen (a test of the bench, not a figure)")
    a = ap.parse_args(argv)
    if a.steps:
        a.band_h = a.band_h or "0.25,0.177,0.125,0.1"
        return main_steps(a)
    a.band_h = a.band_h or "0.5,0.25,0.177,0.125,0.1"
    rows = []
    hs = band_sizes(a.band_h)
    with task_manager(a.threads):
        for h in hs:
            row = measure(h, a.repeat)
            rows.append(row)
            print(f"band h {h:6.3f}: dofs {row['dofs']:7d}  assembly "
                  f"{1e3 * row['t_assembly_s']:8.1f} ms"
                  f"  factorisation {1e3 * row['t_factorisation_s']:8.1f} ms  solve "
                  f"{1e3 * row['t_solve_s']:6.1f} ms  Cv {1e3 * row['t_cv_update_s']:6.1f} ms",
                  flush=True)
    n = np.array([r["dofs"] for r in rows], dtype=float)
    slopes = {k: fit_slope(n, [r[f"t_{k}_s"] for r in rows])
              for k in ("iteration", "assembly", "factorisation", "solve", "cv_update")}
    print("fitted exponents (time ~ dofs^p): "
          + ", ".join(f"{k} {v:.2f}" for k, v in slopes.items()))
    a.out.mkdir(parents=True, exist_ok=True)
    results.write_json(a.out / "scaling.json", {"threads": a.threads, "repeat": a.repeat,
                                                "rows": rows, "exponents": slopes})
    plots.scaling(rows, slopes, a.out / "scaling.png")
    print(f"-> {a.out / 'scaling.json'}, {a.out / 'scaling.png'}")


if __name__ == "__main__":
    main()
