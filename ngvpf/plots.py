"""The paper's figures, drawn from results on disk (history CSVs, summaries, profiles).

Every function takes data and returns a :class:`matplotlib.figure.Figure`; given a ``path``
it also writes the figure there (atomically).  The figures are made without ``pyplot``, so
importing this module selects no backend: a notebook shows the returned figure, a script
saves it.  The physics knows nothing of this module.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from . import measure
from .results import save_figure


def _subplots(*args, figsize=None, layout=None, **kw):
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(*args, **kw)


def save(fig: Figure, path) -> Figure:
    """Write ``fig`` to ``path`` (its suffix gives the format)."""
    save_figure(fig, Path(path))
    return fig


def _done(fig: Figure, path) -> Figure:
    return fig if path is None else save(fig, path)


def bar_relaxation(curves: dict, fits: dict, path=None) -> Figure:
    """Fig. 4: (a) stretch and (b) nominal stress vs t/tau_v for each held level, with the
    exponential fit of the start dashed.  ``curves[level] = (t, stretch, stress)``;
    ``fits[level] = (t0, P_inf, A, tau_a)``."""
    fig, (ax1, ax2) = _subplots(1, 2, figsize=(10, 4))
    for lev, (t, lam, P) in curves.items():
        line, = ax1.plot(t, lam, label=f"$\\lambda$ = {lev:g}")
        ax2.plot(t, P, color=line.get_color(), label=f"$\\lambda$ = {lev:g}")
        t0, P_inf, A, tau_a = fits[lev]
        tt = np.linspace(t0, t0 + 3 * tau_a, 100)
        ax2.plot(tt, P_inf + A * np.exp(-(tt - t0) / tau_a), "--", color=line.get_color(),
                 lw=1)
    ax1.set_xlabel("$t/\\tau_v$"), ax1.set_ylabel("stretch $\\lambda$")
    ax2.set_xlabel("$t/\\tau_v$"), ax2.set_ylabel("nominal stress $P/\\mu_{eq}$")
    ax1.set_title("(a) applied stretch"), ax2.set_title("(b) relaxation, exp. fit dashed")
    ax2.legend()
    return _done(fig, path)


def bar_rupture(curves: dict, onset: dict, profiles: dict, beta: float, limits: dict,
                path=None) -> Figure:
    """Fig. 5: (a) nominal stress vs stretch per rate with the soft (mu_eq) and hard
    (mu_eq + mu_neq) elastic limits dashed, inset: damage profiles at rupture vs the AT1
    profile; (b) stretch and stress at damage onset vs rate.

    ``curves[rate] = (stretch, stress)``, ``onset = {"rate": [...], "stretch": [...],
    "stress": [...]}``, ``profiles[rate] = (x, d)``, ``limits = {"quasi_static": l,
    "instantaneous": l}`` (homogeneous onset stretches)."""
    fig, (ax, bx) = _subplots(1, 2, figsize=(11, 4.5))
    lmax = max(float(np.max(c[0])) for c in curves.values())
    lam = np.linspace(1, lmax, 200)
    soft = lam - lam ** -2
    ax.plot(lam, soft, "k--", lw=0.8, label="soft limit $\\mu_{eq}$")
    ax.plot(lam, (1 + beta) * soft, "k:", lw=0.8, label="hard limit $\\mu_{eq}+\\mu_{neq}$")
    for rate, (l, P) in curves.items():
        ax.plot(l, P, label=f"$\\dot\\epsilon_0\\tau_v$ = {rate:g}")
    for l, P in zip(onset["stretch"], onset["stress"]):
        if l is not None:
            ax.plot(l, P, "k*", ms=8)
    ax.set_ylim(0, 1.15 * max(float(np.max(c[1])) for c in curves.values()))
    ax.set_xlabel("stretch $\\lambda$"), ax.set_ylabel("nominal stress $P/\\mu_{eq}$")
    ax.set_title("(a) stress-stretch, onset marked *")
    ax.legend(loc="upper left", fontsize=8)
    ins = ax.inset_axes([0.62, 0.55, 0.36, 0.4])
    xs = np.linspace(-1.5, 1.5, 301)
    ins.plot(xs, np.where(np.abs(xs) <= 0.5, (1 - 2 * np.abs(xs)) ** 2, 0.0), "k", lw=1.5,
             label="AT1")
    for x, d in profiles.values():
        ins.plot(x, d, lw=1)
    ins.set_xlim(-1.5, 1.5), ins.set_ylim(0, 1.02)
    ins.set_xlabel("$x/\\ell_f$", fontsize=7), ins.set_ylabel("d", fontsize=7)
    ins.tick_params(labelsize=6)
    rates = onset["rate"]
    bx.semilogx(rates, onset["stretch"], "o-", color="C0")
    bx.axhline(limits["quasi_static"], color="C0", ls="--", lw=0.8)
    bx.axhline(limits["instantaneous"], color="C0", ls=":", lw=0.8)
    bx.set_xlabel("$\\dot\\epsilon_0\\tau_v$"), bx.set_ylabel("onset stretch", color="C0")
    b2 = bx.twinx()
    b2.semilogx(rates, onset["stress"], "s-", color="C3")
    b2.set_ylabel("onset stress $P/\\mu_{eq}$", color="C3")
    bx.set_title("(b) damage onset (dashed/dotted: homogeneous limits)")
    return _done(fig, path)


def crack_speed(t, a, summary: dict, path=None) -> Figure:
    """Fig. 6: crack speed vs crack length with the three phases (acceleration, steady,
    final) shaded, and a(t)."""
    from .measure import local_speed, resample_by_length
    t = np.asarray(t, float)
    a = np.asarray(a, float)
    fig, (ax, bx) = _subplots(1, 2, figsize=(10, 4))
    if len(t) > 3 and a[-1] > a[0] + 2:
        ag, tg = resample_by_length(t, a, 0.5)
        v = local_speed(ag, tg, 4)
        ax.plot(ag, v, "k-")
    ph = summary.get("phases")
    if ph:
        for (name, (a0, a1)), c in zip(ph.items(), ("C1", "C2", "C0")):
            ax.axvspan(a0, a1, color=c, alpha=0.15, label=name)
        ax.axhline(summary["steady_speed"], color="C2", ls="--", lw=1,
                   label=f"steady {summary['steady_speed']:.3g}")
        ax.legend(fontsize=8)
    ax.set_xlabel("crack length a / $\\ell_f$"), ax.set_ylabel("crack speed $\\dot a$")
    ax.set_title("(a) crack speed (Fig. 6)")
    bx.plot(t, a)
    bx.set_xlabel("t / $\\tau_d$"), bx.set_ylabel("a / $\\ell_f$"), bx.set_title("(b) crack length")
    return _done(fig, path)


FIELD_LABELS = {"d": "d", "udot": "$|\\dot u|$", "P_eq": "$P_{eq}$", "P_neq": "$P_{neq}$",
                "P": "$P$", "psi_neq_hat": "$\\hat\\Psi_{neq}$", "P_neq_hat": "$\\hat P_{neq}$"}


def _tip_window(data: dict, a: float, half_width: float, crop):
    """The triangles of a snapshot that overlap the window ``crop = (width, height)`` at the
    symmetry edge with the tip at 60 % of its height; returns ``(triangulation, x0, y0, h)``.
    A triangle is kept when its bounding box meets the window, so that a coarse element
    covering a corner with all its vertices outside still fills it."""
    import matplotlib.tri as mtri
    x, y, tri = data["x"], data["y"], data["tri"]
    w, h = crop
    x0, y0 = half_width - w, a - 0.6 * h
    xt, yt = x[tri], y[tri]
    keep = (xt.max(axis=1) >= x0) & (yt.max(axis=1) >= y0) & (yt.min(axis=1) <= y0 + h)
    return mtri.Triangulation(x, y, tri[keep]), x0, y0, h


def membrane_fields(data: dict, a: float, half_width: float, path=None, title: str = "",
                    names=("d", "udot", "P_eq", "P_neq", "psi_neq_hat"),
                    crop=(10.0, 25.0)) -> Figure:
    """Contour plots of snapshot fields in a window ``crop = (width, height)`` around the tip
    (the paper shows 10 x 25), the tip at 60 % of the height.  A field that is zero to
    round-off (``P_neq`` and ``psi_neq`` of an elastic run, about 1e-13) carries no
    information and gets no panel.  The layout is constrained, so that no colour bar covers
    the labels of its neighbour."""
    tr, x0, y0, h = _tip_window(data, a, half_width, crop)
    names = [n for n in names if n in data and not _round_off(data[n])]
    fig, axes = _subplots(1, len(names), figsize=(2.6 * len(names), 5), layout="constrained")
    for ax, n in zip(np.atleast_1d(axes), names):
        c = ax.tripcolor(tr, data[n], shading="gouraud", cmap="viridis")
        ax.set_xlim(x0, half_width), ax.set_ylim(y0, y0 + h)
        ax.set_aspect("equal")
        ax.set_title(FIELD_LABELS.get(n, n))
        fig.colorbar(c, ax=ax, shrink=0.6)
    if title:
        fig.suptitle(title)
    return _done(fig, path)


def _round_off(values, rel: float = 1e-9) -> bool:
    """Whether ``values`` are all zero up to round-off (of order one quantities)."""
    v = np.abs(np.asarray(values, dtype=float))
    return bool(v.size == 0 or np.nanmax(v) <= rel)


def _by(rows, key):
    out = {}
    for r in rows:
        out.setdefault(r[key], []).append(r)
    return out


def speed_vs_tau(rows, path=None) -> Figure:
    """Fig. 7: steady crack speed vs tau for each beta (the elastic tau = 0 value dashed)."""
    fig, ax = _subplots(figsize=(5.5, 4))
    el = [r for r in rows if r["tau"] == 0 and r["steady_speed"] is not None]
    for beta, rs in sorted(_by([r for r in rows if r["tau"] > 0], "beta").items()):
        rs = sorted((r for r in rs if r["steady_speed"] is not None), key=lambda r: r["tau"])
        ax.semilogx([r["tau"] for r in rs], [r["steady_speed"] for r in rs], "o-",
                    label=f"$\\beta$ = {beta:g}")
    if el:
        ax.axhline(el[0]["steady_speed"], color="k", ls="--", lw=1,
                   label=f"elastic ($\\tau$ = 0): {el[0]['steady_speed']:.3g}")
    ax.set_xlabel("$\\tau = \\tau_v/\\tau_d$"), ax.set_ylabel("steady crack speed $\\dot a$")
    ax.legend(fontsize=8), ax.set_title("Fig. 7: crack speed vs $\\tau$")
    return _done(fig, path)


def tearing_vs_tau(rows, path=None) -> Figure:
    """Fig. 12: (a) Gamma, Gamma_v, Gamma_f vs tau per beta; (b) Gamma_v and Gamma_f vs speed."""
    fig, (ax, bx) = _subplots(1, 2, figsize=(11, 4))
    ok = [r for r in rows if r["steady_speed"] is not None and r["tearing_energy"] is not None]
    for (beta, rs), ls in zip(sorted(_by([r for r in ok if r["tau"] > 0], "beta").items()),
                              ("-", "--", ":", "-.")):
        rs = sorted(rs, key=lambda r: r["tau"])
        t = [r["tau"] for r in rs]
        ax.semilogx(t, [r["tearing_energy"] for r in rs], "C0" + ls, marker="o",
                    label=f"$\\Gamma$, $\\beta$ = {beta:g}")
        ax.semilogx(t, [r["tearing_energy_viscous"] for r in rs], "C1" + ls, marker="s")
        ax.semilogx(t, [r["tearing_energy_fracture"] for r in rs], "C2" + ls, marker="^")
    if ok:
        ax.axhline(ok[0]["tearing_energy_analytic"], color="gray", lw=0.8,
                   label="eq. (25)")
    ax.set_xlabel("$\\tau$"), ax.set_ylabel("tearing energy (half domain)")
    ax.set_title("(a) $\\Gamma$ (blue), $\\Gamma_v$ (orange), $\\Gamma_f$ (green)")
    ax.legend(fontsize=7)
    v = [r["steady_speed"] for r in ok]
    bx.plot(v, [r["tearing_energy_viscous"] for r in ok], "C1s", label="$\\Gamma_v$")
    bx.plot(v, [r["tearing_energy_fracture"] for r in ok], "C2^", label="$\\Gamma_f$")
    bx.set_xlabel("steady crack speed"), bx.set_ylabel("tearing energy parts")
    bx.legend(), bx.set_title("(b) vs crack speed")
    return _done(fig, path)


def speed_vs_prestretch(rows, path=None) -> Figure:
    """Fig. 13: steady crack speed vs (a) lambda_pre and (b) tearing energy, per (beta, tau)."""
    fig, (ax, bx) = _subplots(1, 2, figsize=(11, 4))
    groups = _by(rows, "beta_tau") if rows and "beta_tau" in rows[0] else {}
    if not groups:
        for r in rows:
            groups.setdefault((r["beta"], r["tau"]), []).append(r)
    arrested_labelled = False
    for (beta, tau), rs in sorted(groups.items()):
        rs = sorted((r for r in rs if r["steady_speed"] is not None),
                    key=lambda r: r["lambda_pre"])
        lab = f"$\\beta$ = {beta:g}, $\\tau$ = {tau:g}"
        line, = ax.plot([r["lambda_pre"] for r in rs], [r["steady_speed"] for r in rs], "o-",
                        label=lab)
        stopped = [r for r in rs if r.get("arrested")]          # speed 0: crack arrested
        if stopped:
            ax.plot([r["lambda_pre"] for r in stopped], [0.0] * len(stopped), "x", ms=10,
                    color=line.get_color(),
                    label="arrested" if not arrested_labelled else None)
            arrested_labelled = True
        run = [r for r in rs if r["steady_speed"] > 0 and r["tearing_energy"] is not None]
        bx.loglog([r["tearing_energy"] for r in run], [r["steady_speed"] for r in run], "o-",
                  label=lab)
    ax.set_xlabel("$\\lambda_{pre}$"), ax.set_ylabel("steady crack speed")
    bx.set_xlabel("tearing energy $\\Gamma$"), bx.set_ylabel("steady crack speed")
    ax.legend(fontsize=8), ax.set_title("(a) vs pre-stretch"), bx.set_title("(b) vs $\\Gamma$")
    return _done(fig, path)


def tearing_vs_prestretch(rows, path=None) -> Figure:
    """Fig. 15: Gamma, Gamma_v, Gamma_f vs lambda_pre with eq. (25) as asterisks."""
    fig, ax = _subplots(figsize=(6, 4))
    groups = {}
    for r in rows:
        groups.setdefault((r["beta"], r["tau"]), []).append(r)
    ringed = False
    for ((beta, tau), rs), ls in zip(sorted(groups.items()), ("-", "--", ":")):
        rs = sorted((r for r in rs if r["tearing_energy"] is not None),
                    key=lambda r: r["lambda_pre"])
        lam = [r["lambda_pre"] for r in rs]
        ax.plot(lam, [r["tearing_energy"] for r in rs], "C0" + ls, marker="o",
                label=f"$\\Gamma$, $\\beta$={beta:g}, $\\tau$={tau:g}")
        ax.plot(lam, [r["tearing_energy_viscous"] for r in rs], "C1" + ls, marker="s")
        ax.plot(lam, [r["tearing_energy_fracture"] for r in rs], "C2" + ls, marker="^")
        lim = measure.RELEASE_DRIFT_LIMIT        # the summaries' tearing_energy_steady
        rising = [r for r in rs if r.get("tearing_energy_steady") is False]
        if rising:
            ax.plot([r["lambda_pre"] for r in rising], [r["tearing_energy"] for r in rising],
                    "o", ms=13, mfc="none", mec="r",
                    label=None if ringed else f"$-dF/da$ drifts > {lim:.0%} in the window")
            ringed = True
    analytic = {r["lambda_pre"]: r["tearing_energy_analytic"] for r in rows}
    lam = sorted(analytic)
    ax.plot(lam, [analytic[l] for l in lam], "k*", ms=9, label="eq. (25)")
    ax.set_xlabel("$\\lambda_{pre}$"), ax.set_ylabel("tearing energy (half domain)")
    ax.legend(fontsize=7)
    ax.set_title("Fig. 15: $\\Gamma$, $\\Gamma_v$ (orange), $\\Gamma_f$ (green)")
    return _done(fig, path)


def field_panels(panels, names, half_width, path=None, crop=(10.0, 25.0)) -> Figure:
    """Rows of snapshots (one per case), columns the fields ``names``, cropped around the tip.
    A field that is zero to round-off in a case (the viscous fields of an elastic run) is
    written as such instead of drawn as noise; the layout is constrained."""
    n = len(panels)
    fig, axes = _subplots(n, len(names), figsize=(2.6 * len(names), 4.2 * n), squeeze=False,
                          layout="constrained")
    for i, (label, data) in enumerate(panels):
        for j, name in enumerate(names):
            ax = axes[i, j]
            empty = ("no snapshot" if data is None or name not in data
                     else "zero (round-off)" if _round_off(data[name]) else None)
            if empty:
                ax.text(0.5, 0.5, f"{FIELD_LABELS.get(name, name)}: {empty}\n{label}",
                        ha="center", va="center", fontsize=7, transform=ax.transAxes)
                ax.set_axis_off()
                continue
            tr, x0, y0, h = _tip_window(data, float(data["a"]), half_width, crop)
            c = ax.tripcolor(tr, data[name], shading="gouraud")
            ax.set_xlim(x0, half_width), ax.set_ylim(y0, y0 + h), ax.set_aspect("equal")
            fig.colorbar(c, ax=ax, shrink=0.6)
            ax.set_title(f"{FIELD_LABELS.get(name, name)}\n{label}", fontsize=7)
    return _done(fig, path)


def prenotched_curves(curves: dict, rows, tau, path=None) -> Figure:
    """Figs. 17 / 18a: nominal stress vs stretch per rate; onset (star) and peak (circle)."""
    fig, ax = _subplots(figsize=(6, 4.5))
    by_rate = sorted(rows, key=lambda r: r["lambdadot"])
    for (rate, (l, P)), row in zip(sorted(curves.items()), by_rate):
        line, = ax.plot(l, P, label=f"$\\dot\\lambda$ = {rate:g}")
        if row["onset_stretch"] is not None:
            ax.plot(row["onset_stretch"], row["onset_stress"], "*", color=line.get_color(), ms=9)
        ax.plot(row["peak_stretch"], row["peak_stress"], "o", color=line.get_color(), mfc="none")
    ax.set_xlabel("stretch $\\lambda$"), ax.set_ylabel("nominal stress $\\bar P$")
    ax.set_title(f"pre-notched, $\\tau$ = {tau:g} (* onset, o peak)")
    ax.legend(fontsize=8)
    return _done(fig, path)


def prenotched_powers(rows, regimes, path=None) -> Figure:
    """Fig. 18b: elastic power, viscous and fracture dissipation rates normalised by the
    external power, at onset (filled) and at the peak (open), vs the stretch rate."""
    fig, ax = _subplots(figsize=(6, 4))
    rows = sorted(rows, key=lambda r: r["lambdadot"])
    x = [r["lambdadot"] for r in rows]
    for key, st, lab in (("P_ela_rel", "-", "$P_{ela}$"), ("P_v_rel", ":", "$P_v$"),
                         ("P_f_rel", "--", "$P_f$")):
        ax.semilogx(x, [r[f"onset_{key}"] for r in rows], "k" + st, marker="o",
                    label=lab + " onset")
        ax.semilogx(x, [r[f"peak_{key}"] for r in rows], "C3" + st, marker="o", mfc="none",
                    label=lab + " peak")
    if regimes:
        lo, hi = regimes
        ax.axvspan(min(x) / 1.5, lo, color="C1", alpha=0.12)
        ax.axvspan(lo, hi, color="C0", alpha=0.12)
        ax.axvspan(hi, max(x) * 1.5, color="C2", alpha=0.12)
    ax.set_xlabel("$\\dot\\lambda$"), ax.set_ylabel("power / $P_{ext}$")
    ax.legend(fontsize=7, ncol=2), ax.set_title("Fig. 18b: powers (regimes shaded)")
    return _done(fig, path)


def prenotched_profiles(profiles: dict, path=None) -> Figure:
    """Fig. 19: P, P_eq, P_neq (e1 x e1) along the symmetry edge ahead of the tip at the peak."""
    fig, ax = _subplots(figsize=(6, 4))
    for (rate, pr), c in zip(sorted(profiles.items()), ("C0", "C1", "C2", "C3")):
        ax.plot(pr["s"], pr["P"], c + "-", label=f"P, $\\dot\\lambda$ = {rate:g}")
        ax.plot(pr["s"], pr["P_eq"], c + "--")
        ax.plot(pr["s"], pr["P_neq"], c + ":")
    ax.set_xlabel("distance ahead of the tip"), ax.set_ylabel("stress (e1 e1)")
    ax.set_title("Fig. 19: P (solid), $P_{eq}$ (dashed), $P_{neq}$ (dotted)")
    ax.legend(fontsize=8)
    return _done(fig, path)


def scaling(rows, slopes: dict, path=None) -> Figure:
    """Time per coupled Newton iteration (and its parts) against dofs, log-log (bench)."""
    n = np.array([r["dofs"] for r in rows], dtype=float)
    fig, ax = _subplots(figsize=(5.5, 4))
    for k, mk in (("iteration", "o-"), ("assembly", "s--"), ("factorisation", "^--"),
                  ("cv_update", "v:")):
        ax.loglog(n, [r[f"t_{k}_s"] for r in rows], mk, label=f"{k} (p = {slopes[k]:.2f})")
    ax.loglog(n, rows[0]["t_iteration_s"] * (n / n[0]) ** 1.2, "k-", lw=0.6, label="dofs^1.2")
    ax.set_xlabel("dofs (u + d)")
    ax.set_ylabel("time [s]")
    ax.legend(fontsize=8)
    return _done(fig, path)


def scaling_steps(cases: dict, path=None) -> Figure:
    """Wall time per propagation step and per Newton iteration against dofs, log-log, one
    colour per case, with the fitted exponents and a dofs^1.2 line from each case's coarsest
    band (bench, ``--steps``).  ``cases[name] = {"tau", "rows", "exponents"}``."""
    fig, ax = _subplots(figsize=(5.5, 4))
    for i, c in enumerate(cases.values()):
        rows, p = c["rows"], c["exponents"]
        n = np.array([r["dofs"] for r in rows], dtype=float)
        col = f"C{i}"
        ax.loglog(n, [r["t_step_s"] for r in rows], "o-", color=col,
                  label=f"tau {c['tau']:g}: per step (p = {p['t_step_s']:.2f})")
        ax.loglog(n, [r["t_per_newton_s"] for r in rows], "s--", color=col, mfc="none",
                  label=f"tau {c['tau']:g}: per iteration (p = {p['t_per_newton_s']:.2f})")
        ax.loglog(n, rows[0]["t_step_s"] * (n / n[0]) ** 1.2, ":", color=col, lw=0.8,
                  label="dofs^1.2" if i == 0 else None)
    ax.set_xlabel("dofs (u + d)")
    ax.set_ylabel("wall time [s]")
    ax.legend(fontsize=7)
    return _done(fig, path)


def klp_speed_prestretch(rows, path=None) -> Figure:
    """The KLP cutting study: (a) steady crack speed in mm/s and (b) tearing energy in J/m^2
    against lambda_pre, VHB 4910 beside the neo-Hookean material of its linearisation; in (b)
    each material's pure-shear energy release (eq. (25) and its generalisation) dashed."""
    fig, (ax, bx) = _subplots(1, 2, figsize=(11, 4))
    labels = {"klp": "VHB 4910 (KLP)", "neohooke": "neo-Hookean, same linearisation"}
    for (name, rs), colour in zip(sorted(_by(rows, "material").items()), ("C0", "C1")):
        rs = sorted(rs, key=lambda r: r["lambda_pre"])
        run = [r for r in rs if r.get("speed_mm_s") is not None]
        ax.plot([r["lambda_pre"] for r in run], [r["speed_mm_s"] for r in run], "o-",
                color=colour, label=labels.get(name, name))
        gam = [r for r in rs if r.get("tearing_energy_J_m2") is not None]
        bx.plot([r["lambda_pre"] for r in gam], [r["tearing_energy_J_m2"] for r in gam], "o-",
                color=colour, label=f"{labels.get(name, name)}: run")
        bx.plot([r["lambda_pre"] for r in rs], [r["tearing_energy_analytic_J_m2"] for r in rs],
                "*--", color=colour, label="pure-shear release")
    ax.set_xlabel("$\\lambda_{pre}$"), ax.set_ylabel("steady crack speed [mm/s]")
    bx.set_xlabel("$\\lambda_{pre}$"), bx.set_ylabel("tearing energy $\\Gamma$ [J/m$^2$]")
    ax.legend(fontsize=8), bx.legend(fontsize=7)
    ax.set_title("(a) crack speed"), bx.set_title("(b) tearing energy")
    return _done(fig, path)


