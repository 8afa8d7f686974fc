"""Figs. 13 and 15 of the paper: crack speed vs pre-stretch and vs tearing energy.

chi = 15; lambda_pre in [1.5, 3.5] for three (beta, tau) pairs, (5, 0.1) (the set of Section
5.3), (50, 0.1) (the set of Figs. 14 and 16) and (5, 1); numerical tearing energy beside eq. (25).

    python studies/cutting_prestretch.py [--quick] [--out DIR] [--cases DIR]

Writes ``DIR/speed_prestretch.csv``, ``DIR/fig13_speed_prestretch.png``,
``DIR/fig15_tearing_prestretch.png`` and ``DIR/summary.json``.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from cutting import cutting_config  # noqa: E402
from cutting_tau_beta import case_name  # noqa: E402
from ngvpf import plots, results  # noqa: E402
from ngvpf.study import (collect_cases, main_guard, run_cases, study_parser,  # noqa: E402
                         write_study_summary)

PAIRS = ((5.0, 0.1), (50.0, 0.1), (5.0, 1.0))
LAMBDAS = (1.5, 2.0, 2.5, 3.0, 3.5)


def configs(quick=False, pairs=PAIRS, lambdas=LAMBDAS):
    return {case_name(b, t, lam, quick): cutting_config(lambda_pre=lam, beta=b, tau=t,
                                                         quick=quick)
            for b, t in pairs for lam in lambdas}


def main(argv=None):
    p = study_parser("cutting_prestretch", __doc__.split("\n")[0])
    p.add_argument("--cases", type=Path, default=Path("results") / "cutting_cases")
    p.add_argument("--collect", action="store_true",
                   help="run nothing: tabulate and plot the cases with a finished run in --cases "
                        "(full or stopped early with --a-stop; the furthest one)")
    args = p.parse_args(argv)
    pairs, lams = (PAIRS, LAMBDAS) if not args.quick else (((5.0, 0.1),), (2.0, 3.0))
    cases = configs(args.quick, pairs, lams)
    summaries = (collect_cases(cases, args.cases) if args.collect
                 else run_cases(cases, args.cases, args))
    rows = []
    for name, cfg in cases.items():
        if name not in summaries:
            continue
        s = summaries[name]
        rows.append({"case": name, "beta": cfg.material.beta, "tau": cfg.material.tau,
                     "lambda_pre": cfg.loading.lambda_pre,
                     **{k: s.get(k) for k in ("steady_speed", "tearing_energy",
                                              "tearing_energy_viscous", "tearing_energy_fracture",
                                              "tearing_energy_analytic", "tearing_energy_drift",
                                              "tearing_energy_steady",
                                              "energy_balance_error",
                                              "wall_time_s", "steps", "a_final",
                                              "arrested")},
                     "steady_window": (s.get("phases") or {}).get("steady")})
    args.out.mkdir(parents=True, exist_ok=True)
    results.write_csv(args.out / "speed_prestretch.csv", rows)
    plots.speed_vs_prestretch(rows, args.out / "fig13_speed_prestretch.png")
    plots.tearing_vs_prestretch(rows, args.out / "fig15_tearing_prestretch.png")
    write_study_summary(args.out, {"study": "cutting_prestretch", "quick": args.quick,
                                   "cases": rows})


if __name__ == "__main__":
    main_guard(main)
