"""The coupled projected Newton solver (ngvpf.solvers.ProjectedNewton) on a step of crack growth:
its chord steps save assemblies without changing the solution."""
import numpy as np
import pytest

from ngvpf.studies import cutting


def _prestretched(tol, local_radius):
    """The quick cutting specimen pre-stretched to 2.2 with the cut inserted (d = 1 on the
    crack segment), the viscous flow on and a step of dt = 0.05 prepared; the coupled stopping
    tolerance ``tol``.  Returns the problem, its model and the load."""
    from ngvpf.problems.membrane import MembraneProblem

    cfg = cutting(tau=0.0, quick=True, solver={"tolerances": {"newton_tol": tol},
                                               "scheme": {"local_radius": local_radius}})
    p = MembraneProblem(cfg.material, cfg.geometry, cfg.discretisation, cfg.solver)
    ubar = cfg.geometry.half_width * (2.2 - 1.0)
    p.set_load(ubar)
    p.set_d_boundary(1.0)
    p.model.set_viscous_mode("evolve", 0.05)
    p.model.prepare_step(0.05)
    return p, p.model, ubar


def _one_step(chord_steps, pattern_rings=3, steps=1, maxit=None, trace=False, tol=1e-10,
              qp_warm=True):
    """The quick cutting specimen pre-stretched to 2.2 with the cut inserted (d = 1 on the crack
    segment, Cv = C), then one damage step of dt = 0.05 from d = 0 elsewhere: damage starts at
    the tip (max d 0.03), the active set changes, Newton needs three iterations without
    chords.  ``tol``: the coupled stopping tolerance (1e-10: at the cutting runs' 1e-8 this
    step takes one or two iterations, too few to show what the tests here measure)."""
    # the global solver alone (no local solve first, which would take its iterations)
    p, m, _ = _prestretched(tol, local_radius=0.0)
    c = m.coupled.newton
    c.chord_steps = chord_steps
    c.pattern_rings = pattern_rings
    c.trace = [] if trace else None
    c.qp_warm = qp_warm
    if maxit is not None:                   # Newton iterations of both the coupled solver and
        c.maxit = m.newton.maxit = maxit    # the staggered fallback's u solve
    info = m.staggered_step(0.05)
    for _ in range(steps - 1):              # more steps: the damaged zone and the active set grow
        m.accept()
        m.prepare_step(0.05, 0.05)
        info = m.staggered_step(0.05)
    return m, c, info


def _energy_distance2(c, x):
    """``|x - x_c|_K^2 / max(|E|, 1)``: the squared distance of ``x`` from the solver ``c``'s
    iterate in the energy norm of the Hessian there, relative as the stopping test is."""
    import ngsolve as ngs
    xc = c.gfx.vec
    v = xc.CreateVector()
    v.data = x - xc
    c.form.AssembleLinearization(xc)
    w = v.CreateVector()
    w.data = c.form.mat * v
    return ngs.InnerProduct(v, w) / max(abs(c.form.Energy(xc)), 1.0)


def test_chord_steps_save_assemblies_not_accuracy():
    m0, c0, i0 = _one_step(0)
    m3, c3, i3 = _one_step(3)
    assert c0.chords == 0 and c3.chords > 0
    assert i3.newton < i0.newton                  # assemblies of the Hessian
    # both stop at a squared Newton decrement below newton_tol * max(|E|, 1), which is the
    # squared error in the energy norm near the solution: the two are within 2 sqrt(tol |E|)
    # of each other in that norm (measured: 1.4e-13 |E| against the bound 4e-10 |E|; the run
    # with chords stopped at a decrement of 1.4e-13 |E|, the one without at 3e-18 |E|)
    assert _energy_distance2(c0, c3.gfx.vec) <= 4 * c0.tol
    # in the max norm (measured: 1.4e-6 in d, 9e-6 in u, for a step that moves d by 0.03 and u
    # by ~1; with tol 1e-14, 2e-8 and 1e-7): well above that and far below the change
    dd = np.max(np.abs(m0.d.vec.FV().NumPy() - m3.d.vec.FV().NumPy()))
    du = np.max(np.abs(m0.u.vec.FV().NumPy() - m3.u.vec.FV().NumPy()))
    assert dd < 1e-5 and du < 1e-4
    assert np.max(m3.d.vec.FV().NumPy()[m3.free_d]) > 0.01     # the step did grow damage


