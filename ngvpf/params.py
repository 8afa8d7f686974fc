"""Parameters as data: frozen dataclasses, validated on construction, dumped as JSON and TOML.

Every quantity is dimensionless (``docs/model.md``): length in ``l_f``, time in ``tau_d``,
stress and energy density in ``mu_eq``.  A run may carry its physical scales
(:class:`Physical`); the conversion to and from physical units happens at the edge
(:mod:`ngvpf.config`, :mod:`ngvpf.units`), never inside the model.

A run configuration (:class:`BarRun`, :class:`CuttingRun`, :class:`PrenotchedRun`) has the
sections ``material``, ``geometry``, ``discretisation``, ``solver`` (itself grouped into
``tolerances``, ``steps``, ``scheme`` and ``backend``), ``loading``, ``output`` and, optionally,
``physical``.  Each dataclass checks its fields in ``__post_init__`` and raises
:class:`ParameterError` (a ``ValueError``) whose message names the configuration key (e.g.
``solver.steps.dt_max``), the value and the allowed range.  ``to_dict``/``from_dict``
round-trip through JSON; ``from_dict`` refuses unknown keys and suggests the nearest known one.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
import math
import numbers
import re
import typing
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from .measure import pure_shear_energy


class ParameterError(ValueError):
    """A parameter has a wrong type, an unknown name or lies outside its allowed range.

    ``key`` is the configuration key it concerns (``"solver.steps.dt_max"``), when known."""

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


# ---------------------------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------------------------
def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _range_text(lo, hi, lo_open, hi_open, allow_inf=False) -> str:
    lo_s = "-inf" if lo is None else repr(lo)
    hi_s = "inf" if hi is None else repr(hi)
    left = "(" if lo_open or lo is None else "["
    right = ")" if hi_open or (hi is None and not allow_inf) else "]"
    return f"{left}{lo_s}, {hi_s}{right}"


def _key(owner: str, name: str) -> str:
    return f"{owner}.{name}" if owner else name


def check_real(owner: str, name: str, value, lo=None, hi=None, lo_open=False, hi_open=False,
               allow_inf=False) -> float:
    """Validate a real parameter ``owner.name`` and return it as float.

    The interval is ``[lo, hi]``; ``lo_open``/``hi_open`` exclude the end points.  Infinity is
    refused unless ``allow_inf``; NaN is always refused.
    """
    full = _key(owner, name)
    rng = _range_text(lo, hi, lo_open, hi_open, allow_inf)
    if not _is_real(value):
        raise ParameterError(f"{full} must be a real number in {rng}, got {value!r} "
                             f"(type {type(value).__name__})", full)
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise ParameterError(f"{full} = {value!r} is not finite; allowed range {rng}", full)
    bad = ((lo is not None and (v < lo or (lo_open and v == lo)))
           or (hi is not None and (v > hi or (hi_open and v == hi))))
    if bad:
        raise ParameterError(f"{full} = {value!r} is out of range; allowed range {rng}", full)
    return v


def check_int(owner: str, name: str, value, lo=None, hi=None) -> int:
    """Validate an integer parameter ``owner.name`` in ``[lo, hi]``."""
    full = _key(owner, name)
    rng = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"{full} must be an integer in {rng}, got {value!r} "
                             f"(type {type(value).__name__})", full)
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ParameterError(f"{full} = {value!r} is out of range; allowed range {rng}", full)
    return v


def check_choice(owner: str, name: str, value, choices) -> str:
    """Validate a parameter ``owner.name`` that takes one of the strings ``choices``."""
    full = _key(owner, name)
    if not isinstance(value, str) or value not in choices:
        hint = ""
        if isinstance(value, str):
            close = difflib.get_close_matches(value, sorted(choices), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ParameterError(f"{full} = {value!r} is not one of {sorted(choices)}{hint}", full)
    return value


def check_bool(owner: str, name: str, value) -> bool:
    """Validate a boolean parameter ``owner.name``."""
    if not isinstance(value, bool):
        raise ParameterError(f"{_key(owner, name)} must be true or false, got {value!r}",
                             _key(owner, name))
    return value


def check_reals(owner: str, name: str, value, lo=None, lo_open=False) -> tuple:
    """Validate a list of reals ``owner.name`` (each in ``[lo, inf)``) and return a tuple."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (tuple, list)):
        raise ParameterError(f"{_key(owner, name)} must be a list of numbers, got {value!r}",
                             _key(owner, name))
    return tuple(check_real(owner, name, v, lo=lo, lo_open=lo_open) for v in value)


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


# ---------------------------------------------------------------------------------------------
# JSON round trip (inf is written as the string "inf": JSON has no infinity)
# ---------------------------------------------------------------------------------------------
def _encode(v):
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if isinstance(v, (tuple, list)):
        return [_encode(x) for x in v]
    if isinstance(v, dict):
        return {k: _encode(x) for k, x in v.items()}
    return v


def _decode(v):
    if isinstance(v, str) and v in ("inf", "-inf"):
        return math.inf if v == "inf" else -math.inf
    return v


def suggest(name: str, known) -> str:
    """`` (did you mean 'x'?)`` for the nearest of ``known`` to ``name``, or ``""``."""
    close = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


class _Params:
    """Mixin: dict/JSON round trip with a refusal of unknown keys.

    ``SECTION`` is the configuration key of the dataclass (``"solver.steps"``), which the
    error messages name; ``UNITS`` maps fields to their dimension (:mod:`ngvpf.units`)."""

    SECTION: ClassVar[str] = ""
    UNITS: ClassVar[dict] = {}

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.to_dict() if isinstance(v, _Params) else _encode(v)
        return out

    @classmethod
    def nested(cls) -> dict:
        """``field name -> dataclass`` of the fields that are sections themselves."""
        hints = typing.get_type_hints(cls)
        out = {}
        for f in dataclasses.fields(cls):
            for t in typing.get_args(hints[f.name]) or (hints[f.name],):
                if isinstance(t, type) and issubclass(t, _Params):
                    out[f.name] = t
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], section: str | None = None) -> typing.Self:
        """The dataclass of ``data``; ``section`` (default ``SECTION``) prefixes the keys that
        error messages name."""
        sec = cls.SECTION if section is None else section
        where = sec or cls.__name__
        if not isinstance(data, Mapping):
            raise ParameterError(f"[{where}] must be a table of keys and values, got "
                                 f"{type(data).__name__} {data!r}", sec or None)
        names = [f.name for f in dataclasses.fields(cls)]
        for k in data:
            if k not in names:
                key = f"{sec}.{k}" if sec else str(k)
                raise ParameterError(f"unknown key {key!r}{suggest(str(k), names)}; the keys of "
                                     f"[{where}] are {names}", key)
        sub = cls.nested()
        kw = {}
        for k, v in data.items():
            if k in sub:
                if v is None and k in ("physical", "klp"):
                    kw[k] = None
                    continue
                kw[k] = sub[k].from_dict(v, f"{sec}.{k}" if sec else k)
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


