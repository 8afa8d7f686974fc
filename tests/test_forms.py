"""The split energy form (ngvpf.forms): energy, gradient and Hessian of the sum equal those of
a single Variation of the whole integrand, also after the quadratic part's parameter changed."""
import ngsolve as ngs
import numpy as np
import pytest
from netgen.geom2d import unit_square

from ngvpf import energies
from ngvpf.forms import SplitEnergyForm
from ngvpf.kinematics import MembraneKinematics

# the two forms integrate the same terms in a different grouping: they agree to round-off,
# relative to the largest entry (1e-12 leaves room for the summation order, ~1e-15 here)
RTOL = 1e-12


def _setup(mesh, expanded=False, affine=False, power=1, shift=None):
    X = ngs.FESpace([ngs.VectorH1(mesh, order=1, dirichlet="left"), ngs.H1(mesh, order=1)])
    (ut, dt_) = X.TrialFunction()
    kin = MembraneKinematics
    C = kin.right_cauchy_green(kin.deformation(ut))
    dstar = ngs.GridFunction(ngs.H1(mesh, order=1))
    dstar.Set(0.3 * ngs.x * ngs.y)
    step = ngs.Parameter(0.05)
    chi = 15.0
    gd2 = ngs.InnerProduct(ngs.Grad(dt_), ngs.Grad(dt_))
    stored = energies.degradation(dt_, 1e-6) * energies.psi_eq(C)
    damage = (energies.fracture_energy_density(dt_, gd2, chi)
              + energies.damage_viscous_increment(dt_, dstar, chi, step ** power))
    whole = ngs.BilinearForm(X, symmetric=True)
    whole += ngs.Variation((stored + damage).Compile() * ngs.dx)
    key = (lambda: (step.Get(), dstar.vec.FV().NumPy())) if expanded else None
    n_u = X.components[0].ndof

    def z():                                     # (0, d*), or (0, d* + offset): a wrong one
        out = ngs.GridFunction(X).vec
        out.FV().NumPy()[n_u:] = dstar.vec.FV().NumPy() + (0.0 if shift == "right" else 0.1)
        return out
    split = SplitEnergyForm(X, stored.Compile(), damage.Compile(), ngs.dx, step.Get,
                            data_key=key, affine_in=step if affine else None,
                            shift=z if shift else None)
    split.dstar = dstar
    x = ngs.GridFunction(X)
    x.components[0].Set((0.2 * ngs.x * ngs.y, 0.1 * ngs.x))
    x.components[1].Set(0.5 * ngs.x * ngs.x)
    return whole, split, x.vec, step


def _compare(whole, split, x):
    assert split.Energy(x) == pytest.approx(whole.Energy(x), rel=RTOL)
    r1, r2 = x.CreateVector(), x.CreateVector()
    whole.Apply(x, r1)
    split.Apply(x, r2)
    a1, a2 = r1.FV().NumPy(), r2.FV().NumPy()
    assert np.max(np.abs(a1 - a2)) <= RTOL * np.max(np.abs(a1))
    whole.AssembleLinearization(x)
    split.AssembleLinearization(x)
    m1 = np.asarray(whole.mat.AsVector().FV().NumPy())
    m2 = np.asarray(split.mat.AsVector().FV().NumPy())
    assert np.max(np.abs(m1 - m2)) <= RTOL * np.max(np.abs(m1))


def test_split_form_equals_the_single_variation(square_mesh):
    whole, split, x, step = _setup(square_mesh)
    _compare(whole, split, x)
    # a second assembly at another point reuses the cached quadratic Hessian
    x.FV().NumPy()[:] *= 0.7
    _compare(whole, split, x)
    # the step changes: the damage viscosity 3 chi/(4 dt) (d - d*)^2 changes its Hessian, the
    # split form must notice (a stale Hessian differs far beyond round-off on the d-d block)
    step.Set(0.01)
    _compare(whole, split, x)