def test_stopping_test_bounds_the_error_in_the_energy_norm():
    """The coupled solve stops when the squared Newton decrement ``r . K^-1 r`` at the iterate is
    below ``tol * max(|E|, 1)``; near the solution that is ``|x - x*|_K^2``.  Four steps solved
    at tol 1e-8 (the cutting runs') and at 1e-16 (x* to round-off; 1e-10 gives
    x* to round-off on this coarse specimen, where Newton converges quadratically): the
    difference in the energy norm of the Hessian at x* is within the bound (measured 0.89 of
    it; the factor 2 covers the higher-order terms of the decrement as an error estimate), and
    the looser test saves an iteration.  Fails if the stopping test measured something else
    (e.g. the decrement of the step taken, not at the point returned) or the tolerance were
    not passed on."""
    m1, c1, i1 = _one_step(0, steps=4, tol=1e-8)
    m0, c0, i0 = _one_step(0, steps=4, tol=1e-16)
    assert c1.tol == 1e-8 and c0.tol == 1e-16
    assert i1.newton < i0.newton
    err2 = _energy_distance2(c0, c1.gfx.vec)
    assert 1e-12 < err2 <= 2e-8          # not the same point, and within the bound
    # the damage of the step (max d 0.45 after four steps) differs by 2e-4 at 1e-8 (by 1e-16
    # at 1e-10)
    d0, d1 = m0.d.vec.FV().NumPy(), m1.d.vec.FV().NumPy()
    assert np.max(d0[m0.free_d]) > 0.4
    assert np.max(np.abs(d1 - d0)) < 1e-3


def test_one_gradient_per_iteration(monkeypatch):
    """The gradient at the end of an iteration is the one the next iteration starts from: each
    Newton iteration evaluates it once (plus the start point), not twice."""
    from ngvpf.forms import SplitEnergyForm

    calls = {"apply": 0}
    original = SplitEnergyForm.Apply

    def counting(self, x, r):
        calls["apply"] += 1
        return original(self, x, r)

    monkeypatch.setattr(SplitEnergyForm, "Apply", counting)
    m, c, info = _one_step(0)
    assert info.newton >= 3                      # the step needs several iterations
    # (two per iteration before: 6 for these three iterations)
    assert calls["apply"] <= info.newton + 1


def test_quadratic_regime_takes_the_full_step_without_the_energy(monkeypatch):
    """A full step whose predicted decrease is below ``quadratic_below * max(|E|, 1)`` is taken
    without integrating the energy at the trial point (:class:`ProjectedNewton`).  Two steps,
    three iterations each, the third with a decrement of 5e-10 and 1.8e-9 |E|: with the
    regime at 1e-8 those two trial energies are not integrated, with it off (0) they are, and
    the iterates are the same (the full step is accepted either way).  (The last correction
    at convergence, which the regime also governs, is switched off in both: see the next
    test.)"""
    import ngvpf.solvers as S
    from ngvpf.forms import SplitEnergyForm

    calls = {"energy": 0}
    energy, init = SplitEnergyForm.Energy, S.ProjectedNewton.__init__

    def counting(self, x):
        calls["energy"] += 1
        return energy(self, x)

    monkeypatch.setattr(SplitEnergyForm, "Energy", counting)
    monkeypatch.setattr(S.ProjectedNewton, "_last_correction", lambda self, *a: None)
    runs = {}
    for qb in (0.0, 1e-8):
        def with_regime(self, *a, _qb=qb, **k):
            init(self, *a, **k)
            self.quadratic_below = _qb
        monkeypatch.setattr(S.ProjectedNewton, "__init__", with_regime)
        calls["energy"] = 0
        m, c, info = _one_step(0, steps=2, trace=True)
        small = sum(t["decrement"] <= 1e-8 and t["step"] == 1.0 for t in c.trace)
        runs[qb] = (calls["energy"], small, m.d.vec.FV().NumPy().copy(),
                    m.u.vec.FV().NumPy().copy())
    assert runs[0.0][1] == runs[1e-8][1] == 2
    assert runs[0.0][0] - runs[1e-8][0] == 2
    for k in (2, 3):
        assert np.max(np.abs(runs[0.0][k] - runs[1e-8][k])) <= 1e-12 * np.max(
            np.abs(runs[0.0][k]))