def field_docs(cls) -> dict:
    """``field -> description`` from the numpy-style ``Parameters`` section of ``cls``'s
    docstring (entries ``name : type`` or ``a, b : type`` followed by indented text); the
    TOML that :func:`ngvpf.config.to_toml` writes carries them as comments."""
    doc = cls.__doc__ or ""
    m = re.search(r"\n\s*Parameters\n\s*-+\n(.*?)(\n\s*\n\s*[A-Z][a-z]+\n\s*-+\n|\Z)", doc, re.S)
    if not m:
        return {}
    out, names, text = {}, [], []
    lines = m.group(1).splitlines()
    indent = min((len(ln) - len(ln.lstrip()) for ln in lines if ln.strip()), default=0)

    def flush():
        for n in names:
            out[n] = " ".join(" ".join(text).split())
    for ln in lines:
        if ln.strip() and len(ln) - len(ln.lstrip()) == indent:
            flush()
            head = ln.strip().split(" : ")[0]
            names, text = [n.strip() for n in head.split(",")], []
        elif ln.strip():
            text.append(ln.strip())
    flush()
    return out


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

    SECTION: ClassVar[str] = "material"

    beta: float = 5.0
    chi: float = 15.0
    tau: float = 1.0
    residual: float = 1e-6

    def __post_init__(self):
        o = self.SECTION
        _set(self, "beta", check_real(o, "beta", self.beta, lo=0.0))
        _set(self, "chi", check_real(o, "chi", self.chi, lo=0.0, lo_open=True, allow_inf=True))
        _set(self, "tau", check_real(o, "tau", self.tau, lo=0.0, allow_inf=True))
        _set(self, "residual", check_real(o, "residual", self.residual, lo=0.0, hi=1e-2))

    @property
    def damage(self) -> bool:
        """False when damage is switched off (``chi = inf``)."""
        return math.isfinite(self.chi)


@dataclass(frozen=True)
class Physical(_Params):
    """Physical constants of a run, in SI units: the scales that make it dimensionless.

    ``beta = mu_neq/mu_eq``, ``chi = G_c/(l_f mu_eq)``, ``tau = tau_v/tau_d``; lengths are in
    ``l_f``, times in ``tau_d``, stresses in ``mu_eq``.  A run that carries them reports its
    results in physical units too (``summary.json``, block ``physical``).

    Parameters
    ----------
    mu_eq : float
        Equilibrium shear modulus, in Pa, positive.
    mu_neq : float
        Non-equilibrium shear modulus, in Pa, at least 0.
    G_c : float
        Critical energy release rate (toughness), in J/m^2, positive; ``inf`` for no damage.
    l_f : float
        Width of the damage band, in m, positive.
    tau_v : float
        Viscous relaxation time ``eta/mu_neq``, in s, at least 0 (0: elastic limit).
    tau_d : float
        Damage time (the damage viscosity's time scale), in s, positive.
    """

    SECTION: ClassVar[str] = "physical"
    UNITS: ClassVar[dict] = {"mu_eq": "stress", "mu_neq": "stress", "G_c": "energy_per_area",
                             "l_f": "length", "tau_v": "time", "tau_d": "time"}

    mu_eq: float = 1.0
    mu_neq: float = 0.0
    G_c: float = 1.0
    l_f: float = 1.0
    tau_v: float = 0.0
    tau_d: float = 1.0

    def __post_init__(self):
        o = self.SECTION
        _set(self, "mu_eq", check_real(o, "mu_eq", self.mu_eq, 0.0, lo_open=True))
        _set(self, "mu_neq", check_real(o, "mu_neq", self.mu_neq, 0.0))
        _set(self, "G_c", check_real(o, "G_c", self.G_c, 0.0, lo_open=True, allow_inf=True))
        _set(self, "l_f", check_real(o, "l_f", self.l_f, 0.0, lo_open=True))
        _set(self, "tau_v", check_real(o, "tau_v", self.tau_v, 0.0, allow_inf=True))
        _set(self, "tau_d", check_real(o, "tau_d", self.tau_d, 0.0, lo_open=True))

    def material(self, residual: float = 1e-6) -> Material:
        """The dimensionless material of these constants."""
        scale = self.l_f * self.mu_eq
        if scale == 0.0:
            # (both positive, but their product is below the smallest double)
            raise ParameterError(f"physical.l_f * physical.mu_eq = {self.l_f!r} x "
                                 f"{self.mu_eq!r} underflows to 0: chi = G_c/(l_f mu_eq) "
                                 f"cannot be formed; give the constants in units closer to 1",
                                 "physical.l_f")
        return Material(beta=self.mu_neq / self.mu_eq, chi=self.G_c / scale,
                        tau=self.tau_v / self.tau_d, residual=residual)

    def scale(self, dimension: str) -> float:
        """The SI value of the unit of ``dimension`` (:data:`ngvpf.units.DIMENSIONS`): a
        dimensionless value times this is the physical one."""
        L, T, S = self.l_f, self.tau_d, self.mu_eq
        scales = {"1": 1.0, "length": L, "time": T, "rate": 1.0 / T, "speed": L / T,
                  "stress": S, "energy_per_area": S * L, "force_per_length": S * L,
                  "energy_per_length": S * L * L, "power_per_length": S * L * L / T}
        if dimension not in scales:
            raise ValueError(f"unknown dimension {dimension!r}; known: {sorted(scales)}")
        return scales[dimension]


