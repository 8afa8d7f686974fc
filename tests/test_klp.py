"""The Kumar-Lopez-Pamies material at a material point (docs/materials.md): energies, stresses,
the implicit update, the homogeneous drivers, the reference data, the parameters."""
import math
from pathlib import Path

import ngsolve as ngs
import numpy as np
import pytest

from ngvpf import energies
from ngvpf.kinematics import Sym3
from ngvpf.materials import KLPMaterial, homogeneous, klp, triangle
from ngvpf.materials.point import principal_stretches
from ngvpf.params import Material, ParameterError
from ngvpf.solvers import SolverError
from ngvpf.studies import klp_homogeneous as study
from ngvpf.units import UnitError

VHB = KLPMaterial()


def dpsi(I, moduli, exponents):
    """Closed form of d/dI of sum 3^(1-a)/(2a) mu (I^a - 3^a)."""
    return sum(3.0 ** (1 - a) / 2 * mu * I ** (a - 1) for mu, a in zip(moduli, exponents))


def closed_form_stress(loading, lam, dpsi_I1):
    """sigma = 2 psi_I1 B - p I of an I1-based incompressible energy: (sigma11, sigma22)."""
    l1, l2, l3 = principal_stretches(loading, lam).T
    free = {"uniaxial": l2, "pure_shear": l3, "equibiaxial": l3}[loading]
    return 2 * dpsi_I1 * (l1 ** 2 - free ** 2), 2 * dpsi_I1 * (l2 ** 2 - free ** 2)


