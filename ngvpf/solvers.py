"""The two solvers of a staggered step: Newton on the displacement energy and the
bound-constrained damage step.

Both raise :class:`SolverError` when they do not converge; the caller (the time stepper)
cuts the time step and retries.  Nothing here prints a warning and carries on.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import ngsolve as ngs
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


class SolverError(RuntimeError):
    """A solver did not converge, met a non-finite value or an inverted element."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail
        #: work counts of the failed solve (:data:`COUPLED_WORK`), where the solver kept them
        self.work: dict | None = None


@dataclass
class Timers:
    """Wall time spent per kind of work (seconds), summed over a step."""

    assembly: float = 0.0
    factorisation: float = 0.0
    #: the viscous strain: the step's base tensor, a KLP material's point data, the update
    cv_update: float = 0.0
    damage: float = 0.0
    other: float = 0.0

    def reset(self) -> None:
        self.assembly = self.factorisation = self.cv_update = self.damage = self.other = 0.0

    def as_dict(self) -> dict[str, float]:
        return {"t_assembly": self.assembly, "t_factorisation": self.factorisation,
                "t_cv_update": self.cv_update, "t_damage": self.damage}


#: relative size (of the energy) below which a negative Newton decrement is round-off of an
#: ill-conditioned Hessian (the residual stiffness k = 1e-6 of broken elements), not a
#: direction of negative curvature: the iterate is then stationary to the attainable accuracy
NOISE_FLOOR = 1e-10


# ---------------------------------------------------------------------------------------------
# the line search of both Newton methods
# ---------------------------------------------------------------------------------------------
def backtrack(form, x, direction, trial, energy: float, dec: float, quadratic: bool,
              admissible=None, project=None,
              max_halvings: int = 30) -> tuple[float, float, int] | None:
    """Backtracking along ``x + step * direction``, ``step = 1, 1/2, ...``: a trial point
    (projected by ``project(trial)`` if given) is accepted when it is admissible and its energy
    is finite and at most ``energy`` plus round-off; with ``quadratic`` (a predicted decrease
    ``dec`` in the quadratic regime) the full step is accepted without the energy, at
    ``energy - dec/2``.  Returns ``(step, energy at the trial point, halvings)`` with ``trial``
    holding the point, or ``None`` when no step of the ``max_halvings`` is accepted."""
    step = 1.0
    for k in range(max_halvings):
        trial.data = x + step * direction
        if project is not None:
            project(trial)
        if admissible is None or admissible(trial):
            if quadratic and step == 1.0:
                return step, energy - 0.5 * dec, k
            e_new = form.Energy(trial)
            if math.isfinite(e_new) and e_new <= energy + 1e-13 * max(abs(energy), 1.0):
                return step, e_new, k
        step *= 0.5
    return None


# ---------------------------------------------------------------------------------------------
# Newton on the displacement energy
# ---------------------------------------------------------------------------------------------
@dataclass
class NewtonInfo:
    iterations: int
    decrement: float       # squared Newton decrement of the last iteration
    energy: float


