"""The measured reference data of ``validation/``: the tables are the stored runs, and what
``docs/validation.md`` says of them follows from the tables.

A reference run takes hours (the viscous structured band h 0.088: 8071 s on one thread), so
each run that a table entry rests on keeps its ``config.json``, ``summary.json`` and
``crack.csv`` (t, a of the propagation phase) in ``validation/reference_runs/<run>/``.  An
entry's speed must be the mean speed over its window of that history, for the configuration
that produced it, and every stored run must back an entry.
"""
import json
from pathlib import Path

import numpy as np
import pytest

from ngvpf import results
from ngvpf.measure import speed_over
from ngvpf.params import run_from_dict
from ngvpf.studies.cutting_convergence import table_limits

ROOT = Path(__file__).resolve().parents[1] / "validation"
RUNS = sorted(p for p in (ROOT / "reference_runs").iterdir() if p.is_dir())
TABLE = results.read_csv(ROOT / "cutting_speeds.csv")


def _entry(tau, mesh, diag, h, across=None, order=1, a_to=65.0):
    hits = [r for r in TABLE if r["tau"] == tau and r["band_mesh"] == mesh
            and (r["band_diagonal"] or None) == diag and r["band_h"] == h
            and (r["band_h_across"] if r["band_h_across"] != "" else None) == across
            and r["order_u"] == order and r["a_to"] == a_to]
    assert len(hits) == 1, (tau, mesh, diag, h, across, order, a_to)
    return hits[0]


def test_reference_runs_are_stored():
    # at least the viscous reference (structured h 0.088); an empty store would make the
    # tests below vacuous
    assert any(p.name == "lam2_beta5_tau0.1_h0.088_struct_a65" for p in RUNS)
    named = {r["run"] for r in TABLE if r["run"]}
    assert named == {p.name for p in RUNS}, "every stored run backs an entry and vice versa"


@pytest.mark.parametrize("run", RUNS, ids=lambda p: p.name)
def test_table_speeds_are_the_stored_runs(run):
    cfg = run_from_dict(json.loads((run / "config.json").read_text()))
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "ok"
    rows = results.read_csv(run / "crack.csv")
    t, a = [r["t"] for r in rows], [r["a"] for r in rows]
    entries = [r for r in TABLE if r["run"] == run.name]
    assert entries
    g = cfg.geometry
    for e in entries:
        # the entry describes the run's configuration
        assert (e["tau"], e["band_mesh"], e["band_h"], e["order_u"]) == (
            cfg.material.tau, g.band_mesh, g.band_h, cfg.discretisation.order_u)
        # the table gives 4 decimals
        assert e["speed"] == pytest.approx(speed_over(t, a, e["a_from"], e["a_to"]), abs=5e-5)


def test_square_sequences_rise_at_every_refinement():
    """The structured squares with alternating diagonals rise at every refinement in both
    cases, so the finest band is a lower estimate of the limit; the elastic steps (0.356,
    0.101, 0.136) do not shrink and give no extrapolation, the viscous finest three (2.4553,
    2.4774, 2.4909) extrapolate to 2.512 at the observed order 1.4."""
    el, vi = table_limits(TABLE, 0.0), table_limits(TABLE, 0.1)
    assert [h for h, _ in el["sequence"]] == [0.25, 0.177, 0.125, 0.088]
    for lim in (el, vi):
        v = [s for _, s in lim["sequence"]]
        assert v == sorted(v) and lim["extrapolation"]["rising"]
    assert el["reference"] == 5.1619 and vi["reference"] == 2.4909
    assert el["extrapolation"]["limit"] is None
    assert "does not converge" in el["extrapolation"]["why"]
    assert vi["extrapolation"]["limit"] == pytest.approx(2.5121, abs=1e-4)
    assert vi["extrapolation"]["order"] == pytest.approx(1.42, abs=0.01)


