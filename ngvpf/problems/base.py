"""What the bar and the membrane share: a model, a displacement load ``ubar`` applied through a
unit load field, and the state kept between steps."""
from __future__ import annotations

import numpy as np


class LoadedProblem:
    """A problem loaded by one prescribed displacement ``ubar``.

    Subclasses set ``self.model`` (a :class:`~ngvpf.model.PhaseFieldModel`) and ``self.shape``
    (a displacement field equal to the load's unit displacement on the loaded boundary, zero on
    the fixed ones, and homogeneous inside, so that ``u_n + dubar * shape`` is exact for a
    homogeneous body).
    """

    #: displacement dofs whose Dirichlet condition the current attempt has released beyond
    #: the last accepted step's (a membrane's open lips, ``MembraneProblem.open_lips``): the
    #: energy the step releases there is booked as ``D_lips``
    lips_released = 0

    def _init_load(self):
        self.ubar = self.ubar_n = self.ubar_prev = 0.0
        self._u_prev = self.model.u.vec.CreateVector()
        self._u_prev[:] = 0.0
        self._u_start = self._u_extra = None      # work vectors of set_load's predictor

    #: halvings of the predictor's ``theta`` tried before the step starts without it
    PREDICTOR_HALVINGS = 4
    #: distance (mesh units) over which a shortened predictor returns to the full ``theta``
    PREDICTOR_TAPER = 1.0

    def set_load(self, ubar: float, theta: float = 0.0, d_max: float = 1.0,
                 rho: float | None = None) -> float:
        """Set ``ubar`` and the start point of the step: ``u_n`` plus the homogeneous load
        increment, plus ``theta`` times the previous step's increment beyond its homogeneous
        part (linear extrapolation in time, ``theta = dt/dt_prev``; 0 switches it off), and
        ``d`` extrapolated to the same time
        (:meth:`~ngvpf.model.PhaseFieldModel.predict_damage`), at most to ``max(d_n, d_max)``
        (``d_max = 0``: ``d`` stays as it is, ``d_n`` after :meth:`restore`); with ``rho``
        (``(t_(n-1) - t_(n-2)) / (t_n - t_(n-1))``) ``d`` is extrapolated quadratically,
        through ``d_(n-2)`` as well.

        An extrapolated start of ``u`` that inverts an element (near the crack tip, where the
        broken column is squeezed, the previous increment can be large) is not a start point
        a Newton method can leave: every step from it is inadmissible.  Where the model can
        say which elements invert (P1 membranes,
        :meth:`~ngvpf.model.PhaseFieldModel.inversion_taper`), ``u``'s ``theta`` is first
        halved at the vertices of those elements only, tapered back to the full ``theta`` at
        :data:`PREDICTOR_TAPER` from them, up to :data:`PREDICTOR_HALVINGS` times, keeping
        the rest of the extrapolation; then (or for other discretisations) halved for the
        whole field up to :data:`PREDICTOR_HALVINGS` times until the start is admissible,
        and dropped otherwise.  Halving the whole field's extrapolation instead spoils the
        start everywhere for the sake of a few elements near the tip.  ``d`` is extrapolated
        with the full ``theta`` all the same: its bounds keep it admissible, and it is the
        better start (``docs/numerics.md``).  Returns the smallest ``theta`` used for ``u``
        (at any dof)."""
        m = self.model
        u = m.u.vec
        u.data = m.u_n.vec + (ubar - self.ubar_n) * self.shape.vec
        self.ubar = ubar
        if theta <= 0.0:
            return 0.0
        if self._u_start is None:
            self._u_start = u.CreateVector()
            self._u_extra = u.CreateVector()
        self._u_start.data = u
        self._u_extra.data = m.u_n.vec - self._u_prev
        self._u_extra.data -= (self.ubar_n - self.ubar_prev) * self.shape.vec
        m.predict_damage(theta, d_max, rho)
        u.data = self._u_start + theta * self._u_extra
        if m.admissible(u):
            return theta
        # shortened around the elements that invert only: theta per dof, halved at their
        # vertices and tapered to the full theta at PREDICTOR_TAPER from them
        start, extra, ua = (v.FV().NumPy() for v in (self._u_start, self._u_extra, u))
        phi = None
        for k in range(1, self.PREDICTOR_HALVINGS + 1):
            taper = m.inversion_taper(u, self.PREDICTOR_TAPER)
            if taper is None:
                break
            phi = taper if phi is None else np.maximum(phi, taper)
            weight = theta * (1.0 - (1.0 - 0.5 ** k) * phi)
            ua[:] = start + weight * extra
            if m.admissible(u):
                return float(weight.min())
        for _ in range(self.PREDICTOR_HALVINGS):
            theta *= 0.5
            u.data = self._u_start + theta * self._u_extra
            if m.admissible(u):
                return theta
        u.data = self._u_start
        return 0.0

    def accept(self) -> None:
        self._u_prev.data = self.model.u_n.vec
        self.model.accept()
        self.ubar_prev, self.ubar_n = self.ubar_n, self.ubar

    def restore(self) -> None:
        self.model.restore()
        self.ubar = self.ubar_n

    def state(self) -> dict:
        return {"ubar": self.ubar_n, "ubar_prev": self.ubar_prev,
                "u_prev": self._u_prev.FV().NumPy().copy(),
                "d_prev": self.model.d_prev.FV().NumPy().copy()}

    def set_state(self, state: dict) -> None:
        self.ubar = self.ubar_n = state["ubar"]
        self.ubar_prev = state["ubar_prev"]
        self._u_prev.FV().NumPy()[:] = state["u_prev"]
        self.model.d_prev.FV().NumPy()[:] = state["d_prev"]


