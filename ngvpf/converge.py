"""Convergence of a run's measured value in the mesh and in the time step: ``ngvpf converge``.

From a run configuration (the *base*), sequences of runs refined by a constant ratio ``r``:

* ``mesh``: the band's cells divided by ``r**k`` (``geometry.band_h`` and, where it is set,
  ``geometry.band_h_across``), ``k = 0 .. levels-1``;
* ``step``: the step's bound divided by ``r**k``: the damage change per step ``dd_target``
  (with ``dd_max = min(1, 2 dd_target)``) and, in a pre-notched run, the stretch per step
  ``loading.dlam_max``; in a run with a fixed step (``dt0 = dt_max``), that step.

The value of a run: the mean crack speed over a window of crack lengths for a cutting run
(:func:`ngvpf.measure.speed_over`; the same window for every member: ``window`` or the base
run's steady phase), the peak nominal stress for a pre-notched run.  Each sequence is judged by
:func:`assess`: Richardson extrapolation of its finest three members, its observed order and
the error bar of the limit, or the reason it is not in its asymptotic range, in which case no
limit is given.  Writes ``converge.csv`` (one row per run) and ``converge.json``.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from . import measure, results
from .params import CuttingRun, ParameterError, PrenotchedRun
from .progress import LOG
from .sweep import run_many

#: the safety factor of the grid convergence index of Roache for three or more members
SAFETY_FACTOR = 1.25
#: the observed orders a sequence in its asymptotic range can have: the discretisations here
#: are of order 1 to 3 (first order in the cell width at the crack, BDF2 in time, P2/P3
#: displacements); an order outside is a sequence whose differences are not yet those of a
#: power of h
ORDER_RANGE = (0.5, 4.0)
#: with four or more members the orders of the last two triples must agree within this
ORDER_AGREEMENT = 0.25
SEQUENCES = ("mesh", "step")


def assess(sizes: Sequence[float], values: Sequence[float]) -> dict:
    """What a refinement sequence (``sizes`` falling by a constant ratio ``r``, at least three
    members) says about its limit.

    Richardson extrapolation of the finest three, ``q = q0 + C h^p``
    (:func:`ngvpf.measure.richardson`), is accepted when the sequence is in its asymptotic
    range: the differences keep their sign and shrink, the observed order ``p`` is in
    :data:`ORDER_RANGE`, and with four or more members the order of the coarser triple agrees
    with it within :data:`ORDER_AGREEMENT` (relative).  Then ``limit`` is ``q0``, and
    ``error_bar`` the grid convergence index of the finest member,
    ``U = Fs |q_n - q_(n-1)| / (r^p - 1)`` with ``Fs`` = :data:`SAFETY_FACTOR` (Roache), an
    estimate of ``|q_n - q_exact|`` that bounds it in most studies; ``finest_error`` is
    ``q_n/q0 - 1``.  Otherwise ``limit`` is ``None`` and ``why`` says why.  ``orders``: the
    observed order of every triple that has one."""
    h = [float(v) for v in sizes]
    q = [float(v) for v in values]
    out = {"sizes": h, "values": q, "limit": None, "error_bar": None, "orders": []}
    if len(h) < 3 or len(h) != len(q):
        return {**out, "why": "fewer than three members"}
    if not all(math.isfinite(v) for v in q):
        return {**out, "why": "a member has no value"}
    orders = []
    for i in range(len(h) - 2):
        try:
            orders.append(measure.richardson(h[i:i + 3], q[i:i + 3])["order"])
        except ValueError:
            orders.append(None)
    out["orders"] = orders
    try:
        fit = measure.richardson(h[-3:], q[-3:])
    except ValueError as err:
        return {**out, "why": f"not in the asymptotic range: {err}"}
    p = fit["order"]
    lo, hi = ORDER_RANGE
    if not lo <= p <= hi:
        return {**out, "why": f"not in the asymptotic range: observed order {p:.2f} outside "
                              f"[{lo:g}, {hi:g}]"}
    if len(orders) >= 2:
        prev = orders[-2]
        if prev is None or abs(prev - p) > ORDER_AGREEMENT * p:
            return {**out, "why": "not in the asymptotic range: the observed orders of the "
                                  "last two triples are "
                                  + ", ".join("-" if o is None else f"{o:.2f}"
                                              for o in orders[-2:])}
    r = h[-2] / h[-1]
    bar = SAFETY_FACTOR * abs(q[-1] - q[-2]) / (r ** p - 1.0)
    return {**out, "limit": fit["limit"], "order": p, "finest_error": fit["finest_error"],
            "error_bar": bar, "relative_error_bar": bar / abs(fit["limit"]), "why": None}


def refined(cfg: CuttingRun | PrenotchedRun, sequence: str,
            factor: float) -> CuttingRun | PrenotchedRun:
    """``cfg`` with its mesh (``sequence = "mesh"``) or its step (``"step"``) refined by
    ``factor`` (> 1 finer)."""
    if sequence == "mesh":
        g = cfg.geometry
        hx = None if g.band_h_across is None else g.band_h_across / factor
        return cfg.replace(geometry=g.replace(band_h=g.band_h / factor, band_h_across=hx))
    if sequence != "step":
        raise ParameterError(f"converge: sequence {sequence!r} is not one of {SEQUENCES}")
    st = cfg.solver.steps
    if st.dt0 == st.dt_max and st.dd_target >= 1.0:        # a fixed step
        steps = {"dt0": st.dt0 / factor, "dt_max": st.dt_max / factor}
    else:
        dd = st.dd_target / factor
        steps = {"dd_target": dd, "dd_max": min(1.0, 2.0 * dd)}
    out = cfg.replace(solver=cfg.solver.changed(steps=steps))
    if isinstance(cfg, PrenotchedRun):
        out = out.replace(loading=cfg.loading.replace(dlam_max=cfg.loading.dlam_max / factor))
    return out


def members(base, sequences: Sequence[str] = SEQUENCES, levels: int = 3,
            ratio: float = 2.0) -> list:
    """``(name, sequence, k, size, config)`` of every run: the base (``k = 0``, name
    ``base``) heads each sequence; ``size`` is the member's size relative to the base's:
    ``ratio**-k`` for the step, the ratio of the cells (:func:`_cell`) for the mesh."""
    if not isinstance(base, CuttingRun | PrenotchedRun):
        raise ParameterError(f"converge: a {base.kind} run has no sequence here; cutting and "
                             f"pre-notched runs have")
    if not 3 <= levels <= 6:
        raise ParameterError(f"converge: levels = {levels} must be in [3, 6]")
    if not 1.2 <= ratio <= 4.0:
        raise ParameterError(f"converge: ratio = {ratio:g} must be in [1.2, 4]")
    bad = [s for s in sequences if s not in SEQUENCES]
    if bad or not sequences:
        raise ParameterError(f"converge: sequences {list(sequences)} must be among {SEQUENCES}")
    out = []
    for seq in sequences:
        for k in range(levels):
            cfg = base if k == 0 else refined(base, seq, ratio ** k)
            size = (_cell(cfg) / _cell(base)) if seq == "mesh" else ratio ** -k
            out.append(("base" if k == 0 else f"{seq}_{k}", seq, k, size, cfg))
    return out


def _cell(cfg) -> float:
    """The size of the band's cells: the geometric mean of the sides of a structured band's
    cells (:func:`ngvpf.geometry.band_cell_sizes`: the counts of cells are whole numbers),
    netgen's ``band_h`` otherwise."""
    g = cfg.geometry
    if g.band_mesh != "structured":
        return g.band_h
    from .geometry import band_cell_sizes
    cx, cy = band_cell_sizes(g)
    return math.sqrt(cx * cy)


