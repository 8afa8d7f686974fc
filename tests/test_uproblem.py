"""The displacement problem against homogeneous analytic states (docs/validation.md, checks
with known answers)."""
import math

import ngsolve as ngs
import numpy as np
import pytest

from ngvpf.kinematics import MembraneKinematics
from ngvpf.model import PhaseFieldModel
from ngvpf.params import BarGeometry, Discretisation, Material, staggered_solver
from ngvpf.problems.bar import BarProblem


@pytest.mark.parametrize("mode,factor", [("relaxed", 0.0), ("frozen", 1.0)])
@pytest.mark.parametrize("order", [1, 2])
def test_uniaxial_stretch_nominal_stress(mode, factor, order):
    """Bar at stretch 2.5: reaction = (1 + factor beta)(l - l^-2) to 1e-10 relative."""
    beta, l = 5.0, 2.5
    geom = BarGeometry(length=10.0, h_fine=0.5, fine_half_width=2.0, h_coarse=1.0,
                       weak_width=0.5, weak_factor=1.0)
    p = BarProblem(Material(beta=beta, chi=math.inf, tau=1.0), geom,
                   Discretisation(order_u=order), staggered_solver())
    p.model.set_viscous_mode(mode)
    p.model.u.vec[:] = 0.0
    p.model.u_n.vec[:] = 0.0
    p.set_load(geom.length * (l - 1.0) * 0.3)     # start away from the solution
    p.ubar_n = p.ubar
    p.model.u_n.vec.data = p.model.u.vec
    p.set_load(geom.length * (l - 1.0))
    p.model.solve_u()
    exact = (1 + factor * beta) * (l - l ** -2)
    assert p.reaction() == pytest.approx(exact, rel=1e-10)


def membrane_model(mesh, beta, order):
    return PhaseFieldModel(mesh, MembraneKinematics, Material(beta=beta, chi=math.inf, tau=1.0),
                           Discretisation(order_u=order), staggered_solver(),
                           u_dirichlet={"dirichletx": "left|right", "dirichlety": "bottom|top"})


@pytest.mark.parametrize("mode,factor", [("relaxed", 0.0), ("frozen", 1.0)])
@pytest.mark.parametrize("order", [1, 2])
def test_pure_shear_nominal_stress(square_mesh, mode, factor, order):
    """Unit square, u1 = (lambda - 1) on the right, rollers top and bottom: Newton from a
    perturbed start reaches the homogeneous pure shear; the right-edge reaction is
    (1 + factor beta)(lambda - lambda^-3) to 1e-10 relative."""
    beta, lam = 5.0, 2.0
    m = membrane_model(square_mesh, beta, order)
    m.set_viscous_mode(mode)
    m.u.Set(((lam - 1) * ngs.x, 0.0))
    pert = ngs.GridFunction(m.V)      # a perturbation of the free dofs only
    pert.Set((0.05 * ngs.sin(3 * ngs.y) * ngs.x * (1 - ngs.x),
              0.03 * ngs.x * (1 - ngs.x) * ngs.y * (1 - ngs.y)))
    free = np.array(list(m.free_u), dtype=float)
    m.u.vec.FV().NumPy()[:] += free * pert.vec.FV().NumPy()
    m.solve_u()
    z = ngs.GridFunction(m.V)
    z.Set((1.0, 0.0), definedon=square_mesh.Boundaries("right"))
    r = m.u.vec.CreateVector()
    m.newton.form.Apply(m.u.vec, r)
    R = ngs.InnerProduct(r, z.vec)
    assert R == pytest.approx((1 + factor * beta) * (lam - lam ** -3), rel=1e-10)
    # the discrete solution is the homogeneous one
    err = ngs.Integrate((m.u[0] - (lam - 1) * ngs.x) ** 2 + m.u[1] ** 2, square_mesh)
    assert err < 1e-20


