"""Shared part of the pre-notched stretching studies (paper Section 5.3, Figs. 17-19)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ngvpf import plots, results  # noqa: E402
from ngvpf.geometry import geometry_spec  # noqa: E402
from ngvpf.params import (Discretisation, Material, PrenotchedLoading,  # noqa: E402
                          PrenotchedRun, Solver)
from ngvpf.study import run_cases, study_parser, write_study_summary  # noqa: E402


#: default element size of the refined band (the cutting runs' default)
BAND_H = 0.25


def prenotched_config(lambdadot: float, tau: float, beta: float = 5.0, chi: float = 15.0,
                      band_h: float = BAND_H, quick: bool = False, **solver_changes):
    """Half specimen with the pre-crack a0 = 10 stretched at ``lambdadot``.  The step follows the
    stretch (at most 0.005 per step) and the damage rate (BDF2, dd_target 0.1, as in the cutting
    runs).  ``quick``: the reduced specimen of the cutting tests (half width 20, height 30,
    a0 = 5) with a coarser stretch step."""
    # netgen's band, on which PRENOTCHED_MESH_SEQUENCE was measured (the cutting runs' default
    # rectangles were chosen for the crack speed; the peak stress was not measured on them)
    geom = dict(band_h=band_h, band_mesh="free")
    load = dict(lambdadot=lambdadot, dlam_max=0.005)
    solver = dict(dt0=1e-3, dt_max=50.0, scheme="coupled", compile="real", time_scheme="bdf2",
                  dd_target=0.1, dd_max=0.2, newton_tol=1e-14)
    if quick:
        load.update(dlam_max=0.01)
        solver.update(compile="fast")
    solver.update(solver_changes)
    return PrenotchedRun(material=Material(beta=beta, chi=chi, tau=tau),
                         geometry=geometry_spec("pure_shear_reduced" if quick else "pure_shear",
                                                **geom),
                         discretisation=Discretisation(),
                         solver=Solver(**solver), loading=PrenotchedLoading(**load))


def main(name: str, doc: str, tau: float, rates, quick_rates, profile_rates, regimes=None,
         argv=None):
    p = study_parser(name, doc.split("\n")[0])
    p.add_argument("--rates", type=str, default=None,
                   help="comma-separated subset of lambdadot values (default: the study's)")
    args = p.parse_args(argv)
    rates = quick_rates if args.quick else rates
    if args.rates is not None:
        rates = tuple(float(r) for r in args.rates.split(","))
        if not all(r > 0 for r in rates):
            p.error(f"--rates: every lambdadot must be positive, got {args.rates}")
    mesh = "" if args.band_h == BAND_H else f"_h{args.band_h:g}"
    cases = {f"{'quick_' if args.quick else ''}tau{tau:g}_rate{r:g}{mesh}":
             prenotched_config(r, tau, band_h=args.band_h, quick=args.quick) for r in rates}
    summaries = run_cases(cases, args.out, args)
    curves, profiles, rows = {}, {}, []
    for (cname, cfg), r in zip(cases.items(), rates):
        s = summaries[cname]
        h = results.read_csv(args.out / cname / "stress_stretch.csv")
        curves[r] = (np.array([x["stretch"] for x in h]), np.array([x["stress"] for x in h]))
        f = args.out / cname / "peak_profiles.csv"
        if r in profile_rates and f.exists():
            pr = results.read_csv(f)
            profiles[r] = {k: np.array([x[k] for x in pr]) for k in ("s", "P", "P_eq", "P_neq")}
        po, pp = s.get("powers_at_onset") or {}, s.get("powers_at_peak") or {}
        rows.append({"lambdadot": r, "onset_stretch": s.get("onset_stretch"),
                     "onset_stress": s.get("onset_stress"), "peak_stress": s.get("peak_stress"),
                     "peak_stretch": s.get("peak_stretch"),
                     **{f"onset_{k}": po.get(k) for k in ("P_ela_rel", "P_v_rel", "P_f_rel")},
                     **{f"peak_{k}": pp.get(k) for k in ("P_ela_rel", "P_v_rel", "P_f_rel")},
                     "energy_balance_error": s.get("energy_balance_error"),
                     "steps": s.get("steps"), "wall_time_s": s.get("wall_time_s")})
    results.write_csv(args.out / "prenotched.csv", rows)
    plots.prenotched_curves(curves, rows, tau, args.out / f"stress_stretch_tau{tau:g}.png")
    plots.prenotched_powers(rows, regimes, args.out / f"powers_tau{tau:g}.png")
    if profiles:
        plots.prenotched_profiles(profiles, args.out / f"profiles_tau{tau:g}.png")
    write_study_summary(args.out, {
        "study": name, "quick": args.quick, "tau": tau, "beta": 5.0, "chi": 15.0,
        "band_h": args.band_h,
        "lambdadot": list(rates),
        **{k: [row[k] for row in rows] for k in ("onset_stretch", "peak_stress", "peak_stretch",
                                                 "onset_stress")},
        "powers_at_onset": [{k[6:]: row[k] for k in row if k.startswith("onset_P")}
                            for row in rows],
        "powers_at_peak": [{k[5:]: row[k] for k in row if k.startswith("peak_P")}
                           for row in rows],
        "energy_balance_error": [row["energy_balance_error"] for row in rows],
        "onset_definition": "first step with d > 1e-3 more than 0.5 l_f above the pre-crack tip",
    })
