"""Fields of an accepted state: for ParaView (a time series of VTU files), for the paper's
contour figures (Figs. 8-11, 14, 16) and for profiles.

At an accepted step of the membrane (:func:`field_functions`):

* ``u`` (the displacement, three components so that ParaView can warp by it), ``d``;
* ``udot`` = |u_n - u_(n-1)| / dt (velocity amplitude);
* ``stretch``: the largest in-plane principal stretch ``sqrt(max eig C2)`` (the bar: ``l``);
* ``P_eq``, ``P_neq``, ``P``: the e1 x e1 components of ``m g(d) dpsi_eq/dF``,
  ``m g(d) dpsi_neq/dF`` (``Diff`` of the energies, current ``Cv``) and their sum, and the
  whole tensors ``P_eq_tensor``, ``P_neq_tensor`` (xx, xy, yx, yy);
* ``psi`` = ``m g(d) (psi_eq + psi_neq)``, ``psi_neq`` = ``m g(d) psi_neq``;
* ``Cv_trace`` = ``tr Cv`` (3 at rest) and ``C_Cvinv`` = ``C : Cv^-1`` (3 when relaxed), the
  invariants of the viscous strain;
* with a pre-stretch: ``psi_neq_hat`` = ``psi_neq / psi_pre`` and ``P_neq_hat`` =
  ``P_neq / P_pre`` with ``psi_pre = 1/2 (l^2 + l^-2 - 2)`` and ``P_pre = l - l^-3``.

Whatever reads ``Cv`` is known at its quadrature points only; it is projected onto
discontinuous polynomials (:class:`Projector`) before it can be evaluated anywhere else.
"""
from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import ngsolve as ngs
import numpy as np

from . import energies, results


class Projector:
    """L2 projection onto discontinuous polynomials of ``order`` (default: the quadrature-point
    space's order minus one), integrated with the rule of ``Cv``; the mass matrix is factorised
    once."""

    def __init__(self, model, order: int | None = None):
        order = max(model.cv.order - 1, 0) if order is None else order
        self.dx = model.dx
        self.space = ngs.L2(model.mesh, order=order)
        u, v = self.space.TnT()
        self._v = v
        m = ngs.BilinearForm(u * v * model.dx).Assemble()
        self._inv = m.mat.Inverse(inverse="sparsecholesky")

    def __call__(self, cf) -> ngs.GridFunction:
        f = ngs.LinearForm(cf * self._v * self.dx).Assemble()
        gf = ngs.GridFunction(self.space)
        gf.vec.data = self._inv * f.vec
        return gf


def project(model, cf, order: int | None = None) -> ngs.GridFunction:
    """L2 projection of ``cf`` (:class:`Projector`)."""
    return Projector(model, order)(cf)


def _principal_stretch(C) -> ngs.CoefficientFunction:
    """``sqrt`` of the larger eigenvalue of the in-plane block of ``C``."""
    tr, det = C.t11 + C.t22, C.t11 * C.t22 - C.t12 * C.t12
    return ngs.sqrt(0.5 * (tr + ngs.sqrt(ngs.IfPos(tr * tr - 4 * det, tr * tr - 4 * det, 0.0))))