class EnergyNewton:
    """Newton's method with a backtracking line search for ``min_u E(u)``.

    ``form`` is a symmetric BilinearForm holding ``Variation(E*dx)``; its linearisation is the
    Hessian and ``Apply`` the gradient.  A trial point is accepted only if the energy is finite
    and does not increase beyond round-off, and ``admissible(vec)`` holds (no inverted
    element).  Convergence: squared Newton decrement ``w . r <= tol * max(|E|, 1)``.

    The factorisation pattern is reused between iterations and calls (``Update()`` of the
    direct solver) as long as the matrix object is the same.
    """

    def __init__(self, form, gfu, freedofs, tol, maxit, inverse="sparsecholesky",
                 admissible=None, timers: Timers | None = None, max_halvings=30):
        self.form, self.gfu, self.freedofs = form, gfu, freedofs
        self.tol, self.maxit, self.inverse = tol, maxit, inverse
        self.admissible = admissible
        self.timers = timers if timers is not None else Timers()
        self.max_halvings = max_halvings
        self.inv = None
        self._mat = None
        self.r = gfu.vec.CreateVector()
        self.w = gfu.vec.CreateVector()
        self.trial = gfu.vec.CreateVector()

    def _factorise(self):
        t0 = time.perf_counter()
        mat = self.form.mat
        if self.inv is not None and mat is self._mat and self.inverse == "sparsecholesky":
            self.inv.Update()
        else:
            self.inv = mat.Inverse(self.freedofs, inverse=self.inverse)
            self._mat = mat
        self.timers.factorisation += time.perf_counter() - t0

    def solve(self) -> NewtonInfo:
        """Minimise from the current ``gfu``; returns the iterations (Hessian assemblies)."""
        form, u, r, w, trial = self.form, self.gfu.vec, self.r, self.w, self.trial
        energy = form.Energy(u)
        if not math.isfinite(energy):
            raise SolverError("non-finite energy", "at the Newton start point")
        assembled = 0
        dec = math.inf
        r_at_u = False                # r already holds the gradient at u (end of an iteration)
        while True:
            t0 = time.perf_counter()
            form.AssembleLinearization(u)
            if not r_at_u:
                form.Apply(u, r)
            self.timers.assembly += time.perf_counter() - t0
            assembled += 1
            self._factorise()
            t0 = time.perf_counter()
            w.data = self.inv * r
            dec = ngs.InnerProduct(w, r)
            self.timers.factorisation += time.perf_counter() - t0
            if not math.isfinite(dec):
                raise SolverError("non-finite Newton step", f"iteration {assembled}")
            if abs(dec) <= self.tol * max(abs(energy), 1.0):
                return NewtonInfo(assembled, abs(dec), energy)
            if -NOISE_FLOOR * max(abs(energy), 1.0) <= dec < 0:
                # w.r of an ill-conditioned system (residual stiffness in broken elements) at
                # its round-off level: a stationary point to the attainable accuracy
                return NewtonInfo(assembled, abs(dec), energy)
            if assembled > self.maxit:
                break
            if dec < 0:
                raise SolverError("indefinite Newton system",
                                  f"iteration {assembled}, w.r = {dec:.3e}")
            t0 = time.perf_counter()
            # in the quadratic regime (tiny decrement) the full step is taken without the energy
            # comparison; it must still be admissible
            quadratic = abs(dec) <= 1e-8 * max(abs(energy), 1.0)
            w.FV().NumPy()[:] *= -1.0    # the descent direction
            found = backtrack(form, u, w, trial, energy, dec, quadratic, self.admissible,
                              max_halvings=self.max_halvings)
            if found is None:
                self.timers.assembly += time.perf_counter() - t0
                raise SolverError("line search failed",
                                  f"iteration {assembled}, no admissible descent after "
                                  f"{self.max_halvings} halvings (decrement {dec:.3e})")
            _, e_new, _ = found
            u.data = trial
            energy = e_new
            # converged already?  The decrement with the Hessian just factorised is a sharp
            # estimate near the solution and saves the assembly of a final check.
            form.Apply(u, r)
            r_at_u = True
            self.timers.assembly += time.perf_counter() - t0
            t0 = time.perf_counter()
            w.data = self.inv * r
            dec = ngs.InnerProduct(w, r)
            self.timers.factorisation += time.perf_counter() - t0
            if math.isfinite(dec) and abs(dec) <= self.tol * max(abs(energy), 1.0):
                return NewtonInfo(assembled, abs(dec), energy)
        raise SolverError("Newton did not converge",
                          f"{self.maxit} iterations, squared decrement {abs(dec):.3e} > "
                          f"{self.tol:.1e} * max(|E|, 1) = {self.tol * max(abs(energy), 1):.3e}")


# ---------------------------------------------------------------------------------------------
# bound-constrained damage step (primal-dual active set)
# ---------------------------------------------------------------------------------------------
@dataclass
class DamageInfo:
    iterations: int
    kkt: float
    n_inactive: int
    n_upper: int


def _entries(mat):
    """Row, column and value of every stored entry of the sparse matrix ``mat``, in storage
    order (that of ``mat.AsVector()``)."""
    vals, cols, indptr = mat.CSR()
    indptr = np.asarray(indptr).astype(np.int64)
    rows = np.repeat(np.arange(len(indptr) - 1, dtype=np.int64), np.diff(indptr))
    return rows, np.asarray(cols).astype(np.int64), np.asarray(vals)


def _csr(mat, n) -> sp.csr_matrix:
    """The NGSolve sparse matrix ``mat`` (``n`` x ``n``) as a scipy CSR matrix, from its own
    compressed rows (no sorting of coordinates)."""
    vals, cols, ptr = mat.CSR()
    return sp.csr_matrix((np.array(vals), np.array(cols), np.array(ptr)), shape=(n, n))


