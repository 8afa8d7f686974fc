"""Energies and the stresses derived from them (docs/model.md section 2, docs/validation.md)."""
import math

import ngsolve as ngs
import numpy as np
import pytest
from scipy.optimize import brentq

from ngvpf import energies
from ngvpf.kinematics import BarKinematics, MembraneKinematics, Sym3


def bar_C(l):
    return Sym3(l * l, 0.0, 1.0 / l, 1.0 / l)


def bar_Cv(a):
    return Sym3(a, 0.0, a ** -0.5, a ** -0.5)


def test_bar_energies_match_the_closed_forms():
    l, a, beta = 1.7, 1.3, 5.0
    assert energies.psi_eq(bar_C(l)) == pytest.approx(0.5 * (l * l + 2 / l - 3), rel=1e-14)
    assert energies.psi_neq(bar_C(l), bar_Cv(a), beta) == pytest.approx(
        beta / 2 * (l * l / a + 2 * math.sqrt(a) / l - 3), rel=1e-14)


def test_uniaxial_stress_is_the_derivative_of_the_energy(evaluate):
    """P = dpsi/dl by Diff equals the closed form l - l^-2 + beta (l/a - sqrt(a)/l^2)."""
    lp, beta = ngs.Parameter(2.0), 1.0
    C = BarKinematics.right_cauchy_green(lp)
    for a in (1.0, 1.7, 4.0):
        Cv = BarKinematics.viscous_tensor(ngs.CoefficientFunction(a))
        P = (energies.psi_eq(C) + energies.psi_neq(C, Cv, beta)).Diff(lp)
        l = 2.0
        exact = l - l ** -2 + beta * (l / a - math.sqrt(a) / l ** 2)
        assert evaluate(P) == pytest.approx(exact, rel=1e-13)


@pytest.mark.parametrize("beta", [0.0, 5.0])
def test_pure_shear_stress_from_the_membrane_energy(evaluate, beta):
    """Plane stress, F = diag(lambda, 1): P11 = (1 + beta)(lambda - lambda^-3) with Cv = I and
    lambda - lambda^-3 relaxed; derived by Diff through c3 = 1/det C2."""
    lam = ngs.Parameter(2.0)
    F = ngs.CoefficientFunction((lam, 0, 0, 1), dims=(2, 2))
    C = MembraneKinematics.right_cauchy_green(F)
    Cv = MembraneKinematics.viscous_tensor((1.0, 0.0, 1.0))
    P = (energies.psi_eq(C) + energies.psi_neq(C, Cv, beta)).Diff(F)
    lv = 2.0
    assert evaluate(P[0, 0]) == pytest.approx((1 + beta) * (lv - lv ** -3), rel=1e-13)
    assert abs(evaluate(P[0, 1])) < 1e-14


def test_energy_is_invariant_under_rigid_rotation(evaluate):
    F0 = np.array([[1.8, 0.3], [-0.2, 0.9]])
    Cv = Sym3(1.2, 0.1, 0.9, 1 / (1.2 * 0.9 - 0.01))
    vals = []
    for th in (0.0, 0.4, 2.5):
        Q = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        F = ngs.CoefficientFunction(tuple((Q @ F0).ravel()), dims=(2, 2))
        C = MembraneKinematics.right_cauchy_green(F)
        vals.append(evaluate(energies.psi_eq(C) + energies.psi_neq(C, Cv, 5.0)
                             + energies.psi_neq_incremental(C, Cv, 5.0, 0.3)))
    assert max(vals) - min(vals) < 1e-13 * abs(vals[0])
    # and a pure rotation stores nothing
    Q = ngs.CoefficientFunction((math.cos(1.0), -math.sin(1.0), math.sin(1.0), math.cos(1.0)),
                                dims=(2, 2))
    assert abs(evaluate(energies.psi_eq(MembraneKinematics.right_cauchy_green(Q)))) < 1e-15


def test_incremental_energy_limits_and_envelope(evaluate):
    """psi_neq^h is psi_neq(C, Cv_n) at h = 0, tends to 0 as h -> inf, equals
    psi_neq(C, Cv*) + beta/(2h)(Cv_n : Cv*^-1 - 3) at the update Cv*, and its derivative is the
    stress of psi_neq at Cv* (envelope theorem)."""
    beta = 5.0
    Cn = Sym3(1.3, 0.2, 0.8, 1 / (1.3 * 0.8 - 0.04))
    F = ngs.CoefficientFunction((1.9, 0.4, 0.1, 0.7), dims=(2, 2))
    C = MembraneKinematics.right_cauchy_green(F)
    assert evaluate(energies.psi_neq_incremental(C, Cn, beta, 0.0)) == pytest.approx(
        evaluate(energies.psi_neq(C, Cn, beta)), rel=1e-14)
    assert evaluate(energies.psi_neq_incremental(C, Cn, beta, 1e9)) < 1e-7
    for h in (1e-6, 0.05, 1.0, 30.0):
        Cs = energies.viscous_update(Cn, C, h)
        direct = energies.psi_neq(C, Cs, beta) + beta / (2 * h) * (Cn.inner_inv(Cs) - 3)
        cond = energies.psi_neq_incremental(C, Cn, beta, h)
        assert evaluate(cond) == pytest.approx(evaluate(direct), rel=1e-9, abs=1e-13)
        # envelope: differentiate with Cv* frozen (numbers) vs through the condensed form
        vals = [evaluate(t) for t in (Cs.t11, Cs.t12, Cs.t22)]
        Cs_frozen = MembraneKinematics.viscous_tensor(tuple(vals))
        P_env = evaluate(energies.psi_neq(C, Cs_frozen, beta).Diff(F))
        P_cond = evaluate(cond.Diff(F))
        assert np.allclose(P_cond, P_env, rtol=1e-9, atol=1e-12)


def test_homogeneous_onset_limits():
    """Known answer (docs/validation.md): chi = 15, beta = 5; onset at psi = 3 chi/4
    (consistent prefactor): quasi-static (Cv = C) l = 5.010, instantaneous (Cv = I)
    l = 2.435; the printed prefactor (chi -> chi/2) gives 3.703 and 1.964."""
    chi, beta = 15.0, 5.0

    def onset(chi_eff, neq):
        f = lambda l: (energies.psi_eq(bar_C(l))
                       + (energies.psi_neq(bar_C(l), bar_Cv(1.0), beta) if neq else 0.0)
                       - 0.75 * chi_eff)
        return brentq(f, 1.0 + 1e-9, 50.0, xtol=1e-14)

    assert onset(chi, False) == pytest.approx(5.010, abs=5e-4)
    assert onset(chi, True) == pytest.approx(2.435, abs=5e-4)
    assert onset(chi / 2, False) == pytest.approx(3.703, abs=5e-4)
    assert onset(chi / 2, True) == pytest.approx(1.964, abs=5e-4)


def test_degradation_and_fracture_energy():
    assert energies.degradation(0.0) == 1.0
    assert energies.degradation(1.0, 1e-6) == 1e-6
    # AT1 optimal profile d = (1 - 2|x|)^2 on |x| <= 1/2 dissipates chi (Simpson, exact
    # for the quadratic integrand)
    x = np.linspace(0.0, 0.5, 2001)
    d = (1 - 2 * x) ** 2
    dd = -4 * (1 - 2 * x)
    w = energies.fracture_energy_density(d, dd ** 2, 15.0)
    from scipy.integrate import simpson
    assert 2 * simpson(w, x=x) == pytest.approx(15.0, rel=1e-10)
