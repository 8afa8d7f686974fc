"""Parameters as data: frozen dataclasses, validated on construction, dumped as JSON.

Every quantity is dimensionless (MODEL.md section 1): length in ``l_f``, time in ``tau_d``,
stress and energy density in ``mu_eq``.  A user who works in physical units builds the
material with :meth:`Material.from_physical`; the conversion happens there and nowhere else.

Each dataclass checks its fields in ``__post_init__`` and raises :class:`ParameterError`
(a ``ValueError``) whose message names the parameter, the value and the allowed range.
``to_dict``/``from_dict`` round-trip through JSON; ``from_dict`` refuses unknown keys.
"""
from __future__ import annotations

import dataclasses
import json
import math
import numbers
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping


class ParameterError(ValueError):
    """A parameter has a wrong type or lies outside its allowed range."""


# ---------------------------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------------------------
def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def check_real(owner: str, name: str, value, lo=None, hi=None, lo_open=False, hi_open=False,
               allow_inf=False) -> float:
    """Validate a real parameter and return it as float.

    The interval is ``[lo, hi]``; ``lo_open``/``hi_open`` exclude the end points.  Infinity is
    refused unless ``allow_inf``; NaN is always refused.
    """
    full = f"{owner}.{name}"
    if not _is_real(value):
        raise ParameterError(f"{full} must be a real number, got {value!r} "
                             f"(type {type(value).__name__})")
    v = float(value)
    lo_s = "-inf" if lo is None else repr(lo)
    hi_s = "inf" if hi is None else repr(hi)
    left = "(" if lo_open or lo is None else "["
    right = ")" if hi_open or hi is None else "]"
    rng = f"{left}{lo_s}, {hi_s}{right}"
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise ParameterError(f"{full} = {value!r} is not finite; allowed range {rng}")
    bad = ((lo is not None and (v < lo or (lo_open and v == lo)))
           or (hi is not None and (v > hi or (hi_open and v == hi))))
    if bad:
        raise ParameterError(f"{full} = {value!r} is out of range; allowed range {rng}")
    return v


def check_int(owner: str, name: str, value, lo=None, hi=None) -> int:
    full = f"{owner}.{name}"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"{full} must be an integer, got {value!r} "
                             f"(type {type(value).__name__})")
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ParameterError(f"{full} = {value!r} is out of range; allowed range "
                             f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]")
    return v


def check_choice(owner: str, name: str, value, choices) -> str:
    if value not in choices:
        raise ParameterError(f"{owner}.{name} = {value!r} is not one of {sorted(choices)}")
    return value


def check_bool(owner: str, name: str, value) -> bool:
    if not isinstance(value, bool):
        raise ParameterError(f"{owner}.{name} must be true or false, got {value!r}")
    return value


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


# ---------------------------------------------------------------------------------------------
# JSON round trip (inf is written as the string "inf": JSON has no infinity)
# ---------------------------------------------------------------------------------------------
def _encode(v):
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if isinstance(v, tuple):
        return [_encode(x) for x in v]
    if isinstance(v, list):
        return [_encode(x) for x in v]
    if isinstance(v, dict):
        return {k: _encode(x) for k, x in v.items()}
    return v


def _decode(v):
    if v == "inf":
        return math.inf
    if v == "-inf":
        return -math.inf
    return v


class _Params:
    """Mixin: dict/JSON round trip with a refusal of unknown keys."""

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if isinstance(v, _Params) else _encode(v)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]):
        if not isinstance(data, Mapping):
            raise ParameterError(f"{cls.__name__} expects a mapping, got {type(data).__name__}")
        names = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ParameterError(f"unknown key(s) for {cls.__name__}: {unknown}; "
                                 f"allowed keys: {sorted(names)}")
        kw = {}
        for k, v in data.items():
            sub = _SUBTYPES.get((cls.__name__, k))
            if sub is not None and isinstance(v, Mapping):
                kw[k] = sub.from_dict(v)
            elif isinstance(v, list):
                kw[k] = tuple(_decode(x) for x in v)
            else:
                kw[k] = _decode(v)
        return cls(**kw)

    def to_json(self, **kw) -> str:
        return json.dumps(self.to_dict(), indent=2, **kw)

    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


