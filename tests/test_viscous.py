"""The viscous-strain update against the material-point ODE (docs/model.md section 3,
docs/validation.md)."""
import math

import ngsolve as ngs
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ngvpf import energies
from ngvpf.kinematics import BarKinematics, MembraneKinematics, Sym3
from ngvpf.viscous import ViscousStrain, step_ratio


def bar_C(l):
    return Sym3(l * l, 0.0, 1.0 / l, 1.0 / l)


def bar_step(a, l, h):
    """One update of the bar's viscous component a (floats or arrays)."""
    return energies.viscous_update(BarKinematics.viscous_tensor(a), bar_C(l), h).t11


def bar_stress(l, a, beta):
    return l - l ** -2 + beta * (l / a - math.sqrt(a) / l ** 2)


def relax(l, t_end, dt, beta=1.0):
    """Stretch held at l from t = 0 (time in tau_v), Cv = I at t = 0."""
    a = 1.0
    for _ in range(int(round(t_end / dt))):
        a = bar_step(a, l, dt)
    return bar_stress(l, a, beta)


def test_material_point_relaxation_numbers():
    """Step to l = 2, beta = 1: P = 3.5000 (t = 0), 2.0704 (t = 1), 1.7548 (t = 5).

    The update is first order; with dt = 1e-3 and 5e-4 the Richardson extrapolation
    2 P(dt/2) - P(dt) is second order, accurate to ~1e-6 here, far inside the 4 printed digits.
    """
    assert bar_stress(2.0, 1.0, 1.0) == pytest.approx(3.5, abs=1e-12)
    for t, ref in ((1.0, 2.0704), (5.0, 1.7548)):
        p1, p2 = relax(2.0, t, 1e-3), relax(2.0, t, 5e-4)
        assert 2 * p2 - p1 == pytest.approx(ref, abs=5e-5)
        assert abs(p2 - ref) < 2e-3          # the raw first-order value is close too


def test_linearised_relaxation_time_is_tau_v():
    """Near l = 1 the overstress decays like exp(-t/tau_v) at every small level."""
    for l in (1.001, 1.0001):
        dt = 1e-4
        p0 = bar_stress(l, 1.0, 1.0) - (l - l ** -2)
        p1 = relax(l, 0.5, dt) - (l - l ** -2)
        assert -0.5 / math.log(p1 / p0) == pytest.approx(1.0, rel=2e-3)


def ode_bar(t, y, lfun):
    l = lfun(t)
    return [2.0 / 3.0 * (l * l - y[0] ** 1.5 / l)]


def fitted_order(errors, dts):
    return np.polyfit(np.log(dts), np.log(errors), 1)[0]


def test_order_of_accuracy_bar():
    """Ramp l(t) = exp(t) on [0, 1] (tau = 1): error of a(1) against the ODE ~ dt^1."""
    lfun = lambda t: math.exp(t)
    ref = solve_ivp(ode_bar, (0, 1), [1.0], args=(lfun,), rtol=1e-12, atol=1e-12).y[0, -1]
    dts = np.array([0.04, 0.02, 0.01, 0.005, 0.0025])
    errs = []
    for dt in dts:
        a, t = 1.0, 0.0
        for _ in range(int(round(1 / dt))):
            t += dt
            a = bar_step(a, lfun(t), dt)
        errs.append(abs(a - ref))
    assert fitted_order(errs, dts) == pytest.approx(1.0, abs=0.1)


def test_order_of_accuracy_membrane():
    """Time-varying in-plane stretch and shear, full 3x3 ODE
    Cv' = C - 1/3 (C : Cv^-1) Cv as reference: error ~ dt^1 in all components."""
    def F(t):
        return np.array([[1 + t, 0.6 * t], [0.0, 1 / (1 + 0.5 * t)]])

    def C3(t):
        C2 = F(t).T @ F(t)
        C = np.zeros((3, 3))
        C[:2, :2] = C2
        C[2, 2] = 1 / np.linalg.det(C2)
        return C

    def rhs(t, y):
        Cv = y.reshape(3, 3)
        C = C3(t)
        return (C - np.trace(C @ np.linalg.inv(Cv)) / 3 * Cv).ravel()

    ref = solve_ivp(rhs, (0, 1), np.eye(3).ravel(), rtol=1e-12, atol=1e-12).y[:, -1].reshape(3, 3)
    dts = np.array([0.04, 0.02, 0.01, 0.005, 0.0025])
    errs = []
    for dt in dts:
        cv = Sym3(1.0, 0.0, 1.0, 1.0)
        t = 0.0
        for _ in range(int(round(1 / dt))):
            t += dt
            c = C3(t)
            cv = energies.viscous_update(cv, Sym3(c[0, 0], c[0, 1], c[1, 1], c[2, 2]), dt)
        got = np.array([[cv.t11, cv.t12, 0], [cv.t12, cv.t22, 0], [0, 0, cv.t33]])
        errs.append(np.max(np.abs(got - ref)))
    assert fitted_order(errs, dts) == pytest.approx(1.0, abs=0.1)


