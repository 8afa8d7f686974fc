"""The membrane: pure-shear pre-stretch, tip measurement, and a reduced cutting run."""
import math

import numpy as np
import pytest

from ngvpf import measure
from ngvpf.params import CuttingLoading, CuttingRun, Material, MembraneGeometry, ParameterError
from ngvpf.studies import cutting


def test_tip_position_interpolates_the_level():
    y = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    d = np.array([1.0, 1.0, 0.8, 0.2, 0.0])
    assert measure.tip_position(y, d, 0.5) == pytest.approx(2.5)
    assert measure.tip_position(y, np.zeros(5), 0.5) == 0.0
    assert measure.tip_position(y, np.ones(5), 0.5) == 4.0


def test_steady_window_finds_the_constant_speed_phase():
    """Synthetic history: acceleration to a = 30, constant speed 4 up to a = 80, then faster."""
    t = np.linspace(0, 40, 4001)
    a = np.empty_like(t)
    a1, v = 30.0, 4.0
    t1 = 10.0
    for i, ti in enumerate(t):
        if ti < t1:
            a[i] = 10 + (a1 - 10) * (ti / t1) ** 2       # accelerating (speed -> 4 at t1)
        else:
            a[i] = a1 + v * (ti - t1) + (0.2 * max(0.0, ti - 22.5) ** 2)
    a = a[a <= 95]
    t = t[: len(a)]
    w = measure.steady_window(t, a)
    assert w["speed"] == pytest.approx(4.0, rel=5e-3)
    assert 25 <= w["a_start"] <= 36 and 70 <= w["a_end"] <= 85


def test_speed_over_a_window():
    t = np.linspace(0.0, 10.0, 101)
    a = 5.0 + 2.0 * t + 0.3 * np.sin(7.0 * t) * (t > 6.0)   # constant speed 2 up to t = 6
    assert measure.speed_over(t, a, 7.0, 15.0) == pytest.approx(2.0, rel=1e-12)
    assert math.isnan(measure.speed_over(t, a, 7.0, 40.0))      # never reached


def test_richardson_recovers_a_known_limit():
    h = [0.25, 0.25 / 2 ** 0.5, 0.125]
    for p in (1.0, 2.0):
        q = [6.1 - 3.0 * hi ** p for hi in h]
        r = measure.richardson(h, q)
        assert r["limit"] == pytest.approx(6.1, rel=1e-12)
        assert r["order"] == pytest.approx(p, rel=1e-12)
        assert r["finest_error"] == pytest.approx(q[-1] / 6.1 - 1.0, rel=1e-12)
    with pytest.raises(ValueError, match="not monotone"):
        measure.richardson(h, [4.3, 4.5, 4.4])
    with pytest.raises(ValueError, match="does not converge"):
        measure.richardson(h, [4.0, 4.1, 4.3])
    with pytest.raises(ValueError, match="constant ratio"):
        measure.richardson([0.25, 0.2, 0.1], [1.0, 2.0, 2.5])
    # a longer sequence: extrapolated from its finest three, bounded below where it rises
    h4 = [0.5 / 2 ** (k / 2) for k in range(4)]
    s = measure.sequence_limit(h4, [6.1 - 3.0 * hi ** 2 for hi in h4])
    assert s["limit"] == pytest.approx(6.1, rel=1e-12) and s["rising"]
    assert s["lower_estimate"] == pytest.approx(6.1 - 3.0 * h4[-1] ** 2, rel=1e-12)
    s = measure.sequence_limit(h4, [4.0, 4.1, 4.2, 4.4])
    assert s["limit"] is None and "does not converge" in s["why"] and s["lower_estimate"] == 4.4
    s = measure.sequence_limit(h4, [4.0, 4.3, 4.2, 4.25])
    assert not s["rising"] and s["lower_estimate"] is None


