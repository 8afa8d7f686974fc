"""Specimens and their meshes.

The specimens of the studies are data: TOML files in the repository's ``geometries/``
directory (``kind = "bar"`` or ``"membrane"`` and a ``[geometry]`` table of the fields of
:class:`ngvpf.params.BarGeometry` or :class:`ngvpf.params.MembraneGeometry`), read by
:func:`geometry_spec`.  Meshes:

* the bar: a 1D mesh of ``[0, L]``, fine (``h_fine``) around the centre where the damage band
  forms, graded geometrically to ``h_coarse`` towards the ends, with nodes on the edges of the
  weak spot so that its modulus jump sits on element boundaries;
* the membrane (half pure-shear specimen): a coarse rectangle glued to a refined vertical band
  along the symmetry edge, the band meshed by netgen or structured, see
  :func:`membrane_mesh`; cached on disk.
"""
from __future__ import annotations

import hashlib
import json
import os
import tomllib
from pathlib import Path

import ngsolve as ngs
import numpy as np
from netgen.meshing import Element0D, Element1D, Element2D, MeshPoint, Pnt
from netgen.meshing import Mesh as NGMesh

from .params import BarGeometry, MembraneGeometry, ParameterError

#: the geometry dataclass of each ``kind`` of a spec file
SPEC_KINDS = {"bar": BarGeometry, "membrane": MembraneGeometry}


# ---------------------------------------------------------------------------------------------
# specimen specs (geometries/*.toml)
# ---------------------------------------------------------------------------------------------
def geometries_dir() -> Path:
    """Where named specs are looked up: ``$NGVPF_GEOMETRIES``, else the specs installed with
    the package (``ngvpf/geometries/``, what a wheel holds), else the repository's
    ``geometries/`` beside the package (a clone with ``pip install -e .``)."""
    env = os.environ.get("NGVPF_GEOMETRIES")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parent
    installed = here / "geometries"
    return installed if installed.is_dir() else here.parent / "geometries"


def spec_names() -> list[str]:
    """The names of the specs in :func:`geometries_dir` (file names without ``.toml``)."""
    return sorted(p.stem for p in geometries_dir().glob("*.toml"))


