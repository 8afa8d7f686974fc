"""Field snapshots for ParaView and for the paper's contour figures (Figs. 8-11, 14, 16).

Fields of the membrane at an accepted step:

* ``d``;
* ``udot`` = |u_n - u_n-1| / dt (velocity amplitude);
* ``P_eq``, ``P_neq``: the e1 x e1 components of ``m g(d) dpsi_eq/dF`` and
  ``m g(d) dpsi_neq/dF`` (``Diff`` of the energies, current ``Cv``);
* ``psi_neq_hat`` = ``m g(d) psi_neq / psi_pre``, ``P_neq_hat`` = ``P_neq / P_pre`` with
  ``psi_pre = 1/2 (l^2 + l^-2 - 2)`` and ``P_pre = l - l^-3`` of the pre-stretch.

``write_vtk`` writes them (ParaView, ``.vtu``); ``vertex_values`` gives them at the mesh
vertices for matplotlib.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import ngsolve as ngs

from . import energies


def project(model, cf, order: int | None = None):
    """L2 projection of ``cf`` onto discontinuous polynomials of ``order`` (default: the
    quadrature-point space's order minus one), integrated with the rule of ``Cv``.

    Anything that reads ``Cv`` can only be evaluated at its quadrature points; the projection
    makes it a field that can be evaluated anywhere (VTK, plots, profiles).
    """
    order = max(model.cv.order - 1, 0) if order is None else order
    L = ngs.L2(model.mesh, order=order)
    u, v = L.TnT()
    m = ngs.BilinearForm(u * v * model.dx).Assemble()
    f = ngs.LinearForm(cf * v * model.dx).Assemble()
    gf = ngs.GridFunction(L)
    gf.vec.data = m.mat.Inverse(inverse="sparsecholesky") * f.vec
    return gf


def field_functions(model, u_prev_vec, dt: float, lambda_pre: float | None = None) -> dict:
    """Fields of ``model`` (current accepted state): CoefficientFunctions, and projections
    (:func:`project`) of those that read ``Cv``."""
    F = model.kin.deformation(model.u)
    C = model.kin.right_cauchy_green(F)
    g = model.m * model.g(model.d)
    out = {"d": model.d}
    du = ngs.GridFunction(model.V)
    du.vec.data = model.u.vec - u_prev_vec
    out["udot"] = ngs.Norm(du) / dt if dt > 0 else 0.0 * model.d
    out["_du"] = du                       # keep the GridFunction alive
    P_eq = (g * energies.psi_eq(C)).Diff(F)
    out["P_eq"] = P_eq[0, 0]
    if model.mat.beta > 0:
        psi_neq_cf = g * energies.psi_neq(C, model.cv.tensor(), model.mat.beta)
        out["P_neq"] = project(model, psi_neq_cf.Diff(F)[0, 0])
        out["P"] = P_eq[0, 0] + out["P_neq"]
        psi_neq = project(model, psi_neq_cf)
    else:
        psi_neq = 0.0 * model.d
        out["P_neq"] = 0.0 * model.d
        out["P"] = P_eq[0, 0]
    if lambda_pre is not None:
        psi_pre = 0.5 * (lambda_pre ** 2 + lambda_pre ** -2 - 2.0)
        P_pre = lambda_pre - lambda_pre ** -3
        out["psi_neq_hat"] = psi_neq / psi_pre
        out["P_neq_hat"] = out["P_neq"] / P_pre
    return out


def write_vtk(mesh, fields: dict, path: Path):
    """``path.vtu`` with the fields (single precision)."""
    names = [k for k in fields if not k.startswith("_")]
    path.parent.mkdir(parents=True, exist_ok=True)
    vtk = ngs.VTKOutput(mesh, coefs=[ngs.CoefficientFunction(fields[k]) for k in names],
                        names=names, filename=str(path), subdivision=0, floatsize="single")
    vtk.Do()
    return Path(str(path) + ".vtu")


def vertex_values(mesh, fields: dict) -> dict:
    """Vertex values (P1 interpolation) of the fields, and the coordinates ``x``, ``y`` and the
    triangles ``tri`` for matplotlib."""
    V1 = ngs.H1(mesh, order=1)
    gf = ngs.GridFunction(V1)
    xy = np.array([v.point for v in mesh.vertices])
    tri = np.array([[v.nr for v in el.vertices] for el in mesh.Elements(ngs.VOL)])
    out = {"x": xy[:, 0], "y": xy[:, 1], "tri": tri}
    for k, cf in fields.items():
        if k.startswith("_"):
            continue
        gf.Set(ngs.CoefficientFunction(cf))
        out[k] = gf.vec.FV().NumPy()[: len(xy)].copy()
    return out