def test_last_correction_at_convergence(monkeypatch):
    """At convergence the step already computed there is taken
    (:meth:`ProjectedNewton._last_correction`).  Two steps at the cutting runs' tolerance
    1e-8, against the same steps at 1e-14: the squared distance in the energy norm
    (relative to |E|) is 9e-13 with the correction and 2e-9 without (measured), the largest
    difference in d 2e-6 against 1.4e-4.  Asserted with a factor 10 of room on the measured
    figures, and the plain result must stay inside the stopping test's bound 4 tol."""
    import ngvpf.solvers as S

    mr, cr, _ = _one_step(0, tol=1e-14, steps=2)
    m1, c1, _ = _one_step(0, tol=1e-8, steps=2)
    dist1 = _energy_distance2(cr, c1.gfx.vec)
    dd1 = np.max(np.abs(m1.d.vec.FV().NumPy() - mr.d.vec.FV().NumPy()))
    monkeypatch.setattr(S.ProjectedNewton, "_last_correction", lambda self, *a: None)
    m0, c0, _ = _one_step(0, tol=1e-8, steps=2)
    dist0 = _energy_distance2(cr, c0.gfx.vec)
    dd0 = np.max(np.abs(m0.d.vec.FV().NumPy() - mr.d.vec.FV().NumPy()))
    assert dist0 <= 4e-8 and dd0 > 1e-5                  # the plain result: within tolerance
    assert dist1 <= 1e-11 and dist1 < 1e-2 * dist0
    assert dd1 < 2e-5 and dd1 < 0.1 * dd0


def test_fixed_pattern_inverse_is_the_masked_inverse():
    """ProjectedNewton.inverse_on factorises a fixed pattern (free u-dofs and the live d-dofs) and
    eliminates the live d-dofs that the active set fixes: its result must be the inverse of the
    Hessian on the free dofs of the mask, whatever the mask, and the symbolic analysis must be
    redone only when a free d-dof leaves the live set."""
    import ngsolve as ngs

    m, c, _ = _one_step(3, steps=6)
    n_u, sl = c.offset, slice(c.offset, c.offset + c.n_d)
    d = m.d.vec.FV().NumPy()
    grown = np.flatnonzero(c.free[sl] & (d > 1e-8))           # damage grew at these dofs
    assert grown.size > 5
    r = c.gfx.vec.CreateVector()
    r.FV().NumPy()[:] = np.random.default_rng(0).standard_normal(r.size)
    got, ref = r.CreateVector(), r.CreateVector()

    def masked(free_d):
        mask = c.free.copy()
        mask[sl] = False
        mask[n_u + free_d] = True
        return mask

    c._inv = None                                               # start a new pattern
    before = c.symbolic
    masks = [masked(grown), masked(grown[::2]), masked(grown[1:]), masked(grown[:0])]
    for mask in masks:
        got.data = c.inverse_on(mask) * r
        ref.data = c.form.mat.Inverse(ngs.BitArray(mask), inverse="sparsecholesky") * r
        g, e = got.FV().NumPy(), ref.FV().NumPy()
        # the same factorisation up to the ordering: agreement to round-off (measured 1e-13
        # relative); 1e-9 leaves room for the conditioning of the damaged elements
        assert np.max(np.abs(g - e)) <= 1e-9 * np.max(np.abs(e))
        assert np.all(g[~mask] == 0.0)
    assert c.symbolic == before + 1                   # all four inside the first live set
    outside = np.setdiff1d(np.flatnonzero(c.free[sl]), np.flatnonzero(c._live))[:1]
    got.data = c.inverse_on(masked(np.concatenate([grown, outside]))) * r
    assert c.symbolic == before + 2                   # a free d-dof outside: new analysis


