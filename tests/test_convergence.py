"""Convergence of the displacement problem in the mesh for displacements of order 1, 2 and 3.

A manufactured solution of the membrane's finite-strain problem (plane stress, incompressible,
the equilibrium and the instantaneous non-equilibrium energy of ``ngvpf.energies`` on the
kinematics of ``ngvpf.kinematics.MembraneKinematics``, no damage):

    u_ex = A (sin(pi x) sin(pi y), x^2 y (1 - y)),   A = 0.1: stretches 0.69-1.31,

is the minimiser over ``u = u_ex`` on the boundary of

    Pi(u) = int psi(C(I + grad u)) - P_ex : grad u dx,     P_ex = dpsi/dF at u_ex

(``P_ex : grad v`` integrated is ``-div P_ex . v`` for ``v = 0`` on the boundary, so that no
body force needs to be differentiated in space).  With P_p elements on structured meshes the
errors fall as ``h^(p+1)`` in L2 and ``h^p`` in the H1 seminorm; the fitted slopes are
asserted within +-0.2 (the measured slopes: docs/validation.md).
"""
import math

import ngsolve as ngs
import numpy as np
import pytest
from ngsolve.meshes import MakeStructured2DMesh

from ngvpf import energies
from ngvpf.kinematics import MembraneKinematics, Sym3

A = 0.1
BETA = 5.0
PI = math.pi


def _exact():
    x, y = ngs.x, ngs.y
    u = ngs.CF((A * ngs.sin(PI * x) * ngs.sin(PI * y), A * x * x * y * (1 - y)))
    grad = ngs.CF((A * PI * ngs.cos(PI * x) * ngs.sin(PI * y),
                   A * PI * ngs.sin(PI * x) * ngs.cos(PI * y),
                   A * 2 * x * y * (1 - y), A * x * x * (1 - 2 * y)), dims=(2, 2))
    return u, grad


def _psi(F):
    """The energy of the membrane at rest of ``Cv = I`` (frozen viscous branch)."""
    C = MembraneKinematics.right_cauchy_green(F)
    return energies.psi_eq(C) + energies.psi_neq(C, Sym3(1.0, 0.0, 1.0, 1.0), BETA)


def _errors(order: int, n: int) -> tuple[float, float]:
    mesh = MakeStructured2DMesh(quads=False, nx=n, ny=n)
    u_ex, grad_ex = _exact()
    F_ex = ngs.Id(2) + grad_ex
    P_ex = _psi(F_ex).Diff(F_ex)
    V = ngs.VectorH1(mesh, order=order, dirichlet=".*")
    u = V.TrialFunction()
    dx = ngs.dx(bonus_intorder=4)
    a = ngs.BilinearForm(V, symmetric=True)
    a += ngs.Variation((_psi(MembraneKinematics.deformation(u))
                        - ngs.InnerProduct(P_ex, ngs.Grad(u))).Compile() * dx)
    gfu = ngs.GridFunction(V)
    gfu.Set(u_ex)            # Newton from the interpolant: undamped, it converges quadratically
    gfu.Set(u_ex, ngs.BND)
    res = ngs.solvers.Newton(a, gfu, freedofs=V.FreeDofs(), maxit=30, maxerr=1e-11,
                             inverse="sparsecholesky", printing=False)
    assert res[0] >= 0, f"Newton did not converge (order {order}, n {n})"
    e0, e1 = gfu - u_ex, ngs.Grad(gfu) - grad_ex
    l2 = math.sqrt(ngs.Integrate(ngs.InnerProduct(e0, e0), mesh, order=2 * order + 4))
    h1 = math.sqrt(ngs.Integrate(ngs.InnerProduct(e1, e1), mesh, order=2 * order + 4))
    return l2, h1


@pytest.mark.parametrize("order", [1, 2, 3])
def test_mesh_convergence_at_the_orders_of_the_elements(order):
    ns = {1: (8, 16, 32), 2: (4, 8, 16), 3: (4, 8, 16)}[order]
    errs = np.array([_errors(order, n) for n in ns])
    h = 1.0 / np.array(ns)
    slope_l2 = np.polyfit(np.log(h), np.log(errs[:, 0]), 1)[0]
    slope_h1 = np.polyfit(np.log(h), np.log(errs[:, 1]), 1)[0]
    assert slope_l2 == pytest.approx(order + 1, abs=0.2), errs
    assert slope_h1 == pytest.approx(order, abs=0.2), errs