def primal_dual_active_set(K: sp.csr_matrix, r0: np.ndarray, d0: np.ndarray, lower: np.ndarray,
                           upper: np.ndarray, free: np.ndarray, tol: float,
                           maxit: int) -> tuple[np.ndarray, int, float, int, int]:
    """Minimise the quadratic ``q(d) = q(d0) + r0.(d - d0) + 1/2 (d - d0).K(d - d0)`` subject to
    ``lower <= d <= upper`` on the ``free`` entries (the others stay at ``d0``).

    Primal-dual active set (semismooth Newton on the complementarity function): with the
    gradient ``r = r0 + K (d - d0)`` and ``c = diag K``, the lower active set is
    ``{d - r/c < lower}``, the upper one ``{d - r/c > upper}``, and the inactive entries solve
    ``r = 0`` with the active ones at their bounds.  It stops when the sets repeat and the KKT
    residual ``max |d - clip(d - r/c, lower, upper)|`` is below ``tol``.

    Returns ``(d, iterations, kkt, n_inactive, n_upper)``; raises :class:`SolverError` after
    ``maxit`` iterations.
    """
    c = K.diagonal()
    if np.any(c[free] <= 0):
        raise SolverError("damage Hessian not positive", "non-positive diagonal entry")
    d = np.where(free, np.clip(d0, lower, upper), d0)
    prev = None
    kkt = math.inf
    for it in range(1, maxit + 1):
        r = r0 + K @ (d - d0)
        proj = d - r / c
        act_lo = free & (proj < lower)
        act_up = free & (proj > upper) & ~act_lo
        inact = free & ~act_lo & ~act_up
        kkt = float(np.max(np.abs(d - np.clip(proj, lower, upper))[free], initial=0.0))
        key = (act_lo.tobytes(), act_up.tobytes())
        if key == prev and kkt <= tol:
            return d, it - 1, kkt, int(inact.sum()), int(act_up.sum())
        prev = key
        dn = d.copy()
        dn[act_lo] = lower[act_lo]
        dn[act_up] = upper[act_up]
        idx = np.flatnonzero(inact)
        if idx.size:
            # r(dn) restricted to the inactive set must vanish
            rhs = -(r0 + K @ (dn - d0))[idx]
            Kii = K[idx][:, idx].tocsc()
            try:
                delta = spla.spsolve(Kii, rhs) if idx.size > 1 else rhs / Kii.toarray()[0]
            except RuntimeError as err:  # singular factor
                raise SolverError("damage step failed", str(err)) from err
            dn[idx] += np.ravel(delta)
        if not np.all(np.isfinite(dn)):
            raise SolverError("non-finite damage", f"active-set iteration {it}")
        d = dn
    raise SolverError("damage step did not converge",
                      f"{maxit} active-set iterations, KKT residual {kkt:.3e} > {tol:.1e}")


# ---------------------------------------------------------------------------------------------
# coupled (u, d) minimisation: projected Newton with an active set on d
# ---------------------------------------------------------------------------------------------
#: the work counts of a coupled solve (fields of :class:`CoupledInfo`, history columns
#: ``coupled_<name>``)
COUPLED_WORK = ("factorisations", "halvings", "short_steps", "chords", "negative_curvature",
                "local_iterations", "local_failures", "refreshes")


@dataclass
class CoupledInfo:
    """What one coupled solve did: Newton iterations (Hessian assemblies), the final decrement
    and active-set size, and where the work went: ``factorisations`` (one per inner
    active-set iteration of the step's quadratic model, :meth:`ProjectedNewton._qp_step`),
    ``halvings`` (step-length halvings of the line search, each an energy evaluation),
    ``short_steps`` (iterations that took a step shorter than 1), ``chords`` (chord steps,
    :meth:`ProjectedNewton._chord`), ``negative_curvature`` (iterations that left a point
    of negative curvature, :attr:`ProjectedNewton.negative_curvature`), and the Newton
    iterations and failures of the local solve before it
    (:meth:`ngvpf.model.schemes.CoupledScheme.solve`; not in ``iterations``), and the whole
    assemblies of the Hessian of a near-field solve (``scheme.hessian_radius``,
    :class:`~ngvpf.forms.NearFieldHessian`; 0 without it)."""

    iterations: int
    decrement: float
    n_active: int
    factorisations: int = 0
    halvings: int = 0
    short_steps: int = 0
    chords: int = 0
    negative_curvature: int = 0
    local_iterations: int = 0
    local_failures: int = 0
    refreshes: int = 0