def test_inverted_element_is_rejected(square_mesh):
    """det F <= 0 is not admissible (c3 = 1/det C2 cannot tell a mirrored element)."""
    m = membrane_model(square_mesh, 0.0, 1)
    m.u.Set((-2.0 * ngs.x, 0.0))          # F = diag(-1, 1): mirrored, same energy as identity
    assert not m.admissible(m.u.vec)
    m.u.Set((0.5 * ngs.x, 0.0))
    assert m.admissible(m.u.vec)


def _elastic_bar():
    """A P1 bar of length 10 without a weak zone, elastic (beta = 0), default solver."""
    geom = BarGeometry(length=10.0, h_fine=0.5, fine_half_width=2.0, h_coarse=1.0,
                       weak_width=0.5, weak_factor=1.0)
    return BarProblem(Material(beta=0.0, chi=1.0, tau=0.0), geom, Discretisation(order_u=1),
                      staggered_solver())


@pytest.mark.parametrize("c,theta_used", [(0.5, 1.0), (1.5, 0.5), (40.0, 0.0)])
def test_predictor_is_shortened_to_an_admissible_start(c, theta_used):
    """The extrapolated start ``u_n + theta (u_n - u_(n-1))`` of a step is halved until no
    element is inverted, and dropped after four halvings; d is extrapolated with the full
    theta whatever u's is (its bounds keep it admissible).  Bar at constant load, u_n = 0,
    u_(n-1) = c x (L - x) / L, so the start has det F = 1 - theta c (1 - 2x/L) >= 1 - theta c:
    admissible at theta 1 for c = 0.5, at 1/2 for c = 1.5, never down to 1/16 for c = 40 (the
    start is then u_n)."""
    p = _elastic_bar()
    m = p.model
    L = p.geom.length
    prev = ngs.GridFunction(m.V)
    prev.Set(c * ngs.x * (L - ngs.x) / L)
    p._u_prev.data = prev.vec
    m.u_n.vec[:] = 0.0
    free = m.free_d
    m.d_n.vec.FV().NumPy()[free] = 0.2
    m.d_prev.FV().NumPy()[free] = 0.1
    m.restore()
    assert p.set_load(0.0, 1.0) == theta_used
    assert m.admissible(m.u.vec)
    u_expected = -theta_used * prev.vec.FV().NumPy()
    assert np.allclose(m.u.vec.FV().NumPy(), u_expected, atol=1e-14)
    # d at theta = 1: d_n + (d_n - d_(n-1)), not shortened with u's theta
    d_ext = 0.2 + 0.1 * 1.0
    assert np.allclose(m.d.vec.FV().NumPy()[free], d_ext)
    # scheme.predictor_d_max: the same start for u; d at most max(d_n, d_max) (0: d = d_n)
    for d_max, d_start in ((0.0, 0.2), (0.25, min(0.25, d_ext)), (1.0, d_ext)):
        m.restore()
        assert p.set_load(0.0, 1.0, d_max=d_max) == theta_used
        assert np.allclose(m.u.vec.FV().NumPy(), u_expected, atol=1e-14)
        assert np.allclose(m.d.vec.FV().NumPy()[free], d_start)
    # a dof already above the cap keeps d_n: not extrapolated, never below d_n
    m.d_n.vec.FV().NumPy()[free] = 0.995
    m.d_prev.FV().NumPy()[free] = 0.99
    m.restore()
    p.set_load(0.0, 1.0, d_max=0.99)
    assert np.allclose(m.d.vec.FV().NumPy()[free], 0.995)


