"""Pre-notched stretching (paper Section 5.3, Figs. 17-19).

chi = 15, beta = 5; the half specimen with the pre-crack a0 = 10 (``d = 1`` on it from the
start, ``Cv = I`` at rest) stretched at ``lambda = 1 + lambdadot t``.  ``tau = 0.1`` with
lambdadot in {0.001, 0.003, 0.01, 0.03, 0.1} (Fig. 17) and ``tau = 100`` with lambdadot in
{0.001, 0.002, 0.004, 0.01, 0.03, 0.1}, spanning the three regimes slow < 0.002 <
intermediate < 0.01 < fast (Figs. 18, 19): nominal stress Pbar = F/(h w) vs stretch, damage
onset (the first step with d > 1e-3 more than 0.5 l_f above the pre-crack tip) and peak, the
elastic power, viscous and fracture dissipation rates at onset and peak normalised by the
external power, and the stress profiles P, P_eq, P_neq ahead of the tip at the peak.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import plots, results
from ..geometry import geometry_spec
from ..params import (
    Discretisation,
    Material,
    Output,
    PrenotchedLoading,
    PrenotchedRun,
    Solver,
    merge,
)
from ._common import Axis, Study, positive

#: element size of the refined band (netgen's free band)
BAND_H = 0.25
#: a pre-notched run writes its fields every this many steps (and at the end)
FIELDS_EVERY = 50


def prenotched(lambdadot: float = 0.01, tau: float = 0.1, beta: float = 5.0,
               chi: float = 15.0, band_h: float = BAND_H, quick: bool = False,
               solver: dict | None = None) -> PrenotchedRun:
    """The pre-notched run at the stretch rate ``lambdadot``: netgen's band ``band_h``, the step
    following the stretch (at most 0.005 per step) and the damage rate (BDF2, dd_target 0.1),
    and the cutting runs' solver (the coupled Newton to a squared decrement of 1e-8 |E| with
    the local solve at the damage front, from a quadratic extrapolation of d).  ``quick``: the
    reduced specimen of the cutting tests (half width 20, height 30, a0 = 5) with a coarser
    stretch step and NGSolve's expression compiler.  ``solver``: changes of the solver's
    groups."""
    geom = dict(band_h=band_h, band_mesh="free")
    load = dict(lambdadot=lambdadot, dlam_max=0.01 if quick else 0.005)
    changes = {"steps": {"dt_max": 50.0}}
    if quick:
        changes = merge(changes, {"backend": {"compile": "fast"}})
    return PrenotchedRun(material=Material(beta=beta, chi=chi, tau=tau),
                         geometry=geometry_spec("pure_shear_reduced" if quick else "pure_shear",
                                                **geom),
                         discretisation=Discretisation(),
                         solver=Solver().changed(**merge(changes, solver or {})),
                         loading=PrenotchedLoading(**load), output=Output(every=FIELDS_EVERY))


def prenotched_tau01(lambdadot: float = 0.01, quick: bool = False, **kw) -> PrenotchedRun:
    """:func:`prenotched` with tau = 0.1 (Fig. 17)."""
    return prenotched(lambdadot, 0.1, quick=quick, **kw)


def prenotched_tau100(lambdadot: float = 0.01, quick: bool = False, **kw) -> PrenotchedRun:
    """:func:`prenotched` with tau = 100 (Figs. 18, 19)."""
    return prenotched(lambdadot, 100.0, quick=quick, **kw)


class PrenotchedStudy(Study):
    """One of the two pre-notched studies (``tau`` 0.1 or 100)."""

    def __init__(self, name, tau, rates, quick_rates, profile_rates, figures, regimes=None):
        self.name, self.tau, self.figures = name, tau, figures
        self.title = (f"Pre-notched membrane stretched at several rates, tau = {tau:g} "
                      f"({figures})")
        self.axes = (Axis("rates", "stretch rates lambdadot (1/tau_d)", rates, quick_rates,
                          positive),)
        self.profile_rates = profile_rates
        self.regimes = regimes

    def add_options(self, p) -> None:
        p.add_argument("--band-h", type=float, default=BAND_H,
                       help=f"element size of netgen's band, in l_f (default {BAND_H:g})")

    def cases(self, quick, options, rates) -> dict:
        band_h = options.get("band_h") or BAND_H
        mesh = "" if band_h == BAND_H else f"_h{band_h:g}"
        return {f"{'quick_' if quick else ''}tau{self.tau:g}_rate{r:g}{mesh}":
                prenotched(r, self.tau, band_h=band_h, quick=quick) for r in rates}

    def report(self, out, store, cases, summaries, quick, rates) -> dict:
        out = Path(out)
        curves, profiles, rows = {}, {}, []
        for cname, r in zip(cases, rates):
            s = summaries.get(cname)
            if s is None or s.get("status") != "ok":
                continue
            d = Path(s["run_dir"])
            h = results.read_csv(d / "stress_stretch.csv")
            curves[r] = (np.array([x["stretch"] for x in h]), np.array([x["stress"] for x in h]))
            f = d / "peak_profiles.csv"
            if r in self.profile_rates and f.exists():
                pr = results.read_csv(f)
                profiles[r] = {k: np.array([x[k] for x in pr]) for k in ("s", "P", "P_eq",
                                                                          "P_neq")}
            po, pp = s.get("powers_at_onset") or {}, s.get("powers_at_peak") or {}
            rows.append({"lambdadot": r, "onset_stretch": s.get("onset_stretch"),
                         "onset_stress": s.get("onset_stress"),
                         "peak_stress": s.get("peak_stress"),
                         "peak_stretch": s.get("peak_stretch"),
                         **{f"onset_{k}": po.get(k) for k in ("P_ela_rel", "P_v_rel",
                                                              "P_f_rel")},
                         **{f"peak_{k}": pp.get(k) for k in ("P_ela_rel", "P_v_rel", "P_f_rel")},
                         "energy_balance_error": s.get("energy_balance_error"),
                         "steps": s.get("steps"), "wall_time_s": s.get("wall_time_s")})
        results.write_csv(out / "prenotched.csv", rows)
        if rows:
            plots.prenotched_curves(curves, rows, self.tau,
                                    out / f"stress_stretch_tau{self.tau:g}.png")
            plots.prenotched_powers(rows, self.regimes, out / f"powers_tau{self.tau:g}.png")
        if profiles:
            plots.prenotched_profiles(profiles, out / f"profiles_tau{self.tau:g}.png")
        band_h = next(iter(cases.values())).geometry.band_h if cases else BAND_H
        return {
            "tau": self.tau, "beta": 5.0, "chi": 15.0, "band_h": band_h,
            "lambdadot": [row["lambdadot"] for row in rows],
            **{k: [row[k] for row in rows] for k in ("onset_stretch", "peak_stress",
                                                     "peak_stretch", "onset_stress")},
            "powers_at_onset": [{k[6:]: row[k] for k in row if k.startswith("onset_P")}
                                for row in rows],
            "powers_at_peak": [{k[5:]: row[k] for k in row if k.startswith("peak_P")}
                               for row in rows],
            "energy_balance_error": [row["energy_balance_error"] for row in rows],
            "onset_definition": "first step with d > 1e-3 more than 0.5 l_f above the "
                                "pre-crack tip",
        }


TAU01 = PrenotchedStudy("prenotched_tau01", 0.1, (0.001, 0.003, 0.01, 0.03, 0.1), (0.03, 0.1),
                        (0.001, 0.1), "Fig. 17")
TAU100 = PrenotchedStudy("prenotched_tau100", 100.0, (0.001, 0.002, 0.004, 0.01, 0.03, 0.1),
                         (0.01, 0.1), (0.002, 0.004, 0.1), "Figs. 18-19", regimes=(0.002, 0.01))
