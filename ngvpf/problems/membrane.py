"""The half pure-shear membrane of the paper's Section 5 and its two tests.

Boundary conditions (MODEL.md section 5; the top and bottom ones are ours):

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

import numpy as np
import ngsolve as ngs

from .. import energies, measure
from ..geometry import membrane_mesh, structured_band_nodes
from ..kinematics import MembraneKinematics
from ..model import PhaseFieldModel
from ..params import Discretisation, Material, MembraneGeometry, Solver
from .base import LoadedProblem


class MembraneProblem(LoadedProblem):
    """Fields, boundary conditions and measurements of the half specimen."""

    def __init__(self, material: Material, geometry: MembraneGeometry,
                 discretisation: Discretisation, solver: Solver, mesh=None):
        self.geom = geometry
        self.material = material
        self.mesh = membrane_mesh(geometry) if mesh is None else mesh
        self.model = PhaseFieldModel(
            self.mesh, MembraneKinematics, material, discretisation, solver,
            u_dirichlet={"dirichletx": "clamp|crack|ligament", "dirichlety": "clamp|top|bottom"},
            d_dirichlet="crack" if material.damage else "")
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

    # -- boundary conditions -----------------------------------------------------------------
    def stretch(self) -> float:
        return 1.0 + self.ubar / self.geom.half_width

    def set_d_boundary(self, value: float):
        dv = self.model.d.vec.FV().NumPy()
        dv[self.crack_dofs] = value

    def accept(self):
        super().accept()
        self.a_n = self.crack_tip()

    def state(self) -> dict:
        return {**super().state(), "a": self.a_n}

    def set_state(self, state: dict):
        super().set_state(state)
        self.a_n = state["a"]

    # -- measurements ------------------------------------------------------------------------
    #: nominal stress = reaction / reaction_scale (height x unit thickness)
    @property
    def reaction_scale(self) -> float:
        return self.geom.height

    def reaction(self) -> float:
        """Clamp force in the pulling direction (from the last Newton residual)."""
        return -float(ngs.InnerProduct(self.model.newton.r, self.z.vec))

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
#: The step control of the cutting runs that is converged (``studies/cutting_convergence.py``,
#: elastic case lambda_pre = 2, chi = 15): halving the damage change per step from these
#: changes the steady speed by about 1 % (BDF2, so the default's step error is about -0.3 %).
#: Finer settings count as converged too.  The band size is NOT converged, see
#: :data:`BAND_SPEEDS`.
CONVERGED_CUTTING = {"time_scheme": "bdf2", "dd_target": 0.1}

#: Steady speed of the elastic case at other step settings, measured, relative to the default
#: ones (same run, netgen's band h = 0.25, BDF2, dd 0.1: 4.339): key = (band_mesh, band_h,
#: time_scheme, dd_target or "dt=<fixed step>"); measured on netgen's band only.
MEASURED_SPEED_OFFSETS = {
    ("free", 0.25, "bdf2", 0.2): 4.3830 / 4.3393 - 1.0,
    ("free", 0.25, "euler", 0.05): 4.597 / 4.3393 - 1.0,
}

#: Mean speed over a in [31, 65] of the two measured cutting cases (lambda_pre 2, chi 15,
#: beta 5, BDF2 dd 0.1; runs ``results/cutting_cases/lam2_beta5_tau{0,0.1}_*``), by band mesh:
#: case tau -> {(band_mesh, band_diagonal, band_h) -> speed} (band_diagonal ``None`` for netgen's
#: free band; 0: the crack arrested).  Netgen's bands scatter with the mesh; a single diagonal
#: biases the crack by its orientation (rising fast, falling arrested at a = 12.8; at h 0.5 the
#: crack does not start); the alternating pattern, which the mirror in the crack direction maps
#: onto itself, rises at every refinement, in both cases.  The runs that are kept (config,
#: summary, crack history) are in ``tests/data/reference_runs/``, and
#: ``tests/test_reference_runs.py`` recomputes their entries from them.
BAND_SPEEDS = {
    0.0: {
        ("free", None, 0.25): 4.3259, ("free", None, 0.22): 3.7380, ("free", None, 0.2): 4.2120,
        ("free", None, 0.177): 4.4877, ("free", None, 0.125): 4.3750, ("free", None, 0.5): 0.0,
        ("structured", "rising", 0.25): 5.3909, ("structured", "rising", 0.125): 5.7597,
        ("structured", "falling", 0.25): 0.0,
        ("structured", "alternating", 0.25): 4.5690,
        ("structured", "alternating", 0.177): 4.9246,
        ("structured", "alternating", 0.125): 5.0260,
        ("structured", "alternating", 0.088): 5.1619,
    },
    0.1: {
        ("free", None, 0.25): 2.3116, ("free", None, 0.177): 2.3863, ("free", None, 0.125): 2.3818,
        ("structured", "rising", 0.25): 2.6286,
        ("structured", "alternating", 0.25): 2.3235,
        ("structured", "alternating", 0.177): 2.4553,
        ("structured", "alternating", 0.125): 2.4774,
        ("structured", "alternating", 0.088): 2.4909,
    },
}
#: Mean speed over a in [31, 45] (:data:`CELL_WINDOW`) on structured bands with alternating
#: diagonals, squares and rectangles, for the cases of :data:`BAND_SPEEDS`: tau ->
#: {(band_h, band_h_across): speed} (band_h_across ``None``: squares).  The elastic square runs'
#: histories were not kept (stop 13's notes give these windows); every other run is in
#: ``tests/data/reference_runs/``.  The cells 0.25 x 0.15 and 0.25 x 0.154 (14 and 13 columns:
#: 0.143 and 0.154 across) are the cells of the default band (``geometries/pure_shear.toml``,
#: 0.154 across) and the next finer column width; they lie outside the fit's range
#: (:data:`CELL_FIT_MAX_H`) and do not enter it.
CELL_SPEEDS = {
    0.0: {
        (0.25, None): 4.583, (0.177, None): 4.936, (0.125, None): 5.038, (0.088, None): 5.173,
        (0.25, 0.0625): 7.1631, (0.125, 0.0625): 5.6812, (0.0625, 0.125): 4.8165,
        (0.177, 0.0625): 6.2620, (0.125, 0.088): 5.4089, (0.088, 0.0625): 5.3396,
        (0.177, 0.1): 5.6304, (0.25, 0.15): 5.5704, (0.25, 0.154): 5.4378,
    },
    0.1: {
        (0.177, None): 2.4619, (0.125, None): 2.4835, (0.088, None): 2.4966,
        (0.125, 0.0625): 2.5482, (0.0625, 0.125): 2.4626,
        (0.25, 0.15): 2.5996, (0.25, 0.154): 2.5699,
    },
}
#: the window of :data:`CELL_SPEEDS`
CELL_WINDOW = (31.0, 45.0)
#: Every table above is P1 (displacement and phase field).  Mean speed over a in [31, 45]
#: (:data:`CELL_WINDOW`) with higher-order displacements (d stays P1), the paper's specimen,
#: default numerics otherwise: tau -> {(band_mesh, band_diagonal or None, band_h, order_u):
#: speed}; the runs are in ``tests/data/reference_runs/``.  (P2 on the structured band and P3
#: on the free band h 0.25 end early, stop 22 in ``bench/PERFORMANCE.md``.)
ORDER_SPEEDS = {
    0.0: {("free", None, 0.25, 2): 5.0762, ("free", None, 0.177, 2): 5.0868},
    0.1: {("free", None, 0.25, 2): 2.4309, ("free", None, 0.177, 2): 2.4416},
}
#: cells that enter the fit of :func:`cell_limit`: at most this size in both directions (0.7
#: l_f) and at most this aspect ratio.  Longer cells leave the plane through the others: the
#: rectangles 0.25 x 0.0625 and 0.177 x 0.0625 (along x across, aspect 4 and 2.8) run 0.86
#: and 0.36 faster than it, so the error is not first order in the sizes there.
CELL_FIT_MAX_H = 0.18
CELL_FIT_MAX_ASPECT = 2.0


def in_cell_fit(h_across: float, h_along: float) -> bool:
    """Whether cells ``h_across x h_along`` are in the range of the fit of :func:`cell_limit`
    (:data:`CELL_FIT_MAX_H`, :data:`CELL_FIT_MAX_ASPECT`)."""
    aspect = max(h_across / h_along, h_along / h_across)
    return max(h_across, h_along) <= CELL_FIT_MAX_H and aspect <= CELL_FIT_MAX_ASPECT * (1 + 1e-9)


def cell_sizes(geometry) -> tuple[float, float]:
    """Mean cell size of a structured band across the crack line and along it (above the
    initial crack): what :func:`ngvpf.measure.linear_limit` is fitted in."""
    xs, ys = structured_band_nodes(geometry)
    return float(np.diff(xs).mean()), float(np.diff(ys[ys >= geometry.crack_length]).mean())


def cell_plane(cells) -> dict:
    """The plane ``v0 + A h_across + B h_along`` (:func:`ngvpf.measure.linear_limit`) through
    the ``cells`` ``[(h_across, h_along, speed)]`` that are in the fit's range
    (:func:`in_cell_fit`).  Returns ``inside`` (one flag per cell: used in the fit), and either
    ``fit`` (the result of :func:`~ngvpf.measure.linear_limit`) with ``why`` ``None``, or
    ``fit`` ``None`` and ``why`` the fit was refused (fewer than three cells in range, or
    cells of about one aspect ratio only)."""
    inside = [in_cell_fit(cx, cy) for cx, cy, _ in cells]
    use = [c for c, i in zip(cells, inside) if i]
    try:
        fit = measure.linear_limit([c[0] for c in use], [c[1] for c in use], [c[2] for c in use])
    except ValueError as err:
        return {"inside": inside, "fit": None, "why": str(err)}
    return {"inside": inside, "fit": fit, "why": None}


def cell_limit(tau: float = 0.0) -> dict | None:
    """The mesh limit of the case ``tau`` over a in [31, 45]: the plane ``v0 + A h_across +
    B h_along`` (:func:`ngvpf.measure.linear_limit`) through the runs of
    :data:`CELL_SPEEDS` whose cells are in its range (:func:`in_cell_fit`); ``None`` while
    these do not determine it (fewer than three, or cells of about one aspect ratio only:
    :func:`ngvpf.measure.linear_limit`).  An estimate with an
    uncertainty of a few per cent (its residuals and ``loo_limits``), not a converged run.

    Squares alone cannot give it: in the elastic case refining across the crack line speeds
    the crack up (the opening sits in one fully broken column of elements, whose fracture
    energy grows with its width), refining along it slows it down, so the square sequence
    creeps up with steps that do not shrink.  Returns the fit (``limit``, ``A``, ``B``,
    ``residuals``, ``max_residual``, ``loo_limits``), the ``runs`` fitted (``[band_h,
    band_h_across, h_across, h_along, speed]``), the runs ``outside`` the fit's range
    (:func:`in_cell_fit`) with their offset from the plane appended, and the ``window``."""
    if tau not in CELL_SPEEDS:
        raise ValueError(f"cell_limit: tau = {tau!r} is not a measured case; measured: "
                         f"{sorted(CELL_SPEEDS)}")
    table = []
    for (h, hx), v in CELL_SPEEDS[tau].items():
        cx, cy = cell_sizes(MembraneGeometry(band_h=h, band_h_across=hx, band_mesh="structured"))
        table.append([h, hx, cx, cy, v])
    plane = cell_plane([r[2:] for r in table])
    fit = plane["fit"]
    if fit is None:             # too few runs, or cells of about one aspect ratio only
        return None
    runs = [r for r, i in zip(table, plane["inside"]) if i]
    outside = [r for r, i in zip(table, plane["inside"]) if not i]
    for r in outside:
        r.append(r[4] - (fit["limit"] + fit["A"] * r[2] + fit["B"] * r[3]))
    return {**fit, "runs": runs, "outside": outside, "window": list(CELL_WINDOW)}


#: what each measured case is
BAND_CASES = {0.0: "elastic case (lambda_pre 2, chi 15)",
              0.1: "viscous case (lambda_pre 2, chi 15, beta 5, tau 0.1)"}
#: relative offset from :func:`band_reference` within which a band counts as close to it
#: (the accuracy target of the performance issue: 2 %)
BAND_TOLERANCE = 0.02


def band_reference(tau: float) -> dict:
    """The reference speed of a measured case of :data:`BAND_SPEEDS` (``tau`` 0 or 0.1): that of
    its finest structured band with alternating diagonals.  A lower estimate of the mesh limit,
    not the limit: the sequence has risen at every refinement, and in the elastic case the
    step from h 0.125 to 0.088 (+0.136) was larger than the one before (+0.101).

    Returns ``speed``, ``band_h``, ``is_lower_estimate`` (the sequence rises at every
    refinement), ``sequence`` (``[h, speed]`` from coarse to fine) and
    ``extrapolation``: :func:`ngvpf.measure.richardson` of the finest three, or ``limit None``
    and why it was refused."""
    if tau not in BAND_SPEEDS:
        raise ValueError(f"band_reference: tau = {tau!r} is not a measured case; measured: "
                         f"{sorted(BAND_SPEEDS)}")
    seq = sorted(((h, v) for (mesh, diag, h), v in BAND_SPEEDS[tau].items()
                  if mesh == "structured" and diag == "alternating"), reverse=True)
    hs, vs = zip(*seq)
    lim = measure.sequence_limit(hs, vs)
    ext = {k: lim[k] for k in ("limit", "order", "finest_error", "why") if k in lim}
    return {"case": BAND_CASES[tau], "speed": vs[-1], "band_h": hs[-1],
            "band_mesh": "structured", "band_diagonal": "alternating",
            "is_lower_estimate": lim["rising"], "sequence": [list(p) for p in seq],
            "extrapolation": ext, "cell_fit": cell_limit(tau)}


def _band_against_reference(geometry, tau: float, order_u: int = 1) -> dict:
    """The speed measured on this band in the case ``tau`` of :data:`BAND_SPEEDS` (the paper's
    specimen only; with ``order_u`` > 1 :data:`ORDER_SPEEDS`), its offset from
    :func:`band_reference` and a note."""
    g = geometry
    diag = g.band_diagonal if g.band_mesh == "structured" else None
    # :data:`BAND_SPEEDS` holds square cells only
    across = g.band_h_across if g.band_h_across not in (None, g.band_h) else None
    band_fields = ("band_h", "band_mesh", "band_diagonal", "band_h_across")
    ref_geom = MembraneGeometry()
    paper = all(getattr(g, k) == getattr(ref_geom, k) for k in g.to_dict() if k not in band_fields)
    p1 = order_u == 1             # the band tables are P1; higher orders over the cell window
    v = (BAND_SPEEDS[tau].get((g.band_mesh, diag, g.band_h))
         if paper and across is None and p1 else None)
    # squares and rectangles over the window of the cell fit
    if not p1:
        cell_v = (ORDER_SPEEDS.get(tau, {}).get((g.band_mesh, diag, g.band_h, order_u))
                  if paper and across is None else None)
    else:
        cell_v = (CELL_SPEEDS.get(tau, {}).get((g.band_h, across))
                  if paper and g.band_mesh == "structured" and diag == "alternating" else None)
    ref = band_reference(tau)
    off = None if v is None or v == 0.0 else v / ref["speed"] - 1.0
    what = f"{g.band_mesh} band" + (f" ({diag} diagonals)" if diag else "") + f" h {g.band_h:g}"\
        + (f" ({across:g} across)" if across is not None else "") \
        + (f" with P{order_u} displacements" if not p1 else "")
    base = (f"{ref['case']}: mean speed over a in [31, 65] on the finest band measured "
            f"(structured, alternating diagonals, h {ref['band_h']:g}) {ref['speed']:.3f}, "
            + ("a lower estimate of the mesh limit (it has risen at every refinement)"
               if ref["is_lower_estimate"] else "not the mesh limit")
            + (f"; squares and rectangles together put the limit at "
               f"{ref['cell_fit']['limit']:.2f} (a in [31, 45], first order in the cell's "
               f"width and length)" if ref["cell_fit"] else ""))
    close = [f"{m} h {h:g}" + (f" ({dg})" if dg else "")
             for (m, dg, h), s in sorted(BAND_SPEEDS[tau].items(), key=lambda kv: -kv[0][2])
             if s > 0.0 and h > ref["band_h"] and abs(s / ref["speed"] - 1.0) <= BAND_TOLERANCE]
    if not paper:
        note = f"{base}; this specimen (not the paper's) has not been measured"
    elif v is None and cell_v is not None:
        note = (f"{base}; the {what} gives {cell_v:.3f} over a in [{CELL_WINDOW[0]:g}, "
                f"{CELL_WINDOW[1]:g}] (not run to a = 65)")
    elif v is None:
        note = f"{base}; the {what} has not been measured"
    elif v == 0.0:
        note = f"{base}; on the {what} the crack does not run through"
    elif off == 0.0:
        note = f"{base}; the {what} is that band"
    else:
        note = (f"{base}; the {what} gives {v:.3f}, {100 * off:+.1f} %"
                + ("" if abs(off) <= BAND_TOLERANCE else "; within 2 % of it: "
                   + (", ".join(close) if close
                      else f"no band coarser than h {ref['band_h']:g} measured")))
    fit = ref["cell_fit"]
    # against the fit, the speed over the fit's window where measured (on the squares the
    # windows [31, 45] and [31, 65] differ by 0.2-0.3 %)
    v_lim = cell_v if cell_v is not None else v
    off_lim = None if fit is None or not v_lim else v_lim / fit["limit"] - 1.0
    if off_lim is not None:
        note += f"; {100 * off_lim:+.1f} % from the estimated limit"
    return {"speed_measured": v, "speed_measured_cell_window": cell_v,
            "reference": ref["speed"], "reference_band_h": ref["band_h"],
            "reference_is_lower_estimate": ref["is_lower_estimate"], "offset_from_reference": off,
            "estimated_limit": fit["limit"] if fit else None,
            "offset_from_estimated_limit": off_lim,
            "within_2_percent": (None if v is None
                                 else off is not None and abs(off) <= BAND_TOLERANCE),
            "note": note}


def band_numerics(geometry, order_u: int = 1) -> dict:
    """How far the band of a cutting run (with displacements of degree ``order_u``) is from
    the mesh limit, measured in the elastic case (:data:`BAND_SPEEDS`, :data:`ORDER_SPEEDS`,
    :func:`band_reference`); always ``mesh_converged: False``: no band here is."""
    g = geometry
    return {"band_h": g.band_h, "band_mesh": g.band_mesh,
            "band_diagonal": g.band_diagonal if g.band_mesh == "structured" else None,
            "band_h_across": g.band_h_across, "mesh_converged": False,
            **_band_against_reference(g, 0.0, order_u)}


def cutting_numerics(config) -> dict:
    """Whether a cutting configuration uses the converged step control, in what it differs
    and, where measured (elastic case), how far its steady speed is from the converged one;
    ``band``: how far its band is from the mesh limit (:func:`band_numerics`)."""
    s, g = config.solver, config.geometry
    fixed = s.dt0 == s.dt_max and s.dd_target >= 1.0     # no damage-rate step control
    step = f"dt={s.dt_max:g}" if fixed else s.dd_target
    differs = []
    if s.time_scheme != CONVERGED_CUTTING["time_scheme"]:
        differs.append(f"time_scheme = {s.time_scheme} (converged: bdf2)")
    if fixed:
        differs.append(f"fixed dt = {s.dt_max:g} instead of the damage-rate step control")
    elif s.dd_target > CONVERGED_CUTTING["dd_target"]:
        differs.append(f"dd_target = {s.dd_target:g} > {CONVERGED_CUTTING['dd_target']:g}")
    out = {"step_converged": not differs, "differs_in": differs,
           "reference": dict(CONVERGED_CUTTING),
           "band": band_numerics(g, config.discretisation.order_u)}
    tau = config.material.tau
    if tau > 0.0 and not math.isinf(tau):
        # the viscous tip zone (about v tau long) needs its own resolution: the band measured
        # in the viscous case of Section 5.3
        out["viscous_band"] = {"band_h": g.band_h,
                               **_band_against_reference(g, 0.1, config.discretisation.order_u)}
    if differs:
        key = (g.band_mesh if g.band_h_across is None else None, g.band_h, s.time_scheme, step)
        if key in MEASURED_SPEED_OFFSETS:
            off = MEASURED_SPEED_OFFSETS[key]
            out["speed_offset_measured"] = off
            out["note"] = ("not the converged step control; measured in the elastic case: "
                           + ("the crack does not run" if off is None else
                              f"steady speed {100 * off:+.1f} % from the converged one"))
        else:
            out["speed_offset_measured"] = None
            out["note"] = ("not the converged step control; the offset of these settings has "
                           "not been measured: compare with studies/cutting_convergence.py")
    return out


class CuttingCase:
    """Pre-stretch (Cv = C, t in [-2, -1]), insertion of the cut (Cv frozen, d raised on the
    crack segment, t in [-1, 0]), propagation (all fields evolve, t >= 0) until the tip reaches
    ``a_stop``.  The propagation phase starts the energy ledger afresh.

    In the elastic limit tau = 0 the insertion keeps ``Cv = C``: a frozen ``Cv`` would make the
    specimen respond with the hard modulus during the insertion, and the instantaneous
    relaxation at the start of the propagation would release that energy in a jump that no time
    step resolves."""

    t_start = -2.0

    def __init__(self, config, mesh=None):
        self.config = config
        self.problem = MembraneProblem(config.material, config.geometry,
                                       config.discretisation, config.solver, mesh=mesh)
        self.problem.tip_level = config.loading.tip_level
        g = config.geometry
        self.ubar_pre = g.half_width * (config.loading.lambda_pre - 1.0)
        self.a_stop = config.loading.a_stop if config.loading.a_stop is not None \
            else g.height - 5.0

    def phases(self):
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
                  stop=tip_reached, dt_start=self.config.solver.dt0),
        ]

    def begin_phase(self, index, stepper):
        if index == 2:
            e = self.problem.model.energies_now()
            stepper.ledger.start(e["E_stored"], e["E_frac"])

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
    def propagation_rows(self, history):
        return [r for r in history if r["phase"] == "propagation"]

    def summarize(self, stepper) -> dict:
        cfg = self.config
        rows = self.propagation_rows(stepper.history)
        g = cfg.geometry
        lam = cfg.loading.lambda_pre
        out = {"lambda_pre": lam, "beta": cfg.material.beta, "chi": cfg.material.chi,
               "tau": cfg.material.tau, "band_h": g.band_h, "order_u": cfg.discretisation.order_u,
               "tearing_energy_analytic": measure.tearing_energy_analytic(lam, g.half_width),
               "a_final": rows[-1]["a"] if rows else g.crack_length,
               "t_final": rows[-1]["t"] if rows else 0.0,
               "a_stop": self.a_stop, "numerics": cutting_numerics(cfg)}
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

    def on_step(self, row, stepper, out):
        """Field snapshots when the tip passes one of ``loading.snapshots``."""
        if out is None or row["phase"] != "propagation" or len(stepper.history) < 2:
            return
        a_old = stepper.history[-2]["a"] if stepper.history[-2]["phase"] == "propagation" \
            else self.config.geometry.crack_length
        for level in self.config.loading.snapshots:
            if a_old < level <= row["a"]:
                self.snapshot(out / "fields", f"a{level:g}", row)

    def snapshot(self, folder, name, row):
        from .. import fields, plots, results
        p = self.problem
        f = fields.field_functions(p.model, p._u_prev, row["dt"], self.config.loading.lambda_pre)
        fields.write_vtk(p.mesh, f, folder / name)
        data = fields.vertex_values(p.mesh, f)
        buf = __import__("io").BytesIO()
        np.savez_compressed(buf, **data, a=row["a"], t=row["t"])
        results.atomic_write_bytes(folder / f"{name}.npz", buf.getvalue())
        plots.membrane_fields(data, row["a"], self.config.geometry.half_width,
                              folder / f"{name}.png",
                              title=f"a = {row['a']:.2f}, t = {row['t']:.3f}")

    def write_outputs(self, stepper, out):
        pass


# ---------------------------------------------------------------------------------------------
# pre-notched stretching (Section 5.3)
# ---------------------------------------------------------------------------------------------
#: Mesh sequence of the pre-notched runs, measured on the reduced specimen (half width 20,
#: height 30, a0 = 5; its peak at band h 0.25, lambdadot 0.1 is the full-size one to 0.3 %),
#: tau = 100, beta = 5, chi = 15, P1, default step control (halving the step moves every
#: value by < 0.3 %): band_h -> (onset stretch, peak stress, peak stretch), per lambdadot.
PRENOTCHED_MESH_SEQUENCE = {
    0.1: {0.25: (1.3230, 6.1782, 1.5114), 0.177: (1.2730, 6.0630, 1.4984),
          0.125: (1.2530, 5.8457, 1.4781), 0.088: (1.2330, 5.7611, 1.4710)},
    0.004: {0.25: (1.4293, 3.9429, 1.5593), 0.125: (1.2993, 3.8921, 1.5393)},
}


def prenotched_numerics(config) -> dict:
    """How far a pre-notched run's measured quantities are, at its band size, from those at
    the finest band of :data:`PRENOTCHED_MESH_SEQUENCE` (``None`` where not measured)."""
    h = config.geometry.band_h
    offsets = {}
    measured = config.discretisation.order_u == 1 and config.geometry.band_mesh == "free"
    for rate, seq in PRENOTCHED_MESH_SEQUENCE.items() if measured else ():
        finest = min(seq)
        if h in seq:
            offsets[f"lambdadot={rate:g}"] = {
                "reference_band_h": finest,
                **{k: seq[h][i] / seq[finest][i] - 1.0
                   for i, k in enumerate(("onset_stretch", "peak_stress", "peak_stretch"))}}
    out = {"band_h": h, "mesh_offsets_measured": offsets or None}
    if offsets:
        worst = max(abs(o["peak_stress"]) for o in offsets.values())
        out["note"] = (f"band h {h:g}: peak stress {100 * worst:.1f} % or less above that at the "
                       f"finest band measured (tau = 100, reduced specimen), which still falls "
                       f"with refinement; onset and peak stretch per rate in "
                       f"mesh_offsets_measured")
    else:
        out["note"] = (f"{config.geometry.band_mesh} band h {h:g}, order_u "
                       f"{config.discretisation.order_u}: not in the measured mesh sequence "
                       f"(netgen's bands, P1; "
                       f"ngvpf.problems.membrane.PRENOTCHED_MESH_SEQUENCE)")
    return out


class PrenotchedCase:
    """The pre-notched half specimen (``d = 1`` on the crack segment from the start, ``Cv = I``)
    stretched at ``lambda = 1 + lambdadot t`` until the nominal stress has fallen to
    ``stop_ratio`` of its peak.

    Damage onset: the first step with ``d > onset_level`` at a vertex more than
    ``onset_margin`` above the pre-crack tip (the prescribed crack grows an AT1 halo of width
    1/2 by itself, whatever the load).  The state at the peak of the stress is kept for the
    stress profiles ahead of the tip (Fig. 19).
    """

    t_start = 0.0

    def __init__(self, config, mesh=None):
        self.config = config
        ld, g = config.loading, config.geometry
        self.problem = p = MembraneProblem(config.material, g, config.discretisation,
                                           config.solver, mesh=mesh)
        p.tip_level = ld.tip_level
        m = p.model
        p.set_d_boundary(1.0)
        m.d_n.vec.data = m.d.vec
        m.d_prev.data = m.d.vec
        xy = np.array([v.point for v in p.mesh.vertices])
        self.ahead = np.flatnonzero(xy[:, 1] > g.crack_length + ld.onset_margin)
        self.peak = None          # (stress, row, field arrays) at the largest stress so far

    def phases(self):
        from ..stepper import Phase
        ld, W = self.config.loading, self.config.geometry.half_width

        def past_peak(row, st):
            peak = max(h["stress"] for h in st.history)
            return row["d_ahead"] > ld.onset_level and row["stress"] <= ld.stop_ratio * peak

        return [Phase("stretch", "evolve", t_end=(ld.lambda_max - 1.0) / ld.lambdadot,
                      load=lambda t: W * ld.lambdadot * t, d_boundary=lambda t: 1.0,
                      dt_limit=lambda t: ld.dlam_max / ld.lambdadot, stop=past_peak)]

    def begin_phase(self, index, stepper):
        e = self.problem.model.energies_now()
        stepper.ledger.start(e["E_stored"], e["E_frac"])

    def measure_extra(self) -> dict:
        d = self.problem.model.d.vec.FV().NumPy()
        return {"d_ahead": float(np.max(d[self.ahead])) if self.ahead.size else 0.0}

    def state(self):
        return {"peak": self.peak}

    def set_state(self, state):
        self.peak = state["peak"]

    def on_step(self, row, stepper, out):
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
               "tau": cfg.material.tau, "band_h": cfg.geometry.band_h,
               "numerics": prenotched_numerics(cfg)}
        led = stepper.ledger
        out["energy_balance_error"] = abs(led.residual) / max(abs(led.W_ext), 1e-300)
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

    def peak_profiles(self, n=201):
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

    def write_outputs(self, stepper, out):
        from .. import results
        h = stepper.history
        results.write_columns(out / "stress_stretch.csv", stretch=[r["stretch"] for r in h],
                              stress=[r["stress"] for r in h], a=[r["a"] for r in h])
        prof = self.peak_profiles()
        if prof is not None:
            results.write_columns(out / "peak_profiles.csv", y=prof["y"], s=prof["s"],
                                  P=prof["P"], P_eq=prof["P_eq"], P_neq=prof["P_neq"])
