"""The half pure-shear membrane of the paper's Section 5 and its two tests.

Boundary conditions (docs/model.md section 5; the top and bottom ones are ours):

* ``clamp`` (x = 0): ``u1 = -ubar`` (the clamp pulls to the left), ``u2 = 0``;
* symmetry edge x = half_width (``crack`` and ``ligament``): ``u1 = 0``, ``u2`` free;
* ``top`` and ``bottom``: rollers, ``u2 = 0``, ``u1`` free.  With the clamped left edge they
  make the pre-stretch exactly homogeneous pure shear ``F = diag(lambda, 1)``, which is the
  state eq. (25) assumes far ahead of the crack; the steady tearing energy then matches
  eq. (25) (tested).
* ``d = 1`` on ``crack`` once the cut is inserted; ``grad d . n = 0`` elsewhere.

The full-width stretch is ``lambda = 1 + ubar/half_width``; the nominal stress is
``Pbar = F/(h w)`` with the clamp reaction ``F`` (thickness ``w = 1``).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import ngsolve as ngs
import numpy as np

from .. import measure
from ..geometry import membrane_mesh
from ..kinematics import MembraneKinematics
from ..model import PhaseFieldModel
from ..params import Discretisation, Material, MembraneGeometry, Solver
from .base import Case, LoadedProblem

if TYPE_CHECKING:
    from ..stepper import Phase


class MembraneProblem(LoadedProblem):
    """Fields, boundary conditions and measurements of the half specimen."""

    def __init__(self, material: Material, geometry: MembraneGeometry,
                 discretisation: Discretisation, solver: Solver, mesh=None, law=None):
        self.geom = geometry
        self.material = material
        self.mesh = membrane_mesh(geometry) if mesh is None else mesh
        self.model = PhaseFieldModel(
            self.mesh, MembraneKinematics, material, discretisation, solver,
            u_dirichlet={"dirichletx": "clamp|crack|ligament", "dirichlety": "clamp|top|bottom"},
            d_dirichlet="crack" if material.damage else "", law=law)
        W = geometry.half_width
        V = self.model.V
        self.z = ngs.GridFunction(V)            # unit x-displacement of the clamp
        self.z.Set((1.0, 0.0), definedon=self.mesh.Boundaries("clamp"))
        self.shape = ngs.GridFunction(V)        # homogeneous stretch field for ubar = 1
        self.shape.Set((-(W - ngs.x) / W, 0.0))
        self._init_load()
        if material.damage:
            zc = ngs.GridFunction(self.model.D)
            zc.Set(1.0, definedon=self.mesh.Boundaries("crack"))
            self.crack_dofs = np.flatnonzero(zc.vec.FV().NumPy() > 0.5)
        else:
            self.crack_dofs = np.array([], dtype=int)
        # vertices of the symmetry edge, sorted upwards (P1 dofs = vertex numbers)
        xy = np.array([v.point for v in self.mesh.vertices])
        on = np.flatnonzero(np.abs(xy[:, 0] - W) < 1e-8 * W)
        self.edge_vertices = on[np.argsort(xy[on, 1])]
        self.edge_y = xy[self.edge_vertices, 1]
        self.a_n = geometry.crack_length
        self.tip_level = 0.5
        self._lips = self._lip_dofs() if discretisation.lips == "open" else None
        #: the u1 dofs of the open lips in the last accepted step
        self._lips_accepted = np.zeros(0, dtype=int)
        #: with open lips: the value of d from which the crack segment's lips open (1: where
        #: it is broken, as on the rest of the edge; CuttingLoading.insert_lips_at)
        self.cut_lips_at = 1.0

    # -- boundary conditions -----------------------------------------------------------------
    def stretch(self) -> float:
        return 1.0 + self.ubar / self.geom.half_width

    def set_d_boundary(self, value: float) -> None:
        dv = self.model.d.vec.FV().NumPy()
        dv[self.crack_dofs] = value

    def _lip_dofs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The symmetry edge's segments: their two vertices, the x-displacement dofs of those
        vertices, and the x-displacement dofs interior to each segment (order >= 2), one row
        per segment."""
        V = self.model.V
        half = V.ndof // 2            # VectorH1: the x-component dofs come first
        verts, vdofs, inner = [], [], []
        for el in self.mesh.Elements(ngs.BND):
            if el.mat not in ("crack", "ligament"):
                continue
            # a segment lists its vertex dofs first, then those of its interior
            xd = [i for i in V.GetDofNrs(el) if 0 <= i < half]
            verts.append([v.nr for v in el.vertices])
            vdofs.append(xd[:2])
            inner.append(xd[2:])
        return (np.array(verts, dtype=int), np.array(vdofs, dtype=int),
                np.array(inner, dtype=int).reshape(len(verts), -1))

    def _open_set(self, d: np.ndarray) -> np.ndarray:
        """The ``u1`` dofs of the open lips for the phase field ``d``: at the symmetry edge's
        vertices where ``d`` is 1 (on the crack segment: at least :attr:`cut_lips_at`), and
        inside its segments whose two vertices are."""
        verts, vdofs, inner = self._lips
        broken = d[verts] >= 1.0
        if self.cut_lips_at < 1.0:
            # at least the threshold up to the round-off of the insertion's pseudo-time
            on_cut = np.isin(verts, self.crack_dofs)
            broken |= on_cut & (d[verts] >= self.cut_lips_at - 1e-9)
        return np.concatenate([vdofs[broken], inner[broken.all(axis=1)].ravel()])

    def open_lips(self, d: np.ndarray) -> None:
        """With ``discretisation.crack_lips = "open"``: the symmetry condition ``u1 = 0`` holds
        only where the crack is not fully broken (``d < 1``); the lips are traction-free faces
        elsewhere.  :attr:`lips_released` counts the dofs released beyond the last accepted
        step's (the step's energy balance books what they release as ``D_lips``)."""
        if self._lips is None:
            return
        dofs = self._open_set(d)
        self.model.release_displacement_dofs(dofs)
        self.lips_released = int(np.setdiff1d(dofs, self._lips_accepted).size)

    def restore(self) -> None:
        super().restore()
        self.open_lips(self.model.d_n.vec.FV().NumPy())

    def accept(self) -> None:
        super().accept()
        self.a_n = self.crack_tip()
        self.settle_lips()

    def settle_lips(self) -> None:
        """The lips open now are those of the accepted state (nothing for the next step to
        book)."""
        if self._lips is not None:
            self._lips_accepted = self.model.released_displacement_dofs
        self.lips_released = 0

    def state(self) -> dict:
        out = {**super().state(), "a": self.a_n}
        if self._lips is not None:
            out["open_lips"] = self._lips_accepted
        return out

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        self.a_n = state["a"]
        if self._lips is not None:
            self._lips_accepted = np.asarray(state["open_lips"], dtype=int)
            self.model.release_displacement_dofs(self._lips_accepted)

    # -- measurements ------------------------------------------------------------------------
    #: nominal stress = reaction / reaction_scale (height x unit thickness)
    @property
    def reaction_scale(self) -> float:
        return self.geom.height

    def reaction(self) -> float:
        """Clamp force in the pulling direction (from the last Newton residual)."""
        return -float(ngs.InnerProduct(self.model.displacement_residual(), self.z.vec))

    def crack_tip(self) -> float:
        if not self.material.damage:
            return self.geom.crack_length
        d = self.model.d.vec.FV().NumPy()[self.edge_vertices]
        return measure.tip_position(self.edge_y, d, self.tip_level)

    def measure(self) -> dict:
        dv = self.model.d.vec.FV().NumPy()
        return {"stretch": self.stretch(), "a": self.crack_tip(),
                "d_max": float(np.max(dv)) if dv.size else 0.0}


