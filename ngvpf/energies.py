"""Energy densities of the model as pure functions (docs/model.md sections 2-4).

Every function takes its arguments explicitly and returns an expression built with ``+ - * /``
and ``**``: an NGSolve CoefficientFunction when the arguments are CoefficientFunctions or
trial functions, a number or numpy array otherwise.  Stresses, driving forces and tangents
are derivatives of these expressions (``Diff``/``Variation``); nothing here is a stress.

Notation (dimensionless): ``C`` and ``Cv`` are :class:`~ngvpf.kinematics.Sym3` tensors with
``det C = det Cv = 1``; ``beta = mu_neq/mu_eq``; ``chi = G_c/(l_f mu_eq)``; time in ``tau_d``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .kinematics import Sym3

if TYPE_CHECKING:
    import ngsolve as ngs


def psi_eq(C: Sym3) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""Equilibrium neo-Hookean energy, ``psi_eq = 1/2 (C : I - 3)``."""
    return 0.5 * (C.trace() - 3.0)


def psi_neq(C: Sym3, Cv: Sym3, beta) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""Non-equilibrium energy, ``psi_neq = beta/2 (C : Cv^-1 - 3)``."""
    return 0.5 * beta * (C.inner_inv(Cv) - 3.0)


def viscous_update(Cv_n: Sym3, C: Sym3, h) -> Sym3:
    r"""Viscous strain after a step of ``h = dt/tau`` with ``C`` held at its end value.

        Cv = (Cv_n + h C) / det(Cv_n + h C)^(1/3)

    This is the exact minimiser, over unimodular ``Cv``, of the incremental viscous potential

        psi_neq(C, Cv) + beta/(2h) (Cv_n : Cv^-1 - 3)

    whose second term is ``dt * phi_v`` of docs/model.md section 3 to leading order in
    ``Cv - Cv_n`` (``phi_v = beta tau/4 (Cv^-1 Cv_dot Cv^-1) : Cv_dot``).  It is a normalised
    backward-Euler step of ``Cv_dot = (1/tau) (C - 1/3 (C : Cv^-1) Cv)``: first order, stable
    for every ``h >= 0`` (a positive combination of SPD tensors stays SPD), ``det Cv = 1`` to
    round-off, ``Cv = Cv_n`` at ``h = 0`` and ``Cv -> C`` as ``h -> inf``.
    """
    M = Cv_n + C.scale(h)
    return M.scale(M.det() ** (-1.0 / 3.0))


def viscous_rate(C: Sym3, Cv: Sym3, tau) -> Sym3:
    r"""The viscous flow rule (docs/model.md section 3),

        Cv_dot = (1/tau) (C - 1/3 (C : Cv^-1) Cv),

    the stationarity condition of ``psi_neq + phi_v`` in ``Cv_dot`` on unimodular tensors
    (``det Cv`` stays 1).  Used by the explicit Runge-Kutta update
    (:meth:`ngvpf.viscous.ViscousStrain.explicit_update`); the implicit one is
    :func:`viscous_update`.  Its Jacobian in ``Cv`` has spectral radius at most
    ``(C : Cv^-1)/tau`` (checked in the tests), which sets the explicit step limit.
    """
    return (C + Cv.scale(-C.inner_inv(Cv) / 3.0)).scale(1.0 / tau)


def bdf2_viscous_base(Cv_n: Sym3, Cv_prev: Sym3, h, alpha, c_n,
                      c_prev) -> tuple[Sym3, np.ndarray, np.ndarray]:
    r"""Base tensor and step ratio of a BDF2 viscous step.

    With the BDF2 rate ``Cv_dot ~ (alpha/dt)(Cv - B)``, ``B = c_n Cv_n + c_prev Cv_n-1``, the
    incremental potential ``psi_neq(C, Cv) + beta/(2h') (B : Cv^-1 - 3 det(B)^(1/3))`` with
    ``h' = h/alpha`` has the same minimiser and the same condensed value as the backward-Euler
    one with the unimodular base ``B^ = B / b`` and ratio ``h^ = h'/b``, ``b = det(B)^(1/3)``.
    Returns ``(B^, h^, ok)``; ``ok`` is false where ``B`` is not positive definite (large
    changes per step), where the caller uses backward Euler instead.
    """
    B = Cv_n.scale(c_n) + Cv_prev.scale(c_prev)
    det2 = B.det2()
    ok = (B.t11 > 0) & (det2 > 0) & (B.t33 > 0)
    b = np.where(ok, np.abs(B.det()) ** (1.0 / 3.0), 1.0)
    return B.scale(1.0 / b), h / (alpha * b), ok


def psi_neq_incremental(C: Sym3, Cv_n: Sym3, beta,
                        h) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""Non-equilibrium energy with the viscous strain condensed out over one step.

    ``min over unimodular Cv of [psi_neq(C, Cv) + beta/(2h) (Cv_n : Cv^-1 - 3)]``, attained at
    :func:`viscous_update`, equals

        3 beta/(2h) (det(Cv_n + h C)^(1/3) - 1 - h)
          = 3 beta/2 ((I1 - 3) + h (I2 - 3)) / ((1 + h)^2 S(x)),

    with ``I1 = C : Cv_n^-1``, ``I2 = C^-1 : Cv_n``, ``det(Cv_n + h C) = 1 + h I1 + h^2 I2 + h^3``,
    ``x = h ((I1 - 3) + h (I2 - 3)) / (1 + h)^3`` and ``S(x) = (1+x)^(2/3) + (1+x)^(1/3) + 1``.
    The second form has no cancellation at small ``h`` and is exact at ``h = 0``
    (``= psi_neq(C, Cv_n)``, frozen viscous strain); it tends to 0 as ``h -> inf`` (relaxed).
    Its derivative in ``C`` is that of ``psi_neq`` at the updated ``Cv`` (envelope theorem), so
    ``P_neq`` and the tangent come out of ``Variation`` consistently, with no u-Cv iteration.
    """
    i1 = C.inner_inv(Cv_n) - 3.0
    i2 = C.inv().inner(Cv_n) - 3.0
    num = i1 + h * i2
    x = h * num / (1.0 + h) ** 3
    # one cube root, squared for the (2/3) power: the Hessian of a power costs as much as the
    # rest of the expression (40 % of the assembly of the viscous u-Hessian with two powers)
    y = (1.0 + x) ** (1.0 / 3.0)
    return 1.5 * beta * num / ((1.0 + h) ** 2 * (y * y + y + 1.0))


def degradation(d, residual=0.0) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""Degradation ``g(d) = (1 - k) (1 - d)^2 + k`` with the residual stiffness ``k``.

    ``g(0) = 1`` exactly (the sound material has its nominal moduli), ``g(1) = k`` keeps fully
    broken elements solvable; the driving force ``-g'(d) = 2 (1 - k)(1 - d)`` differs from the
    model's ``2 (1 - d)`` by the factor ``1 - k`` (1e-6 by default).
    """
    if isinstance(residual, (int, float)) and residual == 0:
        return (1.0 - d) * (1.0 - d)
    return (1.0 - residual) * (1.0 - d) * (1.0 - d) + residual


def fracture_energy_density(d, grad_d_sq, chi) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""AT1 fracture energy ``w(d) = chi (3/2 d + 3/32 |grad d|^2)`` (internal length 1/4).

    ``grad_d_sq`` is ``|grad d|^2``.  The optimal 1D profile is ``d = (1 - 2|x|)^2`` on
    ``|x| <= 1/2``, with energy ``chi`` (i.e. ``G_c``).
    """
    return chi * (1.5 * d + (3.0 / 32.0) * grad_d_sq)


def damage_viscous_increment(d, d_n, chi, dt) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""Damage-viscosity term of the incremental energy, ``3 chi/(4 dt) (d - d_n)^2``.

    It is ``dt`` times the potential ``3 chi/4 ddot^2`` with ``ddot = (d - d_n)/dt``; the
    dissipation of the step is twice that, ``3 chi/(2 dt) (d - d_n)^2``.
    """
    return (0.75 * chi / dt) * (d - d_n) * (d - d_n)


def viscous_dissipation_rate(Cv: Sym3, Cv_dot: Sym3, beta, tau,
                             g=1.0) -> ngs.CoefficientFunction | np.ndarray | float:
    r"""``P_v`` density, ``tau beta/2 g(d) (Cv^-1 Cv_dot) : (Cv_dot Cv^-1)`` (eq. 26).

    For block-diagonal tensors ``(A^-1 B) : (B A^-1) = tr(A^-1 B A^-1 B)``.
    """
    Ai = Cv.inv()
    # X = A^-1 B (block by block); tr(X X)
    x11 = Ai.t11 * Cv_dot.t11 + Ai.t12 * Cv_dot.t12
    x12 = Ai.t11 * Cv_dot.t12 + Ai.t12 * Cv_dot.t22
    x21 = Ai.t12 * Cv_dot.t11 + Ai.t22 * Cv_dot.t12
    x22 = Ai.t12 * Cv_dot.t12 + Ai.t22 * Cv_dot.t22
    x33 = Ai.t33 * Cv_dot.t33
    tr = x11 * x11 + 2.0 * x12 * x21 + x22 * x22 + x33 * x33
    return 0.5 * tau * beta * g * tr
