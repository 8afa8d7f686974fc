"""Energy forms for the Newton solvers: ``Variation`` of an energy, with its quadratic part
linearised once.

A solver needs four things of an energy form: ``Energy(x)``, the gradient ``Apply(x, r)``,
the Hessian ``AssembleLinearization(x)`` and the assembled matrix ``mat``.  A
``BilinearForm`` holding ``Variation(E*dx)`` provides them; NGSolve's linearisation
differentiates the whole integrand twice at every quadrature point, at a cost that grows with
the number of trial-function components it depends on.  For the coupled (u, d) functional

    Pi(u, d) = g(d) W(C(u)) + [w(d, grad d) + 3 chi/(4 dt) (d - d*)^2]

the bracket is quadratic in ``d``: its Hessian depends on ``dt`` only.  :class:`SplitEnergyForm`
takes the energy as the sum of a nonlinear and a quadratic part, assembles the Hessian of the
quadratic part by the same ``Variation`` linearisation but only when its parameters change, and
adds it to the Hessian of the nonlinear part.  Energy, gradient and Hessian are those of the
sum, to round-off.  The nonlinear part does not depend on ``grad d``, so its linearisation
differentiates fewer components, and the coupled Hessian's assembly costs about half
(``docs/numerics.md``).  With ``affine_in`` the once-per-step assembly becomes a vector
update: the damage viscosity's Hessian is ``1/dt`` times a fixed matrix.
"""
from __future__ import annotations

import ngsolve as ngs
import numpy as np