# ---------------------------------------------------------------------------------------------
# relaxed-sample cutting (Section 5.2)
# ---------------------------------------------------------------------------------------------
class CuttingCase(Case):
    """Pre-stretch (Cv = C, t in [-2, -1]), insertion of the cut (Cv frozen, d raised on the
    crack segment, t in [-1, 0]), propagation (all fields evolve, t >= 0) until the tip reaches
    ``a_stop``.  The propagation phase starts the energy ledger afresh.

    In the elastic limit tau = 0 the insertion keeps ``Cv = C``: a frozen ``Cv`` would make the
    specimen respond with the hard modulus during the insertion, and the instantaneous
    relaxation at the start of the propagation would release that energy in a jump that no time
    step resolves."""

    t_start = -2.0
    SUMMARY_UNITS = {"steady_speed": "speed", "steady_speed_spread": "speed",
                     "tearing_energy": "energy_per_area",
                     "tearing_energy_viscous": "energy_per_area",
                     "tearing_energy_fracture": "energy_per_area",
                     "tearing_energy_analytic": "energy_per_area",
                     "a_final": "length", "a_stop": "length", "t_final": "time",
                     "t_end": "time", "energy_released": "energy_per_length"}

    def __init__(self, config, mesh=None):
        self.config = config
        self.problem = MembraneProblem(config.material, config.geometry,
                                       config.discretisation, config.solver, mesh=mesh,
                                       law=config.law())
        self.problem.tip_level = config.loading.tip_level
        self.problem.cut_lips_at = config.loading.insert_lips_at
        g = config.geometry
        self.ubar_pre = g.half_width * (config.loading.lambda_pre - 1.0)
        self.a_stop = config.loading.a_stop if config.loading.a_stop is not None \
            else g.height - 5.0

    def phases(self) -> list[Phase]:
        from ..stepper import Phase
        ld = self.config.loading
        up = self.ubar_pre
        n1, n2 = ld.prestretch_steps, ld.insert_steps

        def tip_reached(row, st):
            return row["a"] >= self.a_stop or self.arrested(st.history)

        return [
            Phase("prestretch", "relaxed", t_end=-1.0, load=lambda t: up * min(t + 2.0, 1.0),
                  dt_limit=lambda t: 1.0 / n1, dt_start=1.0 / n1, dt_max=1.0 / n1,
                  damage=False),
            Phase("insert", "relaxed" if self.config.material.tau == 0
                  else ld.insert_viscous,
                  t_end=0.0, load=lambda t: up,
                  d_boundary=lambda t: min(max(t + 1.0, 0.0), 1.0),
                  dt_limit=lambda t: 1.0 / n2, dt_start=1.0 / n2, dt_max=1.0 / n2,
                  damage=False, check_balance=False),
            Phase("propagation", "evolve", t_end=ld.t_max, load=lambda t: up,
                  stop=tip_reached, dt_start=self.config.solver.steps.dt0),
        ]

    def begin_phase(self, index, stepper) -> None:
        if index == 2:
            e = self.problem.model.energies_now()
            stepper.ledger.start(e["E_stored"], e["E_frac"])

    def lambda_pre(self) -> float:
        return self.config.loading.lambda_pre

    def crack_length(self, row) -> float | None:
        return row["a"] if row is not None and row["phase"] == "propagation" else None

    def progress(self, row: dict) -> tuple[float, float, str]:
        """The crack length against ``a_stop`` in propagation, the pseudo-time before."""
        if row["phase"] != "propagation":
            return row["t"] + 2.0, 2.0, ""
        a0 = self.config.geometry.crack_length
        return row["a"] - a0, self.a_stop - a0, f"a={row['a']:.2f}/{self.a_stop:g}"

    def arrested(self, history) -> bool:
        """The tip has advanced less than ``arrest_length`` over the last
        ``max(arrest_time, 10 tau)`` of propagation (see :class:`~ngvpf.params.CuttingLoading`)."""
        ld = self.config.loading
        window = max(ld.arrest_time, 10.0 * self.config.material.tau)
        if (not history or history[-1]["phase"] != "propagation" or not math.isfinite(window)
                or history[-1]["t"] < window):
            return False
        t_then, a_now = history[-1]["t"] - window, history[-1]["a"]
        a_then = a_now
        for r in reversed(history):        # back to the window's start (or propagation's)
            if r["phase"] != "propagation":
                break
            a_then = r["a"]
            if r["t"] <= t_then:
                break
        return a_now - a_then < ld.arrest_length

    # -- results -----------------------------------------------------------------------------
    def propagation_rows(self, history) -> list[dict]:
        return [r for r in history if r["phase"] == "propagation"]

    def summarize(self, stepper) -> dict:
        cfg = self.config
        rows = self.propagation_rows(stepper.history)
        g = cfg.geometry
        lam = cfg.loading.lambda_pre
        out = {"lambda_pre": lam, "beta": cfg.material.beta, "chi": cfg.material.chi,
               "tau": cfg.material.tau, "band_h": g.band_h, "order_u": cfg.discretisation.order_u,
               "tearing_energy_analytic": measure.tearing_energy_analytic(lam, g.half_width,
                                                                          law=cfg.law()),
               "a_final": rows[-1]["a"] if rows else g.crack_length,
               "t_final": rows[-1]["t"] if rows else 0.0,
               "a_stop": self.a_stop}
        out["reached_a_stop"] = bool(out["a_final"] >= self.a_stop)
        out["arrested"] = bool(not out["reached_a_stop"] and self.arrested(stepper.history))
        led = stepper.ledger
        released = led.E0 - led.E
        out["energy_released"] = released
        out["energy_balance_residual"] = led.residual
        out["energy_balance_error"] = abs(led.residual) / released if released > 0 else math.nan
        # released by instabilities (Solver.snap), in how many steps (not those redone by the
        # alternation, whose row counts the failed coupled solve's work)
        out["snap_energy"] = led.D_snap
        out["snap_steps"] = sum(1 for r in rows if r.get("coupled_negative_curvature", 0)
                                and not r.get("coupled_fallback", 0))
        # released by the opening of the lips (discretisation.crack_lips = "open")
        out["lips_energy"] = led.D_lips
        if out["arrested"]:
            out.update(steady_speed=0.0, tearing_energy=None, tearing_energy_viscous=None,
                       tearing_energy_fracture=None, phases=None)
            return out
        if len(rows) < 4:
            return out
        t = np.array([r["t"] for r in rows])
        a = np.array([r["a"] for r in rows])
        win = measure.steady_window(t, a)
        if win is None:
            out.update(steady_speed=None, tearing_energy=None, tearing_energy_viscous=None,
                       tearing_energy_fracture=None, phases=None)
            return out
        a0, a1 = win["a_start"], win["a_end"]
        E = np.array([r["E_stored"] for r in rows])
        Dv = np.array([r["D_v"] for r in rows])
        Df = np.array([r["W_frac"] + r["D_d"] for r in rows])
        gam = -measure.rate_per_length(a, E, a0, a1)
        gam_v = measure.rate_per_length(a, Dv, a0, a1)
        gam_f = measure.rate_per_length(a, Df, a0, a1)
        g1, g2, drift = measure.release_drift(a, E, a0, a1)
        out.update({
            "steady_speed": win["speed"], "steady_speed_spread": win["speed_spread"],
            "phases": {"acceleration": [g.crack_length, a0], "steady": [a0, a1],
                       "final": [a1, float(a[-1])]},
            "tearing_energy": gam, "tearing_energy_viscous": gam_v,
            "tearing_energy_fracture": gam_f,
            "tearing_energy_error": gam / out["tearing_energy_analytic"] - 1.0,
            # -dF/da over the two halves of the steady window: a drift says the wake behind
            # the tip is still recovering, and Gamma is not yet the steady-state value
            "tearing_energy_halves": [g1, g2], "tearing_energy_drift": drift,
            "tearing_energy_steady": bool(abs(drift) <= measure.RELEASE_DRIFT_LIMIT),
        })
        return out



