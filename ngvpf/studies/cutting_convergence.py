"""Convergence of the steady crack speed of the elastic cutting case (tau = 0, chi = 15,
lambda_pre = 2) in the time step and in the mesh, beside the paper's 5.32 and a paper-like
discretisation (P1, band h = 0.1, fixed dt = 0.04, backward Euler, as in the paper's Appendix).

Sequences (each a cutting run in the shared case store):

* step: BDF2 with the damage change per step ``dd_target`` = 0.2, 0.1, 0.05 on the default
  band;
* mesh: netgen's unstructured band h = 0.5, 0.25, 0.125 at dd_target = 0.1;
* structured: band h = 0.25, 0.177, 0.125, 0.088 (ratio sqrt 2) in structured squares with
  alternating diagonals, run to a = 65; the mean speed over the common window a in [31, 65]
  is extrapolated to h -> 0 (:func:`ngvpf.measure.sequence_limit`) if its finest three are in
  their asymptotic range, else the finest speed is a lower estimate of the limit if the
  sequence rises at every refinement;
* cells: structured bands of rectangles (``band_h_across`` across the crack line, ``band_h``
  along it), run to a = 45: with the squares, over a in [31, 45], they separate the error of
  the cell's width from that of its length, and the plane ``v0 + A h_across + B h_along``
  through the runs with cells in the fit's range (:func:`cell_plane`) gives the limit ``v0``
  (full size only);
* orientation: the structured band with a single diagonal, rising (h = 0.25, 0.125) and
  falling (h = 0.25): the bias of a mesh that is not symmetric in the crack direction;
* paper-like: P1, h = 0.1, dt = 0.04, backward Euler.

Writes ``convergence.csv`` and ``summary.json``: per run the steady speed, the mean speed over
the common window, wall time and steps; the extrapolation of the structured sequence (or why
there is none) and the fit of the cells (``cell_limit``).  The measured sequences are in
``validation/`` and ``docs/validation.md``.
"""
from __future__ import annotations

from pathlib import Path

from .. import measure, results
from ..geometry import band_cell_sizes
from ..progress import LOG
from ._common import Study, add_only_option, only_cases, propagation_of
from .cutting import case_name, cutting

PAPER_SPEED = 5.32
#: structured band sizes (ratio sqrt 2) and the crack length their runs stop at (full size)
STRUCTURED_H = (0.25, 0.177, 0.125, 0.088)
STRUCTURED_A_STOP = 65.0
#: rectangles (band_h along, band_h_across across) and the crack length their runs stop at
RECTANGLES = ((0.25, 0.0625), (0.125, 0.0625), (0.0625, 0.125), (0.177, 0.0625),
              (0.125, 0.088), (0.088, 0.0625), (0.177, 0.1), (0.25, 0.15), (0.25, 0.154))
CELLS_A_STOP = 45.0
#: the window of the cell fit
CELL_WINDOW = (31.0, 45.0)
#: cells that enter the cell fit: at most this size in both directions (0.7 l_f) and at most
#: this aspect ratio; longer cells leave the plane through the others (docs/validation.md)
CELL_FIT_MAX_H = 0.18
CELL_FIT_MAX_ASPECT = 2.0


def in_cell_fit(h_across: float, h_along: float) -> bool:
    """Whether cells ``h_across x h_along`` are in the range of the cell fit."""
    aspect = max(h_across / h_along, h_along / h_across)
    return max(h_across, h_along) <= CELL_FIT_MAX_H and aspect <= CELL_FIT_MAX_ASPECT * (1 + 1e-9)


def cell_plane(cells) -> dict:
    """The plane ``v0 + A h_across + B h_along`` (:func:`ngvpf.measure.linear_limit`) through
    the ``cells`` ``[(h_across, h_along, speed)]`` in the fit's range (:func:`in_cell_fit`).
    Returns ``inside`` (one flag per cell), and ``fit`` with ``why = None``, or ``fit = None``
    and ``why`` the fit was refused."""
    inside = [in_cell_fit(cx, cy) for cx, cy, _ in cells]
    use = [c for c, i in zip(cells, inside) if i]
    try:
        fit = measure.linear_limit([c[0] for c in use], [c[1] for c in use], [c[2] for c in use])
    except ValueError as err:
        return {"inside": inside, "fit": None, "why": str(err)}
    return {"inside": inside, "fit": fit, "why": None}


