"""Relaxed-sample cutting (paper Section 5.2, Figs. 6 and 7): the preset and the one-run study.

The half pure-shear membrane [0, 40] x [0, 100] is pre-stretched to lambda_pre with Cv = C,
the cut y <= 10 on the symmetry edge is inserted (d raised to 1 with Cv frozen), and the crack
runs up the symmetry edge at fixed clamp displacement until its tip reaches a = 95.  The tip is
where d = 0.5 on the symmetry edge (interpolated); the steady speed is the slope of a(t) over
the constant-speed phase, found automatically (the local speed stays within 3 % of its mean);
the tearing energy is Gamma = -dF/da over that phase, split into Gamma_v = dD_v/da and
Gamma_f = d(W_f + D_d)/da, against eq. (25), 20 (lambda^2 + lambda^-2 - 2) for the half domain.

The run writes ``config.json``, ``history.csv``, ``summary.json`` (``steady_speed``,
``tearing_energy`` and its parts, ``tearing_energy_analytic``, ``energy_balance_error``, the
phases of Fig. 6), ``fields/`` (the ParaView series), and the study adds ``crack.csv`` and
``fig6_speed.png``.
"""
from __future__ import annotations

from pathlib import Path

from .. import plots, results
from ..geometry import geometry_spec
from ..params import CuttingLoading, CuttingRun, Discretisation, Material, Output, Solver, merge
from ..progress import LOG
from ._common import Study

#: the crack lengths at which a full-size cutting run writes its fields (a = 50 is the
#: paper's tip-field figures'); a quick run writes at a = 15
SNAPSHOTS = (30.0, 50.0, 70.0)


def cutting(lambda_pre: float = 2.0, beta: float = 5.0, chi: float = 15.0, tau: float = 0.0,
            band_h: float | None = None, order: int = 1, dt: float | None = None,
            quick: bool = False, band_mesh: str | None = None, band_diagonal: str | None = None,
            band_h_across: float | None = None, specimen: str | None = None,
            solver: dict | None = None, crack_lips: str | None = None) -> CuttingRun:
    """The cutting run with the given parameters, at the recommended numerics.

    Parameters
    ----------
    lambda_pre, beta, chi, tau : float
        Pre-stretch and material (the paper's base case: 2, 5, 15; tau = 0 is its elastic
        case).
    band_h, band_mesh, band_diagonal, band_h_across
        The band of the specimen (``None`` keeps the specimen's: for ``pure_shear``,
        rectangles 0.25 along x 0.154 across the crack line, alternating diagonals); a
        ``band_h`` or ``band_mesh`` without ``band_h_across`` gives squares
        (:func:`ngvpf.geometry.geometry_spec`).  A band coarser than 0.25 is not a shortcut:
        at 0.5 the crack does not run at lambda_pre = 2.
    order : int
        Polynomial order of the displacements.
    dt : float or None
        ``None``: the step follows the damage rate (BDF2, at most about 0.1 change of d per
        step); a number fixes the step (for convergence sequences).
    quick : bool
        The reduced specimen ``pure_shear_reduced`` (half width 20, height 30, initial crack
        5, band 1.5 wide, crack stopped at a = 20; for tests and demos, not the paper's), with
        NGSolve's expression compiler instead of C++ code.
    specimen : str or None
        A spec of ``geometries/`` or the path of a spec file (default ``pure_shear``, the
        paper's, or ``pure_shear_reduced`` with ``quick``).
    solver : dict or None
        Changes of the solver's groups, e.g. ``{"steps": {"dd_target": 0.05}}``.
    crack_lips : str or None
        ``"bonded"`` or ``"open"`` (``discretisation.crack_lips``; ``None``: bonded for P1,
        open for higher orders).
    """
    geom = {k: v for k, v in dict(band_h=band_h, band_mesh=band_mesh,
                                  band_diagonal=band_diagonal,
                                  band_h_across=band_h_across).items() if v is not None}
    if specimen is None:
        specimen = "pure_shear_reduced" if quick else "pure_shear"
    load = dict(lambda_pre=lambda_pre)
    out = dict(at_crack_lengths=SNAPSHOTS)
    changes: dict = {}
    if quick:
        load.update(a_stop=20.0)
        out.update(at_crack_lengths=(15.0,))
        changes = {"backend": {"compile": "fast"}}
    if dt is not None:
        # fixed step, as in the paper: no damage-rate control and no per-step energy check;
        # a step that still fails is cut, and the next ones double back to dt
        changes = merge(changes, {"steps": dict(dt0=dt, dt_max=dt, dt_grow=2.0, dd_max=1.0,
                                                dd_target=1.0, balance_tol=1.0)})
    return CuttingRun(material=Material(beta=beta, chi=chi, tau=tau),
                      geometry=geometry_spec(specimen, **geom),
                      discretisation=Discretisation(order_u=order, crack_lips=crack_lips),
                      solver=Solver().changed(**merge(changes, solver or {})),
                      loading=CuttingLoading(**load), output=Output(**out))


#: the paper's Appendix step: tol_u = tol_d = 1e-3 on the rates |u^j - u^(j-1)|/dt and
#: |d^j - d^(j-1)|/dt, i.e. 1e-3 dt on the changes; the step dt = 0.04
PAPER_DT = 0.04


def cutting_paper(tau: float = 0.0, beta: float = 5.0, quick: bool = False,
                  **params) -> CuttingRun:
    """The paper-faithful cutting run (its Appendix): P1 on netgen's band h 0.1, the staggered
    u-Cv / d alternation with tolerances 1e-3 on the rates, Cv by Lawson's explicit RK5,
    backward Euler, fixed dt 0.04 (the benchmarks' baseline).  Not the paper's: a cut step
    doubles back to dt, and there is no per-step energy check."""
    solver = {"tolerances": {"stagger_tol": 1e-3 * PAPER_DT, "cv_tol": 1e-3 * PAPER_DT},
              "scheme": {"coupling": "staggered", "time": "euler", "viscous": "rk5",
                         "local_radius": 0.0}}
    return cutting(tau=tau, beta=beta, band_h=0.1, band_mesh="free", dt=PAPER_DT,
                   quick=quick, solver=solver, **params)