def test_linear_limit_separates_the_two_sizes():
    """q = q0 + A hx + B hy is recovered exactly from four rectangles; squares alone, or
    two runs, are refused; a measured point off the plane shows in the residuals."""
    from ngvpf.measure import linear_limit
    hx = [0.25, 0.125, 0.0625, 0.125]
    hy = [0.25, 0.125, 0.25, 0.0625]
    q = [5.5 - 13.0 * x + 10.0 * y for x, y in zip(hx, hy)]
    fit = linear_limit(hx, hy, q)
    assert fit["limit"] == pytest.approx(5.5, abs=1e-12)
    assert (fit["A"], fit["B"]) == pytest.approx((-13.0, 10.0), abs=1e-10)
    assert fit["max_residual"] < 1e-12
    # each three of the four determine the plane: leaving one out changes nothing here
    assert fit["loo_limits"] == pytest.approx([5.5] * 4, abs=1e-10)
    # the refits do not leave out in turn themselves (a recursion of n! fits)
    assert "loo_limits" not in linear_limit(hx, hy, q, leave_one_out=False)
    with pytest.raises(ValueError, match="do not determine"):
        linear_limit([0.25, 0.177, 0.125], [0.25, 0.177, 0.125], [4.6, 4.9, 5.0])
    with pytest.raises(ValueError, match="do not determine"):
        linear_limit(hx[:2], hy[:2], q[:2])
    # the cells of structured "squares" (0.177, 0.125, 0.088) are a few per cent off square:
    # a plane through them alone is determined only by that noise, and is refused too
    with pytest.raises(ValueError, match="spanning a factor 1.25"):
        linear_limit([0.1667, 0.125, 0.0870], [0.1768, 0.125, 0.0880], [2.46, 2.48, 2.50])
    q[1] += 0.1
    fit = linear_limit(hx, hy, q)
    assert fit["max_residual"] > 0.01
    # left out, the perturbed run leaves the exact plane
    assert fit["loo_limits"][1] == pytest.approx(5.5, abs=1e-10)
    assert all(abs(v - 5.5) > 1e-3 for i, v in enumerate(fit["loo_limits"]) if i != 1)


def test_tearing_energy_analytic():
    # eq. (25) for the half domain (b/2 = 40): 20 (l^2 + l^-2 - 2); lambda = 2 -> 45
    assert measure.tearing_energy_analytic(2.0, 40.0) == pytest.approx(45.0)

def test_release_drift_sees_a_wake_still_recovering():
    """``F(a)`` whose release rate ``-dF/da = G - c exp(-(a - 10)/L)`` approaches ``G`` over
    the recovery length ``L``: the drift over [30, 80] is the difference of the two halves'
    mean rates; a linear ``F`` (steady release) has none."""
    a = np.linspace(10, 90, 801)
    G, c, L = 142.0, 116.0, 22.0
    F = 5000.0 - G * a - c * L * np.exp(-(a - 10) / L)
    g1, g2, drift = measure.release_drift(a, F, 30.0, 80.0)
    mean = lambda lo, hi: G - c * L * (np.exp(-(lo - 10) / L) - np.exp(-(hi - 10) / L)) / (hi - lo)
    # a least-squares slope of a smooth convex curve: its mean rate to well within 1 %
    assert g1 == pytest.approx(mean(30, 55), rel=1e-2)
    assert g2 == pytest.approx(mean(55, 80), rel=1e-2)
    assert drift == pytest.approx((g2 - g1) / measure.rate_per_length(a, -F, 30, 80), rel=1e-12)
    assert drift > 0.08                     # the (5, 1, lambda 3) cutting run has 0.11
    g1, g2, drift = measure.release_drift(a, 5000.0 - G * a, 30.0, 80.0)
    assert g1 == pytest.approx(G) and g2 == pytest.approx(G) and abs(drift) < 1e-12



def test_cutting_input_checks():
    with pytest.raises(ParameterError, match=r"loading.lambda_pre = 0.9 is out of range"):
        CuttingLoading(lambda_pre=0.9)
    with pytest.raises(ParameterError, match=r"stores psi_pre = .* >= 3 chi/4"):
        CuttingRun(material=Material(chi=2.0), loading=CuttingLoading(lambda_pre=3.0))
    with pytest.raises(ParameterError,
                       match=r"geometry.crack_length = 120.0 is out of range"):
        MembraneGeometry(crack_length=120.0)
    with pytest.raises(ParameterError, match=r"geometry.band_h = 0.6 is out of range"):
        MembraneGeometry(band_h=0.6)
    with pytest.warns(UserWarning, match=r"band_h = 0.4 is coarser than l_f/4"):
        MembraneGeometry(band_h=0.4)
    # the refined band must hold the half damage band (the AT1 profile reaches 1/2 l_f)
    with pytest.raises(ParameterError, match=r"geometry.band_width = 0.3 is out of range"):
        MembraneGeometry(band_width=0.3)
    with pytest.raises(ParameterError, match=r"geometry.band_mesh = 'grid' is not one of"):
        MembraneGeometry(band_mesh="grid")
    with pytest.raises(ParameterError,
                       match=r"band_h_across = 0.1 needs geometry.band_mesh = 'structured'"):
        MembraneGeometry(band_h_across=0.1)
    with pytest.raises(ParameterError,
                       match=r"geometry.band_h_across = 0.6 is out of range"):
        MembraneGeometry(band_mesh="structured", band_h_across=0.6)
    with pytest.warns(UserWarning, match=r"band_h_across = 0.4 is coarser than l_f/4"):
        MembraneGeometry(band_mesh="structured", band_h_across=0.4)