@pytest.mark.parametrize("expanded", [False, True])
def test_hessian_affine_in_the_step_is_combined_not_assembled(square_mesh, expanded):
    """affine_in: the quadratic Hessian K_0 + K_1/dt from two assemblies, for every later step
    (dt over four decades: the K_1/dt part dominates K_0 by up to 1e4, and the combination
    still agrees to round-off), without assembling the quadratic form again."""
    whole, split, x, step = _setup(square_mesh, expanded=expanded, affine=True)
    _compare(whole, split, x)
    calls = []

    class Counting:                        # the form, with its assemblies counted
        def __init__(self, form):
            self.form = form

        def __getattr__(self, name):
            return getattr(self.form, name)

        def AssembleLinearization(self, v):
            calls.append(1)
            self.form.AssembleLinearization(v)

    split.quadratic = Counting(split.quadratic)
    for dt in (0.01, 1e-4, 0.3, 0.05):
        step.Set(dt)
        x.FV().NumPy()[:] *= 0.9
        _compare(whole, split, x)
    assert not calls


def test_hessian_not_affine_in_the_step_is_refused(square_mesh):
    # 3 chi/(4 dt^2) (d - d*)^2 is not affine in 1/dt: the check at the first assembly says so
    _, split, x, step = _setup(square_mesh, affine=True, power=2)
    with pytest.raises(ValueError, match="not affine in 1/p"):
        split.AssembleLinearization(x)
    assert step.Get() == 0.05          # the parameter is restored


def test_split_form_matrix_object_is_kept(square_mesh):
    """The direct solvers reuse their analysis only while the matrix object is the same."""
    _, split, x, step = _setup(square_mesh)
    split.AssembleLinearization(x)
    mat = split.mat
    step.Set(0.02)
    split.AssembleLinearization(x)
    assert split.mat is mat


def test_expanded_quadratic_part_equals_the_single_variation(square_mesh):
    """With a data key the quadratic part is evaluated from its expansion at the point where
    the key last changed: the same energy, gradient and Hessian, at points far from that one,
    after a change of the step and after a change of the damage target d*."""
    whole, split, x, step = _setup(square_mesh, expanded=True)
    integrations = {"n": 0}

    class Counting:                              # counts the integrations of the gradient
        def __init__(self, form):
            self.form = form

        def __getattr__(self, name):
            return getattr(self.form, name)

        def Apply(self, *args):
            integrations["n"] += 1
            return self.form.Apply(*args)

    split.quadratic = Counting(split.quadratic)
    _compare(whole, split, x)
    x.FV().NumPy()[:] *= 0.7                     # a point far from the expansion point
    _compare(whole, split, x)
    x.FV().NumPy()[:] *= -1.3
    _compare(whole, split, x)
    assert integrations["n"] == 1                # one expansion for three points
    step.Set(0.01)                               # the Hessian and the expansion change
    _compare(whole, split, x)
    # d* changes in place (as every time step does): a stale expansion would be off by
    # 3 chi/(2 dt) (d - d*) . delta d*, far beyond round-off
    split.dstar.vec.FV().NumPy()[:] += 0.2
    _compare(whole, split, x)
    assert integrations["n"] == 3


def test_shifted_quadratic_part_needs_no_integration(square_mesh):
    """shift: the quadratic part as F(x) + V(x - d*)/dt, expanded at every new step and d* by
    matrix-vector products (K_0, K_1 and F's linear part integrated once): the same energy,
    gradient and Hessian as the single variation, after changes of dt and of d*, with no
    integration of the quadratic part after the first expansion (which is checked)."""
    whole, split, x, step = _setup(square_mesh, expanded=True, affine=True, shift="right")
    _compare(whole, split, x)
    integrations = []

    class Counting:                              # integrations of the quadratic part
        def __init__(self, form):
            self.form = form

        def __getattr__(self, name):
            return getattr(self.form, name)

        def Apply(self, *args):
            integrations.append("Apply")
            return self.form.Apply(*args)

        def Energy(self, *args):
            integrations.append("Energy")
            return self.form.Energy(*args)

    split.quadratic = Counting(split.quadratic)
    for dt, dd in ((0.01, 0.2), (1e-4, -0.1), (0.3, 0.05)):
        step.Set(dt)
        split.dstar.vec.FV().NumPy()[:] += dd
        x.FV().NumPy()[:] *= 0.9
        _compare(whole, split, x)
    assert not integrations