class SplitEnergyForm:
    """``Variation((E_nl + E_q) dx)`` on ``space`` with the Hessian of ``E_q`` cached.

    Parameters
    ----------
    space : FESpace
    nonlinear, quadratic : CoefficientFunction
        The two parts of the energy density in the trial functions of ``space``; ``quadratic``
        must be a polynomial of degree at most 2 in them (its Hessian is then the same at every
        point; checked in the tests, not here).
    dx : DifferentialSymbol
        The integration measure (the quadrature rule of the viscous strain).
    hessian_key : callable
        Returns the values the Hessian of ``quadratic`` depends on (e.g. the step length in the
        damage viscosity); it is re-assembled when they change.

    affine_in : Parameter, optional
        A parameter ``p`` in which the quadratic part's Hessian is affine in ``1/p``,
        ``K_q(p) = K_0 + K_1 / p`` (the damage viscosity ``3 chi/(4 dt) (d - d*)^2`` beside the
        fracture energy, ``p = dt/alpha``).  Then ``K_0`` and ``K_1`` are assembled once, by
        the same ``Variation`` at ``p = 1e300`` and ``p = 1``, and a new step length costs a
        vector update instead of an assembly (a tenth of an elastic cutting step).  The
        first combination is checked against a direct assembly at the current ``p``, so an
        energy that is not affine in ``1/p`` raises instead of being linearised wrongly.
    data_key : callable, optional
        Returns everything else the quadratic part depends on, the values of ``hessian_key``
        included (e.g. the step length and the vector of the damage target ``d*``; numpy
        arrays are compared entrywise).  With it, the quadratic part's energy and gradient
        are not integrated at every call but evaluated from its expansion at the point ``x0``
        where the key last changed, exact for a quadratic:
        ``E_q(x) = E_q(x0) + r_q(x0) . s + 1/2 s . K_q s`` and ``r_q(x) = r_q(x0) + K_q s``,
        ``s = x - x0`` (a matrix-vector product instead of an integration: half of the
        energy and gradient integrations of a cutting step were of this part, each costing
        about as much as one of the nonlinear part).

    shift : callable, optional
        With ``affine_in``: returns a vector ``z`` (of the space) such that the quadratic part
        is ``E_q(x) = F(x) + V(x - z)/p`` with ``F`` and the homogeneous quadratic ``V``
        independent of ``p`` and ``z`` (the fracture energy and the damage viscosity
        ``3 chi/(4 dt) (d - d*)^2``, ``z = d*``).  Then ``V(y) = 1/2 y . K_1 y`` and
        ``F(x) = F(0) + b . x + 1/2 x . K_0 x`` with ``F(0)`` and ``b`` integrated once, and
        the expansion at a new data key is two matrix-vector products instead of an
        integration of the quadratic part's energy and gradient:

            E_q(x) = F(0) + b . x + 1/2 x . K_0 x + 1/(2p) (x - z) . K_1 (x - z),
            r_q(x) = b + K_0 x + K_1 (x - z) / p.

        The first expansion is checked against the integration, so a quadratic part of
        another form raises instead of being evaluated wrongly.

    The matrix ``mat`` is the nonlinear form's, with the quadratic Hessian added after every
    assembly: the same object from call to call, so a direct solver can reuse its analysis.
    """

    def __init__(self, space, nonlinear, quadratic, dx, hessian_key, data_key=None,
                 affine_in=None, shift=None):
        if shift is not None and (affine_in is None or data_key is None):
            raise ValueError("SplitEnergyForm: shift needs affine_in and data_key")
        self.space, self.nonlinear_density, self.dx = space, nonlinear, dx
        self.nonlinear = ngs.BilinearForm(space, symmetric=True)
        self.nonlinear += ngs.Variation(nonlinear * dx)
        self.quadratic = ngs.BilinearForm(space, symmetric=True)
        self.quadratic += ngs.Variation(quadratic * dx)
        self._key = hessian_key
        self._assembled_key = None
        self._checked = []                 # matrices whose pattern was checked
        self._r = None
        self._data_key = data_key
        self._affine = affine_in
        self._k0 = self._k1 = None        # K_q = K_0 + K_1/p (affine_in)
        self._shift = shift
        self._m0 = self._m1 = None        # K_0 and K_1 as matrices, F(0) and b (shift)
        self._f0, self._b = 0.0, None
        self._shift_checked = False
        self._expanded_key = None         # data key of the expansion point x0
        self._x0 = self._r0 = self._s = None
        self._e0 = 0.0

    @property
    def mat(self) -> ngs.BaseMatrix:
        return self.nonlinear.mat

    def Energy(self, x) -> float:
        return self.nonlinear.Energy(x) + self.quadratic_energy(x)

    def Apply(self, x, r) -> None:
        self.nonlinear.Apply(x, r)
        self.add_quadratic_gradient(x, r)

    def AssembleLinearization(self, x) -> None:
        self.nonlinear.AssembleLinearization(x)
        self.add_quadratic_hessian(x, self.nonlinear.mat)

    # -- the quadratic part alone (also used by PatchForm) ----------------------------------
    def quadratic_energy(self, x) -> float:
        """``E_q(x)``, integrated or (``data_key``) from its expansion."""
        if self._data_key is None:
            return self.quadratic.Energy(x)
        s = self._step_from_x0(x)
        self._r.data = self.quadratic.mat * s
        return self._e0 + ngs.InnerProduct(self._r0, s) + 0.5 * ngs.InnerProduct(s, self._r)

    def add_quadratic_gradient(self, x, r) -> None:
        """``r += r_q(x)``."""
        if self._r is None:
            self._r = x.CreateVector()
        if self._data_key is None:
            self.quadratic.Apply(x, self._r)
            r.data += self._r
            return
        s = self._step_from_x0(x)
        r.data += self._r0
        r.data += self.quadratic.mat * s

    def add_quadratic_hessian(self, x, mat) -> None:
        """``mat += K_q`` (entrywise: ``mat`` must have the quadratic form's pattern)."""
        self._quadratic_hessian(x)
        if not any(m is mat for m in self._checked):
            if not _same_pattern(mat, self.quadratic.mat):
                raise RuntimeError("SplitEnergyForm: the two parts have different sparsity "
                                   "patterns; their matrices cannot be added entrywise")
            self._checked.append(mat)
        mat.AsVector().data += self.quadratic.mat.AsVector()

    def _quadratic_hessian(self, x):
        """Assemble the quadratic part's Hessian if its key changed (at any point: it is the
        same everywhere)."""
        key = self._key()
        if key == self._assembled_key:
            return
        self._assembled_key = key
        if self._affine is None:
            self.quadratic.AssembleLinearization(x)
            return
        p = self._affine
        if self._k0 is None:
            self._affine_parts(x, p)
        k = self.quadratic.mat.AsVector()
        k.data = self._k0 + (1.0 / p.Get()) * self._k1

    def _affine_parts(self, x, p):
        """``K_0`` (at ``p = 1e300``: ``1/p`` below every double's resolution of ``K_0``) and
        ``K_1 = K_q(1) - K_0``; checked against the direct assembly at the current ``p``."""
        value = p.Get()
        try:
            parts = []
            for v in (1e300, 1.0):
                p.Set(v)
                self.quadratic.AssembleLinearization(x)
                parts.append(self.quadratic.mat.AsVector().CreateVector())
                parts[-1].data = self.quadratic.mat.AsVector()
        finally:
            p.Set(value)
        self.quadratic.AssembleLinearization(x)
        direct = self.quadratic.mat.AsVector()
        k0, k1 = parts
        k1.data -= k0
        combined = direct.CreateVector()
        combined.data = k0 + (1.0 / value) * k1
        combined.data -= direct
        scale = max(abs(value) ** -1.0 * ngs.Norm(k1), ngs.Norm(k0), 1e-300)
        if ngs.Norm(combined) > 1e-10 * scale:
            raise ValueError(f"SplitEnergyForm: the quadratic part's Hessian is not affine in "
                             f"1/p (affine_in): K_0 + K_1/p differs from the assembly at p = "
                             f"{value:g} by {ngs.Norm(combined) / scale:.1e} (relative)")
        self._k0, self._k1 = k0, k1
        if self._shift is not None:
            self._shift_parts(x, p, value)

    def _shift_parts(self, x, p, value):
        """``K_0``, ``K_1`` as matrices and ``F(0)``, ``b``: the quadratic part's energy and
        gradient at ``x = 0`` with ``1/p`` below every double's resolution (``shift``)."""
        self._m0, self._m1 = self.quadratic.mat.CreateMatrix(), self.quadratic.mat.CreateMatrix()
        self._m0.AsVector().data = self._k0
        self._m1.AsVector().data = self._k1
        # the vectors of K_0 and K_1 are the matrices' values from here on (not a second copy)
        self._k0, self._k1 = self._m0.AsVector(), self._m1.AsVector()
        zero, self._b = x.CreateVector(), x.CreateVector()
        zero[:] = 0.0
        try:
            p.Set(1e300)
            self.quadratic.Apply(zero, self._b)
            self._f0 = self.quadratic.Energy(zero)
        finally:
            p.Set(value)

    def _step_from_x0(self, x):
        """``s = x - x0``, with a new expansion point ``x0 = x`` (its energy, gradient and the
        Hessian integrated there) when the data key changed."""
        key = self._data_key()
        if self._x0 is None:
            self._x0, self._r0, self._s = x.CreateVector(), x.CreateVector(), x.CreateVector()
            if self._r is None:
                self._r = x.CreateVector()
        if self._expanded_key is None or not _same_key(key, self._expanded_key):
            self._quadratic_hessian(x)
            self._x0.data = x
            if self._m0 is None:
                self.quadratic.Apply(x, self._r0)
                self._e0 = self.quadratic.Energy(x)
            else:
                self._e0 = self._shifted_expansion(x)
            self._expanded_key = tuple(k.copy() if isinstance(k, np.ndarray) else k
                                       for k in key)
        self._s.data = x - self._x0
        return self._s

    def _shifted_expansion(self, x) -> float:
        """``E_q(x)``, with ``r_q(x)`` into ``_r0``, by the matrix-vector products of
        ``shift``; the first one is checked against the integration."""
        inv_p = 1.0 / self._affine.Get()
        y, k1y = x.CreateVector(), x.CreateVector()
        y.data = x - self._shift()
        k1y.data = self._m1 * y
        r = self._r0
        r.data = self._m0 * x
        e = self._f0 + ngs.InnerProduct(self._b, x) + 0.5 * ngs.InnerProduct(x, r) \
            + 0.5 * inv_p * ngs.InnerProduct(y, k1y)
        r.data += self._b
        r.data += inv_p * k1y
        if not self._shift_checked:
            r_int = x.CreateVector()
            self.quadratic.Apply(x, r_int)
            e_int = self.quadratic.Energy(x)
            r_int.data -= r
            scale_r = max(ngs.Norm(r), 1e-300)
            scale_e = max(abs(e_int), abs(self._f0), 1e-300)
            if ngs.Norm(r_int) > 1e-10 * scale_r or abs(e - e_int) > 1e-10 * scale_e:
                raise ValueError(
                    f"SplitEnergyForm: the quadratic part is not F(x) + V(x - z)/p (shift): its "
                    f"gradient and energy from K_0, K_1 and b differ from the integrated ones by "
                    f"{ngs.Norm(r_int) / scale_r:.1e} and {abs(e - e_int) / scale_e:.1e} "
                    f"(relative)")
            self._shift_checked = True
        return e