def test_unimodular_after_1000_large_steps():
    """det Cv = 1 to 1e-12 at every point after 1000 steps with h = dt/tau up to 1e3 and
    stretches up to 200 (crack-tip-like), vectorised over 500 points."""
    rng = np.random.default_rng(1)
    n = 500
    v11, v12, v22 = np.ones(n), np.zeros(n), np.ones(n)
    worst = 0.0
    for _ in range(1000):
        lam = np.exp(rng.uniform(-1, np.log(200.0), n))
        sh = rng.uniform(-3, 3, n)
        F = np.array([[lam, sh], [np.zeros(n), 1 / np.sqrt(lam)]])
        c11 = F[0, 0] ** 2 + F[1, 0] ** 2
        c12 = F[0, 0] * F[0, 1] + F[1, 0] * F[1, 1]
        c22 = F[0, 1] ** 2 + F[1, 1] ** 2
        C = Sym3(c11, c12, c22, 1 / (c11 * c22 - c12 ** 2))
        h = 10.0 ** rng.uniform(-3, 3, n)
        new = energies.viscous_update(MembraneKinematics.viscous_tensor((v11, v12, v22)), C, h)
        worst = max(worst, float(np.max(np.abs(new.det() - 1.0))))
        # the stored block and the derived out-of-plane entry agree
        assert np.allclose(new.t33 * (new.t11 * new.t22 - new.t12 ** 2), 1.0, rtol=0, atol=1e-12)
        v11, v12, v22 = new.t11, new.t12, new.t22
        assert np.all(v11 > 0) and np.all(v11 * v22 - v12 ** 2 > 0)
    assert worst < 1e-12


def test_limits_tau_zero_and_infinity(square_mesh):
    """tau = 0: Cv = C exactly; tau = inf: Cv = Cv_n exactly (quadrature-point field)."""
    assert step_ratio(0.1, 0.0) == math.inf and step_ratio(0.1, math.inf) == 0.0
    V = ngs.VectorH1(square_mesh, order=2)
    u = ngs.GridFunction(V)
    u.Set((0.3 * ngs.x * ngs.y, -0.2 * ngs.x + 0.1 * ngs.y * ngs.y))
    cv = ViscousStrain(square_mesh, MembraneKinematics, 2)
    C = MembraneKinematics.right_cauchy_green(MembraneKinematics.deformation(u))
    cv.update(C, "relaxed")
    diff = MembraneKinematics.stored_components(C) - cv.gf
    assert ngs.Integrate(ngs.InnerProduct(diff, diff) * cv.dx, square_mesh) < 1e-28
    cv.accept()
    before = cv.gf.vec.FV().NumPy().copy()
    u.Set((0.5 * ngs.x, 0.0))
    cv.prepare(0.0)
    cv.update(C, "frozen")
    assert np.array_equal(cv.gf.vec.FV().NumPy(), before)


def test_quadrature_rule_mismatch_is_detected(square_mesh):
    """Reading Cv with its own rule gives the exact integral; another rule does not (the
    reason every form uses ViscousStrain.dx)."""
    cv = ViscousStrain(square_mesh, MembraneKinematics, 1)
    cv.gf.Interpolate(ngs.CoefficientFunction((1 + ngs.x, 0, 1)))
    good = ngs.Integrate(cv.gf[0] * cv.dx, square_mesh)
    assert good == pytest.approx(1.5, rel=1e-12)
    bad = ngs.Integrate(cv.gf[0] * ngs.dx(bonus_intorder=3), square_mesh)
    assert abs(bad - 1.5) > 1e-3


def bdf2_march(C_of_t, cv0, dt, n, store):
    """BDF2 march of the viscous update (first step backward Euler), tau = 1."""
    from ngvpf.viscous import bdf2_weights
    prev, cur = None, cv0
    t = 0.0
    for _ in range(n):
        t += dt
        C = C_of_t(t)
        if prev is None:
            new = energies.viscous_update(cur, C, dt)
        else:
            alpha, cn, cp = bdf2_weights(dt, dt)
            Bh, hh, ok = energies.bdf2_viscous_base(cur, prev, dt, alpha, cn, cp)
            assert np.all(ok)
            new = energies.viscous_update(Bh, C, hh)
            assert abs(new.det() - 1.0) < 1e-12
        prev, cur = cur, new
    return store(cur)