# ---------------------------------------------------------------------------------------------
# material
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Material(_Params):
    """The three parameters of the model and the residual stiffness.

    Parameters
    ----------
    beta : float
        ``mu_neq / mu_eq``, ratio of the non-equilibrium to the equilibrium shear modulus,
        in ``[0, inf)``.  ``beta = 0`` switches viscoelasticity off.
    chi : float
        ``G_c / (l_f mu_eq)``, normalised toughness, in ``(0, inf]``; ``inf`` switches damage
        off.
    tau : float
        ``tau_v / tau_d``, viscous time over damage time, in ``[0, inf]``.  ``tau = 0`` is the
        elastic limit (``Cv = C`` at all times), ``tau = inf`` freezes ``Cv``.
    residual : float
        ``k`` in the degradation ``g(d) = (1 - k)(1 - d)^2 + k``, in ``[0, 1e-2]``.  It keeps
        the stiffness of fully broken elements positive (``g(1) = k``) and leaves the sound
        material untouched (``g(0) = 1``).
    """

    beta: float = 5.0
    chi: float = 15.0
    tau: float = 1.0
    residual: float = 1e-6

    def __post_init__(self):
        o = "Material"
        _set(self, "beta", check_real(o, "beta", self.beta, lo=0.0))
        _set(self, "chi", check_real(o, "chi", self.chi, lo=0.0, lo_open=True, allow_inf=True))
        _set(self, "tau", check_real(o, "tau", self.tau, lo=0.0, allow_inf=True))
        _set(self, "residual", check_real(o, "residual", self.residual, lo=0.0, hi=1e-2))

    @property
    def damage(self) -> bool:
        """False when damage is switched off (``chi = inf``)."""
        return math.isfinite(self.chi)

    @classmethod
    def from_physical(cls, mu_eq, mu_neq, G_c, l_f, tau_v, tau_d, residual=1e-6):
        """Build the dimensionless material from physical constants.

        ``beta = mu_neq/mu_eq``, ``chi = G_c/(l_f mu_eq)``, ``tau = tau_v/tau_d``.  Returns the
        material and the :class:`Scales` that convert results back to physical units.
        """
        o = "Material.from_physical"
        mu_eq = check_real(o, "mu_eq", mu_eq, lo=0.0, lo_open=True)
        mu_neq = check_real(o, "mu_neq", mu_neq, lo=0.0)
        G_c = check_real(o, "G_c", G_c, lo=0.0, lo_open=True)
        l_f = check_real(o, "l_f", l_f, lo=0.0, lo_open=True)
        tau_v = check_real(o, "tau_v", tau_v, lo=0.0, allow_inf=True)
        tau_d = check_real(o, "tau_d", tau_d, lo=0.0, lo_open=True)
        mat = cls(beta=mu_neq / mu_eq, chi=G_c / (l_f * mu_eq), tau=tau_v / tau_d,
                  residual=residual)
        return mat, Scales(length=l_f, time=tau_d, stress=mu_eq)


@dataclass(frozen=True)
class Scales(_Params):
    """Physical scales: length ``l_f``, time ``tau_d``, stress ``mu_eq``."""

    length: float = 1.0
    time: float = 1.0
    stress: float = 1.0

    def __post_init__(self):
        for n in ("length", "time", "stress"):
            _set(self, n, check_real("Scales", n, getattr(self, n), lo=0.0, lo_open=True))

    @property
    def speed(self) -> float:
        return self.length / self.time

    @property
    def energy_per_area(self) -> float:
        return self.stress * self.length


# ---------------------------------------------------------------------------------------------
# discretisation and solver
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Discretisation(_Params):
    """Polynomial orders of the fields.

    Parameters
    ----------
    order_u : int
        Order of the displacement space (H1), in ``[1, 4]``.
    order_d : int
        Order of the phase field; 1 (P1, the bounds ``d_n <= d <= 1`` hold at the vertices).
    quad_order : int or None
        Order ``k`` of the quadrature-point space of ``Cv``
        (``IntegrationRuleSpace(order=k)``, rule exact to degree ``2k``); ``None`` means
        ``max(order_u, order_d)``.
    """

    order_u: int = 1
    order_d: int = 1
    quad_order: int | None = None

    def __post_init__(self):
        o = "Discretisation"
        _set(self, "order_u", check_int(o, "order_u", self.order_u, 1, 4))
        _set(self, "order_d", check_int(o, "order_d", self.order_d, 1, 1))
        if self.quad_order is not None:
            _set(self, "quad_order", check_int(o, "quad_order", self.quad_order, 1, 6))

    @property
    def irs_order(self) -> int:
        return self.quad_order if self.quad_order is not None else max(self.order_u,
                                                                         self.order_d)


