"""Figs. 13 and 15 of the paper: crack speed against pre-stretch and against tearing energy.

chi = 15; lambda_pre in [1.5, 3.5] for (beta, tau) pairs, by default (5, 0.1) (the set of
Section 5.3), (50, 0.1) (the set of Figs. 14 and 16) and (5, 1); the numerical tearing energy
beside eq. (25).  The cases are cutting runs in the shared case store.  Writes
``speed_prestretch.csv``, ``fig13_speed_prestretch.png``, ``fig15_tearing_prestretch.png`` and
``summary.json``.
"""
from __future__ import annotations

from pathlib import Path

from .. import plots, results
from ._common import Axis, Study, pair
from .cutting import case_name, cutting
from .cutting_tau_beta import case_rows


class CuttingPrestretchStudy(Study):
    name = "cutting_prestretch"
    title = "Crack speed against pre-stretch and tearing energy (Figs. 13, 15)"
    figures = "Figs. 13, 15"
    shared_cases = True
    axes = (Axis("pairs", "(beta, tau) pairs as beta:tau", ((5.0, 0.1), (50.0, 0.1), (5.0, 1.0)),
                 ((5.0, 0.1),), pair),
            Axis("lambdas", "pre-stretches", (1.5, 2.0, 2.5, 3.0, 3.5), (2.0, 3.0)))

    def cases(self, quick, options, pairs, lambdas) -> dict:
        return {case_name(b, t, lam, quick): cutting(lambda_pre=lam, beta=b, tau=t, quick=quick)
                for b, t in pairs for lam in lambdas}

    def report(self, out, store, cases, summaries, quick, pairs, lambdas) -> dict:
        rows = case_rows(cases, summaries)
        out = Path(out)
        results.write_csv(out / "speed_prestretch.csv", rows)
        ok = [r for r in rows if r["status"] == "ok"]
        plots.speed_vs_prestretch(ok, out / "fig13_speed_prestretch.png")
        plots.tearing_vs_prestretch(ok, out / "fig15_tearing_prestretch.png")
        return {"cases": rows}


STUDY = CuttingPrestretchStudy()