def test_a_wrong_shift_is_refused(square_mesh):
    """A shift that is not the quadratic part's centre: the first expansion's check says so."""
    _, split, x, step = _setup(square_mesh, expanded=True, affine=True, shift="wrong")
    with pytest.raises(ValueError, match="not F\\(x\\) \\+ V\\(x - z\\)/p"):
        split.Energy(x)
    with pytest.raises(ValueError, match="shift needs affine_in"):
        SplitEnergyForm(split.nonlinear.space, ngs.CoefficientFunction(0.0),
                        ngs.CoefficientFunction(0.0), ngs.dx, step.Get, shift=lambda: None)


def test_patch_form_is_the_whole_form_on_the_patch_interior():
    """The nonlinear part integrated over a patch of elements (PatchForm): on the dofs whose
    support lies in the patch, gradient and Hessian are the whole form's, and the energy
    changes by the same amount under a change of those dofs; for a second patch as well
    (the matrix keeps the whole form's pattern)."""
    from ngvpf.forms import PatchForm
    from ngvpf.patch import FrontPatch
    from ngvpf.solvers import _csr

    mesh = ngs.Mesh(unit_square.GenerateMesh(maxh=0.08))
    _, split, x, _ = _setup(mesh, expanded=True, affine=True, shift="right")
    X = split.space
    patch = FrontPatch(mesh, X, radius=0.2)
    pts = np.array([v.point for v in mesh.vertices])
    pf = PatchForm(split, mesh.ne)
    whole_r, patch_r = x.CreateVector(), x.CreateVector()
    for centre in ((0.5, 0.5), (0.3, 0.7)):
        change = np.maximum(0.0, 1.0 - np.hypot(*(pts - centre).T) / 0.15)
        elements = patch.elements(change)
        inner = patch.interior(elements)
        # some elements, not all; interior dofs of both fields
        assert 0 < elements.sum() < 0.5 * mesh.ne
        n_u = X.components[0].ndof
        assert inner[:n_u].any() and inner[n_u:].any()
        pf.select(np.flatnonzero(elements), x)
        split.Apply(x, whole_r)
        pf.Apply(x, patch_r)
        a, b = whole_r.FV().NumPy(), patch_r.FV().NumPy()
        assert np.max(np.abs(a - b)[inner]) <= RTOL * np.max(np.abs(a))
        # the rows of a dof touching an outside element differ (the test can fail)
        assert np.max(np.abs(a - b)[~inner]) > 1e-3 * np.max(np.abs(a))
        split.AssembleLinearization(x)
        K = _csr(split.mat, X.ndof)
        pf.AssembleLinearization(x)
        Kp = _csr(pf.mat, X.ndof)
        idx = np.flatnonzero(inner)
        diff = abs(K[idx][:, idx] - Kp[idx][:, idx]).max()
        assert diff <= RTOL * abs(K).max()
        # an energy difference under a change of interior dofs only
        y = x.CreateVector()
        y.data = x
        y.FV().NumPy()[idx] += 0.01 * np.sin(np.arange(idx.size))
        de_whole = split.Energy(y) - split.Energy(x)
        de_patch = pf.Energy(y) - pf.Energy(x)
        assert de_patch == pytest.approx(de_whole, rel=1e-9)