# ---------------------------------------------------------------------------------------------
# energies and stresses: known answers
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("loading", ["uniaxial", "pure_shear", "equibiaxial"])
def test_equilibrium_stress_from_diff_is_the_closed_form(loading):
    """Without a viscous branch the Cauchy stress of the driver (Diff of psi_eq, pressure from
    the free direction) is 2 psi'(I1) (lambda_i^2 - lambda_free^2), psi_eq(I1) in closed form."""
    mat = VHB.replace(m1=0.0, m2=0.0)
    lam = np.array([1.0, 1.3, 2.0, 3.5])
    h = homogeneous(mat, loading, lam, t=np.arange(4.0))
    I1 = (principal_stretches(loading, lam) ** 2).sum(axis=1)
    mus, als = (mat.mu1, mat.mu2), (mat.alpha1, mat.alpha2)
    psi = sum(3 ** (1 - a) / (2 * a) * mu * (I1 ** a - 3 ** a) for mu, a in zip(mus, als))
    s11, s22 = closed_form_stress(loading, lam, dpsi(I1, mus, als))
    np.testing.assert_allclose(h.psi_eq, psi, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(h.sigma[:, 0], s11, rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(h.sigma[:, 1], s22, rtol=1e-12, atol=1e-16)
    assert np.all(h.psi_neq == 0.0) and np.all(np.abs(h.sigma[:, 2]) < 1e-15)


def test_instantaneous_response_has_the_neq_energy_in_closed_form():
    """A jump to lambda = 2 in 1e-9 s leaves Cv = I (to 1e-9): psi_neq = psi_neq(I1) with the
    two non-equilibrium terms, sigma = 2 (psi_eq' + psi_neq')(lambda^2 - 1/lambda)."""
    h = homogeneous(VHB, "uniaxial", np.array([1.0, 2.0]), t=np.array([0.0, 1e-9]))
    I1 = 4.0 + 1.0
    ms, aa = (VHB.m1, VHB.m2), (VHB.a1, VHB.a2)
    psi = sum(3 ** (1 - a) / (2 * a) * m * (I1 ** a - 3 ** a) for m, a in zip(ms, aa))
    d = dpsi(I1, (VHB.mu1, VHB.mu2), (VHB.alpha1, VHB.alpha2)) + dpsi(I1, ms, aa)
    assert h.psi_neq[-1] == pytest.approx(psi, rel=1e-8)
    assert h.sigma[-1, 0] == pytest.approx(2 * d * (4.0 - 0.5), rel=1e-8)


def test_lopez_pamies_energy_has_the_shear_modulus_sum_mu():
    """psi(3) = 0 and dpsi/dI1(3) = (mu1 + mu2)/2 whatever the exponents."""
    assert klp.lopez_pamies(3.0, (2.0, 5.0), (-2.5, 1.7)) == pytest.approx(0.0, abs=1e-15)
    eps = 1e-6
    slope = (klp.lopez_pamies(3 + eps, (2.0, 5.0), (-2.5, 1.7))
             - klp.lopez_pamies(3 - eps, (2.0, 5.0), (-2.5, 1.7))) / (2 * eps)
    assert slope == pytest.approx(3.5, rel=1e-8)


def test_deviatoric_invariant_is_the_cancellation_free_form(evaluate):
    """I1e^2/3 - I2e (with I2e = 1/2 (I1e^2 - tr(Ce^2))) for block-diagonal tensors with shear;
    zero at Ce = I."""
    C = Sym3(1.7, 0.3, 0.8, 1 / (1.7 * 0.8 - 0.09))
    Cv = Sym3(1.2, -0.1, 0.9, 1 / (1.2 * 0.9 - 0.01))
    Cm = np.array([[C.t11, C.t12, 0], [C.t12, C.t22, 0], [0, 0, C.t33]])
    Vm = np.array([[Cv.t11, Cv.t12, 0], [Cv.t12, Cv.t22, 0], [0, 0, Cv.t33]])
    Ce = np.linalg.solve(Vm, Cm)
    I1 = np.trace(Ce)
    I2 = 0.5 * (I1 ** 2 - np.trace(Ce @ Ce))
    assert klp.deviatoric_invariant(C, Cv) == pytest.approx(I1 ** 2 / 3 - I2, rel=1e-12)
    assert klp.invariants(C, Cv)[0] == pytest.approx(I1, rel=1e-14)
    assert klp.deviatoric_invariant(Cv, Cv) == pytest.approx(0.0, abs=1e-15)


# ---------------------------------------------------------------------------------------------
# the Gaussian special case
# ---------------------------------------------------------------------------------------------
def test_gaussian_special_case_has_the_models_energies_and_flow_rule(evaluate):
    """from_gaussian(1, beta, beta tau): psi_eq, psi_neq of ngvpf.energies, the flow rule
    energies.viscous_rate (rate factor 1/tau), and the implicit step energies.viscous_update
    with h = dt/tau."""
    beta, tau = 5.0, 0.3
    g = KLPMaterial.from_material(Material(beta=beta, tau=tau))
    C = Sym3(1.7, 0.3, 0.8, 1 / (1.7 * 0.8 - 0.09))
    Cv = Sym3(1.2, -0.1, 0.9, 1 / (1.2 * 0.9 - 0.01))
    assert klp.psi_eq(C, g) == pytest.approx(energies.psi_eq(C), rel=1e-14)
    assert klp.psi_neq(C, Cv, g) == pytest.approx(energies.psi_neq(C, Cv, beta), rel=1e-14)
    Cc = Sym3(*(ngs.CoefficientFunction(x) for x in (C.t11, C.t12, C.t22, C.t33)))
    Vc = Sym3(*(ngs.CoefficientFunction(x) for x in (Cv.t11, Cv.t12, Cv.t22, Cv.t33)))
    ours, theirs = klp.viscous_rate(Cc, Vc, g), energies.viscous_rate(C, Cv, tau)
    for a in ("t11", "t12", "t22", "t33"):
        assert evaluate(getattr(ours, a)) == pytest.approx(getattr(theirs, a), rel=1e-13)
    up = klp.ImplicitUpdate(g)
    c, v, dt = np.array([4.0, 0.5, 0.5]), np.array([1.3, 1.3 ** -0.5, 1.3 ** -0.5]), 0.7
    h, _ = up.step_ratio(c, v, dt)
    assert h == pytest.approx(dt / tau, rel=1e-12)
    cv, _ = up(c, v, dt)
    ref = energies.viscous_update(Sym3(v[0], 0.0, v[1], v[2]), Sym3(c[0], 0.0, c[1], c[2]),
                                  dt / tau)
    np.testing.assert_allclose(cv, [ref.t11, ref.t22, ref.t33], rtol=1e-12)


@pytest.mark.parametrize("loading", ["uniaxial", "pure_shear", "equibiaxial"])
def test_gaussian_material_and_its_klp_form_give_the_same_histories(loading):
    """The driver on ngvpf.params.Material (energies.psi_eq/psi_neq/viscous_update) and on its
    KLP form (the Newton-solved update) agree to round-off over a loading-unloading history."""
    mat = Material(beta=5.0, tau=0.5)
    kw = dict(dt=0.05, t_end=4.0)
    a = homogeneous(mat, loading, triangle(2.5, 2.0), **kw)
    b = homogeneous(KLPMaterial.from_material(mat), loading, triangle(2.5, 2.0), **kw)
    for x, y in ((a.sigma, b.sigma), (a.psi_eq, b.psi_eq), (a.psi_neq, b.psi_neq),
                 (a.cv, b.cv)):
        np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-12)
    assert np.abs(a.psi_neq).max() > 0.5      # the viscous branch is loaded


# ---------------------------------------------------------------------------------------------
# the implicit update
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("loading", ["uniaxial", "pure_shear", "equibiaxial"])
def test_viscous_strain_stays_unimodular_and_symmetric(loading):
    h = homogeneous(VHB, loading, triangle(), dt=0.4, t_end=80.0)
    assert np.abs(h.cv.prod(axis=1) - 1.0).max() < 1e-13
    assert np.all(h.cv > 0) and h.iterations[1:].max() <= 8
    if loading == "uniaxial":
        np.testing.assert_allclose(h.cv[:, 1], h.cv[:, 2], rtol=1e-14)
    if loading == "equibiaxial":
        np.testing.assert_allclose(h.cv[:, 0], h.cv[:, 1], rtol=1e-14)


def test_relaxation_at_a_held_stretch_and_at_any_step():
    """Held at lambda = 2, psi_neq decays to 0 and the stress to its equilibrium value; one
    step of 1e12 s lands on the relaxed state Cv = C (stable at any step)."""
    lam, t = np.array([1.0, 2.0, 2.0]), np.array([0.0, 1.0, 3.0e4])
    h = homogeneous(VHB, "uniaxial", lam, t, dt=20.0)
    eq = homogeneous(VHB.replace(m1=0.0, m2=0.0), "uniaxial", lam, t)
    assert h.psi_neq[-1] < 1e-9 * h.psi_neq.max()
    assert h.sigma[-1, 0] == pytest.approx(eq.sigma[-1, 0], rel=1e-8)
    # Cv = C + O(1/h) with h = dt k ~ 5e-4 dt (eta_K ~ 49 MPa s relaxed at I1v = 5)
    big = homogeneous(VHB, "uniaxial", np.array([1.0, 2.0]), np.array([0.0, 1e12]))
    np.testing.assert_allclose(big.cv[-1], [4.0, 0.5, 0.5], rtol=1e-8)
    assert big.psi_neq[-1] < 1e-15


def test_linearised_relaxation_time_is_eta0_over_m():
    """At a small held strain with constant viscosity (K1 = K2 = 0), psi_neq ~ (e - ev)^2
    decays as exp(-2 t (m1 + m2)/eta0) whatever the exponents a_r (the small-strain modulus of
    the branch is m1 + m2)."""
    mat = VHB.replace(K1=0.0, K2=0.0)
    tau = mat.relaxation_time
    lam = np.array([1.0, 1.0 + 1e-4, 1.0 + 1e-4])
    h = homogeneous(mat, "uniaxial", lam, np.array([0.0, 1e-6, tau]), dt=tau / 4000)
    rate = -np.polyfit(h.t[1000:], np.log(h.psi_neq[1000:]), 1)[0]
    # backward Euler decays as (1 + dt/tau)^(-2n): rate 2 log(1 + dt/tau)/dt, 1.2e-4 below 2/tau
    assert rate * tau == pytest.approx(2 * math.log1p(1 / 4000) * 4000, rel=1e-3)


def test_newton_tangent_by_diff_is_the_derivative_of_the_residual():
    """dr/dh of the update's residual (chain rule of two Diff expressions) against central
    differences, away from and near the solution."""
    up = klp.ImplicitUpdate(VHB)
    c, v = np.array([4.0, 0.5, 0.5]), np.array([1.3, 1.3 ** -0.5, 1.3 ** -0.5])
    h_star, _ = up.step_ratio(c, v, 3.0)
    for h in (1e-3, h_star, 2.0):
        r, dr = up._residual(h)
        e = 1e-6 * h
        fd = (up._residual(h + e)[0] - up._residual(h - e)[0]) / (2 * e)
        assert dr == pytest.approx(fd, rel=1e-6)
    assert abs(up._residual(h_star)[0]) <= 1e-12 * h_star


def test_newton_that_does_not_converge_raises():
    up = klp.ImplicitUpdate(VHB, maxit=1)
    with pytest.raises(SolverError, match="did not converge"):
        up(np.array([4.0, 0.5, 0.5]), np.ones(3), 1.0)


# ---------------------------------------------------------------------------------------------
# drivers
# ---------------------------------------------------------------------------------------------
def test_stretch_history_as_values_equals_the_function():
    """(t, lambda) values of the triangle's corners cut into steps of dt give the same history
    as the function sampled at the same steps."""
    a = homogeneous(VHB, "pure_shear", triangle(2.0, 5.0), dt=0.25, t_end=10.0)
    b = homogeneous(VHB, "pure_shear", [1.0, 2.0, 1.0], t=[0.0, 5.0, 10.0], dt=0.25)
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-13)
    np.testing.assert_allclose(a.sigma, b.sigma, rtol=1e-12, atol=1e-15)
    cols = a.columns()
    assert set(cols) >= {"t", "lambda1", "sigma11", "sigma22", "psi_eq", "psi_neq", "cv11"}


