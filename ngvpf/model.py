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

``Solver.viscous_scheme = "rk5"`` selects the paper's scheme instead (the baseline of the
benchmarks): u solved with ``Cv`` fixed, ``Cv`` integrated over the step by Lawson's explicit
Runge-Kutta method (:meth:`ngvpf.viscous.ViscousStrain.explicit_update`), alternated until u
settles (``cv_tol``), inside the u-d alternation.
"""
from __future__ import annotations

import logging
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import ngsolve as ngs
import numpy as np
from scipy.spatial import cKDTree

from . import energies
from .forms import PatchForm, SplitEnergyForm
from .kinematics import Sym3
from .params import Discretisation, Material, Solver
from .patch import FrontPatch
from .solvers import (
    COUPLED_WORK,
    DamageInfo,
    EnergyNewton,
    NewtonInfo,
    ProjectedNewton,
    SolverError,
    Timers,
    _csr,
    primal_dual_active_set,
)
from .viscous import ViscousStrain, bdf2_weights, step_ratio


def _compiler_on_path():
    """``Compile(realcompile=True)`` calls ``ngscxx``, which pip installs beside the Python
    executable: put that directory on ``PATH`` when the environment is not activated (e.g. a
    run started as ``.venv/bin/python studies/cutting.py``)."""
    if shutil.which("ngscxx") is None:
        here = Path(sys.executable).parent
        if (here / "ngscxx").exists():
            os.environ["PATH"] = f"{here}{os.pathsep}{os.environ.get('PATH', '')}"


#: slowdown of the assembly with NGSolve's expression compiler against C++ code (measured on
#: the cutting runs; docs/performance.md)
FAST_SLOWDOWN = "2.5-4x"


def _compile_cpp(cf):
    """``cf`` as C++ code (NGSolve's ``ngscxx`` and a C++ compiler)."""
    _compiler_on_path()
    return cf.Compile(realcompile=True, wait=True)


def compile_real(cf):
    """``cf.Compile(realcompile=True)``, or ``None`` with a warning on the ``ngvpf`` logger
    (the model then compiles no further form to C++) when NGSolve's C++ compiler wrapper
    ``ngscxx`` or a working C++ compiler is missing."""
    try:
        return _compile_cpp(cf)
    except Exception as err:        # NgException: the C++ compiler failed
        msg = (f"C++ compilation of the forms failed ({str(err).strip()[:200]}); falling back "
               f"to NGSolve's expression compiler (solver.backend.compile = 'fast'): the "
               f"assembly is {FAST_SLOWDOWN} slower.  Install a C++ compiler (g++) to avoid "
               f"this, or set compile = 'fast' to silence it.")
        logging.getLogger("ngvpf").warning(msg)
        return None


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
    coupled_fallback: bool = False
    #: work of the coupled solve (:class:`~ngvpf.solvers.CoupledInfo`): factorisations,
    #: halvings, short_steps, chords, negative_curvature, local_iterations, local_failures;
    #: after a fallback to the alternation those of the failed coupled solve; empty for a
    #: staggered step
    coupled_work: dict = field(default_factory=dict)


def _edge_determinants(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """``det[x1 - x0, x2 - x0]`` of the triangles ``tri`` (vertex indices) with vertex
    coordinates ``x`` (twice the signed areas)."""
    e1, e2 = x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]
    return e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]


