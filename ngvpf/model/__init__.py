"""The discrete viscoelastic phase-field model on a mesh, generic over the kinematics (bar or
membrane); the problems in :mod:`ngvpf.problems` add geometry, boundary conditions and
loading.

:class:`PhaseFieldModel` composes one object per job:

* :class:`~ngvpf.model.state.FieldState`: spaces, fields, the viscous strain, checkpoint
  arrays;
* :class:`~ngvpf.model.functional.IncrementalFunctional`: the forms of the incremental
  functional, the step's data, the viscous mode and update, the ledger densities;
* the solution schemes (:mod:`ngvpf.model.schemes`): the staggered alternation (or the
  paper's, with the explicit RK5 update of ``Cv``) and the coupled projected Newton, which
  falls back to the alternation for a step it cannot solve;
* :class:`~ngvpf.model.p1.P1Membrane` for P1 membranes (``det F`` and ``C`` in numpy).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..params import Discretisation, Material, Solver
from ..solvers import COUPLED_WORK, SolverError, Timers
from .compiling import FAST_SLOWDOWN, FormCompiler, compile_real
from .functional import IncrementalFunctional
from .p1 import P1Membrane
from .schemes import CoupledScheme, PaperScheme, StaggeredScheme
from .state import FieldState

if TYPE_CHECKING:
    from ngsolve import BaseVector, CoefficientFunction

    from ..kinematics import Sym3
    from ..solvers import DamageInfo, NewtonInfo

__all__ = ["FAST_SLOWDOWN", "PhaseFieldModel", "StepInfo", "compile_real"]


@dataclass
class StepInfo:
    """What one converged step did."""

    staggered: int = 0
    newton: int = 0
    newton_per_solve: list = field(default_factory=list)
    pdas: int = 0
    dd_last: float = 0.0       # max |d^k - d^(k-1)| of the last alternation
    dd_step: float = 0.0       # max |d - d_n| over the step
    kkt: float = 0.0
    decrement: float = 0.0
    coupled_fallback: bool = False
    #: solves of the step: 1, or more for a KLP material's lagged viscous data
    lagged: int = 1
    #: work of the coupled solve (:class:`~ngvpf.solvers.CoupledInfo`): factorisations,
    #: halvings, short_steps, chords, negative_curvature, local_iterations, local_failures;
    #: after a fallback to the alternation those of the failed coupled solve; empty for a
    #: staggered step
    coupled_work: dict = field(default_factory=dict)


class PhaseFieldModel:
    """The fields, forms and solution schemes of the model on ``mesh``.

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
    law : KLPMaterial or None
        A Kumar-Lopez-Pamies material in the units of the run
        (:meth:`ngvpf.params.CuttingRun.law`) in place of the Gaussian energies; ``material``
        is then its linearisation (``beta, tau``) and holds the damage constants.
    """

    def __init__(self, mesh, kinematics, material: Material, discretisation: Discretisation,
                 solver: Solver, u_dirichlet: dict, d_dirichlet: str = "",
                 modulus_factor=1.0, law=None):
        self.mesh, self.kin, self.mat = mesh, kinematics, material
        self.disc, self.solver = discretisation, solver
        self.timers = Timers()
        self.state = st = FieldState(mesh, kinematics, discretisation, u_dirichlet, d_dirichlet)
        self.compiler = FormCompiler(solver.backend.compile)
        self.p1 = P1Membrane.of(mesh, st.V, kinematics, discretisation.order_u)
        self.functional = IncrementalFunctional(st, kinematics, material, modulus_factor,
                                                self.compiler, solver.scheme.time, self.p1, law)
        scheme = PaperScheme if solver.scheme.viscous == "rk5" else StaggeredScheme
        self.staggered = scheme(self)
        self.coupled = (CoupledScheme(self)
                        if solver.scheme.coupling == "coupled" and material.damage else None)
        self._detF = None
        self._released: set[int] = set()
        self.u_start = st.u.vec.CreateVector()
        self.d_start = st.d.vec.CreateVector()

    # -- the fields (of the state) -----------------------------------------------------------
    u = property(lambda self: self.state.u)
    u_n = property(lambda self: self.state.u_n)
    d = property(lambda self: self.state.d)
    d_n = property(lambda self: self.state.d_n)
    d_prev = property(lambda self: self.state.d_prev)
    cv = property(lambda self: self.state.cv)
    V = property(lambda self: self.state.V)
    D = property(lambda self: self.state.D)
    free_u = property(lambda self: self.state.free_u)
    free_d = property(lambda self: self.state.free_d)
    dx = property(lambda self: self.functional.dx)
    m = property(lambda self: self.functional.m)
    mode = property(lambda self: self.functional.mode)
    newton = property(lambda self: self.staggered.newton)

    @property
    def compile_used(self) -> str:
        """How the forms are compiled: ``solver.backend.compile``, or ``"fast"`` after a failed
        C++ compilation."""
        return self.compiler.used

    def strain(self, u=None) -> tuple[CoefficientFunction, Sym3]:
        """``(F, C)`` of the displacement ``u`` (default: the current field)."""
        return self.functional.strain(u)

    def g(self, d) -> CoefficientFunction:
        return self.functional.g(d)

    def displacement_residual(self) -> BaseVector:
        """The gradient of the incremental functional in ``u`` at the solution of the last step
        (its components at the loaded dofs are the reactions)."""
        return self.staggered.newton.r

    # -- free dofs ---------------------------------------------------------------------------
    def release_displacement_dofs(self, dofs: np.ndarray) -> None:
        """Make exactly ``dofs`` free beyond the displacement space's own free dofs (Dirichlet
        conditions released; those of an earlier call that ``dofs`` leaves out are fixed
        again, at their current values).  Every solver sees the new free set at its next
        factorisation."""
        st = self.state
        new = {int(i) for i in dofs}
        gone, added = self._released - new, new - self._released
        if not (gone or added):
            return
        for i in added:
            st.free_u.Set(i)
        for i in gone:
            st.free_u.Clear(i)
        self.staggered.newton.inv = None
        if self.coupled is not None:
            free = self.coupled.newton.free
            free[list(added)] = True
            free[list(gone)] = False
        self._released = new

    @property
    def released_displacement_dofs(self) -> np.ndarray:
        """The dofs :meth:`release_displacement_dofs` made free, sorted."""
        return np.array(sorted(self._released), dtype=int)

    # -- admissibility -----------------------------------------------------------------------
    def jacobians(self, vec) -> np.ndarray:
        """``det F`` of the displacement vector ``vec``: one value per element for P1
        membranes (:meth:`~ngvpf.model.p1.P1Membrane.jacobians`), else at the quadrature
        points."""
        if self.p1 is not None:
            return self.p1.jacobians(vec)
        import ngsolve as ngs
        if self._detF is None:
            self._detF = ngs.GridFunction(self.cv.scalar_space)
            self._ut = ngs.GridFunction(self.V)
        self._ut.vec.data = vec
        self._detF.Interpolate(self.kin.jacobian(self.kin.deformation(self._ut)))
        return self._detF.vec.FV().NumPy().copy()

    def admissible(self, vec) -> bool:
        """No inverted element: the Jacobian is positive at every quadrature point."""
        return bool(np.all(np.isfinite(j := self.jacobians(vec))) and np.min(j) > 0.0)

    def inversion_taper(self, vec, radius: float) -> np.ndarray | None:
        """Per displacement dof, 1 at the vertices of the elements that ``vec`` inverts, falling
        to 0 at ``radius`` from them (:meth:`~ngvpf.model.p1.P1Membrane.inversion_taper`); for
        P1 membranes only, ``None`` otherwise."""
        return None if self.p1 is None else self.p1.inversion_taper(vec, radius)

    # -- the step ----------------------------------------------------------------------------
    def set_viscous_mode(self, mode: str, dt: float | None = None) -> None:
        """``evolve`` (Cv flows), ``frozen`` (Cv = Cv_n) or ``relaxed`` (Cv = C, no neq);
        ``evolve`` with ``tau = 0`` behaves as ``relaxed``, with ``tau = inf`` as ``frozen``."""
        if self.functional.set_viscous_mode(mode):
            self.staggered.reset_form()

    def prepare_step(self, dt: float, dt_prev: float | None = None) -> None:
        """The data of a step of length ``dt`` from the stored state (``dt_prev``: the previous
        step of the same phase, for BDF2)."""
        t0 = time.perf_counter()
        self.functional.prepare_step(dt, dt_prev,
                                     explicit_cv=isinstance(self.staggered, PaperScheme))
        self.timers.cv_update += time.perf_counter() - t0
        self.staggered.begin_step(dt)

    def solve_u(self) -> NewtonInfo:
        return self.staggered.solve_u()

    def solve_d(self, lower: np.ndarray) -> DamageInfo:
        return self.staggered.solve_d(lower)

    def update_viscous(self) -> None:
        self.staggered.update_viscous()

    def staggered_step(self, dt: float, damage: bool = True,
                       dt_prev: float | None = None,
                       negative_curvature: bool = False) -> StepInfo:
        """Solve the incremental problem of a step of length ``dt`` from the stored state
        ``(u_n, d_n, Cv_n)``; the Dirichlet values must already be set in ``u``: by the
        coupled scheme where there is one (a step it cannot solve is redone by the
        alternation), else by the alternation.  ``dt_prev``: length of the previous step of
        the same phase (BDF2), or ``None``.  ``negative_curvature``: the coupled solve may
        leave points of negative curvature instead of failing
        (:class:`~ngvpf.solvers.ProjectedNewton`; counted in
        ``coupled_work["negative_curvature"]``).

        Raises :class:`~ngvpf.solvers.SolverError` if any part fails or the alternation does
        not converge.
        """
        info = StepInfo()
        self.prepare_step(dt, dt_prev)
        self.u_start.data = self.u.vec
        self.d_start.data = self.d.vec
        lower = self.d_n.vec.FV().NumPy().copy()
        tol = self.solver.tolerances
        for j in range(1, tol.lagged_maxit + 1):
            info = self._solve(info, lower, damage, negative_curvature)
            # a KLP material: its step ratio and viscosity at the points, held in the solve,
            # for the solution; solved again until they no longer move (Gaussian: 0 at once)
            t0 = time.perf_counter()
            moved = self.functional.update_lagged()
            self.timers.cv_update += time.perf_counter() - t0
            info.lagged = j
            if moved <= tol.lagged_tol:
                return self._finish_step(info, lower)
        raise SolverError("the KLP material's viscous data did not settle",
                          f"{tol.lagged_maxit} solves of the step, last relative change "
                          f"{moved:.3e} > solver.tolerances.lagged_tol = {tol.lagged_tol:.1e}")

    def _solve(self, info: StepInfo, lower, damage: bool, negative_curvature: bool) -> StepInfo:
        """One solve of the step's incremental problem from the current fields: coupled (a
        failure redone by the alternation from the start of the step), or the alternation."""
        if self.coupled is not None and damage:
            try:
                cinfo = self.coupled.solve(lower, negative_curvature)
                info.staggered = 0
                info.newton += cinfo.iterations
                info.newton_per_solve.append(cinfo.iterations)
                info.decrement = cinfo.decrement
                info.coupled_work = {k: getattr(cinfo, k) for k in COUPLED_WORK}
                return info
            except SolverError as err:
                # indefinite or stalled: redo the step with the alternation; if that fails too,
                # its error names both failures.  The failed solve's work stays in the row.
                info.coupled_fallback = True
                info.coupled_work = dict(err.work or {})
                self.u.vec.data = self.u_start
                self.d.vec.data = self.d_start
                try:
                    return self.staggered.alternate(info, lower, damage)
                except SolverError as err2:
                    raise SolverError(f"{err2.reason} (after coupled: {err.reason})",
                                      f"{err2.detail}; coupled: {err.detail}") from err2
        return self.staggered.alternate(info, lower, damage)

    def _finish_step(self, info: StepInfo, lower) -> StepInfo:
        if not self.staggered.updates_cv_in_solve:
            # (the explicit update has already followed the last u solve)
            t0 = time.perf_counter()
            self.staggered.update_viscous()
            self.timers.cv_update += time.perf_counter() - t0
        # change of d over the step, prescribed values excluded (they are the loading)
        dd = np.abs(self.d.vec.FV().NumPy() - lower)[self.free_d]
        info.dd_step = float(np.max(dd, initial=0.0))
        return info

    # -- accepted states ---------------------------------------------------------------------
    def accept(self) -> None:
        self.state.accept()
        self.functional.accept()

    def restore(self) -> None:
        self.state.restore()

    def predict_damage(self, theta: float, d_max: float = 1.0, rho: float | None = None) -> None:
        """See :meth:`~ngvpf.model.state.FieldState.predict_damage`."""
        self.state.predict_damage(theta, d_max, rho)

    def non_finite_field(self) -> str | None:
        return self.state.non_finite_field()

    def dofs(self) -> dict:
        return self.state.dofs()

    def field_arrays(self) -> dict:
        """Copies of the accepted state (for checkpoints)."""
        out = {**self.state.arrays(), "rates": self.functional.rates_n,
               "mode": self.functional.mode}
        if self.coupled is not None:
            out["coupled"] = self.coupled.state()
        return out

    def set_field_arrays(self, f: dict) -> None:
        self.state.set_arrays(f)
        self.functional.rates_n = tuple(f["rates"])
        self.set_viscous_mode(f["mode"])
        if self.coupled is not None:
            self.coupled.set_state(f.get("coupled", {}))

    # -- the ledger --------------------------------------------------------------------------
    def ledger_densities(self, dt: float) -> dict:
        """See :meth:`~ngvpf.model.functional.IncrementalFunctional.ledger_densities`."""
        return self.functional.ledger_densities(dt)

    def energies_now(self) -> dict:
        return self.functional.energies_now()

    def psi_max(self) -> float:
        return self.functional.psi_max()

    def integrate(self, cf) -> float:
        return self.functional.integrate(cf)
