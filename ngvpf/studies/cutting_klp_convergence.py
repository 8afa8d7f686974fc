"""Beyond the paper: convergence of the steady crack speed of one KLP cutting case in the time
step and the mesh, beside the neo-Hookean material of the same linearisation.

The case is the default of ``ngvpf study cutting_klp`` (VHB 4910, lambda_pre = 2.5, chi = 15,
tau = 0.1; :func:`ngvpf.studies.cutting_klp.cutting_klp`).  For each material two sequences,
each measured by the mean speed over the window a in [40, 60], inside the steady phase of the
full-size runs (a in [37, 77] for VHB 4910):

* step: the damage change per step ``dd_target`` = 0.2, 0.1, 0.05 on the default band;
* mesh: the default cell (0.25 along x 0.154 across the crack line, alternating diagonals)
  and the cells sqrt(2) coarser and finer in both directions, at ``dd_target`` = 0.1; the size
  of a member is the geometric mean of its cell's sides (:func:`ngvpf.geometry.band_cell_sizes`).

The default run is the study ``cutting_klp``'s own (the shared case store, run to a = 95); the
others stop at a = 60.  Each sequence is extrapolated by :func:`ngvpf.measure.sequence_limit`
(its observed order), or the reason there is no limit is given.  Writes
``convergence_klp.csv`` and ``summary.json`` (docs/materials.md).
"""
from __future__ import annotations

import math
from pathlib import Path

from .. import measure, results
from ..geometry import band_cell_sizes
from ..progress import LOG
from ._common import Study, add_only_option, only_cases, propagation_of
from .cutting_klp import case_name, cutting_klp

LAMBDA_PRE = 2.5
#: the damage change per step of the step sequence (0.1 is the default)
DD_TARGETS = (0.2, 0.1, 0.05)
#: the cells of the mesh sequence, (band_h along, band_h_across) coarse to fine: 9, 13 and 19
#: columns across the band width 2 (0.222, 0.154, 0.105; a band_h_across is rounded up to a
#: whole count of columns) and 0.353, 0.25, 0.176 along, i.e. the default cell scaled by 1.43
#: and 1/1.44
CELLS = ((0.3536, 0.225), (0.25, 0.154), (0.1768, 0.1053))
DEFAULT_CELL = CELLS[1]
#: the window of the mean speed, and where the runs other than the default stop
WINDOW = (40.0, 60.0)
A_STOP = 60.0
#: the reduced specimen's window (it has no steady phase) and stop
QUICK_WINDOW = (12.0, 20.0)


def window(quick: bool = False) -> tuple[float, float]:
    return QUICK_WINDOW if quick else WINDOW


def members(quick: bool = False) -> list:
    """The members of the sequences, ``(name, material, sequence, value, config)``; the
    default of each material is in both of its sequences and carries the name of its case in
    the study ``cutting_klp`` (in the quick form: the structured default cell on the reduced
    specimen, whose own band is netgen's)."""
    out = []
    for material, klp in (("klp", True), ("neohooke", False)):
        base = case_name(material, LAMBDA_PRE, quick)
        default = cutting_klp(LAMBDA_PRE, klp=klp, quick=quick)
        stop = default.loading.replace(a_stop=QUICK_WINDOW[1] if quick else A_STOP)
        for dd in DD_TARGETS:
            cfg = _cells(default, *DEFAULT_CELL) if quick else default
            name = base + ("_struct" if quick else "")
            if dd != 0.1:
                cfg = cfg.replace(solver=cfg.solver.changed(
                    steps={"dd_target": dd, "dd_max": min(1.0, 2 * dd)}), loading=stop)
                name += f"_dd{dd:g}" + ("" if quick else f"_a{A_STOP:g}")
            out.append((name, material, "step", dd, cfg))
        for h, hx in CELLS:
            if (h, hx) == DEFAULT_CELL:
                cfg = _cells(default, h, hx) if quick else default
                name = base + ("_struct" if quick else "")
            else:
                cfg = _cells(default, h, hx).replace(loading=stop)
                name = f"{base}_h{h:g}x{hx:g}" + ("" if quick else f"_a{A_STOP:g}")
            out.append((name, material, "mesh", _size(cfg), cfg))
    return out


