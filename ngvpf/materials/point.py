r"""Homogeneous histories at a material point: uniaxial tension, pure shear, equibiaxial tension.

An incompressible material point with fixed principal axes, stretched by ``lambda(t)`` along
axis 1:

* ``uniaxial``: ``F = diag(lambda, lambda^-1/2, lambda^-1/2)``, ``sigma_22 = sigma_33 = 0``;
* ``pure_shear`` (planar tension): ``F = diag(lambda, 1, 1/lambda)``, ``sigma_33 = 0``
  (``sigma_22`` is the stress of the constraint ``lambda_2 = 1``);
* ``equibiaxial``: ``F = diag(lambda, lambda, lambda^-2)``, ``sigma_33 = 0``.

``Cv`` starts at ``I`` and follows the material's implicit update step by step
(:class:`ngvpf.materials.klp.ImplicitUpdate` for :class:`~ngvpf.materials.klp.KLPMaterial`,
:func:`ngvpf.energies.viscous_update` with ``h = dt/tau`` for the Gaussian
:class:`ngvpf.params.Material`).  The Cauchy stress is

    sigma = 2 F dpsi/dC F^T - p I,    sigma_i = 2 lambda_i^2 dpsi/dC_ii - p,

with ``dpsi/dC_ii`` by ``Diff`` of the energies at the updated ``Cv`` and ``p`` from the
traction-free direction(s); energies are per unit volume.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import ngsolve as ngs
import numpy as np

from .. import energies
from ..kinematics import Sym3
from ..params import Material, ParameterError, check_choice
from . import klp

#: loading -> (what it is, the index of the traction-free direction that fixes the pressure)
LOADINGS = {
    "uniaxial": ("uniaxial tension, F = diag(l, l^-1/2, l^-1/2), sigma_22 = sigma_33 = 0", 1),
    "pure_shear": ("pure shear (planar tension), F = diag(l, 1, 1/l), sigma_33 = 0", 2),
    "equibiaxial": ("equibiaxial tension, F = diag(l, l, l^-2), sigma_33 = 0", 2),
}


def principal_stretches(loading: str, lam) -> np.ndarray:
    """The principal stretches ``(lambda_1, lambda_2, lambda_3)`` of ``loading`` at the stretch
    ``lam`` (a number or an array; the result has a last axis of length 3)."""
    lam = np.asarray(lam, dtype=float)
    one = np.ones_like(lam)
    if loading == "uniaxial":
        out = (lam, lam ** -0.5, lam ** -0.5)
    elif loading == "pure_shear":
        out = (lam, one, 1.0 / lam)
    elif loading == "equibiaxial":
        out = (lam, lam, lam ** -2.0)
    else:
        check_choice("point", "loading", loading, LOADINGS)
    return np.stack(out, axis=-1)


def triangle(lam_max: float = 3.0, t_half: float = 40.0) -> Callable[[np.ndarray], np.ndarray]:
    """``lambda(t)`` rising linearly from 1 to ``lam_max`` over ``[0, t_half]`` and back to 1 at
    ``2 t_half`` (then held at 1)."""
    def lam(t):
        s = np.clip(np.asarray(t, dtype=float) / t_half, 0.0, 2.0)
        return 1.0 + (lam_max - 1.0) * (1.0 - np.abs(s - 1.0))
    return lam


@dataclass(frozen=True)
class PointHistory:
    """A homogeneous history: one row per step (the first is the initial state).

    ``stretch``, ``sigma``, ``sigma_eq`` and ``cv`` have a column per principal direction;
    ``sigma`` is the Cauchy stress (``sigma_eq`` its equilibrium part), in the material's unit
    of stress; ``psi_eq``, ``psi_neq`` the energies per unit volume; ``iterations`` the Newton
    iterations of each step's viscous update."""

    loading: str
    t: np.ndarray
    stretch: np.ndarray
    sigma: np.ndarray
    sigma_eq: np.ndarray
    psi_eq: np.ndarray
    psi_neq: np.ndarray
    cv: np.ndarray
    iterations: np.ndarray

    def columns(self) -> dict:
        """``name -> array`` (``t, lambda1..3, sigma11..33, sigma_eq11..33, psi_eq, psi_neq,
        cv11..33, iterations``), e.g. for :func:`ngvpf.results.write_columns`."""
        out = {"t": self.t}
        for name, a in (("lambda", self.stretch), ("sigma", self.sigma),
                        ("sigma_eq", self.sigma_eq)):
            for i in range(3):
                out[f"{name}{i + 1}" if name == "lambda" else f"{name}{i + 1}{i + 1}"] = a[:, i]
        out.update(psi_eq=self.psi_eq, psi_neq=self.psi_neq)
        for i in range(3):
            out[f"cv{i + 1}{i + 1}"] = self.cv[:, i]
        out["iterations"] = self.iterations
        return out

    def sample(self, times) -> dict:
        """The :meth:`columns` interpolated linearly at ``times`` (exact at the steps)."""
        return {k: np.interp(times, self.t, v) for k, v in self.columns().items()
                if k != "iterations"}


