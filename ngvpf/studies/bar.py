"""The bar of the paper's Section 4: relaxation (Fig. 4) and rupture (Fig. 5).

**Relaxation.** beta = 1, damage off (chi = inf), tau = 1 so that time is in tau_v.  Each
level is reached by a fast exponential ramp (1e-3 tau_v) and held for 5 tau_v.  The start of
each relaxation curve is fitted with ``P = P_inf + A exp(-(t - t0)/tau_a)``, ``P_inf = l - l^-2``
the relaxed stress, from the start of the hold until the overstress has fallen to 1/e of its
initial value; ``tau_a`` is the apparent relaxation time.  The linearised relaxation time is
tau_v at every level; the apparent one falls with the level.  For an instantaneous step the
initial decay rate gives ``tau_a(0) = 3 l/(2 l^3 + 1)`` (from the material-point ODE).

**Rupture.** beta = 5, tau = 10, chi = 15; the stretch rate e0 with e0 tau_v in {0.1, 1, 10};
a 1 % modulus reduction over the central 0.2 l_f localises the damage; d = 0 at both ends;
loaded until the stress has fallen below 1e-3 of its peak after d has reached 1.  Damage onset
is where the yield function (4/(3 chi)) max psi - 1 crosses zero (interpolated between steps).
The settings (L = 40, h = 0.04 in the central 6 l_f, dlog = 4e-3 per step) are converged:
halving h or dlog or doubling L changes onset stretch and stress by less than 1e-3.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from .. import energies, plots, results
from ..geometry import geometry_spec
from ..kinematics import Sym3
from ..params import BarLoading, BarRun, Discretisation, Material, Output, staggered_solver
from ._common import Axis, Study, positive

#: the bars write their profiles every this many steps (and at the end), a time series
PROFILE_EVERY = 50


def bar_relaxation(level: float = 2.0, quick: bool = False) -> BarRun:
    """The relaxation run at the stretch ``level``.  The bar stays homogeneous (no damage, no
    weak spot), so a coarse mesh is exact; the hold step (first-order viscous update) sets the
    accuracy: 2e-3 tau_v over 5 tau_v, or 1e-2 over 2 tau_v with ``quick``."""
    return BarRun(material=Material(beta=1.0, chi=math.inf, tau=1.0),
                  geometry=geometry_spec("bar_homogeneous"),
                  discretisation=Discretisation(), solver=staggered_solver(),
                  loading=BarLoading(kind="relaxation", stretch=level, ramp_time=1e-3,
                                     hold_time=2.0 if quick else 5.0,
                                     hold_dt=1e-2 if quick else 2e-3, dlog_max=4e-3),
                  output=Output(every=PROFILE_EVERY))


#: the material of the rupture study
RUPTURE_MATERIAL = Material(beta=5.0, chi=15.0, tau=10.0)


def bar_rupture(rate_tau_v: float = 1.0, quick: bool = False, geometry: dict | None = None,
                loading: dict | None = None, solver: dict | None = None) -> BarRun:
    """The rupture run at the stretch rate ``e0 = rate_tau_v / tau_v``: the converged
    settings, or with ``quick`` the reduced bar ``bar_reduced``; ``geometry`` and ``loading``
    replace fields, ``solver`` fields of the solver's groups."""
    load = {"kind": "rate", "rate": rate_tau_v / RUPTURE_MATERIAL.tau, "dlog_max": 4e-3,
            **(loading or {})}
    return BarRun(material=RUPTURE_MATERIAL,
                  geometry=geometry_spec("bar_reduced" if quick else "bar", **(geometry or {})),
                  discretisation=Discretisation(),
                  solver=staggered_solver(**{"steps": {"balance_tol": 0.02}, **(solver or {})}),
                  loading=BarLoading(**load), output=Output(every=PROFILE_EVERY))


def homogeneous_onset_limits(material: Material) -> dict:
    """Onset stretch of a homogeneous bar, psi = 3 chi/4: relaxed (Cv = C) and instantaneous
    (Cv = I) limits."""
    def C(lam):
        return Sym3(lam * lam, 0.0, 1 / lam, 1 / lam)

    target = 0.75 * material.chi
    qs = brentq(lambda lam: energies.psi_eq(C(lam)) - target, 1 + 1e-12, 1e3)
    inst = brentq(lambda lam: energies.psi_eq(C(lam)) + energies.psi_neq(
        C(lam), Sym3(1.0, 0.0, 1.0, 1.0), material.beta) - target, 1 + 1e-12, 1e3)
    return {"quasi_static": qs, "instantaneous": inst}


def _curve(run_dir: Path, keys) -> dict:
    h = results.read_csv(Path(run_dir) / "history.csv")
    return {k: np.array([r[k] for r in h]) for k in keys}