def _edge_matrices(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """``[x1 - x0, x2 - x0]`` (edge vectors as columns) of the triangles ``tri``, shape
    ``(n, 2, 2)``."""
    return np.stack([x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]], axis=2)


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
        #: how the forms are compiled: ``solver.backend.compile``, or ``"fast"`` after a failed
        #: C++ compilation
        self.compile_used = solver.backend.compile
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
        self.d_prev_gf = ngs.GridFunction(self.D, name="d_prev")
        self.cv = ViscousStrain(mesh, kinematics, discretisation.irs_order)
        self.dx = self.cv.dx
        self.m = modulus_factor

        # time-step data of the incremental problem (see prepare_step)
        self.neq_on = ngs.Parameter(1.0)   # 0: relaxed (Cv = C, no neq energy)
        self.dt_eff = ngs.Parameter(1.0)   # dt/alpha in the damage viscosity
        self.rate_w = [ngs.Parameter(1.0), ngs.Parameter(-1.0), ngs.Parameter(0.0)]
        self.d_star = ngs.GridFunction(self.D, name="d_star")   # BDF target of d
        self.mode = "evolve"               # evolve | frozen | relaxed
        self._cv_mode = "evolve"
        self._bdf2 = False
        self._rates_n = (0.0, 0.0)         # P_v, P_d of the last accepted step
        self._rates_new = (0.0, 0.0)

        self._build_forms()
        self.free_u = self.V.FreeDofs()
        self.free_d = np.array(list(self.D.FreeDofs()), dtype=bool)
        tol = solver.tolerances
        self.newton = EnergyNewton(self.a_u, self.u, self.free_u, tol.newton_tol,
                                   tol.newton_maxit, inverse=solver.backend.linear_solver,
                                   admissible=self.admissible, timers=self.timers)
        self._coupled = None
        if solver.scheme.coupling == "coupled" and material.damage:
            self._build_coupled()
        self._detF = ngs.GridFunction(self.cv.scalar_space)
        self._ut = ngs.GridFunction(self.V)
        self._p1_edges = self._p1_jacobian_data()
        self._ref_edges_inv = None      # [X1 - X0, X2 - X0]^-1 per triangle (_point_strain)
        self._numpy_cv = None           # points stored by triangle: unchecked, yes, no
        self._rd = self.d.vec.CreateVector()
        self.d_prev = self.d_prev_gf.vec             # d_(n-1): predictor, BDF2
        self._d_prev2 = np.zeros(self.D.ndof)        # d_(n-2): quadratic predictor
        self.u_start = self.u.vec.CreateVector()
        self.d_start = self.d.vec.CreateVector()
        self._upper = np.ones(self.D.ndof)
        self._pts = ngs.GridFunction(self.cv.scalar_space)
        # the paper's explicit viscous update: C at the points at the start of the step
        self._explicit_cv = solver.scheme.viscous == "rk5"
        self._c_gf = ngs.GridFunction(self.cv.space)
        self._c_start = None
        self._dt = None
        self.rk_substeps = 0          # most Runge-Kutta sub-steps of a point in the last update
        self.cv_alternations = 0      # u-Cv alternations of the last explicit u solve

    # -- expressions -------------------------------------------------------------------------
    def strain(self, u=None):
        """``(F, C)`` of the displacement ``u`` (default: the current field)."""
        F = self.kin.deformation(self.u if u is None else u)
        return F, self.kin.right_cauchy_green(F)

    def elastic_energy_density(self, C, neq: bool = True):
        """``psi_eq(C) + psi_neq^h(C; Cv_n)`` (the undegraded incremental density ``W``); with
        ``neq = False`` only ``psi_eq`` (relaxed state, elastic limit tau = 0)."""
        W = energies.psi_eq(C)
        if neq and self.mat.beta > 0:
            W = W + energies.psi_neq_incremental(C, self.cv.tensor_base(), self.mat.beta,
                                                 self.cv.h_q)
        return W

    def _compile(self, cf):
        """``cf`` compiled as ``solver.backend.compile`` says.  Without a working C++ compiler
        ``"real"`` falls back to ``"fast"`` with one warning (:func:`compile_real`)."""
        how = self.compile_used
        if how == "real":
            compiled = compile_real(cf)
            if compiled is not None:
                return compiled
            self.compile_used = how = "fast"
        return cf.Compile() if how == "fast" else cf

    @property
    def a_u(self):
        """The displacement form of the current viscous mode."""
        return self.u_form(self._neq)

    def g(self, d):
        return energies.degradation(d, self.mat.residual)

    def _build_forms(self):
        """Forms are built (and compiled) on first use: a run needs only some of them."""
        mat = self.mat
        self._forms = {}
        self._neq = mat.beta > 0
        self.W_q = ngs.GridFunction(self.cv.scalar_space, name="W")
        # ledger densities: [E_eq, E_neq, E_frac, D_v, D_d, P_v]
        _, C = self.strain()
        g = self.m * self.g(self.d)
        beta = mat.beta
        zero = ngs.CoefficientFunction(0.0)
        w0, w1, w2 = self.rate_w
        e_eq = g * energies.psi_eq(C)
        e_neq = d_v = p_v = zero
        if beta > 0:
            cv, cvn, cvp = self.cv.tensor(), self.cv.tensor_n(), self.cv.tensor_prev()
            e_neq = self.neq_on * g * energies.psi_neq(C, cv, beta)
            d_v = self.neq_on * g * (energies.psi_neq(C, cvn, beta) - energies.psi_neq(C, cv, beta))
            if math.isfinite(mat.tau):
                cvdot = cv.scale(w0) + cvn.scale(w1) + cvp.scale(w2)
                p_v = self.neq_on * energies.viscous_dissipation_rate(cv, cvdot, beta, mat.tau, g)
        e_f = d_d = zero
        if mat.damage:
            gd = ngs.Grad(self.d)
            e_f = energies.fracture_energy_density(self.d, ngs.InnerProduct(gd, gd), mat.chi)
            ddot = w0 * self.d + w1 * self.d_n + w2 * self.d_prev_gf
            d_d = (1.5 * mat.chi) * ddot * ddot      # P_d density, (3 chi/2) ddot^2
        # the six densities in one vector function, integrated in one pass by
        # Integrate(cf, mesh, order) on the viscous strain's points (_integrate_order), else
        # interpolated there and summed with the weights; once per step, but at 0.07 s
        # interpreted (7 % of a default cutting step) worth compiling
        fast = self.compile_used != "none"
        self._ledger_cf = self._compile(ngs.CoefficientFunction((e_eq, e_neq, e_f, d_v, d_d,
                                                                 p_v)))
        self._ledger_gf = None            # point values of the densities (when not integrated)
        self.weights = self.cv.weights()
        self._ledger_order = self._integrate_order()
        psi = energies.psi_eq(C)
        if beta > 0:
            psi = psi + self.neq_on * energies.psi_neq(C, self.cv.tensor(), beta)
        self._psi_cf = (self.m * psi).Compile() if fast else self.m * psi

    def _cached(self, key, build):
        if key not in self._forms:
            self._forms[key] = build()
        return self._forms[key]

    def u_form(self, neq: bool):
        """Displacement energy with ``d`` fixed (``neq = False``: relaxed / elastic limit)."""
        def build():
            ut = self.V.TrialFunction()
            _, Ct = self.strain(ut)
            a = ngs.BilinearForm(self.V, symmetric=True)
            a += ngs.Variation(self._compile(self.m * self.g(self.d)
                                             * self.elastic_energy_density(Ct, neq)) * self.dx)
            return a
        return self._cached(("u", neq), build)

    def W_cf(self, neq: bool):
        """The undegraded density ``m W(u)``: the damage form reads it at the quadrature points
        as data, so that its assembly does not re-evaluate the strain energy."""
        def build():
            _, C = self.strain()
            return self._compile(self.m * self.elastic_energy_density(C, neq))
        return self._cached(("W", neq), build)

    @property
    def a_d(self):
        """Damage energy with ``u`` fixed (``None`` without damage)."""
        if not self.mat.damage:
            return None

        def build():
            dt_ = self.D.TrialFunction()
            gd2 = ngs.InnerProduct(ngs.Grad(dt_), ngs.Grad(dt_))
            Wd = (self.g(dt_) * self.W_q
                  + energies.fracture_energy_density(dt_, gd2, self.mat.chi)
                  + energies.damage_viscous_increment(dt_, self.d_star, self.mat.chi,
                                                      self.dt_eff))
            a = ngs.BilinearForm(self.D, symmetric=True)
            a += ngs.Variation(self._compile(Wd) * self.dx)
            return a
        return self._cached(("d",), build)

    def coupled_form(self, neq: bool):
        """The incremental functional Pi(u, d) on the compound space (coupled Newton): the
        stored energy ``g(d) W(u)`` and the damage terms, quadratic in ``d``
        (:class:`~ngvpf.forms.SplitEnergyForm`)."""
        def build():
            ut, dt_ = self.X.TrialFunction()
            _, Ct = self.strain(ut)
            gd2 = ngs.InnerProduct(ngs.Grad(dt_), ngs.Grad(dt_))
            stored = self.m * self.g(dt_) * self.elastic_energy_density(Ct, neq)
            # quadratic in d: its Hessian is assembled only when dt_eff changes
            damage = (energies.fracture_energy_density(dt_, gd2, self.mat.chi)
                      + energies.damage_viscous_increment(dt_, self.d_star, self.mat.chi,
                                                          self.dt_eff))
            return SplitEnergyForm(self.X, self._compile(stored), self._compile(damage),
                                   self.dx, hessian_key=self.dt_eff.Get,
                                   data_key=self._damage_data, affine_in=self.dt_eff,
                                   shift=self._damage_shift)
        return self._cached(("coupled", neq), build)

    def _damage_data(self):
        """What the damage terms of the coupled functional depend on besides (u, d): the step
        ``dt/alpha`` and the target ``d*`` (:class:`~ngvpf.forms.SplitEnergyForm`)."""
        return (self.dt_eff.Get(), self.d_star.vec.FV().NumPy())

    def _damage_shift(self):
        """``(0, d*)`` on the compound space: the damage viscosity of the coupled functional is
        ``3 chi/(4 dt_eff) |d - d*|^2`` (the ``shift`` of
        :class:`~ngvpf.forms.SplitEnergyForm`)."""
        z = self._shift_vec
        if z is None:
            z = self._shift_vec = self.x.vec.CreateVector()
            z[:] = 0.0
        z.FV().NumPy()[self.V.ndof:] = self.d_star.vec.FV().NumPy()
        return z

    def _build_coupled(self):
        self.X = ngs.FESpace([self.V, self.D])
        self.x = ngs.GridFunction(self.X)
        self._shift_vec = None
        self._xt = ngs.GridFunction(self.X)
        free = np.array(list(self.X.FreeDofs()), dtype=bool)
        tol, scheme = self.solver.tolerances, self.solver.scheme
        self._coupled = ProjectedNewton(None, self.x, free, self.V.ndof, self.D.ndof,
                                        tol.newton_tol, tol.newton_maxit,
                                        inverse=self.solver.backend.linear_solver,
                                        admissible=self._admissible_x, timers=self.timers,
                                        pattern_rings=scheme.pattern_rings)
        # the local solve on the patch around the damage front (see solve_coupled)
        self._patch = self._local = None
        if scheme.local_radius > 0.0:
            self._patch = FrontPatch(self.mesh, self.X, scheme.local_radius)
            self._local = ProjectedNewton(None, self.x, free, self.V.ndof, self.D.ndof,
                                          tol.local_tol_factor * tol.newton_tol,
                                          tol.newton_maxit,
                                          inverse=self.solver.backend.linear_solver,
                                          admissible=self._admissible_x, timers=self.timers,
                                          pattern_rings=scheme.pattern_rings)
            self._local.small_systems = True
            self._x_local_start = self.x.vec.CreateVector()

    def _admissible_x(self, vec) -> bool:
        self._xt.vec.data = vec
        return self.admissible(self._xt.components[0].vec)

    def coupled_solver(self) -> ProjectedNewton:
        """The coupled solver, its functional that of the current viscous mode and its iterate
        (``x``) the current ``(u, d)``: where :meth:`solve_coupled` starts (benchmarks time
        its assembly and factorisation from here)."""
        c = self._coupled
        c.form = self.coupled_form(self._neq)
        self.x.components[0].vec.data = self.u.vec
        self.x.components[1].vec.data = self.d.vec
        return c

    def solve_coupled(self, lower: np.ndarray):
        """Projected Newton on (u, d) from the current fields; the displacement residual is
        left in ``newton.r`` (reactions).

        With ``Solver.local_radius > 0`` the global solve starts from a local one: the same
        minimisation over the dofs interior to the elements within ``local_radius`` of the
        damage front (the vertices whose ``d`` the start point moves by a tenth of the most or
        more, :class:`~ngvpf.patch.FrontPatch`), all other dofs fixed, with the nonlinear part
        of the functional assembled on those elements only (:class:`~ngvpf.forms.PatchForm`).
        The solution is the global solve's either way; the local one only moves its start
        point.  A local solve that fails leaves the start point as it was (counted in
        ``local_failures``)."""
        c = self.coupled_solver()
        local_its, local_failed = self._solve_local(lower) if self._local is not None else (0, 0)
        try:
            info = c.solve(lower, self._upper)
        except SolverError as err:
            # the work done before the failure, for the step's history (the fallback's row)
            err.work = {**c.work, "local_iterations": local_its, "local_failures": local_failed}
            raise
        info.local_iterations, info.local_failures = local_its, local_failed
        self.u.vec.data = self.x.components[0].vec
        self.d.vec.data = self.x.components[1].vec
        # reactions from the displacement part of the coupled residual
        self.newton.r.FV().NumPy()[:] = c.r.FV().NumPy()[: self.V.ndof]
        return info

    def _solve_local(self, lower: np.ndarray) -> tuple[int, int]:
        """The local solve of :meth:`solve_coupled` on ``self.x``; returns its Newton
        iterations and whether it failed (0 or 1)."""
        nv = self.mesh.nv
        xa = self.x.vec.FV().NumPy()
        # (the free dofs only: a Dirichlet value of d is not a change of the solution)
        change = np.where(self.free_d[:nv], xa[self.V.ndof:self.V.ndof + nv] - lower[:nv], 0.0)
        elements = self._patch.elements(change)
        if elements is None:
            return 0, 0
        free = self._patch.interior(elements) & self._coupled.free
        if not free[self.V.ndof:].any():
            return 0, 0
        form = self._cached(("coupled_patch", self._neq),
                            lambda: PatchForm(self.coupled_form(self._neq), self.mesh.ne))
        form.select(np.flatnonzero(elements), self.x.vec)
        loc = self._local
        loc.form, loc.free, loc.negative_curvature = form, free, False
        self._x_local_start.data = self.x.vec
        try:
            return loc.solve(lower, self._upper).iterations, 0
        except SolverError:
            # an accelerator only: the global solve starts from the unchanged start point
            self.x.vec.data = self._x_local_start
            return 0, 1

    def admissible(self, vec) -> bool:
        """No inverted element: the Jacobian is positive at every quadrature point."""
        return bool(np.all(np.isfinite(j := self.jacobians(vec))) and np.min(j) > 0.0)

    def inversion_taper(self, vec, radius: float) -> np.ndarray | None:
        """Per displacement dof, ``max(0, 1 - r / radius)`` with ``r`` its vertex's distance
        to the nearest vertex of an element that ``vec`` inverts (``det F <= 0`` or not
        finite): 1 there, 0 from ``radius`` on, and all zeros when nothing inverts.  For P1
        membranes; ``None`` for other discretisations (where :meth:`jacobians` is not one
        value per element)."""
        if self._p1_edges is None:
            return None
        tri, X, _ = self._p1_edges
        j = self.jacobians(vec)
        bad = np.unique(tri[~(np.isfinite(j) & (j > 0.0))].ravel())
        phi = np.zeros(len(X))
        if bad.size:
            dist, _ = cKDTree(X[bad]).query(X, distance_upper_bound=radius)
            near = np.isfinite(dist)
            phi[near] = 1.0 - dist[near] / radius
        return np.concatenate([phi, phi])

    def jacobians(self, vec) -> np.ndarray:
        """``det F`` of the displacement vector ``vec``: at the quadrature points, or for P1
        membranes (``det F`` constant in a triangle) one value per element, from the
        deformed and reference edge vectors ``det[x1 - x0, x2 - x0] / det[X1 - X0, X2 - X0]``
        in numpy (a line search calls this at every trial point; an order of magnitude faster
        than the interpolation at the points, and equal to it, tested)."""
        if self._p1_edges is None:
            self._ut.vec.data = vec
            self._detF.Interpolate(self.kin.jacobian(self.kin.deformation(self._ut)))
            return self._detF.vec.FV().NumPy().copy()
        tri, X, det_ref = self._p1_edges
        u = vec.FV().NumPy()
        return _edge_determinants(X + np.stack([u[: len(X)], u[len(X): 2 * len(X)]], axis=1),
                                  tri) / det_ref

    def _p1_jacobian_data(self):
        """Triangles, vertex coordinates and reference determinants of a P1 membrane (its
        dofs: ``u_x`` of vertex ``i`` at ``i``, ``u_y`` at ``nv + i``, checked), else
        ``None``."""
        mesh = self.mesh
        if self.kin.dim != 2 or self.disc.order_u != 1 or self.V.ndof != 2 * mesh.nv:
            return None
        if any(self.V.GetDofNrs(ngs.NodeId(ngs.VERTEX, i)) != (i, mesh.nv + i)
               for i in range(mesh.nv)):
            return None
        tri = np.array([[v.nr for v in el.vertices] for el in mesh.Elements(ngs.VOL)])
        X = np.array([mesh[ngs.NodeId(ngs.VERTEX, i)].point for i in range(mesh.nv)])
        return tri, X, _edge_determinants(X, tri)

    # -- viscous mode ------------------------------------------------------------------------
    def set_viscous_mode(self, mode: str, dt: float | None = None):
        """``evolve`` (Cv flows), ``frozen`` (Cv = Cv_n) or ``relaxed`` (Cv = C, no neq).

        ``evolve`` with ``tau = 0`` behaves as ``relaxed``, with ``tau = inf`` as ``frozen``.
        """
        if mode not in ("evolve", "frozen", "relaxed"):
            raise ValueError(f"unknown viscous mode {mode!r}")
        self.mode = mode
        if mode == "relaxed" or (mode == "evolve" and self.mat.tau == 0.0):
            self._cv_mode = "relaxed"
        elif mode == "frozen" or (mode == "evolve" and math.isinf(self.mat.tau)):
            self._cv_mode = "frozen"
        else:
            self._cv_mode = "evolve"
        neq = self.mat.beta > 0 and self._cv_mode != "relaxed"
        self.neq_on.Set(1.0 if neq else 0.0)
        if neq != self._neq:
            self._neq = neq
            self.newton.form = self.a_u
            self.newton.inv = None

    def prepare_step(self, dt: float, dt_prev: float | None = None):
        """Time-step data of a step of length ``dt`` from the stored state: the damage target
        ``d*`` and ``dt/alpha``, the viscous base tensor and step ratio, and the weights of the
        rates in the ledger.  With ``Solver.time_scheme = "bdf2"`` and a previous step
        ``dt_prev`` of the same phase, variable-step BDF2; otherwise backward Euler."""
        bdf2 = (self.solver.scheme.time == "bdf2" and dt_prev is not None
                and self.mode == "evolve")
        alpha, cn, cp = bdf2_weights(dt, dt_prev) if bdf2 else (1.0, 1.0, 0.0)
        self._bdf2 = bdf2
        self.dt_eff.Set(dt / alpha)
        for p, v in zip(self.rate_w, (alpha / dt, -alpha * cn / dt, -alpha * cp / dt)):
            p.Set(v)
        dn = self.d_n.vec.FV().NumPy()
        self.d_star.vec.FV().NumPy()[:] = cn * dn + cp * self.d_prev.FV().NumPy()
        self._dt = dt
        if self._explicit_cv and self._cv_mode == "evolve":
            # u is solved with Cv fixed (base = current Cv, h = 0) and Cv integrated after it
            self.cv.prepare(0.0)
            self._c_start = self._stored_C(self.u_n).copy()
            return
        h = step_ratio(dt, self.mat.tau) if self._cv_mode == "evolve" else 0.0
        self.cv.prepare(h, (alpha, cn, cp) if bdf2 else None)

    def _stored_C(self, u) -> np.ndarray:
        """The stored components of ``C(u)`` at the quadrature points (layout of ``Cv``)."""
        key = ("C_stored", "u_n" if u is self.u_n else "u")
        cf = self._cached(key, lambda: self._compile(
            self.kin.stored_components(self.strain(u)[1])))
        self._c_gf.Interpolate(cf)
        return self.cv._arrays(self._c_gf)

    # -- one staggered step ------------------------------------------------------------------
    def solve_u(self):
        """Newton on u for the current d.  With the explicit viscous scheme (``rk5``) in the
        evolving mode: u with Cv fixed, then the Runge-Kutta update of Cv, alternated until
        ``max |u^j - u^(j-1)| < cv_tol`` (the inner iteration of the paper's Appendix)."""
        if not (self._explicit_cv and self._cv_mode == "evolve"):
            return self.newton.solve()
        its, u_old = 0, self.u.vec.CreateVector()
        for j in range(1, self.solver.tolerances.cv_maxit + 1):
            u_old.data = self.u.vec
            info = self.newton.solve()
            its += info.iterations
            self.update_viscous()
            self.cv.set_base(self.cv.gf)
            change = float(np.max(np.abs(self.u.vec.FV().NumPy() - u_old.FV().NumPy()),
                                  initial=0.0))
            if change < self.solver.tolerances.cv_tol:
                self.cv_alternations = j
                # the residual (reactions) at the final (u, Cv), not at the Cv u was solved with
                t0 = time.perf_counter()
                self.newton.form.Apply(self.u.vec, self.newton.r)
                self.timers.assembly += time.perf_counter() - t0
                return NewtonInfo(its, info.decrement, info.energy)
        raise SolverError("u-Cv alternation did not converge",
                          f"{self.solver.tolerances.cv_maxit} alternations, last max|du| = "
                          f"{change:.3e} > {self.solver.tolerances.cv_tol:.1e}")

    def solve_d(self, lower: np.ndarray) -> DamageInfo:
        """Bound-constrained minimisation in ``d`` for the current ``u``.

        If the current ``d`` already satisfies the KKT conditions (typically ``d = d_n`` with a
        driving force below the threshold everywhere), the Hessian is not assembled.
        """
        t0 = time.perf_counter()
        self.W_q.Interpolate(self.W_cf(self._neq))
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
            K, r0, d0, lower, self._upper, free, self.solver.tolerances.kkt_tol,
            self.solver.tolerances.pdas_maxit)
        dv.FV().NumPy()[:] = dnew
        self.timers.damage += time.perf_counter() - t0
        return DamageInfo(its, kkt, n_in, n_up)

    def staggered_step(self, dt: float, damage: bool = True,
                       dt_prev: float | None = None,
                       negative_curvature: bool = False) -> StepInfo:
        """Solve the incremental problem of a step of length ``dt`` from the stored state
        ``(u_n, d_n, Cv_n)``; the Dirichlet values must already be set in ``self.u``.
        ``dt_prev``: length of the previous step of the same phase (BDF2), or ``None``.
        ``negative_curvature``: the coupled solve may leave points of negative curvature
        instead of failing (:class:`~ngvpf.solvers.ProjectedNewton`; the count is
        ``coupled_work["negative_curvature"]``).

        Raises :class:`SolverError` if any part fails or the alternation does not converge.
        """
        info = StepInfo()
        self.prepare_step(dt, dt_prev)
        self.u_start.data = self.u.vec
        self.d_start.data = self.d.vec
        lower = self.d_n.vec.FV().NumPy().copy()
        if self._coupled is not None and damage:
            self._coupled.negative_curvature = negative_curvature
            try:
                cinfo = self.solve_coupled(lower)
                info.staggered = 0
                info.newton = cinfo.iterations
                info.newton_per_solve.append(cinfo.iterations)
                info.decrement = cinfo.decrement
                info.coupled_work = {k: getattr(cinfo, k) for k in COUPLED_WORK}
                return self._finish_step(info, lower)
            except SolverError as err:
                # indefinite or stalled: redo the step with the alternation; if that fails too,
                # its error names both failures.  The failed solve's work stays in the row.
                info.coupled_fallback = True
                info.coupled_work = dict(err.work or {})
                self.u.vec.data = self.u_start
                self.d.vec.data = self.d_start
                try:
                    return self._alternate(info, lower, damage)
                except SolverError as err2:
                    raise SolverError(f"{err2.reason} (after coupled: {err.reason})",
                                      f"{err2.detail}; coupled: {err.detail}") from err2
        return self._alternate(info, lower, damage)

    def _alternate(self, info: StepInfo, lower: np.ndarray, damage: bool) -> StepInfo:
        """The staggered alternation u - d of the step (the scheme of the paper's Appendix)."""
        s = self.solver.tolerances
        dprev = self.d.vec.FV().NumPy().copy()
        for k in range(1, s.stagger_maxit + 1):
            ninfo = self.solve_u()
            info.newton += ninfo.iterations
            info.newton_per_solve.append(ninfo.iterations)
            info.decrement = ninfo.decrement
            if self.a_d is None or not damage:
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
        return self._finish_step(info, lower)

    def update_viscous(self):
        """``Cv`` at the end of the step for the current ``u`` (the update expression is built
        and compiled once per viscous mode)."""
        mode = self._cv_mode
        if self._explicit_cv and mode == "evolve":
            t0 = time.perf_counter()
            self.rk_substeps = self.cv.explicit_update(self._c_start, self._stored_C(self.u),
                                                       self._dt, self.mat.tau,
                                                       self.solver.scheme.rk_safety)
            self.timers.cv_update += time.perf_counter() - t0
            return
        C = None if mode == "frozen" else self._point_strain()
        if C is not None:
            self.cv.update_arrays(C, mode)
            return
        cf = None if mode == "frozen" else self._cached(
            ("cv_update", mode), lambda: self._compile(self.cv.update_cf(self.strain()[1], mode)))
        self.cv.update(None, mode, cf=cf)

    def _points_by_triangle(self, tri, X, edges_inv) -> bool:
        """Whether the viscous strain's points are stored triangle by triangle, ``npts`` per
        triangle in the order of ``tri`` (what :meth:`_point_strain` assumes): the interpolated
        coordinates of every point lie in its triangle.  ``edges_inv``: the inverses of the
        triangles' reference edge matrices (:func:`_edge_matrices` of ``X``)."""
        npts, rest = divmod(self.cv.scalar_space.ndof, len(tri))
        if rest:
            return False
        xy = ngs.GridFunction(ngs.VectorValued(self.cv.scalar_space, 2))
        xy.Interpolate(ngs.CoefficientFunction((ngs.x, ngs.y)))
        p = xy.vec.FV().NumPy().reshape(2, -1).T.reshape(len(tri), npts, 2)
        lam = np.einsum("eij,epj->epi", edges_inv, p - X[tri[:, 0]][:, None, :])
        return bool(np.all(lam >= -1e-9) and np.all(lam.sum(axis=2) <= 1.0 + 1e-9))

    def _point_strain(self):
        """``C`` at the viscous strain's points as a :class:`Sym3` of numpy arrays, for P1
        membranes (``F`` is constant in a triangle: ``[x1 - x0, x2 - x0] [X1 - X0, X2 - X0]^-1``
        from the vertex positions, repeated at the triangle's points); ``None`` otherwise.
        Faster than the interpolation of the compiled update expression, which then need not
        be compiled at all."""
        if self._p1_edges is None:
            return None
        tri, X, _ = self._p1_edges
        if self._numpy_cv is None:
            self._ref_edges_inv = np.linalg.inv(_edge_matrices(X, tri))
            self._numpy_cv = self._points_by_triangle(tri, X, self._ref_edges_inv)
        if not self._numpy_cv:
            return None
        npts = self.cv.scalar_space.ndof // len(tri)
        u = self.u.vec.FV().NumPy()
        x = X + np.stack([u[: len(X)], u[len(X): 2 * len(X)]], axis=1)
        Ce = self.kin.right_cauchy_green(_edge_matrices(x, tri) @ self._ref_edges_inv)
        return Sym3(*(np.repeat(c, npts) for c in (Ce.t11, Ce.t12, Ce.t22, Ce.t33)))

    def _finish_step(self, info: StepInfo, lower) -> StepInfo:
        if not (self._explicit_cv and self._cv_mode == "evolve"):
            # (the explicit update has already followed the last u solve)
            t0 = time.perf_counter()
            self.update_viscous()
            self.timers.cv_update += time.perf_counter() - t0
        # change of d over the step, prescribed values excluded (they are the loading)
        dd = np.abs(self.d.vec.FV().NumPy() - lower)[self.free_d]
        info.dd_step = float(np.max(dd, initial=0.0))
        return info

    # -- state bookkeeping -------------------------------------------------------------------
    def accept(self):
        self.u_n.vec.data = self.u.vec
        self._d_prev2[:] = self.d_prev.FV().NumPy()
        self.d_prev.data = self.d_n.vec
        self.d_n.vec.data = self.d.vec
        self.cv.accept()
        self._rates_n = self._rates_new

    def predict_damage(self, theta: float, d_max: float = 1.0, rho: float | None = None):
        """Start the step from ``d_n + theta (d_n - d_(n-1))`` within ``[d_n, max(d_n, d_max)]``
        (free dofs): with ``d_max < 1`` the extrapolation does not break a node that is not
        broken yet; ``d_max = 0`` leaves ``d = d_n``.

        With ``rho = (t_(n-1) - t_(n-2)) / (t_n - t_(n-1))`` the extrapolation is the
        quadratic through ``d_(n-2)``, ``d_(n-1)``, ``d_n`` (Newton's form, time in units of
        the last step, ``theta`` ahead of ``t_n``)::

            d_n + theta D1 + theta (theta + 1) D2,
            D1 = d_n - d_(n-1),  D2 = (D1 - (d_(n-1) - d_(n-2)) / rho) / (1 + rho),

        within the same bounds."""
        dn = self.d_n.vec.FV().NumPy()
        d = self.d.vec.FV().NumPy()
        d1 = self.d_prev.FV().NumPy()
        D1 = dn - d1
        guess = dn + theta * D1
        if rho is not None:
            guess += (theta * (theta + 1.0) / (1.0 + rho)) * (D1 - (d1 - self._d_prev2) / rho)
        guess = np.clip(guess, dn, np.maximum(dn, min(d_max, 1.0)))
        d[self.free_d] = guess[self.free_d]

    def restore(self):
        self.u.vec.data = self.u_n.vec
        self.d.vec.data = self.d_n.vec
        self.cv.restore()

    def dofs(self) -> dict:
        return {"u": self.V.ndof, "d": self.D.ndof, "cv_points": self.cv.scalar_space.ndof}

    def field_arrays(self) -> dict:
        """Copies of the accepted state (for checkpoints)."""
        return {"u": self.u_n.vec.FV().NumPy().copy(), "d": self.d_n.vec.FV().NumPy().copy(),
                "cv": self.cv.gf_n.vec.FV().NumPy().copy(),
                "d_prev": self.d_prev.FV().NumPy().copy(), "d_prev2": self._d_prev2.copy(),
                "cv_prev": self.cv.gf_prev.vec.FV().NumPy().copy(),
                "rates": self._rates_n, "mode": self.mode}

    def set_field_arrays(self, f: dict):
        for vecs, key in (((self.u.vec, self.u_n.vec), "u"), ((self.d.vec, self.d_n.vec), "d"),
                          ((self.cv.gf.vec, self.cv.gf_n.vec), "cv"),
                          ((self.d_prev,), "d_prev"), ((self.cv.gf_prev.vec,), "cv_prev")):
            for v in vecs:
                if len(f[key]) != len(v):
                    raise ValueError(f"checkpoint field {key!r} has {len(f[key])} values, "
                                     f"the space {len(v)}")
                v.FV().NumPy()[:] = f[key]
        self._d_prev2[:] = f["d_prev2"]
        self._rates_n = tuple(f["rates"])
        self.set_viscous_mode(f["mode"])

    # -- ledger ------------------------------------------------------------------------------
    def integrate(self, cf) -> float:
        return float(ngs.Integrate(cf * self.dx, self.mesh))

    def _integrate_order(self) -> int | None:
        """The order for which ``ngs.Integrate(cf, mesh, order)`` uses exactly the points of
        the viscous strain's rule (so that it reads the quadrature-point fields right), or
        ``None``.  Checked on a field of random point values: its integral must be
        ``weights . values``.  Integrating the ledger densities so takes less than half the
        time of interpolating them at the points and summing."""
        order = 2 * self.disc.irs_order
        probe = ngs.GridFunction(self.cv.scalar_space)
        vals = probe.vec.FV().NumPy()
        vals[:] = np.random.default_rng(0).uniform(0.5, 1.5, len(vals))
        exact = float(self.weights @ vals)
        try:
            got = float(ngs.Integrate(probe, self.mesh, order=order))
        except Exception:
            return None
        return order if abs(got - exact) <= 1e-12 * float(np.abs(self.weights) @ vals) else None

    def ledger_densities(self, dt: float) -> dict:
        """Energies of the current state and the dissipation of the step ``dt`` just solved
        (before :meth:`accept`).

        ``E_eq, E_neq`` stored energy, ``E_frac = int w(d)``; the rates ``P_v`` (eq. 26) and
        ``P_d = 3 chi/2 int ddot^2`` with the scheme's rates (backward Euler or BDF2); the step's
        dissipation: backward Euler ``D_v = int m g(d) [psi_neq(C, Cv_n) - psi_neq(C, Cv)]``
        (energy released by the viscous flow at the end strain, >= 0) and ``D_d = dt P_d``
        (``= 3 chi/(2 dt) int (d - d_n)^2``); BDF2 the trapezoidal rule of the rates.
        """
        if self._ledger_order is not None:
            vals = np.asarray(ngs.Integrate(self._ledger_cf, self.mesh,
                                            order=self._ledger_order), dtype=float)
        else:
            if self._ledger_gf is None:
                self._ledger_gf = ngs.GridFunction(ngs.VectorValued(self.cv.scalar_space, 6))
            self._ledger_gf.Interpolate(self._ledger_cf)
            vals = self._ledger_gf.vec.FV().NumPy().reshape(6, -1) @ self.weights
        e_eq, e_neq, e_f, d_v, p_d, p_v = (float(x) for x in vals)
        self._rates_new = (p_v, p_d)
        if self._bdf2:
            d_v = 0.5 * dt * (self._rates_n[0] + p_v)
            d_d = 0.5 * dt * (self._rates_n[1] + p_d)
        else:
            d_d = dt * p_d
        return {"E_eq": e_eq, "E_neq": e_neq, "E_stored": e_eq + e_neq, "E_frac": e_f,
                "D_v": d_v, "D_d": d_d, "P_v": p_v, "P_d": p_d}

    def energies_now(self) -> dict:
        """Stored (eq, neq) and fracture energy of the current state."""
        v = self.ledger_densities(0.0)
        return {k: v[k] for k in ("E_eq", "E_neq", "E_stored", "E_frac")}

    def psi_max(self) -> float:
        """``max m (psi_eq + psi_neq)`` over the quadrature points (undegraded, current Cv)."""
        self._pts.Interpolate(self._psi_cf)
        return float(np.max(self._pts.vec.FV().NumPy()))
