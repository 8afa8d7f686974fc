"""Energy forms for the Newton solvers: ``Variation`` of an energy, with its quadratic part
linearised once.

A solver needs four things of an energy form: ``Energy(x)``, the gradient ``Apply(x, r)``,
the Hessian ``AssembleLinearization(x)`` and the assembled matrix ``mat``.  A
``BilinearForm`` holding ``Variation(E*dx)`` provides them; NGSolve's linearisation
differentiates the whole integrand twice at every quadrature point, at a cost that grows with
the number of trial-function components it depends on.  For the coupled (u, d) functional

    Pi(u, d) = g(d) W(C(u)) + [w(d, grad d) + 3 chi/(4 dt) (d - d*)^2]

the bracket is quadratic in ``d``: its Hessian depends on ``dt`` only.  :class:`SplitEnergyForm`
takes the energy as the sum of a nonlinear and a quadratic part, assembles the Hessian of the
quadratic part by the same ``Variation`` linearisation but only when its parameters change, and
adds it to the Hessian of the nonlinear part.  Energy, gradient and Hessian are those of the
sum, to round-off.  The nonlinear part does not depend on ``grad d``; measured on the default
cutting mesh, one assembly of the coupled Hessian takes 0.36 s instead of 0.66 s (viscous,
``bench/scaling.py``) and 0.07 s + 0.1 s once per step instead of 0.16 s (elastic).
"""
from __future__ import annotations

import numpy as np
import ngsolve as ngs


class SplitEnergyForm:
    """``Variation((E_nl + E_q) dx)`` on ``space`` with the Hessian of ``E_q`` cached.

    Parameters
    ----------
    space : FESpace
    nonlinear, quadratic : CoefficientFunction
        The two parts of the energy density in the trial functions of ``space``; ``quadratic``
        must be a polynomial of degree at most 2 in them (its Hessian is then the same at every
        point; checked in the tests, not here).
    dx : DifferentialSymbol
        The integration measure (the quadrature rule of the viscous strain).
    hessian_key : callable
        Returns the values the Hessian of ``quadratic`` depends on (e.g. the step length in the
        damage viscosity); it is re-assembled when they change.

    The matrix ``mat`` is the nonlinear form's, with the quadratic Hessian added after every
    assembly: the same object from call to call, so a direct solver can reuse its analysis.
    """

    def __init__(self, space, nonlinear, quadratic, dx, hessian_key):
        self.nonlinear = ngs.BilinearForm(space, symmetric=True)
        self.nonlinear += ngs.Variation(nonlinear * dx)
        self.quadratic = ngs.BilinearForm(space, symmetric=True)
        self.quadratic += ngs.Variation(quadratic * dx)
        self._key = hessian_key
        self._assembled_key = None
        self._r = None

    @property
    def mat(self):
        return self.nonlinear.mat

    def Energy(self, x) -> float:  # noqa: N802 (the BilinearForm interface)
        return self.nonlinear.Energy(x) + self.quadratic.Energy(x)

    def Apply(self, x, r):  # noqa: N802
        if self._r is None:
            self._r = x.CreateVector()
        self.nonlinear.Apply(x, r)
        self.quadratic.Apply(x, self._r)
        r.data += self._r

    def AssembleLinearization(self, x):  # noqa: N802
        self.nonlinear.AssembleLinearization(x)
        key = self._key()
        if key != self._assembled_key:
            first = self._assembled_key is None
            self.quadratic.AssembleLinearization(x)
            if first and not _same_pattern(self.nonlinear.mat, self.quadratic.mat):
                raise RuntimeError("SplitEnergyForm: the two parts have different sparsity "
                                   "patterns; their matrices cannot be added entrywise")
            self._assembled_key = key
        self.nonlinear.mat.AsVector().data += self.quadratic.mat.AsVector()


def _same_pattern(a, b) -> bool:
    if a.nze != b.nze or a.height != b.height:
        return False
    _, ca, pa = a.CSR()
    _, cb, pb = b.CSR()
    return bool(np.array_equal(np.asarray(ca), np.asarray(cb))
                and np.array_equal(np.asarray(pa), np.asarray(pb)))