class Case:
    """A run of a study: its problem, its loading phases, what it measures, summarises and
    writes.  The runner (:mod:`ngvpf.runner`) calls these methods and nothing else.

    Subclasses set ``self.config`` and ``self.problem`` in ``__init__(config, mesh=None)`` and
    implement :meth:`phases` and :meth:`summarize`.
    """

    #: time at which the first phase starts
    t_start = 0.0
    #: summary key -> dimension (:data:`ngvpf.units.DIMENSIONS`): the quantities the summary
    #: reports in SI units too when the run has physical constants
    SUMMARY_UNITS: dict = {}

    def phases(self) -> list:
        """The loading phases (:class:`ngvpf.stepper.Phase`), in order."""
        raise NotImplementedError

    def begin_phase(self, index: int, stepper) -> None:
        """Called before the first step of phase ``index`` (e.g. to restart the ledger)."""

    def measure_extra(self) -> dict:
        """Case-specific measurements of an accepted step (history columns)."""
        return {}

    def on_step(self, row: dict, stepper) -> None:
        """Called after every accepted step (e.g. to keep the state at the peak stress)."""

    def state(self) -> dict:
        """What a checkpoint must hold of the case besides the problem and the fields: arrays
        and JSON-able values only."""
        return {}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`state`."""

    def summarize(self, stepper) -> dict:
        """The measured quantities of the run (the case's part of ``summary.json``)."""
        raise NotImplementedError

    def write_outputs(self, stepper, out) -> None:
        """Files of a finished run beside ``history.csv`` (profiles, curves)."""

    def crack_length(self, row: dict | None) -> float | None:
        """The crack length at the accepted step ``row`` where the case tracks a running crack
        (field snapshots at crack lengths), else ``None``."""
        return None

    def lambda_pre(self) -> float | None:
        """The pre-stretch that normalises ``psi_neq_hat`` and ``P_neq_hat`` in field output
        (``None``: those fields are not written)."""
        return None

    def progress(self, row: dict) -> tuple[float, float, str]:
        """``(done, total, what)`` of a run at the accepted step ``row``, for a progress bar;
        by default the time of the current phase."""
        phase = next((p for p in self.phases() if p.name == row["phase"]), None)
        if phase is None:
            return 0.0, 1.0, row["phase"]
        return row["t"], phase.t_end, f"t/{phase.t_end:.3g}"