@pytest.mark.parametrize("band_h, diagonal, across", [(0.25, "rising", None),
                                                      (0.177, "falling", None),
                                                      (0.25, "alternating", None),
                                                      (0.25, "alternating", 0.1)])
def test_structured_band_mesh(band_h, diagonal, across, tmp_path, monkeypatch):
    """The structured band: the band nodes form the grid of ``structured_band_nodes`` (rows at
    the crack tip, columns ``band_h_across`` wide), every band element is a right triangle of
    the grid with positive area, the band and netgen's part join conformingly (Euler
    characteristic 1, P1 reproduces a linear field), and the boundaries have their lengths."""
    import ngsolve as ngs

    from ngvpf.geometry import membrane_mesh, structured_band_nodes
    monkeypatch.setenv("NGVPF_MESH_CACHE", str(tmp_path))
    g = MembraneGeometry(half_width=20.0, height=30.0, crack_length=5.0, band_width=1.5,
                         coarse_h=3.0, band_h=band_h, band_mesh="structured",
                         band_diagonal=diagonal, band_h_across=across)
    mesh = membrane_mesh(g)
    xs, ys = structured_band_nodes(g)
    assert np.diff(xs).max() <= (across or band_h) + 1e-12
    assert np.diff(ys).max() <= band_h + 1e-12
    # 1.5 / 0.1: 15 columns, not the 6 of squares
    assert len(xs) - 1 == (15 if across else int(np.ceil(1.5 / band_h - 1e-9)))
    assert 5.0 in ys
    xy = np.array([v.point for v in mesh.vertices])
    band = xy[xy[:, 0] > xs[0] - 1e-9]
    grid = {(round(x, 9), round(y, 9)) for x in xs for y in ys}
    assert {(round(x, 9), round(y, 9)) for x, y in band} == grid and len(band) == len(grid)
    n_band = 0
    for el in mesh.Elements(ngs.VOL):
        p = xy[[v.nr for v in el.vertices]]
        area = 0.5 * ((p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1])
                      - (p[2, 0] - p[0, 0]) * (p[1, 1] - p[0, 1]))
        assert area != 0.0
        if p[:, 0].min() > xs[0] - 1e-9:
            n_band += 1
            dx, dy = np.ptp(p[:, 0]), np.ptp(p[:, 1])
            assert dx == pytest.approx(xs[1] - xs[0], rel=1e-9)
            assert np.isclose(dy, np.diff(ys), rtol=1e-9).any()
            assert abs(area) == pytest.approx(0.5 * dx * dy, rel=1e-9)
            # the hypotenuse: rising (slope +1 in cell units) or falling
            right = [k for k in range(3) if sum(np.isclose(p[k], p[m]).any() for m in range(3)
                                                if m != k) == 2]
            assert len(right) == 1
            q = np.delete(p, right[0], axis=0)
            rising = (q[1, 0] - q[0, 0]) * (q[1, 1] - q[0, 1]) > 0
            if diagonal == "alternating":      # checkerboard of the cell indices
                j = int(round((p[:, 0].min() - xs[0]) / dx))
                r = int(np.searchsorted(ys, p[:, 1].min() + 1e-9)) - 1
                assert rising == ((j + r) % 2 == 0)
            else:
                assert rising == (diagonal == "rising")
    assert n_band == 2 * (len(xs) - 1) * (len(ys) - 1)
    assert mesh.nv - mesh.nedge + mesh.ne == 1
    length = {b: ngs.Integrate(1.0, mesh, definedon=mesh.Boundaries(b))
              for b in ("clamp", "bottom", "top", "crack", "ligament")}
    assert length == pytest.approx({"clamp": 30.0, "bottom": 20.0, "top": 20.0, "crack": 5.0,
                                    "ligament": 25.0}, rel=1e-12)
    fes = ngs.H1(mesh, order=1, dirichlet="clamp|bottom|top|crack|ligament")
    u, v = fes.TnT()
    a = ngs.BilinearForm(ngs.grad(u) * ngs.grad(v) * ngs.dx).Assemble()
    gf = ngs.GridFunction(fes)
    exact = 0.3 * ngs.x - 0.7 * ngs.y
    gf.Set(exact, ngs.BND)
    r = -(a.mat * gf.vec)
    gf.vec.data += a.mat.Inverse(fes.FreeDofs(), "sparsecholesky") * r
    assert ngs.Integrate((gf - exact) ** 2, mesh) ** 0.5 < 1e-10