def field_functions(model, u_prev_vec, dt: float, lambda_pre: float | None = None,
                    full: bool = False) -> dict:
    """Fields of ``model``'s current state (see the module docstring), as CoefficientFunctions
    that can be evaluated anywhere; ``u_prev_vec`` is the displacement one step earlier and
    ``dt`` that step.  ``full``: also the tensors, energies and invariants of the VTU output
    (the figures need only the e1 x e1 components)."""
    kin = model.kin
    F = kin.deformation(model.u)
    C = kin.right_cauchy_green(F)
    g = model.m * model.g(model.d)
    proj = Projector(model)
    out = {"d": model.d}
    du = ngs.GridFunction(model.V)
    du.vec.data = model.u.vec - u_prev_vec
    out["udot"] = ngs.Norm(du) / dt if dt > 0 else 0.0 * model.d
    out["_du"] = du                       # keep the GridFunction alive
    bar = kin.dim == 1
    P_eq = (g * energies.psi_eq(C)).Diff(F)
    comp = (lambda T: T) if bar else (lambda T: T[0, 0])
    out["P_eq"] = comp(P_eq)
    neq = model.mat.beta > 0
    if neq:
        psi_neq_cf = g * energies.psi_neq(C, model.cv.tensor(), model.mat.beta)
        P_neq_cf = psi_neq_cf.Diff(F)
        out["P_neq"] = proj(comp(P_neq_cf))
        out["P"] = out["P_eq"] + out["P_neq"]
        psi_neq = proj(psi_neq_cf)
    else:
        psi_neq = 0.0 * model.d
        out["P_neq"] = 0.0 * model.d
        out["P"] = out["P_eq"]
    if full:
        out["u"] = (ngs.CoefficientFunction((model.u, 0.0, 0.0)) if bar
                    else ngs.CoefficientFunction((model.u[0], model.u[1], 0.0)))
        out["stretch"] = F if bar else _principal_stretch(C)
        out["psi"] = g * energies.psi_eq(C) + psi_neq
        out["psi_neq"] = psi_neq
        if not bar:
            out["P_eq_tensor"] = ngs.CoefficientFunction(
                tuple(P_eq[i, j] for i in range(2) for j in range(2)))
            out["P_neq_tensor"] = (ngs.CoefficientFunction(
                tuple(proj(P_neq_cf[i, j]) for i in range(2) for j in range(2)))
                if neq else ngs.CoefficientFunction((0.0, 0.0, 0.0, 0.0)))
        Cv = model.cv.tensor()
        out["Cv_trace"] = proj(Cv.trace())
        out["C_Cvinv"] = proj(C.inner_inv(Cv))
    if lambda_pre is not None:
        psi_pre = 0.5 * (lambda_pre ** 2 + lambda_pre ** -2 - 2.0)
        P_pre = lambda_pre - lambda_pre ** -3
        out["psi_neq_hat"] = psi_neq / psi_pre
        out["P_neq_hat"] = out["P_neq"] / P_pre
    return out


#: VTK cell type and reference vertices (in NGSolve's vertex order) of the elements a snapshot
#: holds, by the mesh's dimension: segments (the bar) and triangles (the membranes)
_VTK_CELLS = {1: (3, [(0.0,), (1.0,)]), 2: (5, [(1.0, 0.0), (0.0, 1.0), (0.0, 0.0)])}
_SIMPLEX = {1: ngs.ET.SEGM, 2: ngs.ET.TRIG}


def write_vtk(mesh, fields: dict, path: Path) -> Path:
    """``path.vtu``: the fields at the vertices of every element, each element with points of
    its own (a field discontinuous across elements, such as a stress of P1 displacements, is
    drawn as it is), in single precision; written to a temporary name in the same folder and
    renamed, so that no half-written file is left.

    The values are those of ``ngsolve.VTKOutput`` without subdivision, evaluated at all
    elements' vertices at once (one vectorised evaluation of the compiled expression per
    field: a thirtieth of ``VTKOutput``'s time on the cutting meshes) and written as raw
    appended binary data.  On segments (the bar) ``VTKOutput`` writes ``inf`` for every field
    with a derivative; these are its values.  A mesh of other elements is written by
    ``VTKOutput``."""
    names = [k for k in fields if not k.startswith("_")]
    path = Path(path)
    target = Path(str(path) + ".vtu")
    dim = mesh.dim
    if dim not in _VTK_CELLS or any(el.type != _SIMPLEX[dim] for el in mesh.Elements(ngs.VOL)):
        return _write_vtk_ngsolve(mesh, fields, names, path)
    cell_type, ref = _VTK_CELLS[dim]
    k = len(ref)
    pts = mesh.MapToAllElements(ngs.IntegrationRule(ref, [0.0] * k), ngs.VOL)
    xyz = ngs.CoefficientFunction((ngs.x, ngs.y if dim > 1 else 0.0, 0.0))
    n = mesh.ne * k
    arrays = [("Points", np.asarray(xyz(pts), dtype="<f4").reshape(n, 3))]
    for name in names:
        # NGSolve's expression compiler (no C++): a tenth of the interpreted evaluation's time
        cf = ngs.CoefficientFunction(fields[name]).Compile()
        arrays.append((name, np.asarray(cf(pts), dtype="<f4").reshape(n, cf.dim)))
    cells = [("connectivity", np.arange(n, dtype="<i4")),
             ("offsets", np.arange(k, n + 1, k, dtype="<i4")),
             ("types", np.full(mesh.ne, cell_type, dtype="u1"))]
    vtk_type = {np.dtype("<f4"): "Float32", np.dtype("<i4"): "Int32", np.dtype("u1"): "UInt8"}
    offset = 0
    blocks = []

    def entry(name, a):
        nonlocal offset
        data = np.ascontiguousarray(a).tobytes()
        blocks.append(np.uint64(len(data)).tobytes() + data)
        comps = f' NumberOfComponents="{a.shape[1]}"' if a.ndim > 1 else ""
        line = (f'<DataArray type="{vtk_type[a.dtype]}" Name={quoteattr(name)}{comps} '
                f'format="appended" offset="{offset}"/>\n')
        offset += 8 + len(data)
        return line

    head = ['<?xml version="1.0"?>\n',
            '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
            'header_type="UInt64">\n<UnstructuredGrid>\n',
            f'<Piece NumberOfPoints="{n}" NumberOfCells="{mesh.ne}">\n<Points>\n',
            entry(*arrays[0]), '</Points>\n<Cells>\n',
            *(entry(name, a) for name, a in cells), '</Cells>\n<PointData>\n',
            *(entry(name, a) for name, a in arrays[1:]),
            '</PointData>\n</Piece>\n</UnstructuredGrid>\n<AppendedData encoding="raw">\n_']
    results.atomic_write_bytes(target, "".join(head).encode() + b"".join(blocks)
                               + b"\n</AppendedData>\n</VTKFile>\n")
    return target


