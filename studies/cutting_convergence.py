"""Convergence of the steady crack speed of the elastic cutting case (tau = 0, chi = 15,
lambda_pre = 2) in the time step and in the mesh, beside the paper's 5.32 and a paper-like
discretisation (P1, band h = 0.1, fixed dt = 0.04, backward Euler, as in the paper's Appendix).

Sequences (each a cutting run, shared with the other cutting studies through ``--cases``):

* step: BDF2 with the damage change per step ``dd_target`` = 0.2, 0.1, 0.05 on the default
  band (the specimen's: rectangles 0.25 x 0.154 for ``pure_shear``; until stop 23, and in
  the README's table, netgen's band h 0.25);
* mesh: band h = 0.5, 0.25, 0.125 at dd_target = 0.1 (netgen's unstructured band);
* structured: band h = 0.25, 0.177, 0.125, 0.088 (ratio sqrt 2) in a structured band
  (``band_mesh="structured"``, alternating diagonals), run to a = 65; the mean speed over the
  common window a in [31, 65] rises at every refinement, and the finest three are extrapolated
  to h -> 0 (:func:`ngvpf.measure.richardson`) if they are in their asymptotic range (they are
  not: the last step, +0.136, is larger than the one before, +0.101), else the finest speed is
  given as a lower estimate of the limit;
* cells: structured bands of rectangles (``band_h_across`` across the crack line,
  ``band_h`` along it), run to a = 45: with the squares, over a in [31, 45], they separate the
  error of the cell's width from that of its length, and the plane ``v0 + A h_across +
  B h_along`` through the runs with cells up to 0.18 and aspect ratios up to 2 gives the
  limit ``v0``
  (:func:`ngvpf.measure.linear_limit`; full size only);
* orientation: the structured band with a single diagonal, rising (h = 0.25, 0.125) and
  falling (h = 0.25): the bias of a mesh that is not symmetric in the crack direction;
* paper-like: P1, h = 0.1, dt = 0.04, backward Euler.

    python studies/cutting_convergence.py [--quick] [--out DIR] [--cases DIR] [--only NAMES]

Writes ``DIR/convergence.csv`` and ``DIR/summary.json``: per run the steady speed, the mean
speed over the common window, wall time and steps; the summary also holds the extrapolation of
the structured sequence (or why there is none) and the fit of the cells (``cell_limit``).
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from cutting import cutting_config  # noqa: E402
from cutting_tau_beta import case_name  # noqa: E402
from ngvpf import measure, results  # noqa: E402
from ngvpf.problems.membrane import CELL_WINDOW, cell_plane, cell_sizes  # noqa: E402
from ngvpf.study import main_guard, run_cases, study_parser, write_study_summary  # noqa: E402

PAPER_SPEED = 5.32
#: structured band sizes (ratio sqrt 2) and the crack length their runs stop at (full size)
STRUCTURED_H = (0.25, 0.177, 0.125, 0.088)
STRUCTURED_A_STOP = 65.0
#: rectangles (band_h along, band_h_across across) and the crack length their runs stop at
RECTANGLES = ((0.25, 0.0625), (0.125, 0.0625), (0.0625, 0.125), (0.177, 0.0625),
              (0.125, 0.088), (0.088, 0.0625), (0.177, 0.1), (0.25, 0.15), (0.25, 0.154))
CELLS_A_STOP = 45.0


def window(quick=False):
    """The common window of the mean speeds: inside the steady phase of the full-size runs
    (it starts at a = 27-31 on the finest band); the reduced specimen has no steady phase."""
    return (12.0, 20.0) if quick else (31.0, 65.0)


def configs(quick=False):
    """Name -> (sequence, value, config); the default run (h = 0.25, dd = 0.1) carries the name
    of the other cutting studies' elastic case, so it is computed once."""
    base = case_name(5.0, 0.0, 2.0, quick)
    cases = {}
    for dd in (0.2, 0.1, 0.05):
        name = base if dd == 0.1 else f"{base}_dd{dd:g}"
        cases[name] = ("step", dd, cutting_config(tau=0.0, quick=quick) if dd == 0.1 else
                       cutting_config(tau=0.0, quick=quick, dd_target=dd, dd_max=min(1.0, 2 * dd)))
    for h in (0.5, 0.125) if quick else (0.5, 0.25, 0.125):
        # (quick: the reduced specimen's default band is netgen's h 0.25, the step sequence's)
        cases[f"{base}_h{h:g}" + ("_free" if h == 0.25 else "")] = (
            "mesh", h, cutting_config(tau=0.0, band_h=h, band_mesh="free", quick=quick))
    for h, diag in ([(h, "alternating") for h in STRUCTURED_H]
                    + [(0.25, "rising"), (0.125, "rising"), (0.25, "falling")]):
        cfg = cutting_config(tau=0.0, band_h=h, quick=quick, band_mesh="structured",
                             band_diagonal=diag)
        if not quick:
            cfg = cfg.replace(loading=cfg.loading.replace(a_stop=STRUCTURED_A_STOP))
        name = (f"{base}_h{h:g}_struct" + ("" if diag == "alternating" else f"_{diag}")
                + ("" if quick else f"_a{STRUCTURED_A_STOP:g}"))
        cases[name] = ("structured" if diag == "alternating" else "orientation", h, cfg)
    for h, hx in ([] if quick else RECTANGLES):
        cfg = cutting_config(tau=0.0, band_h=h, band_mesh="structured", band_h_across=hx)
        cfg = cfg.replace(loading=cfg.loading.replace(a_stop=CELLS_A_STOP))
        cases[f"{base}_h{h:g}x{hx:g}_struct_a{CELLS_A_STOP:g}"] = ("cells", (h, hx), cfg)
    cases[f"{base}_paperlike"] = ("paper", 0.1, cutting_config(
        tau=0.0, band_h=0.1, band_mesh="free", dt=0.04, quick=quick, time_scheme="euler"))
    return cases