def test_cell_plane_gives_the_documented_limits():
    """Squares and rectangles together: the plane v0 + A h_across + B h_along through the
    cells up to 0.18 with aspect ratios up to 2 (finer across: faster; finer along:
    slower)."""
    fit = table_limits(TABLE, 0.0)["cell_fit"]
    assert [r[:2] for r in fit["runs"]] == [[0.177, None], [0.125, None], [0.088, None],
                                            [0.125, 0.0625], [0.0625, 0.125], [0.125, 0.088],
                                            [0.088, 0.0625], [0.177, 0.1]]
    # left out: the h 0.25 squares and the cells longer than 0.18, of which only the longest
    # (aspect 2.8 and 4) leave the plane by more than 0.3; the default's 0.25 x 0.154 and
    # 0.25 x 0.15 lie on it to 1 %
    assert [r[:2] for r in fit["outside"]] == [[0.25, None], [0.25, 0.0625], [0.177, 0.0625],
                                               [0.25, 0.15], [0.25, 0.154]]
    assert all(r[-1] > 0.3 for r in fit["outside"][1:3])
    assert all(abs(r[-1]) < 0.06 for r in fit["outside"][3:])
    assert fit["A"] < 0.0 < fit["B"]
    assert fit["limit"] == pytest.approx(5.5063, abs=1e-4)
    # the plane holds to about 1.6 % of the speed (largest residual 0.086), and leaving out
    # any one run moves the limit by at most 2.0 %
    assert fit["max_residual"] < 0.09
    assert max(abs(v / fit["limit"] - 1.0) for v in fit["loo_limits"]) < 0.03
    vf = table_limits(TABLE, 0.1)["cell_fit"]
    assert [r[:2] for r in vf["runs"]] == [[0.177, None], [0.125, None], [0.088, None],
                                           [0.125, 0.0625], [0.0625, 0.125]]
    assert vf["A"] < 0.0 < vf["B"] and vf["limit"] == pytest.approx(2.5550, abs=1e-4)
    # five runs for three coefficients: residuals up to 0.0086 (0.35 %); leaving out any one
    # run moves the limit by at most 0.64 %
    assert vf["max_residual"] < 0.01 and None not in vf["loo_limits"]
    assert max(abs(v / vf["limit"] - 1.0) for v in vf["loo_limits"]) < 0.01


def test_the_default_band_and_p2_against_the_estimated_limits():
    """The figures of docs/validation.md: the default band (rectangles 0.25 along x 0.154
    across) is -1.2 % (elastic) and +0.6 % (viscous) from the estimated limits, netgen's band
    h 0.25 -21.4 % and -9.5 %, and P2 displacements on it -7.8 % and -4.9 % (-7.6 % and -4.4 %
    at h 0.177)."""
    lim = {tau: table_limits(TABLE, tau)["cell_fit"]["limit"] for tau in (0.0, 0.1)}
    cases = [((0.0, "structured", "alternating", 0.25, 0.154, 1, 45.0), -0.012),
             ((0.1, "structured", "alternating", 0.25, 0.154, 1, 45.0), +0.006),
             ((0.0, "free", None, 0.25, None, 1, 65.0), -0.214),
             ((0.1, "free", None, 0.25, None, 1, 65.0), -0.095),
             ((0.0, "free", None, 0.25, None, 2, 45.0), -0.078),
             ((0.1, "free", None, 0.25, None, 2, 45.0), -0.049),
             ((0.0, "free", None, 0.177, None, 2, 45.0), -0.076),
             ((0.1, "free", None, 0.177, None, 2, 45.0), -0.044)]
    for key, off in cases:
        assert _entry(*key)["speed"] / lim[key[0]] - 1.0 == pytest.approx(off, abs=1e-3), key
    # a single diagonal biases the crack: rising runs fast, falling arrests (speed 0)
    assert _entry(0.0, "structured", "falling", 0.25)["speed"] == 0.0
    assert _entry(0.0, "structured", "rising", 0.25)["speed"] > 5.0


def test_prenotched_mesh_sequence():
    """The peak stress of the pre-notched runs (reduced specimen, tau = 100) falls with the
    band: at lambdadot = 0.1 it is 7.2 % above the finest band measured at band h 0.25."""
    rows = [r for r in results.read_csv(ROOT / "prenotched_mesh.csv") if r["lambdadot"] == 0.1]
    peaks = [r["peak_stress"] for r in sorted(rows, key=lambda r: -r["band_h"])]
    assert peaks == sorted(peaks, reverse=True)
    assert peaks[0] / peaks[-1] - 1.0 == pytest.approx(0.072, abs=1e-3)


