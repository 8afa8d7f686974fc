"""The paper's figures, drawn from results on disk (history CSVs, summaries, profiles).

Every function takes data, returns nothing and writes a PNG atomically; the physics knows
nothing of this module.
"""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .results import save_figure  # noqa: E402


def _done(fig, path):
    save_figure(fig, Path(path))
    plt.close(fig)


def bar_relaxation(curves: dict, fits: dict, path):
    """Fig. 4: (a) stretch and (b) nominal stress vs t/tau_v for each held level, with the
    exponential fit of the start dashed.  ``curves[level] = (t, stretch, stress)``;
    ``fits[level] = (t0, P_inf, A, tau_a)``."""
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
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
    _done(fig, path)


def bar_rupture(curves: dict, onset: dict, profiles: dict, beta: float, limits: dict, path):
    """Fig. 5: (a) nominal stress vs stretch per rate with the soft (mu_eq) and hard
    (mu_eq + mu_neq) elastic limits dashed, inset: damage profiles at rupture vs the AT1
    profile; (b) stretch and stress at damage onset vs rate.

    ``curves[rate] = (stretch, stress)``, ``onset = {"rate": [...], "stretch": [...],
    "stress": [...]}``, ``profiles[rate] = (x, d)``, ``limits = {"quasi_static": l,
    "instantaneous": l}`` (homogeneous onset stretches)."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5))
    lmax = max(float(np.max(c[0])) for c in curves.values())
    lam = np.linspace(1, lmax, 200)
    soft = lam - lam ** -2
    ax.plot(lam, soft, "k--", lw=0.8, label="soft limit $\\mu_{eq}$")
    ax.plot(lam, (1 + beta) * soft, "k:", lw=0.8, label="hard limit $\\mu_{eq}+\\mu_{neq}$")
    for rate, (l, P) in curves.items():
        ax.plot(l, P, label=f"$\\dot\\epsilon_0\\tau_v$ = {rate:g}")
    for r, l, P in zip(onset["rate"], onset["stretch"], onset["stress"]):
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
    for rate, (x, d) in profiles.items():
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
    _done(fig, path)
