"""Viscous strain ``Cv`` at the quadrature points.

``Cv`` lives in an :class:`ngsolve.comp.IntegrationRuleSpace` GridFunction: one component per
point for the bar (``a``), the symmetric in-plane block ``(v11, v12, v22)`` for the membrane; the
out-of-plane entries follow from ``det Cv = 1`` (see :mod:`ngvpf.kinematics`).  Every form that
reads it must integrate with :attr:`ViscousStrain.dx` (the space's own rule), otherwise the
values would be read at the wrong points without an error.

The step is :func:`ngvpf.energies.viscous_update`, evaluated for all points at once by
``GridFunction.Interpolate`` (vectorised in C++).  The limits are exact: ``tau = 0`` gives
``Cv = C``, ``tau = inf`` gives ``Cv = Cv_n``; in between a normalised backward-Euler step
(first order) or its BDF2 analogue (second order), stable for every ``dt/tau``.

The paper's scheme is also available (:meth:`ViscousStrain.explicit_update`): Lawson's explicit
fifth-order Runge-Kutta method on the flow rule :func:`ngvpf.energies.viscous_rate`, with as
many sub-steps at each point as its stability limit needs there (``C : Cv^-1`` reaches 1e4 in
broken elements, so a point there takes thousands of sub-steps where the bulk takes one).
"""
from __future__ import annotations

import math

import ngsolve as ngs
import numpy as np
from ngsolve.comp import IntegrationRuleSpace

from . import energies
from .kinematics import Sym3
from .solvers import SolverError

#: Lawson (1966), "An order five Runge-Kutta process with extended region of stability":
#: the rows of the (strictly lower) Butcher matrix and the weights; nodes = row sums
LAWSON5_A = ((),
             (1 / 12,),
             (-1 / 8, 3 / 8),
             (3 / 5, -9 / 10, 4 / 5),
             (39 / 80, -9 / 20, 3 / 20, 9 / 16),
             (-59 / 35, 66 / 35, 48 / 35, -12 / 7, 8 / 7))
LAWSON5_B = (7 / 90, 0.0, 16 / 45, 2 / 15, 16 / 45, 7 / 90)
LAWSON5_C = tuple(sum(row) for row in LAWSON5_A)
#: the method is stable on the real interval [-LAWSON5_STABILITY, 0] (|R(z)| <= 1; computed
#: from its stability function in the tests)
LAWSON5_STABILITY = 3.734


def lawson5_substeps(rho_dt, safety: float = 0.9) -> np.ndarray:
    """Sub-steps per point for a step whose (estimated) Jacobian spectral radius times ``dt``
    is ``rho_dt``: the least power of two ``m`` with ``rho_dt/m <= safety * 3.734``.  Powers of
    two group the points into few batches."""
    m = np.maximum(np.asarray(rho_dt, dtype=float) / (safety * LAWSON5_STABILITY), 1.0)
    return (2.0 ** np.ceil(np.log2(m) - 1e-12)).astype(np.int64)


def lawson5_integrate(rhs, y0, m: int) -> np.ndarray:
    """Integrate ``y' = rhs(s, y)`` over ``s in [0, 1]`` with ``m`` equal Lawson steps."""
    y = np.array(y0, dtype=float)
    hs = 1.0 / m
    for j in range(m):
        s0 = j * hs
        k = []
        for a_row, c in zip(LAWSON5_A, LAWSON5_C):
            yi = y.copy()
            for a, kk in zip(a_row, k):
                if a != 0.0:
                    yi += (hs * a) * kk
            k.append(rhs(s0 + c * hs, yi))
        for b, kk in zip(LAWSON5_B, k):
            if b != 0.0:
                y += (hs * b) * kk
    return y


def quadrature_rules(mesh, order: int) -> dict[ngs.ET, ngs.IntegrationRule]:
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


def bdf2_weights(dt: float, dt_prev: float) -> tuple[float, float, float]:
    """Variable-step BDF2: ``y'(t_n+1) ~ (alpha/dt) (y_n+1 - y*)`` with
    ``y* = ((1 + w) y_n - w^2/(1 + w) y_n-1) / alpha``, ``w = dt/dt_prev``,
    ``alpha = (1 + 2w)/(1 + w)``.  Returns ``(alpha, c_n, c_prev)`` with
    ``y* = c_n y_n + c_prev y_n-1``."""
    w = dt / dt_prev
    alpha = (1 + 2 * w) / (1 + w)
    return alpha, (1 + w) / alpha, -w * w / ((1 + w) * alpha)