def crack_time(history, level):
    rows = [r for r in history if r["phase"] == "propagation"]
    a = np.maximum.accumulate([r["a"] for r in rows])
    return float(np.interp(level, a, [r["t"] for r in rows]))


@pytest.mark.slow
def test_quick_cutting_regression():
    """Reduced cutting run (half width 20, height 30, a0 = 5, netgen's band h = 0.25,
    elastic, chi = 15, lambda_pre = 2, crack stopped at a = 20) at the default step control
    (BDF2, dd 0.1, coupled Newton to 1e-8 |E|, quadratic predictor of d, the local solve at
    the damage front).  The gold values are this configuration's; they lie 2e-7 from the same
    run at the tolerance 1e-12.  The dt -> 0 limit of the time to reach a = 19 is 17.177
    (BDF2 sequence dd = 0.05, 0.025, 0.0125: 17.163, 17.173, 17.176; backward Euler
    extrapolates to 17.178); the default is 0.25 % early.
    """
    from ngvpf.runner import run

    res = run(cutting(beta=5.0, tau=0.0, quick=True), None)
    s, h = res.summary, res.history
    assert s["status"] == "ok" and s["reached_a_stop"]
    t15, t19 = crack_time(h, 15.0), crack_time(h, 19.0)
    # regression: 1e-6 relative covers round-off differences between machines only
    assert t15 == pytest.approx(14.350928, rel=1e-6)
    assert t19 == pytest.approx(17.133930, rel=1e-6)
    # the local solve ran in the propagation steps and never failed
    prop = [r for r in h if r["phase"] == "propagation"]
    assert sum(r["coupled_local_iterations"] for r in prop) > 0.5 * len(prop)
    assert sum(r["coupled_local_failures"] for r in prop) == 0
    # physics: within 0.5 % of the dt -> 0 limit (measured 0.25 %)
    assert t19 == pytest.approx(17.177, rel=5e-3)
    # the stored energy released per unit crack advance over a in [10, 19] is the tearing energy
    # of eq. (25) for this half width (22.5) within 2 % (measured 1.3 % low: the crack is still
    # accelerating in this short specimen, no steady phase)
    rows = [r for r in h if r["phase"] == "propagation" and 10 <= r["a"] <= 19]
    gam = -np.polyfit([r["a"] for r in rows], [r["E_stored"] for r in rows], 1)[0]
    assert gam == pytest.approx(measure.tearing_energy_analytic(2.0, 20.0), rel=2e-2)
    # energy balance over the propagation: below 1 % of the energy released
    assert s["energy_balance_error"] < 0.01


@pytest.mark.slow
def test_near_field_hessian_gives_the_whole_hessians_crack():
    """The reduced viscous cutting run (beta 5, tau 0.1, a = 5 -> 9) with the coupled Hessian
    assembled near the front (the default, ``scheme.hessian_radius``) and whole: the same
    crack to within the Newton tolerance's effect (the time to reach a = 8.5 measured 1.6e-5
    apart, asserted within 1e-4: the tolerance itself moves such times by up to 2.8e-4
    against 1e-10, docs/numerics.md), with whole assemblies in a fraction of the steps
    (measured 18 of 135) and no more Newton iterations than a few per cent (1.00 per step
    both)."""
    from ngvpf.runner import run

    near_cfg = cutting(tau=0.1, quick=True)
    near_cfg = near_cfg.replace(loading=near_cfg.loading.replace(a_stop=9.0))
    assert near_cfg.solver.scheme.hessian_radius > 0
    whole_cfg = near_cfg.replace(solver=near_cfg.solver.replace(
        scheme=near_cfg.solver.scheme.replace(hessian_radius=0.0)))
    near, whole = run(near_cfg, None), run(whole_cfg, None)
    for r in (near, whole):
        assert r.summary["status"] == "ok" and r.summary["reached_a_stop"]
    assert crack_time(near.history, 8.5) == pytest.approx(crack_time(whole.history, 8.5),
                                                          rel=1e-4)
    prop = [r for r in near.history if r["phase"] == "propagation"]
    refreshes = sum(r["coupled_refreshes"] for r in prop)
    assert 0 < refreshes < 0.25 * len(prop)
    assert all(r["coupled_refreshes"] == 0 for r in whole.history)
    per_step = [sum(r["newton"] for r in h if r["phase"] == "propagation")
                / sum(1 for r in h if r["phase"] == "propagation")
                for h in (near.history, whole.history)]
    assert per_step[0] < 1.05 * per_step[1]