class _Energies:
    """``psi_eq, psi_neq`` and their derivatives in the diagonal of ``C`` (by ``Diff``) at one
    point, for diagonal ``C`` and ``Cv``."""

    def __init__(self, psi_eq: Callable, psi_neq: Callable):
        from ngsolve.meshes import Make1DMesh
        self._c = [ngs.Parameter(1.0) for _ in range(3)]
        self._v = [ngs.Parameter(1.0) for _ in range(3)]
        C = Sym3(self._c[0], 0.0, self._c[1], self._c[2])
        Cv = Sym3(self._v[0], 0.0, self._v[1], self._v[2])
        pe = ngs.CoefficientFunction(psi_eq(C, Cv))
        pn = ngs.CoefficientFunction(psi_neq(C, Cv))
        self._cf = ngs.CoefficientFunction(
            (pe, pn, *(pe.Diff(c) for c in self._c), *(pn.Diff(c) for c in self._c))).Compile()
        self._mesh = Make1DMesh(1)          # kept: the point refers to it
        self._mip = self._mesh(0.5)

    def __call__(self, c: np.ndarray, v: np.ndarray) -> np.ndarray:
        for p, x in zip(self._c, c):
            p.Set(float(x))
        for p, x in zip(self._v, v):
            p.Set(float(x))
        return np.array(self._cf(self._mip))


def _gaussian_update(material: Material) -> Callable:
    tau = material.tau

    def update(c, v, dt):
        if tau == 0.0:
            return np.array(c, dtype=float), 0
        h = dt / tau
        Cv = energies.viscous_update(Sym3(v[0], 0.0, v[1], v[2]), Sym3(c[0], 0.0, c[1], c[2]), h)
        return np.array([Cv.t11, Cv.t22, Cv.t33]), 0
    return update


def _model(material, tol: float, maxit: int) -> tuple[_Energies, Callable]:
    if isinstance(material, klp.KLPMaterial):
        return (_Energies(lambda C, Cv: klp.psi_eq(C, material),
                          lambda C, Cv: klp.psi_neq(C, Cv, material)),
                klp.ImplicitUpdate(material, tol=tol, maxit=maxit))
    if isinstance(material, Material):
        return (_Energies(lambda C, Cv: energies.psi_eq(C),
                          lambda C, Cv: energies.psi_neq(C, Cv, material.beta)),
                _gaussian_update(material))
    raise ParameterError(f"material must be a KLPMaterial or a Material, got "
                         f"{type(material).__name__}")