def test_driver_refuses_bad_input():
    with pytest.raises(ParameterError, match="loading"):
        homogeneous(VHB, "shear", triangle(), dt=1.0, t_end=2.0)
    with pytest.raises(ParameterError, match="increase"):
        homogeneous(VHB, "uniaxial", [1.0, 1.1], t=[1.0, 1.0])
    with pytest.raises(ParameterError, match="positive"):
        homogeneous(VHB, "uniaxial", [1.0, -1.0], t=[0.0, 1.0])
    with pytest.raises(ParameterError, match="dt > 0"):
        homogeneous(VHB, "uniaxial", triangle())


def test_observed_order_in_the_step_is_one():
    """Backward Euler: successive differences of the stress and psi_neq halve with the step
    (dt = 0.4, 0.2, 0.1 s over the 80 s history; measured 0.99; the study's finer steps give
    1.000)."""
    t_cmp = np.arange(0.0, 80.0 + 1e-9, 0.4)
    ys = []
    for dt in (0.4, 0.2, 0.1):
        s = homogeneous(VHB, "uniaxial", triangle(), dt=dt, t_end=80.0).sample(t_cmp)
        ys.append(np.array([s["sigma11"], s["psi_neq"]]))
    d1, d2 = np.abs(ys[0] - ys[1]).max(axis=1), np.abs(ys[1] - ys[2]).max(axis=1)
    orders = np.log2(d1 / d2)
    assert np.all(np.abs(orders - 1.0) < 0.2), orders


