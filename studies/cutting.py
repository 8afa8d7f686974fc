"""Relaxed-sample cutting (paper Section 5.2, Figs. 6 and 7): one run.

The half pure-shear membrane [0, 40] x [0, 100] is pre-stretched to lambda_pre with Cv = C,
the cut y <= 10 on the symmetry edge is inserted (d raised to 1 with Cv frozen), and the crack
runs up the symmetry edge at fixed clamp displacement until its tip reaches a = 95.  The tip is
where d = 0.5 on the symmetry edge (interpolated); the steady speed is the slope of a(t) over
the constant-speed phase, found automatically (the local speed stays within 3 % of its mean);
the tearing energy is Gamma = -dF/da over that phase, split into Gamma_v = dD_v/da and
Gamma_f = d(W_f + D_d)/da, against eq. (25), 20 (lambda^2 + lambda^-2 - 2) for the half domain.

    python studies/cutting.py [--quick] [--out DIR] [--lambda-pre L] [--beta B] [--chi C]
                              [--tau T] [--band-h H] [--band-mesh free|structured]
                              [--band-h-across HX] [--order P]
                              [--dt DT] [--a-stop A]
                              [--t-max T]
                              [--insert-viscous frozen|relaxed]
                              [--resume] [--overwrite] [--checkpoint-every N]

Writes ``DIR/config.json``, ``DIR/history.csv``, ``DIR/summary.json`` (``steady_speed``,
``tearing_energy``, ``tearing_energy_viscous``, ``tearing_energy_fracture``,
``tearing_energy_analytic``, ``energy_balance_error``, ``dofs``, ``steps``, ``wall_time_s``,
the phases of Fig. 6), ``DIR/fig6_speed.png`` and ``DIR/crack.csv``.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ngvpf import plots, results  # noqa: E402
from ngvpf.geometry import geometry_spec  # noqa: E402
from ngvpf.params import CuttingLoading, CuttingRun, Discretisation, Material, Solver  # noqa: E402
from ngvpf.runner import run  # noqa: E402
from ngvpf.study import main_guard, progress_printer, study_parser  # noqa: E402

#: the default run: elastic limit of the paper's base case (chi = 15, lambda_pre = 2)
DEFAULTS = dict(lambda_pre=2.0, beta=5.0, chi=15.0, tau=0.0, order=1, dt=None)


def cutting_config(lambda_pre=2.0, beta=5.0, chi=15.0, tau=0.0, band_h=None, order=1,
                   dt=None, quick=False, band_mesh=None,
                   band_diagonal=None, band_h_across=None, specimen=None,
                   **solver_changes) -> CuttingRun:
    """The cutting run with the given parameters.

    ``dt = None`` lets the step follow the damage rate (``dd_target``); a number fixes the step
    (for convergence sequences).  ``specimen``: a spec of ``geometries/`` or the path of a
    spec file (:func:`ngvpf.geometry.geometry_spec`); by default ``pure_shear``, the paper's,
    or with ``quick`` ``pure_shear_reduced``, a reduced specimen for tests and demos (half
    width 20, height 30, initial crack 5, band 1.5 wide, crack stopped at a = 20), not the
    paper's.  The band options (``band_h`` ...) replace the specimen's; ``None`` keeps them
    (``pure_shear``: rectangles 0.25 along x 0.154 across the crack line, alternating
    diagonals); a ``band_h`` or ``band_mesh`` without ``band_h_across`` gives squares
    (:func:`ngvpf.geometry.geometry_spec`).
    A band coarser than 0.25 is not a shortcut: at 0.5 the crack does not run at all at
    lambda_pre = 2 (the tip is too blunt to reach the damage threshold).
    """
    geom = {k: v for k, v in dict(band_h=band_h, band_mesh=band_mesh,
                                  band_diagonal=band_diagonal,
                                  band_h_across=band_h_across).items() if v is not None}
    if specimen is None:
        specimen = "pure_shear_reduced" if quick else "pure_shear"
    load = dict(lambda_pre=lambda_pre)
    # converged step control: BDF2 with at most ~0.1 change of d per step (tested: 0.25 % from
    # the dt -> 0 limit in the crack growth time; backward Euler needs 40x more steps for that).
    # The coupled Newton stops at a squared decrement of 1e-8 |E|.  Against 1e-10 (stops 19-24)
    # the time to reach a crack length moves by at most 2.6e-4 (elastic) and 2.8e-4 (viscous)
    # relative over a = 10 -> 45, about a tenth of the step's error of 0.25 %, and the steady
    # speeds of the full runs by 2e-5 and 9e-5; 1e-10 had moved it by 1.5e-5 against 1e-14
    # (bench/PERFORMANCE.md, "Stop 19" and "Stop 25")
    # Each step starts from d extrapolated quadratically (stop 26: a quarter fewer Newton
    # iterations per step than the linear extrapolation), and the coupled solve from a local
    # one within 1.5 of the damage front (stop 29: one global Newton iteration per step on
    # every band instead of 1.2-2.4, bench/PERFORMANCE.md).
    solver = dict(dt0=1e-3, dt_max=0.2, scheme="coupled", compile="real", time_scheme="bdf2",
                  dd_target=0.1, dd_max=0.2, newton_tol=1e-8, predictor_d_order=2,
                  local_radius=1.5)
    if quick:
        load.update(a_stop=20.0, snapshots=(15.0,))
        solver.update(compile="fast")
    if dt is not None:
        # fixed step, as in the paper: no damage-rate control and no per-step energy check;
        # a step that still fails is cut, and the next ones double back to dt (with
        # dt_grow = 1 a single cut at the start of propagation kept the whole run at dt/32)
        solver.update(dt0=dt, dt_max=dt, dt_grow=2.0, dd_max=1.0, dd_target=1.0,
                      balance_tol=1.0)
    solver.update(solver_changes)
    return CuttingRun(material=Material(beta=beta, chi=chi, tau=tau),
                      geometry=geometry_spec(specimen, **geom),
                      discretisation=Discretisation(order_u=order),
                      solver=Solver(**solver), loading=CuttingLoading(**load))


def write_crack_outputs(out: Path, summary: dict):
    h = [r for r in results.read_csv(out / "history.csv") if r["phase"] == "propagation"]
    t = [r["t"] for r in h]
    a = [r["a"] for r in h]
    results.write_columns(out / "crack.csv", t=t, a=a)
    plots.crack_speed(t, a, summary, out / "fig6_speed.png")


def main(argv=None):
    p = study_parser("cutting", __doc__.split("\n")[0])
    p.add_argument("--lambda-pre", type=float, default=DEFAULTS["lambda_pre"])
    p.add_argument("--beta", type=float, default=DEFAULTS["beta"])
    p.add_argument("--chi", type=float, default=DEFAULTS["chi"])
    p.add_argument("--tau", type=float, default=DEFAULTS["tau"])
    p.add_argument("--specimen", default=None,
                   help="a spec of geometries/ or the path of a .toml spec file (default: "
                        "pure_shear, the paper's; quick: pure_shear_reduced)")
    p.add_argument("--band-h", type=float, default=None,
                   help="element size in the band, along the crack line (default: the "
                        "specimen's, pure_shear 0.25)")
    p.add_argument("--band-mesh", choices=("free", "structured"), default=None,
                   help="band meshed by netgen (free) or in cells cut by a diagonal "
                        "(structured); default: the specimen's, pure_shear structured")
    p.add_argument("--band-diagonal", choices=("alternating", "rising", "falling"),
                   default=None,
                   help="the diagonal of a structured band's squares (default: the "
                        "specimen's, pure_shear alternating)")
    p.add_argument("--band-h-across", type=float, default=None,
                   help="column width of a structured band, across the crack line (default: "
                        "the specimen's, pure_shear 0.154; squares if --band-h or "
                        "--band-mesh is given)")
    p.add_argument("--order", type=int, default=DEFAULTS["order"])
    p.add_argument("--dt", type=float, default=DEFAULTS["dt"],
                   help="fixed time step (default: adaptive)")
    p.add_argument("--a-stop", type=float, default=None,
                   help="crack length that ends the run (default: height - 5; quick: 20)")
    p.add_argument("--t-max", type=float, default=None,
                   help="largest propagation time, a safeguard for slow cracks (default: "
                        f"{CuttingLoading.t_max:g})")
    p.add_argument("--insert-viscous", choices=("frozen", "relaxed"), default="frozen",
                   help="Cv while the cut is inserted: frozen (the paper) or relaxed (Cv = C)")
    args = p.parse_args(argv)
    cfg = cutting_config(args.lambda_pre, args.beta, args.chi, args.tau, args.band_h,
                         args.order, args.dt, quick=args.quick, band_mesh=args.band_mesh,
                         band_diagonal=args.band_diagonal, band_h_across=args.band_h_across,
                         specimen=args.specimen)
    if args.a_stop is not None:
        cfg = cfg.replace(loading=cfg.loading.replace(a_stop=args.a_stop))
    if args.t_max is not None:
        cfg = cfg.replace(loading=cfg.loading.replace(t_max=args.t_max))
    if args.insert_viscous != cfg.loading.insert_viscous:
        cfg = cfg.replace(loading=cfg.loading.replace(insert_viscous=args.insert_viscous))
    log = None if args.quiet else progress_printer("cutting")
    res = run(cfg, args.out, overwrite=args.overwrite, resume=args.resume, log=log,
              threads=args.threads, checkpoint_every=args.checkpoint_every)
    write_crack_outputs(args.out, res.summary)
    s = res.summary
    print(f"steady speed {s.get('steady_speed')}, tearing energy {s.get('tearing_energy')} "
          f"(analytic {s['tearing_energy_analytic']:.4g}), {s['steps']} steps, "
          f"{s['wall_time_s']:.0f} s -> {args.out}")
    if s.get("tearing_energy_steady") is False:
        print(f"note: -dF/da changes by {100 * s['tearing_energy_drift']:+.1f} % between the "
              f"halves of the steady window, so the tearing energy is not yet the steady one: "
              f"the wake behind the tip "
              f"is still recovering (its length is about v tau (1 + beta) = "
              f"{s['steady_speed'] * s['tau'] * (1 + s['beta']):.3g}; see the README)")
    numerics = s.get("numerics", {})
    if "band" in numerics:
        print(f"note: {numerics['band']['note']}")
    band = numerics.get("viscous_band")
    if band is not None and not band["within_2_percent"]:
        print(f"note: {band['note']}")


if __name__ == "__main__":
    main_guard(main)
