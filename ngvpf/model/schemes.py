"""The solution schemes of a step: one object each.

* :class:`StaggeredScheme`: the u-d alternation of the paper's Appendix, Newton on ``u``
  (:class:`~ngvpf.solvers.EnergyNewton`) and the bound-constrained damage step (primal-dual
  active set) until ``d`` settles; ``Cv`` follows by the implicit update.
* :class:`PaperScheme`: the same with the paper's explicit viscous update (Lawson's RK5),
  alternated with the u solve until ``u`` settles (``tolerances.cv_tol``), the benchmarks'
  baseline.
* :class:`CoupledScheme`: projected Newton on (u, d) together
  (:class:`~ngvpf.solvers.ProjectedNewton`), started from a local solve at the damage front.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import ngsolve as ngs
import numpy as np

from ..patch import FrontPatch
from ..solvers import (
    DamageInfo,
    EnergyNewton,
    NewtonInfo,
    ProjectedNewton,
    SolverError,
    _csr,
    primal_dual_active_set,
)

if TYPE_CHECKING:
    from ..forms import NearFieldHessian, SplitEnergyForm
    from ..solvers import CoupledInfo
    from . import StepInfo


class StaggeredScheme:
    """The u-d alternation on the model ``model`` (:class:`~ngvpf.model.PhaseFieldModel`)."""

    #: the viscous strain is updated inside the u solve (not after the step)
    updates_cv_in_solve = False

    def __init__(self, model):
        self.model = model
        st, tol = model.state, model.solver.tolerances
        self.newton = EnergyNewton(model.functional.u_form(model.functional.neq), st.u,
                                   st.free_u, tol.newton_tol, tol.newton_maxit,
                                   inverse=model.solver.backend.linear_solver,
                                   admissible=model.admissible, timers=model.timers)
        self._rd = st.d.vec.CreateVector()

    def reset_form(self) -> None:
        """The displacement form of the current viscous mode (its factorisation dropped)."""
        self.newton.form = self.model.functional.u_form(self.model.functional.neq)
        self.newton.inv = None

    def begin_step(self, dt: float) -> None:
        """Called after the step's data are prepared."""

    def solve_u(self) -> NewtonInfo:
        """Newton on u for the current d."""
        return self.newton.solve()

    def solve_d(self, lower: np.ndarray) -> DamageInfo:
        """Bound-constrained minimisation in ``d`` for the current ``u``.

        If the current ``d`` already satisfies the KKT conditions (typically ``d = d_n`` with a
        driving force below the threshold everywhere), the Hessian is not assembled.
        """
        m = self.model
        f, st, tol = m.functional, m.state, m.solver.tolerances
        t0 = time.perf_counter()
        f.W_q.Interpolate(f.W_cf(f.neq))
        a = f.d_form()
        dv = st.d.vec
        a.Apply(dv, self._rd)
        d0 = dv.FV().NumPy().copy()
        r0 = self._rd.FV().NumPy().copy()
        free = st.free_d
        if np.all(d0[free] == lower[free]) and np.all(r0[free] >= 0.0):
            # lower bound active everywhere with a non-negative gradient: d = d_n is optimal
            m.timers.damage += time.perf_counter() - t0
            return DamageInfo(0, 0.0, 0, 0)
        a.AssembleLinearization(dv)
        K = _csr(a.mat, st.D.ndof)
        dnew, its, kkt, n_in, n_up = primal_dual_active_set(
            K, r0, d0, lower, st.upper, free, tol.kkt_tol, tol.pdas_maxit)
        dv.FV().NumPy()[:] = dnew
        m.timers.damage += time.perf_counter() - t0
        return DamageInfo(its, kkt, n_in, n_up)

    def alternate(self, info, lower: np.ndarray, damage: bool) -> StepInfo:
        """The staggered alternation u - d of the step; fills ``info``
        (:class:`~ngvpf.model.StepInfo`)."""
        m = self.model
        s = m.solver.tolerances
        dprev = m.state.d.vec.FV().NumPy().copy()
        for k in range(1, s.stagger_maxit + 1):
            ninfo = self.solve_u()
            info.newton += ninfo.iterations
            info.newton_per_solve.append(ninfo.iterations)
            info.decrement = ninfo.decrement
            if m.functional.d_form() is None or not damage:
                info.staggered = k
                break
            if k > 1 and info.dd_last < s.stagger_tol:
                info.staggered = k - 1
                break
            dinfo = self.solve_d(lower)
            info.pdas += dinfo.iterations
            info.kkt = dinfo.kkt
            dcur = m.state.d.vec.FV().NumPy()
            info.dd_last = float(np.max(np.abs(dcur - dprev), initial=0.0))
            dprev = dcur.copy()
            if info.dd_last == 0.0:
                info.staggered = k      # u is already the minimiser for this d
                break
        else:
            raise SolverError("staggered iteration did not converge",
                              f"{s.stagger_maxit} alternations, last max|dd| = "
                              f"{info.dd_last:.3e} > {s.stagger_tol:.1e}")
        return info

    def update_viscous(self) -> None:
        """``Cv`` at the end of the step (the implicit update)."""
        self.model.functional.update_viscous()


