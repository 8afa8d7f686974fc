"""The 1D bar of the paper's Section 4: left end fixed, right end displaced, ``d = 0`` at both
ends, a weak spot (modulus factor ``weak_factor``) of width ``weak_width`` at the centre."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import ngsolve as ngs
import numpy as np

from ..geometry import bar_mesh
from ..kinematics import BarKinematics
from ..model import PhaseFieldModel
from ..params import BarGeometry, Discretisation, Material, Solver
from .base import Case, LoadedProblem

if TYPE_CHECKING:
    from ..stepper import Phase


class BarProblem(LoadedProblem):
    """Bar ``[0, L]`` under a prescribed end displacement ``ubar``.

    The nominal stress is the reaction at the right end (unit cross-section), the applied
    stretch ``1 + ubar/L``.
    """

    def __init__(self, material: Material, geometry: BarGeometry, discretisation: Discretisation,
                 solver: Solver, mesh=None, law=None):
        self.geom = geometry
        self.material = material
        self.mesh = bar_mesh(geometry) if mesh is None else mesh
        L = geometry.length
        half = 0.5 * geometry.weak_width
        m = ngs.IfPos(half - ngs.sqrt((ngs.x - 0.5 * L) ** 2), geometry.weak_factor, 1.0)
        self.model = PhaseFieldModel(
            self.mesh, BarKinematics, material, discretisation, solver,
            u_dirichlet={"dirichlet": "left|right"},
            d_dirichlet="left|right" if material.damage else "", modulus_factor=m, law=law)
        V = self.model.V
        self.z = ngs.GridFunction(V)          # 1 at the loaded end, 0 elsewhere
        self.z.Set(1.0, definedon=self.mesh.Boundaries("right"))
        self.shape = ngs.GridFunction(V)      # homogeneous stretch field x/L (predictor)
        self.shape.Set(ngs.x / L)
        self._init_load()

    # -- boundary conditions -----------------------------------------------------------------
    def set_d_boundary(self, value: float) -> None:
        raise ValueError("the bar has d = 0 at both ends; no prescribed damage ramp")

    # -- measurements ------------------------------------------------------------------------
    #: nominal stress = reaction / reaction_scale (unit cross-section)
    reaction_scale = 1.0

    def stretch(self) -> float:
        return 1.0 + self.ubar / self.geom.length

    def reaction(self) -> float:
        """Force at the right end (nominal stress, unit cross-section): the residual of the
        displacement energy at the loaded dof, from the last Newton solve (at the final state
        of the step)."""
        return float(ngs.InnerProduct(self.model.displacement_residual(), self.z.vec))

    def measure(self) -> dict:
        m = self.model
        dmax = float(np.max(m.d.vec.FV().NumPy())) if self.material.damage else 0.0
        psi = m.psi_max()
        yield_fn = (4.0 / (3.0 * self.material.chi)) * psi - 1.0 if self.material.damage else -1.0
        return {"stretch": self.stretch(), "d_max": dmax,
                "psi_max": psi, "yield": yield_fn}

    def damage_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """``(x, d)`` at the mesh vertices (P1 phase field), sorted by x."""
        x = np.array([v.point[0] for v in self.mesh.vertices])
        dv = self.model.d.vec.FV().NumPy()[: len(x)]
        order = np.argsort(x)
        return x[order], dv[order].copy()


# ---------------------------------------------------------------------------------------------
# loading protocols and measurements of the bar studies
# ---------------------------------------------------------------------------------------------
def crossing(rows, key: str, level: float = 0.0) -> tuple[int, float] | None:
    """First crossing of ``row[key]`` upwards through ``level``, linearly interpolated.

    Returns ``(i, s)``: the crossing lies between rows ``i - 1`` and ``i`` at fraction ``s``;
    ``None`` if there is none.
    """
    for i in range(1, len(rows)):
        a, b = rows[i - 1][key], rows[i][key]
        if a < level <= b:
            return i, (level - a) / (b - a)
    return None


def interpolate_at(rows, i: int, s: float, key: str) -> float:
    return rows[i - 1][key] + s * (rows[i][key] - rows[i - 1][key])


def relaxation_fit(t, P, P_inf, window=1.0 / math.e) -> tuple[float, float, int]:
    """Apparent relaxation time of the start of a relaxation curve.

    Fits ``P - P_inf = A exp(-(t - t0)/tau_a)`` by least squares on ``log(P - P_inf)`` over the
    initial decay, from the start of the hold ``t0`` until the overstress has fallen to
    ``window`` (default ``1/e``) of its initial value.  Returns ``(tau_a, A, n_points)``.
    """
    t = np.asarray(t, float)
    y = np.asarray(P, float) - P_inf
    y0 = y[0]
    keep = y >= window * y0
    # the window is the leading run of points above the threshold
    n = int(np.argmin(keep)) if not keep.all() else len(keep)
    n = max(n, 3)
    tt, yy = t[:n] - t[0], np.log(y[:n])
    slope, intercept = np.polyfit(tt, yy, 1)
    return -1.0 / slope, math.exp(intercept), n


class BarCase(Case):
    """A bar run: ``BarRun.loading.kind`` is ``"rate"`` (rupture at a constant stretch rate)
    or ``"relaxation"`` (ramp and hold)."""

    SUMMARY_UNITS = {"rate": "rate", "onset_time": "time", "onset_stress": "stress",
                     "peak_stress": "stress", "stress_at_hold": "stress", "stress_end": "stress",
                     "equilibrium_stress": "stress", "t_end": "time"}

    def __init__(self, config, mesh=None):
        self.config = config
        self.problem = BarProblem(config.material, config.geometry, config.discretisation,
                                  config.solver, mesh=mesh, law=config.law())

    # -- phases --------------------------------------------------------------------------------
    def phases(self) -> list[Phase]:
        from ..stepper import Phase
        ld, L = self.config.loading, self.config.geometry.length
        if ld.kind == "rate":
            r = ld.rate

            def ruptured(row, st):
                if ld.stop == "onset":
                    return row["yield"] >= 0.0
                peak = max(h["stress"] for h in st.history)
                if ld.stop == "peak":
                    return row["d_max"] > 0.0 and row["stress"] <= 0.9 * peak
                return row["d_max"] >= 1.0 and row["stress"] <= ld.stop_stress_ratio * peak

            return [Phase("load", "evolve", t_end=math.log(ld.stretch_max) / r,
                          load=lambda t: L * (math.exp(r * t) - 1.0),
                          dt_limit=lambda t: ld.dlog_max / r, stop=ruptured)]
        r = math.log(ld.stretch) / ld.ramp_time
        return [Phase("ramp", "evolve", t_end=ld.ramp_time,
                      load=lambda t: L * (math.exp(r * t) - 1.0),
                      dt_limit=lambda t: ld.dlog_max / r),
                Phase("hold", "evolve", t_end=ld.ramp_time + ld.hold_time,
                      load=lambda t: L * (ld.stretch - 1.0), dt_limit=lambda t: ld.hold_dt,
                      dt_start=min(ld.hold_dt, ld.dlog_max / r))]

    # -- results -------------------------------------------------------------------------------
    def summarize(self, stepper) -> dict:
        h = stepper.history
        ld = self.config.loading
        ledger = stepper.ledger
        out = {"energy_balance_error": abs(ledger.residual) / max(abs(ledger.W_ext), 1e-300),
               "external_work": ledger.W_ext, "balance_residual": ledger.residual}
        if ld.kind == "rate":
            out["rate"] = ld.rate
            out["rate_tau_v"] = ld.rate * self.config.material.tau
            c = crossing(h, "yield", 0.0)
            if c is not None:
                i, s = c
                out["onset_time"] = interpolate_at(h, i, s, "t")
                out["onset_stretch"] = interpolate_at(h, i, s, "stretch")
                out["onset_stress"] = interpolate_at(h, i, s, "stress")
            else:
                out["onset_time"] = out["onset_stretch"] = out["onset_stress"] = None
            ipk = int(np.argmax([r["stress"] for r in h]))
            out["peak_stress"] = h[ipk]["stress"]
            out["peak_stretch"] = h[ipk]["stretch"]
            out["ruptured"] = bool(h[-1]["d_max"] >= 1.0 and
                                   h[-1]["stress"] <= ld.stop_stress_ratio * out["peak_stress"])
            out["stopped_at"] = ld.stop
            out["rupture_stretch"] = h[-1]["stretch"]
            x, d = self.problem.damage_profile()
            out.update(band_widths(x - 0.5 * self.config.geometry.length, d))
        else:
            hold = [r for r in h if r["phase"] == "hold"]
            if len(hold) < 3:
                return out
            ramp_end = [r for r in h if r["phase"] == "ramp"][-1]
            P_inf = equilibrium_stress(ld.stretch)
            tau_a, A, n = relaxation_fit([ramp_end["t"]] + [r["t"] for r in hold],
                                         [ramp_end["stress"]] + [r["stress"] for r in hold],
                                         P_inf)
            tv = self.config.material.tau if self.config.material.tau > 0 else 1.0
            out.update({"stretch": ld.stretch, "stress_at_hold": ramp_end["stress"],
                        "stress_end": h[-1]["stress"], "equilibrium_stress": P_inf,
                        "apparent_time": tau_a / tv, "fit_points": n})
        return out

    def write_outputs(self, stepper, out) -> None:
        from .. import results
        if self.config.loading.kind == "rate":
            x, d = self.problem.damage_profile()
            results.write_columns(out / "damage_profile.csv",
                                  x=x - 0.5 * self.config.geometry.length, d=d)


def equilibrium_stress(stretch: float) -> float:
    """Relaxed uniaxial nominal stress ``l - l^-2`` (Cv = C, undamaged)."""
    return stretch - stretch ** -2


def band_widths(x, d) -> dict[str, float]:
    """Widths of the damage pattern along the bar at rupture.

    ``d_far``: damage far from the band (median along the bar, homogeneous damage that
    spread along the whole bar); ``band_width``: full width of the localised peak at half its
    height above ``d_far`` (the AT1 profile ``(1 - 2|x|)^2`` has 0.29); ``band_extent``: width
    where ``d`` exceeds ``d_far`` by 0.01 (AT1: 0.9).
    """
    d_far = float(np.median(d))
    out = {"d_far": d_far}
    for key, level in (("band_width", d_far + 0.5 * (1.0 - d_far)),
                       ("band_extent", d_far + 0.01)):
        on = np.flatnonzero(d >= level)
        out[key] = float(x[on[-1]] - x[on[0]]) if on.size else 0.0
    return out