@dataclass(frozen=True)
class Solver(_Params):
    """Tolerances and time-step control of the staggered scheme.

    Parameters
    ----------
    newton_tol : float
        Newton on ``u`` stops when the squared Newton decrement ``dr . K^-1 r`` is below
        ``newton_tol * max(|E|, 1)``, ``E`` the incremental energy.  In ``(0, 1e-2]``.
    newton_maxit : int
        Newton iterations before the step counts as failed.
    stagger_tol : float
        The u-d alternation stops when ``max |d^k - d^(k-1)|`` is below this value (the paper
        uses 1e-3).
    stagger_maxit : int
        Alternations before the step counts as failed.
    kkt_tol : float
        Tolerance of the bound-constrained damage step on ``max |d - P(d - r/diag K)|``.
    pdas_maxit : int
        Active-set iterations of one damage step.
    dt0, dt_min, dt_max : float
        First, smallest and largest time step (in ``tau_d``).
    dt_grow : float
        Growth factor after an easy step, in ``[1, 4]``.
    dt_cut : float
        Factor applied on a rejected step, in ``(0, 1)``.
    max_cuts : int
        Consecutive cuts of one step before the run stops with an error.
    snap : bool
        ``scheme = "coupled"``: a step that has been cut ``snap_after_cuts`` times, or has no
        cut left (``max_cuts`` reached or ``dt_min`` ahead), may leave a point where the
        Hessian has negative curvature (the step ``p`` of the Newton system with
        ``p . K p < 0``) along ``-p`` instead of failing
        (:class:`~ngvpf.solvers.ProjectedNewton`): an instability of the displacement, e.g. a
        nearly broken element folding in the crack's wake, which no cut of the step removes.
        The energy it releases is booked as the dissipation ``D_snap`` (history column; the
        quasi-static model has no other term for it).  The first attempts keep failing on
        negative curvature so that a step too long for the path is cut rather than snapped.
        ``False``: such a step fails, and the run stops once it has no cut left.
    snap_after_cuts : int
        See ``snap``; in ``[0, 100]``.
    dd_max : float
        Largest allowed change of ``d`` in one step (max norm); a larger one rejects the step.
    dd_target : float
        Change of ``d`` per step the controller aims at when it grows ``dt``.
    easy_iterations : int
        A step with at most this many alternations may grow ``dt``.
    balance_tol : float
        A step is rejected when its energy-balance residual exceeds this fraction of the
        energy it moves (external work, stored-energy change or dissipation): the step is too
        long for the process it should resolve (e.g. the final snap of a bar).
    linear_solver : str
        Sparse direct solver for the Newton systems: ``"sparsecholesky"`` or ``"umfpack"``.
    pattern_rings : int
        ``scheme = "coupled"`` with ``sparsecholesky``: the factorised pattern holds the free
        d-dofs and this many rings of neighbours around them, and is analysed anew only when
        a free d-dof leaves it; the d-dofs of the ring that the active set fixes are
        eliminated in a copy of the Hessian (exact).  ``0``: the pattern follows the active
        set, a new analysis at every change (measured in the cutting runs: a factorisation
        with analysis costs 1.3 times a numeric update on one thread; more on two, where only
        the numeric part runs in parallel).
    local_radius : float
        ``scheme = "coupled"``: each coupled solve first minimises over the dofs interior to
        the elements within this distance (in ``l_f``) of the damage front, the others fixed
        (:meth:`~ngvpf.model.PhaseFieldModel.solve_coupled`); ``0`` switches it off.  In
        ``[0, 100]``.  The solution does not depend on it, only the work.
    local_tol_factor : float
        The local solve stops at ``local_tol_factor * newton_tol`` (the same test as the
        global one).  It only moves the global solve's start point, which that solve's Newton
        step then takes the rest of the way; in ``[1, 1e6]``.  At 100 (the default) against 1,
        viscous cutting, structured band 0.125, a = 31 -> 33: 2.33 local iterations per step
        instead of 2.93, the same 1.20 global ones, the crack's time 4e-7 apart; at 1e4 the
        global ones grew to 1.53 (stop 30).
    time_scheme : str
        ``"euler"``: backward Euler in the damage rate and the viscous flow (first order, the
        paper's scheme); ``"bdf2"``: variable-step BDF2 in both (second order; the first step
        of each phase is backward Euler).
    predictor : bool
        Start each step from the linear extrapolation of the last two states (in time, within a
        phase); the solution does not depend on it, only the iteration count.
    predictor_d_max : float
        With ``predictor``: the extrapolated ``d`` of a dof is at most
        ``max(d_n, predictor_d_max)``; in ``[0, 1]``.  ``1``: the plain linear extrapolation
        (within ``[d_n, 1]``); below 1 it does not break a node that is not broken yet (whose
        displacement the residual stiffness alone would then hold); ``0``: each step starts
        from ``d = d_n``, only ``u`` extrapolated.  Measured on the cutting runs
        (``bench/PERFORMANCE.md``, stop 21): neither 0 nor 0.99 is cheaper on every band.
    predictor_d_order : int
        With ``predictor``: the order of ``d``'s extrapolation, 1 (linear, through ``d_n`` and
        ``d_(n-1)``) or 2 (quadratic, through ``d_n``, ``d_(n-1)`` and ``d_(n-2)``, from the
        phase's third step on); within the same bounds.  ``u`` is extrapolated linearly
        either way.  At a node the crack tip passes, ``d`` rises from 0 to 1 along an
        S-shaped curve that a straight line misses most where it bends; with order 2 the
        viscous cutting run (default band, a = 10 -> 45) takes 1.27 instead of 1.75 Newton
        iterations per step (``bench/PERFORMANCE.md``, stop 26).
    scheme : str
        ``"staggered"``: u and d alternately until d settles (the paper's Appendix);
        ``"coupled"``: projected Newton on (u, d) together (falls back to the staggered
        alternation for a step whose coupled Hessian is indefinite).
    viscous_scheme : str
        ``"implicit"``: ``Cv`` condensed out of the step (the normalised backward-Euler or BDF2
        update, no u-Cv iteration); ``"rk5"``: the paper's Appendix, Lawson's explicit
        fifth-order Runge-Kutta update with per-point sub-steps from its stability limit and
        the u problem solved with ``Cv`` fixed, alternated with the update until ``u`` settles
        (``cv_tol``).  ``"rk5"`` needs ``scheme = "staggered"``.
    cv_tol : float
        ``"rk5"``: the u-Cv alternation stops when ``max |u^j - u^(j-1)| < cv_tol``.
    cv_maxit : int
        ``"rk5"``: most u-Cv alternations in one u solve.
    rk_safety : float
        ``"rk5"``: fraction of the stability limit a sub-step may use, in ``(0, 1]``.
    compile : str
        How the forms are compiled: ``"fast"`` (NGSolve's expression compiler, no start-up
        cost), ``"real"`` (C++ code, 2.5-4x faster assembly for 5-10 s of compile time per form
        at start-up; worth it for long 2D runs) or ``"none"``.
    """

    newton_tol: float = 1e-20
    newton_maxit: int = 25
    stagger_tol: float = 1e-5
    stagger_maxit: int = 100
    kkt_tol: float = 1e-10
    pdas_maxit: int = 60
    dt0: float = 1e-2
    dt_min: float = 1e-8
    dt_max: float = 1.0
    dt_grow: float = 1.25
    dt_cut: float = 0.5
    max_cuts: int = 12
    snap: bool = True
    snap_after_cuts: int = 2
    dd_max: float = 0.1
    dd_target: float = 0.05
    easy_iterations: int = 6
    balance_tol: float = 0.05
    linear_solver: str = "sparsecholesky"
    pattern_rings: int = 3
    local_radius: float = 0.0
    local_tol_factor: float = 100.0
    time_scheme: str = "euler"
    predictor: bool = True
    predictor_d_max: float = 1.0
    predictor_d_order: int = 1
    scheme: str = "staggered"
    viscous_scheme: str = "implicit"
    cv_tol: float = 1e-6
    cv_maxit: int = 100
    rk_safety: float = 0.9
    compile: str = "fast"

    def __post_init__(self):
        o = "Solver"
        check_choice(o, "scheme", self.scheme, {"staggered", "coupled"})
        check_choice(o, "time_scheme", self.time_scheme, {"euler", "bdf2"})
        _set(self, "predictor", check_bool(o, "predictor", self.predictor))
        _set(self, "predictor_d_max", check_real(o, "predictor_d_max", self.predictor_d_max,
                                                 0.0, 1.0))
        _set(self, "predictor_d_order", check_int(o, "predictor_d_order",
                                                  self.predictor_d_order, 1, 2))
        check_choice(o, "compile", self.compile, {"none", "fast", "real"})
        check_choice(o, "viscous_scheme", self.viscous_scheme, {"implicit", "rk5"})
        if self.viscous_scheme == "rk5" and self.scheme != "staggered":
            raise ParameterError(f"{o}.viscous_scheme = 'rk5' needs scheme = 'staggered' (the "
                                 f"u-Cv alternation of the paper's Appendix), not "
                                 f"{self.scheme!r}")
        _set(self, "cv_tol", check_real(o, "cv_tol", self.cv_tol, 0.0, 1.0, lo_open=True))
        _set(self, "cv_maxit", check_int(o, "cv_maxit", self.cv_maxit, 1, 10000))
        _set(self, "rk_safety", check_real(o, "rk_safety", self.rk_safety, 0.0, 1.0,
                                           lo_open=True))
        _set(self, "newton_tol", check_real(o, "newton_tol", self.newton_tol, 0.0, 1e-2,
                                            lo_open=True))
        _set(self, "newton_maxit", check_int(o, "newton_maxit", self.newton_maxit, 1, 1000))
        _set(self, "stagger_tol", check_real(o, "stagger_tol", self.stagger_tol, 0.0, 0.5,
                                             lo_open=True))
        _set(self, "stagger_maxit", check_int(o, "stagger_maxit", self.stagger_maxit, 1, 100000))
        _set(self, "kkt_tol", check_real(o, "kkt_tol", self.kkt_tol, 0.0, 1e-2, lo_open=True))
        _set(self, "pdas_maxit", check_int(o, "pdas_maxit", self.pdas_maxit, 1, 10000))
        _set(self, "dt_min", check_real(o, "dt_min", self.dt_min, 0.0, lo_open=True))
        _set(self, "dt_max", check_real(o, "dt_max", self.dt_max, self.dt_min))
        _set(self, "dt0", check_real(o, "dt0", self.dt0, self.dt_min, self.dt_max))
        _set(self, "dt_grow", check_real(o, "dt_grow", self.dt_grow, 1.0, 4.0))
        _set(self, "dt_cut", check_real(o, "dt_cut", self.dt_cut, 0.0, 1.0, True, True))
        _set(self, "max_cuts", check_int(o, "max_cuts", self.max_cuts, 0, 100))
        _set(self, "snap", check_bool(o, "snap", self.snap))
        _set(self, "snap_after_cuts", check_int(o, "snap_after_cuts", self.snap_after_cuts, 0,
                                                100))
        _set(self, "dd_max", check_real(o, "dd_max", self.dd_max, 0.0, 1.0, lo_open=True))
        _set(self, "dd_target", check_real(o, "dd_target", self.dd_target, 0.0, self.dd_max,
                                           lo_open=True))
        _set(self, "easy_iterations", check_int(o, "easy_iterations", self.easy_iterations, 1))
        _set(self, "balance_tol", check_real(o, "balance_tol", self.balance_tol, 0.0, 1.0,
                                             lo_open=True, allow_inf=False))
        _set(self, "pattern_rings", check_int(o, "pattern_rings", self.pattern_rings, 0, 100))
        _set(self, "local_radius", check_real(o, "local_radius", self.local_radius, 0.0, 100.0))
        _set(self, "local_tol_factor", check_real(o, "local_tol_factor", self.local_tol_factor,
                                                  1.0, 1e6))
        _set(self, "linear_solver", check_choice(o, "linear_solver", self.linear_solver,
                                                 {"sparsecholesky", "umfpack", "pardiso"}))