# ---------------------------------------------------------------------------------------------
# pre-notched stretching (Section 5.3)
# ---------------------------------------------------------------------------------------------
class PrenotchedCase(Case):
    """The pre-notched half specimen (``d = 1`` on the crack segment from the start, ``Cv = I``)
    stretched at ``lambda = 1 + lambdadot t`` until the nominal stress has fallen to
    ``stop_ratio`` of its peak.

    Damage onset: the first step with ``d > onset_level`` at a vertex more than
    ``onset_margin`` above the pre-crack tip (the prescribed crack grows an AT1 halo of width
    1/2 by itself, whatever the load).  The state at the peak of the stress is kept for the
    stress profiles ahead of the tip (Fig. 19).
    """

    t_start = 0.0
    SUMMARY_UNITS = {"lambdadot": "rate", "onset_stress": "stress", "onset_time": "time",
                     "peak_stress": "stress", "a_final": "length", "t_end": "time"}

    def __init__(self, config, mesh=None):
        self.config = config
        ld, g = config.loading, config.geometry
        self.problem = p = MembraneProblem(config.material, g, config.discretisation,
                                           config.solver, mesh=mesh, law=config.law())
        p.tip_level = ld.tip_level
        m = p.model
        p.set_d_boundary(1.0)
        m.d_n.vec.data = m.d.vec
        m.d_prev.data = m.d.vec
        # the pre-crack's lips are open from the start (the specimen is unstretched)
        p.open_lips(m.d_n.vec.FV().NumPy())
        p.settle_lips()
        xy = np.array([v.point for v in p.mesh.vertices])
        self.ahead = np.flatnonzero(xy[:, 1] > g.crack_length + ld.onset_margin)
        self.peak = None          # (stress, row, field arrays) at the largest stress so far

    def phases(self) -> list[Phase]:
        from ..stepper import Phase
        ld, W = self.config.loading, self.config.geometry.half_width

        def past_peak(row, st):
            peak = max(h["stress"] for h in st.history)
            return row["d_ahead"] > ld.onset_level and row["stress"] <= ld.stop_ratio * peak

        return [Phase("stretch", "evolve", t_end=(ld.lambda_max - 1.0) / ld.lambdadot,
                      load=lambda t: W * ld.lambdadot * t, d_boundary=lambda t: 1.0,
                      dt_limit=lambda t: ld.dlam_max / ld.lambdadot, stop=past_peak)]

    def begin_phase(self, index, stepper) -> None:
        e = self.problem.model.energies_now()
        stepper.ledger.start(e["E_stored"], e["E_frac"])

    def crack_length(self, row) -> float | None:
        return None if row is None else row["a"]

    def progress(self, row: dict) -> tuple[float, float, str]:
        """The stretch against ``lambda_max`` (the run ends past the peak, usually before)."""
        lmax = self.config.loading.lambda_max
        return row["stretch"] - 1.0, lmax - 1.0, f"stretch={row['stretch']:.3f}"

    def measure_extra(self) -> dict:
        d = self.problem.model.d.vec.FV().NumPy()
        return {"d_ahead": float(np.max(d[self.ahead])) if self.ahead.size else 0.0}

    def state(self) -> dict:
        return {"peak": self.peak}

    def set_state(self, state) -> None:
        self.peak = state["peak"]

    def on_step(self, row, stepper) -> None:
        if self.peak is None or row["stress"] > self.peak[0]:
            m = self.problem.model
            self.peak = (row["stress"], dict(row),
                         {"u": m.u_n.vec.FV().NumPy().copy(), "d": m.d_n.vec.FV().NumPy().copy(),
                          "cv": m.cv.gf_n.vec.FV().NumPy().copy()})

    # -- results -----------------------------------------------------------------------------
    def _powers(self, h, i):
        """Powers at history row ``i``, normalised by the external power ``R dubar/dt``."""
        r = h[i]
        ld, W = self.config.loading, self.config.geometry.half_width
        p_ext = r["reaction"] * W * ld.lambdadot
        j = max(i - 1, 0)
        p_ela = (r["E_stored"] - h[j]["E_stored"]) / (r["t"] - h[j]["t"]) if i > 0 else 0.0
        return {"P_ext": p_ext, "P_ela": p_ela, "P_v": r["P_v"], "P_f": r["P_f"],
                "P_ela_rel": p_ela / p_ext if p_ext else math.nan,
                "P_v_rel": r["P_v"] / p_ext if p_ext else math.nan,
                "P_f_rel": r["P_f"] / p_ext if p_ext else math.nan}

    def summarize(self, stepper) -> dict:
        cfg, h = self.config, stepper.history
        ld = cfg.loading
        out = {"lambdadot": ld.lambdadot, "beta": cfg.material.beta, "chi": cfg.material.chi,
               "tau": cfg.material.tau, "band_h": cfg.geometry.band_h}
        led = stepper.ledger
        out["energy_balance_error"] = abs(led.residual) / max(abs(led.W_ext), 1e-300)
        # released by the opening of the lips (discretisation.crack_lips = "open")
        out["lips_energy"] = led.D_lips
        io = next((i for i, r in enumerate(h) if r["d_ahead"] > ld.onset_level), None)
        if io is not None:
            out["onset_stretch"] = h[io]["stretch"]
            out["onset_stress"] = h[io]["stress"]
            out["onset_time"] = h[io]["t"]
            out["powers_at_onset"] = self._powers(h, io)
        else:
            out["onset_stretch"] = out["onset_stress"] = None
        ip = int(np.argmax([r["stress"] for r in h]))
        out["peak_stress"] = h[ip]["stress"]
        out["peak_stretch"] = h[ip]["stretch"]
        out["powers_at_peak"] = self._powers(h, ip)
        out["past_peak"] = bool(h[-1]["stress"] <= ld.stop_ratio * out["peak_stress"])
        out["a_final"] = h[-1]["a"]
        return out

    def peak_profiles(self, n=201) -> dict | None:
        """``P, P_eq, P_neq`` (e1 x e1) on the symmetry edge ahead of the tip, at the peak."""
        from .. import fields
        if self.peak is None:
            return None
        m, p = self.problem.model, self.problem
        st = self.peak[2]
        m.u.vec.FV().NumPy()[:] = st["u"]
        m.d.vec.FV().NumPy()[:] = st["d"]
        m.cv.gf.vec.FV().NumPy()[:] = st["cv"]
        a = measure.tip_position(p.edge_y, st["d"][p.edge_vertices], p.tip_level)
        f = fields.field_functions(m, m.u.vec, 0.0)
        W, H = self.config.geometry.half_width, self.config.geometry.height
        ys = np.linspace(a, min(a + self.config.loading.profile_length, H), n)
        x = W - 1e-9 * W
        vals = {k: np.array([f[k](p.mesh(x, y)) for y in ys]) for k in ("P", "P_eq", "P_neq")}
        return {"y": ys, "s": ys - a, **vals, "a": a, "stretch": self.peak[1]["stretch"]}

    def write_outputs(self, stepper, out) -> None:
        from .. import results
        h = stepper.history
        results.write_columns(out / "stress_stretch.csv", stretch=[r["stretch"] for r in h],
                              stress=[r["stress"] for r in h], a=[r["a"] for r in h])
        prof = self.peak_profiles()
        if prof is not None:
            results.write_columns(out / "peak_profiles.csv", y=prof["y"], s=prof["s"],
                                  P=prof["P"], P_eq=prof["P_eq"], P_neq=prof["P_neq"])