def test_small_systems_inverse_is_the_masked_inverse():
    """With ``small_systems`` (the local solve's) the inverse on a mask comes from SuperLU on
    the extracted submatrix: the same as NGSolve's sparse Cholesky on the mask, zero off it."""
    import ngsolve as ngs

    m, c, _ = _one_step(3, steps=3)
    sl = slice(c.offset, c.offset + c.n_d)
    rng = np.random.default_rng(1)
    mask = c.free.copy()
    mask[sl] &= m.d.vec.FV().NumPy() > 1e-8       # the d-dofs where damage grew, and all of u
    mask[: c.offset] &= rng.random(c.offset) < 0.5
    r = c.gfx.vec.CreateVector()
    r.FV().NumPy()[:] = rng.standard_normal(r.size)
    got, ref = r.CreateVector(), r.CreateVector()
    c.small_systems = True
    got.data = c.inverse_on(mask) * r
    ref.data = c.form.mat.Inverse(ngs.BitArray(mask), inverse="sparsecholesky") * r
    g, e = got.FV().NumPy(), ref.FV().NumPy()
    # LU against Cholesky: round-off (1e-9 as in the test above)
    assert np.max(np.abs(g - e)) <= 1e-9 * np.max(np.abs(e))
    assert np.all(g[~mask] == 0.0) and np.any(g[mask] != 0.0)


def test_factorisation_on_a_fixed_pattern_changes_no_result():
    """The same step with the factorisation following the active set (pattern_rings 0, a new
    analysis at every change) and on the fixed pattern: the same iterates up to round-off,
    with fewer analyses."""
    m0, c0, i0 = _one_step(3, pattern_rings=0, steps=6)
    m3, c3, i3 = _one_step(3, steps=6)
    assert c3.symbolic < c0.symbolic
    assert i0.newton == i3.newton
    # round-off of two orderings through a few Newton iterations (measured 1e-12)
    for a, b in ((m0.d, m3.d), (m0.u, m3.u)):
        x, y = a.vec.FV().NumPy(), b.vec.FV().NumPy()
        assert np.max(np.abs(x - y)) <= 1e-8 * max(np.max(np.abs(y)), 1.0)


def test_quadratic_model_starts_from_the_last_active_set(monkeypatch):
    """From the second Newton iteration on, the active set of the step's quadratic model
    starts from the previous iteration's final one (:meth:`ProjectedNewton._qp_step`, measured
    on the viscous band h 0.125: 7.8 -> 6.9 factorisations per step, the same iterates).  The
    guess passed is that set; a right guess settles in one factorisation, a wrong one (all
    d-dofs free) needs more and gives the same step; warm and cold starts give the same
    result."""
    from ngvpf.solvers import ProjectedNewton

    seen = []
    original = ProjectedNewton._qp_step

    def spying(self, d, rd, lower, upper, step, Ks, guess=None):
        out = original(self, d, rd, lower, upper, step, Ks, guess=guess)
        seen.append((guess, out[0].copy(), out[1].copy()))
        return out

    monkeypatch.setattr(ProjectedNewton, "_qp_step", spying)
    m, c, info = _one_step(0, steps=2)
    assert info.newton >= 2 and seen[0][0] is None
    second = seen[-info.newton:]         # the second step's calls, one per iteration
    assert second[0][0] is None
    for (g, _, _), (_, lo, up) in zip(second[1:], second[:-1]):
        assert np.array_equal(g[0], lo) and np.array_equal(g[1], up)
    # at the solution: the final sets as the guess settle at once; all free takes longer
    x = c.gfx.vec
    c.form.AssembleLinearization(x)
    c.form.Apply(x, c.r)
    sl = slice(c.offset, c.offset + c.n_d)
    d, rd = x.FV().NumPy()[sl].copy(), c.r.FV().NumPy()[sl].copy()
    lower, upper = m.d_n.vec.FV().NumPy().copy(), m.state.upper
    steps = []
    for guess in (second[-1][1:], (np.zeros_like(d, bool), np.zeros_like(d, bool))):
        c._work["factorisations"] = 0
        sv = x.CreateVector()
        lo, up, _ = original(c, d, rd, lower, upper, sv, c._Ks, guess=guess)
        steps.append((c._work["factorisations"], sv.FV().NumPy().copy()))
    assert steps[0][0] == 1 < steps[1][0]
    assert np.max(np.abs(steps[0][1] - steps[1][1])) <= 1e-10 * max(np.max(np.abs(x)), 1.0)
    monkeypatch.setattr(ProjectedNewton, "_qp_step", original)
    mc, cc, ic = _one_step(0, steps=2, qp_warm=False)
    assert ic.newton == info.newton
    assert np.max(np.abs(mc.d.vec.FV().NumPy() - m.d.vec.FV().NumPy())) <= 1e-12