def test_prenotched_peak_with_displacements_of_higher_order():
    """At lambdadot = 0.1 (reduced specimen, tau = 100) P2 and P3 on the default band put the
    peak stress below P1's finest band, P3 below P2, and refining P2's band moves it less than
    raising its order (``validation/prenotched_order.csv``); every run is past its peak
    (``last_over_peak`` below 0.95: the peak is final) and docs/validation.md quotes them."""
    rows = results.read_csv(ROOT / "prenotched_order.csv")
    peak = {(r["order_u"], r["band_h"], r["dlam_max"]): r["peak_stress"] for r in rows}
    assert all(r["last_over_peak"] < 0.95 for r in rows)
    p1_finest = min(r["peak_stress"] for r in results.read_csv(ROOT / "prenotched_mesh.csv")
                    if r["lambdadot"] == 0.1)
    # the P1 row at the reduced preset's step is prenotched_mesh.csv's (the same run)
    p1_mesh = {r["band_h"]: r["peak_stress"] for r in
               results.read_csv(ROOT / "prenotched_mesh.csv") if r["lambdadot"] == 0.1}
    assert peak[(1, 0.25, 0.01)] == p1_mesh[0.25]
    p2, p2_fine, p3 = peak[(2, 0.25, 0.01)], peak[(2, 0.177, 0.01)], peak[(3, 0.25, 0.01)]
    assert p3 < p2_fine < p2 < 0.99 * p1_finest
    assert p2 - p3 > 2.0 * (p2 - p2_fine)
    # the stretch step moves P1's peak by 0.1 %, far less than the order
    assert abs(peak[(1, 0.25, 0.005)] / peak[(1, 0.25, 0.01)] - 1.0) < 2e-3
    text = (ROOT.parent / "docs" / "validation.md").read_text()
    for value in (p2, p2_fine, p3, peak[(1, 0.25, 0.01)], p1_finest):
        assert f"{value:.3f}" in text, value


ORDER_RUNS = sorted(p for p in (ROOT / "order_runs").iterdir() if p.is_dir())
ORDER = results.read_csv(ROOT / "cutting_order_reduced.csv")


def _order_row(run: Path) -> dict:
    """The row of ``validation/cutting_order_reduced.csv`` that the stored run gives: the mean
    speed over a in [13, 19] and, over the same advance, the stored energy released and its
    parts per unit crack length."""
    cfg = run_from_dict(json.loads((run / "config.json").read_text()))
    s = json.loads((run / "summary.json").read_text())
    st = results.read_csv(run / "steps.csv")
    t = np.array([r["t"] for r in st])
    a = np.maximum.accumulate([r["a"] for r in st])

    def per_length(key):
        v = np.array([r[key] for r in st])
        return float(np.interp(19.0, a, v) - np.interp(13.0, a, v)) / 6.0

    return {"order_u": cfg.discretisation.order_u, "band_h": cfg.geometry.band_h,
            "band_h_across": cfg.geometry.band_h_across, "crack_lips": cfg.discretisation.lips,
            "u_dofs": s["dofs"]["u"], "d_dofs": s["dofs"]["d"], "steps": s["steps"],
            "speed_13_19": speed_over(t, a, 13.0, 19.0),
            "released_per_length": -per_length("E_stored"),
            "fracture_per_length": per_length("E_frac"),
            "damage_viscosity_per_length": per_length("D_d"),
            "lips_per_length": per_length("D_lips"),
            "snap_per_length": per_length("D_snap"),
            "energy_balance_error": s["energy_balance_error"], "status": s["status"]}


@pytest.mark.parametrize("run", ORDER_RUNS, ids=lambda p: p.name)
def test_the_order_table_is_its_stored_runs(run):
    """Each row of ``cutting_order_reduced.csv`` is what its stored run gives, to the digits
    the table keeps (4 for the speed and the balance, 3 for the energies per length); every
    run ended ok, and the released energy per length is its parts' sum to 1 % (the balance of
    each run is below 1 %)."""
    m = _order_row(run)
    assert m["status"] == "ok"
    row = next(r for r in ORDER if (r["order_u"], r["band_h"], r["crack_lips"])
               == (m["order_u"], m["band_h"], m["crack_lips"]))
    for key, value in row.items():
        if isinstance(value, str) or key in ("u_dofs", "d_dofs", "steps"):
            assert value == m[key], key
        else:
            assert value == pytest.approx(m[key], abs=5e-4 if key in (
                "speed_13_19", "energy_balance_error", "band_h", "band_h_across") else 5e-3), key
    parts = sum(m[k] for k in ("fracture_per_length", "damage_viscosity_per_length",
                               "lips_per_length", "snap_per_length"))
    assert parts == pytest.approx(m["released_per_length"], rel=1e-2)


