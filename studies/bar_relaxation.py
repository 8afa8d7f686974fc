"""Fig. 4 of the paper: relaxation of the viscoelastic bar at several stretch levels.

beta = 1, damage off (chi = inf), tau = 1 so that time is in tau_v.  Each level is reached by a
fast exponential ramp (1e-3 tau_v) and held for 5 tau_v.  The start of each relaxation curve is
fitted with ``P = P_inf + A exp(-(t - t0)/tau_a)``, ``P_inf = l - l^-2`` the relaxed stress,
over the window from the start of the hold until the overstress has fallen to 1/e of its
initial value; ``tau_a`` is the apparent relaxation time.  The linearised relaxation time is
tau_v at every level; the apparent one falls with the level.  For an instantaneous step the
initial decay rate gives ``tau_a(0) = 3 l/(2 l^3 + 1)`` (from the material-point ODE), listed
beside the fit as ``apparent_time_initial_slope``.

    python studies/bar_relaxation.py [--quick] [--out DIR]

Writes ``DIR/<level>/`` (one run each), ``DIR/relaxation.csv``, ``DIR/fig4_relaxation.png`` and
``DIR/summary.json`` with ``levels``, ``stress_at_hold``, ``apparent_time``.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ngvpf import plots, results  # noqa: E402
from ngvpf.geometry import geometry_spec  # noqa: E402
from ngvpf.params import BarLoading, BarRun, Discretisation, Material  # noqa: E402
from ngvpf.study import main_guard, run_cases, study_parser, write_study_summary  # noqa: E402

LEVELS = (1.5, 2.0, 3.0, 4.0)


def configs(quick: bool = False) -> dict:
    """One run per stretch level.  The bar stays homogeneous (no damage, no weak spot), so a
    coarse mesh is exact; the hold step (first-order viscous update) sets the accuracy."""
    mat = Material(beta=1.0, chi=math.inf, tau=1.0)
    geom = geometry_spec("bar_homogeneous")
    hold_dt = 1e-2 if quick else 2e-3
    hold = 2.0 if quick else 5.0
    return {f"level_{lev:g}": BarRun(material=mat, geometry=geom,
                                     discretisation=Discretisation(),
                                     loading=BarLoading(kind="relaxation", stretch=lev,
                                                        ramp_time=1e-3, hold_time=hold,
                                                        hold_dt=hold_dt, dlog_max=4e-3))
            for lev in LEVELS}


def main(argv=None):
    args = study_parser("bar_relaxation", __doc__.split("\n")[0]).parse_args(argv)
    cases = configs(args.quick)
    summaries = run_cases(cases, args.out, args)
    curves, fits, rows = {}, {}, []
    for (name, cfg), lev in zip(cases.items(), LEVELS):
        h = results.read_csv(args.out / name / "history.csv")
        s = summaries[name]
        t = np.array([0.0] + [r["t"] for r in h])
        curves[lev] = (t, np.array([1.0] + [r["stretch"] for r in h]),
                       np.array([0.0] + [r["stress"] for r in h]))
        t0 = cfg.loading.ramp_time
        tau_a = s["apparent_time"]
        A = s["stress_at_hold"] - s["equilibrium_stress"]
        fits[lev] = (t0, s["equilibrium_stress"], A, tau_a)
        rows.append({"level": lev, "stress_at_hold": s["stress_at_hold"],
                     "equilibrium_stress": s["equilibrium_stress"], "apparent_time": tau_a,
                     "apparent_time_initial_slope": 3 * lev / (2 * lev ** 3 + 1),
                     "fit_points": s["fit_points"]})
    results.write_csv(args.out / "relaxation.csv", rows)
    plots.bar_relaxation(curves, fits, args.out / "fig4_relaxation.png")
    write_study_summary(args.out, {
        "study": "bar_relaxation", "quick": args.quick,
        "levels": list(LEVELS),
        "stress_at_hold": [r["stress_at_hold"] for r in rows],
        "equilibrium_stress": [r["equilibrium_stress"] for r in rows],
        "apparent_time": [r["apparent_time"] for r in rows],
        "apparent_time_initial_slope": [r["apparent_time_initial_slope"] for r in rows],
        "fit_window": "from the start of the hold until the overstress P - P_inf has fallen "
                      "to 1/e of its initial value; least squares on log(P - P_inf)",
        "time_unit": "tau_v",
    })


if __name__ == "__main__":
    main_guard(main)