def test_work_of_a_coupled_step_is_counted(monkeypatch):
    """The step's work counts (history columns ``coupled_*``) are the solver's real calls: one
    factorisation per call of the inverse (at least one per Newton iteration, more where the
    active set of the step's quadratic model is iterated), and the chord steps taken."""
    from ngvpf.solvers import ProjectedNewton

    calls = {"inverse": 0}
    original = ProjectedNewton.inverse_on

    def counting(self, mask):
        calls["inverse"] += 1
        return original(self, mask)

    monkeypatch.setattr(ProjectedNewton, "inverse_on", counting)
    m, c, info = _one_step(3, trace=True)
    work = info.coupled_work
    assert work["factorisations"] == calls["inverse"] >= info.newton >= 2
    assert work["chords"] == c.chords > 0
    assert 0 <= work["short_steps"] <= info.newton and work["halvings"] >= work["short_steps"]
    # the trace: one record per iteration that took a step, with its decrement
    assert [t["iteration"] for t in c.trace] == list(range(1, len(c.trace) + 1))
    assert len(c.trace) in (info.newton - 1, info.newton)
    assert sum(t["step"] < 1.0 for t in c.trace) == work["short_steps"]
    assert all(t["decrement"] > 0 for t in c.trace)


def test_failed_fallback_names_the_coupled_failure():
    """A step whose coupled solve fails is redone by the staggered alternation; if that fails
    too, the error (the history's cut reason) names both failures, not only the last."""
    from ngvpf.solvers import SolverError

    with pytest.raises(SolverError) as err:
        _one_step(0, maxit=1)
    assert err.value.reason == ("Newton did not converge "
                                "(after coupled: coupled Newton did not converge)")
    assert "coupled: 1 iterations" in str(err.value)


def test_a_fallback_keeps_the_failed_coupled_solves_work():
    """A step whose coupled solve fails and which the alternation then solves keeps the failed
    solve's work in its history columns (``StepInfo.coupled_work``), local solve included.
    The second, predicted step of ``_predicted_step`` with a local
    solve first and the global one allowed a single iteration without chords (measured: one
    local iteration, one factorisation, then 6 alternations)."""
    p, m, ubar = _prestretched(1e-10, 1.0)
    m.staggered_step(0.05)
    p.accept()
    p.set_load(ubar, theta=1.0)
    c = m.coupled.newton
    c.maxit, c.chord_steps = 1, 0
    info = m.staggered_step(0.05, dt_prev=0.05)
    assert info.coupled_fallback and info.staggered > 0
    assert info.coupled_work["factorisations"] >= 1
    assert info.coupled_work["local_iterations"] >= 1
    # the rest are the global solve's own counts (the scheme's: the local solve, and the
    # whole assembly of the near-field Hessian at its first solve with a front)
    local = {"local_iterations": info.coupled_work["local_iterations"], "local_failures": 0,
             "refreshes": 1}
    assert info.coupled_work == {**c.work, **local}


@pytest.mark.parametrize("retry_fails", [False, True])
def test_a_retried_near_field_solve_counts_the_work_of_both_attempts(monkeypatch, retry_fails):
    """A coupled solve with the older far field of the near-field Hessian that fails is
    retried with the whole Hessian; the step's history counts the work of both attempts,
    whether the retry converges or the step falls back to the alternation.  (The first
    attempt is a stand-in that records some work and fails; the far field is kept by a
    decision that never refreshes.)"""
    from ngvpf.solvers import SolverError

    p, m, ubar = _prestretched(1e-10, 1.0)
    for k in range(2):                  # the first solve with a front refreshes the far field
        m.staggered_step(0.05, dt_prev=0.05 if k else None)
        p.accept()
        p.set_load(ubar * (1.0 + 0.01 * (k + 1)), theta=1.0)
    scheme, c = m.coupled, m.coupled.newton
    monkeypatch.setattr(scheme, "_near_field", lambda form, change, front: False)
    stand_in = {"factorisations": 3, "halvings": 2, "short_steps": 1, "chords": 0,
                "negative_curvature": 0}
    real, attempts = c.solve, []

    def solve(lower, upper):
        if not attempts or retry_fails:
            c._work = dict(stand_in)
            attempts.append(dict(stand_in))
            raise SolverError("stand-in failure")
        try:
            return real(lower, upper)
        finally:
            attempts.append(c.work)

    monkeypatch.setattr(c, "solve", solve)
    info = m.staggered_step(0.05, dt_prev=0.05)
    assert len(attempts) == 2 and info.coupled_fallback == retry_fails
    for k, v in stand_in.items():
        assert info.coupled_work[k] == v + attempts[1][k]
    assert info.coupled_work["refreshes"] == 1
    assert info.coupled_work["factorisations"] >= 4