class ViscousStrain:
    """``Cv`` at the quadrature points of ``mesh`` for the given kinematics.

    A step reads a *base* tensor ``B`` and a per-point step ratio ``h``:
    ``Cv = unimod(B + h C)``, the minimiser of ``psi_neq(C, Cv) + beta/(2h)(B : Cv^-1 - 3)``
    (:func:`ngvpf.energies.viscous_update`).  Backward Euler uses ``B = Cv_n``,
    ``h = dt/tau``; BDF2 uses ``B = unimod(c_n Cv_n + c_prev Cv_n-1)`` and
    ``h = dt/(alpha tau det(c_n Cv_n + c_prev Cv_n-1)^(1/3))`` (see :func:`bdf2_weights`), which
    is the same minimisation for the BDF2 rate; where that combination is not positive definite
    the point falls back to backward Euler.

    Attributes
    ----------
    gf, gf_n, gf_prev : GridFunction
        ``Cv`` now, at the start of the step, one step earlier.
    gf_base : GridFunction
        The base tensor's stored components and the step ratio of the current step, in one
        field (read by the forms; :meth:`tensor_base`, ``h_q``).
    h_q : CoefficientFunction
        The step ratio at the points (the last component of ``gf_base``).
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
            # components (v11, v12, v22); a vector-valued space evaluates fast in compiled
            # forms (the symmetric matrix-valued one falls back to a slow generic apply)
            self.space = ngs.VectorValued(base, kinematics.cv_components)
        self.rules = quadrature_rules(mesh, order)
        self.dx = ngs.dx(intrules=self.rules)
        self.gf = ngs.GridFunction(self.space, name="Cv")
        self.gf_n = ngs.GridFunction(self.space, name="Cv_n")
        self.gf_prev = ngs.GridFunction(self.space, name="Cv_prev")
        # the base tensor and the step ratio in one field: a form reads every field it
        # depends on once per pair of trial-function components in its Hessian, and one
        # field read of four components costs as much as one of three (a separate h field
        # took 16 % of the viscous Hessian's assembly)
        n = kinematics.cv_components
        self.gf_base = ngs.GridFunction(ngs.VectorValued(base, n + 1), name="Cv_base_h")
        self.h_q = self.gf_base[n]
        self.bdf2_fallback = 0
        self.reset()

    def weights(self) -> np.ndarray:
        """Quadrature weights (times the Jacobian) of the points, in the order of the space:
        ``int f dx = weights . f(points)``."""
        lf = ngs.LinearForm(self.scalar_space)
        lf += self.scalar_space.TestFunction() * self.dx
        lf.Assemble()
        return lf.vec.FV().NumPy().copy()

    # -- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        """``Cv = I`` everywhere (the natural state)."""
        self.gf.Interpolate(self.kin.identity_components())
        for g in (self.gf_n, self.gf_prev):
            g.vec.data = self.gf.vec
        self.set_base(self.gf)
        self._base_arrays()[1][:] = 0.0

    def _t(self, gf) -> Sym3:
        return self.kin.viscous_tensor(gf)

    def tensor(self) -> Sym3:
        """The current ``Cv`` as a :class:`Sym3` of CoefficientFunctions."""
        return self._t(self.gf)

    def tensor_n(self) -> Sym3:
        """``Cv_n`` (start of the step)."""
        return self._t(self.gf_n)

    def tensor_prev(self) -> Sym3:
        """``Cv_n-1``."""
        return self._t(self.gf_prev)

    def tensor_base(self) -> Sym3:
        """The base tensor ``B`` of the current step."""
        return self._t(self.gf_base if self.kin.cv_components > 1 else self.gf_base[0])

    def _base_arrays(self):
        """Views of the stored components of the base tensor (layout of :meth:`_arrays`) and
        of the step ratio ``h`` in :attr:`gf_base`."""
        n = self.kin.cv_components
        a = self.gf_base.vec.FV().NumPy().reshape(n + 1, -1)
        return (a[0] if n == 1 else a[:n]), a[n]

    def set_base(self, gf) -> None:
        """The base tensor := the viscous strain ``gf`` (the step ratio is kept)."""
        self._base_arrays()[0][...] = self._arrays(gf)

    def accept(self) -> None:
        """The current value becomes the start value of the next step."""
        self.gf_prev.vec.data = self.gf_n.vec
        self.gf_n.vec.data = self.gf.vec

    def restore(self) -> None:
        """Undo an update (a rejected step)."""
        self.gf.vec.data = self.gf_n.vec

    def _arrays(self, gf):
        a = gf.vec.FV().NumPy()
        return a if self.kin.cv_components == 1 else a.reshape(self.kin.cv_components, -1)

    # -- step --------------------------------------------------------------------------------
    def prepare(self, h: float, bdf2=None) -> None:
        """Set base and step ratio for a step with ``h = dt/tau`` (0: frozen).

        ``bdf2 = (alpha, c_n, c_prev)`` from :func:`bdf2_weights` selects BDF2; ``None``
        backward Euler.
        """
        self.set_base(self.gf_n)
        base, hq = self._base_arrays()
        hq[:] = h
        self.bdf2_fallback = 0
        if bdf2 is None or h == 0.0 or math.isinf(h):
            return
        alpha, cn, cp = bdf2
        Bh, hh, ok = energies.bdf2_viscous_base(self._t(self._arrays(self.gf_n)),
                                                self._t(self._arrays(self.gf_prev)),
                                                h, alpha, cn, cp)
        comps = self.kin.stored_array(Bh)
        if self.kin.cv_components == 1:
            base[ok] = comps[ok]
        else:
            base[:, ok] = comps[:, ok]
        hq[ok] = hh[ok]
        self.bdf2_fallback = int((~ok).sum())

    def explicit_update(self, c_start: np.ndarray, c_end: np.ndarray, dt: float, tau: float,
                        safety: float = 0.9) -> int:
        """``Cv`` at the end of a step by Lawson's explicit fifth-order Runge-Kutta method (the
        paper's Appendix) from ``Cv_n``, with ``C`` linear in time between the stored
        components ``c_start`` and ``c_end`` (arrays in the layout of the space).

        Each point takes ``m`` equal sub-steps (:func:`lawson5_substeps`) with the spectral
        radius bounded by ``h max(C_start : Cv_n^-1, C_end : Cv_n^-1)``, ``h = dt/tau``.
        ``det Cv = 1`` holds by construction (the stored components determine the rest).
        Returns the largest sub-step count; raises :class:`~ngvpf.solvers.SolverError` if the
        result is not a finite positive definite tensor.
        """
        kin = self.kin
        h = dt / tau
        v0 = self._arrays(self.gf_n).copy()
        Cv0 = kin.viscous_tensor(v0)
        i1 = np.maximum(kin.viscous_tensor(c_start).inner_inv(Cv0),
                        kin.viscous_tensor(c_end).inner_inv(Cv0))
        m_pt = lawson5_substeps(h * i1, safety)
        out = self._arrays(self.gf)
        for m in np.unique(m_pt):
            idx = m_pt == m
            cs, ce = c_start[..., idx], c_end[..., idx]

            def rhs(s, v, cs=cs, ce=ce):
                C = kin.viscous_tensor((1.0 - s) * cs + s * ce)
                return kin.stored_array(energies.viscous_rate(C, kin.viscous_tensor(v), 1.0)) * h

            out[..., idx] = lawson5_integrate(rhs, v0[..., idx], int(m))
        T = kin.viscous_tensor(out)
        ok = np.isfinite(out).all() and np.all(T.t11 > 0) and np.all(np.asarray(T.det2()) > 0)
        if not ok:
            raise SolverError("explicit viscous update failed",
                              "a non-finite or non-positive-definite Cv after the Runge-Kutta "
                              "sub-steps")
        return int(m_pt.max(initial=1))

    def update_cf(self, C: Sym3, mode: str) -> ngs.CoefficientFunction:
        """The stored components of the updated ``Cv`` as one CoefficientFunction of ``C`` and
        of the prepared base and step ratio (which it reads at evaluation time, so it can be
        built and compiled once): ``relaxed``: ``C``; ``evolve``: ``unimod(B + h C)``."""
        if mode == "relaxed":
            return self.kin.stored_components(C)
        if mode == "evolve":
            return self.kin.stored_components(
                energies.viscous_update(self.tensor_base(), C, self.h_q))
        raise ValueError(f"no update expression for viscous mode {mode!r}")

    def update(self, C: Sym3, mode: str, cf=None) -> None:
        """The viscous strain at the end of the step for the current strain ``C``:
        ``relaxed``: ``Cv = C``; ``frozen``: ``Cv = Cv_n``; otherwise
        ``Cv = unimod(B + h C)`` with the prepared base and step ratio.  ``cf``: the
        (compiled) :meth:`update_cf` of the same ``C`` and mode, to skip building it."""
        if mode == "frozen":
            self.restore()
            return
        self.gf.Interpolate(self.update_cf(C, mode) if cf is None else cf)

    def update_arrays(self, C: Sym3, mode: str) -> None:
        """:meth:`update` from ``C`` as a :class:`Sym3` of numpy arrays, one value per point in
        the layout of the space: the same formulas on the stored point values instead of an
        interpolation of :meth:`update_cf`."""
        if mode == "frozen":
            self.restore()
            return
        if mode == "relaxed":
            T = C
        elif mode == "evolve":
            base, hq = self._base_arrays()
            T = energies.viscous_update(self._t(base), C, hq)
        else:
            raise ValueError(f"no update for viscous mode {mode!r}")
        self._arrays(self.gf)[...] = self.kin.stored_array(T)