def test_quadratic_damage_predictor_is_exact_for_a_quadratic_history():
    """``scheme.predictor_d_order = 2``: with ``rho = (t_(n-1) - t_(n-2)) / (t_n - t_(n-1))``
    the extrapolated ``d`` is the quadratic through the last three states.  For a history
    ``d(t) = 0.4 + 0.3 t + 0.1 t^2`` at t = -1.5, -1, 0 (rho 0.5) it is ``d(theta)`` exactly,
    within ``[d_n, max(d_n, d_max)]``; without ``rho`` the linear extrapolation; and the
    history is shifted by ``accept``."""
    m = _elastic_bar().model
    free = m.free_d
    d_of = lambda t: 0.4 + 0.3 * t + 0.1 * t * t
    m.d_n.vec.FV().NumPy()[free] = d_of(0.0)
    m.d_prev.FV().NumPy()[free] = d_of(-1.0)
    m.state.d_prev2[free] = d_of(-1.5)
    for theta in (0.5, 1.0, 1.3):
        m.restore()
        m.predict_damage(theta, rho=0.5)
        assert np.allclose(m.d.vec.FV().NumPy()[free], d_of(theta), rtol=1e-14)
        m.restore()
        m.predict_damage(theta)
        assert np.allclose(m.d.vec.FV().NumPy()[free], 0.4 + theta * (0.4 - d_of(-1.0)))
    m.restore()
    m.predict_damage(1.3, d_max=0.9, rho=0.5)         # d(1.3) = 0.959: capped
    assert np.allclose(m.d.vec.FV().NumPy()[free], 0.9)
    # a history levelling off (0, 0.3, 0.4): the quadratic falls (to -0.17 at theta 1), the
    # start stays at d_n
    m.state.d_prev2[free] = 0.0
    m.d_prev.FV().NumPy()[free] = 0.3
    m.restore()
    m.predict_damage(1.0, rho=0.5)
    assert np.allclose(m.d.vec.FV().NumPy()[free], 0.4)
    m.d.vec.FV().NumPy()[free] = 0.45
    m.accept()
    assert np.allclose(m.state.d_prev2[free], 0.3) and np.allclose(m.d_prev.FV().NumPy()[free], 0.4)


def test_p1_jacobians_equal_the_interpolated_ones(square_mesh):
    """The admissibility check of P1 membranes computes det F per triangle in numpy; it must
    be the interpolated det F at every quadrature point of the triangle (constant there), for
    a smooth deformation and for one that inverts some triangles."""
    m = membrane_model(square_mesh, 0.0, 1)
    assert m.p1 is not None
    n_pts = len(m.cv.rules[ngs.TRIG])
    for scale in (0.3, 3.0):                  # 3.0 folds the square: some det F < 0
        g = ngs.GridFunction(m.V)
        g.Set((scale * ngs.sin(3 * ngs.x) * ngs.y, 0.2 * scale * ngs.x * ngs.x))
        fast = m.jacobians(g.vec)
        detF = ngs.GridFunction(m.cv.scalar_space)
        detF.Interpolate(ngs.Det(ngs.Id(2) + ngs.Grad(g)))
        slow = detF.vec.FV().NumPy().reshape(-1, n_pts)
        assert np.allclose(slow, fast[:, None], rtol=1e-12, atol=1e-12)
        assert m.admissible(g.vec) == (scale == 0.3)
    # P2 keeps the interpolation (det F varies in a triangle)
    assert membrane_model(square_mesh, 0.0, 2).p1 is None


@pytest.mark.parametrize("order", [1, 2])
def test_ledger_integrated_equals_the_point_sum(square_mesh, order):
    """The ledger integrates its densities with ngs.Integrate when that uses the points of the
    viscous strain's rule (checked at set-up on random point values); the energies must be
    the weighted point sums, here with Cv, Cv_n, d and u all non-trivial."""
    m = membrane_model(square_mesh, 5.0, order)
    assert m.functional.ledger_order == 2 * order
    m.u.Set((0.3 * ngs.x * ngs.y, 0.1 * ngs.sin(ngs.x)))
    m.d.Set(0.4 * ngs.x * ngs.y)
    rng = np.random.default_rng(1)
    for g in (m.cv.gf, m.cv.gf_n):
        a = g.vec.FV().NumPy().reshape(3, -1)
        a[0], a[1], a[2] = rng.uniform(1, 1.2, a.shape[1]), rng.uniform(-.1, .1, a.shape[1]), 1.0
    fast = m.ledger_densities(0.01)
    m.functional.ledger_order = None
    slow = m.ledger_densities(0.01)
    assert fast.keys() == slow.keys()
    for k in fast:
        assert fast[k] == pytest.approx(slow[k], rel=1e-12, abs=1e-14), k
