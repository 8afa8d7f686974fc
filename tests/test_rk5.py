"""The paper's explicit viscous update: Lawson's fifth-order Runge-Kutta method on the flow
rule (docs/model.md section 3), its step limit, and its use in a run (u-Cv alternation)."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ngvpf import energies
from ngvpf.kinematics import MembraneKinematics, Sym3
from ngvpf.params import ParameterError, Scheme, staggered_solver
from ngvpf.viscous import (
    LAWSON5_A,
    LAWSON5_B,
    LAWSON5_STABILITY,
    ViscousStrain,
    lawson5_integrate,
    lawson5_substeps,
)


def stability_function(z):
    """R(z) = 1 + z b^T (I - z A)^-1 1 of the tableau."""
    A = np.zeros((6, 6))
    for i, row in enumerate(LAWSON5_A):
        A[i, :len(row)] = row
    return 1.0 + z * np.array(LAWSON5_B) @ np.linalg.solve(np.eye(6) - z * A, np.ones(6))


def test_lawson5_stability_interval():
    """|R(z)| <= 1 on [-3.734, 0] and > 1 just beyond: the limit the sub-steps are sized by."""
    zs = np.linspace(-LAWSON5_STABILITY, 0.0, 2001)
    assert max(abs(stability_function(z)) for z in zs) <= 1.0 + 1e-12
    assert abs(stability_function(-LAWSON5_STABILITY - 0.01)) > 1.0
    # R agrees with exp(z) to fifth order: R(z) - exp(z) ~ z^6 (coefficient 1/800 - 1/720)
    for z in (1e-2, 2e-2):
        assert abs(stability_function(-z) - math.exp(-z)) == pytest.approx(
            abs(1 / 800 - 1 / 720) * z ** 6, rel=0.05)


def membrane_C(t):
    F = np.array([[1 + t, 0.6 * t], [0.0, 1 / (1 + 0.5 * t)]])
    C2 = F.T @ F
    return Sym3(C2[0, 0], C2[0, 1], C2[1, 1], 1 / np.linalg.det(C2))


def test_lawson5_order_of_accuracy_membrane():
    """Stretch-and-shear path on [0, 1] (tau = 1) against the full 3x3 ODE: error ~ dt^5
    (fitted slope 5 within 0.3: the coarsest step is still pre-asymptotic by a little)."""
    def full(t, y):
        Cv = y.reshape(3, 3)
        c = membrane_C(t)
        C = np.array([[c.t11, c.t12, 0], [c.t12, c.t22, 0], [0, 0, c.t33]])
        return (C - np.trace(C @ np.linalg.inv(Cv)) / 3 * Cv).ravel()

    ref = solve_ivp(full, (0, 1), np.eye(3).ravel(), method="DOP853", rtol=1e-13,
                    atol=1e-14).y[:, -1].reshape(3, 3)[[0, 0, 1], [0, 1, 1]]
    kin = MembraneKinematics

    def rhs(s, v):
        return kin.stored_array(energies.viscous_rate(membrane_C(s), kin.viscous_tensor(v), 1.0))

    ms = np.array([2, 4, 8, 16])
    errs = [np.max(np.abs(lawson5_integrate(rhs, np.array([1.0, 0.0, 1.0]), int(m)) - ref))
            for m in ms]
    slope = -np.polyfit(np.log(ms), np.log(errs), 1)[0]
    assert slope == pytest.approx(5.0, abs=0.3), errs


def test_flow_rule_spectral_radius_bound():
    """The Jacobian of the in-plane flow (tau = 1) has spectral radius <= C : Cv^-1 over
    random stretches and viscous strains: the bound the sub-step count uses."""
    rng = np.random.default_rng(3)
    kin = MembraneKinematics
    worst = 0.0
    for _ in range(500):
        M = rng.normal(size=(2, 2)) * rng.uniform(0.1, 10)
        C2 = M.T @ M + 0.01 * np.eye(2)
        C = Sym3(C2[0, 0], C2[0, 1], C2[1, 1], 1 / np.linalg.det(C2))
        N = rng.normal(size=(2, 2))
        V2 = N.T @ N + 0.05 * np.eye(2)
        V2 /= math.sqrt(np.linalg.det(V2))
        v = np.array([V2[0, 0], V2[0, 1], V2[1, 1]])

        def f(x, C=C):
            return np.asarray(kin.stored_array(energies.viscous_rate(C, kin.viscous_tensor(x),
                                                                     1.0)), dtype=float)

        J = np.empty((3, 3))
        for i in range(3):
            e = np.zeros(3)
            e[i] = 1e-7 * max(1.0, abs(v[i]))
            J[:, i] = (f(v + e) - f(v - e)) / (2 * e[i])
        rho = max(abs(np.linalg.eigvals(J)))
        worst = max(worst, rho / float(C.inner_inv(kin.viscous_tensor(v))))
    assert worst <= 1.0 + 1e-5
    assert worst > 0.9          # and it is attained: the bound is not loose


def test_substeps_powers_of_two():
    m = lawson5_substeps(np.array([0.1, 3.0, 3.4, 3.5, 1e4]), safety=0.9)
    assert list(m) == [1, 1, 2, 2, 4096]     # 0.9 * 3.734 = 3.36 per sub-step


def test_explicit_update_in_a_broken_element(square_mesh):
    """Crack-tip-like strain (stretch 100, C : I ~ 1e4) held over dt/tau = 1: thousands of
    sub-steps at those points and a stable result that matches a stiff ODE solver: to 1e-3 at
    the broken points (measured 9e-5 in the small component v22: sub-steps at the stability
    limit are stable, not accurate, for the fast mode), to 1e-4 at the sound ones (one sub-step of
    dt/tau = 1 there, measured 1.4e-5); det Cv = 1."""
    kin = MembraneKinematics
    cv = ViscousStrain(square_mesh, kin, order=1)
    n = cv.scalar_space.ndof
    lam = np.where(np.arange(n) % 7 == 0, 100.0, 1.2)
    c = np.stack([lam ** 2, 0.0 * lam, 1.0 / lam])        # pure shear, c33 = 1/(c11 c22)
    m = cv.explicit_update(c, c, dt=1.0, tau=1.0)
    out = cv._arrays(cv.gf)
    assert m == 4096                       # 1e4 / (0.9 * 3.734) = 2976 -> 4096
    for k, rtol in ((0, 1e-3), (1, 1e-4)):   # a broken and a sound point
        ref = solve_ivp(lambda s, v, k=k: kin.stored_array(energies.viscous_rate(
            kin.viscous_tensor(c[:, k]), kin.viscous_tensor(v), 1.0)), (0, 1), [1.0, 0.0, 1.0],
            method="Radau", rtol=1e-11, atol=1e-12).y[:, -1]
        same = lam == lam[k]
        assert np.allclose(out[:, same], ref[:, None], rtol=rtol, atol=1e-9)
    T = kin.viscous_tensor(out)
    assert np.allclose(T.det(), 1.0, atol=1e-12)
    # a short step: only the broken points need sub-steps, the others one; values as the ODE
    cv.reset()
    m = cv.explicit_update(c, c, dt=1e-3, tau=1.0)
    assert m == 4                          # 10 / 3.36 -> 4


def test_rk5_needs_the_staggered_scheme():
    with pytest.raises(ParameterError, match=r"scheme.viscous = 'rk5' needs .*coupling"):
        Scheme(viscous="rk5", coupling="coupled")
    with pytest.raises(ParameterError, match="scheme.viscous = 'rk4' is not one of"):
        Scheme(viscous="rk4", coupling="staggered")


def relaxation_error(viscous_scheme):
    """Largest stress error of the quick relaxation run (stretch 2, beta = 1, hold dt 1e-2)
    against the material-point ODE integrated along the run's own stretch history."""
    from ngvpf.runner import run
    from ngvpf.studies import bar_relaxation
    cfg = bar_relaxation(2.0, quick=True)
    cfg = cfg.replace(solver=cfg.solver.changed(scheme={"viscous": viscous_scheme},
                                                tolerances={"cv_tol": 1e-10}))
    hist = run(cfg, None).history
    t = np.array([0.0] + [r["t"] for r in hist])
    lam = 1.0 + np.array([0.0] + [r["ubar"] for r in hist]) / cfg.geometry.length
    P = np.array([0.0] + [r["stress"] for r in hist])
    sol = solve_ivp(lambda s, y: [2 / 3 * (np.interp(s, t, lam) ** 2
                                           - y[0] ** 1.5 / np.interp(s, t, lam))],
                    (0.0, t[-1]), [1.0], t_eval=t, rtol=1e-12, atol=1e-12, max_step=1e-4)
    a = sol.y[0]
    ref = lam - lam ** -2 + (lam / a - np.sqrt(a) / lam ** 2)
    return float(np.max(np.abs(P - ref)))