# ---------------------------------------------------------------------------------------------
# the bar (paper Section 4)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BarGeometry(_Params):
    """The 1D bar ``[0, L]`` and its mesh.

    Parameters
    ----------
    length : float
        ``L`` (in ``l_f``), in ``[4, 1e4]``; must exceed ``2 fine_half_width``.
    h_fine : float
        Element size around the centre, in ``(0, 0.5]`` (``l_f`` is the band width).
    fine_half_width : float
        Half width of the uniformly fine zone around ``L/2``.
    h_coarse : float
        Largest element size towards the ends (>= ``h_fine``).
    grading : float
        Growth factor of the element size between the two zones, in ``[1, 2]``.
    weak_width : float
        Width of the weak spot at the centre (nodes sit on its edges), in ``[h_fine, 1]``.
    weak_factor : float
        Modulus factor in the weak spot (0.99: the paper's 1 % reduction), in ``(0, 1]``.
    """

    length: float = 40.0
    h_fine: float = 0.02
    fine_half_width: float = 3.0
    h_coarse: float = 0.5
    grading: float = 1.1
    weak_width: float = 0.2
    weak_factor: float = 0.99

    def __post_init__(self):
        o = "BarGeometry"
        _set(self, "length", check_real(o, "length", self.length, 4.0, 1e4))
        _set(self, "h_fine", check_real(o, "h_fine", self.h_fine, 0.0, 0.5, lo_open=True))
        _set(self, "fine_half_width", check_real(o, "fine_half_width", self.fine_half_width,
                                                 self.h_fine, 0.5 * self.length, hi_open=True))
        _set(self, "h_coarse", check_real(o, "h_coarse", self.h_coarse, self.h_fine,
                                          0.25 * self.length))
        _set(self, "grading", check_real(o, "grading", self.grading, 1.0, 2.0))
        _set(self, "weak_width", check_real(o, "weak_width", self.weak_width, self.h_fine,
                                            min(1.0, 2 * self.fine_half_width)))
        _set(self, "weak_factor", check_real(o, "weak_factor", self.weak_factor, 0.0, 1.0,
                                             lo_open=True))


