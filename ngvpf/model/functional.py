"""The incremental functional of a step and what is integrated of it: its forms (from
``Variation``), the time-step data they read, the viscous mode, the implicit update of ``Cv``
and the energy ledger's densities.

Step ``t_n -> t_n + dt`` with ``h = dt/tau`` (``docs/model.md``, section 4)::

    Pi(u, d) = int m g(d) [psi_eq(C) + psi_neq^h(C; Cv_n)] + w(d) + 3 chi/(4 dt) (d - d*)^2,
    d_n <= d <= 1,

``psi_neq^h`` the non-equilibrium energy with the viscous strain condensed out
(:func:`ngvpf.energies.psi_neq_incremental`), ``m(x)`` an optional modulus factor, ``d*`` and
``dt`` the backward-Euler or BDF2 target and step of the damage rate.

With a Kumar-Lopez-Pamies material (``law``, :mod:`ngvpf.materials.klp`) ``psi_eq`` and
``psi_neq^h`` are its energies, the latter with the step ratio and the dissipation
coefficient of each point held (:func:`ngvpf.materials.klp.psi_neq_incremental`); they follow
the solution by a fixed-point iteration (:meth:`IncrementalFunctional.update_lagged`).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import ngsolve as ngs
import numpy as np

from .. import energies
from ..forms import NearFieldHessian, PatchForm, SplitEnergyForm
from ..materials import klp
from ..viscous import bdf2_weights, step_ratio

if TYPE_CHECKING:
    from ..kinematics import Sym3


class IncrementalFunctional:
    """The forms of the model on a :class:`~ngvpf.model.state.FieldState` for ``material``,
    compiled by ``compiler`` (:class:`~ngvpf.model.compiling.FormCompiler`); ``p1``: the P1
    membrane helper (:class:`~ngvpf.model.p1.P1Membrane`) or ``None``; ``time_scheme``:
    ``"euler"`` or ``"bdf2"``.  Forms are built and compiled on first use: a run needs only
    some of them."""

    def __init__(self, state, kinematics, material, modulus_factor, compiler, time_scheme: str,
                 p1=None, law=None):
        self.state, self.kin, self.mat = state, kinematics, material
        #: the KLP material in the units of the run, or None (the Gaussian energies)
        self.law = law
        # the material constants enter the forms as Parameters, not as literals: the C++
        # kernels of a form are then the same for every material, so that the compiler cache
        # (compiling.compile_cache) serves one compilation to every case of a sweep
        self.m = (ngs.Parameter(float(modulus_factor))
                  if isinstance(modulus_factor, (int, float)) else modulus_factor)
        self.k = ngs.Parameter(material.residual)
        self.beta = ngs.Parameter(material.beta)
        self.chi = ngs.Parameter(material.chi if material.damage else 0.0)
        self.tau = ngs.Parameter(material.tau if math.isfinite(material.tau) else 0.0)
        self.compile, self.time_scheme, self.p1 = compiler, time_scheme, p1
        self.cv = state.cv
        self.dx = self.cv.dx
        # time-step data of the incremental problem (see prepare_step)
        self.neq_on = ngs.Parameter(1.0)   # 0: relaxed (Cv = C, no neq energy)
        self.dt_eff = ngs.Parameter(1.0)   # dt/alpha in the damage viscosity
        self.rate_w = [ngs.Parameter(1.0), ngs.Parameter(-1.0), ngs.Parameter(0.0)]
        self.d_star = ngs.GridFunction(state.D, name="d_star")   # BDF target of d
        self.mode = "evolve"               # evolve | frozen | relaxed
        self.cv_mode = "evolve"            # what Cv does: evolve | frozen | relaxed
        self.neq = material.beta > 0       # the non-equilibrium energy is in the forms
        self.bdf2 = False                  # the current step is BDF2
        self.rates_n = (0.0, 0.0)          # P_v, P_d of the last accepted step
        self.rates_new = (0.0, 0.0)
        self.forms: dict = {}
        self.W_q = ngs.GridFunction(self.cv.scalar_space, name="W")
        if law is not None:
            # the KLP material's lagged data: c = eta_K/(2 dt_q) at the points, and the
            # per-point viscous step dt_q (dt, or a BDF2 step's normalised one)
            self.c_q = ngs.GridFunction(self.cv.scalar_space, name="klp_c")
            self.eta_q = ngs.GridFunction(self.cv.scalar_space, name="klp_eta")
            self.eta_q.vec[:] = law.eta0
            self._dt_q = np.zeros(len(self.c_q.vec))
        self._pts = ngs.GridFunction(self.cv.scalar_space)
        self._c_gf = ngs.GridFunction(self.cv.space)
        self._build_ledger()

    # -- expressions -------------------------------------------------------------------------
    def strain(self, u=None) -> tuple[ngs.CoefficientFunction, Sym3]:
        """``(F, C)`` of the displacement ``u`` (default: the current field)."""
        F = self.kin.deformation(self.state.u if u is None else u)
        return F, self.kin.right_cauchy_green(F)

    def g(self, d) -> ngs.CoefficientFunction:
        return energies.degradation(d, self.k)

    def elastic_energy_density(self, C, neq: bool = True) -> ngs.CoefficientFunction:
        """``psi_eq(C) + psi_neq^h(C; Cv_n)`` (the undegraded incremental density ``W``); with
        ``neq = False`` only ``psi_eq`` (relaxed state, elastic limit tau = 0)."""
        W = self.psi_eq(C)
        if not (neq and self.mat.beta > 0):
            return W
        if self.law is not None:
            return W + klp.psi_neq_incremental(C, self.cv.tensor_base(), self.cv.h_q,
                                               self.c_q, self.law)
        return W + energies.psi_neq_incremental(C, self.cv.tensor_base(), self.beta,
                                                self.cv.h_q)

    def psi_eq(self, C) -> ngs.CoefficientFunction:
        """The material's equilibrium energy."""
        return energies.psi_eq(C) if self.law is None else klp.psi_eq(C, self.law)

    def psi_neq(self, C, Cv) -> ngs.CoefficientFunction:
        """The material's non-equilibrium energy."""
        return (energies.psi_neq(C, Cv, self.beta) if self.law is None
                else klp.psi_neq(C, Cv, self.law))

    def cached(self, key, build) -> Any:
        if key not in self.forms:
            self.forms[key] = build()
        return self.forms[key]

    # -- forms -------------------------------------------------------------------------------
    def u_form(self, neq: bool) -> ngs.BilinearForm:
        """Displacement energy with ``d`` fixed (``neq = False``: relaxed / elastic limit)."""
        def build():
            V = self.state.V
            ut = V.TrialFunction()
            _, Ct = self.strain(ut)
            a = ngs.BilinearForm(V, symmetric=True)
            a += ngs.Variation(self.compile(self.m * self.g(self.state.d)
                                            * self.elastic_energy_density(Ct, neq)) * self.dx)
            return a
        return self.cached(("u", neq), build)

    def W_cf(self, neq: bool) -> ngs.CoefficientFunction:
        """The undegraded density ``m W(u)``: the damage form reads it at the quadrature points
        as data, so that its assembly does not re-evaluate the strain energy."""
        def build():
            _, C = self.strain()
            return self.compile(self.m * self.elastic_energy_density(C, neq))
        return self.cached(("W", neq), build)

    def d_form(self) -> ngs.BilinearForm | None:
        """Damage energy with ``u`` fixed, reading ``W`` at the points (``None`` without
        damage)."""
        if not self.mat.damage:
            return None

        def build():
            dt_ = self.state.D.TrialFunction()
            gd2 = ngs.InnerProduct(ngs.Grad(dt_), ngs.Grad(dt_))
            Wd = (self.g(dt_) * self.W_q
                  + energies.fracture_energy_density(dt_, gd2, self.chi)
                  + energies.damage_viscous_increment(dt_, self.d_star, self.chi,
                                                      self.dt_eff))
            a = ngs.BilinearForm(self.state.D, symmetric=True)
            a += ngs.Variation(self.compile(Wd) * self.dx)
            return a
        return self.cached(("d",), build)

    def coupled_form(self, X, shift, neq: bool) -> SplitEnergyForm:
        """``Pi(u, d)`` on the compound space ``X = V x D`` (the coupled Newton): the stored
        energy ``g(d) W(u)`` and the damage terms, quadratic in ``d``
        (:class:`~ngvpf.forms.SplitEnergyForm`); ``shift()`` returns ``(0, d*)`` on ``X``."""
        def build():
            ut, dt_ = X.TrialFunction()
            _, Ct = self.strain(ut)
            gd2 = ngs.InnerProduct(ngs.Grad(dt_), ngs.Grad(dt_))
            stored = self.m * self.g(dt_) * self.elastic_energy_density(Ct, neq)
            # quadratic in d: its Hessian is assembled only when dt_eff changes
            damage = (energies.fracture_energy_density(dt_, gd2, self.chi)
                      + energies.damage_viscous_increment(dt_, self.d_star, self.chi,
                                                          self.dt_eff))
            return SplitEnergyForm(X, self.compile(stored), self.compile(damage),
                                   self.dx, hessian_key=self.dt_eff.Get,
                                   data_key=self.damage_data, affine_in=self.dt_eff,
                                   shift=shift)
        return self.cached(("coupled", neq), build)

    def patch_form(self, X, shift, neq: bool, n_elements: int) -> PatchForm:
        """:meth:`coupled_form` restricted to a patch of elements (the local solve)."""
        return self.cached(("coupled_patch", neq),
                           lambda: PatchForm(self.coupled_form(X, shift, neq), n_elements))

    def near_field_form(self, X, shift, neq: bool, n_elements: int) -> NearFieldHessian:
        """:meth:`coupled_form` with its Hessian assembled anew near the front only
        (``scheme.hessian_radius``)."""
        return self.cached(("coupled_near", neq),
                           lambda: NearFieldHessian(self.coupled_form(X, shift, neq), n_elements))

    def damage_data(self) -> tuple[float, np.ndarray]:
        """What the damage terms of the coupled functional depend on besides (u, d): the step
        ``dt/alpha`` and the target ``d*`` (:class:`~ngvpf.forms.SplitEnergyForm`)."""
        return (self.dt_eff.Get(), self.d_star.vec.FV().NumPy())

    # -- the viscous mode and the step's data ------------------------------------------------
    def set_viscous_mode(self, mode: str) -> bool:
        """``evolve`` (Cv flows), ``frozen`` (Cv = Cv_n) or ``relaxed`` (Cv = C, no neq);
        ``evolve`` with ``tau = 0`` behaves as ``relaxed``, with ``tau = inf`` as ``frozen``.
        Returns whether the non-equilibrium energy went in or out of the forms."""
        if mode not in ("evolve", "frozen", "relaxed"):
            raise ValueError(f"unknown viscous mode {mode!r}")
        self.mode = mode
        if mode == "relaxed" or (mode == "evolve" and self.mat.tau == 0.0):
            self.cv_mode = "relaxed"
        elif mode == "frozen" or (mode == "evolve" and math.isinf(self.mat.tau)):
            self.cv_mode = "frozen"
        else:
            self.cv_mode = "evolve"
        neq = self.mat.beta > 0 and self.cv_mode != "relaxed"
        self.neq_on.Set(1.0 if neq else 0.0)
        changed = neq != self.neq
        self.neq = neq
        return changed

    def prepare_step(self, dt: float, dt_prev: float | None = None,
                     explicit_cv: bool = False) -> None:
        """Time-step data of a step of length ``dt`` from the stored state: the damage target
        ``d*`` and ``dt/alpha``, the weights of the rates in the ledger, and the viscous base
        tensor and step ratio (``explicit_cv``: ``Cv`` is held during the u solve, its base
        the current one and ``h = 0``).  With ``scheme.time = "bdf2"`` and a previous step
        ``dt_prev`` of the same phase, variable-step BDF2; otherwise backward Euler."""
        bdf2 = self.time_scheme == "bdf2" and dt_prev is not None and self.mode == "evolve"
        alpha, cn, cp = bdf2_weights(dt, dt_prev) if bdf2 else (1.0, 1.0, 0.0)
        self.bdf2 = bdf2
        self.dt_eff.Set(dt / alpha)
        for p, v in zip(self.rate_w, (alpha / dt, -alpha * cn / dt, -alpha * cp / dt)):
            p.Set(v)
        dn = self.state.d_n.vec.FV().NumPy()
        self.d_star.vec.FV().NumPy()[:] = cn * dn + cp * self.state.d_prev.FV().NumPy()
        if explicit_cv and self.cv_mode == "evolve":
            self.cv.prepare(0.0)
            return
        h = step_ratio(dt, self.mat.tau) if self.cv_mode == "evolve" else 0.0
        lagged = self.law is not None and self.cv_mode == "evolve"
        if lagged:
            h_last, dt_last = self.cv._base_arrays()[1].copy(), self._dt_q.copy()
        self.cv.prepare(h, (alpha, cn, cp) if bdf2 else None)
        if lagged:
            # the Gaussian step ratio of the linearised material is dt_q/tau at every point;
            # the KLP one starts from the last step's, in proportion to the step
            hq = self.cv._base_arrays()[1]
            self._dt_q[:] = hq * self.mat.tau
            with np.errstate(divide="ignore", invalid="ignore"):
                hq[:] = np.where(dt_last > 0, h_last * self._dt_q / dt_last, hq)
            self.update_lagged()

    def update_lagged(self) -> float:
        """The KLP material's step ratio ``h`` and coefficient ``c = eta_K/(2 dt_q)`` at every
        point for the current displacement (:class:`ngvpf.materials.klp.FieldUpdate`); returns
        their largest relative change, weighted by ``g(d)`` (0 for the Gaussian material, whose
        ``h`` does not depend on the state, or when ``Cv`` does not evolve)."""
        if self.law is None or self.cv_mode != "evolve" or not self.law.viscous:
            return 0.0
        upd = self.cached(("klp_update",), lambda: klp.FieldUpdate(
            self.law, self.strain()[1], self.cv.tensor_base(), self.cv.scalar_space,
            self.compile))
        hq = self.cv._base_arrays()[1]
        h, eta = upd(self._dt_q, hq.copy())
        c = self.c_q.vec.FV().NumPy()
        # the data enter the energy times g(d): their change counts as much at a point (in a
        # broken element, where g = k, not at all)
        self._pts.Interpolate(self._g_cf)
        weight = self._pts.vec.FV().NumPy()
        with np.errstate(divide="ignore", invalid="ignore"):
            c_new = np.where(self._dt_q > 0, 0.5 * eta / self._dt_q, 0.0)
            moved = max(float(np.max(weight * np.abs(h - hq) / np.maximum(h, 1e-300),
                                     initial=0.0)),
                        float(np.max(weight * np.abs(c_new - c) / np.maximum(c_new, 1e-300),
                                     initial=0.0)))
        hq[:] = h
        c[:] = c_new
        self.eta_q.vec.FV().NumPy()[:] = eta
        return moved

    def update_viscous(self) -> None:
        """``Cv`` at the end of the step for the current ``u``, by the implicit update of the
        current mode: from the vertex positions for P1 membranes, else by the interpolation of
        the update expression (built and compiled once per mode)."""
        mode = self.cv_mode
        C = None
        if mode != "frozen" and self.p1 is not None:
            C = self.p1.point_strain(self.state.u.vec, self.kin, self.cv.scalar_space)
        if C is not None:
            self.cv.update_arrays(C, mode)
            return
        cf = None if mode == "frozen" else self.cached(
            ("cv_update", mode), lambda: self.compile(self.cv.update_cf(self.strain()[1], mode)))
        self.cv.update(None, mode, cf=cf)

    def stored_C(self, u) -> np.ndarray:
        """The stored components of ``C(u)`` at the quadrature points (layout of ``Cv``)."""
        key = ("C_stored", "u_n" if u is self.state.u_n else "u")
        cf = self.cached(key, lambda: self.compile(
            self.kin.stored_components(self.strain(u)[1])))
        self._c_gf.Interpolate(cf)
        return self.cv._arrays(self._c_gf)

    # -- the ledger --------------------------------------------------------------------------
    def _build_ledger(self) -> None:
        """The ledger's integration (:meth:`ledger_cf` for the densities) and ``m psi`` for
        :meth:`psi_max`."""
        st, mat = self.state, self.mat
        _, C = self.strain()
        fast = self.compile.used != "none"
        self._ledger_gf = None            # point values of the densities (when not integrated)
        self.weights = self.cv.weights()
        self.ledger_order = self._integrate_order()
        psi = self.psi_eq(C)
        if mat.beta > 0:
            psi = psi + self.neq_on * self.psi_neq(C, self.cv.tensor())
        self._psi_cf = (self.m * psi).Compile() if fast else self.m * psi
        self._g_cf = self.compile(self.g(st.d))

    def ledger_cf(self, neq: bool) -> ngs.CoefficientFunction:
        """The six ledger densities ``[E_eq, E_neq, E_frac, D_v, P_d, P_v]`` in one vector
        function, integrated in one pass on the viscous strain's points (once per step, but
        worth compiling; built on first use).  ``neq = False`` (no non-equilibrium energy in
        the forms, ``neq_on = 0``): the three viscous densities are zero and are not evaluated
        (their reads of the point fields cost most of the integration)."""
        def build():
            st, mat = self.state, self.mat
            _, C = self.strain()
            g = self.m * self.g(st.d)
            zero = ngs.CoefficientFunction(0.0)
            w0, w1, w2 = self.rate_w
            e_eq = g * self.psi_eq(C)
            e_neq = d_v = p_v = zero
            if neq:
                cv, cvn, cvp = self.cv.tensor(), self.cv.tensor_n(), self.cv.tensor_prev()
                e_neq = self.neq_on * g * self.psi_neq(C, cv)
                d_v = self.neq_on * g * (self.psi_neq(C, cvn) - self.psi_neq(C, cv))
                if math.isfinite(mat.tau):
                    cvdot = cv.scale(w0) + cvn.scale(w1) + cvp.scale(w2)
                    # P_v = eta/2 (Cv^-1 Cv_dot) : (Cv_dot Cv^-1) with eta = beta tau, or the
                    # KLP material's eta_K at the points
                    visc = (self.beta, self.tau) if self.law is None else (self.eta_q, 1.0)
                    p_v = self.neq_on * energies.viscous_dissipation_rate(cv, cvdot, *visc, g)
            e_f = d_d = zero
            if mat.damage:
                gd = ngs.Grad(st.d)
                e_f = energies.fracture_energy_density(st.d, ngs.InnerProduct(gd, gd),
                                                       self.chi)
                ddot = w0 * st.d + w1 * st.d_n + w2 * st.d_prev_gf
                d_d = (1.5 * self.chi) * ddot * ddot      # P_d density, (3 chi/2) ddot^2
            return self.compile(ngs.CoefficientFunction((e_eq, e_neq, e_f, d_v, d_d, p_v)))
        return self.cached(("ledger", bool(neq)), build)

    def _integrate_order(self) -> int | None:
        """The order for which ``ngs.Integrate(cf, mesh, order)`` uses exactly the points of
        the viscous strain's rule (so that it reads the quadrature-point fields right), or
        ``None``.  Checked on a field of random point values: its integral must be
        ``weights . values``.  Integrating the ledger densities so takes less than half the
        time of interpolating them at the points and summing."""
        order = 2 * self.cv.order
        probe = ngs.GridFunction(self.cv.scalar_space)
        vals = probe.vec.FV().NumPy()
        vals[:] = np.random.default_rng(0).uniform(0.5, 1.5, len(vals))
        exact = float(self.weights @ vals)
        try:
            got = float(ngs.Integrate(probe, self.state.mesh, order=order))
        except Exception:
            return None
        return order if abs(got - exact) <= 1e-12 * float(np.abs(self.weights) @ vals) else None

    def integrate(self, cf) -> float:
        return float(ngs.Integrate(cf * self.dx, self.state.mesh))

    def ledger_densities(self, dt: float) -> dict:
        """Energies of the current state and the dissipation of the step ``dt`` just solved
        (before the state is accepted).

        ``E_eq, E_neq`` stored energy, ``E_frac = int w(d)``; the rates ``P_v`` (eq. 26) and
        ``P_d = 3 chi/2 int ddot^2`` with the scheme's rates (backward Euler or BDF2); the step's
        dissipation: backward Euler ``D_v = int m g(d) [psi_neq(C, Cv_n) - psi_neq(C, Cv)]``
        (energy released by the viscous flow at the end strain, >= 0) and ``D_d = dt P_d``
        (``= 3 chi/(2 dt) int (d - d_n)^2``); BDF2 the trapezoidal rule of the rates.
        """
        # a viscous material evaluates the viscous densities in every mode (zero where neq_on
        # is 0): one compiled ledger for all of its phases
        cf = self.ledger_cf(self.neq or (self.mat.beta > 0 and self.mat.tau > 0))
        if self.ledger_order is not None:
            vals = np.asarray(ngs.Integrate(cf, self.state.mesh, order=self.ledger_order),
                              dtype=float)
        else:
            if self._ledger_gf is None:
                self._ledger_gf = ngs.GridFunction(ngs.VectorValued(self.cv.scalar_space, 6))
            self._ledger_gf.Interpolate(cf)
            vals = self._ledger_gf.vec.FV().NumPy().reshape(6, -1) @ self.weights
        e_eq, e_neq, e_f, d_v, p_d, p_v = (float(x) for x in vals)
        self.rates_new = (p_v, p_d)
        if self.bdf2:
            d_v = 0.5 * dt * (self.rates_n[0] + p_v)
            d_d = 0.5 * dt * (self.rates_n[1] + p_d)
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

    def accept(self) -> None:
        """The rates of the step just accepted are the previous ones of the next (BDF2)."""
        self.rates_n = self.rates_new