def _cells(cfg, h, hx):
    return cfg.replace(geometry=cfg.geometry.replace(band_h=h, band_h_across=hx,
                                                     band_mesh="structured",
                                                     band_diagonal="alternating"))


def _size(cfg) -> float:
    """The geometric mean of the band cell's sides."""
    cx, cy = band_cell_sizes(cfg.geometry)
    return math.sqrt(cx * cy)


def sequence(rows, material: str, seq: str) -> dict:
    """:func:`ngvpf.measure.sequence_limit` of one material's sequence ``seq`` (coarse to
    fine), with its members, or ``limit None`` and why not."""
    mine = sorted((r for r in rows if r["material"] == material and r["sequence"] == seq),
                  key=lambda r: -r["value"])
    sizes = [r["value"] for r in mine]
    speeds = [r["window_speed"] for r in mine]
    out = {"material": material, "sequence": seq, "sizes": sizes, "speeds": speeds}
    if len(mine) < 3 or not all(math.isfinite(v) for v in speeds):
        return {**out, "limit": None, "why": "not every member has a window speed"}
    lim = measure.sequence_limit(sizes, speeds)
    LOG.info(f"{material} {seq}: {[round(v, 4) for v in speeds]} at {[round(h, 4) for h in sizes]}"
             + (f": limit {lim['limit']:.4g}, observed order {lim['order']:.2f}"
                if lim.get("limit") is not None else f": no limit ({lim['why']})"))
    return {**out, **lim}


def speed_ratio(rows, seq: str) -> list:
    """``[[value, v_klp / v_neohooke]]`` of the sequence ``seq``, coarse to fine, where both
    materials have a run of that value."""
    by = {(r["material"], r["value"]): r["window_speed"] for r in rows if r["sequence"] == seq}
    return [[v, by["klp", v] / by["neohooke", v]]
            for m, v in sorted(by, key=lambda k: -k[1]) if m == "klp" and ("neohooke", v) in by]


class CuttingKLPConvergenceStudy(Study):
    name = "cutting_klp_convergence"
    title = ("Convergence of the steady crack speed of VHB 4910 (KLP) in the time step and the "
             "mesh, beside the neo-Hookean material")
    figures = "(not of the paper)"
    shared_cases = True

    def add_options(self, p) -> None:
        add_only_option(p)

    def cases(self, quick, options) -> dict:
        return only_cases({m[0]: m[4] for m in members(quick)}, options)

    def report(self, out, store, cases, summaries, quick) -> dict:
        a0, a1 = window(quick)
        rows = []
        for name, material, seq, val, cfg in members(quick):
            found = propagation_of(name, summaries, store)
            if found is None:
                continue
            s, h = found
            cx, cy = band_cell_sizes(cfg.geometry)
            ph = cfg.physical
            v = measure.speed_over([r["t"] for r in h], [r["a"] for r in h], a0, a1)
            rows.append({"case": name, "material": material, "sequence": seq, "value": val,
                         "cell_across": cx, "cell_along": cy,
                         "dd_target": cfg.solver.steps.dd_target,
                         "window_speed": v,
                         "window_speed_mm_s": v * ph.scale("speed") * 1e3,
                         "steady_speed": s.get("steady_speed"),
                         "tearing_energy": s.get("tearing_energy"),
                         "energy_balance_error": s.get("energy_balance_error"),
                         "steps": s.get("steps"), "wall_time_s": s.get("wall_time_s"),
                         "dofs_u": (s.get("dofs") or {}).get("u"), "status": s.get("status")})
        results.write_csv(Path(out) / "convergence_klp.csv", rows)
        seqs = [sequence(rows, m, q) for m in ("klp", "neohooke") for q in ("step", "mesh")]
        return {"lambda_pre": LAMBDA_PRE, "window": [a0, a1], "sequences": seqs,
                "speed_ratio_klp_neohooke": {q: speed_ratio(rows, q) for q in ("step", "mesh")},
                "runs": rows}


STUDY = CuttingKLPConvergenceStudy()