@dataclass(frozen=True)
class BarLoading(_Params):
    """Right-end displacement of the bar (left end fixed).

    ``kind = "rate"``: ``u(L) = L (exp(rate t) - 1)``, a constant stretch rate ``rate``
    (in ``1/tau_d``), until rupture.  ``kind = "relaxation"``: the stretch rises at the constant
    rate ``log(stretch)/ramp_time`` to ``stretch`` and is then held for ``hold_time``.

    Parameters
    ----------
    kind : str
        ``"rate"`` or ``"relaxation"``.
    rate : float
        Stretch rate ``e0`` (``kind = "rate"``), in ``(0, 1e3]``.
    stretch : float
        Held stretch (``kind = "relaxation"``), in ``(1, 100]``.
    ramp_time, hold_time : float
        Ramp and hold durations (``kind = "relaxation"``), positive.
    dlog_max : float
        Largest change of ``log(stretch)`` in one step while loading, in ``(0, 0.1]``.
    hold_dt : float
        Largest time step during the hold of a relaxation test.
    stretch_max : float
        A rate run ends at this stretch if it has not ruptured before (the summary says so).
    stop_stress_ratio : float
        Rupture: the run ends when ``d`` has reached 1 and the stress has fallen below this
        fraction of its peak, in ``(0, 0.5]``.
    stop : str
        When a rate run ends: ``"rupture"`` (default), ``"peak"`` (the stress has fallen to
        90 % of its peak) or ``"onset"`` (the yield function has crossed zero); the shorter
        ones serve
        convergence checks of the onset and peak values.
    """

    kind: str = "rate"
    rate: float = 0.1
    stretch: float = 2.0
    ramp_time: float = 1e-3
    hold_time: float = 5.0
    dlog_max: float = 2e-3
    hold_dt: float = 2e-3
    stretch_max: float = 50.0
    stop_stress_ratio: float = 1e-3
    stop: str = "rupture"

    def __post_init__(self):
        o = "BarLoading"
        check_choice(o, "stop", self.stop, {"rupture", "peak", "onset"})
        check_choice(o, "kind", self.kind, {"rate", "relaxation"})
        _set(self, "rate", check_real(o, "rate", self.rate, 0.0, 1e3, lo_open=True))
        _set(self, "stretch", check_real(o, "stretch", self.stretch, 1.0, 100.0, lo_open=True))
        _set(self, "ramp_time", check_real(o, "ramp_time", self.ramp_time, 0.0, lo_open=True))
        _set(self, "hold_time", check_real(o, "hold_time", self.hold_time, 0.0, lo_open=True))
        _set(self, "dlog_max", check_real(o, "dlog_max", self.dlog_max, 0.0, 0.1, lo_open=True))
        _set(self, "hold_dt", check_real(o, "hold_dt", self.hold_dt, 0.0, lo_open=True))
        _set(self, "stretch_max", check_real(o, "stretch_max", self.stretch_max, 1.0, lo_open=True))
        _set(self, "stop_stress_ratio", check_real(o, "stop_stress_ratio",
                                                   self.stop_stress_ratio, 0.0, 0.5, lo_open=True))


