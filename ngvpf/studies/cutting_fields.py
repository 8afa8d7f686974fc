"""Figs. 8-11, 14 and 16 of the paper: fields around the running crack tip.

The snapshots are taken when the tip passes a = 50 (steady phase; a = 15 in the quick form)
and cropped to a 10 x 25 window around the tip as in the paper: |udot| and P_eq, P_neq
(e1 x e1) for beta = 5 and several tau (Figs. 8, 9), for tau = 1 and several beta (Figs. 10,
11), and |udot|, psi_neq/psi_pre and P_neq/P_pre for beta = 50, tau = 0.1 and several
lambda_pre (Figs. 14, 16).  The runs are cases of the shared case store; each keeps its
snapshots in ``<case>/fields/`` (VTU series for ParaView, ``a50.npz``, ``a50.png``).  Writes
``fig8_9_tau.png``, ``fig10_11_beta.png``, ``fig14_16_prestretch.png`` and ``summary.json``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import plots
from ._common import Study
from .cutting import case_name, cutting

#: figure -> ([(beta, tau, lambda_pre)], fields)
SETS = {
    "fig8_9_tau": ([(5.0, t, 2.0) for t in (0.1, 1.0, 3.0)], ("udot", "P_eq", "P_neq")),
    "fig10_11_beta": ([(b, 1.0, 2.0) for b in (1.0, 5.0, 10.0)], ("udot", "P", "P_neq")),
    "fig14_16_prestretch": ([(50.0, 0.1, lam) for lam in (1.5, 2.0, 2.5, 3.0, 3.5)],
                            ("udot", "psi_neq_hat", "P_neq_hat")),
}
QUICK_SETS = {
    "fig8_9_tau": ([(5.0, t, 2.0) for t in (0.3, 1.0)], ("udot", "P_eq", "P_neq")),
}


class CuttingFieldsStudy(Study):
    name = "cutting_fields"
    title = "Fields around the running crack tip (Figs. 8-11, 14, 16)"
    figures = "Figs. 8-11, 14, 16"
    shared_cases = True

    def cases(self, quick, options) -> dict:
        sets = QUICK_SETS if quick else SETS
        return {case_name(b, t, lam, quick): cutting(lambda_pre=lam, beta=b, tau=t, quick=quick)
                for params, _ in sets.values() for b, t, lam in params}

    def report(self, out, store, cases, summaries, quick) -> dict:
        sets = QUICK_SETS if quick else SETS
        snap = 15.0 if quick else 50.0
        out, res = Path(out), {}
        for fig, (params, names) in sets.items():
            panels, listed = [], []
            for b, t, lam in params:
                name = case_name(b, t, lam, quick)
                s = summaries.get(name)
                d = Path(s["run_dir"]) / "fields" if s is not None else None
                f = d / f"a{snap:g}.npz" if d is not None else None
                data = dict(np.load(f)) if f is not None and f.exists() else None
                panels.append((f"beta={b:g}, tau={t:g}, lambda={lam:g}", data))
                listed.append({"case": name, "snapshot": str(d / "fields.pvd") if data is not
                               None else None})
            half_width = next(iter(cases.values())).geometry.half_width
            plots.field_panels(panels, names, half_width, out / f"{fig}.png")
            res[fig] = listed
        return res


STUDY = CuttingFieldsStudy()
