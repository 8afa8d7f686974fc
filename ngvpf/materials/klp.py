r"""The Kumar & Lopez-Pamies (2016) finite viscoelastic material (docs/materials.md).

A. Kumar, O. Lopez-Pamies, "On the two-potential constitutive modeling of rubber viscoelastic
materials", C. R. Mecanique 344 (2016) 102-112.  Incompressible, ``det C = det Cv = 1``:

    psi_eq(I1)   = sum_r 3^(1-alpha_r)/(2 alpha_r) mu_r (I1^alpha_r - 3^alpha_r),   I1 = tr C
    psi_neq(I1e) = sum_r 3^(1-a_r)/(2 a_r) m_r (I1e^a_r - 3^a_r),           I1e = C : Cv^-1
    Cv_dot = (2 dpsi_neq/dI1e / eta_K) (C - 1/3 (C : Cv^-1) Cv)
    eta_K  = etainf + (eta0 - etainf + K1 (I1v^beta1 - 3^beta1)) / (1 + (K2 J2NE)^beta2)
    J2NE   = (I1e^2/3 - I2e) (2 dpsi_neq/dI1e)^2,   I2e = C^-1 : Cv,   I1v = tr Cv

(``2 dpsi_neq/dI1e = sum_r 3^(1-a_r) m_r I1e^(a_r-1)``; ``J2NE`` is the second invariant of the
deviatoric non-equilibrium Cauchy stress.)  The flow rule is the stationarity condition of
``psi_neq + phi`` in ``Cv_dot`` on unimodular tensors with the dissipation potential
``phi = eta_K/2 (Cv^-1 Cv_dot Cv^-1) : Cv_dot``; for one term with ``a1 = 1``, ``K1 = K2 = 0``
it is the Gaussian rule of :func:`ngvpf.energies.viscous_rate` with ``tau = eta0/m1``.

Energies are pure functions of :class:`~ngvpf.kinematics.Sym3` tensors (CoefficientFunctions,
numpy arrays or floats); the driving force ``dpsi_neq/dI1e``, the stresses and the Newton
tangent of the implicit update are derivatives of these expressions by NGSolve's ``Diff``.
The implicit step (:class:`ImplicitUpdate`) is a backward-Euler step of the flow rule whose
unimodularity multiplier is taken at the end of the step:

    Cv = (Cv_n + h C) / det(Cv_n + h C)^(1/3),     h = dt k(C, Cv),   k = 2 dpsi_neq/dI1e / eta_K

i.e. :func:`ngvpf.energies.viscous_update` with the step ratio ``h`` solved for by a scalar
Newton iteration.  ``Cv`` is symmetric positive definite with ``det Cv = 1`` for every ``h >= 0``
(a positive combination of SPD tensors, normalised), ``Cv -> C`` as ``dt -> inf``: stable at any
step, first order.

In a phase-field run (a ``[klp]`` section, :class:`KLPSection`) the displacement problem of a
step holds the step ratio and the dissipation coefficient of every point
(:func:`psi_neq_incremental`) and the step is solved until they are those of its solution
(:class:`FieldUpdate`, :meth:`ngvpf.model.functional.IncrementalFunctional.update_lagged`).
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import ClassVar

import ngsolve as ngs
import numpy as np

from .. import energies
from ..kinematics import Sym3
from ..params import ParameterError, _Params, _set, check_choice, check_real
from ..solvers import SolverError
from ..units import DIMENSIONS, UnitError, to_si

# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------
#: the units of stress a material may be given in; ``"1"``: in the units of a run (stresses in
#: ``mu_eq``, times in ``tau_d``, see :meth:`KLPMaterial.scaled`)
STRESS_UNITS = {**DIMENSIONS["stress"], "1": None}


def _stress_factor(unit_text: str, key: str) -> float:
    """SI value of a stress unit (``"MPa"``)."""
    units = DIMENSIONS["stress"]
    if unit_text not in units:
        raise UnitError(f"{key}: {unit_text!r} is not a unit of stress; allowed: "
                        f"{', '.join(units)}")
    return units[unit_text]


def _in_unit(owner: str, name: str, value, kind: str, unit: str):
    """``value`` in the material's ``unit`` of stress (seconds for time): a number is taken as
    it is, a string ``"<number> <unit>"`` is converted.  ``kind``: ``stress`` (``"13.5 kPa"``),
    ``viscosity`` (stress times seconds, ``"7.014 MPa s"``) or ``compliance2`` (inverse stress
    squared, ``"1e6 1/MPa^2"``)."""
    if not isinstance(value, str):
        return value
    key = f"{owner}.{name}"
    if unit == "1":
        raise UnitError(f"{key} = {value!r}: a material scaled to the units of a run "
                        f"(unit = '1') takes plain numbers")
    s = _stress_factor(unit, key)
    if kind == "stress":
        return to_si(value, "stress", key) / s
    m = re.match(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$", value)
    if not m:
        raise UnitError(f"{key} = {value!r} is not a number with a unit")
    number, text = float(m.group(1)), m.group(2).replace(" ", "").replace("*", "")
    if kind == "viscosity":
        if not text.endswith("s"):
            raise UnitError(f"{key} = {value!r}: a viscosity is a stress times seconds, "
                            f"e.g. '7.014 MPa s'")
        return number * _stress_factor(text[:-1], key) / s
    m2 = re.match(r"^(?:1/(.+)\^2|(.+)\^-2)$", text)
    if not m2:
        raise UnitError(f"{key} = {value!r}: expected an inverse squared stress, e.g. "
                        f"'1e6 1/MPa^2'")
    return number / _stress_factor(m2.group(1) or m2.group(2), key) ** 2 * s ** 2


def _check_exponent(owner: str, name: str, value) -> float:
    v = check_real(owner, name, value)
    if v == 0.0:
        raise ParameterError(f"{owner}.{name} = 0 is not allowed; allowed: any nonzero real "
                             f"(the energy's 1/(2 {name}) factor)", f"{owner}.{name}")
    return v


@dataclass(frozen=True)
class KLPMaterial(_Params):
    """Parameters of the Kumar & Lopez-Pamies (2016) material, in consistent units.

    Stresses are in ``unit`` (MPa by default), times in seconds; a string with a unit is
    converted on construction (``mu1="13.54 kPa"``, ``eta0="7.014 MPa s"``,
    ``K2="1e6 1/MPa^2"``).  The defaults are the VHB 4910 constants of Kumar & Lopez-Pamies.

    Parameters
    ----------
    mu1, mu2 : float
        Moduli of the two equilibrium terms, each in ``[0, inf)`` with ``mu1 + mu2 > 0``;
        the shear modulus is ``mu1 + mu2``.
    alpha1, alpha2 : float
        Exponents of the equilibrium terms, any nonzero reals (1: neo-Hookean).
    m1, m2 : float
        Moduli of the two non-equilibrium terms, in ``[0, inf)`` (both 0: no viscous branch).
    a1, a2 : float
        Exponents of the non-equilibrium terms, any nonzero reals.
    eta0 : float
        Viscosity at rest, in ``(0, inf)`` (stress times seconds).
    etainf : float
        Viscosity of the fully shear-thinned material, in ``(0, eta0]``.
    beta1 : float
        Exponent of the deformation enhancement ``K1 (I1v^beta1 - 3^beta1)``, in ``(0, inf)``.
    beta2 : float
        Exponent of the shear thinning ``(K2 J2NE)^beta2``, in ``(0, inf)``.
    K1 : float
        Deformation enhancement of the viscosity, in ``[0, inf)`` (stress times seconds).
    K2 : float
        Shear-thinning coefficient, in ``[0, inf)`` (inverse stress squared); ``K1 = K2 = 0``
        is a constant viscosity ``eta0``.
    unit : str
        The unit of stress of the numbers (``Pa``, ``kPa``, ``MPa`` ...); ``"1"``: the numbers
        are in the units of a phase-field run (:meth:`scaled`).
    """

    SECTION: ClassVar[str] = "material"

    mu1: float = 13.54e-3
    alpha1: float = 1.0
    mu2: float = 1.08e-3
    alpha2: float = -2.474
    m1: float = 5.42e-3
    a1: float = -10.0
    m2: float = 20.78e-3
    a2: float = 1.948
    eta0: float = 7.014
    etainf: float = 0.1e-3
    beta1: float = 1.852
    beta2: float = 0.26
    K1: float = 3.507
    K2: float = 1.0e6
    unit: str = "MPa"

    def __post_init__(self):
        o = self.SECTION
        u = check_choice(o, "unit", self.unit, STRESS_UNITS)
        kinds = {"mu1": "stress", "mu2": "stress", "m1": "stress", "m2": "stress",
                 "eta0": "viscosity", "etainf": "viscosity", "K1": "viscosity",
                 "K2": "compliance2"}
        for name, kind in kinds.items():
            _set(self, name, _in_unit(o, name, getattr(self, name), kind, u))
        for name in ("mu1", "mu2", "m1", "m2", "K1", "K2"):
            _set(self, name, check_real(o, name, getattr(self, name), lo=0.0))
        if self.mu1 + self.mu2 <= 0.0:
            raise ParameterError(f"{o}.mu1 + {o}.mu2 = {self.mu1 + self.mu2!r} must be "
                                 f"positive (the shear modulus); allowed range (0, inf)",
                                 f"{o}.mu1")
        for name in ("alpha1", "alpha2", "a1", "a2"):
            _set(self, name, _check_exponent(o, name, getattr(self, name)))
        _set(self, "eta0", check_real(o, "eta0", self.eta0, lo=0.0, lo_open=True))
        _set(self, "etainf", check_real(o, "etainf", self.etainf, lo=0.0, hi=self.eta0,
                                        lo_open=True))
        for name in ("beta1", "beta2"):
            _set(self, name, check_real(o, name, getattr(self, name), lo=0.0, lo_open=True))

    @classmethod
    def from_gaussian(cls, mu: float, m: float, eta: float, unit: str = "MPa") -> KLPMaterial:
        """The special case of the paper's (Ciambella et al.) Gaussian material: one
        neo-Hookean term each (``alpha1 = a1 = 1``, ``mu2 = m2 = 0``) and the constant
        viscosity ``eta`` (``K1 = K2 = 0``): ``psi_eq = mu/2 (I1 - 3)``, ``psi_neq = m/2 (I1e -
        3)``, ``Cv_dot = (m/eta) (C - 1/3 (C : Cv^-1) Cv)``, relaxation time ``eta/m``."""
        return cls(mu1=mu, alpha1=1.0, mu2=0.0, alpha2=1.0, m1=m, a1=1.0, m2=0.0, a2=1.0,
                   eta0=eta, etainf=eta, beta1=1.0, beta2=1.0, K1=0.0, K2=0.0, unit=unit)

    @classmethod
    def from_material(cls, material) -> KLPMaterial:
        """The dimensionless Gaussian :class:`ngvpf.params.Material` (stress in ``mu_eq``,
        time in ``tau_d``): ``mu = 1``, ``m = beta``, ``eta = beta tau``.  Needs ``beta > 0``
        and ``0 < tau < inf``."""
        beta, tau = material.beta, material.tau
        if not (beta > 0 and 0 < tau < math.inf):
            raise ParameterError(f"material: the KLP form of a Gaussian material needs beta > 0 "
                                 f"and 0 < tau < inf, got beta = {beta!r}, tau = {tau!r}",
                                 "material.tau")
        return cls.from_gaussian(1.0, beta, beta * tau)

    def scaled(self, stress: float, time: float) -> KLPMaterial:
        """The material in the units of a phase-field run: stresses in ``stress`` (given in
        this material's ``unit``, e.g. the shear modulus), times in ``time`` seconds (the
        damage time ``tau_d``); ``unit = "1"``.  Moduli divide by ``stress``, viscosities by
        ``stress * time``, ``K2`` multiplies by ``stress^2``; the exponents stay."""
        if self.unit == "1":
            raise ParameterError(f"{self.SECTION}.unit = '1': the material is already scaled",
                                 f"{self.SECTION}.unit")
        s = check_real(self.SECTION, "scale of stress", stress, lo=0.0, lo_open=True)
        t = check_real(self.SECTION, "scale of time", time, lo=0.0, lo_open=True)
        return dataclasses.replace(
            self, mu1=self.mu1 / s, mu2=self.mu2 / s, m1=self.m1 / s, m2=self.m2 / s,
            eta0=self.eta0 / (s * t), etainf=self.etainf / (s * t), K1=self.K1 / (s * t),
            K2=self.K2 * s * s, unit="1")

    def si_factor(self) -> float:
        """Pa per unit of stress of the numbers (``unit = "1"`` has none)."""
        if self.unit == "1":
            raise ParameterError(f"{self.SECTION}.unit = '1' has no SI value",
                                 f"{self.SECTION}.unit")
        return DIMENSIONS["stress"][self.unit]

    def physical_scales(self) -> dict:
        """The ``[physical]`` constants that the material fixes, in SI: ``mu_eq`` its shear
        modulus, ``mu_neq = m1 + m2`` and ``tau_v`` its relaxation time at rest (0 without a
        viscous branch)."""
        si = self.si_factor()
        return {"mu_eq": self.shear_modulus * si, "mu_neq": (self.m1 + self.m2) * si,
                "tau_v": self.relaxation_time if self.viscous else 0.0}

    @property
    def viscous(self) -> bool:
        """Whether there is a non-equilibrium branch (``m1 + m2 > 0``)."""
        return self.m1 != 0.0 or self.m2 != 0.0

    @property
    def shear_modulus(self) -> float:
        """``mu1 + mu2``, the equilibrium shear modulus at rest."""
        return self.mu1 + self.mu2

    @property
    def relaxation_time(self) -> float:
        """``eta0/(m1 + m2)``, the linearised relaxation time at rest (``inf`` without a
        viscous branch)."""
        m = self.m1 + self.m2
        return self.eta0 / m if m > 0 else math.inf


@dataclass(frozen=True)
class KLPSection(KLPMaterial):
    """The Kumar-Lopez-Pamies material of a run in place of the Gaussian energies of
    ``[material]`` (the fields of ``KLPMaterial``, defaults VHB 4910).  The run needs
    ``[physical]``, whose ``mu_eq``, ``mu_neq`` and ``tau_v`` follow from this section (the
    linearised material that ``material.beta, tau`` describe); the damage constants stay in
    ``[material]`` and ``[physical]``.
    """

    SECTION: ClassVar[str] = "klp"


# the parameters of the section are those of the material (their docs: the TOML comments)
KLPSection.__doc__ = (KLPSection.__doc__.rstrip() + "\n\n"
                      + KLPMaterial.__doc__[KLPMaterial.__doc__.index("    Parameters"):])


# ---------------------------------------------------------------------------------------------
# energies and the viscosity: pure functions
# ---------------------------------------------------------------------------------------------
def lopez_pamies(I, moduli, exponents) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""``sum_r 3^(1-a_r)/(2 a_r) mu_r (I^a_r - 3^a_r)`` over the terms with ``mu_r != 0``.

    Zero at ``I = 3``; ``mu/2 (I - 3)`` for one term with ``a = 1`` (neo-Hookean); its
    derivative at ``I = 3`` is ``sum mu_r / 2`` whatever the exponents (the shear modulus is
    ``sum mu_r``)."""
    out = 0.0 * I
    for mu, a in zip(moduli, exponents):
        if mu != 0.0:
            out = out + (3.0 ** (1.0 - a) / (2.0 * a) * mu) * (I ** a - 3.0 ** a)
    return out


