"""The studies of the paper and their preset run configurations.

A *preset* is a function that returns a complete run configuration (``quick=True``: a reduced
form for tests and demos); ``ngvpf preset NAME`` prints it as TOML.  A *study*
(:class:`~ngvpf.studies._common.Study`) is a set of cases built from presets over its grid
axes, run through the sweep machinery, and a report (tables, figures, ``summary.json``).

    >>> from ngvpf.studies import preset
    >>> cfg = preset("cutting", tau=0.1)          # the viscous base case of Section 5.2
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from ._common import Axis, Study, replot_study, run_study
from .bar import RELAXATION, RUPTURE, bar_relaxation, bar_rupture
from .cutting import STUDY as CUTTING
from .cutting import case_name, cutting, cutting_paper
from .cutting_convergence import STUDY as CUTTING_CONVERGENCE
from .cutting_fields import STUDY as CUTTING_FIELDS
from .cutting_klp import STUDY as CUTTING_KLP
from .cutting_klp import cutting_klp
from .cutting_klp_convergence import STUDY as CUTTING_KLP_CONVERGENCE
from .cutting_prestretch import STUDY as CUTTING_PRESTRETCH
from .cutting_tau_beta import STUDY as CUTTING_TAU_BETA
from .klp_homogeneous import STUDY as KLP_HOMOGENEOUS
from .prenotched import TAU01, TAU100, prenotched_tau01, prenotched_tau100
from .prenotched_klp import STUDY as PRENOTCHED_KLP
from .prenotched_klp import prenotched_klp

if TYPE_CHECKING:
    from ..params import BarRun, CuttingRun, PrenotchedRun

#: name -> (preset function, what it is, the studies that use it)
PRESETS = {
    "cutting": (cutting, "relaxed-sample cutting, the elastic base case of Section 5.2 "
                         "(lambda_pre 2, chi 15, beta 5, tau 0)",
                "cutting, cutting_tau_beta, cutting_prestretch, cutting_fields, "
                "cutting_convergence"),
    "cutting_paper": (cutting_paper, "the paper-faithful cutting run of its Appendix (netgen's "
                                     "band h 0.1, staggered, RK5, fixed dt 0.04): the baseline",
                      "bench/cutting.py"),
    "bar_relaxation": (bar_relaxation, "relaxation of the bar held at the stretch 2 (beta 1, "
                                       "no damage, tau_v = 1)", "bar_relaxation"),
    "bar_rupture": (bar_rupture, "rupture of the bar at e0 tau_v = 1 (beta 5, tau 10, chi 15)",
                    "bar_rupture"),
    "prenotched_tau01": (prenotched_tau01, "pre-notched membrane stretched at lambdadot 0.01, "
                                           "tau 0.1 (beta 5, chi 15)", "prenotched_tau01"),
    "prenotched_tau100": (prenotched_tau100, "pre-notched membrane stretched at lambdadot "
                                             "0.01, tau 100 (beta 5, chi 15)",
                          "prenotched_tau100"),
    "cutting_klp": (cutting_klp, "cutting of VHB 4910 (Kumar-Lopez-Pamies, [klp]) in physical "
                                 "units: lambda_pre 2.5, G_c 219.3 J/m^2, l_f 1 mm, tau_d = "
                                 "tau_v/0.1 (not of the paper)",
                    "cutting_klp, cutting_klp_convergence"),
    "prenotched_klp": (prenotched_klp, "pre-notched VHB 4910 (Kumar-Lopez-Pamies, [klp]) "
                                       "stretched at lambdadot 0.01/tau_d, with the constants "
                                       "of cutting_klp (not of the paper)", "prenotched_klp"),
}

#: the studies of the paper by name, in the order ``ngvpf study all`` runs them
STUDIES = {s.name: s for s in (RELAXATION, RUPTURE, CUTTING, CUTTING_TAU_BETA,
                               CUTTING_PRESTRETCH, CUTTING_FIELDS, CUTTING_CONVERGENCE, TAU01,
                               TAU100)}
#: what ``ngvpf study all`` runs: the studies of the paper, in order
PAPER_STUDIES = tuple(STUDIES)
#: not of the paper: material-point histories of the Kumar-Lopez-Pamies material (no runs),
#: its cutting runs beside the neo-Hookean material of its linearisation, their convergence,
#: and its pre-notched runs
for _s in (KLP_HOMOGENEOUS, CUTTING_KLP, CUTTING_KLP_CONVERGENCE, PRENOTCHED_KLP):
    STUDIES[_s.name] = _s
del _s


def preset(name: str, quick: bool = False, **params) -> BarRun | CuttingRun | PrenotchedRun:
    """The run configuration of the preset ``name`` (:data:`PRESETS`) with ``params`` (the
    preset function's arguments, e.g. ``tau=0.1``)."""
    if name not in PRESETS:
        from ..params import ParameterError, suggest
        raise ParameterError(f"no preset {name!r}{suggest(name, PRESETS)}; the presets are "
                             f"{sorted(PRESETS)}")
    return PRESETS[name][0](quick=quick, **params)


__all__ = ["Axis", "PAPER_STUDIES", "PRESETS", "STUDIES", "Study", "bar_relaxation",
           "bar_rupture", "case_name", "cutting", "cutting_klp", "cutting_paper",
           "prenotched_klp", "prenotched_tau01", "prenotched_tau100", "preset", "replot_study",
           "run_study"]