def _time_grid(stretch, t, dt, t_end) -> tuple[np.ndarray, np.ndarray]:
    if callable(stretch):
        if t is not None:
            times = np.asarray(t, dtype=float)
        else:
            if dt is None or t_end is None or not (dt > 0 and t_end > 0):
                raise ParameterError("a stretch history given as a function needs dt > 0 and "
                                     "t_end > 0 (or the times t)")
            n = max(1, math.ceil(t_end / dt - 1e-9))
            times = np.linspace(0.0, t_end, n + 1)
        lam = np.asarray(stretch(times), dtype=float)
    else:
        if t is None:
            raise ParameterError("a stretch history given as values needs their times t")
        times, lam = np.asarray(t, dtype=float), np.asarray(stretch, dtype=float)
        if times.shape != lam.shape or times.ndim != 1 or times.size < 1:
            raise ParameterError(f"t and the stretches must be 1D arrays of one length, got "
                                 f"shapes {times.shape} and {lam.shape}")
        if dt is not None:
            if not dt > 0:
                raise ParameterError(f"dt = {dt!r} must be positive")
            pieces = [times[:1]]
            for a, b in zip(times[:-1], times[1:]):
                m = max(1, math.ceil((b - a) / dt - 1e-9))
                pieces.append(np.linspace(a, b, m + 1)[1:])
            fine = np.concatenate(pieces)
            lam, times = np.interp(fine, times, lam), fine
    if times.size > 1 and not np.all(np.diff(times) > 0):
        raise ParameterError("the times of a stretch history must increase strictly")
    if not (np.all(np.isfinite(lam)) and np.all(lam > 0)):
        raise ParameterError("the stretches must be finite and positive")
    return times, lam


def homogeneous(material, loading: str, stretch, t=None, *, dt: float | None = None,
                t_end: float | None = None, tol: float = 1e-12, maxit: int = 60) -> PointHistory:
    r"""The homogeneous history of ``material`` under ``loading`` (:data:`LOADINGS`).

    Parameters
    ----------
    material : KLPMaterial or Material
        The Kumar-Lopez-Pamies material (units of its parameters) or the Gaussian one of
        :mod:`ngvpf.energies` (dimensionless: stress in ``mu_eq``, time in ``tau_d``).
    loading : str
        ``uniaxial``, ``pure_shear`` or ``equibiaxial``.
    stretch : callable or array
        ``lambda(t)`` (vectorised), or the stretches at the times ``t``.
    t : array, optional
        The times of the steps (with a callable: optional; with values: required).
    dt : float, optional
        With a callable and no ``t``: the largest step over ``[0, t_end]`` (equal steps).
        With values: each interval of ``t`` is cut into equal steps of at most ``dt``,
        ``lambda`` linear in between.
    t_end : float, optional
        The end time, with a callable and no ``t``.
    tol, maxit : float, int
        Of the Newton solve of the KLP update (:class:`~ngvpf.materials.klp.ImplicitUpdate`).

    The first row is the state at ``t[0]`` with ``Cv = I`` (the material at rest).  Raises
    :class:`~ngvpf.params.ParameterError` for a bad history or loading and
    :class:`~ngvpf.solvers.SolverError` when a viscous update does not converge.
    """
    check_choice("point", "loading", loading, LOADINGS)
    times, lam = _time_grid(stretch, t, dt, t_end)
    free = LOADINGS[loading][1]
    ener, update = _model(material, tol, maxit)
    stretches = principal_stretches(loading, lam)
    c_all = stretches * stretches
    n = times.size
    sigma, sigma_eq, cv = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
    psi_e, psi_n, its = np.zeros(n), np.zeros(n), np.zeros(n, dtype=int)
    v = np.ones(3)
    for i in range(n):
        c = c_all[i]
        if i > 0:
            v, its[i] = update(c, v, times[i] - times[i - 1])
        out = ener(c, v)
        s_eq, s_neq = 2.0 * c * out[2:5], 2.0 * c * out[5:8]
        sigma_eq[i] = s_eq - s_eq[free]
        sigma[i] = sigma_eq[i] + s_neq - s_neq[free]
        psi_e[i], psi_n[i], cv[i] = out[0], out[1], v
    return PointHistory(loading, times, stretches, sigma, sigma_eq, psi_e, psi_n, cv, its)
