"""Figs. 7 and 12 of the paper: crack speed and tearing energy against tau for several beta.

chi = 15, lambda_pre = 2; tau = 0 (the elastic case, shared by all beta) and the grid of
(beta, tau).  Each case is one cutting run (:func:`ngvpf.studies.cutting.cutting`) in the
shared case store, so that the other cutting studies reuse it.  Writes
``speed_tau_beta.csv``, ``fig7_speed_tau.png``, ``fig12_tearing.png`` and ``summary.json``
(per case: beta, tau, steady_speed, tearing energies).
"""
from __future__ import annotations

from pathlib import Path

from .. import plots, results
from ._common import Axis, Study, summaries_rows
from .cutting import case_name, cutting

#: the summary keys of a cutting case in the tables of the cutting studies
CASE_KEYS = ("steady_speed", "tearing_energy", "tearing_energy_viscous",
             "tearing_energy_fracture", "tearing_energy_analytic", "tearing_energy_drift",
             "tearing_energy_steady", "energy_balance_error", "wall_time_s", "steps",
             "a_final", "arrested", "status")


def case_rows(cases: dict, summaries: dict) -> list:
    """One table row per cutting case with a summary."""
    return summaries_rows(cases, summaries, CASE_KEYS, lambda cfg, s: {
        "beta": cfg.material.beta, "tau": cfg.material.tau,
        "lambda_pre": cfg.loading.lambda_pre,
        "steady_window": (s.get("phases") or {}).get("steady")})


class CuttingTauBetaStudy(Study):
    name = "cutting_tau_beta"
    title = "Crack speed and tearing energy against tau for several beta (Figs. 7, 12)"
    figures = "Figs. 7, 12"
    shared_cases = True
    axes = (Axis("betas", "beta values", (1.0, 5.0, 10.0), (1.0, 5.0)),
            Axis("taus", "tau values (> 0; the elastic case tau = 0 is always run)",
                 (0.1, 0.3, 1.0, 3.0), (0.3, 1.0)))

    def cases(self, quick, options, betas, taus) -> dict:
        cases = {case_name(5.0, 0.0, quick=quick): cutting(beta=5.0, tau=0.0, quick=quick)}
        for b in betas:
            for t in taus:
                cases[case_name(b, t, quick=quick)] = cutting(beta=b, tau=t, quick=quick)
        return cases

    def report(self, out, store, cases, summaries, quick, betas, taus) -> dict:
        rows = case_rows(cases, summaries)
        out = Path(out)
        results.write_csv(out / "speed_tau_beta.csv", rows)
        ok = [r for r in rows if r["status"] == "ok"]
        plots.speed_vs_tau(ok, out / "fig7_speed_tau.png")
        plots.tearing_vs_tau(ok, out / "fig12_tearing.png")
        return {"cases": rows}


STUDY = CuttingTauBetaStudy()
