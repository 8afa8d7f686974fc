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

    data_key : callable, optional
        Returns everything else the quadratic part depends on, the values of ``hessian_key``
        included (e.g. the step length and the vector of the damage target ``d*``; numpy
        arrays are compared entrywise).  With it, the quadratic part's energy and gradient
        are not integrated at every call but evaluated from its expansion at the point ``x0``
        where the key last changed, exact for a quadratic:
        ``E_q(x) = E_q(x0) + r_q(x0) . s + 1/2 s . K_q s`` and ``r_q(x) = r_q(x0) + K_q s``,
        ``s = x - x0`` (a matrix-vector product instead of an integration: half of the
        energy and gradient integrations of a cutting step were of this part, each costing
        about as much as one of the nonlinear part).

    The matrix ``mat`` is the nonlinear form's, with the quadratic Hessian added after every
    assembly: the same object from call to call, so a direct solver can reuse its analysis.
    """

    def __init__(self, space, nonlinear, quadratic, dx, hessian_key, data_key=None):
        self.nonlinear = ngs.BilinearForm(space, symmetric=True)
        self.nonlinear += ngs.Variation(nonlinear * dx)
        self.quadratic = ngs.BilinearForm(space, symmetric=True)
        self.quadratic += ngs.Variation(quadratic * dx)
        self._key = hessian_key
        self._assembled_key = None
        self._pattern_checked = False
        self._r = None
        self._data_key = data_key
        self._expanded_key = None         # data key of the expansion point x0
        self._x0 = self._r0 = self._s = None
        self._e0 = 0.0

    @property
    def mat(self):
        return self.nonlinear.mat

    def Energy(self, x) -> float:  # noqa: N802 (the BilinearForm interface)
        if self._data_key is None:
            return self.nonlinear.Energy(x) + self.quadratic.Energy(x)
        s = self._step_from_x0(x)
        self._r.data = self.quadratic.mat * s
        e_q = self._e0 + ngs.InnerProduct(self._r0, s) + 0.5 * ngs.InnerProduct(s, self._r)
        return self.nonlinear.Energy(x) + e_q

    def Apply(self, x, r):  # noqa: N802
        if self._r is None:
            self._r = x.CreateVector()
        self.nonlinear.Apply(x, r)
        if self._data_key is None:
            self.quadratic.Apply(x, self._r)
            r.data += self._r
            return
        s = self._step_from_x0(x)
        r.data += self._r0
        r.data += self.quadratic.mat * s

    def AssembleLinearization(self, x):  # noqa: N802
        self.nonlinear.AssembleLinearization(x)
        self._quadratic_hessian(x)
        if not self._pattern_checked:
            if not _same_pattern(self.nonlinear.mat, self.quadratic.mat):
                raise RuntimeError("SplitEnergyForm: the two parts have different sparsity "
                                   "patterns; their matrices cannot be added entrywise")
            self._pattern_checked = True
        self.nonlinear.mat.AsVector().data += self.quadratic.mat.AsVector()

    def _quadratic_hessian(self, x):
        """Assemble the quadratic part's Hessian if its key changed (at any point: it is the
        same everywhere)."""
        key = self._key()
        if key != self._assembled_key:
            self.quadratic.AssembleLinearization(x)
            self._assembled_key = key

    def _step_from_x0(self, x):
        """``s = x - x0``, with a new expansion point ``x0 = x`` (its energy, gradient and the
        Hessian integrated there) when the data key changed."""
        key = self._data_key()
        if self._x0 is None:
            self._x0, self._r0, self._s = x.CreateVector(), x.CreateVector(), x.CreateVector()
            if self._r is None:
                self._r = x.CreateVector()
        if self._expanded_key is None or not _same_key(key, self._expanded_key):
            self._quadratic_hessian(x)
            self._x0.data = x
            self.quadratic.Apply(x, self._r0)
            self._e0 = self.quadratic.Energy(x)
            self._expanded_key = tuple(k.copy() if isinstance(k, np.ndarray) else k
                                       for k in key)
        self._s.data = x - self._x0
        return self._s


def _same_key(a, b) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(p, q) if isinstance(p, np.ndarray) or isinstance(q, np.ndarray)
        else p == q for p, q in zip(a, b))


def _same_pattern(a, b) -> bool:
    if a.nze != b.nze or a.height != b.height:
        return False
    _, ca, pa = a.CSR()
    _, cb, pb = b.CSR()
    return bool(np.array_equal(np.asarray(ca), np.asarray(cb))
                and np.array_equal(np.asarray(pa), np.asarray(pb)))
