"""What P1 membranes allow to do in numpy from the vertex positions (``F`` is constant in a
triangle): ``det F`` per element (the admissibility check of every line search), where a
predictor inverts elements, and ``C`` at the quadrature points of the viscous strain."""
from __future__ import annotations

import ngsolve as ngs
import numpy as np
from scipy.spatial import cKDTree

from ..kinematics import Sym3


def edge_determinants(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """``det[x1 - x0, x2 - x0]`` of the triangles ``tri`` (vertex indices) with vertex
    coordinates ``x`` (twice the signed areas)."""
    e1, e2 = x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]
    return e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]


def edge_matrices(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """``[x1 - x0, x2 - x0]`` (edge vectors as columns) of the triangles ``tri``, shape
    ``(n, 2, 2)``."""
    return np.stack([x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]], axis=2)


class P1Membrane:
    """Triangles ``tri``, vertex coordinates ``X`` and reference determinants ``det_ref`` of a
    P1 membrane, whose displacement dofs are ``u_x`` of vertex ``i`` at ``i`` and ``u_y`` at
    ``nv + i`` (:meth:`of` checks it)."""

    def __init__(self, tri: np.ndarray, X: np.ndarray):
        self.tri, self.X = tri, X
        self.det_ref = edge_determinants(X, tri)
        self.edges_inv = None          # [X1 - X0, X2 - X0]^-1 per triangle (point_strain)
        self.points_by_triangle = None    # (point_strain) unchecked, True or False

    @classmethod
    def of(cls, mesh, V, kinematics, order_u: int) -> P1Membrane | None:
        """The P1 data of the displacement space ``V`` on ``mesh``, or ``None`` where it is not
        a P1 membrane with that dof layout."""
        if kinematics.dim != 2 or order_u != 1 or V.ndof != 2 * mesh.nv:
            return None
        if any(V.GetDofNrs(ngs.NodeId(ngs.VERTEX, i)) != (i, mesh.nv + i)
               for i in range(mesh.nv)):
            return None
        tri = np.array([[v.nr for v in el.vertices] for el in mesh.Elements(ngs.VOL)])
        X = np.array([mesh[ngs.NodeId(ngs.VERTEX, i)].point for i in range(mesh.nv)])
        return cls(tri, X)

    def positions(self, vec) -> np.ndarray:
        """The deformed vertex positions of the displacement vector ``vec``."""
        u = vec.FV().NumPy()
        n = len(self.X)
        return self.X + np.stack([u[:n], u[n:2 * n]], axis=1)

    def jacobians(self, vec) -> np.ndarray:
        """``det F`` per element: ``det[x1 - x0, x2 - x0] / det[X1 - X0, X2 - X0]`` (equal to
        the interpolation at the points, tested, and an order of magnitude faster)."""
        return edge_determinants(self.positions(vec), self.tri) / self.det_ref

    def inversion_taper(self, vec, radius: float) -> np.ndarray:
        """Per displacement dof, ``max(0, 1 - r / radius)`` with ``r`` its vertex's distance
        to the nearest vertex of an element that ``vec`` inverts (``det F <= 0`` or not
        finite): 1 there, 0 from ``radius`` on, and all zeros when nothing inverts."""
        j = self.jacobians(vec)
        bad = np.unique(self.tri[~(np.isfinite(j) & (j > 0.0))].ravel())
        phi = np.zeros(len(self.X))
        if bad.size:
            dist, _ = cKDTree(self.X[bad]).query(self.X, distance_upper_bound=radius)
            near = np.isfinite(dist)
            phi[near] = 1.0 - dist[near] / radius
        return np.concatenate([phi, phi])

    def stored_by_triangle(self, scalar_space, tri=None, edges_inv=None) -> bool:
        """Whether the points of the quadrature-point space ``scalar_space`` are stored
        triangle by triangle, ``npts`` per triangle in the order of ``tri`` (default: the
        mesh's), what :meth:`point_strain` assumes: the interpolated coordinates of every point
        lie in its triangle."""
        tri = self.tri if tri is None else tri
        edges_inv = self.edges_inv if edges_inv is None else edges_inv
        npts, rest = divmod(scalar_space.ndof, len(tri))
        if rest:
            return False
        xy = ngs.GridFunction(ngs.VectorValued(scalar_space, 2))
        xy.Interpolate(ngs.CoefficientFunction((ngs.x, ngs.y)))
        p = xy.vec.FV().NumPy().reshape(2, -1).T.reshape(len(tri), npts, 2)
        lam = np.einsum("eij,epj->epi", edges_inv, p - self.X[tri[:, 0]][:, None, :])
        return bool(np.all(lam >= -1e-9) and np.all(lam.sum(axis=2) <= 1.0 + 1e-9))

    def point_strain(self, vec, kinematics, scalar_space) -> Sym3 | None:
        """``C`` of the displacement ``vec`` at the points of ``scalar_space`` as a
        :class:`~ngvpf.kinematics.Sym3` of numpy arrays (``F = [x1 - x0, x2 - x0] [X1 - X0,
        X2 - X0]^-1`` per triangle, repeated at its points), or ``None`` where the points are
        not stored triangle by triangle."""
        if self.points_by_triangle is None:
            self.edges_inv = np.linalg.inv(edge_matrices(self.X, self.tri))
            self.points_by_triangle = self.stored_by_triangle(scalar_space)
        if not self.points_by_triangle:
            return None
        npts = scalar_space.ndof // len(self.tri)
        Ce = kinematics.right_cauchy_green(edge_matrices(self.positions(vec), self.tri)
                                           @ self.edges_inv)
        return Sym3(*(np.repeat(c, npts) for c in (Ce.t11, Ce.t12, Ce.t22, Ce.t33)))