def window(quick=False) -> tuple[float, float]:
    """The common window of the mean speeds: inside the steady phase of the full-size runs
    (it starts at a = 27-31 on the finest band); the reduced specimen has no steady phase."""
    return (12.0, 20.0) if quick else (31.0, 65.0)


def configs(quick=False) -> dict:
    """Name -> (sequence, value, config); the default run (dd = 0.1) carries the name of the
    other cutting studies' elastic case, so it is computed once."""
    base = case_name(5.0, 0.0, 2.0, quick)
    cases = {}
    for dd in (0.2, 0.1, 0.05):
        name = base if dd == 0.1 else f"{base}_dd{dd:g}"
        solver = None if dd == 0.1 else {"steps": {"dd_target": dd, "dd_max": min(1.0, 2 * dd)}}
        cases[name] = ("step", dd, cutting(tau=0.0, quick=quick, solver=solver))
    for h in (0.5, 0.125) if quick else (0.5, 0.25, 0.125):
        cases[f"{base}_h{h:g}" + ("_free" if h == 0.25 else "")] = (
            "mesh", h, cutting(tau=0.0, band_h=h, band_mesh="free", quick=quick))
    for h, diag in ([(h, "alternating") for h in STRUCTURED_H]
                    + [(0.25, "rising"), (0.125, "rising"), (0.25, "falling")]):
        cfg = cutting(tau=0.0, band_h=h, quick=quick, band_mesh="structured",
                      band_diagonal=diag)
        if not quick:
            cfg = cfg.replace(loading=cfg.loading.replace(a_stop=STRUCTURED_A_STOP))
        name = (f"{base}_h{h:g}_struct" + ("" if diag == "alternating" else f"_{diag}")
                + ("" if quick else f"_a{STRUCTURED_A_STOP:g}"))
        cases[name] = ("structured" if diag == "alternating" else "orientation", h, cfg)
    for h, hx in ([] if quick else RECTANGLES):
        cfg = cutting(tau=0.0, band_h=h, band_mesh="structured", band_h_across=hx)
        cfg = cfg.replace(loading=cfg.loading.replace(a_stop=CELLS_A_STOP))
        cases[f"{base}_h{h:g}x{hx:g}_struct_a{CELLS_A_STOP:g}"] = ("cells", (h, hx), cfg)
    cases[f"{base}_paperlike"] = ("paper", 0.1, cutting(
        tau=0.0, band_h=0.1, band_mesh="free", dt=0.04, quick=quick,
        solver={"scheme": {"time": "euler"}}))
    return cases


def cell_fit(rows) -> dict:
    """The plane through the window speeds over a in [31, 45] of the structured squares and
    rectangles (alternating diagonals) with cells in the fit's range (:func:`cell_plane`), or
    ``limit None`` and why there is none."""
    use = [r for r in rows if r["sequence"] in ("structured", "cells")
           and r["cell_window_speed"] == r["cell_window_speed"]]
    plane = cell_plane([(r["cell_across"], r["cell_along"], r["cell_window_speed"]) for r in use])
    use = [r for r, i in zip(use, plane["inside"]) if i]
    out = plane["fit"]
    if out is None:
        return {"limit": None, "why": plane["why"], "cases": [r["case"] for r in use]}
    LOG.info(f"cells: plane through {len(use)} runs, limit {out['limit']:.4g} (A "
             f"{out['A']:.3g}, B {out['B']:.3g}, largest residual {out['max_residual']:.2g})")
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
    LOG.info(f"structured band sequence {[round(v, 4) for v in q]} at h {list(STRUCTURED_H)}: "
             + (f"limit {out['limit']:.4g}, observed order {out['order']:.2f}, finest "
                f"{100 * out['finest_error']:+.1f} %" if out["limit"] is not None
                else f"no limit ({out['why']})")
             + (f"; rising at every refinement, so the limit is above {q[-1]:.4g}"
                if out["rising"] else ""))
    return out