# ---------------------------------------------------------------------------------------------
# the membrane (paper Section 5)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MembraneGeometry(_Params):
    """The left half of the pure-shear specimen, ``[0, half_width] x [0, height]``.

    The crack runs up the symmetry edge ``x = half_width``; a vertical band of width
    ``band_width`` along it is meshed with size ``band_h``, the rest with ``coarse_h`` (graded by
    netgen with ``grading``).  Boundaries: ``clamp`` (x = 0), ``crack`` (symmetry edge,
    ``y <= crack_length``), ``ligament`` (symmetry edge above it), ``top``, ``bottom``.

    Parameters
    ----------
    half_width, height : float
        ``b/2`` and ``h`` (paper: 40 and 100), in ``l_f``.
    crack_length : float
        Initial crack length ``a0`` (paper: 10), in ``(0, height)``.
    band_width : float
        Width of the refined band, at least 0.5 (the half damage band), at most
        ``half_width``.
    band_h : float
        Element size in the band; at most ``l_f/2`` (refused above), a warning above ``l_f/4``.
    coarse_h : float
        Element size away from the band, at least ``band_h``.
    grading : float
        Netgen's mesh grading in ``(0, 1]`` (smaller: slower growth of the elements).
    band_mesh : {"free", "structured"}
        How the band is meshed.  ``free``: by netgen (unstructured triangles of size
        ``band_h``).  ``structured``: squares of side ``band_h`` or a little less (the width
        and both parts of the height, below and above ``crack_length``, divided into whole
        numbers of cells), each cut into two triangles by a diagonal (``band_diagonal``);
        the rest is meshed by netgen through the band's nodes.  A crack running up the band
        then meets the same mesh every ``band_h``, so the discrete fracture energy per unit
        length no longer depends on how an unstructured mesh happens to lie along the path.
    band_h_across : float or None
        Column width of a structured band (the element size across the crack line), like
        ``band_h`` at most ``l_f/2`` (a warning above ``l_f/4``); ``None`` means ``band_h``
        (squares).  Otherwise the cells are rectangles ``band_h_across x band_h``.  The
        paper's specimen as shipped (``geometries/pure_shear.toml``) uses 0.154 across
        0.25 along, where the errors of the two sizes nearly cancel; these dataclass
        defaults are netgen's band h 0.25.
    band_diagonal : {"alternating", "rising", "falling"}
        The diagonal that cuts the squares of a structured band: ``rising`` from the lower
        left corner to the upper right one (the crack runs upwards), ``falling`` the mirror
        image, ``alternating`` the two in a checkerboard (the "union jack" pattern), which the
        mirror in the crack direction maps onto itself.  At band h 0.25 = l_f/4 the single
        diagonals bias the crack strongly: rising ran at 5.4, falling arrested at a = 12.8
        (elastic cutting case).
    """

    half_width: float = 40.0
    height: float = 100.0
    crack_length: float = 10.0
    band_width: float = 2.0
    band_h: float = 0.25
    coarse_h: float = 4.0
    grading: float = 0.3
    band_mesh: str = "free"
    band_diagonal: str = "alternating"
    band_h_across: float | None = None

    def __post_init__(self):
        o = "MembraneGeometry"
        _set(self, "half_width", check_real(o, "half_width", self.half_width, 1.0, 1e4))
        _set(self, "height", check_real(o, "height", self.height, 1.0, 1e4))
        _set(self, "crack_length", check_real(o, "crack_length", self.crack_length, 0.0,
                                              self.height, lo_open=True, hi_open=True))
        # the band must hold the half damage band (the AT1 profile reaches l_f/2)
        _set(self, "band_width", check_real(o, "band_width", self.band_width, 0.5,
                                            self.half_width))
        _set(self, "band_h", check_real(o, "band_h", self.band_h, 0.0, 0.5, lo_open=True))
        _set(self, "coarse_h", check_real(o, "coarse_h", self.coarse_h, self.band_h,
                                          self.half_width))
        _set(self, "grading", check_real(o, "grading", self.grading, 0.0, 1.0, lo_open=True))
        check_choice(o, "band_mesh", self.band_mesh, {"free", "structured"})
        check_choice(o, "band_diagonal", self.band_diagonal, {"alternating", "rising", "falling"})
        if self.band_h_across is not None:
            if self.band_mesh != "structured":
                raise ParameterError(f"{o}.band_h_across = {self.band_h_across} needs "
                                     f"band_mesh = 'structured' (got {self.band_mesh!r})")
            _set(self, "band_h_across", check_real(o, "band_h_across", self.band_h_across, 0.0,
                                                   0.5, lo_open=True))
            if self.band_h_across > 0.25:
                warnings.warn(f"MembraneGeometry.band_h_across = {self.band_h_across} is coarser "
                              f"than l_f/4 across the crack line", stacklevel=3)
        if self.band_h > 0.25:
            warnings.warn(f"MembraneGeometry.band_h = {self.band_h} is coarser than l_f/4: the "
                          f"damage band (width l_f) is resolved by fewer than 4 elements",
                          stacklevel=3)


