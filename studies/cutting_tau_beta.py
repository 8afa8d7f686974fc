"""Figs. 7 and 12 of the paper: crack speed and tearing energy vs tau for several beta.

chi = 15, lambda_pre = 2; tau = 0 (the elastic case, shared by all beta) and the grid of
(beta, tau) below.  Each case is one cutting run (studies/cutting.py); the cases live in
``--cases`` (default results/cutting_cases) so that the other cutting studies reuse them.

    python studies/cutting_tau_beta.py [--quick] [--out DIR] [--cases DIR]

Writes ``DIR/speed_tau_beta.csv``, ``DIR/fig7_speed_tau.png``, ``DIR/fig12_tearing.png`` and
``DIR/summary.json`` (per case: beta, tau, steady_speed, tearing energies).
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from cutting import cutting_config  # noqa: E402
from ngvpf import plots, results  # noqa: E402
from ngvpf.study import (collect_cases, main_guard, run_cases, study_parser,  # noqa: E402
                         write_study_summary)

BETAS = (1.0, 5.0, 10.0)
TAUS = (0.1, 0.3, 1.0, 3.0)


def case_name(beta, tau, lam=2.0, quick=False):
    return f"{'quick_' if quick else ''}lam{lam:g}_beta{beta:g}_tau{tau:g}"


def configs(quick=False, betas=BETAS, taus=TAUS):
    cases = {case_name(5.0, 0.0, quick=quick): cutting_config(beta=5.0, tau=0.0, quick=quick)}
    for b in betas:
        for t in taus:
            cases[case_name(b, t, quick=quick)] = cutting_config(beta=b, tau=t, quick=quick)
    return cases


def main(argv=None):
    p = study_parser("cutting_tau_beta", __doc__.split("\n")[0])
    p.add_argument("--cases", type=Path, default=Path("results") / "cutting_cases")
    p.add_argument("--collect", action="store_true",
                   help="run nothing: tabulate and plot the cases with a finished run in --cases "
                        "(full or stopped early with --a-stop; the furthest one)")
    args = p.parse_args(argv)
    betas, taus = (BETAS, TAUS) if not args.quick else ((1.0, 5.0), (0.3, 1.0))
    cases = configs(args.quick, betas, taus)
    summaries = (collect_cases(cases, args.cases) if args.collect
                 else run_cases(cases, args.cases, args))
    rows = []
    for name, cfg in cases.items():
        if name not in summaries:
            continue
        s = summaries[name]
        rows.append({"case": name, "beta": cfg.material.beta, "tau": cfg.material.tau,
                     **{k: s.get(k) for k in ("steady_speed", "tearing_energy",
                                              "tearing_energy_viscous", "tearing_energy_fracture",
                                              "tearing_energy_analytic", "tearing_energy_drift",
                                              "tearing_energy_steady",
                                              "energy_balance_error",
                                              "wall_time_s", "steps", "a_final")},
                     "steady_window": (s.get("phases") or {}).get("steady")})
    args.out.mkdir(parents=True, exist_ok=True)
    results.write_csv(args.out / "speed_tau_beta.csv", rows)
    plots.speed_vs_tau(rows, args.out / "fig7_speed_tau.png")
    plots.tearing_vs_tau(rows, args.out / "fig12_tearing.png")
    write_study_summary(args.out, {"study": "cutting_tau_beta", "quick": args.quick,
                                   "cases": rows})


if __name__ == "__main__":
    main_guard(main)