def test_bar_relaxation_with_the_explicit_update():
    """A run with the paper's scheme: the stress history of the relaxation (stretch 2,
    beta = 1, hold steps of 1e-2 tau_v) follows the material-point ODE to 1e-6 (measured 9e-9:
    fifth order plus the u-Cv tolerance), where the first-order implicit update at the same
    steps is 3e-3 off (measured 3.2e-3); the reactions are those of the final (u, Cv)."""
    assert relaxation_error("rk5") < 1e-6
    assert relaxation_error("implicit") > 1e-3


def pure_shear_relaxation(square_mesh, viscous_scheme, time_scheme, dt, t_end=1.0):
    """Unit square held in pure shear (lambda = 2, rollers top and bottom) from Cv = I: the
    right-edge reaction after ``t_end`` (tau = 1, beta = 5), stepping the model directly."""
    import ngsolve as ngs

    from ngvpf.model import PhaseFieldModel
    from ngvpf.params import Discretisation, Material
    lam = 2.0
    m = PhaseFieldModel(square_mesh, MembraneKinematics, Material(beta=5.0, chi=math.inf, tau=1.0),
                        Discretisation(),
                        staggered_solver(scheme={"viscous": viscous_scheme, "time": time_scheme},
                                         tolerances={"cv_tol": 1e-12}),
                        u_dirichlet={"dirichletx": "left|right", "dirichlety": "bottom|top"})
    m.set_viscous_mode("evolve")
    m.u.Set(((lam - 1) * ngs.x, 0.0))
    m.u_n.vec.data = m.u.vec              # stretched at t = 0 with Cv = I
    z = ngs.GridFunction(m.V)
    z.Set((1.0, 0.0), definedon=square_mesh.Boundaries("right"))
    n = int(round(t_end / dt))
    for k in range(n):
        m.staggered_step(dt, damage=False, dt_prev=dt if k > 0 else None)
        m.accept()
    return ngs.InnerProduct(m.newton.r, z.vec)


def test_membrane_relaxation_with_the_explicit_update(square_mesh):
    """2D, through the model's u-Cv alternation: the reaction after t = tau with ten Lawson
    steps matches BDF2 with 500 (measured difference 7.2e-7 = the BDF2 error, which the
    dt 1e-3/2e-3 pair puts at 7.2e-7: Lawson's own error is below 1e-8); backward Euler with
    ten steps is 3.4e-2 off (the test discriminates)."""
    ref = pure_shear_relaxation(square_mesh, "implicit", "bdf2", 2e-3)
    rk = pure_shear_relaxation(square_mesh, "rk5", "euler", 0.1)
    be = pure_shear_relaxation(square_mesh, "implicit", "euler", 0.1)
    assert rk == pytest.approx(ref, rel=3e-6)
    assert abs(be / ref - 1) > 1e-2