@dataclass(frozen=True)
class CuttingLoading(_Params):
    """Relaxed-sample cutting (Section 5.2): pre-stretch with ``Cv = C``, insertion of the cut
    with ``Cv`` frozen, propagation at fixed clamp displacement.

    Parameters
    ----------
    lambda_pre : float
        Pre-stretch of the full width, in ``(1, 10]``; the homogeneous pure-shear energy must
        stay below the damage threshold ``3 chi/4``.
    prestretch_steps : int
        Load steps of the quasi-static pre-stretch (the state is homogeneous: few suffice).
    insert_steps : int
        Increments that raise ``d`` on the crack segment from 0 to 1.
    t_max : float
        Largest propagation time (``tau_d``), a safeguard against a crack that stalls; the run
        normally ends when the tip reaches ``a_stop``.  1000 lets the slowest cases of the
        paper's grids (speeds ~0.1) cross the specimen.
    a_stop : float or None
        Crack length that ends the run (default ``height - 5``).
    tip_level : float
        Level of ``d`` that defines the crack tip on the symmetry edge, in ``(0, 1)``.
    snapshots : tuple of float
        Crack lengths at which the fields are written (VTK for ParaView, vertex data and a PNG
        cropped around the tip).
    insert_viscous : str
        Viscous strain during the insertion of the cut: ``"frozen"`` (the paper: the cut is
        instantaneous on the viscous time scale) or ``"relaxed"`` (Cv = C: a cut inserted slowly
        enough for the material to relax; always used for tau = 0).
    arrest_time, arrest_length : float
        The crack counts as arrested, and the run ends, when its tip has advanced less than
        ``arrest_length`` over the last ``max(arrest_time, 10 tau)`` of propagation (a pre-stretch
        below the propagation threshold would otherwise step on to ``t_max``);
        ``arrest_time = inf`` switches this off.  The summary then has ``arrested = true`` and
        ``steady_speed = 0``.
    """

    lambda_pre: float = 2.0
    prestretch_steps: int = 4
    insert_steps: int = 10
    t_max: float = 1000.0
    a_stop: float | None = None
    tip_level: float = 0.5
    snapshots: tuple = (50.0,)
    insert_viscous: str = "frozen"
    arrest_time: float = 50.0
    arrest_length: float = 0.01

    def __post_init__(self):
        o = "CuttingLoading"
        _set(self, "arrest_time", check_real(o, "arrest_time", self.arrest_time, 0.0,
                                             lo_open=True, allow_inf=True))
        _set(self, "arrest_length", check_real(o, "arrest_length", self.arrest_length, 0.0))
        check_choice(o, "insert_viscous", self.insert_viscous, {"frozen", "relaxed"})
        if not isinstance(self.snapshots, (tuple, list)):
            raise ParameterError(f"{o}.snapshots must be a list of crack lengths, got "
                                 f"{self.snapshots!r}")
        _set(self, "snapshots", tuple(check_real(o, "snapshots", v, 0.0, lo_open=True)
                                      for v in self.snapshots))
        _set(self, "lambda_pre", check_real(o, "lambda_pre", self.lambda_pre, 1.0, 10.0,
                                            lo_open=True))
        _set(self, "prestretch_steps", check_int(o, "prestretch_steps", self.prestretch_steps,
                                                 1, 10000))
        _set(self, "insert_steps", check_int(o, "insert_steps", self.insert_steps, 1, 10000))
        _set(self, "t_max", check_real(o, "t_max", self.t_max, 0.0, lo_open=True))
        if self.a_stop is not None:
            _set(self, "a_stop", check_real(o, "a_stop", self.a_stop, 0.0, lo_open=True))
        _set(self, "tip_level", check_real(o, "tip_level", self.tip_level, 0.0, 1.0,
                                           lo_open=True, hi_open=True))


@dataclass(frozen=True)
class PrenotchedLoading(_Params):
    """Stretching of the pre-notched membrane (Section 5.3): ``d = 1`` on the crack segment from
    the start, ``Cv = I`` at rest, clamp displacement so that the full-width stretch is
    ``lambda = 1 + lambdadot t``.

    Parameters
    ----------
    lambdadot : float
        Stretch rate (per ``tau_d``), in ``(0, 10]``.
    dlam_max : float
        Largest stretch increment per step, in ``(0, 0.1]``.
    lambda_max : float
        The run ends at this stretch at the latest.
    stop_ratio : float
        The run ends when the nominal stress has fallen below this fraction of its peak
        ("well past the peak"), in ``(0, 1)``.
    onset_margin : float
        Damage onset is the first step with ``d > onset_level`` at a point more than this
        distance above the pre-crack tip (beyond the AT1 halo of the prescribed crack).
    onset_level : float
        See ``onset_margin``.
    tip_level : float
        Level of ``d`` that defines the crack tip on the symmetry edge.
    profile_length : float
        Length of the line ahead of the tip along which the stress profiles are taken.
    """

    lambdadot: float = 0.01
    dlam_max: float = 0.005
    lambda_max: float = 4.0
    stop_ratio: float = 0.5
    onset_margin: float = 0.5
    onset_level: float = 1e-3
    tip_level: float = 0.5
    profile_length: float = 20.0

    def __post_init__(self):
        o = "PrenotchedLoading"
        _set(self, "lambdadot", check_real(o, "lambdadot", self.lambdadot, 0.0, 10.0,
                                           lo_open=True))
        _set(self, "dlam_max", check_real(o, "dlam_max", self.dlam_max, 0.0, 0.1, lo_open=True))
        _set(self, "lambda_max", check_real(o, "lambda_max", self.lambda_max, 1.0, 20.0,
                                            lo_open=True))
        _set(self, "stop_ratio", check_real(o, "stop_ratio", self.stop_ratio, 0.0, 1.0,
                                            lo_open=True, hi_open=True))
        _set(self, "onset_margin", check_real(o, "onset_margin", self.onset_margin, 0.0))
        _set(self, "onset_level", check_real(o, "onset_level", self.onset_level, 0.0, 1.0,
                                             lo_open=True, hi_open=True))
        _set(self, "tip_level", check_real(o, "tip_level", self.tip_level, 0.0, 1.0,
                                           lo_open=True, hi_open=True))
        _set(self, "profile_length", check_real(o, "profile_length", self.profile_length, 0.0,
                                                lo_open=True))