def _write_vtk_ngsolve(mesh, fields: dict, names: list[str], path: Path) -> Path:
    """:func:`write_vtk` by ``ngsolve.VTKOutput`` (elements of other kinds)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.tmp"
    vtk = ngs.VTKOutput(mesh, coefs=[ngs.CoefficientFunction(fields[k]) for k in names],
                        names=names, filename=str(tmp), subdivision=0, floatsize="single")
    vtk.Do()
    target = Path(str(path) + ".vtu")
    os.replace(str(tmp) + ".vtu", target)
    return target


class TimeSeries:
    """A ParaView time series: ``folder/fields.pvd`` listing the VTU files of the snapshots
    with their times.  Snapshots already listed (a resumed run) are kept; the collection is
    rewritten atomically after each snapshot."""

    def __init__(self, folder: Path, mesh):
        self.folder = Path(folder)
        self.mesh = mesh
        self.pvd = self.folder / "fields.pvd"
        self.entries = self._read()

    def _read(self) -> list[tuple[float, str]]:
        if not self.pvd.exists():
            return []
        import xml.etree.ElementTree as ET
        try:
            root = ET.parse(self.pvd).getroot()
        except ET.ParseError:
            return []
        return [(float(e.get("timestep")), e.get("file")) for e in root.iter("DataSet")
                if (self.folder / e.get("file")).exists()]

    def write(self, name: str, t: float, fields: dict) -> Path:
        """Write the snapshot ``name`` (file ``name.vtu``) at time ``t``."""
        f = write_vtk(self.mesh, fields, self.folder / name)
        self.entries = [e for e in self.entries if e[1] != f.name] + [(t, f.name)]
        self.entries.sort()
        body = "\n".join(f'<DataSet timestep="{t!r}" file={quoteattr(n)}/>'
                         for t, n in self.entries)
        results.atomic_write_text(self.pvd, '<?xml version="1.0"?>\n<VTKFile type="Collection" '
                                  'version="1.0" byte_order="LittleEndian">\n<Collection>\n'
                                  f"{body}\n</Collection>\n</VTKFile>\n")
        return f


def vertex_values(mesh, fields: dict) -> dict:
    """Vertex values (P1 interpolation) of the scalar fields, and the coordinates ``x``, ``y`` and
    the triangles ``tri`` for matplotlib."""
    V1 = ngs.H1(mesh, order=1)
    gf = ngs.GridFunction(V1)
    xy = np.array([v.point for v in mesh.vertices])
    tri = np.array([[v.nr for v in el.vertices] for el in mesh.Elements(ngs.VOL)])
    out = {"x": xy[:, 0], "y": xy[:, 1] if xy.shape[1] > 1 else 0 * xy[:, 0], "tri": tri}
    for k, cf in fields.items():
        if k.startswith("_"):
            continue
        cf = ngs.CoefficientFunction(cf)
        if cf.dim != 1:
            continue
        gf.Set(cf.Compile())
        out[k] = gf.vec.FV().NumPy()[: len(xy)].copy()
    return out