def geometry_spec(spec: str | os.PathLike, **changes) -> BarGeometry | MembraneGeometry:
    """The specimen of a spec file, with ``changes`` to its fields.

    Parameters
    ----------
    spec : str or path
        A name from :func:`geometries_dir` (``"pure_shear"``, the paper's half pure-shear
        specimen; ``"bar"``, the bar of Fig. 5; see :func:`spec_names`) or the path of a
        TOML file of the same form: ``kind = "bar" | "membrane"`` and a ``[geometry]`` table.
    **changes
        Fields that replace the file's (e.g. ``band_h=0.1``); validated like the file's.  A
        membrane's ``band_h_across`` belongs to its ``band_h`` and ``band_mesh``: changing
        either of them without giving ``band_h_across`` makes the cells square (``None``), so
        that ``band_h=0.125`` refines the band in both directions and ``band_mesh="free"``
        is netgen's band.

    Returns
    -------
    BarGeometry or MembraneGeometry
        Fields missing from the file take the dataclass defaults; unknown ones are refused.
    """
    path = Path(spec)
    if path.suffix != ".toml":
        path = geometries_dir() / f"{spec}.toml"
        if not path.is_file():
            raise ParameterError(f"geometry spec {str(spec)!r}: no file {path}; the specs there "
                                 f"are {spec_names()} (set NGVPF_GEOMETRIES to look elsewhere, "
                                 f"or pass the path of a .toml file)")
    elif not path.is_file():
        raise ParameterError(f"geometry spec: no file {path}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"geometry spec {path}: not valid TOML ({e})") from None
    unknown = sorted(set(data) - {"kind", "geometry"})
    if unknown:
        raise ParameterError(f"geometry spec {path}: unknown key(s) {unknown}; allowed: "
                             f"'kind' and the table [geometry]")
    kind = data.get("kind")
    if kind not in SPEC_KINDS:
        raise ParameterError(f"geometry spec {path}: kind must be one of "
                             f"{sorted(SPEC_KINDS)}, got {kind!r}")
    fields = data.get("geometry", {})
    if not isinstance(fields, dict):
        raise ParameterError(f"geometry spec {path}: [geometry] must be a table")
    if kind == "membrane" and "band_h_across" not in changes and {"band_h", "band_mesh"} & set(
            changes):
        fields = {k: v for k, v in fields.items() if k != "band_h_across"}
    try:
        return SPEC_KINDS[kind].from_dict({**fields, **changes})
    except ParameterError as e:
        raise ParameterError(f"geometry spec {path}: {e}") from None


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


def _cells(length: float, h: float) -> int:
    """The number of equal cells of size at most ``h`` that divide ``length``."""
    return max(1, int(np.ceil(length / h - 1e-9)))


def structured_band_nodes(geom) -> tuple[np.ndarray, np.ndarray]:
    """Column and row coordinates of the structured band of a membrane.

    Columns: ``half_width - band_width .. half_width`` in ``ceil(band_width/h_x)`` equal
    cells, ``h_x = band_h_across`` (``band_h`` if that is ``None``); rows: ``0 ..
    crack_length`` and ``crack_length .. height``, each in equal cells of size at most
    ``band_h`` (so the crack tip ``crack_length`` is a row).
    """
    W, H, bw, a0, h = geom.half_width, geom.height, geom.band_width, geom.crack_length, geom.band_h
    hx = h if geom.band_h_across is None else geom.band_h_across
    xs = np.linspace(W - bw, W, _cells(bw, hx) + 1)
    ys = np.concatenate([np.linspace(0.0, a0, _cells(a0, h) + 1),
                         np.linspace(a0, H, _cells(H - a0, h) + 1)[1:]])
    return xs, ys


def band_cell_sizes(geom) -> tuple[float, float]:
    """Mean cell size of a structured band across the crack line and along it (above the
    initial crack)."""
    xs, ys = structured_band_nodes(geom)
    return float(np.diff(xs).mean()), float(np.diff(ys[ys >= geom.crack_length]).mean())


def _generate_membrane_structured(geom):
    """The membrane with a structured band: netgen meshes the coarse part, whose edge along the
    band is a chain of straight edges through the band's row nodes (so netgen puts its nodes
    exactly there and nowhere else); the band's squares, cut by the diagonal
    ``geom.band_diagonal``, are added through the same nodes."""
    from netgen.occ import OCCGeometry, WorkPlane
    W, H, a0 = geom.half_width, geom.height, geom.crack_length
    xs, ys = structured_band_nodes(geom)
    xi, eps = xs[0], 1e-4 * max(W, H)
    wp = WorkPlane().MoveTo(0.0, 0.0).LineTo(xi, 0.0)
    for y in ys[1:]:
        wp.LineTo(xi, y)
    face = wp.LineTo(0.0, H).Close().Face()
    for e in face.edges:
        c = e.center
        if c.x < eps:
            e.name = "clamp"
        elif c.x < xi - eps:
            e.name = "bottom" if c.y < eps else "top"
        else:
            # longer than its cell, so that netgen does not split it
            e.name, e.maxh = "interface", 1.5 * geom.band_h
    coarse = OCCGeometry(face, dim=2).GenerateMesh(maxh=geom.coarse_h, grading=geom.grading)

    m = NGMesh(dim=2)
    dom = m.AddRegion("default", dim=2)
    bcs = {}

    def bc(name):
        if name not in bcs:
            bcs[name] = m.AddRegion(name, dim=1)
        return bcs[name]

    # the coarse part, with its nodes on the band edge indexed by row
    pid = {}
    row_pid = {}
    tol = 1e-6 * geom.band_h
    for i, p in enumerate(coarse.Points(), start=1):
        pid[i] = m.Add(MeshPoint(Pnt(p[0], p[1], 0.0)))
        if abs(p[0] - xi) < tol:
            r = int(np.argmin(np.abs(ys - p[1])))
            if abs(ys[r] - p[1]) > tol or r in row_pid:
                raise RuntimeError(f"structured band: netgen node ({p[0]}, {p[1]}) on the band "
                                   f"edge is not a row node")
            row_pid[r] = pid[i]
    if len(row_pid) != len(ys):
        raise RuntimeError(f"structured band: netgen put {len(row_pid)} nodes on the band edge, "
                           f"the band has {len(ys)} rows")
    for el in coarse.Elements2D():
        m.Add(Element2D(dom, [pid[v.nr] for v in el.vertices]))
    for s in coarse.Elements1D():
        name = coarse.GetBCName(s.index - 1)
        if name != "interface":
            m.Add(Element1D([pid[v.nr] for v in s.vertices], index=bc(name)))

    # the band: node (j, r) at (xs[j], ys[r]); column 0 is the coarse part's edge
    nodes = np.empty((len(xs), len(ys)), dtype=object)
    nodes[0, :] = [row_pid[r] for r in range(len(ys))]
    for j in range(1, len(xs)):
        for r, y in enumerate(ys):
            nodes[j, r] = m.Add(MeshPoint(Pnt(float(xs[j]), float(y), 0.0)))
    for j in range(len(xs) - 1):
        for r in range(len(ys) - 1):
            p00, p10 = nodes[j, r], nodes[j + 1, r]
            p01, p11 = nodes[j, r + 1], nodes[j + 1, r + 1]
            rising = (geom.band_diagonal == "rising" or
                      (geom.band_diagonal == "alternating" and (j + r) % 2 == 0))
            if rising:
                m.Add(Element2D(dom, [p00, p10, p11]))
                m.Add(Element2D(dom, [p00, p11, p01]))
            else:
                m.Add(Element2D(dom, [p00, p10, p01]))
                m.Add(Element2D(dom, [p10, p11, p01]))
    # boundary segments, counter-clockwise (the domain on their left) like netgen's
    for j in range(len(xs) - 1):
        m.Add(Element1D([nodes[j, 0], nodes[j + 1, 0]], index=bc("bottom")))
        m.Add(Element1D([nodes[j + 1, -1], nodes[j, -1]], index=bc("top")))
    for r in range(len(ys) - 1):
        name = "crack" if ys[r + 1] <= a0 + tol else "ligament"
        m.Add(Element1D([nodes[-1, r], nodes[-1, r + 1]], index=bc(name)))
    return m


def membrane_mesh(geom, cache: bool = True) -> ngs.Mesh:
    """Mesh of a :class:`ngvpf.params.MembraneGeometry`, cached on disk by its parameters
    (meshing the h = 0.1 band takes several seconds)."""
    import netgen
    key = hashlib.sha1(json.dumps({**geom.to_dict(), "netgen": netgen.__version__},
                                  sort_keys=True).encode()).hexdigest()[:16]
    path = mesh_cache_dir() / f"membrane_{key}.vol"
    if cache and path.exists():
        return ngs.Mesh(str(path))
    ngmesh = (_generate_membrane_structured(geom) if geom.band_mesh == "structured"
              else _generate_membrane(geom))
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.vol")
        ngmesh.Save(str(tmp))
        os.replace(tmp, path)
    return ngs.Mesh(ngmesh)