def case_name(beta: float, tau: float, lam: float = 2.0, quick: bool = False) -> str:
    """The name of a cutting case in the shared case store."""
    return f"{'quick_' if quick else ''}lam{lam:g}_beta{beta:g}_tau{tau:g}"


def write_crack_outputs(out: Path, summary: dict) -> None:
    """``crack.csv`` (t, a of the propagation) and ``fig6_speed.png`` of a cutting run."""
    h = [r for r in results.read_csv(out / "history.csv") if r["phase"] == "propagation"]
    t = [r["t"] for r in h]
    a = [r["a"] for r in h]
    results.write_columns(out / "crack.csv", t=t, a=a)
    plots.crack_speed(t, a, summary, out / "fig6_speed.png")


class CuttingStudy(Study):
    """One cutting run (the main job): Fig. 6 and the steady speed."""

    name = "cutting"
    title = "Relaxed-sample cutting: one run, Fig. 6 (crack speed) and the tearing energy"
    figures = "Fig. 6"
    single = True

    def add_options(self, p) -> None:
        p.add_argument("--lambda-pre", type=float, default=2.0, help="pre-stretch (default 2)")
        p.add_argument("--beta", type=float, default=5.0, help="mu_neq/mu_eq (default 5)")
        p.add_argument("--chi", type=float, default=15.0,
                       help="G_c/(l_f mu_eq) (default 15)")
        p.add_argument("--tau", type=float, default=0.0,
                       help="tau_v/tau_d (default 0, the elastic case)")
        p.add_argument("--specimen", default=None,
                       help="a spec of geometries/ or a .toml spec file (default pure_shear, "
                            "the paper's; quick: pure_shear_reduced)")
        p.add_argument("--band-h", type=float, default=None,
                       help="element size in the band along the crack line, in l_f "
                            "(default: the specimen's, 0.25)")
        p.add_argument("--band-mesh", choices=("free", "structured"), default=None,
                       help="band meshed by netgen (free) or in cells cut by a diagonal "
                            "(structured; default: the specimen's, structured)")
        p.add_argument("--band-diagonal", choices=("alternating", "rising", "falling"),
                       default=None, help="diagonal of a structured band's cells (default: "
                                          "the specimen's, alternating)")
        p.add_argument("--band-h-across", type=float, default=None,
                       help="column width of a structured band across the crack line, in l_f "
                            "(default: the specimen's, 0.154; squares with --band-h or "
                            "--band-mesh)")
        p.add_argument("--order", type=int, default=1,
                       help="polynomial order of the displacements (default 1)")
        p.add_argument("--crack-lips", choices=("bonded", "open"), default=None,
                       help="u1 = 0 on the whole symmetry edge (bonded) or only where the crack "
                            "is not broken (open; default: bonded for order 1, open above)")
        p.add_argument("--dt", type=float, default=None,
                       help="fixed time step in tau_d (default: adaptive)")
        p.add_argument("--a-stop", type=float, default=None,
                       help="crack length that ends the run, in l_f (default: height - 5; "
                            "quick: 20)")
        p.add_argument("--t-max", type=float, default=None,
                       help="largest propagation time in tau_d, a safeguard for slow cracks "
                            f"(default {CuttingLoading.t_max:g})")
        p.add_argument("--insert-viscous", choices=("frozen", "relaxed"), default=None,
                       help="Cv while the cut is inserted: frozen (the paper, default) or "
                            "relaxed (Cv = C)")

    def cases(self, quick, options, **axes) -> dict:
        o = dict(options)
        cfg = cutting(o.get("lambda_pre", 2.0), o.get("beta", 5.0), o.get("chi", 15.0),
                      o.get("tau", 0.0), o.get("band_h"), o.get("order", 1), o.get("dt"),
                      quick=quick, band_mesh=o.get("band_mesh"),
                      band_diagonal=o.get("band_diagonal"),
                      band_h_across=o.get("band_h_across"), specimen=o.get("specimen"),
                      crack_lips=o.get("crack_lips"))
        load = {k: o[k] for k in ("a_stop", "t_max", "insert_viscous") if o.get(k) is not None}
        if load:
            cfg = cfg.replace(loading=cfg.loading.replace(**load))
        return {"cutting": cfg}

    def report(self, out, store, cases, summaries, quick, **axes) -> dict:
        s = summaries["cutting"]
        if s.get("status") not in ("ok", "failed"):
            LOG.error(f"cutting: {s.get('status')}: {s.get('reason')}")
            return s
        write_crack_outputs(Path(out), s)
        speed = s.get("steady_speed")
        LOG.info(f"steady speed {speed if speed is None else f'{speed:.4g}'}, tearing energy "
                 f"{s.get('tearing_energy')} (analytic {s['tearing_energy_analytic']:.4g}), "
                 f"{s['steps']} steps, {s['wall_time_s']:.0f} s -> {out}")
        if s.get("tearing_energy_steady") is False:
            LOG.info(f"note: -dF/da changes by {100 * s['tearing_energy_drift']:+.1f} % between "
                     f"the halves of the steady window, so the tearing energy is not yet the "
                     f"steady one: the wake behind the tip is still recovering (its length is "
                     f"about v tau (1 + beta) = "
                     f"{s['steady_speed'] * s['tau'] * (1 + s['beta']):.3g})")
        return s


STUDY = CuttingStudy()
