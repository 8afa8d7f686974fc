"""The bound-constrained damage step (docs/model.md sections 3 and 4, docs/validation.md)."""
import math

import ngsolve as ngs
import numpy as np
import pytest
from ngsolve.meshes import Make1DMesh

from ngvpf import energies
from ngvpf.geometry import mesh_from_nodes
from ngvpf.kinematics import BarKinematics
from ngvpf.model import PhaseFieldModel
from ngvpf.params import Discretisation, Material, staggered_solver
from ngvpf.solvers import SolverError, _csr, primal_dual_active_set


def homogeneous_model(psi, chi=15.0, time_scheme="euler"):
    """A bar held at the uniform stretch whose psi_eq is ``psi`` (beta = 0, no d boundary
    condition, so that d stays homogeneous)."""
    from scipy.optimize import brentq
    l = brentq(lambda l: 0.5 * (l * l + 2 / l - 3) - psi, 1.0, 100.0, xtol=1e-15)
    mesh = Make1DMesh(8)
    m = PhaseFieldModel(mesh, BarKinematics, Material(beta=0.0, chi=chi, tau=1.0, residual=0.0),
                        Discretisation(), staggered_solver(scheme={"time": time_scheme}),
                        u_dirichlet={"dirichlet": "left|right"})
    m.u.Set((l - 1.0) * ngs.x)
    m.u_n.vec.data = m.u.vec
    m.set_viscous_mode("frozen")
    return m


def march(m, dt, t_end):
    for _ in range(int(round(t_end / dt))):
        m.prepare_step(dt)
        m.solve_d(m.d_n.vec.FV().NumPy().copy())
        m.d_n.vec.data = m.d.vec
    return m.d.vec.FV().NumPy()


def test_homogeneous_damage_is_implicit_euler_of_the_ode():
    """Fixed psi, no gradient: each step is the implicit Euler step of
    ddot = A (1 - d) - 1, A = 4 psi/(3 chi), exactly (to round-off)."""
    chi, psi, dt = 15.0, 20.0, 0.05
    A = 4 * psi / (3 * chi)
    m = homogeneous_model(psi, chi)
    d = 0.0
    for _ in range(10):
        d = (d + dt * (A - 1)) / (1 + A * dt)
        dv = march(m, dt, dt)
        assert np.allclose(dv, d, rtol=0, atol=1e-12)


