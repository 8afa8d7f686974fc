"""The patch of a local solve: the elements around the damage front, and the dofs whose
support lies inside them.

A step of a propagating crack changes the fields most near the tip: there the start point of
Newton's method (the extrapolation of the last steps) is furthest from the solution and the
damage's active set changes, while the far field is predicted well.  On finer bands the tip
sweeps more nodes per step at the same crack advance, and the global Newton iterations it
takes to settle grow with them (``docs/numerics.md``).  A minimisation over the
patch's interior dofs first, with the others fixed at the start point, settles the tip at the
cost of the patch; the global iterations that follow correct the smooth rest
(:class:`ngvpf.model.schemes.CoupledScheme`).
"""
from __future__ import annotations

import ngsolve as ngs
import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree


class FrontPatch:
    """Elements within ``radius`` of the nodes where the damage changes most in a step.

    Parameters
    ----------
    mesh : Mesh
    space : FESpace
        The (compound) space whose dofs :meth:`interior` returns.
    radius : float
        Distance from a seed node to an element's centroid (vertex average) within which the
        element belongs to the patch (in the mesh's length unit, ``l_f``).
    seed_fraction : float
        Seeds are the vertices whose damage change is at least this fraction of the largest
        change, in ``(0, 1]``.
    """

    def __init__(self, mesh, space, radius: float, seed_fraction: float = 0.1):
        if not radius > 0.0:
            raise ValueError(f"FrontPatch: radius must be > 0, got {radius}")
        if not 0.0 < seed_fraction <= 1.0:
            raise ValueError(f"FrontPatch: seed_fraction must be in (0, 1], got {seed_fraction}")
        self.radius, self.seed_fraction = float(radius), float(seed_fraction)
        pts = np.array([v.point for v in mesh.vertices], dtype=float)
        self.points = pts
        rows, cols, verts = [], [], []
        for el in mesh.Elements(ngs.VOL):
            dofs = [k for k in space.GetDofNrs(el) if k >= 0]
            rows.extend([el.nr] * len(dofs))
            cols.extend(dofs)
            verts.append([v.nr for v in el.vertices])
        ne = mesh.ne
        self.centroids = np.array([pts[v].mean(axis=0) for v in verts])
        self._dofs_of = sp.csr_matrix((np.ones(len(rows)), (rows, cols)),
                                      shape=(ne, space.ndof)).T.tocsr()

    def elements(self, change: np.ndarray, radius: float | None = None) -> np.ndarray | None:
        """Mask of the patch's elements for the damage change ``change`` (one value per
        vertex), or ``None`` when nothing changes; ``radius`` in place of the patch's own."""
        top = float(np.max(change, initial=0.0))
        if not top > 0.0:
            return None
        seeds = self.points[change >= self.seed_fraction * top]
        dist, _ = cKDTree(seeds).query(self.centroids, distance_upper_bound=(
            self.radius if radius is None else radius))
        return np.isfinite(dist)

    def interior(self, elements: np.ndarray) -> np.ndarray:
        """Mask of the dofs all of whose elements are in ``elements`` (a mask)."""
        inside = self._dofs_of @ elements.astype(float)
        outside = self._dofs_of @ (~elements).astype(float)
        return (inside > 0) & (outside == 0)