class PaperScheme(StaggeredScheme):
    """The staggered scheme with the paper's explicit viscous update: u solved with ``Cv``
    fixed, ``Cv`` integrated over the step by Lawson's explicit Runge-Kutta method
    (:meth:`ngvpf.viscous.ViscousStrain.explicit_update`) with ``C`` linear in time, alternated
    until ``max |u^j - u^(j-1)| < cv_tol`` (the inner iteration of the paper's Appendix)."""

    def __init__(self, model):
        super().__init__(model)
        self._c_start = None
        self._dt = None
        #: most Runge-Kutta sub-steps of a point in the last update, and u-Cv alternations of
        #: the last u solve
        self.rk_substeps = 0
        self.cv_alternations = 0

    @property
    def updates_cv_in_solve(self) -> bool:
        return self.model.functional.cv_mode == "evolve"

    def begin_step(self, dt: float) -> None:
        f = self.model.functional
        self._dt = dt
        if f.cv_mode == "evolve":
            self._c_start = f.stored_C(self.model.state.u_n).copy()

    def update_viscous(self) -> None:
        m = self.model
        if m.functional.cv_mode != "evolve":
            super().update_viscous()
            return
        t0 = time.perf_counter()
        self.rk_substeps = m.state.cv.explicit_update(
            self._c_start, m.functional.stored_C(m.state.u), self._dt, m.mat.tau,
            m.solver.scheme.rk_safety)
        m.timers.cv_update += time.perf_counter() - t0

    def solve_u(self) -> NewtonInfo:
        m = self.model
        if m.functional.cv_mode != "evolve":
            return self.newton.solve()
        st, tol = m.state, m.solver.tolerances
        its, u_old = 0, st.u.vec.CreateVector()
        for j in range(1, tol.cv_maxit + 1):
            u_old.data = st.u.vec
            info = self.newton.solve()
            its += info.iterations
            self.update_viscous()
            st.cv.set_base(st.cv.gf)
            change = float(np.max(np.abs(st.u.vec.FV().NumPy() - u_old.FV().NumPy()),
                                  initial=0.0))
            if change < tol.cv_tol:
                self.cv_alternations = j
                # the residual (reactions) at the final (u, Cv), not at the Cv u was solved with
                t0 = time.perf_counter()
                self.newton.form.Apply(st.u.vec, self.newton.r)
                m.timers.assembly += time.perf_counter() - t0
                return NewtonInfo(its, info.decrement, info.energy)
        raise SolverError("u-Cv alternation did not converge",
                          f"{tol.cv_maxit} alternations, last max|du| = "
                          f"{change:.3e} > {tol.cv_tol:.1e}")