def test_homogeneous_damage_converges_to_the_analytic_solution():
    """d(t) = (1 - 1/A)(1 - exp(-A t)); first order in dt (fitted slope within 0.1)."""
    chi, psi, t_end = 15.0, 20.0, 1.0
    A = 4 * psi / (3 * chi)
    exact = (1 - 1 / A) * (1 - math.exp(-A * t_end))
    dts = np.array([0.1, 0.05, 0.025, 0.0125])
    errs = [abs(march(homogeneous_model(psi, chi), dt, t_end)[0] - exact) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert slope == pytest.approx(1.0, abs=0.1)
    assert errs[-1] < 2e-3


def test_no_damage_below_the_threshold():
    """psi <= 3 chi/4 (A <= 1): d stays 0; just above it, d grows."""
    chi = 15.0
    assert np.all(march(homogeneous_model(0.75 * chi * (1 - 1e-9), chi), 0.1, 1.0) == 0.0)
    assert np.all(march(homogeneous_model(0.75 * chi * 1.01, chi), 0.1, 1.0) > 0.0)


def at1_half_profile(n, chi=15.0):
    """Minimise int_0^2 w(d) with d(0) = 1, d >= 0 on a uniform mesh of n elements."""
    mesh = mesh_from_nodes(np.linspace(0.0, 2.0, n + 1))
    D = ngs.H1(mesh, order=1, dirichlet="left")
    d = ngs.GridFunction(D)
    dt_ = D.TrialFunction()
    a = ngs.BilinearForm(D, symmetric=True)
    a += ngs.Variation(energies.fracture_energy_density(
        dt_, ngs.Grad(dt_)[0] ** 2, chi) * ngs.dx)
    d.Set(1.0, definedon=mesh.Boundaries("left"))
    a.AssembleLinearization(d.vec)
    r = d.vec.CreateVector()
    a.Apply(d.vec, r)
    free = np.array(list(D.FreeDofs()), dtype=bool)
    d0 = d.vec.FV().NumPy().copy()
    sol, its, kkt, n_in, n_up = primal_dual_active_set(
        _csr(a.mat, D.ndof), r.FV().NumPy().copy(), d0, np.zeros_like(d0), np.ones_like(d0),
        free, 1e-12, 100)
    d.vec.FV().NumPy()[:] = sol
    energy = ngs.Integrate(energies.fracture_energy_density(d, ngs.Grad(d)[0] ** 2, chi)
                           * ngs.dx(bonus_intorder=2), mesh)
    x = np.array([v.point[0] for v in mesh.vertices])
    return energy, x, sol[: len(x)], its, kkt


def test_at1_profile_and_energy_converge():
    """The optimal AT1 profile d = (1 - 2x)^2 on [0, 1/2] (half of the band) and its energy
    chi/2: the FE energy error falls like h^2 (fitted slope 2 within 0.1), the active set
    (d = 0 beyond x = 1/2) is found, and the discrete solution is nodally exact."""
    chi = 15.0
    ns = np.array([16, 32, 64, 128])
    errs = []
    for n in ns:
        e, x, d, its, kkt = at1_half_profile(n, chi)
        errs.append(abs(e - chi / 2))
        exact = np.where(x <= 0.5, (1 - 2 * np.minimum(x, 0.5)) ** 2, 0.0)
        assert np.max(np.abs(d - exact)) < 1e-9
        assert kkt < 1e-12
    h = 2.0 / ns
    slope = np.polyfit(np.log(h), np.log(errs), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.1)
    # nodally exact P1 solution: the error is the interpolation error of the gradient term,
    # (3 chi/32) sum_elements h^3 d''^2/12 over [0, 1/2] with d'' = 8, i.e. chi h^2/4
    assert np.allclose(errs, chi * h ** 2 / 4, rtol=1e-6)


def test_active_set_respects_both_bounds_and_reports_failure():
    """A random SPD problem with a strong push up and down: the solution is the projection
    solution (KKT), and a too small iteration budget raises instead of returning."""
    rng = np.random.default_rng(3)
    n = 60
    import scipy.sparse as sp
    main = 2.0 + rng.uniform(0, 1, n)
    K = sp.diags([main, -np.ones(n - 1), -np.ones(n - 1)], [0, -1, 1]).tocsr()
    r0 = rng.normal(0, 5, n)
    lo, up = np.zeros(n), np.ones(n)
    free = np.ones(n, bool)
    d, its, kkt, _, n_up = primal_dual_active_set(K, r0, np.zeros(n), lo, up, free, 1e-12, 100)
    assert kkt < 1e-12 and n_up > 0 and np.any(d == 0.0)
    r = r0 + K @ d
    inner = (d > 0) & (d < 1)
    assert np.all(np.abs(r[inner]) < 1e-10)
    assert np.all(r[d == 0.0] >= -1e-12) and np.all(r[d == 1.0] <= 1e-12)
    with pytest.raises(SolverError, match="did not converge"):
        primal_dual_active_set(K, r0, np.zeros(n), lo, up, free, 1e-12, 1)


def test_homogeneous_damage_bdf2_is_second_order():
    """With ``solver.scheme.time = "bdf2"`` (first step backward Euler), the homogeneous damage
    converges to d(t) = (1 - 1/A)(1 - exp(-A t)) at second order (fitted slope 2 within 0.1)."""
    chi, psi, t_end = 15.0, 20.0, 1.0
    A = 4 * psi / (3 * chi)
    exact = (1 - 1 / A) * (1 - math.exp(-A * t_end))
    dts = np.array([0.1, 0.05, 0.025, 0.0125])
    errs = []
    for dt in dts:
        m = homogeneous_model(psi, chi, "bdf2")
        m.functional.mode = "evolve"        # the damage rate by BDF2, Cv still held
        for k in range(int(round(t_end / dt))):
            m.prepare_step(dt, None if k == 0 else dt)
            m.solve_d(m.d_n.vec.FV().NumPy().copy())
            m.accept()
        errs.append(abs(m.d.vec.FV().NumPy()[0] - exact))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.1)