def test_bdf2_order_of_accuracy_bar_and_membrane():
    """The BDF2 variant of the update is second order (fitted slope 2 within 0.1) against the
    ODE, for the bar ramp l = exp(t) and the membrane stretch-and-shear path."""
    lfun = lambda t: math.exp(t)
    ref = solve_ivp(ode_bar, (0, 1), [1.0], args=(lfun,), rtol=1e-13, atol=1e-13).y[0, -1]
    dts = np.array([0.04, 0.02, 0.01, 0.005])
    errs = [abs(bdf2_march(lambda t: bar_C(lfun(t)), Sym3(1.0, 0.0, 1.0, 1.0), dt,
                           int(round(1 / dt)), lambda c: c.t11) - ref) for dt in dts]
    assert fitted_order(errs, dts) == pytest.approx(2.0, abs=0.1)

    def C3(t):
        F = np.array([[1 + t, 0.6 * t], [0.0, 1 / (1 + 0.5 * t)]])
        C2 = F.T @ F
        return Sym3(C2[0, 0], C2[0, 1], C2[1, 1], 1 / np.linalg.det(C2))

    def rhs(t, y):
        Cv = y.reshape(3, 3)
        c = C3(t)
        C = np.array([[c.t11, c.t12, 0], [c.t12, c.t22, 0], [0, 0, c.t33]])
        return (C - np.trace(C @ np.linalg.inv(Cv)) / 3 * Cv).ravel()

    ref = solve_ivp(rhs, (0, 1), np.eye(3).ravel(), rtol=1e-13, atol=1e-13).y[:, -1]
    ref = ref.reshape(3, 3)[[0, 0, 1], [0, 1, 1]]
    errs = [np.max(np.abs(np.array(bdf2_march(C3, Sym3(1.0, 0.0, 1.0, 1.0), dt,
                                              int(round(1 / dt)),
                                              lambda c: (c.t11, c.t12, c.t22))) - ref))
            for dt in dts]
    assert fitted_order(errs, dts) == pytest.approx(2.0, abs=0.1)


def test_numpy_update_equals_the_interpolated_one(square_mesh):
    """P1 membranes update Cv from the vertex positions in numpy (F is constant in a
    triangle); it is the interpolation of the update expression to round-off, relaxed and
    evolving (BDF2 base, h per point), after a check that the points are stored triangle by
    triangle (which a reordered triangle list fails)."""
    from ngvpf.model import PhaseFieldModel
    from ngvpf.params import Discretisation, Material, staggered_solver
    m = PhaseFieldModel(square_mesh, MembraneKinematics, Material(beta=5.0, chi=15.0, tau=1.0),
                        Discretisation(order_u=1), staggered_solver(scheme={"time": "bdf2"}),
                        u_dirichlet={})
    m.u.Set((0.3 * ngs.x * ngs.y, -0.2 * ngs.x + 0.1 * ngs.y * ngs.y))
    # a non-uniform Cv_n and Cv_n-1, so that the BDF2 base differs from point to point
    m.cv.gf_n.Interpolate(ngs.CoefficientFunction((1 + 0.2 * ngs.x, 0.05 * ngs.y,
                                                   1 / (1 + 0.2 * ngs.x))))
    m.cv.gf_prev.Interpolate(ngs.CoefficientFunction((1.0, 0.02 * ngs.x, 1.0)))
    m.set_viscous_mode("evolve", 0.3)
    m.prepare_step(0.3, 0.2)
    assert m.cv.bdf2_fallback == 0 and np.ptp(m.cv._base_arrays()[1]) > 1e-3
    for mode in ("evolve", "relaxed"):
        C = m.p1.point_strain(m.u.vec, m.kin, m.cv.scalar_space)
        assert m.p1.points_by_triangle is True
        m.cv.update_arrays(C, mode)
        mine = m.cv.gf.vec.FV().NumPy().copy()
        m.cv.update(m.strain()[1], mode)
        ref = m.cv.gf.vec.FV().NumPy()
        assert np.ptp(ref) > 0.1                     # a non-trivial field
        assert np.max(np.abs(mine - ref)) < 1e-13 * np.max(np.abs(ref))
    p1 = m.p1
    assert not p1.stored_by_triangle(m.cv.scalar_space, p1.tri[::-1], p1.edges_inv[::-1])