class CuttingConvergenceStudy(Study):
    name = "cutting_convergence"
    title = "Convergence of the steady crack speed in the time step and the mesh (elastic case)"
    figures = "Section 5.2 (5.32)"
    shared_cases = True

    def add_options(self, p) -> None:
        add_only_option(p)

    def cases(self, quick, options) -> dict:
        return only_cases({k: v[2] for k, v in configs(quick).items()}, options)

    def report(self, out, store, cases, summaries, quick) -> dict:
        rows = []
        a0, a1 = window(quick)
        for name, (seq, val, cfg) in configs(quick).items():
            found = propagation_of(name, summaries, store)
            if found is None:
                continue
            s, h = found
            g = cfg.geometry
            cx, cy = band_cell_sizes(g) if g.band_mesh == "structured" else (None, None)
            t, a = [r["t"] for r in h], [r["a"] for r in h]
            rows.append({"case": name, "sequence": seq, "value": val,
                         "band_h": g.band_h, "band_mesh": g.band_mesh,
                         "band_h_across": g.band_h_across, "cell_across": cx, "cell_along": cy,
                         "band_diagonal": g.band_diagonal if g.band_mesh == "structured" else "",
                         "dd_target": cfg.solver.steps.dd_target,
                         "time_scheme": cfg.solver.scheme.time,
                         "steady_speed": s.get("steady_speed"),
                         "window_speed": measure.speed_over(t, a, a0, a1),
                         "cell_window_speed": measure.speed_over(t, a, *CELL_WINDOW),
                         "tearing_energy": s.get("tearing_energy"),
                         "energy_balance_error": s.get("energy_balance_error"),
                         "steps": s.get("steps"), "wall_time_s": s.get("wall_time_s"),
                         "dofs_u": (s.get("dofs") or {}).get("u")})
        results.write_csv(Path(out) / "convergence.csv", rows)
        return {"paper_speed": PAPER_SPEED, "window": [a0, a1],
                "structured_limit": structured_limit(rows), "cell_limit": cell_fit(rows),
                "runs": rows}


STUDY = CuttingConvergenceStudy()


def table_limits(rows, tau: float) -> dict:
    """What a table of measured speeds (the rows of ``validation/cutting_speeds.csv``: tau,
    band_mesh, band_diagonal, band_h, band_h_across, order_u, a_from, a_to, speed) says about
    the mesh limit of the case ``tau``:

    * ``sequence``: ``[band_h, speed]`` of the P1 structured squares with alternating diagonals
      over a in [31, 65], coarse to fine, and ``reference`` its finest speed;
    * ``extrapolation``: :func:`ngvpf.measure.sequence_limit` of it (``rising``: it rises at
      every refinement, so ``reference`` is a lower estimate of the limit);
    * ``cell_fit``: the plane ``v0 + A h_across + B h_along`` (:func:`cell_plane`) through the
      P1 structured cells over a in [31, 45], with ``runs`` (``[band_h, band_h_across,
      h_across, h_along, speed]``) fitted and ``outside`` (with the offset from the plane
      appended); ``None`` where the cells do not determine it.
    """
    from ..params import MembraneGeometry

    def num(v):
        return None if v in ("", None) else float(v)
    mine = [r for r in rows if float(r["tau"]) == tau and int(r["order_u"]) == 1
            and r["band_mesh"] == "structured" and r["band_diagonal"] == "alternating"]
    seq = sorted(((float(r["band_h"]), float(r["speed"])) for r in mine
                  if num(r["band_h_across"]) is None and float(r["a_to"]) == 65.0),
                 reverse=True)
    out = {"tau": tau, "sequence": [list(p) for p in seq],
           "reference": seq[-1][1] if seq else None,
           "extrapolation": measure.sequence_limit(*zip(*seq)) if len(seq) >= 3 else None}
    table = []
    for r in mine:
        if float(r["a_to"]) != CELL_WINDOW[1]:
            continue
        h, hx = float(r["band_h"]), num(r["band_h_across"])
        cx, cy = band_cell_sizes(MembraneGeometry(band_h=h, band_h_across=hx,
                                                  band_mesh="structured"))
        table.append([h, hx, cx, cy, float(r["speed"])])
    plane = cell_plane([t[2:] for t in table])
    fit = plane["fit"]
    if fit is None:
        out["cell_fit"] = None
        return out
    outside = [t for t, i in zip(table, plane["inside"]) if not i]
    for t in outside:
        t.append(t[4] - (fit["limit"] + fit["A"] * t[2] + fit["B"] * t[3]))
    out["cell_fit"] = {**fit, "runs": [t for t, i in zip(table, plane["inside"]) if i],
                       "outside": outside, "window": list(CELL_WINDOW)}
    return out