class _SubmatrixSolve(ngs.BaseMatrix):
    """``y = K[idx, idx]^-1 x[idx]`` on the entries ``idx``, zero on the others, from scipy
    LU factors ``lu`` (:meth:`ProjectedNewton._submatrix_inverse`)."""

    def __init__(self, lu, idx, n):
        super().__init__()
        self.lu, self.idx, self.n = lu, idx, n

    def Mult(self, x, y):
        ya = y.FV().NumPy()
        ya[:] = 0.0
        ya[self.idx] = self.lu.solve(x.FV().NumPy()[self.idx])

    def Height(self):
        return self.n

    def Width(self):
        return self.n

    def CreateColVector(self):
        return ngs.BaseVector(self.n)

    def CreateRowVector(self):
        return ngs.BaseVector(self.n)


class ProjectedNewton:
    """Projected Newton method for ``min E(u, d)`` subject to ``lower <= d <= upper``.

    ``form`` holds ``Variation(E)`` on the compound space ``(u, d)``; ``d`` occupies the dofs
    ``offset:offset + n_d``.  Each iteration assembles the coupled Hessian, fixes the d-dofs
    that sit on a bound with the gradient pushing outwards (the active set), solves the Newton
    system on the others, and searches along the projected path ``P(x - alpha p)`` for a
    decrease of ``E`` with an admissible displacement.  Converged when the squared Newton
    decrement is below ``tol * max(|E|, 1)`` and the active set has settled.

    An indefinite system (the Newton step ``p`` with ``p . K p = -r . p < 0``, beyond
    round-off) raises :class:`SolverError`, and the caller cuts the step or falls back to the
    staggered scheme, unless ``negative_curvature`` is set.  Then ``-p``, along which the
    energy falls at first and second order (``-r . p < 0`` and ``p . K p < 0``), is searched
    instead, always with the energy comparison; the iteration goes on from the lower point
    and converges, if it does, to a minimiser, not to the saddle it left.  Such a solve ends
    in a state of lower energy than the path it came from: an instability of the
    displacement at (nearly) fixed damage, whose released energy no dissipation term of the
    model accounts for (the time stepper books it, :class:`ngvpf.stepper.Stepper`).

    Near the solution an iteration is cheaper without a new Hessian: once a full step has cut
    the decrement by ``chord_entry`` (3e-2) or more, up to ``chord_steps`` (5) chord steps
    with the last factorisation follow (a gradient and a solve each, about a sixth of an
    iteration), as long as each shrinks the decrement by ``chord_rate`` (0.3) and keeps the
    active set; the convergence test is the same.

    A full step whose predicted decrease is below ``quadratic_below`` (1e-8) times
    ``max(|E|, 1)`` is taken without comparing energies (the quadratic regime: an energy
    integration would confirm a decrease of at most 5e-9 |E|); it must still be admissible,
    and the next iteration's decrement checks it.

    At convergence, the step already computed at the accepted point (the Newton step of an
    iteration whose start passes the test, or ``-K0^-1 r`` after a step or chord step) is
    taken as well, if it is in the quadratic regime and admissible
    (:meth:`_last_correction`): a vector update that leaves the solution a step closer to the
    exact one, so that start points good enough to pass the test at once do not err to the
    same side step after step.

    From the second iteration on, the active set of the step's quadratic model starts from
    the previous iteration's final one (``qp_warm``; off: from the bounds the point sits on),
    which is right or nearly so near the solution.  The measurements that chose these
    constants are in ``docs/numerics.md``.
    """

    def __init__(self, form, gfx, freedofs: np.ndarray, offset: int, n_d: int, tol: float,
                 maxit: int, inverse="sparsecholesky", admissible=None,
                 timers: Timers | None = None, max_halvings=30, chord_steps=5,
                 pattern_rings=3, chord_entry=3e-2, chord_rate=0.3, quadratic_below=1e-8,
                 qp_warm=True, max_qp=50, small_systems=False):
        self.form, self.gfx = form, gfx
        self.free = freedofs.copy()
        self.offset, self.n_d = offset, n_d
        self.tol, self.maxit, self.inverse = tol, maxit, inverse
        self.admissible = admissible
        self.timers = timers if timers is not None else Timers()
        self.max_halvings = max_halvings
        self.r = gfx.vec.CreateVector()
        self.p = gfx.vec.CreateVector()
        self.trial = gfx.vec.CreateVector()
        self._Ks = gfx.vec.CreateVector()
        self._inv = None
        self._inv_key = None
        # factorisation on a fixed pattern (see inverse_on): the live d-dofs, the copy of the
        # Hessian that is factorised, its entries that touch live d-dofs, and counters
        self.pattern_rings = pattern_rings
        self._pattern = None
        self._live = None
        self._copy = None
        self._touch = None
        self._adj_dd = None
        self.symbolic = 0
        self.numeric = 0
        self.max_qp = max_qp
        self.qp_warm = qp_warm
        # chord steps near the solution (see _chord); chords counts them over the solver's life
        self.chord_steps = chord_steps
        self.chord_entry = chord_entry
        self.chord_rate = chord_rate
        self.chords = 0
        # below this decrement (relative to max(|E|, 1)) the full step is taken without the
        # energy comparison (the quadratic regime; see the class docstring)
        self.quadratic_below = quadratic_below
        # leave points of negative curvature along -p instead of raising (set per solve by
        # the caller, see the class docstring)
        self.negative_curvature = False
        # per-iteration record for diagnosis (None: off; a list: one dict per iteration with
        # the relative decrement, step length, active-set size and change, appended)
        self.trace = None
        # work of the current solve (returned in CoupledInfo)
        self._work = dict.fromkeys(COUPLED_WORK, 0)
        self._r_chord = gfx.vec.CreateVector()
        self._w_chord = gfx.vec.CreateVector()
        # factorise the Hessian on the free dofs with scipy's SuperLU on the extracted
        # submatrix instead of NGSolve's sparse Cholesky on the whole matrix (see inverse_on):
        # for a solve over a small patch of a large mesh
        self.small_systems = small_systems
        self._diag_key = None
        self._diag_pos = None

    def inverse_on(self, mask: np.ndarray) -> ngs.BaseMatrix:
        """Inverse of the Hessian on the free dofs ``mask`` (zero on the others).

        With ``sparsecholesky`` and ``pattern_rings > 0`` the factorised pattern does not
        follow the active set, which changes at almost every factorisation as the tip moves.
        It holds the free u-dofs and the *live* d-dofs: the free d-dofs of ``mask`` and
        ``pattern_rings`` rings of neighbours around them.  A live d-dof that ``mask`` fixes is
        eliminated in a copy of the Hessian (its row and column replaced by the identity's)
        and the result is projected on ``mask``: exactly the inverse of the Hessian on
        ``mask``.  The symbolic analysis (ordering, fill) is redone only when a free d-dof
        falls outside the live set or the matrix object changes; otherwise a numeric update
        (``Update()``) of the same pattern.
        """
        mat = self.form.mat
        if self.small_systems:
            return self._submatrix_inverse(mat, mask)
        if self.inverse != "sparsecholesky" or self.pattern_rings <= 0:
            # the pattern follows the mask: a numeric update only for a repeated mask
            same = (self._inv is not None and self.inverse == "sparsecholesky"
                    and self._inv_key is mat and np.array_equal(mask, self._pattern))
            if same:
                self._inv.Update()
                self.numeric += 1
            else:
                self._inv = mat.Inverse(ngs.BitArray(mask), inverse=self.inverse)
                self._inv_key, self._pattern = mat, mask.copy()
                self.symbolic += 1
            return self._inv
        sl = slice(self.offset, self.offset + self.n_d)
        free_d = mask[sl]
        new = (self._inv is None or self._inv_key is not mat
               or not np.array_equal(mask[:self.offset], self._pattern[:self.offset])
               or bool((free_d & ~self._live).any()))
        if new:
            self._new_pattern(mat, mask)
        else:
            self._copy.AsVector().data = mat.AsVector()
        # eliminate the live d-dofs that mask fixes
        vals = self._copy.AsVector().FV().NumPy()
        fixed = np.zeros(len(mask), dtype=bool)
        fixed[self.offset:self.offset + self.n_d] = self._live & ~free_d
        rows, cols, where = self._touch
        hit = fixed[rows] | fixed[cols]
        vals[where[hit]] = np.where(rows[hit] == cols[hit], 1.0, 0.0)
        if new:
            self._inv = self._copy.Inverse(ngs.BitArray(self._pattern), inverse="sparsecholesky")
            self.symbolic += 1
        else:
            self._inv.Update()
            self.numeric += 1
        return ngs.Projector(ngs.BitArray(mask), True) @ self._inv

    def _submatrix_inverse(self, mat, mask):
        """Inverse on ``mask`` from the LU factors of the extracted submatrix (``small_systems``:
        NGSolve's sparse Cholesky on a mask of a few thousand dofs still works on the whole
        matrix (tens of milliseconds on 55k dofs); the extraction is proportional to the
        submatrix)."""
        n = mat.height
        K = _csr(mat, n)
        idx = np.flatnonzero(mask)
        try:
            lu = spla.splu(K[idx][:, idx].tocsc())
        except RuntimeError as err:            # exactly singular
            raise SolverError("factorisation failed", str(err)) from err
        self.numeric += 1
        return _SubmatrixSolve(lu, idx, n)

    def _new_pattern(self, mat, mask):
        """Live set and pattern for :meth:`inverse_on`: the free d-dofs of ``mask`` grown by
        ``pattern_rings`` rings of the d-d coupling graph (the Hessian's), within the free dofs."""
        sl = slice(self.offset, self.offset + self.n_d)
        rows, cols, _ = _entries(mat)
        if self._adj_dd is None or self._inv_key is not mat:
            dd = (rows >= self.offset) & (cols >= self.offset)
            self._adj_dd = sp.csr_matrix((np.ones(int(dd.sum())), (rows[dd] - self.offset,
                                          cols[dd] - self.offset)), shape=(self.n_d, self.n_d))
        grow = mask[sl].astype(float)
        for _ in range(self.pattern_rings):
            grow = grow + self._adj_dd @ grow
        self._live = (grow > 0.0) & self.free[sl]
        self._pattern = mask.copy()
        self._pattern[sl] = self._live
        live = np.zeros(len(mask), dtype=bool)
        live[sl] = self._live
        where = np.flatnonzero(live[rows] | live[cols])
        self._touch = (rows[where], cols[where], where)
        self._copy = mat.CreateMatrix()          # a copy, values included
        # the matrix object itself, not its id: held here, its Python wrapper stays the same
        # object from call to call (an id of a freed wrapper may not be)
        self._inv_key = mat

    def _project(self, vec, lower, upper):
        a = vec.FV().NumPy()
        sl = slice(self.offset, self.offset + self.n_d)
        fd = self.free[sl]
        d = a[sl]
        d[fd] = np.clip(d[fd], lower[fd], upper[fd])

    def _diagonal(self) -> np.ndarray:
        mat = self.form.mat
        if self._diag_key is not mat:
            # the storage positions of the diagonal, for as long as the matrix is the same
            rows, cols, _ = _entries(mat)
            on = np.flatnonzero(rows == cols)
            self._diag_pos = (rows[on], on)
            self._diag_key = mat
        diag = np.zeros(mat.height)
        where, pos = self._diag_pos
        diag[where] = mat.AsVector().FV().NumPy()[pos]
        return diag

    def _qp_step(self, d, rd, lower, upper, step, Ks, guess=None):
        """Newton step as the solution of the box-constrained quadratic model
        ``min r.s + 1/2 s.K s`` with ``lower <= d + s_d <= upper`` (primal-dual active set on the
        d-dofs; each inner iteration is a factorisation with the current free set, no
        assembly).  The first active sets are ``guess`` (the previous iteration's final ones)
        or, without it, the bounds the point sits on with the gradient pushing outwards.
        Returns the final active sets and the factorisation."""
        sl = slice(self.offset, self.offset + self.n_d)
        fd = self.free[sl]
        c = np.maximum(self._diagonal()[sl], 1e-300)
        if guess is not None:
            lo, up = guess            # a previous result: free d-dofs only, disjoint
        else:
            lo = fd & (d <= lower) & (rd > 0)
            up = fd & (d >= upper) & (rd < 0)
        r, sv = self.r, step
        for _ in range(self.max_qp):
            mask = self.free.copy()
            mask[sl] &= ~(lo | up)
            sa = sv.FV().NumPy()
            sa[:] = 0.0
            sd = sa[sl]
            sd[lo] = (lower - d)[lo]
            sd[up] = (upper - d)[up]
            t0 = time.perf_counter()
            inv = self.inverse_on(mask)
            if lo.any() or up.any():
                Ks.data = self.form.mat * sv
                Ks.data += r
            else:
                Ks.data = r
            sv.data -= inv * Ks
            Ks.data = self.form.mat * sv
            Ks.data += r                       # gradient of the model at s
            self.timers.factorisation += time.perf_counter() - t0
            g = Ks.FV().NumPy()[sl]
            sd = sv.FV().NumPy()[sl]
            z = d + sd - g / c
            lo_new = fd & (z < lower)
            up_new = fd & (z > upper) & ~lo_new
            self._work["factorisations"] += 1
            if np.array_equal(lo_new, lo) and np.array_equal(up_new, up):
                return lo, up, inv
            lo, up = lo_new, up_new
        raise SolverError("coupled Newton: active set of the step did not settle",
                          f"{self.max_qp} inner iterations")

    def _chord(self, x, r, inv, active, dec, energy, lower, upper):
        """Chord steps ``x <- P(x - K0^-1 r)`` with the last factorisation ``K0``, taken instead
        of a new assembly and factorisation once Newton contracts fast (a full step cut the
        decrement by ``chord_entry``): each costs a gradient and a solve.  Returns the
        decrement once it is below the tolerance, or ``None`` (``x`` and ``r`` at the last
        accepted chord point) when a step does not shrink it by ``chord_rate``, changes the
        active set or is not admissible; Newton then continues from there."""
        trial, w = self.trial, self._Ks
        sl = slice(self.offset, self.offset + self.n_d)
        fd = self.free[sl]
        r_trial = self._r_chord
        for _ in range(self.chord_steps):
            t0 = time.perf_counter()
            trial.data = x - w                        # w = K0^-1 r from the caller / last step
            self.timers.factorisation += time.perf_counter() - t0
            self._project(trial, lower, upper)
            if self.admissible is not None and not self.admissible(trial):
                return None
            t0 = time.perf_counter()
            self.form.Apply(trial, r_trial)
            self.timers.assembly += time.perf_counter() - t0
            ta, ra = trial.FV().NumPy(), r_trial.FV().NumPy()
            dn, rdn = ta[sl], ra[sl]
            act = fd & (((dn <= lower) & (rdn > 0)) | ((dn >= upper) & (rdn < 0)))
            if not np.array_equal(act, active):
                return None
            t0 = time.perf_counter()
            self._w_chord.data = inv * r_trial
            dec_new = ngs.InnerProduct(self._w_chord, r_trial)
            self.timers.factorisation += time.perf_counter() - t0
            if not (math.isfinite(dec_new) and 0 <= dec_new <= self.chord_rate * dec):
                return None
            x.data = trial
            r.data = r_trial
            w.data = self._w_chord
            self.chords += 1
            self._work["chords"] += 1
            dec = dec_new
            if dec <= self.tol * max(abs(energy), 1.0):
                self._last_correction(x, w, -1.0, dec, energy, lower, upper)
                return dec
        return None

    def _last_correction(self, x, w, sign, dec, energy, lower, upper):
        """At convergence, take the step ``x <- P(x + sign w)`` already computed there (the
        Newton step, or ``-K0^-1 r`` with the last factorisation) if it is in the quadratic
        regime and admissible (``dec``: the squared decrement at ``x``; see the class
        docstring)."""
        if not 0.0 < dec <= self.quadratic_below * max(abs(energy), 1.0):
            return
        trial = self.trial
        trial.data = x + sign * w
        self._project(trial, lower, upper)
        if self.admissible is None or self.admissible(trial):
            x.data = trial

    @property
    def work(self) -> dict:
        """The work counts (:data:`COUPLED_WORK`) of the last solve, also of one that
        failed."""
        return dict(self._work)

    def solve(self, lower: np.ndarray, upper: np.ndarray) -> CoupledInfo:
        form, x, r, trial = self.form, self.gfx.vec, self.r, self.trial
        sv, Ks = self.p, self._Ks
        work = self._work = dict.fromkeys(self._work, 0)
        sl = slice(self.offset, self.offset + self.n_d)
        fd = self.free[sl]
        self._project(x, lower, upper)
        energy = form.Energy(x)
        if not math.isfinite(energy):
            raise SolverError("non-finite energy", "at the coupled Newton start point")
        dec = math.inf
        r_at_x = False                # r already holds the gradient at x (end of an iteration)
        lo = up = None                # the last quadratic model's active bounds
        for it in range(1, self.maxit + 1):
            t0 = time.perf_counter()
            form.AssembleLinearization(x)
            if not r_at_x:
                form.Apply(x, r)
            self.timers.assembly += time.perf_counter() - t0
            xa = x.FV().NumPy()
            d, rd = xa[sl].copy(), r.FV().NumPy()[sl].copy()
            lo, up, inv = self._qp_step(d, rd, lower, upper, sv, Ks,
                                        guess=(lo, up) if it > 1 and self.qp_warm else None)
            dec = -ngs.InnerProduct(sv, r)        # predicted first-order decrease
            if not math.isfinite(dec):
                raise SolverError("non-finite coupled Newton step", f"iteration {it}")
            flipped = dec < -NOISE_FLOOR * max(abs(energy), 1.0)
            if flipped and not self.negative_curvature:
                raise SolverError("indefinite coupled Hessian", f"iteration {it}, r.s = {-dec:.3e}")
            if flipped:
                # s.K s = -r.s < 0: along -s the energy falls at first and second order
                sv.FV().NumPy()[:] *= -1.0
                dec = -dec
                work["negative_curvature"] += 1
            elif abs(dec) <= self.tol * max(abs(energy), 1.0) or dec < 0:
                # (a negative decrement above the noise floor: round-off, see EnergyNewton)
                self._last_correction(x, sv, 1.0, dec, energy, lower, upper)
                return CoupledInfo(it, abs(dec), int((lo | up).sum()), **work)
            t0 = time.perf_counter()
            # in the quadratic regime the full step is taken without the energy comparison
            # (never along a direction of negative curvature: no quadratic model holds there)
            quadratic = dec <= self.quadratic_below * max(abs(energy), 1.0) and not flipped
            found = backtrack(form, x, sv, trial, energy, dec, quadratic, self.admissible,
                              lambda v: self._project(v, lower, upper), self.max_halvings)
            if found is None:
                work["halvings"] += self.max_halvings
                self.timers.assembly += time.perf_counter() - t0
                raise SolverError("coupled line search failed",
                                  f"iteration {it}, decrement {dec:.3e}")
            step, e_new, halvings = found
            work["halvings"] += halvings
            x.data = trial
            energy = e_new
            work["short_steps"] += step < 1.0
            # converged already?  With the gradient at the new point and the factorisation of
            # the step's free set (valid if the bounds active there are the same), the decrement
            # is a sharp estimate near the solution and saves the assembly of a final check.
            form.Apply(x, r)
            r_at_x = True             # (the chord steps below keep r and x together)
            self.timers.assembly += time.perf_counter() - t0
            xa, ra = x.FV().NumPy(), r.FV().NumPy()
            dn, rdn = xa[sl], ra[sl]
            act_new = fd & (((dn <= lower) & (rdn > 0)) | ((dn >= upper) & (rdn < 0)))
            same_active = np.array_equal(act_new, lo | up)
            if self.trace is not None:
                self.trace.append({"iteration": it, "decrement": dec / max(abs(energy), 1.0),
                                   "step": step, "active": int((lo | up).sum()),
                                   "active_changed": int((act_new != (lo | up)).sum()),
                                   "negative_curvature": flipped})
            if same_active and not flipped:
                # (the factorisation of an indefinite Hessian gives no decrement estimate)
                t0 = time.perf_counter()
                Ks.data = inv * r
                dec_est = ngs.InnerProduct(Ks, r)
                self.timers.factorisation += time.perf_counter() - t0
                if self.trace is not None:
                    self.trace[-1]["decrement_after"] = dec_est / max(abs(energy), 1.0)
                if math.isfinite(dec_est) and 0 <= dec_est <= self.tol * max(abs(energy), 1.0):
                    self._last_correction(x, Ks, -1.0, dec_est, energy, lower, upper)
                    return CoupledInfo(it, dec_est, int(act_new.sum()), **work)
                if step == 1.0 and self.chord_steps > 0 and dec_est <= self.chord_entry * dec:
                    # a contraction by chord_entry or more: the old Hessian is still a good one
                    before = self.chords
                    done = self._chord(x, r, inv, lo | up, dec_est, energy, lower, upper)
                    if done is not None:
                        return CoupledInfo(it, done, int((lo | up).sum()), **work)
                    if self.chords > before:
                        energy = form.Energy(x)
        raise SolverError("coupled Newton did not converge",
                          f"{self.maxit} iterations, decrement {dec:.3e}")