# ---------------------------------------------------------------------------------------------
# discretisation and solver
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Discretisation(_Params):
    """Polynomial orders of the fields, and the crack's lips on a membrane's symmetry edge.

    Parameters
    ----------
    order_u : int
        Order of the displacement space (H1), in ``[1, 4]``.
    order_d : int
        Order of the phase field; 1 (P1, the bounds ``d_n <= d <= 1`` hold at the vertices).
    quad_order : int or None
        Order ``k`` of the quadrature-point space of ``Cv``
        (``IntegrationRuleSpace(order=k)``, rule exact to degree ``2k``), in ``[1, 6]``;
        ``None`` (omitted in TOML) means ``max(order_u, order_d)``.
    crack_lips : str or None
        The symmetry condition ``u1 = 0`` on the crack line of a membrane: ``"bonded"`` (the
        paper's: on the whole edge, so that the broken elements next to it carry the crack's
        opening) or ``"open"`` (released where ``d = 1``: the lips are traction-free faces,
        as they are in the model's continuum limit; the energy the broken column gives up as
        they open is booked as ``D_lips``).  ``None`` (omitted in TOML): bonded for P1
        displacements, open for higher orders, whose broken column folds when bonded
        (``docs/numerics.md``).
    """

    SECTION: ClassVar[str] = "discretisation"

    order_u: int = 1
    order_d: int = 1
    quad_order: int | None = None
    crack_lips: str | None = None

    def __post_init__(self):
        o = self.SECTION
        _set(self, "order_u", check_int(o, "order_u", self.order_u, 1, 4))
        _set(self, "order_d", check_int(o, "order_d", self.order_d, 1, 1))
        if self.quad_order is not None:
            _set(self, "quad_order", check_int(o, "quad_order", self.quad_order, 1, 6))
        if self.crack_lips is not None:
            check_choice(o, "crack_lips", self.crack_lips, ("bonded", "open"))

    @property
    def irs_order(self) -> int:
        return self.quad_order if self.quad_order is not None else max(self.order_u,
                                                                         self.order_d)

    @property
    def lips(self) -> str:
        """``crack_lips``, or its default for ``order_u``."""
        if self.crack_lips is not None:
            return self.crack_lips
        return "bonded" if self.order_u == 1 else "open"


@dataclass(frozen=True)
class Tolerances(_Params):
    """When the nonlinear solves of a step count as converged.

    Parameters
    ----------
    newton_tol : float
        Newton stops when the squared Newton decrement ``dr . K^-1 r`` is below
        ``newton_tol * max(|E|, 1)``, ``E`` the incremental energy; in ``(0, 1e-2]``.
    newton_maxit : int
        Newton iterations before the solve counts as failed, in ``[1, 1000]``.
    local_tol_factor : float
        The local solve at the damage front (``scheme.local_radius``) stops at
        ``local_tol_factor * newton_tol``; in ``[1, 1e6]``.  It only moves the global solve's
        start point.
    stagger_tol : float
        The staggered u-d alternation stops when ``max |d^k - d^(k-1)|`` is below this value
        (the paper uses 1e-3); in ``(0, 0.5]``.
    stagger_maxit : int
        Alternations before the step counts as failed, in ``[1, 100000]``.
    kkt_tol : float
        Tolerance of the bound-constrained damage step on ``max |d - P(d - r/diag K)|``, in
        ``(0, 1e-2]``.
    pdas_maxit : int
        Active-set iterations of one damage step, in ``[1, 10000]``.
    cv_tol : float
        ``scheme.viscous = "rk5"``: the u-Cv alternation stops when
        ``max |u^j - u^(j-1)| < cv_tol``; in ``(0, 1]``.
    cv_maxit : int
        ``scheme.viscous = "rk5"``: most u-Cv alternations in one u solve, in ``[1, 10000]``.
    lagged_tol : float
        A Kumar-Lopez-Pamies material (``[klp]``): the step is solved again with the points'
        step ratio and viscosity of its solution until their largest relative change, weighted
        by ``g(d)``, is below this value; in ``(0, 1e-2]``.
    lagged_maxit : int
        A Kumar-Lopez-Pamies material: most solves of one step, in ``[1, 1000]``.
    """

    SECTION: ClassVar[str] = "solver.tolerances"

    newton_tol: float = 1e-8
    newton_maxit: int = 25
    local_tol_factor: float = 100.0
    stagger_tol: float = 1e-5
    stagger_maxit: int = 100
    kkt_tol: float = 1e-10
    pdas_maxit: int = 60
    cv_tol: float = 1e-6
    cv_maxit: int = 100
    lagged_tol: float = 1e-3
    lagged_maxit: int = 50

    def __post_init__(self):
        o = self.SECTION
        _set(self, "newton_tol", check_real(o, "newton_tol", self.newton_tol, 0.0, 1e-2,
                                            lo_open=True))
        _set(self, "newton_maxit", check_int(o, "newton_maxit", self.newton_maxit, 1, 1000))
        _set(self, "local_tol_factor", check_real(o, "local_tol_factor", self.local_tol_factor,
                                                  1.0, 1e6))
        _set(self, "stagger_tol", check_real(o, "stagger_tol", self.stagger_tol, 0.0, 0.5,
                                             lo_open=True))
        _set(self, "stagger_maxit", check_int(o, "stagger_maxit", self.stagger_maxit, 1, 100000))
        _set(self, "kkt_tol", check_real(o, "kkt_tol", self.kkt_tol, 0.0, 1e-2, lo_open=True))
        _set(self, "pdas_maxit", check_int(o, "pdas_maxit", self.pdas_maxit, 1, 10000))
        _set(self, "cv_tol", check_real(o, "cv_tol", self.cv_tol, 0.0, 1.0, lo_open=True))
        _set(self, "cv_maxit", check_int(o, "cv_maxit", self.cv_maxit, 1, 10000))
        _set(self, "lagged_tol", check_real(o, "lagged_tol", self.lagged_tol, 0.0, 1e-2,
                                            lo_open=True))
        _set(self, "lagged_maxit", check_int(o, "lagged_maxit", self.lagged_maxit, 1, 1000))