@pytest.mark.slow
def test_quick_cutting_regression_with_quadratic_displacements():
    """The reduced cutting run of :func:`test_quick_cutting_regression` with displacements of
    order 2 on the same band runs to its end, with the crack's lips open where it is broken
    (the default for order 2, ``discretisation.crack_lips``).  The gold values are this
    configuration's.  Its crack is faster than bonded P1's on the same band: over a in [15,
    19] by 1.42 times here, asserted in [1.3, 1.55]."""
    from ngvpf.runner import run

    cfg = cutting(beta=5.0, tau=0.0, quick=True, order=2)
    assert cfg.discretisation.lips == "open"
    res = run(cfg, None)
    s, h = res.summary, res.history
    assert s["status"] == "ok" and s["reached_a_stop"]
    t15, t19 = crack_time(h, 15.0), crack_time(h, 19.0)
    # regression: the steps cut at the tip (a few per run) follow the iterate at the Newton
    # tolerance, and runs whose solves agree to it differ by up to 2.8e-4 (t19, measured: one
    # or two threads, the Hessian whole or near the front); 1e-3 leaves room for that and
    # is still 400 times below what the open lips change
    assert t15 == pytest.approx(6.840731, rel=1e-3)
    assert t19 == pytest.approx(8.806609, rel=1e-3)
    assert 1.3 < (17.133930 - 14.350928) / (t19 - t15) < 1.55
    # Gamma of eq. (25) (22.5) within 3 % (measured 1.3 % low: the crack still accelerates
    # in this short specimen)
    rows = [r for r in h if r["phase"] == "propagation" and 10 <= r["a"] <= 19]
    gam = -np.polyfit([r["a"] for r in rows], [r["E_stored"] for r in rows], 1)[0]
    assert gam == pytest.approx(measure.tearing_energy_analytic(2.0, 20.0), rel=3e-2)
    # the balance closes to 1 % with the energy the opening lips release booked
    assert s["energy_balance_error"] < 0.01 and s["lips_energy"] > 0.0


@pytest.mark.slow
def test_fixed_step_returns_to_its_dt_after_a_cut(monkeypatch):
    """A fixed-step run (``cutting(dt=...)``, the paper-like discretisation) keeps its
    step: a step that fails is cut, and the following ones grow back to dt.  (With no growth
    after a cut, one failure at the start of propagation kept a paper-like run at dt/32.)
    The first propagation attempt is made to fail on purpose."""
    from ngvpf.runner import run
    from ngvpf.solvers import SolverError
    from ngvpf.stepper import Stepper
    attempt = Stepper._attempt
    failed = []

    def failing_once(self, phase, dt, **kw):
        if phase.name == "propagation" and not failed:
            failed.append(dt)
            raise SolverError("forced failure", "test")
        return attempt(self, phase, dt, **kw)

    monkeypatch.setattr(Stepper, "_attempt", failing_once)
    cfg = cutting(tau=0.0, quick=True, dt=0.04, solver={"scheme": {"time": "euler"}})
    cfg = cfg.replace(loading=cfg.loading.replace(a_stop=5.3))
    rows = [r for r in run(cfg, None, threads=1).history if r["phase"] == "propagation"]
    assert failed == [pytest.approx(0.04)]
    assert rows[0]["cuts"] == 1 and rows[0]["dt"] == pytest.approx(0.02)
    # one more step at the cut size (a cut step does not grow dt), then back to dt for good
    assert rows[1]["dt"] == pytest.approx(0.02)
    assert [r["dt"] for r in rows[2:]] == [pytest.approx(0.04)] * (len(rows) - 2)
    assert len(rows) >= 5