def test_near_field_hessian_is_the_far_field_frozen_plus_the_near_field_anew():
    """NearFieldHessian: energy and gradient are the whole form's; at the reference point the
    Hessian is the whole form's; at another point it is the whole Hessian there plus the change
    of the far elements' contributions since the reference, which is zero on the rows of dofs
    whose support lies in the near set and not zero elsewhere (the test can fail); its state
    (far_values, set_far) continues it exactly in a new object."""
    from ngvpf.forms import NearFieldHessian
    from ngvpf.patch import FrontPatch
    from ngvpf.solvers import _csr

    mesh = ngs.Mesh(unit_square.GenerateMesh(maxh=0.08))
    _, split, x, _ = _setup(mesh, expanded=True, affine=True, shift="right")
    X = split.space
    nf = NearFieldHessian(split, mesh.ne)
    assert nf.fresh
    nf.AssembleLinearization(x)                     # before a refresh: the whole Hessian
    split_copy = _csr(split.mat, X.ndof)
    pts = np.array([v.point for v in mesh.vertices])
    near = FrontPatch(mesh, X, radius=0.3).elements(
        np.maximum(0.0, 1.0 - np.hypot(*(pts - (0.5, 0.5)).T) / 0.1))
    assert 0 < near.sum() < 0.5 * mesh.ne
    nf.refresh(x, near)
    assert not nf.fresh and nf.n_near == near.sum() and nf.refreshes == 1
    K_ref = _csr(split.mat, X.ndof)
    assert abs(K_ref - split_copy).max() <= RTOL * abs(K_ref).max()
    nf.AssembleLinearization(x)
    assert abs(_csr(nf.mat, X.ndof) - K_ref).max() <= RTOL * abs(K_ref).max()
    # another point: the far field stays at the reference
    y = x.CreateVector()
    y.data = x
    y.FV().NumPy()[:] *= 1.3
    nf.AssembleLinearization(y)
    K_near = _csr(nf.mat, X.ndof)
    assert nf.Energy(y) == split.Energy(y)
    r1, r2 = y.CreateVector(), y.CreateVector()
    nf.Apply(y, r1)
    split.Apply(y, r2)
    assert np.array_equal(r1.FV().NumPy(), r2.FV().NumPy())
    split.AssembleLinearization(y)
    K_whole = _csr(split.mat, X.ndof)
    inner = FrontPatch(mesh, X, radius=0.3).interior(near)
    idx, out = np.flatnonzero(inner), np.flatnonzero(~inner)
    diff = K_near - K_whole
    assert abs(diff[idx]).max() <= RTOL * abs(K_whole).max()
    assert abs(diff[out]).max() > 1e-3 * abs(K_whole).max()
    # continued from its state in a new object: the same Hessian at y
    again = NearFieldHessian(split, mesh.ne)
    again.set_far(x, nf.far_values(), near)
    again.AssembleLinearization(y)
    assert abs(_csr(again.mat, X.ndof) - K_near).max() <= RTOL * abs(K_whole).max()
    with pytest.raises(ValueError, match="far-field values"):
        again.set_far(x, nf.far_values()[:-1], near)


def test_front_patch_seeds_and_radius():
    """Elements whose centroid lies within the radius of a vertex whose change is at least
    a tenth of the largest; none for no change; bad parameters refused."""
    from ngvpf.patch import FrontPatch

    mesh = ngs.Mesh(unit_square.GenerateMesh(maxh=0.1))
    X = ngs.H1(mesh, order=1)
    patch = FrontPatch(mesh, X, radius=0.25)
    pts = np.array([v.point for v in mesh.vertices])
    assert patch.elements(np.zeros(mesh.nv)) is None
    change = np.zeros(mesh.nv)
    j = int(np.argmin(np.hypot(*(pts - (0.5, 0.5)).T)))
    k = int(np.argmin(np.hypot(*(pts - (0.1, 0.1)).T)))
    change[j], change[k] = 1.0, 0.05            # k is below the seed fraction
    sel = patch.elements(change)
    dist = np.hypot(*(patch.centroids - pts[j]).T)
    assert np.array_equal(sel, dist < 0.25)
    with pytest.raises(ValueError, match="radius"):
        FrontPatch(mesh, X, radius=0.0)
    with pytest.raises(ValueError, match="seed_fraction"):
        FrontPatch(mesh, X, radius=0.1, seed_fraction=1.5)