class BarRelaxationStudy(Study):
    name = "bar_relaxation"
    title = "Relaxation of the viscoelastic bar at several stretch levels (Fig. 4)"
    figures = "Fig. 4"
    axes = (Axis("levels", "held stretches", (1.5, 2.0, 3.0, 4.0), (1.5, 2.0, 3.0, 4.0),
                 positive),)

    def cases(self, quick, options, levels) -> dict:
        return {f"level_{lev:g}": bar_relaxation(lev, quick) for lev in levels}

    def report(self, out, store, cases, summaries, quick, levels) -> dict:
        curves, fits, rows = {}, {}, []
        for (name, cfg), lev in zip(cases.items(), levels):
            s = summaries.get(name)
            if s is None or s.get("status") != "ok":
                continue
            c = _curve(s["run_dir"], ("t", "stretch", "stress"))
            curves[lev] = (np.r_[0.0, c["t"]], np.r_[1.0, c["stretch"]], np.r_[0.0, c["stress"]])
            A = s["stress_at_hold"] - s["equilibrium_stress"]
            fits[lev] = (cfg.loading.ramp_time, s["equilibrium_stress"], A, s["apparent_time"])
            rows.append({"level": lev, "stress_at_hold": s["stress_at_hold"],
                         "equilibrium_stress": s["equilibrium_stress"],
                         "apparent_time": s["apparent_time"],
                         "apparent_time_initial_slope": 3 * lev / (2 * lev ** 3 + 1),
                         "fit_points": s["fit_points"]})
        results.write_csv(Path(out) / "relaxation.csv", rows)
        if curves:
            plots.bar_relaxation(curves, fits, Path(out) / "fig4_relaxation.png")
        return {"levels": [r["level"] for r in rows],
                **{k: [r[k] for r in rows] for k in ("stress_at_hold", "equilibrium_stress",
                                                     "apparent_time",
                                                     "apparent_time_initial_slope")},
                "fit_window": "from the start of the hold until the overstress P - P_inf has "
                              "fallen to 1/e of its initial value; least squares on "
                              "log(P - P_inf)",
                "time_unit": "tau_v"}


class BarRuptureStudy(Study):
    name = "bar_rupture"
    title = "Rupture of the viscoelastic bar at several stretch rates (Fig. 5)"
    figures = "Fig. 5"
    axes = (Axis("rates", "stretch rates e0 tau_v", (0.1, 1.0, 10.0), (0.1, 1.0, 10.0),
                 positive),)

    def cases(self, quick, options, rates) -> dict:
        return {f"rate_{r:g}": bar_rupture(r, quick) for r in rates}

    def report(self, out, store, cases, summaries, quick, rates) -> dict:
        out = Path(out)
        keys = ("onset_stretch", "onset_stress", "peak_stress", "peak_stretch",
                "energy_balance_error", "band_width", "band_extent", "d_far", "rupture_stretch",
                "wall_time_s", "steps")
        table = {k: [] for k in keys}
        curves, profiles, prof_cols, done = {}, {}, {}, []
        for name, rate in zip(cases, rates):
            s = summaries.get(name)
            if s is None or s.get("status") != "ok":
                continue
            done.append(rate)
            c = _curve(s["run_dir"], ("stretch", "stress"))
            lam, P = np.r_[1.0, c["stretch"]], np.r_[0.0, c["stress"]]
            curves[rate] = (lam, P)
            results.write_columns(out / f"stress_stretch_{rate:g}.csv", stretch=lam, stress=P)
            prof = results.read_csv(Path(s["run_dir"]) / "damage_profile.csv")
            x = np.array([r["x"] for r in prof])
            d = np.array([r["d"] for r in prof])
            profiles[rate] = (x, d)
            prof_cols[f"x_{rate:g}"], prof_cols[f"d_{rate:g}"] = x, d
            for k in keys:
                table[k].append(s.get(k))
        if prof_cols:
            n = min(len(v) for v in prof_cols.values())
            results.write_columns(out / "damage_profiles.csv",
                                  **{k: v[:n] for k, v in prof_cols.items()})
        limits = homogeneous_onset_limits(RUPTURE_MATERIAL)
        if curves:
            plots.bar_rupture(curves, {"rate": done, "stretch": table["onset_stretch"],
                                       "stress": table["onset_stress"]}, profiles,
                              RUPTURE_MATERIAL.beta, limits, out / "fig5_rupture.png")
        return {"rate_tau_v": done, **table, "homogeneous_onset_limits": limits,
                "widths": "d_far: median d along the bar (damage spread homogeneously away "
                          "from the band); band_width: full width of the localised peak at "
                          "half its height above d_far (AT1: 0.29); band_extent: width where "
                          "d > d_far + 0.01 (AT1: 0.9); lengths in l_f"}


RELAXATION = BarRelaxationStudy()
RUPTURE = BarRuptureStudy()
