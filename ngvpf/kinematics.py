"""Kinematics of the two reduced problems, and the block-diagonal tensor algebra they share.

Both problems carry the right Cauchy-Green tensor ``C`` and the viscous strain ``Cv`` as
symmetric 3x3 tensors of the block-diagonal form

    T = [[t11, t12, 0  ],
         [t12, t22, 0  ],
         [0,   0,   t33]]

* bar (uniaxial stress, incompressible, docs/model.md section 2):
  ``C = diag(l^2, 1/l, 1/l)``, ``Cv = diag(a, a^-1/2, a^-1/2)``;
* membrane (plane stress, incompressible): ``C = diag(C2, c3)`` with ``C2 = F^T F`` and
  ``c3 = 1/det C2``; ``Cv = diag(Cv2, cv3)``, ``cv3 = 1/det Cv2``.

In both cases ``det C = 1`` holds identically as a function of the displacement, so the
energies never need a pressure field.

:class:`Sym3` does its arithmetic with ``+ - * /`` and ``**`` only, so the same formula runs on
NGSolve CoefficientFunctions (assembly, quadrature-point updates), on numpy arrays
(vectorised checks) and on Python floats (material-point tests).  Zero entries are kept as the
literal ``0.0`` and skipped, so the bar's expressions stay as short as the scalar formulas.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import ngsolve as ngs
import numpy as np


def _is_zero(a) -> bool:
    return isinstance(a, (int, float)) and a == 0


def _mul(a, b):
    if _is_zero(a) or _is_zero(b):
        return 0.0
    return a * b


def _add(*terms):
    terms = [t for t in terms if not _is_zero(t)]
    if not terms:
        return 0.0
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


@dataclass(frozen=True)
class Sym3:
    """Symmetric block-diagonal 3x3 tensor ``[[t11, t12, 0], [t12, t22, 0], [0, 0, t33]]``."""

    t11: Any
    t12: Any
    t22: Any
    t33: Any

    # -- invariants ----------------------------------------------------------------------
    def trace(self) -> ngs.CoefficientFunction | np.ndarray | float:
        """``T : I = t11 + t22 + t33``."""
        return _add(self.t11, self.t22, self.t33)

    def det2(self) -> ngs.CoefficientFunction | np.ndarray | float:
        """Determinant of the in-plane block, ``t11 t22 - t12^2``."""
        return _add(_mul(self.t11, self.t22), -1.0 * _mul(self.t12, self.t12))

    def det(self) -> ngs.CoefficientFunction | np.ndarray | float:
        """``det T = (t11 t22 - t12^2) t33``."""
        return self.det2() * self.t33

    def inv(self) -> Sym3:
        """Inverse (block by block)."""
        d2 = self.det2()
        t12 = 0.0 if _is_zero(self.t12) else -1.0 * self.t12 / d2
        return Sym3(self.t22 / d2, t12, self.t11 / d2, 1.0 / self.t33)

    def inner(self, other: Sym3) -> ngs.CoefficientFunction | np.ndarray | float:
        """``T : S = t11 s11 + 2 t12 s12 + t22 s22 + t33 s33``."""
        return _add(_mul(self.t11, other.t11), 2.0 * _mul(self.t12, other.t12),
                    _mul(self.t22, other.t22), _mul(self.t33, other.t33))

    def inner_inv(self, other: Sym3) -> ngs.CoefficientFunction | np.ndarray | float:
        """``T : S^-1``."""
        return self.inner(other.inv())

    # -- linear algebra ------------------------------------------------------------------
    def __add__(self, other: Sym3) -> Sym3:
        return Sym3(_add(self.t11, other.t11), _add(self.t12, other.t12),
                    _add(self.t22, other.t22), _add(self.t33, other.t33))

    def scale(self, s) -> Sym3:
        """``s T`` for a scalar ``s``."""
        return Sym3(_mul(s, self.t11), _mul(s, self.t12), _mul(s, self.t22), _mul(s, self.t33))


# ---------------------------------------------------------------------------------------------
# the two kinematics
# ---------------------------------------------------------------------------------------------
class BarKinematics:
    """Uniaxial stress in an incompressible bar.

    The deformation gradient is the stretch ``l = 1 + u'``;
    ``C = diag(l^2, 1/l, 1/l)``; the viscous strain has one unknown ``a``,
    ``Cv = diag(a, a^-1/2, a^-1/2)``.
    """

    name = "bar"
    dim = 1
    cv_components = 1

    @staticmethod
    def deformation(u):
        """The stretch ``l = 1 + du/dx`` (the node that stresses are differentiated against)."""
        return 1.0 + ngs.Grad(u)[0]

    @staticmethod
    def right_cauchy_green(F) -> Sym3:
        """``C = diag(l^2, 1/l, 1/l)``."""
        return Sym3(F * F, 0.0, 1.0 / F, 1.0 / F)

    @staticmethod
    def jacobian(F):
        """In-plane Jacobian; for the bar the stretch itself (must stay positive)."""
        return F

    @staticmethod
    def viscous_tensor(cv) -> Sym3:
        """``Cv = diag(a, a^-1/2, a^-1/2)`` from the stored component ``a``."""
        r = cv ** (-0.5)
        return Sym3(cv, 0.0, r, r)

    @staticmethod
    def stored_components(T: Sym3):
        """What is stored of a unimodular tensor: ``a = T_11``."""
        return T.t11

    @staticmethod
    def stored_array(T: Sym3):
        """Numpy layout of the stored component (one value per point)."""
        return T.t11

    @staticmethod
    def identity_components():
        return 1.0


class MembraneKinematics:
    """Plane stress in an incompressible membrane (docs/model.md section 2).

    ``F = I + grad u`` (2x2), ``C2 = F^T F``, ``c3 = 1/det C2``; the viscous strain stores its
    in-plane block ``Cv2`` (3 components) and ``cv3 = 1/det Cv2``.
    """

    name = "membrane"
    dim = 2
    cv_components = 3

    @staticmethod
    def deformation(u):
        return ngs.Id(2) + ngs.Grad(u)

    @staticmethod
    def right_cauchy_green(F) -> Sym3:
        """``C = diag(F^T F, 1/det(F^T F))`` of a 2x2 CoefficientFunction, or of a numpy stack
        of 2x2 matrices (shape ``(..., 2, 2)``: one tensor per entry)."""
        if isinstance(F, np.ndarray):
            C2 = np.swapaxes(F, -1, -2) @ F
            c11, c12, c22 = C2[..., 0, 0], C2[..., 0, 1], C2[..., 1, 1]
        else:
            C2 = F.trans * F
            c11, c12, c22 = C2[0, 0], C2[0, 1], C2[1, 1]
        return Sym3(c11, c12, c22, 1.0 / (c11 * c22 - c12 * c12))

    @staticmethod
    def jacobian(F):
        """``det F`` of the in-plane deformation (must stay positive)."""
        return ngs.Det(F)

    @staticmethod
    def viscous_tensor(cv) -> Sym3:
        """``Cv = diag(Cv2, 1/det Cv2)`` from the stored components ``(v11, v12, v22)``."""
        v11, v12, v22 = cv[0], cv[1], cv[2]
        return Sym3(v11, v12, v22, 1.0 / (v11 * v22 - v12 * v12))

    @staticmethod
    def stored_components(T: Sym3):
        """The in-plane block as the components ``(t11, t12, t22)``."""
        return ngs.CoefficientFunction((T.t11, T.t12, T.t22))

    @staticmethod
    def stored_array(T: Sym3):
        """Numpy layout of the stored components: rows ``(t11, t12, t22)`` (the component-blocked
        vector of a VectorValued quadrature space, reshaped to ``(3, n)``)."""
        return np.stack([np.broadcast_to(T.t11, np.shape(T.t22)), np.broadcast_to(
            T.t12, np.shape(T.t22)), T.t22])

    @staticmethod
    def identity_components():
        return ngs.CoefficientFunction((1.0, 0.0, 1.0))


KINEMATICS = {"bar": BarKinematics, "membrane": MembraneKinematics}