class PatchForm:
    """The energy of a :class:`SplitEnergyForm` with its nonlinear part integrated over a
    selected set of elements only (a *patch*), its quadratic part over the whole domain.

    For a dof whose support lies in the patch (an *interior* dof), gradient and Hessian rows
    are those of the whole form: the elements outside contribute nothing to them.  With the
    other dofs fixed, ``Energy`` differs from the whole form's by a constant, so minimising it
    over the interior dofs is the whole problem's minimisation over them at a fraction of the
    cost of an assembly (what :class:`ngvpf.solvers.ProjectedNewton` needs: ``Energy``,
    ``Apply``, ``AssembleLinearization``, ``mat``).

    Parameters
    ----------
    split : SplitEnergyForm
        The whole form; its quadratic part (cached Hessian, expansion) is shared, its
        nonlinear density is integrated with its measure over the patch.
    n_elements : int
        Number of elements of the mesh.

    The patch is set by :meth:`select`.  The element restriction is NGSolve's
    ``SetDefinedOnElements`` of the integrator, which also restricts the matrix graph built at
    the first assembly; that first assembly is therefore done over all elements, so that the
    matrix has the whole form's pattern whatever patch follows.
    """

    def __init__(self, split: SplitEnergyForm, n_elements: int):
        self.split = split
        self.nonlinear, self.elements = _on_elements(split, n_elements)
        self._graph_built = False

    @property
    def mat(self) -> ngs.BaseMatrix:
        return self.nonlinear.mat

    def select(self, elements: np.ndarray, x) -> None:
        """Integrate the nonlinear part over the elements ``elements`` (indices) from now on;
        ``x`` is a vector of the space (for the first, full assembly)."""
        if not self._graph_built:
            self.elements.Set()
            self.nonlinear.AssembleLinearization(x)
            self._graph_built = True
        mask = np.zeros(len(self.elements), dtype=bool)
        mask[np.asarray(elements, dtype=int)] = True
        _select(self.elements, mask)

    def Energy(self, x) -> float:
        return self.nonlinear.Energy(x) + self.split.quadratic_energy(x)

    def Apply(self, x, r) -> None:
        self.nonlinear.Apply(x, r)
        self.split.add_quadratic_gradient(x, r)

    def AssembleLinearization(self, x) -> None:
        if not self._graph_built:
            raise RuntimeError("PatchForm: select() a patch before the first assembly")
        self.nonlinear.AssembleLinearization(x)
        self.split.add_quadratic_hessian(x, self.nonlinear.mat)