class CoupledScheme:
    """Projected Newton on (u, d) on the compound space ``X = V x D``.

    With ``scheme.local_radius > 0`` the global solve starts from a local one: the same
    minimisation over the dofs interior to the elements within ``local_radius`` of the damage
    front (the vertices whose ``d`` the start point moves by a tenth of the most or more,
    :class:`~ngvpf.patch.FrontPatch`), all other dofs fixed, with the nonlinear part of the
    functional assembled on those elements only (:class:`~ngvpf.forms.PatchForm`).  The
    solution is the global solve's either way; the local one only moves its start point.  A
    local solve that fails leaves the start point as it was (counted in
    ``local_failures``)."""

    def __init__(self, model):
        self.model = model
        st = model.state
        tol, scheme = model.solver.tolerances, model.solver.scheme
        self.X = ngs.FESpace([st.V, st.D])
        self.x = ngs.GridFunction(self.X)
        self._shift_vec = None
        self._xt = ngs.GridFunction(self.X)
        free = np.array(list(self.X.FreeDofs()), dtype=bool)
        self.newton = ProjectedNewton(None, self.x, free, st.V.ndof, st.D.ndof,
                                      tol.newton_tol, tol.newton_maxit,
                                      inverse=model.solver.backend.linear_solver,
                                      admissible=self._admissible_x, timers=model.timers,
                                      pattern_rings=scheme.pattern_rings)
        self.patch = self.local = None
        if scheme.local_radius > 0.0:
            self.patch = FrontPatch(st.mesh, self.X, scheme.local_radius)
            self.local = ProjectedNewton(None, self.x, free, st.V.ndof, st.D.ndof,
                                         tol.local_tol_factor * tol.newton_tol,
                                         tol.newton_maxit,
                                         inverse=model.solver.backend.linear_solver,
                                         admissible=self._admissible_x, timers=model.timers,
                                         pattern_rings=scheme.pattern_rings,
                                         small_systems=True)
            self._x_local_start = self.x.vec.CreateVector()
        # the coupled Hessian assembled anew near the front only (scheme.hessian_radius)
        self.hessian_radius = scheme.hessian_radius
        self.hessian_refresh = scheme.hessian_refresh
        self.near_patch = None
        if self.hessian_radius > 0.0:
            self.near_patch = (self.patch if self.patch is not None
                               else FrontPatch(st.mesh, self.X, self.hessian_radius))
            self._x_global_start = self.x.vec.CreateVector()
        self._near = None              # the near set of the last refresh (a mask)
        self._since_refresh = 0        # coupled solves since it
        self._refresh_dt = None        # the step length (dt_eff) then
        self._refreshed = None         # and the form refreshed (one per viscous mode)
        self._refreshed_neq = False    # (its mode: with the non-equilibrium energy or not)

    def state(self) -> dict:
        """What the next solves depend on besides the fields: the near field's reference
        (``hessian_radius``; empty without it)."""
        if self.near_patch is None or self._refreshed is None or self._refreshed.fresh:
            return {}
        return {"far": self._refreshed.far_values(), "near": self._near.copy(),
                "neq": self._refreshed_neq, "since_refresh": self._since_refresh,
                "refresh_dt": self._refresh_dt}

    def set_state(self, state: dict) -> None:
        """Continue from :meth:`state`: a resumed run makes the solves it would have made."""
        if not state or self.near_patch is None:
            return
        f = self.model.functional
        form = f.near_field_form(self.X, self.shift, bool(state["neq"]),
                                 self.model.state.mesh.ne)
        form.set_far(self.x.vec, np.asarray(state["far"]), np.asarray(state["near"], bool))
        self._refreshed, self._near = form, np.asarray(state["near"], bool).copy()
        self._refreshed_neq = bool(state["neq"])
        self._since_refresh = int(state["since_refresh"])
        self._refresh_dt = float(state["refresh_dt"])

    def _admissible_x(self, vec) -> bool:
        self._xt.vec.data = vec
        return self.model.admissible(self._xt.components[0].vec)

    def shift(self) -> ngs.BaseVector:
        """``(0, d*)`` on the compound space: the damage viscosity of the coupled functional is
        ``3 chi/(4 dt_eff) |d - d*|^2`` (the ``shift`` of
        :class:`~ngvpf.forms.SplitEnergyForm`)."""
        z = self._shift_vec
        if z is None:
            z = self._shift_vec = self.x.vec.CreateVector()
            z[:] = 0.0
        z.FV().NumPy()[self.model.state.V.ndof:] = (
            self.model.functional.d_star.vec.FV().NumPy())
        return z

    def form(self) -> SplitEnergyForm | NearFieldHessian:
        """The coupled functional of the current viscous mode (with ``hessian_radius``, its
        Hessian assembled anew near the front only)."""
        f = self.model.functional
        if self.near_patch is not None:
            return f.near_field_form(self.X, self.shift, f.neq, self.model.state.mesh.ne)
        return f.coupled_form(self.X, self.shift, f.neq)

    def solver(self) -> ProjectedNewton:
        """The coupled solver, its functional that of the current viscous mode and its iterate
        (``x``) the current ``(u, d)``: where :meth:`solve` starts (benchmarks time its
        assembly and factorisation from here)."""
        st = self.model.state
        c = self.newton
        c.form = self.form()
        self.x.components[0].vec.data = st.u.vec
        self.x.components[1].vec.data = st.d.vec
        return c

    def solve(self, lower: np.ndarray, negative_curvature: bool = False) -> CoupledInfo:
        """Projected Newton on (u, d) from the current fields into them; returns its
        :class:`~ngvpf.solvers.CoupledInfo`, and leaves the displacement part of the residual
        in :attr:`residual_u` (the reactions).  ``negative_curvature``: the solve may leave
        points of negative curvature instead of failing.  A solve with the older far field of
        the near-field Hessian that fails is redone once from its start with the Hessian
        assembled whole; the work counts are then those of both attempts."""
        m, st = self.model, self.model.state
        c = self.solver()
        c.negative_curvature = negative_curvature
        near = self.near_patch is not None
        change = self._front_change(lower) if (near or self.local is not None) else None
        # the local solve's patch: the elements within local_radius of the front
        front = self.patch.elements(change) if self.patch is not None else None
        refreshes = int(self._near_field(c.form, change, front)) if near else 0
        local_its, local_failed = (self._solve_local(lower, front) if self.local is not None
                                   else (0, 0))
        extra = {"local_iterations": local_its, "local_failures": local_failed}
        stale = near and not refreshes and not c.form.fresh
        if stale:
            self._x_global_start.data = self.x.vec
        failed = {}                     # the work of a failed attempt with the older far field
        try:
            try:
                info = c.solve(lower, st.upper)
            except SolverError:
                if not stale:
                    raise
                # the older far field may be what failed: once more with the whole Hessian
                # assembled at the start point
                failed = c.work
                self.x.vec.data = self._x_global_start
                self._refresh(c.form, change)
                refreshes += 1
                info = c.solve(lower, st.upper)
        except SolverError as err:
            # the work done before the failure, for the step's history (the fallback's row)
            err.work = {**{k: v + failed.get(k, 0) for k, v in c.work.items()}, **extra,
                        "refreshes": refreshes}
            raise
        for k, v in failed.items():
            setattr(info, k, getattr(info, k) + v)
        info.local_iterations, info.local_failures = local_its, local_failed
        info.refreshes = refreshes
        st.u.vec.data = self.x.components[0].vec
        st.d.vec.data = self.x.components[1].vec
        # reactions from the displacement part of the coupled residual
        m.staggered.newton.r.FV().NumPy()[:] = c.r.FV().NumPy()[: st.V.ndof]
        return info

    def _front_change(self, lower: np.ndarray) -> np.ndarray:
        """The damage change of the start point at the vertices (free dofs only: a Dirichlet
        value of d is not a change of the solution)."""
        st = self.model.state
        nv, nu = st.mesh.nv, st.V.ndof
        xa = self.x.vec.FV().NumPy()
        return np.where(st.free_d[:nv], xa[nu:nu + nv] - lower[:nv], 0.0)

    def _near_field(self, form: NearFieldHessian, change: np.ndarray,
                    front: np.ndarray | None) -> bool:
        """Decide whether this solve's far field is assembled anew (:meth:`_refresh` at the
        start point) or taken from the last refresh; returns whether it was refreshed.  Anew:
        at the first solve, after ``hessian_refresh`` solves, when the step length moved by
        more than a quarter, and when the front's patch (``front``, the local solve's, or the
        elements within half of ``hessian_radius``) leaves the near set.  Without a damage
        front (nothing changes d) the Hessian is assembled whole."""
        self._since_refresh += 1
        core = (front if front is not None
                else self.near_patch.elements(change, radius=0.5 * self.hessian_radius))
        if core is None:
            form.forget()
            self._near = None
            return False
        dt = self.model.functional.dt_eff.Get()
        due = (form.fresh or form is not self._refreshed or self._near is None
               or self._since_refresh > self.hessian_refresh
               or abs(dt / self._refresh_dt - 1.0) > 0.25 or bool((core & ~self._near).any()))
        if due:
            self._refresh(form, change)
        return due

    def _refresh(self, form: NearFieldHessian, change: np.ndarray) -> None:
        """Assemble the whole Hessian at the current point, the near set the elements within
        ``hessian_radius`` of the front of ``change``."""
        t0 = time.perf_counter()
        near = self.near_patch.elements(change, radius=self.hessian_radius)
        if near is None:
            near = np.ones(self.model.state.mesh.ne, dtype=bool)
        form.refresh(self.x.vec, near)
        self._near = near
        self._since_refresh = 0
        self._refresh_dt = self.model.functional.dt_eff.Get()
        self._refreshed, self._refreshed_neq = form, bool(self.model.functional.neq)
        self.model.timers.assembly += time.perf_counter() - t0

    def _solve_local(self, lower: np.ndarray, elements: np.ndarray | None) -> tuple[int, int]:
        """The local solve on ``self.x`` over the patch ``elements`` (a mask, or ``None``: no
        front); returns its Newton iterations and whether it failed (0 or 1)."""
        m, st = self.model, self.model.state
        if elements is None:
            return 0, 0
        free = self.patch.interior(elements) & self.newton.free
        if not free[st.V.ndof:].any():
            return 0, 0
        form = m.functional.patch_form(self.X, self.shift, m.functional.neq, st.mesh.ne)
        form.select(np.flatnonzero(elements), self.x.vec)
        loc = self.local
        loc.form, loc.free, loc.negative_curvature = form, free, False
        self._x_local_start.data = self.x.vec
        try:
            return loc.solve(lower, st.upper).iterations, 0
        except SolverError:
            # an accelerator only: the global solve starts from the unchanged start point
            self.x.vec.data = self._x_local_start
            return 0, 1