@dataclass(frozen=True)
class StepControl(_Params):
    """The adaptive time step: its bounds, growth, cuts and acceptance tests.

    Parameters
    ----------
    dt0 : float
        First time step (in ``tau_d``), in ``[dt_min, dt_max]``.
    dt_min : float
        Smallest time step, positive; a step that would need less fails the run.
    dt_max : float
        Largest time step, at least ``dt_min``.
    dt_grow : float
        Growth factor of the step after an easy step, in ``[1, 4]``.
    dt_cut : float
        Factor applied to the step when an attempt is rejected, in ``(0, 1)``.
    max_cuts : int
        Consecutive cuts of one step before the run stops with an error, in ``[0, 100]``.
    dd_max : float
        Largest change of ``d`` in one step (max norm), in ``(0, 1]``; a larger one rejects
        the step.
    dd_target : float
        Change of ``d`` per step the controller aims at, in ``(0, dd_max]``.
    easy_iterations : int
        A step with at most this many staggered alternations may grow ``dt``, at least 1.
    balance_tol : float
        A step is rejected when its energy-balance residual exceeds this fraction of the
        energy it moves (external work, stored-energy change or dissipation), in ``(0, 1]``:
        the step is too long for the process it should resolve.
    snap : bool
        A coupled step that has been cut ``snap_after_cuts`` times, or has no cut left, may
        leave a point of negative curvature of the Hessian (an instability of the
        displacement, e.g. a nearly broken element folding in the crack's wake, which no cut
        removes) instead of failing; the energy it releases is booked as ``D_snap``.
        ``false``: such a step fails.
    snap_after_cuts : int
        See ``snap``; in ``[0, 100]``.
    """

    SECTION: ClassVar[str] = "solver.steps"
    UNITS: ClassVar[dict] = {"dt0": "time", "dt_min": "time", "dt_max": "time"}

    dt0: float = 1e-3
    dt_min: float = 1e-8
    dt_max: float = 0.2
    dt_grow: float = 1.25
    dt_cut: float = 0.5
    max_cuts: int = 12
    dd_max: float = 0.2
    dd_target: float = 0.1
    easy_iterations: int = 6
    balance_tol: float = 0.05
    snap: bool = True
    snap_after_cuts: int = 2

    def __post_init__(self):
        o = self.SECTION
        _set(self, "dt_min", check_real(o, "dt_min", self.dt_min, 0.0, lo_open=True))
        _set(self, "dt_max", check_real(o, "dt_max", self.dt_max, self.dt_min))
        _set(self, "dt0", check_real(o, "dt0", self.dt0, self.dt_min, self.dt_max))
        _set(self, "dt_grow", check_real(o, "dt_grow", self.dt_grow, 1.0, 4.0))
        _set(self, "dt_cut", check_real(o, "dt_cut", self.dt_cut, 0.0, 1.0, True, True))
        _set(self, "max_cuts", check_int(o, "max_cuts", self.max_cuts, 0, 100))
        _set(self, "dd_max", check_real(o, "dd_max", self.dd_max, 0.0, 1.0, lo_open=True))
        _set(self, "dd_target", check_real(o, "dd_target", self.dd_target, 0.0, self.dd_max,
                                           lo_open=True))
        _set(self, "easy_iterations", check_int(o, "easy_iterations", self.easy_iterations, 1))
        _set(self, "balance_tol", check_real(o, "balance_tol", self.balance_tol, 0.0, 1.0,
                                             lo_open=True))
        _set(self, "snap", check_bool(o, "snap", self.snap))
        _set(self, "snap_after_cuts", check_int(o, "snap_after_cuts", self.snap_after_cuts, 0,
                                                100))


@dataclass(frozen=True)
class Scheme(_Params):
    """The solution scheme of a step: coupling of u and d, time discretisation, viscous
    update, the start point of each step and the local solve.

    Parameters
    ----------
    coupling : str
        ``"coupled"``: projected Newton on (u, d) together (a step whose coupled Hessian is
        indefinite falls back to the alternation); ``"staggered"``: u and d alternately
        until d settles (the paper's Appendix).
    time : str
        ``"bdf2"``: variable-step BDF2 in the damage rate and the viscous flow (second order;
        the first step of each phase is backward Euler); ``"euler"``: backward Euler (first
        order, the paper's scheme).
    viscous : str
        ``"implicit"``: ``Cv`` condensed out of the step (the normalised backward-Euler or
        BDF2 update); ``"rk5"``: the paper's Appendix, Lawson's explicit fifth-order
        Runge-Kutta update with per-point sub-steps, alternated with the u solve until u
        settles (needs ``coupling = "staggered"``).
    predictor : bool
        Start each step from the extrapolation of the last states (within a phase); the
        solution does not depend on it, only the iteration count.
    predictor_d_max : float
        With ``predictor``: the extrapolated ``d`` of a dof is at most
        ``max(d_n, predictor_d_max)``, in ``[0, 1]``; 0 extrapolates ``u`` only.
    predictor_d_order : int
        With ``predictor``: the order of ``d``'s extrapolation, 1 (linear) or 2 (quadratic,
        through three states, from a phase's third step on).
    local_radius : float
        ``coupling = "coupled"``: each coupled solve first minimises over the dofs interior
        to the elements within this distance (in ``l_f``) of the damage front, the others
        fixed; 0 switches it off.  In ``[0, 100]``; the solution does not depend on it.
    pattern_rings : int
        ``coupling = "coupled"`` with ``sparsecholesky``: the factorised pattern holds the
        free d-dofs and this many rings of neighbours, analysed anew only when a free d-dof
        leaves it; 0 follows the active set.  In ``[0, 100]``.
    hessian_radius : float
        ``coupling = "coupled"``: the coupled Hessian is assembled anew only on the elements
        within this distance (in ``l_f``) of the damage front, the rest taken from the last
        whole assembly (:class:`~ngvpf.forms.NearFieldHessian`, a modified Newton step); 0
        assembles it whole at every iteration.  In ``[0, 100]``; the solution does not depend
        on it beyond the Newton tolerance.
    hessian_refresh : int
        With ``hessian_radius > 0``: the whole Hessian is assembled again after at most this
        many coupled solves, and whenever the local solve's patch (without one, the elements
        within half of ``hessian_radius`` of the front) leaves the near set, the step length
        changes by more than a quarter or a solve with the older far field fails.  In
        ``[1, 10000]``.
    rk_safety : float
        ``viscous = "rk5"``: fraction of the stability limit a sub-step may use, in
        ``(0, 1]``.
    """

    SECTION: ClassVar[str] = "solver.scheme"
    UNITS: ClassVar[dict] = {"local_radius": "length", "hessian_radius": "length"}

    coupling: str = "coupled"
    time: str = "bdf2"
    viscous: str = "implicit"
    predictor: bool = True
    predictor_d_max: float = 1.0
    predictor_d_order: int = 2
    local_radius: float = 1.5
    pattern_rings: int = 3
    hessian_radius: float = 4.0
    hessian_refresh: int = 20
    rk_safety: float = 0.9

    def __post_init__(self):
        o = self.SECTION
        check_choice(o, "coupling", self.coupling, {"staggered", "coupled"})
        check_choice(o, "time", self.time, {"euler", "bdf2"})
        check_choice(o, "viscous", self.viscous, {"implicit", "rk5"})
        if self.viscous == "rk5" and self.coupling != "staggered":
            raise ParameterError(f"{o}.viscous = 'rk5' needs {o}.coupling = 'staggered' (the "
                                 f"u-Cv alternation of the paper's Appendix), not "
                                 f"{self.coupling!r}", f"{o}.viscous")
        _set(self, "predictor", check_bool(o, "predictor", self.predictor))
        _set(self, "predictor_d_max", check_real(o, "predictor_d_max", self.predictor_d_max,
                                                 0.0, 1.0))
        _set(self, "predictor_d_order", check_int(o, "predictor_d_order",
                                                  self.predictor_d_order, 1, 2))
        _set(self, "local_radius", check_real(o, "local_radius", self.local_radius, 0.0, 100.0))
        _set(self, "pattern_rings", check_int(o, "pattern_rings", self.pattern_rings, 0, 100))
        _set(self, "hessian_radius", check_real(o, "hessian_radius", self.hessian_radius, 0.0,
                                                100.0))
        _set(self, "hessian_refresh", check_int(o, "hessian_refresh", self.hessian_refresh, 1,
                                                10000))
        _set(self, "rk_safety", check_real(o, "rk_safety", self.rk_safety, 0.0, 1.0,
                                           lo_open=True))