def _double_well_solver(negative_curvature):
    """ProjectedNewton on ``E(u, d) = int (u^2 - 1)^2 + (d - 0.3)^2/2`` over the unit square
    (P1 u and d, d in [0, 1]), started at u = 0.1, d = 0.3: there the u-block of the Hessian,
    ``(12 u^2 - 4) M``, is negative definite, so the Newton step points to the maximum u = 0.
    (d starts at its minimiser: a d-part of the step would add a positive decrement that could
    hide the negative one of u.)"""
    import ngsolve as ngs

    from ngvpf.solvers import ProjectedNewton

    mesh = ngs.Mesh(ngs.unit_square.GenerateMesh(maxh=0.5))
    V = ngs.H1(mesh, order=1)
    X = ngs.FESpace([V, V])
    (u, d) = X.TrialFunction()
    form = ngs.BilinearForm(X, symmetric=True)
    form += ngs.Variation(((u * u - 1) ** 2 + 0.5 * (d - 0.3) ** 2) * ngs.dx)
    x = ngs.GridFunction(X)
    x.components[0].Set(0.1)
    x.components[1].Set(0.3)
    free = np.array(list(X.FreeDofs()), dtype=bool)
    c = ProjectedNewton(form, x, free, V.ndof, V.ndof, tol=1e-20, maxit=30)
    c.negative_curvature = negative_curvature
    c.trace = []
    n = V.ndof
    return c, x, np.zeros(n), np.ones(n)


def test_a_point_of_negative_curvature_is_left_only_when_allowed():
    """At a point where the Newton step is a direction of negative curvature (``r . s > 0``)
    the coupled solve fails by default (the stepper then cuts the step); with
    ``negative_curvature`` it steps along ``-s``, downhill, and converges to the minimiser
    u = 1, d = 0.3 instead of the saddle (or maximum) u = 0 that Newton heads for; the
    iterations that left negative curvature are counted."""
    from ngvpf.solvers import SolverError

    c, x, lower, upper = _double_well_solver(False)
    with pytest.raises(SolverError, match="indefinite coupled Hessian"):
        c.solve(lower, upper)
    c, x, lower, upper = _double_well_solver(True)
    e0 = c.form.Energy(x.vec)
    info = c.solve(lower, upper)
    u, d = (g.vec.FV().NumPy() for g in x.components)
    assert np.max(np.abs(u - 1.0)) < 1e-8 and np.max(np.abs(d - 0.3)) < 1e-8
    assert c.form.Energy(x.vec) < 1e-12 < e0
    # u = 0.1 -> ... -> 1: the first iterations are at 12 u^2 < 4 (negative curvature)
    assert info.negative_curvature >= 1
    assert info.negative_curvature == sum(t["negative_curvature"] for t in c.trace)
    assert c.trace[0]["negative_curvature"] and not c.trace[-1]["negative_curvature"]


def _predicted_step(local_radius):
    """The quick cutting specimen pre-stretched to 2.2 with the cut inserted, a damage step of
    dt = 0.05 from d = 0, then a second one from the linear extrapolation of the first (as the
    time stepper starts it): the start point moves d near the tip.  Returns the model and the
    second step's info."""
    p, m, ubar = _prestretched(1e-10, local_radius)
    m.staggered_step(0.05)
    p.accept()
    p.set_load(ubar, theta=1.0)
    info = m.staggered_step(0.05, dt_prev=0.05)
    return m, info