def psi_eq(C: Sym3, mat: KLPMaterial) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""Equilibrium energy ``psi_eq(I1)``, ``I1 = C : I`` (``det C = 1``)."""
    return lopez_pamies(C.trace(), (mat.mu1, mat.mu2), (mat.alpha1, mat.alpha2))


def psi_neq_of(I1e, mat: KLPMaterial) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""Non-equilibrium energy as a function of its invariant ``I1e = C : Cv^-1``."""
    return lopez_pamies(I1e, (mat.m1, mat.m2), (mat.a1, mat.a2))


def psi_neq(C: Sym3, Cv: Sym3, mat: KLPMaterial) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""Non-equilibrium energy ``psi_neq(I1e)``, ``I1e = C : Cv^-1`` (``det C = det Cv = 1``)."""
    return psi_neq_of(C.inner_inv(Cv), mat)


def deviatoric_invariant(C: Sym3, Cv: Sym3) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""``I1e^2/3 - I2e`` of ``Ce = Cv^-1 C`` (``= 1/2 |dev Be|^2 >= 0``), cancellation-free.

    With ``X`` the in-plane block of ``Ce`` and ``x33`` its out-of-plane entry,

        I1e^2/3 - I2e = 1/4 ((x11 - x22)^2 + 4 x12 x21) + 1/12 (x11 + x22 - 2 x33)^2,

    which is exactly zero only at ``Ce = I`` (for diagonal tensors it is a sum of squares: no
    round-off can make it negative, which the power ``(K2 J2NE)^beta2`` would not survive)."""
    A = Cv.inv()
    x11 = A.t11 * C.t11 + A.t12 * C.t12
    x22 = A.t12 * C.t12 + A.t22 * C.t22
    x33 = A.t33 * C.t33
    d = x11 - x22
    out = 0.25 * d * d
    if not (isinstance(C.t12, (int, float)) and C.t12 == 0
            and isinstance(Cv.t12, (int, float)) and Cv.t12 == 0):
        x12 = A.t11 * C.t12 + A.t12 * C.t22
        x21 = A.t12 * C.t11 + A.t22 * C.t12
        out = out + x12 * x21
    s = x11 + x22 - 2.0 * x33
    return out + s * s / 12.0


