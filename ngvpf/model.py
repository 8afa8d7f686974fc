"""The discrete viscoelastic phase-field model on a mesh: spaces, fields, forms, one staggered
step and the energy ledger.  Generic over the kinematics (bar or membrane); the problems in
:mod:`ngvpf.problems` add geometry, boundary conditions and loading.

Time-discrete problem (MODEL.md section 4), step ``t_n -> t_n + dt`` with ``h = dt/tau``::

    Pi(u, d) = int m g(d) [psi_eq(C) + psi_neq^h(C; Cv_n)] + w(d) + 3 chi/(4 dt) (d - d_n)^2,
    d_n <= d <= 1,

where ``psi_neq^h`` is the non-equilibrium energy with the viscous strain condensed out
(:func:`ngvpf.energies.psi_neq_incremental`) and ``m(x)`` an optional modulus factor.
``Pi`` is minimised alternately: ``u`` by Newton (``Variation``), ``d`` by a primal-dual active
set step on the quadratic problem in ``d`` (also from ``Variation``), until ``d`` changes by less
than ``stagger_tol``; then ``Cv = unimod(Cv_n + h C)`` at the quadrature points.  Because
``Cv`` is the exact minimiser of the incremental viscous potential for the current ``C``, the
alternation is an alternate minimisation of one functional and needs no inner u-Cv loop.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import ngsolve as ngs

from . import energies
from .params import Discretisation, Material, Solver
from .solvers import (DamageInfo, EnergyNewton, SolverError, Timers, _csr,
                      primal_dual_active_set)
from .viscous import ViscousStrain, step_ratio


@dataclass
class StepInfo:
    """What one converged staggered step did."""

    staggered: int = 0
    newton: int = 0
    newton_per_solve: list = field(default_factory=list)
    pdas: int = 0
    dd_last: float = 0.0       # max |d^k - d^(k-1)| of the last alternation
    dd_step: float = 0.0       # max |d - d_n| over the step
    kkt: float = 0.0
    decrement: float = 0.0


class PhaseFieldModel:
    """Fields and forms of the model on ``mesh``.

    Parameters
    ----------
    mesh : ngsolve.Mesh
    kinematics : class from :mod:`ngvpf.kinematics`
    material, discretisation, solver : parameter dataclasses
    u_dirichlet : dict
        Keyword arguments of the displacement space that mark Dirichlet boundaries, e.g.
        ``{"dirichlet": "left|right"}`` or ``{"dirichletx": "...", "dirichlety": "..."}``.
    d_dirichlet : str
        Boundaries where ``d`` is prescribed ("" for none).
    modulus_factor : CoefficientFunction or float
        ``m(x)`` multiplying both elastic energies (a weak spot).
    """

    def __init__(self, mesh, kinematics, material: Material, discretisation: Discretisation,
                 solver: Solver, u_dirichlet: dict, d_dirichlet: str = "",
                 modulus_factor=1.0):
        self.mesh = mesh
        self.kin = kinematics
        self.mat = material
        self.disc = discretisation
        self.solver = solver
        self.timers = Timers()
        if kinematics.dim == 1:
            self.V = ngs.H1(mesh, order=discretisation.order_u, **u_dirichlet)
        else:
            self.V = ngs.VectorH1(mesh, order=discretisation.order_u, **u_dirichlet)
        self.D = ngs.H1(mesh, order=discretisation.order_d,
                        **({"dirichlet": d_dirichlet} if d_dirichlet else {}))
        self.u = ngs.GridFunction(self.V, name="u")
        self.u_n = ngs.GridFunction(self.V, name="u_n")
        self.d = ngs.GridFunction(self.D, name="d")
        self.d_n = ngs.GridFunction(self.D, name="d_n")
        self.cv = ViscousStrain(mesh, kinematics, discretisation.irs_order)
        self.dx = self.cv.dx
        self.m = modulus_factor

        # time-step parameters of the incremental problem
        self.h = ngs.Parameter(0.0)        # dt/tau for the viscous strain
        self.neq_on = ngs.Parameter(1.0)   # 0: relaxed (Cv = C, no neq energy)
        self.dt_par = ngs.Parameter(1.0)   # dt in the damage viscosity
        self.mode = "evolve"               # evolve | frozen | relaxed

        self._build_forms()
        self.free_u = self.V.FreeDofs()
        self.free_d = np.array(list(self.D.FreeDofs()), dtype=bool)
        self.newton = EnergyNewton(self.a_u, self.u, self.free_u, solver.newton_tol,
                                   solver.newton_maxit, inverse=solver.linear_solver,
                                   admissible=self._admissible, timers=self.timers)
        self._detF = ngs.GridFunction(self.cv.scalar_space)
        self._ut = ngs.GridFunction(self.V)
        self._rd = self.d.vec.CreateVector()
        self._upper = np.ones(self.D.ndof)
        self._pts = ngs.GridFunction(self.cv.scalar_space)

    # -- expressions -------------------------------------------------------------------------
    def strain(self, u=None):
        """``(F, C)`` of the displacement ``u`` (default: the current field)."""
        F = self.kin.deformation(self.u if u is None else u)
        return F, self.kin.right_cauchy_green(F)

    def elastic_energy_density(self, C, Cv_n=None):
        """``psi_eq(C) + psi_neq^h(C; Cv_n)`` (the undegraded incremental density ``W``)."""
        Cv_n = self.cv.tensor_n() if Cv_n is None else Cv_n
        W = energies.psi_eq(C)
        if self.mat.beta > 0:
            W = W + self.neq_on * energies.psi_neq_incremental(C, Cv_n, self.mat.beta, self.h)
        return W

    def g(self, d):
        return energies.degradation(d, self.mat.residual)

    def _build_forms(self):
        mat = self.mat
        # displacement energy, d fixed
        ut = self.V.TrialFunction()
        _, Ct = self.strain(ut)
        Wu = self.m * self.g(self.d) * self.elastic_energy_density(Ct)
        self.a_u = ngs.BilinearForm(self.V, symmetric=True)
        self.a_u += ngs.Variation(Wu.Compile() * self.dx)
        # the undegraded incremental density m W(u) at the quadrature points: the damage form
        # reads it as data, so that its assembly does not re-evaluate the strain energy
        self.W_q = ngs.GridFunction(self.cv.scalar_space, name="W")
        _, C = self.strain()
        self._W_cf = (self.m * self.elastic_energy_density(C)).Compile()
        # damage energy, u fixed
        if mat.damage:
            dt_ = self.D.TrialFunction()
            gd2 = ngs.InnerProduct(ngs.Grad(dt_), ngs.Grad(dt_))
            Wd = (self.g(dt_) * self.W_q
                  + energies.fracture_energy_density(dt_, gd2, mat.chi)
                  + energies.damage_viscous_increment(dt_, self.d_n, mat.chi, self.dt_par))
            self.a_d = ngs.BilinearForm(self.D, symmetric=True)
            self.a_d += ngs.Variation(Wd.Compile() * self.dx)
        else:
            self.a_d = None
        # ledger densities, built once: [E_eq, E_neq, E_frac, D_v, D_d, P_v]
        g = self.m * self.g(self.d)
        beta = mat.beta
        zero = ngs.CoefficientFunction(0.0)
        e_eq = g * energies.psi_eq(C)
        e_neq = d_v = p_v = zero
        if beta > 0:
            cv, cvn = self.cv.tensor(), self.cv.tensor_n()
            e_neq = self.neq_on * g * energies.psi_neq(C, cv, beta)
            d_v = self.neq_on * g * (energies.psi_neq(C, cvn, beta) - energies.psi_neq(C, cv, beta))
            if math.isfinite(mat.tau):
                cvdot = (cv + cvn.scale(-1.0)).scale(1.0 / self.dt_par)
                p_v = self.neq_on * energies.viscous_dissipation_rate(cv, cvdot, beta, mat.tau, g)
        e_f = d_d = zero
        if mat.damage:
            gd = ngs.Grad(self.d)
            e_f = energies.fracture_energy_density(self.d, ngs.InnerProduct(gd, gd), mat.chi)
            dd = self.d - self.d_n
            d_d = (1.5 * mat.chi / self.dt_par) * dd * dd
        # the six densities are interpolated at the quadrature points in one pass and summed
        # with the quadrature weights (Integrate(cf*dx) takes scalar functions only)
        self._ledger_cf = ngs.CoefficientFunction((e_eq, e_neq, e_f, d_v, d_d, p_v)).Compile()
        self._ledger_gf = ngs.GridFunction(ngs.VectorValued(self.cv.scalar_space, 6))
        self.weights = self.cv.weights()
        psi = energies.psi_eq(C)
        if beta > 0:
            psi = psi + self.neq_on * energies.psi_neq(C, self.cv.tensor(), beta)
        self._psi_cf = (self.m * psi).Compile()

    def _admissible(self, vec) -> bool:
        """No inverted element: the Jacobian is positive at every quadrature point."""
        self._ut.vec.data = vec
        F = self.kin.deformation(self._ut)
        self._detF.Interpolate(self.kin.jacobian(F))
        vals = self._detF.vec.FV().NumPy()
        return bool(np.all(np.isfinite(vals)) and np.min(vals) > 0.0)

    # -- viscous mode ------------------------------------------------------------------------
    def set_viscous_mode(self, mode: str, dt: float | None = None):
        """``evolve`` (h = dt/tau), ``frozen`` (Cv = Cv_n) or ``relaxed`` (Cv = C, no neq)."""
        if mode == "evolve" and dt is None:
            raise ValueError("set_viscous_mode('evolve') needs dt")
        self.mode = mode
        if mode == "relaxed" or (mode == "evolve" and self.mat.tau == 0.0):
            self.neq_on.Set(0.0)
            self.h.Set(0.0)
            self._h_value = math.inf
        elif mode == "frozen" or (mode == "evolve" and math.isinf(self.mat.tau)):
            self.neq_on.Set(1.0)
            self.h.Set(0.0)
            self._h_value = 0.0
        elif mode == "evolve":
            self.neq_on.Set(1.0)
            self._h_value = step_ratio(dt, self.mat.tau)
            self.h.Set(self._h_value)
        else:
            raise ValueError(f"unknown viscous mode {mode!r}")

    # -- one staggered step ------------------------------------------------------------------
    def solve_u(self):
        return self.newton.solve()

    def solve_d(self, lower: np.ndarray) -> DamageInfo:
        """Bound-constrained minimisation in ``d`` for the current ``u``.

        If the current ``d`` already satisfies the KKT conditions (typically ``d = d_n`` with a
        driving force below the threshold everywhere), the Hessian is not assembled.
        """
        t0 = time.perf_counter()
        self.W_q.Interpolate(self._W_cf)
        a = self.a_d
        dv = self.d.vec
        a.Apply(dv, self._rd)
        d0 = dv.FV().NumPy().copy()
        r0 = self._rd.FV().NumPy().copy()
        free = self.free_d
        if np.all(d0[free] == lower[free]) and np.all(r0[free] >= 0.0):
            # lower bound active everywhere with a non-negative gradient: d = d_n is optimal
            self.timers.damage += time.perf_counter() - t0
            return DamageInfo(0, 0.0, 0, 0)
        a.AssembleLinearization(dv)
        K = _csr(a.mat, self.D.ndof)
        dnew, its, kkt, n_in, n_up = primal_dual_active_set(
            K, r0, d0, lower, self._upper, free, self.solver.kkt_tol, self.solver.pdas_maxit)
        dv.FV().NumPy()[:] = dnew
        self.timers.damage += time.perf_counter() - t0
        return DamageInfo(its, kkt, n_in, n_up)

    def staggered_step(self, dt: float) -> StepInfo:
        """Solve the incremental problem of a step of length ``dt`` from the stored state
        ``(u_n, d_n, Cv_n)``; the Dirichlet values must already be set in ``self.u``.

        Raises :class:`SolverError` if any part fails or the alternation does not converge.
        """
        s = self.solver
        info = StepInfo()
        self.dt_par.Set(dt)
        if self.mode == "evolve":
            self.set_viscous_mode("evolve", dt)
        lower = self.d_n.vec.FV().NumPy().copy()
        dprev = self.d.vec.FV().NumPy().copy()
        for k in range(1, s.stagger_maxit + 1):
            ninfo = self.solve_u()
            info.newton += ninfo.iterations
            info.newton_per_solve.append(ninfo.iterations)
            info.decrement = ninfo.decrement
            if self.a_d is None:
                info.staggered = k
                break
            if k > 1 and info.dd_last < s.stagger_tol:
                info.staggered = k - 1
                break
            dinfo = self.solve_d(lower)
            info.pdas += dinfo.iterations
            info.kkt = dinfo.kkt
            dcur = self.d.vec.FV().NumPy()
            info.dd_last = float(np.max(np.abs(dcur - dprev), initial=0.0))
            dprev = dcur.copy()
            if info.dd_last == 0.0:
                info.staggered = k      # u is already the minimiser for this d
                break
        else:
            raise SolverError("staggered iteration did not converge",
                              f"{s.stagger_maxit} alternations, last max|dd| = "
                              f"{info.dd_last:.3e} > {s.stagger_tol:.1e}")
        t0 = time.perf_counter()
        _, C = self.strain()
        self.cv.update(C, self._h_value)
        self.timers.cv_update += time.perf_counter() - t0
        info.dd_step = float(np.max(np.abs(self.d.vec.FV().NumPy() - lower), initial=0.0))
        return info

    # -- state bookkeeping -------------------------------------------------------------------
    def accept(self):
        self.u_n.vec.data = self.u.vec
        self.d_n.vec.data = self.d.vec
        self.cv.accept()

    def restore(self):
        self.u.vec.data = self.u_n.vec
        self.d.vec.data = self.d_n.vec
        self.cv.restore()

    def dofs(self) -> dict:
        return {"u": self.V.ndof, "d": self.D.ndof, "cv_points": self.cv.scalar_space.ndof}

    def field_arrays(self) -> dict:
        """Copies of the accepted state (for checkpoints)."""
        return {"u": self.u_n.vec.FV().NumPy().copy(), "d": self.d_n.vec.FV().NumPy().copy(),
                "cv": self.cv.gf_n.vec.FV().NumPy().copy(), "mode": self.mode}

    def set_field_arrays(self, f: dict):
        for gf, gfn, key in ((self.u, self.u_n, "u"), (self.d, self.d_n, "d"),
                             (self.cv.gf, self.cv.gf_n, "cv")):
            if len(f[key]) != len(gf.vec):
                raise ValueError(f"checkpoint field {key!r} has {len(f[key])} values, "
                                 f"the space {len(gf.vec)}")
            gf.vec.FV().NumPy()[:] = f[key]
            gfn.vec.FV().NumPy()[:] = f[key]
        self.mode = f["mode"]

    # -- ledger ------------------------------------------------------------------------------
    def integrate(self, cf) -> float:
        return float(ngs.Integrate(cf * self.dx, self.mesh))

    def ledger_densities(self, dt: float) -> dict:
        """Integrals of the ledger densities for the current state and the step ``dt``.

        ``E_eq, E_neq`` stored energy parts, ``E_frac = int w(d)``; for the step just solved
        (before :meth:`accept`): ``D_v = int m g(d) [psi_neq(C, Cv_n) - psi_neq(C, Cv)] >= 0``
        (energy released by the viscous flow at the end strain), ``D_d = 3 chi/(2 dt)
        int (d - d_n)^2`` and the rate ``P_v`` of eq. (26) with ``Cv_dot = (Cv - Cv_n)/dt``.
        """
        self.dt_par.Set(dt)
        self._ledger_gf.Interpolate(self._ledger_cf)
        vals = self._ledger_gf.vec.FV().NumPy().reshape(6, -1) @ self.weights
        e_eq, e_neq, e_f, d_v, d_d, p_v = (float(x) for x in vals)
        return {"E_eq": e_eq, "E_neq": e_neq, "E_stored": e_eq + e_neq, "E_frac": e_f,
                "D_v": d_v, "D_d": d_d, "P_v": p_v}

    def energies_now(self) -> dict:
        """Stored (eq, neq) and fracture energy of the current state."""
        v = self.ledger_densities(self.dt_par.Get())
        return {k: v[k] for k in ("E_eq", "E_neq", "E_stored", "E_frac")}

    def psi_max(self) -> float:
        """``max m (psi_eq + psi_neq)`` over the quadrature points (undegraded, current Cv)."""
        self._pts.Interpolate(self._psi_cf)
        return float(np.max(self._pts.vec.FV().NumPy()))