@pytest.mark.parametrize("fallback", [False, True])
def test_a_step_may_snap_only_after_it_was_cut(monkeypatch, fallback):
    """A step whose coupled Hessian is indefinite is cut ``snap_after_cuts`` times (default 2)
    before its solve may leave the point of negative curvature; the energy such a step
    releases, the positive part of its balance residual, is booked as ``D_snap`` and not as an
    error.  The first propagation step is made to fail on negative curvature unless allowed,
    and its allowed solve is reported as having left negative curvature once.  ``fallback``:
    the allowed solve is reported as a coupled solve that left negative curvature, failed and
    was redone by the alternation; the row keeps the count (the work was done), but the step
    is not a snap: nothing is booked as ``D_snap``, the residual stays in the balance."""
    from ngvpf.model import PhaseFieldModel
    from ngvpf.runner import run
    from ngvpf.solvers import SolverError
    step = PhaseFieldModel.staggered_step
    allowed = []

    def indefinite_first(self, dt, damage=True, dt_prev=None, negative_curvature=False):
        if damage and dt_prev is None and len(allowed) < 3:     # the first propagation step
            allowed.append(negative_curvature)
            if not negative_curvature:
                raise SolverError("indefinite coupled Hessian", "test")
            info = step(self, dt, damage, dt_prev, negative_curvature)
            info.coupled_work["negative_curvature"] = 1
            info.coupled_fallback = fallback
            return info
        return step(self, dt, damage, dt_prev, negative_curvature)

    monkeypatch.setattr(PhaseFieldModel, "staggered_step", indefinite_first)
    cfg = cutting(tau=0.0, quick=True)
    cfg = cfg.replace(loading=cfg.loading.replace(a_stop=5.2))
    assert cfg.solver.steps.snap_after_cuts == 2
    res = run(cfg, None, threads=1)
    hist = res.history
    k = next(i for i, r in enumerate(hist) if r["phase"] == "propagation")
    first, before = hist[k], hist[k - 1]
    assert allowed == [False, False, True]
    assert first["cuts"] == 2 and first["coupled_negative_curvature"] == 1
    assert all(r["coupled_negative_curvature"] == 0 for r in hist[k + 1:])
    # the ledger restarts with the propagation phase (from the state of the row before): the
    # step's residual goes to D_snap if positive, to the balance if not
    residual = first["W_ext"] - (first["E_stored"] - before["E_stored"]) - first["W_frac"] \
        - first["D_v"] - first["D_d"]
    assert first["coupled_fallback"] == int(fallback)
    if fallback:
        assert first["D_snap"] == 0.0
        assert first["balance"] == pytest.approx(residual, abs=1e-12)
        assert res.summary["snap_energy"] == 0.0 and res.summary["snap_steps"] == 0
        return
    assert residual > 0.0        # (else the snap's booking below would not be seen)
    assert first["D_snap"] == pytest.approx(max(residual, 0.0), abs=1e-12)
    assert first["balance"] == pytest.approx(min(residual, 0.0), abs=1e-12)
    assert all(r["D_snap"] == first["D_snap"] for r in hist[k + 1:])
    assert res.summary["snap_energy"] == first["D_snap"] and res.summary["snap_steps"] == 1


@pytest.mark.slow
def test_an_arrested_crack_ends_the_run():
    """Below the propagation threshold (quick specimen, lambda_pre = 1.3: Gamma = 2.8 against
    a fracture energy of about 13 per unit length in the half domain) the crack does not run:
    the run ends once the tip has moved less than ``arrest_length`` over ``arrest_time``,
    well before ``t_max``, with ``arrested`` and a zero steady speed in its summary."""
    from ngvpf.runner import run
    cfg = cutting(lambda_pre=1.3, tau=0.0, quick=True)
    cfg = cfg.replace(loading=cfg.loading.replace(arrest_time=4.0))
    s = run(cfg, None, threads=1).summary
    assert s["status"] == "ok" and s["arrested"] and not s["reached_a_stop"]
    assert s["steady_speed"] == 0.0
    assert 4.0 <= s["t_final"] < 4.5            # dt_max = 0.2: within one step of the window
    assert s["a_final"] < cfg.geometry.crack_length + 0.5
    with pytest.raises(ParameterError, match="arrest_time"):
        CuttingLoading(arrest_time=0.0)
