"""Figs. 8-11, 14 and 16 of the paper: fields around the running crack tip.

The snapshots are taken when the tip passes a = 50 (steady phase) and cropped to a 10 x 25
window around the tip as in the paper: |udot| and P_eq, P_neq (e1 x e1) for beta = 5 and several
tau (Figs. 8, 9), for tau = 1 and several beta (Figs. 10, 11), and |udot|, psi_neq/psi_pre and
P_neq/P_pre for beta = 50, tau = 0.1 and several lambda_pre (Figs. 14, 16).  The runs are the
cases of the other cutting studies (shared through ``--cases``).

    python studies/cutting_fields.py [--quick] [--out DIR] [--cases DIR] [--collect]

Writes ``DIR/fig8_9_tau.png``, ``DIR/fig10_11_beta.png``, ``DIR/fig14_16_prestretch.png`` and
``DIR/summary.json``; each case keeps its VTK snapshot in ``<cases>/<case>/fields/``.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from cutting import cutting_config  # noqa: E402
from cutting_tau_beta import case_name  # noqa: E402
from ngvpf import plots  # noqa: E402
from ngvpf.study import (collect_cases, main_guard, run_cases, study_parser,  # noqa: E402
                         write_study_summary)

SETS = {
    "fig8_9_tau": ([(5.0, t, 2.0) for t in (0.1, 1.0, 3.0)], ("udot", "P_eq", "P_neq")),
    "fig10_11_beta": ([(b, 1.0, 2.0) for b in (1.0, 5.0, 10.0)], ("udot", "P", "P_neq")),
    "fig14_16_prestretch": ([(50.0, 0.1, lam) for lam in (1.5, 2.0, 2.5, 3.0, 3.5)],
                            ("udot", "psi_neq_hat", "P_neq_hat")),
}
QUICK_SETS = {
    "fig8_9_tau": ([(5.0, t, 2.0) for t in (0.3, 1.0)], ("udot", "P_eq", "P_neq")),
}


def main(argv=None):
    p = study_parser("cutting_fields", __doc__.split("\n")[0])
    p.add_argument("--cases", type=Path, default=Path("results") / "cutting_cases")
    p.add_argument("--collect", action="store_true",
                   help="run nothing: plot the cases with a finished run in --cases that passed "
                        "the snapshot (full or stopped early with --a-stop)")
    args = p.parse_args(argv)
    sets = QUICK_SETS if args.quick else SETS
    snap = 15.0 if args.quick else 50.0
    out = {}
    for fig, (params, names) in sets.items():
        cases = {case_name(b, t, lam, args.quick): cutting_config(lambda_pre=lam, beta=b, tau=t,
                                                                   quick=args.quick)
                 for b, t, lam in params}
        if args.collect:
            dirs = {n: Path(s["run_dir"]) for n, s in collect_cases(cases, args.cases).items()}
        else:
            run_cases(cases, args.cases, args)
            dirs = {n: args.cases / n for n in cases}
        panels = []
        for (b, t, lam), name in zip(params, cases):
            f = dirs[name] / "fields" / f"a{snap:g}.npz" if name in dirs else None
            data = dict(np.load(f)) if f is not None and f.exists() else None
            panels.append((f"beta={b:g}, tau={t:g}, lambda={lam:g}", data))
        args.out.mkdir(parents=True, exist_ok=True)
        plots.field_panels(panels, names, cases[next(iter(cases))].geometry.half_width,
                           args.out / f"{fig}.png")
        out[fig] = [{"case": n, "snapshot": str(dirs[n] / "fields" / f"a{snap:g}.vtu")
                     if n in dirs else None} for n in cases]
    write_study_summary(args.out, {"study": "cutting_fields", "quick": args.quick, **out})


if __name__ == "__main__":
    main_guard(main)