def test_the_orders_bracket_the_reduced_speed():
    """What docs/validation.md says of ``cutting_order_reduced.csv``: P1 (bonded) and P2 (open)
    rise at every refinement and P3 (open) falls, so that the finest P2 and P3 runs bound the
    mesh limit from below and above, and every other run's speed lies below the upper bound;
    the lips' dissipation per unit length falls with the band at an observed order of 1.5 or
    more at P2 and P3; the released energy per unit length is the same in every run to
    0.5 % (it is set by the pre-stretch)."""
    seq = {}
    for r in sorted(ORDER, key=lambda r: -r["band_h"]):
        seq.setdefault(r["order_u"], []).append(r)
    speeds = {o: [r["speed_13_19"] for r in rows] for o, rows in seq.items()}
    assert len(speeds[1]) >= 4 and len(speeds[2]) >= 2 and len(speeds[3]) >= 2
    assert speeds[1] == sorted(speeds[1]) and speeds[2] == sorted(speeds[2])
    assert speeds[3] == sorted(speeds[3], reverse=True)
    low, high = speeds[2][-1], speeds[3][-1]
    assert low < high and all(v < high for v in speeds[1] + speeds[2])
    for o in (2, 3):
        h = [r["band_h"] for r in seq[o]]
        lips = [r["lips_per_length"] for r in seq[o]]
        order = np.log(lips[0] / lips[1]) / np.log(h[0] / h[1])
        assert order > 1.5, (o, order)
    released = [r["released_per_length"] for r in ORDER]
    assert max(released) / min(released) - 1.0 < 5e-3
    for v in (low, high, *speeds[1], speeds[3][0]):
        assert f"{v:.3f}" in DOCS, v


GRID = results.read_csv(ROOT / "grid_tau_beta.csv")
DOCS = (ROOT.parent / "docs" / "validation.md").read_text()


def test_the_grid_table_of_the_docs_is_the_data():
    """The speed table of the (beta, tau) grid in docs/validation.md is grid_tau_beta.csv
    rounded to the 3 decimals it shows; the elastic speed is the one quoted."""
    speed = {(r["beta"], r["tau"]): r["steady_speed"] for r in GRID}
    taus = sorted({t for _, t in speed if t > 0})
    for beta in sorted({b for b, t in speed if t > 0}):
        line = next(ln for ln in DOCS.splitlines() if ln.startswith(f"| beta = {beta:g} |"))
        shown = [float(c) for c in line.strip("|").split("|")[1:]]
        assert shown == [round(speed[(beta, t)], 3) for t in taus], beta
    assert f"runs at {speed[(5.0, 0.0)]:.3f}" in DOCS


def test_what_the_docs_say_of_the_grid():
    """The claims of docs/validation.md on the grid: the speed falls with tau and with beta,
    Gamma is eq. (25) within 1 % with balance errors below 1 %, and against the speed Gamma_f
    rises and Gamma_v falls (an affine law above speed 0.9)."""
    import numpy as np
    assert all(r["status"] == "ok" and r["a_final"] > 90 for r in GRID)
    speed = {(r["beta"], r["tau"]): r["steady_speed"] for r in GRID}
    betas = sorted({b for b, t in speed if t > 0})
    taus = sorted({t for _, t in speed if t > 0})
    for b in betas:
        row = [speed[(b, t)] for t in taus]
        assert row == sorted(row, reverse=True) and row[0] < speed[(5.0, 0.0)], b
    for t in taus:
        col = [speed[(b, t)] for b in betas]
        assert col == sorted(col, reverse=True), t
    for r in GRID:
        assert abs(r["tearing_energy"] / r["tearing_energy_analytic"] - 1) < 0.01, r["case"]
        assert r["energy_balance_error"] < 0.01, r["case"]
    v = np.array([r["steady_speed"] for r in GRID])
    gf = np.array([r["tearing_energy_fracture"] for r in GRID])
    gv = np.array([r["tearing_energy_viscous"] for r in GRID])
    assert np.corrcoef(v, gf)[0, 1] > 0.99 and np.corrcoef(v, gv)[0, 1] < -0.99
    fast = v > 0.9
    slope, intercept = np.polyfit(v[fast], gf[fast], 1)
    # the docs quote 8.3 + 6.8 v within 2.0 (one decimal each)
    assert (round(intercept, 1), round(slope, 1)) == (8.3, 6.8)
    assert np.abs(gf[fast] - (intercept + slope * v[fast])).max() < 2.0