def value_of(cfg, summary: dict, run_dir: Path, window) -> float:
    """The measured value of one run: the mean speed over ``window`` (cutting) or the peak
    nominal stress (pre-notched; only once the stress has fallen past it); ``nan`` where the
    run has none."""
    if summary.get("status") != "ok":
        return math.nan
    if isinstance(cfg, PrenotchedRun):
        v = summary.get("peak_stress")
        return math.nan if v is None or not summary.get("past_peak") else float(v)
    h = [r for r in results.read_csv(Path(run_dir) / "history.csv")
         if r["phase"] == "propagation"]
    return measure.speed_over([r["t"] for r in h], [r["a"] for r in h], *window)


def converge(base, out: Path, *, sequences: Sequence[str] = SEQUENCES, levels: int = 3,
             ratio: float = 2.0, window: tuple[float, float] | None = None,
             **run_options) -> dict:
    """Run the sequences of ``base`` (:func:`members`) into ``out`` through
    :func:`ngvpf.sweep.run_many` (``run_options``: ``jobs`` and the like), measure every run
    (:func:`value_of`) and judge each sequence (:func:`assess`); writes ``converge.csv`` and
    ``converge.json`` and returns the latter's content."""
    out = Path(out)
    runs = members(base, sequences, levels, ratio)
    if window is not None and not isinstance(base, CuttingRun):
        raise ParameterError("converge: a window of crack lengths applies to cutting runs; a "
                             "pre-notched run is measured by its peak stress")
    if window is not None and not (len(window) == 2 and 0 <= window[0] < window[1]):
        raise ParameterError(f"converge: window {window} must be two crack lengths a0 < a1")
    if window is not None and isinstance(base, CuttingRun) and window[1] > base.loading.a_stop:
        raise ParameterError(f"converge: window {window} ends beyond loading.a_stop = "
                             f"{base.loading.a_stop:g}")
    cases = {name: cfg for name, _, _, _, cfg in runs}
    summaries = run_many(cases, out, **run_options)
    quantity = "peak_stress" if isinstance(base, PrenotchedRun) else "window_speed"
    if isinstance(base, CuttingRun) and window is None:
        steady = ((summaries.get("base") or {}).get("phases") or {}).get("steady")
        if not steady:
            raise ParameterError("converge: the base run found no steady phase to measure "
                                 "the speed over; give the window (--window A0:A1)")
        window = (float(steady[0]), float(steady[1]))
    rows = []
    for name, seq, k, size, cfg in runs:
        s = summaries.get(name, {})
        rows.append({"run": name, "sequence": seq, "k": k, "size": size,
                     quantity: value_of(cfg, s, out / name, window), "status": s.get("status"),
                     "steps": s.get("steps"), "wall_time_s": s.get("wall_time_s"),
                     "dofs_u": (s.get("dofs") or {}).get("u")})
    results.write_csv(out / "converge.csv", rows)
    judged = {}
    for seq in sequences:
        mine = [r for r in rows if r["sequence"] == seq]
        judged[seq] = assess([r["size"] for r in mine], [r[quantity] for r in mine])
        j = judged[seq]
        LOG.info(f"converge {seq}: {quantity} " + ", ".join(f"{v:.6g}" for v in j["values"])
                 + (f"; limit {j['limit']:.6g} +- {j['error_bar']:.2g} "
                    f"({100 * j['relative_error_bar']:.2f} %), observed order {j['order']:.2f}, "
                    f"base {100 * (j['values'][0] / j['limit'] - 1):+.2f} %"
                    if j["limit"] is not None else f"; no limit: {j['why']}"))
    summary = {"quantity": quantity, "window": None if window is None else list(window),
               "levels": levels, "ratio": ratio, "kind": base.kind,
               "sequences": judged, "runs": rows}
    results.write_json(out / "converge.json", summary)
    return summary