# ---------------------------------------------------------------------------------------------
# the reference data
# ---------------------------------------------------------------------------------------------
def _data_dir() -> Path:
    d = study.default_data_dir()
    if not d.is_dir():
        pytest.skip(f"no KLP reference data in {d} (set NGVPF_KLP_DATA)")
    return d


@pytest.mark.parametrize("loading", ["uniaxial", "pure_shear", "equibiaxial"])
def test_reference_histories_are_reproduced_within_one_percent(loading):
    """Stress, psiE and psiNE within 1 % of their peaks over the whole history at dt = 0.05 s.
    The 1 %: the data differ from the continuous incompressible model by up to 0.54 % (our
    step-converged limit, docs/materials.md; an independent stiff integration finds the same),
    our step error at dt = 0.05 is at most 0.14 %; the model with the factor 2 of the flow
    rule doubled (relaxation time eta/(2m)) misses by 11-29 %, so the test separates them."""
    d = study.read_data(_data_dir(), loading)
    h = homogeneous(VHB, loading, triangle(), dt=0.05, t_end=80.0)
    ours, theirs = study._ours(h.sample(d["t"]), loading), study._theirs(d, loading)
    for q in ("stress", "psiE", "psiNE"):
        err = np.abs(ours[q] - theirs[q]).max() / np.abs(theirs[q]).max()
        assert err < 0.01, (q, err)
    assert np.abs(ours["stress"] - theirs["stress"]).max() > 1e-4 * theirs["stress"].max()


