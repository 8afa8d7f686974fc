"""Meshes of the two specimens.

* the bar: a 1D mesh of ``[0, L]``, fine (``h_fine``) around the centre where the damage band
  forms, graded geometrically to ``h_coarse`` towards the ends, with nodes on the edges of the
  weak spot so that its modulus jump sits on element boundaries;
* the membrane (half pure-shear specimen): a coarse rectangle glued to a refined vertical band
  along the symmetry edge, see :func:`membrane_mesh`; cached on disk.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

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


# ---------------------------------------------------------------------------------------------
# the half pure-shear membrane
# ---------------------------------------------------------------------------------------------
def mesh_cache_dir() -> Path:
    """Where meshes are cached: ``$NGVPF_MESH_CACHE`` or ``~/.cache/ngvpf/meshes``."""
    return Path(os.environ.get("NGVPF_MESH_CACHE",
                               Path.home() / ".cache" / "ngvpf" / "meshes"))


def _generate_membrane(geom):
    from netgen.occ import Glue, OCCGeometry, Rectangle, X, Y
    W, H, bw, a0 = geom.half_width, geom.height, geom.band_width, geom.crack_length
    parts = []
    if bw < W:
        parts.append(Rectangle(W - bw, H).Face())
    b1 = Rectangle(bw, a0).Face().Move((W - bw, 0, 0))
    b2 = Rectangle(bw, H - a0).Face().Move((W - bw, a0, 0))
    b1.maxh = b2.maxh = geom.band_h
    shape = Glue(parts + [b1, b2])
    eps = 1e-4 * max(W, H)
    shape.edges[X < eps].name = "clamp"
    shape.edges[Y < eps].name = "bottom"
    shape.edges[Y > H - eps].name = "top"
    for e in shape.edges:
        c = e.center
        if c.x > W - eps:
            e.name = "crack" if c.y < a0 else "ligament"
    return OCCGeometry(shape, dim=2).GenerateMesh(maxh=geom.coarse_h, grading=geom.grading)


def membrane_mesh(geom, cache: bool = True) -> ngs.Mesh:
    """Mesh of a :class:`ngvpf.params.MembraneGeometry`, cached on disk by its parameters
    (meshing the h = 0.1 band takes several seconds)."""
    import netgen
    key = hashlib.sha1(json.dumps({**geom.to_dict(), "netgen": netgen.__version__},
                                  sort_keys=True).encode()).hexdigest()[:16]
    path = mesh_cache_dir() / f"membrane_{key}.vol"
    if cache and path.exists():
        return ngs.Mesh(str(path))
    ngmesh = _generate_membrane(geom)
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.vol")
        ngmesh.Save(str(tmp))
        os.replace(tmp, path)
    return ngs.Mesh(ngmesh)