def test_local_solve_moves_the_start_not_the_solution():
    """With ``local_radius`` the coupled solve first minimises over the dofs inside the patch
    around the damage front: the solution is the same to the solver's accuracy, the global
    iterations fewer."""
    m0, i0 = _predicted_step(0.0)
    m1, i1 = _predicted_step(1.0)
    assert i0.coupled_work["local_iterations"] == 0
    assert i1.coupled_work["local_iterations"] > 0
    assert i1.coupled_work["local_failures"] == 0
    assert not i1.coupled_fallback
    assert i1.newton < i0.newton
    # both pass the same stopping test: the bounds of the chord test above (measured: 2 -> 1
    # global iterations, 2 local ones; 1.4e-6 in d and 3.3e-5 in u apart, in a step that
    # moves d by 0.24)
    dd = np.max(np.abs(m0.d.vec.FV().NumPy() - m1.d.vec.FV().NumPy()))
    du = np.max(np.abs(m0.u.vec.FV().NumPy() - m1.u.vec.FV().NumPy()))
    assert dd < 1e-5 and du < 1e-4
    assert np.max(m1.d.vec.FV().NumPy() - m1.d_n.vec.FV().NumPy()) > 0.01


def test_predictor_is_shortened_only_around_the_inverted_elements():
    """P1 membrane: an extrapolated start ``u_n + theta (u_n - u_(n-1))`` that inverts elements
    is shortened around them only: ``theta`` halved at their vertices and tapered back to the
    full value at ``PREDICTOR_TAPER`` from them (``PhaseFieldModel.inversion_taper``), the rest
    of the field extrapolated in full.  The previous increment is a smooth field plus a jump of
    one interior vertex by 2.5 times its shortest edge, which inverts its elements at
    ``theta = 1``; the halving of the whole field (the bar's, and the membrane's before stop
    30) would move the far field by half its extrapolation instead."""
    from ngvpf.problems.base import LoadedProblem

    p, m, ubar = _prestretched(1e-8, 0.0)
    tri, X = m.p1.tri, m.p1.X
    nv = len(X)
    free = np.array(list(m.V.FreeDofs()), dtype=bool)
    centre = 0.5 * (X.min(axis=0) + X.max(axis=0))
    order = np.argsort(np.hypot(*(X - centre).T))
    v0 = int(next(v for v in order if free[v] and free[nv + v]))
    edges = X[tri[(tri == v0).any(axis=1)]].reshape(-1, 2) - X[v0]
    h0 = np.min(np.hypot(*edges[np.hypot(*edges.T) > 0].T))
    delta = np.concatenate([1e-3 * X[:, 0], -1e-3 * X[:, 1]])
    delta[v0] += 2.5 * h0
    delta[~free] = 0.0
    m.u_n.vec.data = m.u.vec
    p.ubar_n = p.ubar_prev = p.ubar = ubar
    start = m.u_n.vec.FV().NumPy().copy()
    p._u_prev.FV().NumPy()[:] = start - delta

    # the taper of the full extrapolation: 1 at the inverted elements' vertices, falling
    # linearly with the distance to them to 0 at the radius (brute force here)
    full = m.u.vec.CreateVector()
    full.FV().NumPy()[:] = start + delta
    j = m.jacobians(full)
    assert not m.admissible(full)
    bad = np.unique(tri[j <= 0.0].ravel())
    assert v0 in bad
    R = LoadedProblem.PREDICTOR_TAPER
    dist = np.min(np.hypot(X[:, None, 0] - X[None, bad, 0], X[:, None, 1] - X[None, bad, 1]),
                  axis=1)
    phi = np.maximum(0.0, 1.0 - dist / R)
    assert np.allclose(m.inversion_taper(full, R), np.concatenate([phi, phi]), atol=1e-12)
    assert not np.any(m.inversion_taper(m.u_n.vec, R))          # nothing inverted

    theta_used = p.set_load(ubar, theta=1.0)
    u = m.u.vec.FV().NumPy()
    assert m.admissible(m.u.vec)
    assert 0.0 < theta_used <= 0.5
    # the full extrapolation at more than 2 R from the first attempt's inverted elements
    # (beyond every attempt's taper: here all of them touch v0); at v0 at most half of it
    far = np.concatenate([dist > 2 * R] * 2) & free
    assert far.sum() > 0.5 * free.sum()
    assert np.allclose(u[far], (start + delta)[far], rtol=0, atol=1e-14)
    assert (u[v0] - start[v0]) <= 0.5 * delta[v0] + 1e-14