def main(argv=None):
    p = study_parser("cutting_convergence", __doc__.split("\n")[0])
    p.add_argument("--cases", type=Path, default=Path("results") / "cutting_cases")
    p.add_argument("--only", type=str, default=None,
                   help="comma-separated case names to run (the others are read if present)")
    args = p.parse_args(argv)
    allc = configs(args.quick)
    pick = set(args.only.split(",")) if args.only else set(allc)
    summaries = run_cases({k: v[2] for k, v in allc.items() if k in pick}, args.cases, args)
    rows = []
    a0, a1 = window(args.quick)
    for name, (seq, val, cfg) in allc.items():
        f = args.cases / name / "summary.json"
        s = summaries.get(name) or (results.read_json(f) if f.exists() else None)
        if s is None:
            continue
        h = [r for r in results.read_csv(args.cases / name / "history.csv")
             if r["phase"] == "propagation"]
        g = cfg.geometry
        cx, cy = cell_sizes(g) if g.band_mesh == "structured" else (None, None)
        t, a = [r["t"] for r in h], [r["a"] for r in h]
        rows.append({"case": name, "sequence": seq, "value": val,
                     "band_h": g.band_h, "band_mesh": g.band_mesh,
                     "band_h_across": g.band_h_across, "cell_across": cx, "cell_along": cy,
                     "band_diagonal": g.band_diagonal if g.band_mesh == "structured" else "",
                     "dd_target": cfg.solver.dd_target,
                     "time_scheme": cfg.solver.time_scheme,
                     "steady_speed": s.get("steady_speed"),
                     "window_speed": measure.speed_over(t, a, a0, a1),
                     "cell_window_speed": measure.speed_over(t, a, *CELL_WINDOW),
                     "tearing_energy": s.get("tearing_energy"),
                     "energy_balance_error": s.get("energy_balance_error"),
                     "steps": s.get("steps"), "wall_time_s": s.get("wall_time_s"),
                     "dofs_u": s.get("dofs", {}).get("u")})
    args.out.mkdir(parents=True, exist_ok=True)
    results.write_csv(args.out / "convergence.csv", rows)
    write_study_summary(args.out, {"study": "cutting_convergence", "quick": args.quick,
                                   "paper_speed": PAPER_SPEED, "window": [a0, a1],
                                   "structured_limit": structured_limit(rows),
                                   "cell_limit": cell_fit(rows), "runs": rows})


def cell_fit(rows) -> dict:
    """The plane ``v0 + A h_across + B h_along`` through the speeds over a in [31, 45] of the
    structured squares and rectangles (alternating diagonals) with cells in the fit's range
    (:func:`ngvpf.problems.membrane.cell_plane`), or
    ``limit None`` and why there is none."""
    use = [r for r in rows if r["sequence"] in ("structured", "cells")
           and r["cell_window_speed"] == r["cell_window_speed"]]
    plane = cell_plane([(r["cell_across"], r["cell_along"], r["cell_window_speed"]) for r in use])
    use = [r for r, i in zip(use, plane["inside"]) if i]
    out = plane["fit"]
    if out is None:
        return {"limit": None, "why": plane["why"], "cases": [r["case"] for r in use]}
    print(f"cells: plane through {len(use)} runs, limit {out['limit']:.4g} (A {out['A']:.3g}, "
          f"B {out['B']:.3g}, largest residual {out['max_residual']:.2g})")
    return {**out, "cases": [r["case"] for r in use]}


def structured_limit(rows) -> dict:
    """The structured sequence's mesh limit: Richardson extrapolation of the window speeds of
    its finest three sizes, or, where that is refused (not in the asymptotic range), ``limit``
    ``None`` with the reason; ``lower_estimate``: the finest band's speed if the sequence rises
    at every refinement (``None`` otherwise)."""
    seq = {r["band_h"]: r["window_speed"] for r in rows if r["sequence"] == "structured"}
    if any(h not in seq or seq[h] != seq[h] for h in STRUCTURED_H):
        return {"limit": None, "lower_estimate": None,
                "why": f"not every band h of {STRUCTURED_H} has a window speed"}
    q = [seq[h] for h in STRUCTURED_H]
    out = measure.sequence_limit(STRUCTURED_H, q)
    print(f"structured band sequence {[round(v, 4) for v in q]} at h {list(STRUCTURED_H)}: "
          + (f"limit {out['limit']:.4g}, observed order {out['order']:.2f}, finest "
             f"{100 * out['finest_error']:+.1f} %" if out["limit"] is not None
             else f"no limit ({out['why']})")
          + (f"; rising at every refinement, so the limit is above {q[-1]:.4g}"
             if out["rising"] else ""))
    return out


if __name__ == "__main__":
    main_guard(main)