def _makespan(walls, workers=2):
    """The end of a list schedule: each run, in the given order, to the first free worker."""
    ends = [0.0] * workers
    for w in walls:
        ends[ends.index(min(ends))] += w
    return max(ends)


def test_the_sweep_timing_of_the_docs_is_the_data():
    """docs/performance.md's table of the grid's wall times is bench_sweep_grid.json, and its
    longest-first row is the list schedule of the measured runs in the order of
    ``ngvpf.sweep.expected_cost``; the grid's order scheduled the same way is the measured
    parallel wall time within 2 % (what the schedule leaves out: starting the workers)."""
    from ngvpf.studies import STUDIES
    from ngvpf.sweep import expected_cost
    perf = (ROOT.parent / "docs" / "performance.md").read_text()
    data = json.loads((ROOT / "bench_sweep_grid.json").read_text())
    par, ser = data["cases"]["parallel"], data["cases"]["serial"]
    wall = {k: v["wall_time_s"] for k, v in par.items()}
    serial_sum = sum(v["wall_time_s"] for v in ser.values())
    assert f"| {data['wall_s']['serial']:.0f} s | {serial_sum:.0f} s |" in perf
    assert f"| {data['wall_s']['parallel']:.0f} s | {sum(wall.values()):.0f} s |" in perf
    study = STUDIES["cutting_tau_beta"]
    cases = study.cases(False, {}, **{a.name: a.full for a in study.axes})
    assert sorted(cases) == sorted(wall)
    first = sorted(wall, key=lambda k: -expected_cost(cases[k]))
    longest_first = _makespan([wall[k] for k in first])
    assert f"| {longest_first:.0f} s, a schedule of the same runs |" in perf
    in_order = _makespan(list(wall.values()))
    assert in_order == pytest.approx(data["wall_s"]["parallel"], rel=0.02)
    assert f"gives {in_order:.0f} s against the" in perf
    assert f"x{data['wall_s']['serial'] / longest_first:.2f} on one after another" in perf


def test_the_step_bound_sequence_of_the_docs_is_the_data():
    """docs/numerics.md's observed order in dt_max of the slowest crack, its extrapolated
    speed and the error of each bound are computed from step_bound_slow_case.csv (the three
    smallest bounds, halved each time); the order is between first order and BDF2's second,
    so that the sequence is read in its asymptotic range."""
    import math
    rows = {float(r["dt_max"]): r for r in results.read_csv(ROOT / "step_bound_slow_case.csv")}
    v1, v2, v4 = (float(rows[k]["steady_speed"]) for k in (0.1, 0.2, 0.4))
    ratio = (v4 - v2) / (v2 - v1)
    order = math.log2(ratio)
    limit = v1 - (v2 - v1) / (ratio - 1.0)
    assert 1.0 < order < 2.0
    num = (ROOT.parent / "docs" / "numerics.md").read_text()
    assert f"observed order {order:.2f}" in num and f"extrapolated {limit:.4f}" in num
    for k, r in rows.items():
        err = 100.0 * (float(r["steady_speed"]) / limit - 1.0)
        assert f"{k:g}: {int(r['steps'])} steps, {err:+.2f} %" in num


@pytest.mark.parametrize("name, moved", [("cutting_bars", 1e-12), ("prenotched_tau01", 2e-5),
                                         ("prenotched_hessian", 1e-5),
                                         ("compiler_wrappers", 1e-12)])