@dataclass(frozen=True)
class Backend(_Params):
    """How the forms are evaluated and the linear systems solved (the results do not depend on
    it beyond round-off).

    Parameters
    ----------
    linear_solver : str
        Sparse direct solver of the Newton systems: ``"sparsecholesky"``, ``"umfpack"`` or
        ``"pardiso"`` (needs the ``mkl`` package).
    compile : str
        ``"real"``: the forms as C++ code (2.5-4x faster assembly for 5-10 s of compilation
        per form at start-up; without a C++ compiler the run falls back to ``"fast"`` with a
        warning); ``"fast"``: NGSolve's expression compiler, no start-up cost; ``"none"``:
        interpreted.
    """

    SECTION: ClassVar[str] = "solver.backend"

    linear_solver: str = "sparsecholesky"
    compile: str = "real"

    def __post_init__(self):
        o = self.SECTION
        check_choice(o, "linear_solver", self.linear_solver,
                     {"sparsecholesky", "umfpack", "pardiso"})
        check_choice(o, "compile", self.compile, {"none", "fast", "real"})


@dataclass(frozen=True)
class Solver(_Params):
    """The numerics of a run, grouped by what they control.

    Parameters
    ----------
    tolerances : Tolerances
        When the nonlinear solves converge.
    steps : StepControl
        The adaptive time step.
    scheme : Scheme
        Coupling, time discretisation, viscous update, predictor, local solve.
    backend : Backend
        Compilation of the forms and the linear solver.

    The defaults are the recommended numerics of the membrane studies (coupled projected
    Newton, BDF2, the damage change per step 0.1, the local solve at the damage front); the
    bar runs use the staggered scheme with backward Euler (:func:`staggered_solver`), and the
    scheme of the paper's Appendix is a preset of the cutting study
    (:mod:`ngvpf.studies.cutting`), the benchmarks' baseline.
    """

    SECTION: ClassVar[str] = "solver"

    tolerances: Tolerances = field(default_factory=Tolerances)
    steps: StepControl = field(default_factory=StepControl)
    scheme: Scheme = field(default_factory=Scheme)
    backend: Backend = field(default_factory=Backend)

    def __post_init__(self):
        _check_nested(self, self.nested())

    def changed(self, **groups) -> Solver:
        """A copy with fields of the groups changed, e.g. ``changed(steps={"dt_max": 0.1})``."""
        return Solver.from_dict(merge(self.to_dict(), groups))


def staggered_solver(**groups) -> Solver:
    """The staggered u-d alternation with backward Euler, the numerics of the bar runs: Newton
    to a squared decrement of 1e-20 |E| (the 1D systems are small), the first step 1e-2 and
    at most 1, ``d`` changing by at most 0.1 per step (aim 0.05), no local solve, NGSolve's
    expression compiler; ``groups`` replace fields of a group, e.g.
    ``steps={"balance_tol": 0.02}``."""
    base = {"tolerances": {"newton_tol": 1e-20},
            "steps": {"dt0": 1e-2, "dt_max": 1.0, "dd_max": 0.1, "dd_target": 0.05},
            "scheme": {"coupling": "staggered", "time": "euler", "predictor_d_order": 1,
                       "local_radius": 0.0},
            "backend": {"compile": "fast"}}
    return Solver.from_dict(merge(base, groups))


def merge(base: Mapping, changes: Mapping) -> dict:
    """``base`` with ``changes`` merged in, table by table (a non-table value replaces)."""
    out = dict(base)
    for k, v in changes.items():
        out[k] = merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k),
                                                                           Mapping) else v
    return out


