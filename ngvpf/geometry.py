"""Meshes of the two specimens.

* the bar: a 1D mesh of ``[0, L]``, fine (``h_fine``) around the centre where the damage band
  forms, graded geometrically to ``h_coarse`` towards the ends, with nodes on the edges of the
  weak spot so that its modulus jump sits on element boundaries;
* the membrane (half pure-shear specimen): see :func:`membrane_mesh`.
"""
from __future__ import annotations

import numpy as np
import ngsolve as ngs
from netgen.meshing import Element0D, Element1D, Mesh as NGMesh, MeshPoint, Pnt


def _graded(x0: float, x1: float, h0: float, h1: float, grading: float) -> np.ndarray:
    """Points from ``x0`` to ``x1`` (``x1 > x0``) with sizes growing from ``h0`` by the factor
    ``grading`` up to ``h1``; the sizes are rescaled so that the last point is ``x1``."""
    sizes = []
    h, total = h0, 0.0
    while total < (x1 - x0) - 1e-12:
        sizes.append(h)
        total += h
        h = min(h * grading, h1)
    sizes = np.array(sizes) * (x1 - x0) / total
    return x0 + np.concatenate([[0.0], np.cumsum(sizes)])


def bar_nodes(length: float, h_fine: float, fine_half_width: float, h_coarse: float,
              grading: float, weak_width: float) -> np.ndarray:
    """Node coordinates of the bar mesh (symmetric about ``length/2``)."""
    c = 0.5 * length
    # fine part: uniform, with nodes at c +- weak_width/2 and c +- fine_half_width
    w = 0.5 * weak_width
    n_in = max(1, int(np.ceil(w / h_fine - 1e-9)))
    inner = np.linspace(0.0, w, n_in + 1)
    n_out = max(1, int(np.ceil((fine_half_width - w) / h_fine - 1e-9)))
    outer = np.linspace(w, fine_half_width, n_out + 1)[1:]
    half_fine = np.concatenate([inner, outer])
    coarse = _graded(fine_half_width, c, h_fine, h_coarse, grading)[1:]
    half = np.concatenate([half_fine, coarse])          # distances from the centre, 0..c
    pts = np.concatenate([c - half[::-1], c + half[1:]])
    pts[0], pts[-1] = 0.0, length
    return pts


def mesh_from_nodes(x: np.ndarray) -> ngs.Mesh:
    """A 1D NGSolve mesh through the sorted points ``x``; ends named ``left`` and ``right``."""
    m = NGMesh(dim=1)
    pids = [m.Add(MeshPoint(Pnt(float(xi), 0, 0))) for xi in x]
    idx = m.AddRegion("bar", dim=1)
    il = m.AddRegion("left", dim=0)
    ir = m.AddRegion("right", dim=0)
    for i in range(len(x) - 1):
        m.Add(Element1D([pids[i], pids[i + 1]], index=idx))
    m.Add(Element0D(pids[0], index=il))
    m.Add(Element0D(pids[-1], index=ir))
    return ngs.Mesh(m)


def bar_mesh(geom) -> ngs.Mesh:
    """The bar mesh of a :class:`ngvpf.params.BarGeometry`."""
    return mesh_from_nodes(bar_nodes(geom.length, geom.h_fine, geom.fine_half_width,
                                     geom.h_coarse, geom.grading, geom.weak_width))