def klp_prenotched_curves(curves: dict, rows, path=None) -> Figure:
    """The pre-notched KLP study: nominal stress in kPa against the stretch per rate, VHB 4910
    (solid) beside the neo-Hookean material of its linearisation (dashed); onset (star) and
    peak (circle).  ``curves``: ``(material, lambdadot) -> (stretch, stress in kPa)``."""
    fig, ax = _subplots(figsize=(6.5, 4.5))
    rates = sorted({rate for _, rate in curves})
    colours = {rate: f"C{i % 10}" for i, rate in enumerate(rates)}
    style = {"klp": ("-", "VHB 4910 (KLP)"), "neohooke": ("--", "neo-Hookean")}
    marks = {(r["material"], r["lambdadot"]): r for r in rows}
    for (material, rate), (lam, P) in sorted(curves.items()):
        ls, label = style.get(material, (":", material))
        ax.plot(lam, P, ls, color=colours[rate],
                label=f"{label}, $\\dot\\lambda$ = {rate:g}/$\\tau_d$")
        r = marks.get((material, rate))
        if r is None:
            continue
        if r.get("onset_stretch") is not None and r.get("onset_stress_kPa") is not None:
            ax.plot(r["onset_stretch"], r["onset_stress_kPa"], "*", color=colours[rate], ms=9)
        if r.get("peak_stretch") is not None and r.get("peak_stress_kPa") is not None:
            ax.plot(r["peak_stretch"], r["peak_stress_kPa"], "o", color=colours[rate],
                    mfc="none")
    ax.set_xlabel("stretch $\\lambda$"), ax.set_ylabel("nominal stress $\\bar P$ [kPa]")
    ax.set_title("pre-notched (* onset, o peak)")
    ax.legend(fontsize=7)
    return _done(fig, path)