# ---------------------------------------------------------------------------------------------
# run configurations (one per kind of study); ``kind`` selects the case in the runner
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BarRun(_Params):
    """A 1D bar run: material, geometry, discretisation, solver, loading."""

    material: Material = field(default_factory=lambda: Material(beta=5.0, chi=15.0, tau=10.0))
    geometry: BarGeometry = field(default_factory=BarGeometry)
    discretisation: Discretisation = field(default_factory=Discretisation)
    solver: Solver = field(default_factory=Solver)
    loading: BarLoading = field(default_factory=BarLoading)
    kind: str = "bar"

    def __post_init__(self):
        _check_nested(self, {"material": Material, "geometry": BarGeometry,
                             "discretisation": Discretisation, "solver": Solver,
                             "loading": BarLoading})
        check_choice("BarRun", "kind", self.kind, {"bar"})


@dataclass(frozen=True)
class CuttingRun(_Params):
    """A relaxed-sample cutting run on the half pure-shear membrane."""

    material: Material = field(default_factory=lambda: Material(beta=5.0, chi=15.0, tau=0.0))
    geometry: MembraneGeometry = field(default_factory=MembraneGeometry)
    discretisation: Discretisation = field(default_factory=Discretisation)
    solver: Solver = field(default_factory=lambda: Solver(dt0=1e-3, dt_max=0.05))
    loading: CuttingLoading = field(default_factory=CuttingLoading)
    kind: str = "cutting"

    def __post_init__(self):
        _check_nested(self, {"material": Material, "geometry": MembraneGeometry,
                             "discretisation": Discretisation, "solver": Solver,
                             "loading": CuttingLoading})
        check_choice("CuttingRun", "kind", self.kind, {"cutting"})
        lam = self.loading.lambda_pre
        psi_pre = 0.5 * (lam ** 2 + lam ** -2 - 2)
        if self.material.damage and psi_pre >= 0.75 * self.material.chi:
            raise ParameterError(
                f"CuttingLoading.lambda_pre = {lam!r} stores psi_pre = {psi_pre:.4g} >= "
                f"3 chi/4 = {0.75 * self.material.chi:.4g}: the intact specimen would damage "
                f"during the pre-stretch")
        a_stop = self.loading.a_stop
        if a_stop is not None and not (self.geometry.crack_length < a_stop
                                       <= self.geometry.height):
            raise ParameterError(f"CuttingLoading.a_stop = {a_stop!r} is out of range; allowed "
                                 f"range ({self.geometry.crack_length}, {self.geometry.height}]")


@dataclass(frozen=True)
class PrenotchedRun(_Params):
    """A pre-notched stretching run on the half pure-shear membrane."""

    material: Material = field(default_factory=lambda: Material(beta=5.0, chi=15.0, tau=0.1))
    geometry: MembraneGeometry = field(default_factory=MembraneGeometry)
    discretisation: Discretisation = field(default_factory=Discretisation)
    solver: Solver = field(default_factory=lambda: Solver(dt0=1e-3, dt_max=10.0))
    loading: PrenotchedLoading = field(default_factory=PrenotchedLoading)
    kind: str = "prenotched"

    def __post_init__(self):
        _check_nested(self, {"material": Material, "geometry": MembraneGeometry,
                             "discretisation": Discretisation, "solver": Solver,
                             "loading": PrenotchedLoading})
        check_choice("PrenotchedRun", "kind", self.kind, {"prenotched"})
        if not self.material.damage:
            raise ParameterError("PrenotchedRun needs damage: Material.chi must be finite")


def _check_nested(obj, types: dict):
    for name, cls in types.items():
        v = getattr(obj, name)
        if not isinstance(v, cls):
            raise ParameterError(f"{type(obj).__name__}.{name} must be a {cls.__name__}, "
                                 f"got {type(v).__name__}")


_SUBTYPES: dict = {("BarRun", "material"): Material, ("BarRun", "geometry"): BarGeometry,
                   ("BarRun", "discretisation"): Discretisation, ("BarRun", "solver"): Solver,
                   ("BarRun", "loading"): BarLoading,
                   ("CuttingRun", "material"): Material,
                   ("CuttingRun", "geometry"): MembraneGeometry,
                   ("CuttingRun", "discretisation"): Discretisation,
                   ("CuttingRun", "solver"): Solver, ("CuttingRun", "loading"): CuttingLoading,
                   ("PrenotchedRun", "material"): Material,
                   ("PrenotchedRun", "geometry"): MembraneGeometry,
                   ("PrenotchedRun", "discretisation"): Discretisation,
                   ("PrenotchedRun", "solver"): Solver,
                   ("PrenotchedRun", "loading"): PrenotchedLoading}

#: run configurations by their ``kind``
RUNS: dict = {"bar": BarRun, "cutting": CuttingRun, "prenotched": PrenotchedRun}


def describes(stored: Mapping[str, Any], config, free=()) -> bool:
    """Whether the stored (JSON) configuration ``stored`` describes the run ``config``, up to
    the fields ``free`` (``(section, field)`` pairs, e.g. ``("loading", "a_stop")``).

    Both are read through the dataclasses, so a file written before a field was added (with
    a default that keeps the old behaviour) still describes the same run; an unreadable one
    does not."""
    try:
        old = run_from_dict(stored)
    except (ParameterError, TypeError, ValueError):
        return False

    def canon(c):
        d = c.to_dict()
        for sec, key in free:
            if isinstance(d.get(sec), dict):
                d[sec] = {**d[sec], key: None}
        return d
    return canon(old) == canon(config)


def run_from_dict(data: Mapping[str, Any]):
    """The run configuration described by ``data`` (its ``kind`` selects the class)."""
    kind = data.get("kind")
    if kind not in RUNS:
        raise ParameterError(f"run kind {kind!r} is not one of {sorted(RUNS)}")
    return RUNS[kind].from_dict(data)
