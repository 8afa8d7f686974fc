"""Viscous strain ``Cv`` at the quadrature points.

``Cv`` lives in an :class:`ngsolve.comp.IntegrationRuleSpace` GridFunction: one component per
point for the bar (``a``), the symmetric in-plane block (3 components) for the membrane; the
out-of-plane entries follow from ``det Cv = 1`` (see :mod:`ngvpf.kinematics`).  Every form that
reads it must integrate with :attr:`ViscousStrain.dx` (the space's own rule), otherwise the
values would be read at the wrong points without an error.

The step is :func:`ngvpf.energies.viscous_update`, evaluated for all points at once by
``GridFunction.Interpolate`` (vectorised in C++).  The three regimes are exact:
``tau = 0`` gives ``Cv = C``, ``tau = inf`` gives ``Cv = Cv_n``, anything in between the
normalised backward-Euler step with ``h = dt/tau``.
"""
from __future__ import annotations

import math

import ngsolve as ngs
from ngsolve.comp import IntegrationRuleSpace

from . import energies
from .kinematics import Sym3


def quadrature_rules(mesh, order: int):
    """The integration rules of ``IntegrationRuleSpace(mesh, order)``.

    1D meshes have no ``ET.SEGM`` entry in ``GetIntegrationRules()``; the Gauss rule of
    degree ``2 order`` is the one the space uses there.
    """
    if mesh.dim == 1:
        return {ngs.ET.SEGM: ngs.IntegrationRule(ngs.ET.SEGM, 2 * order)}
    return IntegrationRuleSpace(mesh, order=order).GetIntegrationRules()


def step_ratio(dt: float, tau: float) -> float:
    """``h = dt/tau`` with the limits ``tau = 0 -> inf`` and ``tau = inf -> 0``."""
    if tau == 0.0:
        return math.inf
    if math.isinf(tau):
        return 0.0
    return dt / tau


class ViscousStrain:
    """``Cv`` at the quadrature points of ``mesh`` for the given kinematics.

    Attributes
    ----------
    gf : GridFunction
        The current value (after the last :meth:`update`).
    gf_n : GridFunction
        The value at the start of the step (``Cv_n``).
    dx : DifferentialSymbol
        ``dx`` with the space's integration rules; use it in every form that reads ``Cv``.
    """

    def __init__(self, mesh, kinematics, order: int):
        self.mesh = mesh
        self.kin = kinematics
        self.order = order
        base = IntegrationRuleSpace(mesh, order=order)
        self.scalar_space = base
        if kinematics.cv_components == 1:
            self.space = base
        else:
            self.space = ngs.MatrixValued(base, dim=2, symmetric=True)
        self.rules = quadrature_rules(mesh, order)
        self.dx = ngs.dx(intrules=self.rules)
        self.gf = ngs.GridFunction(self.space, name="Cv")
        self.gf_n = ngs.GridFunction(self.space, name="Cv_n")
        self.reset()

    def weights(self):
        """Quadrature weights (times the Jacobian) of the points, in the order of the space:
        ``int f dx = weights . f(points)``."""
        lf = ngs.LinearForm(self.scalar_space)
        lf += self.scalar_space.TestFunction() * self.dx
        lf.Assemble()
        return lf.vec.FV().NumPy().copy()

    # -- state -------------------------------------------------------------------------------
    def reset(self):
        """``Cv = I`` everywhere (the natural state)."""
        self.gf.Interpolate(self.kin.identity_components())
        self.gf_n.vec.data = self.gf.vec

    def tensor(self) -> Sym3:
        """The current ``Cv`` as a :class:`Sym3` of CoefficientFunctions."""
        return self.kin.viscous_tensor(self.gf)

    def tensor_n(self) -> Sym3:
        """``Cv_n`` (start of the step) as a :class:`Sym3`."""
        return self.kin.viscous_tensor(self.gf_n)

    def accept(self):
        """The current value becomes the start value of the next step."""
        self.gf_n.vec.data = self.gf.vec

    def restore(self):
        """Undo an update (a rejected step)."""
        self.gf.vec.data = self.gf_n.vec

    # -- update ------------------------------------------------------------------------------
    def update(self, C: Sym3, h: float):
        """``Cv = unimod(Cv_n + h C)`` at every quadrature point, ``C`` the current strain.

        ``h = inf`` sets ``Cv = C``; ``h = 0`` leaves ``Cv = Cv_n``.
        """
        if h == 0.0:
            self.restore()
            return
        if math.isinf(h):
            target = C
        else:
            target = energies.viscous_update(self.tensor_n(), C, h)
        self.gf.Interpolate(self.kin.stored_components(target))

    def set_to(self, C: Sym3):
        """``Cv = C`` (relaxed state, e.g. after a quasi-static pre-stretch), also as ``Cv_n``."""
        self.gf.Interpolate(self.kin.stored_components(C))
        self.accept()
