"""Figures of a single run or of a sweep, from what is on disk (``ngvpf plot DIR``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import plots, results
from ..params import run_from_dict


def plot_run(run_dir: Path) -> list[Path]:
    """The figures of a run directory by its kind: a cutting run's Fig. 6 (and ``crack.csv``),
    the stress-stretch curve of a pre-notched or bar run, a relaxation curve.  Returns the
    files written."""
    d = Path(run_dir)
    cfg = run_from_dict(results.read_json(d / "config.json"))
    summary = results.read_json(d / "summary.json") if (d / "summary.json").exists() else {}
    h = results.read_csv(d / "history.csv")
    if cfg.kind == "cutting":
        from .cutting import write_crack_outputs
        write_crack_outputs(d, summary)
        return [d / "crack.csv", d / "fig6_speed.png"]
    t = np.array([r["t"] for r in h])
    lam = np.array([r["stretch"] for r in h])
    P = np.array([r["stress"] for r in h])
    if cfg.kind == "bar" and cfg.loading.kind == "relaxation":
        tau_a = summary.get("apparent_time")
        fits = {}
        if tau_a:
            fits = {cfg.loading.stretch: (cfg.loading.ramp_time, summary["equilibrium_stress"],
                                          summary["stress_at_hold"]
                                          - summary["equilibrium_stress"], tau_a)}
        fig = plots.bar_relaxation({cfg.loading.stretch: (np.r_[0.0, t], np.r_[1.0, lam],
                                                          np.r_[0.0, P])}, fits)
        f = d / "relaxation.png"
    else:
        row = {"lambdadot": getattr(cfg.loading, "lambdadot", 0.0),
               "onset_stretch": summary.get("onset_stretch"),
               "onset_stress": summary.get("onset_stress"),
               "peak_stretch": summary.get("peak_stretch", float(lam[np.argmax(P)])),
               "peak_stress": summary.get("peak_stress", float(P.max()))}
        fig = plots.prenotched_curves({row["lambdadot"]: (lam, P)}, [row], cfg.material.tau)
        f = d / "stress_stretch.png"
    plots.save(fig, f)
    return [f]


#: the summary values a sweep's figure shows by default, the first the table has: the crack
#: speed of cutting runs, the peak stress of pre-notched ones, the onset of bar ruptures, the
#: apparent time of relaxations
SWEEP_Y = ("steady_speed", "peak_stress", "onset_stretch", "apparent_time")


def plot_sweep(sweep_dir: Path, y: str | None = None) -> list[Path]:
    """``sweep.png``: a summary value (``y``; by default the first of :data:`SWEEP_Y` that the
    table has) against the first grid key, one line per value of the second.  Returns the
    file written."""
    d = Path(sweep_dir)
    info = results.read_json(d / "sweep.json")
    rows = [r for r in results.read_csv(d / "sweep.csv") if r.get("status") == "ok"]
    keys = info["keys"]
    if y is None:
        y = next((k for k in SWEEP_Y if rows and isinstance(rows[0].get(k), float)), None)
    if y is None or not rows:
        raise ValueError(f"{d}: nothing to plot (no finished run with a numeric {y!r})")
    x = keys[0]
    groups = {}
    for r in rows:
        groups.setdefault(r[keys[1]] if len(keys) > 1 else "", []).append(r)
    fig, ax = plots._subplots(figsize=(5.5, 4))
    for g, rs in sorted(groups.items(), key=lambda kv: str(kv[0])):
        rs = sorted(rs, key=lambda r: r[x])
        ax.plot([r[x] for r in rs], [r[y] for r in rs], "o-",
                label=f"{keys[1]} = {g}" if len(keys) > 1 else None)
    ax.set_xlabel(x), ax.set_ylabel(y)
    if len(keys) > 1:
        ax.legend(fontsize=8)
    f = d / "sweep.png"
    plots.save(fig, f)
    return [f]