def test_data_equilibrium_energy_is_the_compressible_form_of_ours():
    """The data's psiE is (psi_eq(J^-2/3 I1) + kappa/2 (J - 1)^2)/J at the data's own strains
    to round-off: their equilibrium part is our model's, and the 0.05-0.11 % of our psiE
    against theirs is their compressibility."""
    d = study.read_data(_data_dir(), "equibiaxial")
    assert study.data_equilibrium_check(d, VHB) < 1e-12


def test_study_command_writes_its_report(tmp_path):
    """``ngvpf study klp_homogeneous --quick --levels 3``: summary.json with the errors and
    orders, the curves, the figures."""
    from ngvpf import cli
    from ngvpf.results import read_json
    _data_dir()
    out = tmp_path / "klp"
    assert cli.main(["study", "klp_homogeneous", "--quick", "--levels", "3", "--quiet",
                     "--out", str(out)]) == 0
    s = read_json(out / "summary.json")
    assert set(s["max_rel_error"]) == {"uniaxial", "pure_shear", "equibiaxial"}
    assert all(v < 0.01 for v in s["max_rel_error"].values())
    assert all(abs(o["stress"] - 1.0) < 0.2 for o in s["observed_order"].values())
    for f in ("klp_homogeneous.png", "klp_convergence.png", "convergence.csv",
              "curves_uniaxial.csv", "compare_equibiaxial.csv"):
        assert (out / f).stat().st_size > 0, f


def test_point_command_writes_a_history(tmp_path):
    from ngvpf import cli
    from ngvpf.results import read_csv
    out = tmp_path / "p.csv"
    assert cli.main(["point", "equibiaxial", "--set", "mu1=13.54 kPa", "--lambda-max", "2",
                     "--t-ramp", "2", "--dt", "0.5", "--out", str(out)]) == 0
    rows = read_csv(out)
    assert len(rows) == 9 and rows[4]["lambda1"] == pytest.approx(2.0)
    assert rows[4]["sigma11"] == pytest.approx(rows[4]["sigma22"]) and rows[4]["sigma11"] > 0
    assert cli.main(["point", "uniaxial", "--set", "mu3=1", "--out", str(out)]) == 2
    assert cli.main(["point", "uniaxial", "--material", "gaussian", "--set", "tau=-1"]) == 2


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("change, key", [
    ({"mu1": -1.0}, "material.mu1"), ({"mu1": 0.0, "mu2": 0.0}, "material.mu1"),
    ({"alpha2": 0.0}, "material.alpha2"), ({"a1": 0}, "material.a1"),
    ({"m2": math.nan}, "material.m2"), ({"eta0": 0.0}, "material.eta0"),
    ({"etainf": 10.0}, "material.etainf"), ({"beta2": 0.0}, "material.beta2"),
    ({"K2": -1.0}, "material.K2"), ({"unit": "psi"}, "material.unit"),
    ({"K1": True}, "material.K1")])
def test_bad_parameters_are_refused_with_their_name(change, key):
    with pytest.raises(ParameterError) as err:
        VHB.replace(**change)
    assert err.value.key == key and key in str(err.value)


def test_parameters_take_units_and_round_trip():
    m = KLPMaterial(mu1="13.54 kPa", eta0="7014 kPa s", K1="3.507 MPa*s", K2="1 1/kPa^2")
    assert m.mu1 == pytest.approx(13.54e-3) and m.eta0 == pytest.approx(7.014)
    assert m.K1 == pytest.approx(3.507) and m.K2 == pytest.approx(1e6)
    assert KLPMaterial(unit="kPa", mu1="0.01354 MPa").mu1 == pytest.approx(13.54)
    assert KLPMaterial.from_dict(VHB.to_dict()) == VHB
    with pytest.raises(UnitError, match="not a unit of stress"):
        KLPMaterial(mu1="13 mm")
    with pytest.raises(UnitError, match="viscosity"):
        KLPMaterial(eta0="7 MPa")
    with pytest.raises(ParameterError, match="did you mean 'mu2'"):
        KLPMaterial.from_dict({"mu3": 1.0})
    assert VHB.shear_modulus == pytest.approx(14.62e-3)
    with pytest.raises(ParameterError, match="tau"):
        KLPMaterial.from_material(Material(tau=0.0))
