"""Beyond the paper: the pre-notched membrane of VHB 4910 (the Kumar-Lopez-Pamies material)
stretched at several rates, in physical units, beside the neo-Hookean material of the same
linearisation.

The specimen, the pre-crack and the numerics are those of the pre-notched studies of the paper
(:func:`ngvpf.studies.prenotched.prenotched`); the damage constants are those of the KLP cutting
study (:func:`ngvpf.studies.cutting_klp.physical_of`: ``G_c`` 219.3 J/m^2, ``l_f`` 1 mm,
``tau_d = tau_v/0.1``), so the neo-Hookean runs are the paper's ``tau = 0.1`` case with
``beta = mu_neq/mu_eq`` of VHB 4910.  Per rate and material: the nominal stress against the
stretch, damage onset and peak.  Writes ``prenotched_klp.csv`` (stresses in kPa, rates in 1/s
beside 1/tau_d), ``klp_stress_stretch.png`` and ``summary.json`` (docs/materials.md).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import plots, results
from ..materials.klp import KLPSection
from ..params import PrenotchedRun
from ._common import Axis, Study, positive
from .cutting_klp import G_C, L_F, add_damage_options, damage_constants, physical_of
from .prenotched import prenotched

KEYS = ("onset_stretch", "onset_stress", "peak_stretch", "peak_stress", "energy_balance_error",
        "steps", "wall_time_s", "past_peak", "status")


def prenotched_klp(lambdadot: float = 0.01, klp: bool = True, quick: bool = False,
                   material: KLPSection | None = None, G_c: float = G_C, l_f: float = L_F,
                   tau_d: float | None = None) -> PrenotchedRun:
    """The pre-notched run of ``material`` (default VHB 4910) at the stretch rate
    ``lambdadot`` (in ``1/tau_d``) with the constants of
    :func:`~ngvpf.studies.cutting_klp.physical_of`; ``klp = False``: the neo-Hookean material
    of its linearisation (the same ``[physical]``, no ``[klp]``)."""
    mat = KLPSection() if material is None else material
    ph = physical_of(mat, G_c, l_f, tau_d)
    m = ph.material()
    cfg = prenotched(lambdadot, m.tau, beta=m.beta, chi=m.chi, quick=quick)
    return cfg.replace(physical=ph, klp=mat if klp else None)


def case_name(material: str, rate: float, quick: bool) -> str:
    return f"{'quick_' if quick else ''}{material}_rate{rate:g}"


class PrenotchedKLPStudy(Study):
    name = "prenotched_klp"
    title = ("VHB 4910 (Kumar-Lopez-Pamies) pre-notched and stretched at several rates, in "
             "physical units, beside the neo-Hookean material of the same linearisation")
    figures = "klp_stress_stretch.png (not of the paper)"
    axes = (Axis("rates", "stretch rates lambdadot (1/tau_d)", (0.001, 0.01, 0.1), (0.1,),
                 positive),)

    def add_options(self, parser) -> None:
        add_damage_options(parser)

    def cases(self, quick, options, rates) -> dict:
        kw = damage_constants(options)
        return {case_name(name, r, quick): prenotched_klp(r, klp=klp, quick=quick, **kw)
                for r in rates for name, klp in (("klp", True), ("neohooke", False))}

    def report(self, out, store, cases, summaries, quick, rates) -> dict:
        out = Path(out)
        rows, curves = [], {}
        for cname, cfg in cases.items():
            s = summaries.get(cname)
            if s is None:
                continue
            ph = cfg.physical
            kpa = ph.scale("stress") * 1e-3
            material = "klp" if cfg.klp is not None else "neohooke"
            rate = cfg.loading.lambdadot
            row = {"case": cname, "material": material, "lambdadot": rate,
                   "lambdadot_per_s": rate * ph.scale("rate"),
                   "onset_stress_kPa": _times(s.get("onset_stress"), kpa),
                   "peak_stress_kPa": _times(s.get("peak_stress"), kpa),
                   **{k: s.get(k) for k in KEYS}}
            rows.append(row)
            f = Path(s["run_dir"]) / "stress_stretch.csv"
            if s.get("status") == "ok" and f.exists():
                h = results.read_csv(f)
                curves[(material, rate)] = (np.array([x["stretch"] for x in h]),
                                            kpa * np.array([x["stress"] for x in h]))
        results.write_csv(out / "prenotched_klp.csv", rows)
        plots.klp_prenotched_curves(curves, rows, out / "klp_stress_stretch.png")
        ph = next(iter(cases.values())).physical
        return {"cases": rows, "physical": ph.to_dict()}


def _times(value, factor):
    return None if value is None else value * factor


STUDY = PrenotchedKLPStudy()
