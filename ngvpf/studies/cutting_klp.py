"""Beyond the paper: the cutting test of VHB 4910 (the Kumar-Lopez-Pamies material) in
physical units, beside the neo-Hookean material of the same linearisation.

For each pre-stretch two cutting runs with the same ``[physical]`` constants (``G_c``,
``l_f``, ``tau_d``; ``mu_eq``, ``mu_neq`` and ``tau_v`` from the material): one with the
``[klp]`` section (the VHB 4910 constants of Kumar and Lopez-Pamies, or ``--set
klp.KEY=VALUE``), one without it, i.e. the Gaussian material with the same small-strain moduli
and relaxation time at rest.  The tearing energy of each run is set beside the pure-shear
energy release of its own material (eq. (25) and its generalisation,
:func:`ngvpf.measure.tearing_energy_analytic`).  Writes ``speed_klp.csv`` (speeds in mm/s,
tearing energies in J/m^2), ``klp_speed_prestretch.png`` and ``summary.json``
(docs/materials.md).
"""
from __future__ import annotations

import math
from pathlib import Path

from .. import plots, results
from ..materials.klp import KLPSection
from ..params import CuttingRun, Physical
from ._common import Axis, Study, positive, summaries_rows
from .cutting import cutting

#: the damage constants of the study's runs: G_c/(l_f mu_eq) = 15 (the paper's chi) for VHB
#: 4910 (mu_eq = 14.62 kPa), l_f = 1 mm, and tau_d = tau_v/0.1 (tau = 0.1, the paper's viscous
#: base case)
G_C, L_F, TAU = 219.3, 1e-3, 0.1

KEYS = ("steady_speed", "tearing_energy", "tearing_energy_viscous", "tearing_energy_fracture",
        "tearing_energy_analytic", "tearing_energy_error", "energy_balance_error", "a_final",
        "t_final", "steps", "wall_time_s", "arrested", "status")


def physical_of(mat: KLPSection, G_c: float = G_C, l_f: float = L_F,
                tau_d: float | None = None) -> Physical:
    """``[physical]`` of the material ``mat`` with the damage constants ``G_c`` (J/m^2),
    ``l_f`` (m) and ``tau_d`` (s; default its relaxation time at rest over :data:`TAU`)."""
    return Physical(**mat.physical_scales(), G_c=G_c, l_f=l_f,
                    tau_d=mat.relaxation_time / TAU if tau_d is None else tau_d)


def cutting_klp(lambda_pre: float = 2.5, klp: bool = True, quick: bool = False,
                material: KLPSection | None = None, G_c: float = G_C, l_f: float = L_F,
                tau_d: float | None = None) -> CuttingRun:
    """The cutting run of ``material`` (default VHB 4910) at ``lambda_pre`` with the
    constants of :func:`physical_of`; ``klp = False``: the neo-Hookean material of its
    linearisation (the same ``[physical]``, no ``[klp]``)."""
    mat = KLPSection() if material is None else material
    ph = physical_of(mat, G_c, l_f, tau_d)
    m = ph.material()
    cfg = cutting(lambda_pre=lambda_pre, beta=m.beta, chi=m.chi, tau=m.tau, quick=quick)
    return cfg.replace(physical=ph, klp=mat if klp else None)


def add_damage_options(parser) -> None:
    """``--G-c``, ``--l-f``, ``--tau-d``: the damage constants of :func:`physical_of`."""
    parser.add_argument("--G-c", dest="G_c", type=positive, default=G_C,
                        help=f"toughness in J/m^2 (default {G_C:g})")
    parser.add_argument("--l-f", dest="l_f", type=positive, default=L_F,
                        help=f"damage band width in m (default {L_F:g})")
    parser.add_argument("--tau-d", dest="tau_d", type=positive, default=None,
                        help=f"damage time in s (default tau_v/{TAU:g})")


def damage_constants(options) -> dict:
    """The keyword arguments of :func:`physical_of` that the options of
    :func:`add_damage_options` give."""
    return {k: options[k] for k in ("G_c", "l_f", "tau_d") if options.get(k) is not None}


def case_name(material: str, lam: float, quick: bool) -> str:
    return f"{'quick_' if quick else ''}{material}_lam{lam:g}"


class CuttingKLPStudy(Study):
    name = "cutting_klp"
    title = ("VHB 4910 (Kumar-Lopez-Pamies) in the cutting test, in physical units, beside the "
             "neo-Hookean material of the same linearisation")
    figures = "klp_speed_prestretch.png (not of the paper)"
    axes = (Axis("lambdas", "pre-stretches", (2.5, 3.0, 3.5), (2.5,)),)
    shared_cases = True

    def add_options(self, parser) -> None:
        add_damage_options(parser)

    def cases(self, quick, options, lambdas) -> dict:
        kw = damage_constants(options)
        return {case_name(name, lam, quick): cutting_klp(lam, klp=klp, quick=quick, **kw)
                for lam in lambdas for name, klp in (("klp", True), ("neohooke", False))}

    def report(self, out, store, cases, summaries, quick, lambdas) -> dict:
        def extra(cfg, s):
            ph = cfg.physical
            speed = s.get("steady_speed")
            return {"material": "klp" if cfg.klp is not None else "neohooke",
                    "lambda_pre": cfg.loading.lambda_pre, "beta": cfg.material.beta,
                    "tau": cfg.material.tau, "chi": cfg.material.chi,
                    "speed_mm_s": (None if speed is None
                                   else speed * ph.scale("speed") * 1e3),
                    "tearing_energy_J_m2": _si(s.get("tearing_energy"), ph),
                    "tearing_energy_analytic_J_m2": _si(s.get("tearing_energy_analytic"), ph)}
        rows = summaries_rows(cases, summaries, KEYS, extra)
        out = Path(out)
        results.write_csv(out / "speed_klp.csv", rows)
        plots.klp_speed_prestretch(rows, out / "klp_speed_prestretch.png")
        ph = next(iter(cases.values())).physical
        return {"cases": rows, "physical": ph.to_dict()}


def _si(value, ph: Physical):
    """An energy per area of the run in J/m^2."""
    if value is None or not math.isfinite(value):
        return None
    return value * ph.scale("energy_per_area")


STUDY = CuttingKLPStudy()
