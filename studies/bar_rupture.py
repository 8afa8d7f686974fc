"""Fig. 5 of the paper: rupture of the viscoelastic bar at three stretch rates.

beta = 5, tau = 10, chi = 15; the stretch rate e0 with e0 tau_v in {0.1, 1, 10}
(e0 = 0.01, 0.1, 1 per tau_d); a 1 % modulus reduction over the central 0.2 l_f localises the
damage; d = 0 at both ends; loaded until the stress has fallen below 1e-3 of its peak after
d has reached 1.  Damage onset is where the yield function (4/(3 chi)) max psi - 1 crosses
zero (interpolated between steps).

    python studies/bar_rupture.py [--quick] [--out DIR]

Writes one run per rate in ``DIR/rate_<e0 tau_v>/``, ``DIR/stress_stretch_<rate>.csv``,
``DIR/damage_profiles.csv``, ``DIR/fig5_rupture.png`` and ``DIR/summary.json`` with
``rate_tau_v``, ``onset_stretch``, ``onset_stress``, ``peak_stress``, ``peak_stretch``,
``energy_balance_error`` (lists in the order of ``rate_tau_v``) and the widths of the damage
pattern.  The default settings (L = 40, h = 0.04 in the central 6 l_f, dlog = 4e-3 per step)
are the converged ones: halving h or dlog or doubling L changes onset stretch and stress by
less than 1e-3 (tests/test_bar.py).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ngvpf import energies, plots, results  # noqa: E402
from ngvpf.kinematics import Sym3  # noqa: E402
from ngvpf.geometry import geometry_spec  # noqa: E402
from ngvpf.params import BarLoading, BarRun, Material, Solver  # noqa: E402
from ngvpf.study import main_guard, run_cases, study_parser, write_study_summary  # noqa: E402

RATES_TAU_V = (0.1, 1.0, 10.0)
MATERIAL = Material(beta=5.0, chi=15.0, tau=10.0)


def rupture_config(rate_tau_v: float, quick: bool = False, **changes) -> BarRun:
    """The converged default (or the quick one) for one rate; ``changes`` may replace
    ``geometry``, ``loading`` or ``solver`` fields as dicts."""
    load = dict(kind="rate", rate=rate_tau_v / MATERIAL.tau, dlog_max=4e-3)
    solver = dict(balance_tol=0.02)
    load.update(changes.get("loading", {}))
    solver.update(changes.get("solver", {}))
    geom = geometry_spec("bar_reduced" if quick else "bar", **changes.get("geometry", {}))
    return BarRun(material=MATERIAL, geometry=geom, loading=BarLoading(**load),
                  solver=Solver(**solver))


def configs(quick: bool = False) -> dict:
    return {f"rate_{r:g}": rupture_config(r, quick) for r in RATES_TAU_V}


def homogeneous_onset_limits(material: Material) -> dict:
    """Onset stretch of a homogeneous bar, psi = 3 chi/4: relaxed (Cv = C) and instantaneous
    (Cv = I) limits."""
    def C(l):
        return Sym3(l * l, 0.0, 1 / l, 1 / l)

    target = 0.75 * material.chi
    qs = brentq(lambda l: energies.psi_eq(C(l)) - target, 1 + 1e-12, 1e3)
    inst = brentq(lambda l: energies.psi_eq(C(l)) + energies.psi_neq(
        C(l), Sym3(1.0, 0.0, 1.0, 1.0), material.beta) - target, 1 + 1e-12, 1e3)
    return {"quasi_static": qs, "instantaneous": inst}


def main(argv=None):
    args = study_parser("bar_rupture", __doc__.split("\n")[0]).parse_args(argv)
    cases = configs(args.quick)
    summaries = run_cases(cases, args.out, args)
    curves, profiles = {}, {}
    keys = ("onset_stretch", "onset_stress", "peak_stress", "peak_stretch",
            "energy_balance_error", "band_width", "band_extent", "d_far", "rupture_stretch")
    table = {k: [] for k in keys}
    prof_cols = {}
    for (name, cfg), rate in zip(cases.items(), RATES_TAU_V):
        h = results.read_csv(args.out / name / "history.csv")
        l = np.array([1.0] + [r["stretch"] for r in h])
        P = np.array([0.0] + [r["stress"] for r in h])
        curves[rate] = (l, P)
        results.write_columns(args.out / f"stress_stretch_{rate:g}.csv", stretch=l, stress=P)
        prof = results.read_csv(args.out / name / "damage_profile.csv")
        x = np.array([r["x"] for r in prof])
        d = np.array([r["d"] for r in prof])
        profiles[rate] = (x, d)
        prof_cols[f"x_{rate:g}"], prof_cols[f"d_{rate:g}"] = x, d
        for k in keys:
            table[k].append(summaries[name].get(k))
    n = min(len(v) for v in prof_cols.values())
    results.write_columns(args.out / "damage_profiles.csv",
                          **{k: v[:n] for k, v in prof_cols.items()})
    limits = homogeneous_onset_limits(MATERIAL)
    plots.bar_rupture(curves, {"rate": list(RATES_TAU_V), "stretch": table["onset_stretch"],
                               "stress": table["onset_stress"]}, profiles, MATERIAL.beta,
                      limits, args.out / "fig5_rupture.png")
    write_study_summary(args.out, {
        "study": "bar_rupture", "quick": args.quick, "rate_tau_v": list(RATES_TAU_V),
        **table, "homogeneous_onset_limits": limits,
        "wall_time_s": [summaries[n]["wall_time_s"] for n in cases],
        "steps": [summaries[n]["steps"] for n in cases],
        "widths": "d_far: median d along the bar (damage spread homogeneously away from the "
                  "band); band_width: full width of the localised peak at half its height "
                  "above d_far (AT1: 0.29); band_extent: width where d > d_far + 0.01 "
                  "(AT1: 0.9); lengths in l_f",
    })


if __name__ == "__main__":
    main_guard(main)