def test_the_whole_study_timing_of_the_docs_is_the_data(name, moved):
    """docs/performance.md's tables of whole studies are the bench_paper_*.json files of
    bench/paper.py (the first variant before, the last after), and the measured values of
    the two variants agree: to round-off with and without the compiler cache (it changes no
    result), to 2e-5 between the pre-notched solvers (the Newton tolerance), to 1e-5 with the
    Hessian assembled whole and near the front (measured 2.2e-6), to round-off with NGSolve's
    compiler wrappers and ngvpf's (the same compiled code)."""
    perf = (ROOT.parent / "docs" / "performance.md").read_text()
    data = json.loads((ROOT / f"bench_paper_{name}.json").read_text())
    first, last = list(data["variants"])[0], list(data["variants"])[-1]
    for study, rows in data["studies"].items():
        b, a = rows[first], rows[last]
        assert b["steps"] == a["steps"] and b["runs"] == a["runs"]

        def peak(r):
            return max(r["process_peak_mb"], r["run_peak_mb"] or 0.0)
        assert (f"| `{study}` | {a['runs']} | {a['steps']} | {b['wall_s']:.0f} s / "
                f"{a['wall_s']:.0f} s | {peak(b):.0f} MB / {peak(a):.0f} MB |") in perf
        assert all(x < moved for x in data["moved"][study][last].values())


def test_the_grid_timing_of_the_docs_is_the_data():
    """docs/performance.md's figures of the whole (beta, tau) grid with the default solver are
    bench_paper_grid.json, a study that finished every run."""
    perf = (ROOT.parent / "docs" / "performance.md").read_text()
    data = json.loads((ROOT / "bench_paper_grid.json").read_text())
    r = data["studies"]["cutting_tau_beta"]["default"]
    assert data["jobs"] == 2 and r["exit_code"] == 0 and not r["failed"]
    peak = max(r["process_peak_mb"], r["run_peak_mb"] or 0.0)
    assert (f"**{r['wall_s']:.0f} s** with `--jobs 2`" in perf
            and f"{r['runs']} runs, {r['steps']} steps,\n{r['runs_wall_s']:.0f} s of the runs' "
                f"own wall times, {peak:.0f} MB of peak memory" in perf)


def test_the_scaling_of_the_docs_is_the_data():
    """docs/performance.md's cost per step against dofs is scaling_steps_structured.json
    (median step times, Newton iterations, factorisations and local iterations per step, the
    fitted exponents), and the pieces' exponents are scaling_iteration.json."""
    perf = (ROOT.parent / "docs" / "performance.md").read_text()
    steps = json.loads((ROOT / "scaling_steps_structured.json").read_text())
    assert steps["threads"] == 2 and steps["band_mesh"] == "structured"
    lines = {x.split(" | ")[0]: x for x in perf.splitlines() if x.startswith("| ")}
    for tau, name, count in (("0", "elastic", "newton_per_step"),
                             ("0.1", "viscous", "coupled_local_iterations_per_step")):
        case = steps["cases"][tau]
        rows = sorted(case["rows"], key=lambda r: -r["band_h"])
        assert [r["band_h"] for r in rows] == [0.25, 0.177, 0.125]
        assert lines["| dofs"] == "| dofs | " + " | ".join(f"{r['dofs']}" for r in rows) + " | |"
        assert lines[f"| {name}, per step"] == (
            f"| {name}, per step | " + " | ".join(f"{1000 * r['t_step_s']:.0f} ms" for r in rows)
            + f" | dofs^{case['exponents']['t_step_s']:.2f} |")
        counts = " | ".join(f"{r[count]:.2f} / {r['coupled_factorisations_per_step']:.2f}"
                            for r in rows)
        assert any(x.startswith(f"| {name}, ") and x.endswith(f"per step | {counts} | |")
                   for x in lines.values())
    pieces = json.loads((ROOT / "scaling_iteration.json").read_text())["exponents"]
    assert (f"assembly dofs^{pieces['assembly']:.2f}, its numeric\nfactorisation "
            f"dofs^{pieces['factorisation']:.2f}") in perf


