"""The state of the discrete model: the spaces, the fields of the current step and of the last
accepted ones, the viscous strain at the quadrature points, and their checkpoint arrays."""
from __future__ import annotations

import ngsolve as ngs
import numpy as np

from ..viscous import ViscousStrain


class FieldState:
    """Spaces and fields on ``mesh``: the displacement ``u`` (H1, vector-valued for a
    membrane) and the phase field ``d`` (H1) with the accepted states ``u_n``, ``d_n``,
    ``d_(n-1)`` and ``d_(n-2)`` (predictor, BDF2), and ``Cv`` (:class:`~ngvpf.viscous.
    ViscousStrain`, its own accepted states included)."""

    def __init__(self, mesh, kinematics, discretisation, u_dirichlet: dict,
                 d_dirichlet: str = ""):
        self.mesh = mesh
        if kinematics.dim == 1:
            self.V = ngs.H1(mesh, order=discretisation.order_u, **u_dirichlet)
        else:
            self.V = ngs.VectorH1(mesh, order=discretisation.order_u, **u_dirichlet)
        self.D = ngs.H1(mesh, order=discretisation.order_d,
                        **({"dirichlet": d_dirichlet} if d_dirichlet else {}))
        self.u = ngs.GridFunction(self.V, name="u")
        self.u_n = ngs.GridFunction(self.V, name="u_n")
        self.d = ngs.GridFunction(self.D, name="d")
        self.d_n = ngs.GridFunction(self.D, name="d_n")
        self.d_prev_gf = ngs.GridFunction(self.D, name="d_prev")
        self.d_prev = self.d_prev_gf.vec             # d_(n-1)
        self.d_prev2 = np.zeros(self.D.ndof)          # d_(n-2): quadratic predictor
        self.cv = ViscousStrain(mesh, kinematics, discretisation.irs_order)
        self.free_u = self.V.FreeDofs()
        self.free_d = np.array(list(self.D.FreeDofs()), dtype=bool)
        #: the upper bound of d
        self.upper = np.ones(self.D.ndof)

    def accept(self) -> None:
        """The current fields become the accepted state."""
        self.u_n.vec.data = self.u.vec
        self.d_prev2[:] = self.d_prev.FV().NumPy()
        self.d_prev.data = self.d_n.vec
        self.d_n.vec.data = self.d.vec
        self.cv.accept()

    def restore(self) -> None:
        """Back to the accepted state (a rejected attempt)."""
        self.u.vec.data = self.u_n.vec
        self.d.vec.data = self.d_n.vec
        self.cv.restore()

    def predict_damage(self, theta: float, d_max: float = 1.0, rho: float | None = None) -> None:
        """Start the step from ``d_n + theta (d_n - d_(n-1))`` within ``[d_n, max(d_n, d_max)]``
        (free dofs): with ``d_max < 1`` the extrapolation does not break a node that is not
        broken yet; ``d_max = 0`` leaves ``d = d_n``.

        With ``rho = (t_(n-1) - t_(n-2)) / (t_n - t_(n-1))`` the extrapolation is the
        quadratic through ``d_(n-2)``, ``d_(n-1)``, ``d_n`` (Newton's form, time in units of
        the last step, ``theta`` ahead of ``t_n``)::

            d_n + theta D1 + theta (theta + 1) D2,
            D1 = d_n - d_(n-1),  D2 = (D1 - (d_(n-1) - d_(n-2)) / rho) / (1 + rho),

        within the same bounds."""
        dn = self.d_n.vec.FV().NumPy()
        d = self.d.vec.FV().NumPy()
        d1 = self.d_prev.FV().NumPy()
        D1 = dn - d1
        guess = dn + theta * D1
        if rho is not None:
            guess += (theta * (theta + 1.0) / (1.0 + rho)) * (D1 - (d1 - self.d_prev2) / rho)
        guess = np.clip(guess, dn, np.maximum(dn, min(d_max, 1.0)))
        d[self.free_d] = guess[self.free_d]

    def non_finite_field(self) -> str | None:
        """The name of a field of the current state (``u``, ``d``, ``Cv``) with a non-finite
        value, or ``None``."""
        for name, vec in (("u", self.u.vec), ("d", self.d.vec), ("Cv", self.cv.gf.vec)):
            if not np.all(np.isfinite(vec.FV().NumPy())):
                return name
        return None

    def dofs(self) -> dict:
        return {"u": self.V.ndof, "d": self.D.ndof, "cv_points": self.cv.scalar_space.ndof}

    def arrays(self) -> dict:
        """Copies of the accepted state (for checkpoints)."""
        return {"u": self.u_n.vec.FV().NumPy().copy(), "d": self.d_n.vec.FV().NumPy().copy(),
                "cv": self.cv.gf_n.vec.FV().NumPy().copy(),
                "d_prev": self.d_prev.FV().NumPy().copy(), "d_prev2": self.d_prev2.copy(),
                "cv_prev": self.cv.gf_prev.vec.FV().NumPy().copy()}

    def set_arrays(self, f: dict) -> None:
        """Restore :meth:`arrays` (the current fields too)."""
        for vecs, key in (((self.u.vec, self.u_n.vec), "u"), ((self.d.vec, self.d_n.vec), "d"),
                          ((self.cv.gf.vec, self.cv.gf_n.vec), "cv"),
                          ((self.d_prev,), "d_prev"), ((self.cv.gf_prev.vec,), "cv_prev")):
            for v in vecs:
                if len(f[key]) != len(v):
                    raise ValueError(f"checkpoint field {key!r} has {len(f[key])} values, "
                                     f"the space {len(v)}")
                v.FV().NumPy()[:] = f[key]
        self.d_prev2[:] = f["d_prev2"]