class NearFieldHessian:
    """A :class:`SplitEnergyForm` whose Hessian is assembled anew on a set of elements only
    (the *near field*), the rest taken from an earlier assembly.

    The energy and the gradient are the whole form's, exact; the Hessian is

        K(x) = [K_nl(x_ref) - K_nl,near(x_ref)] + K_nl,near(x) + K_q,

    the nonlinear part's contributions of the elements outside the near set frozen at the
    reference point ``x_ref`` of the last :meth:`refresh`.  A Newton iteration with it is a
    modified Newton step: it converges to the same minimiser (the stopping test measures the
    exact gradient), at a rate set by how far the frozen far field has moved since ``x_ref``.
    Where the fields change only near a crack tip, the far field's Hessian is nearly the same
    from step to step, and a step's assembly costs the near field's.

    Parameters
    ----------
    split : SplitEnergyForm
        The whole form: its energy and gradient are used as they are, its nonlinear density
        is assembled over the near set, its matrix ``mat`` receives the sum.
    n_elements : int
        Number of elements of the mesh.

    The solvers need the same four things of it as of a :class:`SplitEnergyForm`.  Before the
    first :meth:`refresh`, :meth:`AssembleLinearization` assembles the whole form.
    """

    def __init__(self, split: SplitEnergyForm, n_elements: int):
        self.split = split
        self.near, self.near_elements = _on_elements(split, n_elements)
        self._far = None               # K_nl(x_ref) - K_nl,near(x_ref), the matrix's values
        #: number of elements in the near set (all before the first refresh)
        self.n_near = n_elements
        #: how many times the whole Hessian was assembled (refreshes)
        self.refreshes = 0

    @property
    def mat(self) -> ngs.BaseMatrix:
        return self.split.mat

    @property
    def fresh(self) -> bool:
        """Whether the next assembly is of the whole form (no reference yet)."""
        return self._far is None

    def Energy(self, x) -> float:
        return self.split.Energy(x)

    def Apply(self, x, r) -> None:
        self.split.Apply(x, r)

    def refresh(self, x, near: np.ndarray) -> None:
        """Assemble the whole Hessian at ``x`` (into :attr:`mat`) and take ``x`` as the
        reference of the far field; ``near`` (a mask of the elements) is the near set from
        now on."""
        split = self.split
        if self._far is None:
            self._graphs(x)
        split.nonlinear.AssembleLinearization(x)
        self._select(near)
        self.near.AssembleLinearization(x)
        self._far.data = split.mat.AsVector() - self.near.mat.AsVector()
        split.add_quadratic_hessian(x, split.mat)
        self.refreshes += 1

    def _graphs(self, x) -> None:
        """Both matrices and the far field's vector, with the whole form's pattern: a form's
        matrix graph is built at its first assembly over the elements selected then, so the
        near form's is built over all of them."""
        self.split.nonlinear.AssembleLinearization(x)
        self.near_elements.Set()
        self.near.AssembleLinearization(x)
        if not _same_pattern(self.near.mat, self.split.mat):
            raise RuntimeError("NearFieldHessian: the near form's pattern differs from the "
                               "whole form's")
        if self._far is None:
            self._far = self.split.mat.AsVector().CreateVector()

    def _select(self, near: np.ndarray) -> None:
        _select(self.near_elements, near)
        self.n_near = int(np.count_nonzero(near))

    def forget(self) -> None:
        """Drop the reference: the next assembly is of the whole form."""
        self._far = None

    def far_values(self) -> np.ndarray | None:
        """A copy of the frozen far field's matrix values (``None`` before a refresh)."""
        return None if self._far is None else self._far.FV().NumPy().copy()

    def set_far(self, x, values: np.ndarray, near: np.ndarray) -> None:
        """Continue from :meth:`far_values` and the near set ``near`` of an earlier refresh
        (a checkpoint): the next assemblies are those the run would have made; ``x`` is any
        vector of the space (for the matrix graphs)."""
        self._graphs(x)
        if len(values) != len(self._far):
            raise ValueError(f"NearFieldHessian: {len(values)} far-field values for a matrix "
                             f"of {len(self._far)}")
        self._far.FV().NumPy()[:] = values
        self._select(near)

    def AssembleLinearization(self, x) -> None:
        if self._far is None:
            self.split.AssembleLinearization(x)
            return
        self.near.AssembleLinearization(x)
        mat = self.split.mat.AsVector()
        mat.data = self._far + self.near.mat.AsVector()
        self.split.add_quadratic_hessian(x, self.split.mat)


def _on_elements(split: SplitEnergyForm, n_elements: int):
    """A ``BilinearForm`` of ``split``'s nonlinear part whose integrators are restricted to the
    elements set in the returned ``BitArray`` (all at first)."""
    elements = ngs.BitArray(n_elements)
    elements.Set()
    form = ngs.BilinearForm(split.space, symmetric=True)
    form += ngs.Variation(split.nonlinear_density * split.dx)
    for integrator in form.integrators:
        integrator.SetDefinedOnElements(elements)
    return form, elements


def _select(bits: ngs.BitArray, mask: np.ndarray) -> None:
    """``bits`` := the elements of ``mask``."""
    bits.Clear()
    for i in np.flatnonzero(mask):
        bits.Set(int(i))


def _same_key(a, b) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(p, q) if isinstance(p, np.ndarray) or isinstance(q, np.ndarray)
        else p == q for p, q in zip(a, b))


def _same_pattern(a, b) -> bool:
    if a.nze != b.nze or a.height != b.height:
        return False
    _, ca, pa = a.CSR()
    _, cb, pb = b.CSR()
    return bool(np.array_equal(np.asarray(ca), np.asarray(cb))
                and np.array_equal(np.asarray(pa), np.asarray(pb)))