@pytest.mark.parametrize("tau", ["100", "01"])
def test_the_prenotched_tables_of_the_docs_are_the_data(tau):
    """docs/validation.md's pre-notched tables (onset stretch and stress, peak stress and
    stretch, energy balance per rate) are the studies' prenotched.csv at full size."""
    rows = results.read_csv(ROOT / f"prenotched_tau{tau}.csv")
    assert len(rows) == (6 if tau == "100" else 5)
    lines = [x for x in DOCS.splitlines() if x.startswith("| ")]
    for r in rows:
        head = (f"| {r['lambdadot']:g} | {r['onset_stretch']:.3f} ({r['onset_stress']:.2f}) | "
                f"{r['peak_stress']:.2f} | {r['peak_stretch']:.3f} |")
        line = next((x for x in lines if x.startswith(head)), None)
        assert line is not None, head
        assert line.endswith(f"| {100 * r['energy_balance_error']:.2f} % |"), line


def test_the_default_cutting_timing_of_the_docs_is_the_data():
    """docs/performance.md's table of the default cutting run is the two
    bench_cutting_near_field_*.json files of bench/cutting.py, and the Hessian assembled near
    the front leaves the steady speed where the whole one puts it (within 2e-5: the Newton
    tolerance's effect, docs/numerics.md)."""
    perf = (ROOT.parent / "docs" / "performance.md").read_text()
    num = (ROOT.parent / "docs" / "numerics.md").read_text()
    moved = {}
    for tau in ("0", "0.1"):
        data = json.loads((ROOT / f"bench_cutting_near_field_tau{tau}.json").read_text())
        rows = {r["config"]: r for r in data["runs"]}
        d, w = rows["default"], rows["whole_hessian"]
        assert d["a_final"] > 90 and w["a_final"] > 90
        for key, unit in (("propagation_wall_s", "s"), ("wall_time_s", "s")):
            assert f"{d[key]:.0f} {unit} / {w[key]:.0f} {unit}" in perf, key
        assert (f"{d['t_wall_per_step_ms']:.0f} / {w['t_wall_per_step_ms']:.0f} ms (assembly "
                f"{d['t_assembly_per_step_ms']:.0f} / {w['t_assembly_per_step_ms']:.0f})") in perf
        assert f"{d['peak_memory_mb']:.0f} / {w['peak_memory_mb']:.0f} MB" in perf
        assert (f"from {w['t_assembly_per_step_ms']:.0f} to {d['t_assembly_per_step_ms']:.0f} "
                f"ms") in num
        moved[tau] = abs(d["steady_speed"] / w["steady_speed"] - 1.0)
        assert moved[tau] < 2e-5
    text = (f"agree to {moved['0']:.0e} (elastic) and {moved['0.1']:.1e} (viscous)"
            .replace("e-0", "e-"))
    assert text in perf


def test_the_hessian_radius_of_the_default_is_the_fastest_measured():
    """docs/numerics.md's scan of ``scheme.hessian_radius`` is bench_hessian_radius.json (the
    default cutting study to a = 45 by bench/paper.py at radius 0, 2, 4 and 8, elastic and
    viscous); the default radius is the one of least total time, and no radius moves the
    steady speed or the tearing energy by more than 1e-4 (measured up to 7.8e-5, the viscous
    tearing energy: the Newton tolerance itself moves the viscous steady speed by up to 9e-5,
    docs/numerics.md)."""
    from ngvpf.params import Scheme
    num = (ROOT.parent / "docs" / "numerics.md").read_text()
    data = json.loads((ROOT / "bench_hessian_radius.json").read_text())
    radii = {"r0": 0.0, "r2": 2.0, "r4": 4.0, "r8": 8.0}
    total = dict.fromkeys(radii, 0.0)
    for case in ("elastic", "viscous"):
        runs = data[case]["studies"]["cutting"]
        sets = {k: runs[k]["sets"] for k in radii}
        assert sets["r4"] == [] and all(
            sets[k] == [f"solver.scheme.hessian_radius={radii[k]:g}"] for k in ("r0", "r2", "r8"))
        wall = {k: runs[k]["wall_s"] for k in radii}
        for k in radii:
            total[k] += wall[k]
        assert " / ".join(f"{wall[k]:.0f}" for k in radii) + f" s {case}" in num
        ref = runs["r0"]["values"]["cutting"]
        for k in radii:
            for name, v in runs[k]["values"]["cutting"].items():
                assert v == pytest.approx(ref[name], rel=1e-4), (case, k, name)
    assert radii[min(total, key=total.get)] == Scheme().hessian_radius