# ---------------------------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Output(_Params):
    """Field output of a run: a ParaView time series (``fields/fields.pvd`` of VTU files with
    u, d and the derived fields) written at a chosen cadence.  It does not change the run:
    a run may be resumed with other output settings.

    Parameters
    ----------
    every : int
        Write the fields every this many accepted steps, in ``[0, 1000000]``; 0: not by count.
    at_times : list of float
        Write the fields at the first accepted step at or after each of these times (in
        ``tau_d``).
    at_crack_lengths : list of float
        Membrane runs: write the fields when the crack tip passes each of these lengths (in
        ``l_f``), with a figure of the fields around the tip and the vertex values (``.npz``)
        that the tip-field figures of the cutting studies read.
    at_end : bool
        Write the fields of the final state.
    vtk : bool
        Write the VTU files (``false``: only the figures and ``.npz`` of
        ``at_crack_lengths``).
    """

    SECTION: ClassVar[str] = "output"
    UNITS: ClassVar[dict] = {"at_times": "time", "at_crack_lengths": "length"}

    every: int = 0
    at_times: tuple = ()
    at_crack_lengths: tuple = ()
    at_end: bool = True
    vtk: bool = True

    def __post_init__(self):
        o = self.SECTION
        _set(self, "every", check_int(o, "every", self.every, 0, 1000000))
        _set(self, "at_times", check_reals(o, "at_times", self.at_times))
        _set(self, "at_crack_lengths", check_reals(o, "at_crack_lengths",
                                                   self.at_crack_lengths, 0.0, lo_open=True))
        _set(self, "at_end", check_bool(o, "at_end", self.at_end))
        _set(self, "vtk", check_bool(o, "vtk", self.vtk))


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
        Element size around the centre (in ``l_f``), in ``(0, 0.5]``.
    fine_half_width : float
        Half width of the uniformly fine zone around ``L/2`` (in ``l_f``).
    h_coarse : float
        Largest element size towards the ends (in ``l_f``), at least ``h_fine``.
    grading : float
        Growth factor of the element size between the two zones, in ``[1, 2]``.
    weak_width : float
        Width of the weak spot at the centre (in ``l_f``; nodes sit on its edges), in
        ``[h_fine, 1]``.
    weak_factor : float
        Modulus factor in the weak spot (0.99: the paper's 1 % reduction), in ``(0, 1]``.
    """

    SECTION: ClassVar[str] = "geometry"
    UNITS: ClassVar[dict] = {"length": "length", "h_fine": "length",
                             "fine_half_width": "length", "h_coarse": "length",
                             "weak_width": "length"}

    length: float = 40.0
    h_fine: float = 0.02
    fine_half_width: float = 3.0
    h_coarse: float = 0.5
    grading: float = 1.1
    weak_width: float = 0.2
    weak_factor: float = 0.99

    def __post_init__(self):
        o = self.SECTION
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

    ``kind = "rate"``: ``u(L) = L (exp(rate t) - 1)``, a constant stretch rate ``rate``,
    until rupture.  ``kind = "relaxation"``: the stretch rises at the constant rate
    ``log(stretch)/ramp_time`` to ``stretch`` and is then held for ``hold_time``.

    Parameters
    ----------
    kind : str
        ``"rate"`` or ``"relaxation"``.
    rate : float
        Stretch rate ``e0`` (``kind = "rate"``, in ``1/tau_d``), in ``(0, 1e3]``.
    stretch : float
        Held stretch (``kind = "relaxation"``), in ``(1, 100]``.
    ramp_time : float
        Duration of the ramp (``kind = "relaxation"``, in ``tau_d``), positive.
    hold_time : float
        Duration of the hold (``kind = "relaxation"``, in ``tau_d``), positive.
    dlog_max : float
        Largest change of ``log(stretch)`` in one step while loading, in ``(0, 0.1]``.
    hold_dt : float
        Largest time step during the hold of a relaxation test (in ``tau_d``), positive.
    stretch_max : float
        A rate run ends at this stretch if it has not ruptured before, above 1.
    stop_stress_ratio : float
        Rupture: the run ends when ``d`` has reached 1 and the stress has fallen below this
        fraction of its peak, in ``(0, 0.5]``.
    stop : str
        When a rate run ends: ``"rupture"``, ``"peak"`` (the stress has fallen to 90 % of its
        peak) or ``"onset"`` (the yield function has crossed zero); the shorter ones serve
        convergence checks of the onset and peak values.
    """

    SECTION: ClassVar[str] = "loading"
    UNITS: ClassVar[dict] = {"rate": "rate", "ramp_time": "time", "hold_time": "time",
                             "hold_dt": "time"}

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
        o = self.SECTION
        check_choice(o, "kind", self.kind, {"rate", "relaxation"})
        check_choice(o, "stop", self.stop, {"rupture", "peak", "onset"})
        _set(self, "rate", check_real(o, "rate", self.rate, 0.0, 1e3, lo_open=True))
        _set(self, "stretch", check_real(o, "stretch", self.stretch, 1.0, 100.0, lo_open=True))
        _set(self, "ramp_time", check_real(o, "ramp_time", self.ramp_time, 0.0, lo_open=True))
        _set(self, "hold_time", check_real(o, "hold_time", self.hold_time, 0.0, lo_open=True))
        _set(self, "dlog_max", check_real(o, "dlog_max", self.dlog_max, 0.0, 0.1, lo_open=True))
        _set(self, "hold_dt", check_real(o, "hold_dt", self.hold_dt, 0.0, lo_open=True))
        _set(self, "stretch_max", check_real(o, "stretch_max", self.stretch_max, 1.0,
                                             lo_open=True))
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
    half_width : float
        ``b/2`` (paper: 40), in ``l_f``, in ``[1, 1e4]``.
    height : float
        ``h`` (paper: 100), in ``l_f``, in ``[1, 1e4]``.
    crack_length : float
        Initial crack length ``a0`` (paper: 10, in ``l_f``), in ``(0, height)``.
    band_width : float
        Width of the refined band (in ``l_f``), at least 0.5 (the half damage band), at most
        ``half_width``.
    band_h : float
        Element size in the band, along the crack line (in ``l_f``); at most 0.5, a warning
        above 0.25.
    coarse_h : float
        Element size away from the band (in ``l_f``), at least ``band_h``.
    grading : float
        Netgen's mesh grading in ``(0, 1]`` (smaller: slower growth of the elements).
    band_mesh : str
        ``"free"``: the band meshed by netgen (unstructured triangles of size ``band_h``);
        ``"structured"``: cells of ``band_h_across x band_h`` (or a little less, whole
        numbers of cells), each cut into two triangles by a diagonal (``band_diagonal``), the
        rest meshed by netgen through the band's nodes.
    band_diagonal : str
        The diagonal of a structured band's cells: ``"rising"``, ``"falling"`` or
        ``"alternating"`` (the two in a checkerboard, which the mirror in the crack direction
        maps onto itself).
    band_h_across : float or None
        Column width of a structured band (the element size across the crack line, in
        ``l_f``), at most 0.5 (a warning above 0.25); ``None`` (omitted in TOML) means
        ``band_h`` (squares).
    """

    SECTION: ClassVar[str] = "geometry"
    UNITS: ClassVar[dict] = {k: "length" for k in ("half_width", "height", "crack_length",
                                                   "band_width", "band_h", "coarse_h",
                                                   "band_h_across")}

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
        o = self.SECTION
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
                                     f"{o}.band_mesh = 'structured' (got {self.band_mesh!r})",
                                     f"{o}.band_h_across")
            _set(self, "band_h_across", check_real(o, "band_h_across", self.band_h_across, 0.0,
                                                   0.5, lo_open=True))
            if self.band_h_across > 0.25:
                warnings.warn(f"{o}.band_h_across = {self.band_h_across} is coarser than l_f/4 "
                              f"across the crack line", stacklevel=3)
        if self.band_h > 0.25:
            warnings.warn(f"{o}.band_h = {self.band_h} is coarser than l_f/4: the damage band "
                          f"(width l_f) is resolved by fewer than 4 elements", stacklevel=3)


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
        Load steps of the quasi-static pre-stretch (the state is homogeneous: few suffice),
        in ``[1, 10000]``.
    insert_steps : int
        Increments that raise ``d`` on the crack segment from 0 to 1, in ``[1, 10000]``.
    t_max : float
        Largest propagation time (in ``tau_d``), a safeguard against a crack that stalls;
        the run normally ends when the tip reaches ``a_stop``.
    a_stop : float or None
        Crack length that ends the run (in ``l_f``); ``None`` (omitted in TOML) means
        ``height - 5``.
    tip_level : float
        Level of ``d`` that defines the crack tip on the symmetry edge, in ``(0, 1)``.
    insert_viscous : str
        Viscous strain during the insertion of the cut: ``"frozen"`` (the paper: the cut is
        instantaneous on the viscous time scale) or ``"relaxed"`` (Cv = C; always used for
        tau = 0).
    insert_lips_at : float
        With open lips (``discretisation.crack_lips = "open"``): the value of ``d`` on the
        crack segment from which its lips open, in ``(0, 1]``; the insertion's later steps
        raise ``d`` to 1 on a traction-free cut.  A bonded edge under a column whose stiffness
        ``g(d)`` vanishes at the edge puts a boundary layer into ``u1`` that displacements of
        higher order resolve and the Newton iteration cannot follow (docs/numerics.md).
        With 1 the lips open in the first step of the propagation.
    arrest_time : float
        The crack counts as arrested, and the run ends, when its tip has advanced less than
        ``arrest_length`` over the last ``max(arrest_time, 10 tau)`` of propagation (in
        ``tau_d``); ``inf`` switches this off.
    arrest_length : float
        See ``arrest_time`` (in ``l_f``), at least 0.
    """

    SECTION: ClassVar[str] = "loading"
    UNITS: ClassVar[dict] = {"t_max": "time", "a_stop": "length", "arrest_time": "time",
                             "arrest_length": "length"}

    lambda_pre: float = 2.0
    prestretch_steps: int = 4
    insert_steps: int = 10
    t_max: float = 1000.0
    a_stop: float | None = None
    tip_level: float = 0.5
    insert_viscous: str = "frozen"
    insert_lips_at: float = 0.9
    arrest_time: float = 50.0
    arrest_length: float = 0.01

    def __post_init__(self):
        o = self.SECTION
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
        check_choice(o, "insert_viscous", self.insert_viscous, {"frozen", "relaxed"})
        _set(self, "insert_lips_at", check_real(o, "insert_lips_at", self.insert_lips_at,
                                                0.0, 1.0, lo_open=True))
        _set(self, "arrest_time", check_real(o, "arrest_time", self.arrest_time, 0.0,
                                             lo_open=True, allow_inf=True))
        _set(self, "arrest_length", check_real(o, "arrest_length", self.arrest_length, 0.0))


@dataclass(frozen=True)
class PrenotchedLoading(_Params):
    """Stretching of the pre-notched membrane (Section 5.3): ``d = 1`` on the crack segment from
    the start, ``Cv = I`` at rest, clamp displacement so that the full-width stretch is
    ``lambda = 1 + lambdadot t``.

    Parameters
    ----------
    lambdadot : float
        Stretch rate (in ``1/tau_d``), in ``(0, 10]``.
    dlam_max : float
        Largest stretch increment per step, in ``(0, 0.1]``.
    lambda_max : float
        The run ends at this stretch at the latest, in ``(1, 20]``.
    stop_ratio : float
        The run ends when the nominal stress has fallen below this fraction of its peak
        ("well past the peak"), in ``(0, 1)``.
    onset_margin : float
        Damage onset is the first step with ``d > onset_level`` at a point more than this
        distance (in ``l_f``) above the pre-crack tip (beyond the AT1 halo of the prescribed
        crack), at least 0.
    onset_level : float
        See ``onset_margin``; in ``(0, 1)``.
    tip_level : float
        Level of ``d`` that defines the crack tip on the symmetry edge, in ``(0, 1)``.
    profile_length : float
        Length of the line ahead of the tip along which the stress profiles are taken (in
        ``l_f``), positive.
    """

    SECTION: ClassVar[str] = "loading"
    UNITS: ClassVar[dict] = {"lambdadot": "rate", "onset_margin": "length",
                             "profile_length": "length"}

    lambdadot: float = 0.01
    dlam_max: float = 0.005
    lambda_max: float = 4.0
    stop_ratio: float = 0.5
    onset_margin: float = 0.5
    onset_level: float = 1e-3
    tip_level: float = 0.5
    profile_length: float = 20.0

    def __post_init__(self):
        o = self.SECTION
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
def _check_nested(obj, types: dict):
    for name, cls in types.items():
        v = getattr(obj, name)
        if v is None and name in ("physical", "klp"):
            continue
        if not isinstance(v, cls):
            raise ParameterError(f"{type(obj).__name__}.{name} must be a {cls.__name__}, "
                                 f"got {type(v).__name__}", name)


# (here, not at the top: the material modules use the checks above; the module, not its
# class, so that either may be imported first)
from .materials import klp as _klp  # noqa: E402


class _Run(_Params):
    """What the three run configurations share: the sections, and the consistency of the
    physical constants with the material."""

    def _check_run(self, kind: str):
        _check_nested(self, self.nested())
        check_choice("", "kind", self.kind, {kind})
        if self.klp is not None:
            self._check_klp()
        if self.physical is not None:
            want = self.physical.material(self.material.residual)
            for k in ("beta", "chi", "tau"):
                a, b = getattr(self.material, k), getattr(want, k)
                if not (a == b or (math.isfinite(a) and math.isfinite(b)
                                   and abs(a - b) <= 1e-9 * max(abs(a), abs(b)))):
                    raise ParameterError(
                        f"material.{k} = {a!r} contradicts the physical constants, which give "
                        f"{b!r}; give one or the other (or both consistently)", f"material.{k}")

    def _check_klp(self):
        """A ``[klp]`` material needs ``[physical]`` (its scales) consistent with it: ``mu_eq``
        its shear modulus, ``mu_neq = m1 + m2`` and ``tau_v`` its relaxation time at rest (so
        that ``material.beta, tau`` are those of its linearisation); Euler or BDF2 steps of
        the implicit viscous update."""
        k, ph = self.klp, self.physical
        if ph is None:
            raise ParameterError("a [klp] material needs a [physical] section (G_c, l_f, tau_d: "
                                 "the scales of the run)", "physical")
        for name, b in k.physical_scales().items():
            a = getattr(ph, name)
            if not (a == b or abs(a - b) <= 1e-9 * max(abs(a), abs(b))):
                raise ParameterError(
                    f"physical.{name} = {a!r} contradicts the [klp] material, which gives "
                    f"{b!r}; leave it out (it is derived) or give that value",
                    f"physical.{name}")
        if self.solver.scheme.viscous != "implicit":
            raise ParameterError(f"solver.scheme.viscous = {self.solver.scheme.viscous!r}: a "
                                 f"[klp] material has the implicit viscous update only; allowed: "
                                 f"'implicit'", "solver.scheme.viscous")

    def law(self):
        """The ``[klp]`` material in the units of the run (stresses in ``mu_eq``, times in
        ``tau_d``), or ``None`` for the Gaussian material of ``[material]``."""
        if self.klp is None:
            return None
        return self.klp.scaled(self.physical.mu_eq / self.klp.si_factor(),
                               self.physical.tau_d)

    @property
    def damage(self) -> bool:
        return self.material.damage


@dataclass(frozen=True)
class BarRun(_Run):
    """A 1D bar run (paper Section 4).

    Parameters
    ----------
    kind : str
        ``"bar"``.
    """

    material: Material = field(default_factory=lambda: Material(beta=5.0, chi=15.0, tau=10.0))
    geometry: BarGeometry = field(default_factory=BarGeometry)
    discretisation: Discretisation = field(default_factory=Discretisation)
    solver: Solver = field(default_factory=lambda: staggered_solver())
    loading: BarLoading = field(default_factory=BarLoading)
    output: Output = field(default_factory=lambda: Output(at_end=False, vtk=False))
    physical: Physical | None = None
    klp: _klp.KLPSection | None = None
    kind: str = "bar"

    def __post_init__(self):
        self._check_run("bar")


@dataclass(frozen=True)
class CuttingRun(_Run):
    """A relaxed-sample cutting run on the half pure-shear membrane (paper Section 5.2).

    Parameters
    ----------
    kind : str
        ``"cutting"``.
    """

    material: Material = field(default_factory=lambda: Material(beta=5.0, chi=15.0, tau=0.0))
    geometry: MembraneGeometry = field(default_factory=MembraneGeometry)
    discretisation: Discretisation = field(default_factory=Discretisation)
    solver: Solver = field(default_factory=Solver)
    loading: CuttingLoading = field(default_factory=CuttingLoading)
    output: Output = field(default_factory=Output)
    physical: Physical | None = None
    klp: _klp.KLPSection | None = None
    kind: str = "cutting"

    def __post_init__(self):
        self._check_run("cutting")
        lam = self.loading.lambda_pre
        psi_pre = pure_shear_energy(lam, self.law())
        if self.material.damage and psi_pre >= 0.75 * self.material.chi:
            raise ParameterError(
                f"loading.lambda_pre = {lam!r} stores psi_pre = {psi_pre:.4g} >= "
                f"3 chi/4 = {0.75 * self.material.chi:.4g}: the intact specimen would damage "
                f"during the pre-stretch", "loading.lambda_pre")
        a_stop = self.loading.a_stop
        if a_stop is not None and not (self.geometry.crack_length < a_stop
                                       <= self.geometry.height):
            raise ParameterError(f"loading.a_stop = {a_stop!r} is out of range; allowed "
                                 f"range ({self.geometry.crack_length}, {self.geometry.height}]",
                                 "loading.a_stop")


@dataclass(frozen=True)
class PrenotchedRun(_Run):
    """A pre-notched stretching run on the half pure-shear membrane (paper Section 5.3).

    Parameters
    ----------
    kind : str
        ``"prenotched"``.
    """

    material: Material = field(default_factory=lambda: Material(beta=5.0, chi=15.0, tau=0.1))
    geometry: MembraneGeometry = field(default_factory=MembraneGeometry)
    discretisation: Discretisation = field(default_factory=Discretisation)
    solver: Solver = field(default_factory=lambda: Solver(steps=StepControl(dt_max=50.0)))
    loading: PrenotchedLoading = field(default_factory=PrenotchedLoading)
    output: Output = field(default_factory=Output)
    physical: Physical | None = None
    klp: _klp.KLPSection | None = None
    kind: str = "prenotched"

    def __post_init__(self):
        self._check_run("prenotched")
        if not self.material.damage:
            raise ParameterError("a pre-notched run needs damage: material.chi must be finite",
                                 "material.chi")


#: run configurations by their ``kind``
RUNS: dict = {"bar": BarRun, "cutting": CuttingRun, "prenotched": PrenotchedRun}

#: the fields (``(section, field)``) that only limit how long a run goes on, or what it writes:
#: a run resumed with other values of them is the same run
TIME_LIMIT = (("loading", "t_max"),)
OUTPUT_FIELDS = tuple(("output", f.name) for f in dataclasses.fields(Output))
RESUME_FREE = TIME_LIMIT + (("loading", "a_stop"),) + OUTPUT_FIELDS


def describes(stored: Mapping[str, Any], config, free=()) -> bool:
    """Whether the stored (JSON) configuration ``stored`` describes the run ``config``, up to
    the fields ``free`` (``(section, field)`` pairs, e.g. ``("loading", "a_stop")``); an
    unreadable one does not."""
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


def run_from_dict(data: Mapping[str, Any]) -> BarRun | CuttingRun | PrenotchedRun:
    """The run configuration described by ``data`` (its ``kind`` selects the class)."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"a run configuration is a table, got {type(data).__name__}")
    kind = data.get("kind")
    if not isinstance(kind, str) or kind not in RUNS:
        raise ParameterError(f"kind = {kind!r} is not one of {sorted(RUNS)}"
                             + (suggest(kind, RUNS) if isinstance(kind, str) else ""), "kind")
    return RUNS[kind].from_dict(data, "")


def config_diff(old: Mapping[str, Any], new: Mapping[str, Any], free=(), prefix: str = "",
                limit: int = 5) -> list[str]:
    """The keys in which two configuration dicts differ, as ``"key: old -> new"`` (at most
    ``limit`` of them), up to the fields ``free`` (``(section, field)`` pairs)."""
    free_keys = {f"{s}.{k}" for s, k in free}
    out = []
    for k in sorted(set(old) | set(new)):
        key = f"{prefix}{k}"
        a, b = old.get(k), new.get(k)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += config_diff(a, b, free, f"{key}.", limit)
        elif a != b and key not in free_keys:
            out.append(f"{key}: {a!r} -> {b!r}")
    return out[:limit]
