"""Time stepping: the staggered step inside an adaptive step-size controller.

A run is a sequence of :class:`Phase` objects (a loading with a viscous mode).  Each step is
tried from the stored state ``n``; it is rejected, and retried with ``dt * dt_cut``, when a
solver fails (Newton, line search, inverted element, non-finite value, damage step,
alternation) or when ``d`` changes by more than ``dd_max``.  After ``max_cuts`` consecutive
cuts, or below ``dt_min``, :class:`StepFailure` is raised with the reason of the last attempt.
An accepted step grows ``dt`` by ``dt_grow`` if it was easy (few alternations, no cut), and
never lets the expected change of ``d`` exceed ``dd_target``.

Every accepted step appends a row to the history: time, step size, iterations, residuals,
the energy ledger and the problem's own measurements.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from .ledger import Ledger
from .params import Solver
from .solvers import COUPLED_WORK, SolverError


class StepFailure(RuntimeError):
    """The time step could not be completed even after the allowed cuts."""

    def __init__(self, reason: str, t: float, dt: float, cuts: int):
        super().__init__(f"step at t = {t:.6g} failed after {cuts} cut(s) of dt "
                         f"(last dt = {dt:.3e}): {reason}")
        self.reason, self.t, self.dt, self.cuts = reason, t, dt, cuts


@dataclass
class Phase:
    """One loading phase.

    Parameters
    ----------
    name : str
        Recorded in the history.
    viscous : str
        ``"evolve"``, ``"frozen"`` (Cv held) or ``"relaxed"`` (Cv = C, quasi-static).
    t_end : float
        Absolute end time of the phase (reached exactly).
    load : callable
        ``ubar(t)``, the prescribed displacement of the loaded boundary.
    d_boundary : callable or None
        Prescribed value of ``d`` on the damage Dirichlet boundary at time ``t``.
    dt_limit : callable or None
        Largest step allowed at time ``t`` by the loading (accuracy of the load path).
    stop : callable or None
        ``stop(row, stepper) -> bool``: end the phase early after an accepted step.
    dt_start : float or None
        Step size to start the phase with (default: continue with the current one).
    damage : bool
        Solve the damage problem (False: ``d`` stays as it is apart from prescribed values).
    dt_max : float or None
        Largest step of this phase (default: the solver's ``dt_max``); pseudo-time phases
        (quasi-static pre-stretch, insertion of a cut) set their own.
    check_balance : bool
        Reject steps whose energy balance error is too large (off where energy enters by a
        prescribed damage field, which the ledger does not book).
    """

    name: str
    viscous: str
    t_end: float
    load: Callable[[float], float]
    d_boundary: Callable[[float], float] | None = None
    dt_limit: Callable[[float], float] | None = None
    stop: Callable[[dict, Stepper], bool] | None = None
    dt_start: float | None = None
    damage: bool = True
    dt_max: float | None = None
    check_balance: bool = True


class Stepper:
    """Adaptive time stepping of a problem (see :mod:`ngvpf.problems`).

    Parameters
    ----------
    problem
        The problem to advance (its ``model`` holds the fields).
    solver : Solver
        Tolerances, step control and scheme.
    on_step : callable, optional
        Called with each accepted step's history row.
    t0 : float
        Time of the initial state.
    extra_measure : callable, optional
        ``extra_measure() -> dict`` of case-specific measurements added to every row.
    """

    #: the scalar step-control attributes a checkpoint restores
    STATE_KEYS = ("t", "step", "dt_next", "dt_prev", "dt_prev2", "phase_steps", "R")

    def __init__(self, problem, solver: Solver, on_step: Callable[[dict], None] | None = None,
                 t0: float = 0.0, extra_measure: Callable[[], dict] | None = None):
        self.problem = problem
        self.model = problem.model
        self.solver = solver
        self.on_step = on_step
        self.t = float(t0)
        self.step = 0
        self.dt_next = solver.steps.dt0
        self.dt_prev = solver.steps.dt0
        self.dt_prev2 = solver.steps.dt0    # the step before (quadratic predictor of d)
        self.phase_steps = 0          # accepted steps in the current phase (predictor)
        self.ledger = Ledger()
        self.R = 0.0
        self.history: list[dict] = []
        self._predictor_shortened = False   # in the last attempt (see _attempt)
        self.extra_measure = extra_measure
        self.phase_name = ""
        e = self.model.energies_now()
        self.ledger.start(e["E_stored"], e["E_frac"])

    # -- checkpoints -------------------------------------------------------------------------
    def state(self) -> dict:
        """Step control, books and history as plain data (the fields live in the model)."""
        s = {k: getattr(self, k) for k in self.STATE_KEYS}
        s["ledger"] = self.ledger.state()
        s["history"] = self.history
        return s

    def restore(self, state: dict) -> None:
        """Continue from a dict written by :meth:`state`."""
        for k in self.STATE_KEYS:
            setattr(self, k, state[k])
        self.step, self.phase_steps = int(self.step), int(self.phase_steps)
        self.ledger.restore(state["ledger"])
        self.history = [dict(r) for r in state["history"]]

    # -- one step ----------------------------------------------------------------------------
    def _attempt(self, phase: Phase, dt: float, snap: bool = False):
        """One try of a step of ``dt``; ``snap``: the coupled solve may leave points of
        negative curvature, and the energy such a step releases is booked as ``D_snap``.
        Returns ``(info, densities, reaction, external work of the step, (D_snap, D_lips),
        measurements)``.  A non-finite value in the fields or in any measured quantity fails
        the attempt: it never reaches the history."""
        m, p = self.model, self.problem
        p.restore()
        ubar_old = p.ubar_n
        scheme = self.solver.scheme
        theta = dt / self.dt_prev if (scheme.predictor and self.phase_steps > 0) else 0.0
        # the quadratic extrapolation of d needs three states of the phase
        rho = (self.dt_prev2 / self.dt_prev
               if scheme.predictor_d_order == 2 and self.phase_steps > 1 else None)
        theta_used = p.set_load(phase.load(self.t + dt), theta,
                                d_max=scheme.predictor_d_max, rho=rho)
        # the predictor shortened to keep the start admissible (LoadedProblem.set_load)
        self._predictor_shortened = theta_used < theta
        if phase.d_boundary is not None:
            p.set_d_boundary(phase.d_boundary(self.t + dt))
        info = m.staggered_step(dt, damage=phase.damage,
                                dt_prev=self.dt_prev if self.phase_steps > 0 else None,
                                negative_curvature=snap)
        if info.dd_step > self.solver.steps.dd_max:
            raise SolverError("damage change too large",
                              f"max|d - d_n| = {info.dd_step:.3f} > dd_max = "
                              f"{self.solver.steps.dd_max}")
        bad = m.non_finite_field()
        if bad is not None:
            raise SolverError("non-finite result", f"the field {bad} has a non-finite value")
        e = m.ledger_densities(dt)
        R = p.reaction()
        meas = p.measure()
        if self.extra_measure is not None:
            meas.update(self.extra_measure())
        for k, v in {**e, "R": R, **meas}.items():
            if isinstance(v, float) and not math.isfinite(v):
                raise SolverError("non-finite result", f"{k} = {v}")
        dW = 0.5 * (self.R + R) * (p.ubar - ubar_old)
        # energy error of this step: too large means the step does not resolve the process
        de = dW - (e["E_stored"] - self.ledger.E) - (e["E_frac"] - self.ledger.Ef) \
            - e["D_v"] - e["D_d"]
        # a step that left a point of negative curvature released energy that no dissipation
        # term accounts for: what the balance misses, if positive, is that energy (never an
        # energy gain: a negative residual is checked as in any step).  Not in a phase whose
        # balance is not checked: energy enters there by prescribed damage, and the residual
        # is not the snap's alone.
        # (a step redone by the alternation after a failed coupled solve is not a snap: the
        # failed solve's counts are in its row, its iterate is not the step's)
        snapped = (info.coupled_work.get("negative_curvature", 0) and not info.coupled_fallback
                   and phase.check_balance)
        # the same for a step that opened the crack's lips further (MembraneProblem.
        # open_lips): the broken column there gives up the energy it stored (a step that does
        # both books it all as D_lips)
        opened = p.lips_released > 0 and phase.check_balance
        released = max(de, 0.0) if (snapped or opened) else 0.0
        d_lips = released if opened else 0.0
        d_snap = released - d_lips
        de -= released
        scale = max(abs(dW), abs(e["E_stored"] - self.ledger.E), e["D_v"] + e["D_d"])
        if phase.check_balance and abs(de) > self.solver.steps.balance_tol * scale and \
                abs(de) > 1e-9 * max(abs(self.ledger.W_ext), abs(self.ledger.E), 1.0):
            raise SolverError("energy error of the step too large",
                              f"|residual| = {abs(de):.3e} > {self.solver.steps.balance_tol} x "
                              f"{scale:.3e}")
        return info, e, R, dW, (d_snap, d_lips), meas

    def _step_size(self, phase: Phase) -> tuple[float, bool]:
        """Step size for the next attempt, and whether it was shortened to land on t_end."""
        dt = min(self.dt_next, self.solver.steps.dt_max if phase.dt_max is None else phase.dt_max)
        if phase.dt_limit is not None:
            dt = min(dt, phase.dt_limit(self.t))
        rest = phase.t_end - self.t
        landing = False
        if dt >= rest * (1 - 1e-12) or rest - dt < 0.2 * dt:
            landing = True
            dt = rest if dt >= rest * (1 - 1e-12) else 0.5 * rest   # no sliver step at t_end
        return max(dt, min(self.solver.steps.dt_min, rest)), landing

    def advance(self, phase: Phase) -> dict:
        """Take one accepted step of ``phase``; returns its history row."""
        s = self.solver.steps
        m = self.model
        dt, landing = self._step_size(phase)
        cuts = 0
        reason = ""
        wall0 = time.perf_counter()
        m.timers.reset()
        while True:
            # the last attempt: no cut of dt left after it (max_cuts, dt_min)
            last = cuts >= s.max_cuts or dt * s.dt_cut < s.dt_min
            try:
                # after snap_after_cuts cuts, or in the last attempt, a step may leave a point
                # of negative curvature (Solver.snap)
                snap = s.snap and (cuts >= s.snap_after_cuts or last)
                info, e, R, dW, (d_snap, d_lips), meas = self._attempt(phase, dt, snap=snap)
                break
            except SolverError as err:
                reason = err.reason
                if last:
                    self.problem.restore()
                    m.set_viscous_mode(phase.viscous, dt)
                    raise StepFailure(str(err), self.t, dt, cuts) from err
                cuts += 1
                dt *= s.dt_cut
        # accepted
        p = self.problem
        self.ledger.book(e["E_stored"], e["E_frac"], e["D_v"], e["D_d"], dW, d_snap, d_lips)
        self.R = R
        t_old = self.t
        self.t = t_old + dt
        self.step += 1
        self.phase_steps += 1
        self.dt_prev2, self.dt_prev = self.dt_prev, dt
        p.accept()
        # next step size
        fac = s.dt_grow if (info.staggered <= s.easy_iterations and cuts == 0) else 1.0
        if info.dd_step > 0:
            fac = min(fac, max(0.25, s.dd_target / info.dd_step))
        base = max(dt, self.dt_next) if (landing and cuts == 0) else dt
        dt_max = s.dt_max if phase.dt_max is None else phase.dt_max
        self.dt_next = min(max(base * fac, s.dt_min), dt_max)
        row = {"step": self.step, "phase": phase.name, "t": self.t, "dt": dt, "cuts": cuts,
               "cut_reason": reason,
               "ubar": p.ubar, "reaction": R, "stress": R / p.reaction_scale,
               "staggered": info.staggered, "newton": info.newton, "pdas": info.pdas,
               "newton_decrement": info.decrement, "stagger_dd": info.dd_last,
               "dd_step": info.dd_step, "kkt": info.kkt,
               "coupled_fallback": int(info.coupled_fallback), "lagged": info.lagged,
               "predictor_shortened": int(self._predictor_shortened),
               **{f"coupled_{k}": info.coupled_work.get(k, 0) for k in COUPLED_WORK},
               **e, "P_f": (e["E_frac"] - self._Ef_prev()) / dt + e["D_d"] / dt,
               **self.ledger.row(), **meas,
               **m.timers.as_dict(), "t_wall": time.perf_counter() - wall0}
        self.history.append(row)
        if self.on_step is not None:
            self.on_step(row)
        return row

    def _Ef_prev(self) -> float:
        return self.history[-1]["E_frac"] if self.history else self.ledger.Ef0

    def run_phase(self, phase: Phase, fresh: bool = True) -> str:
        """Step through ``phase``; returns ``"end"`` (reached ``t_end``) or ``"stop"``.
        ``fresh = False`` continues a phase begun before a checkpoint (keeps ``dt_next``)."""
        self.phase_name = phase.name
        self.model.set_viscous_mode(phase.viscous, self.dt_next)
        if fresh:
            self.phase_steps = 0
            if phase.dt_start is not None:
                self.dt_next = phase.dt_start
        while self.t < phase.t_end * (1 - 1e-14) - 1e-14:
            row = self.advance(phase)
            if phase.stop is not None and phase.stop(row, self):
                return "stop"
        return "end"