def viscosity_of(dev2, I1v, dpsi, mat: KLPMaterial) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""The deformation-enhanced shear-thinning viscosity

        eta_K = etainf + (eta0 - etainf + K1 (I1v^beta1 - 3^beta1)) / (1 + (K2 J2NE)^beta2),

    ``J2NE = dev2 (2 dpsi)^2`` with ``dev2 = I1e^2/3 - I2e`` (:func:`deviatoric_invariant`),
    ``I1v = tr Cv``, ``dpsi = dpsi_neq/dI1e`` (a derivative of :func:`psi_neq_of`, given by the
    caller).  ``eta0`` exactly when ``K1 = K2 = 0``."""
    num = mat.eta0 - mat.etainf
    if mat.K1 != 0.0:
        num = num + mat.K1 * (I1v ** mat.beta1 - 3.0 ** mat.beta1)
    if mat.K2 == 0.0:
        return mat.etainf + num
    j2 = dev2 * (2.0 * dpsi) * (2.0 * dpsi)
    return mat.etainf + num / (1.0 + (mat.K2 * j2) ** mat.beta2)


def viscosity(C: Sym3, Cv: Sym3, dpsi,
              mat: KLPMaterial) -> ngs.CoefficientFunction | np.ndarray | float:
    r""":func:`viscosity_of` at ``C`` and ``Cv``."""
    return viscosity_of(deviatoric_invariant(C, Cv), Cv.trace(), dpsi, mat)


def invariants(C: Sym3, Cv: Sym3) -> tuple:
    r"""``(I1e, I1e^2/3 - I2e, I1v)`` of ``Ce = Cv^-1 C`` and ``Cv``: what the flow rule's
    factor depends on (:func:`deviatoric_invariant`)."""
    return C.inner_inv(Cv), deviatoric_invariant(C, Cv), Cv.trace()


def rate_and_viscosity(I1e, dev2, I1v, mat: KLPMaterial) -> tuple:
    r"""``(k, eta_K)``: the flow rule's factor ``k = 2 (dpsi_neq/dI1e) / eta_K`` and the
    viscosity as functions of the invariants (:func:`invariants`), with ``dpsi_neq/dI1e`` by
    ``Diff`` of :func:`psi_neq_of` in ``I1e``, which must be a variable of ``Diff`` (a
    Parameter or a GridFunction; a number is made a CoefficientFunction)."""
    if isinstance(I1e, (int, float)):
        I1e = ngs.CoefficientFunction(I1e)
    if not mat.viscous:
        return 0.0 * I1e, mat.eta0 + 0.0 * I1e
    dpsi = psi_neq_of(I1e, mat).Diff(I1e)
    eta = viscosity_of(dev2, I1v, dpsi, mat)
    return 2.0 * dpsi / eta, eta


def rate_factor_of(I1e, dev2, I1v, mat: KLPMaterial) -> ngs.CoefficientFunction:
    r"""``k = 2 (dpsi_neq/dI1e) / eta_K`` of the flow rule as a function of the invariants
    (:func:`invariants`; :func:`rate_and_viscosity`).  Positive when ``m1 + m2 > 0`` (each
    term's derivative is ``3^(1-a) m/2 I1e^(a-1) > 0``); ``m/eta0`` in the Gaussian case."""
    return rate_and_viscosity(I1e, dev2, I1v, mat)[0]


def rate_factor(C: Sym3, Cv: Sym3, mat: KLPMaterial) -> ngs.CoefficientFunction:
    r"""``k = 2 (dpsi_neq/dI1e) / eta_K`` of ``Cv_dot = k (C - 1/3 (C : Cv^-1) Cv)``
    (:func:`rate_factor_of` of the :func:`invariants` of ``C`` and ``Cv``)."""
    return rate_factor_of(*invariants(C, Cv), mat)


def viscous_rate(C: Sym3, Cv: Sym3, mat: KLPMaterial) -> Sym3:
    r"""The flow rule ``Cv_dot = k (C - 1/3 (C : Cv^-1) Cv)`` (:func:`rate_factor`); it keeps
    ``det Cv = 1`` (``Cv^-1 : Cv_dot = 0``)."""
    k = rate_factor(C, Cv, mat)
    return (C + Cv.scale(-C.inner_inv(Cv) / 3.0)).scale(k)


def psi_neq_incremental(C: Sym3, B: Sym3, h, c,
                        mat: KLPMaterial) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""The non-equilibrium part of the incremental energy of a step with the viscous data of
    the points held (the displacement problem of a phase-field step, docs/materials.md):

        psi_neq(C, Cv) + c (B : Cv^-1 - 3),    Cv = (B + h C) / det(B + h C)^(1/3),

    ``B`` the (unimodular) base tensor of the step, ``h`` the step ratio and ``c = eta_K/(2
    dt)`` the dissipation coefficient of the point.  Over unimodular ``Cv`` the expression is
    stationary where ``Cv ~ B + (dpsi_neq/dI1e / c) C``, i.e. at the ``Cv`` of the expression
    exactly when ``h = 2 dt (dpsi_neq/dI1e) / eta_K``, the implicit step's own condition
    (:class:`FieldUpdate`); there its derivative in ``C`` is the non-equilibrium stress at the
    updated ``Cv`` (envelope theorem).  For one neo-Hookean term and a constant viscosity it
    is :func:`ngvpf.energies.psi_neq_incremental` with ``beta = m1``, ``c = m1/(2h)``.  At
    ``h = 0`` (frozen) it is ``psi_neq(C, B)``."""
    Cv = energies.viscous_update(B, C, h)
    return psi_neq(C, Cv, mat) + c * (B.inner_inv(Cv) - 3.0)


class FieldUpdate:
    r"""The implicit step of ``Cv`` (module docstring) at every quadrature point at once.

    At each point, find ``h >= 0`` with ``r(h) = h - dt_q k(C, Cv(h)) = 0``, ``Cv(h) =
    unimod(B + h C)``, for the strain ``C`` of the current displacement and the base ``B``
    of the step: the safeguarded Newton iteration of :class:`ImplicitUpdate`, vectorised over
    the points, its residual and tangent interpolated from two compiled expressions (the
    invariants ``q`` of ``Cv(h)`` with ``dq/dh``, and ``k(q)`` with ``dk/dq``, each by
    ``Diff``).  A point is done when its residual or its Newton correction is below ``tol h``
    (its ``eta_K`` is then that of the last evaluation, off by a relative ``tol``).  ``dt_q``
    is per point (a BDF2 step's normalised step, see
    :func:`ngvpf.energies.bdf2_viscous_base`).

    Parameters
    ----------
    mat : KLPMaterial
        The material in the units of the run (:meth:`KLPMaterial.scaled`).
    C, B : Sym3
        CoefficientFunctions of the strain and the base tensor.
    space : IntegrationRuleSpace
        The scalar space of the points.
    compile : callable
        Compiles a CoefficientFunction (:class:`~ngvpf.model.compiling.FormCompiler`).
    tol, maxit, stall_tol : float, int, float
        As in :class:`ImplicitUpdate`; ``tol`` 1e-9 by default, far below the relative change
        at which a phase-field step stops iterating these data
        (``solver.tolerances.lagged_tol``).
    """

    def __init__(self, mat: KLPMaterial, C: Sym3, B: Sym3, space, compile, tol: float = 1e-9,
                 maxit: int = 60, stall_tol: float = 1e-8):
        self.mat, self.tol, self.maxit, self.stall_tol = mat, tol, maxit, stall_tol
        self.h = ngs.GridFunction(space, name="klp_h")
        q_gf = [ngs.GridFunction(space) for _ in range(3)]
        # dq/dh as the derivative in a shift s = 0 of h (Diff in a GridFunction does not pass
        # through the components of the vector-valued base field)
        shift = ngs.Parameter(0.0)
        M = B + C.scale(self.h + shift)
        mu = M.det() ** (1.0 / 3.0)
        i1e, dev2, i1v = invariants(C, M)
        q = [ngs.CoefficientFunction(x) for x in (mu * i1e, mu * mu * dev2, i1v / mu)]
        self._q_cf = compile(ngs.CoefficientFunction((*q, *(x.Diff(shift) for x in q))))
        self._q_out = ngs.GridFunction(ngs.VectorValued(space, 6))
        # k(q) and dk/dq, again as derivatives in shifts of the point values
        dq = [ngs.Parameter(0.0) for _ in range(3)]
        k, eta = rate_and_viscosity(*(g + s for g, s in zip(q_gf, dq)), mat)
        self._k_cf = compile(ngs.CoefficientFunction((k, *(k.Diff(s) for s in dq), eta)))
        self._k_out = ngs.GridFunction(ngs.VectorValued(space, 5))
        self._q_gf = q_gf
        self.iterations = 0

    def _evaluate(self, h: np.ndarray, dt: np.ndarray) -> tuple:
        """``(r, dr/dh, eta_K)`` at the step ratios ``h``."""
        n = len(h)
        self.h.vec.FV().NumPy()[:] = h
        self._q_out.Interpolate(self._q_cf)
        qv = self._q_out.vec.FV().NumPy().reshape(6, n)
        for g, row in zip(self._q_gf, qv[:3]):
            g.vec.FV().NumPy()[:] = row
        self._k_out.Interpolate(self._k_cf)
        kv = self._k_out.vec.FV().NumPy().reshape(5, n)
        with np.errstate(invalid="ignore"):
            dk = kv[1] * qv[3] + kv[2] * qv[4] + kv[3] * qv[5]
        return h - dt * kv[0], 1.0 - dt * dk, kv[4].copy()

    def __call__(self, dt: np.ndarray, guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(h, eta_K)`` at every point for the per-point steps ``dt`` (an array, >= 0),
        Newton started from ``guess``; raises :class:`~ngvpf.solvers.SolverError` where it
        does not converge.  ``iterations`` holds the sweeps over the points."""
        dt = np.asarray(dt, dtype=float)
        h = np.where(np.isfinite(guess) & (guess > 0), guess, 0.0)
        if not self.mat.viscous:
            self.iterations = 0
            return np.zeros_like(h), np.full_like(h, self.mat.eta0)
        lo, hi = np.zeros_like(h), np.full_like(h, np.inf)
        done = np.zeros(h.shape, dtype=bool)
        for it in range(1, self.maxit + 1):
            r, dr, eta = self._evaluate(h, dt)
            if not np.all(np.isfinite(r[~done])):
                bad = int(np.flatnonzero(~np.isfinite(r) & ~done)[0])
                raise SolverError("KLP viscous update: non-finite residual",
                                  f"point {bad}: h = {h[bad]!r}, dt = {dt[bad]!r}")
            done |= np.abs(r) <= self.tol * h
            if done.all():
                self.iterations = it
                return h, eta
            lo = np.where(r < 0.0, np.maximum(lo, h), lo)
            hi = np.where(r > 0.0, np.minimum(hi, h), hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                hn = np.where(np.isfinite(dr) & (dr != 0.0), h - r / dr, np.nan)
            out = ~((lo < hn) & (hn < hi))       # outside the bracket: bisect, or expand it
            expand = 2.0 * np.maximum(np.maximum(lo, -r), 1e-300)
            hn = np.where(out, np.where(np.isfinite(hi), 0.5 * (lo + hi), expand), hn)
            stalled = (hn == h) & ~done
            if np.any(stalled & (np.abs(r) > self.stall_tol * h)):
                break
            done |= stalled
            # a Newton correction below the tolerance ends the point's iteration: its residual
            # after the correction is of the correction's square (no sweep to check it)
            last = ~done & ~out & (np.abs(hn - h) <= self.tol * np.abs(hn))
            h = np.where(done, h, hn)
            done |= last
            if done.all():
                self.iterations = it
                return h, eta
        worst = int(np.argmax(np.where(done, 0.0, np.abs(r) / np.maximum(h, 1e-300))))
        raise SolverError("KLP viscous update did not converge",
                          f"{it} sweeps, {int((~done).sum())} points left; point {worst}: "
                          f"h = {h[worst]!r}, residual {r[worst]!r}, dt = {dt[worst]!r}")


# ---------------------------------------------------------------------------------------------
# the implicit step at a material point
# ---------------------------------------------------------------------------------------------
class ImplicitUpdate:
    r"""The implicit step of ``Cv`` at one material point with fixed principal axes.

    For diagonal ``C`` and ``Cv_n`` (unimodular) and a step ``dt``, find ``h >= 0`` with

        r(h) = h - dt k(C, Cv(h)) = 0,    Cv(h) = (Cv_n + h C) / det(Cv_n + h C)^(1/3),

    (the backward-Euler step of the module docstring) by Newton's method on ``h`` with the
    tangent ``dr/dh`` by ``Diff``, safeguarded by the bracket that the signs of ``r`` give
    (``r(0) = -dt k(C, Cv_n) < 0``, ``r -> inf`` as ``h -> inf`` because ``k`` is bounded:
    ``eta_K >= etainf > 0``).  Converged when ``|r| <= tol h``, or when the iteration no
    longer moves ``h`` with ``|r| <= stall_tol h``: near the relaxed state ``J2NE -> 0``, and
    the power ``(K2 J2NE)^beta2`` amplifies the round-off of ``J2NE`` into ``k`` (``r`` is noisy
    at ``1e-12 h`` there, while ``Cv`` depends on ``h`` only through ``Cv_n - C``, itself
    small).  Raises :class:`~ngvpf.solvers.SolverError` otherwise, after ``maxit``
    iterations, or on a non-finite value.

    Parameters
    ----------
    mat : KLPMaterial
        The material.
    tol : float
        Relative tolerance on ``h``.
    maxit : int
        Newton iterations before the step counts as failed.
    stall_tol : float
        The relative residual accepted when round-off stops the iteration.
    """

    def __init__(self, mat: KLPMaterial, tol: float = 1e-12, maxit: int = 60,
                 stall_tol: float = 1e-8):
        from ngsolve.meshes import Make1DMesh
        self.mat, self.tol, self.maxit, self.stall_tol = mat, tol, maxit, stall_tol
        self._c = [ngs.Parameter(1.0) for _ in range(3)]
        self._v = [ngs.Parameter(1.0) for _ in range(3)]
        self._h = ngs.Parameter(0.0)
        self._q = [ngs.Parameter(x) for x in (3.0, 0.0, 3.0)]
        C = Sym3(self._c[0], 0.0, self._c[1], self._c[2])
        Cv_n = Sym3(self._v[0], 0.0, self._v[1], self._v[2])
        # r(h) = h - dt k(q(h)) with the chain rule dr/dh = 1 - dt dk/dq . dq/dh, each factor by
        # Diff: one expression for the invariants q of Cv(h), one for k(q).  (Diff of the
        # composed expression repeats the shared subtrees: 20 times the evaluation cost.)
        # Cv(h) = M / mu, M = Cv_n + h C, mu = det(M)^(1/3): the invariants are homogeneous in
        # Cv (degrees -1, -2, 1), which keeps mu a single node of the expression
        M = Cv_n + C.scale(self._h)
        mu = M.det() ** (1.0 / 3.0)
        i1e, dev2, i1v = invariants(C, M)
        q = [ngs.CoefficientFunction(x) for x in (mu * i1e, mu * mu * dev2, i1v / mu)]
        self._q_cf = ngs.CoefficientFunction((*q, *(x.Diff(self._h) for x in q))).Compile()
        k = rate_factor_of(*self._q, mat)
        self._k_cf = ngs.CoefficientFunction((k, *(k.Diff(x) for x in self._q))).Compile()
        self._mesh = Make1DMesh(1)          # kept: the point refers to it
        self._mip = self._mesh(0.5)
        self._viscous = mat.m1 != 0.0 or mat.m2 != 0.0
        self._dt = 0.0
        self._last = (0.0, 0.0)

    def _residual(self, h: float) -> tuple[float, float]:
        """``(r(h), dr/dh)`` at the Parameters' ``C`` and ``Cv_n``."""
        self._h.Set(h)
        q = self._q_cf(self._mip)
        for p, x in zip(self._q, q[:3]):
            p.Set(x)
        k = self._k_cf(self._mip)
        return (h - self._dt * k[0],
                1.0 - self._dt * (k[1] * q[3] + k[2] * q[4] + k[3] * q[5]))

    def step_ratio(self, C: np.ndarray, Cv_n: np.ndarray, dt: float,
                   guess: float | None = None) -> tuple[float, int]:
        """``(h, iterations)`` of the step from ``Cv_n`` to the end value ``C`` (diagonals);
        Newton starts from ``guess`` (e.g. the previous step's ``h``), else from 0."""
        if dt == 0.0 or not self._viscous:
            return 0.0, 0
        for p, x in zip(self._c, C):
            p.Set(float(x))
        for p, x in zip(self._v, Cv_n):
            p.Set(float(x))
        self._dt = float(dt)
        lo, hi = 0.0, math.inf
        h = guess if guess is not None and guess > 0 else 0.0
        for it in range(1, self.maxit + 1):
            r, dr = self._residual(h)
            if not math.isfinite(r):
                raise SolverError("KLP viscous update: non-finite residual",
                                  f"h = {h!r}, C = {list(C)}, Cv_n = {list(Cv_n)}, dt = {dt!r}")
            if abs(r) <= self.tol * h:
                return h, it
            if r < 0.0:
                lo = max(lo, h)
            else:
                hi = min(hi, h)
            hn = h - r / dr if (math.isfinite(dr) and dr != 0.0) else math.nan
            if not (lo < hn < hi):        # outside the bracket: bisect (or expand it)
                hn = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * max(lo, -r, 1e-300)
            if hn == h:                  # no longer moves: round-off
                if abs(r) <= self.stall_tol * h:
                    return h, it
                break
            h = hn
        raise SolverError("KLP viscous update did not converge",
                          f"{it} Newton iterations, h = {h!r}, residual {r!r}, "
                          f"C = {list(C)}, Cv_n = {list(Cv_n)}, dt = {dt!r}")

    def __call__(self, C: np.ndarray, Cv_n: np.ndarray, dt: float) -> tuple[np.ndarray, int]:
        """``(Cv, iterations)``: the viscous strain (diagonal) at the end of the step (Newton
        starts from the previous call's ``h``, scaled by the ratio of the steps)."""
        guess = self._last[0] * dt / self._last[1] if self._last[1] > 0 else None
        h, it = self.step_ratio(C, Cv_n, dt, guess)
        self._last = (h, float(dt))
        return _normalised_update(C, Cv_n, h), it


def _normalised_update(C, Cv_n, h) -> np.ndarray:
    """:func:`ngvpf.energies.viscous_update` of diagonals (numpy); ``Cv = C`` at ``h = inf``."""
    Cs = Sym3(float(C[0]), 0.0, float(C[1]), float(C[2]))
    if not math.isfinite(h):
        return np.array([Cs.t11, Cs.t22, Cs.t33])
    Cv = energies.viscous_update(Sym3(float(Cv_n[0]), 0.0, float(Cv_n[1]), float(Cv_n[2])), Cs,
                                 h)
    return np.array([Cv.t11, Cv.t22, Cv.t33])
